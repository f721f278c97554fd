"""ARMING_CHECK as ArduPilot's AP_Arming reads it (docs/contract.md §4.4, §4.9)."""

ARMING_CHECK_ALL = 1          # ARMING_CHECK bits (AP_Arming): 1 all of them
ARMING_CHECK_RC = 64          # the RC channels (the throttle-low rule of the pilot modes)
ARMING_CHECK_BATTERY = 256    # the battery level


def check_enabled(checks: int, bit: int) -> bool:
    """AP_Arming::check_enabled: ARMING_CHECK 1 enables every check, else its bit does
    (0: none). The position, the sensor data and the fence are checked whatever it says,
    as ArduCopter's mandatory checks are."""
    return checks == ARMING_CHECK_ALL or bool(checks & bit)
