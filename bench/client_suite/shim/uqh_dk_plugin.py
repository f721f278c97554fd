"""Loaded before the suite (pytest -p uqh_dk_plugin): dronekit 2.9.2 uses
collections.MutableMapping, which Python 3.10 removed (the fix dronekit's master has)."""
import collections
import collections.abc

collections.MutableMapping = collections.abc.MutableMapping
