"""Scenarios: the YAML reader (scenario) and the bundled scenarios (*.yaml in this folder)."""
