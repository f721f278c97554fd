"""Navigation (as PX4's navigator, ArduPilot's AP_Mission and ArduCopter's modes):
commands and the mission in, the current NavTarget out. The navigator (navigator.py)
switches between mode objects (modes/), which work on a narrow NavContext (context.py);
the mission's order, jumps, DO and CONDITION items are the sequencer's (sequencer.py),
its NAV commands AUTO's (modes/auto.py); the land detector and the failsafes live here
too. No MAVLink, no sockets."""
