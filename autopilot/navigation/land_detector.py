"""Touch-down: the vehicle is on the ground when, while descending, it is below 0.15 m
with |vz| < 0.3 m/s, 0.5 s after it first was (ArduCopter's land detector waits ~1 s on throttle and
rates; the paper's plant has an exact ground, so height and climb rate are enough)."""
from __future__ import annotations


class LandDetector:
    HEIGHT_M = 0.15
    CLIMB_RATE_MPS = 0.3
    HOLD_S = 0.5

    def __init__(self):
        self._since = None

    def reset(self) -> None:
        self._since = None

    def update(self, m) -> bool:
        """-> True once landed (call every step while descending)."""
        if m.z < self.HEIGHT_M and abs(m.vz) < self.CLIMB_RATE_MPS:
            if self._since is None:
                self._since = m.t
            elif m.t - self._since > self.HOLD_S:
                return True
        # (no reset on a sample outside: with sensor noise on vz a strict run of
        # samples would never come; the plant's ground holds the vehicle anyway)
        return False


class AutoDisarm:
    """ArduCopter's auto_disarm_check as a timer: armed, landed and idle for DISARM_DELAY
    (0: never). `due(t, idle)` -> True once, when the delay has run out; `active`: it is
    counting (the navigator asks only then, or when landed)."""

    def __init__(self):
        self.since = None

    @property
    def active(self) -> bool:
        return self.since is not None

    def due(self, t: float, idle: bool, delay_s: float) -> bool:
        if delay_s <= 0 or not idle:
            self.since = None
            return False
        if self.since is None:
            self.since = t
        elif t - self.since >= delay_s:
            self.since = None
            return True
        return False


class TouchdownDetector:
    """A touch-down outside a landing (ArduCopter's land detector runs in every mode: in
    AUTO a waypoint below the vehicle's reach, a hold on the ground). On the ground means
    here: the height setpoint at or below the ground (the controller pushes down, which
    is ArduCopter's "throttle at its lower limit"), the vehicle below 0.5 m, its climb
    rate within 1 m/s and its ground speed below 1 m/s (ArduCopter's descent_rate_low),
    all of it for 1 s (LAND_DETECTOR_TRIGGER_SEC). A setpoint above the ground or the
    vehicle above 1 m starts the count again; single noisy samples do not (as
    LandDetector)."""
    SETPOINT_M = 0.15
    HEIGHT_M = 0.5
    CLEAR_M = 1.0
    RATE_MPS = 1.0
    TRIGGER_S = 1.0

    def __init__(self):
        self.since = None      # when the conditions began to hold (None: not counting)

    def reset(self) -> None:
        self.since = None

    def update(self, m, z_setpoint_m: float, ground_z_m: float = 0.0) -> bool:
        """-> True once touched down (call every step while flying, not landing)."""
        h = m.z - ground_z_m
        if z_setpoint_m - ground_z_m > self.SETPOINT_M or h > self.CLEAR_M:
            self.since = None
            return False
        if h < self.HEIGHT_M and abs(m.vz) < self.RATE_MPS and m.vx * m.vx + m.vy * m.vy < self.RATE_MPS ** 2:
            if self.since is None:
                self.since = m.t
            elif m.t - self.since >= self.TRIGGER_S:
                self.since = None
                return True
        return False
