"""The RC input (issue 17), as ArduPilot's RC_Channels: 18 channels of PWM from a
simulated transmitter (sticks centred, throttle at its bottom, every other channel at
its trim), which a ground station's RC_CHANNELS_OVERRIDE and MANUAL_CONTROL override
channel by channel for RC_OVERRIDE_TIME. The sticks, mapped by RCMAP_* and normalised
with RCn_MIN / _MAX / _TRIM / _DZ / _REVERSED (RC_Channel::pwm_to_angle_dz_trim and
pwm_to_range_dz), become the core's PilotInput; the flight-mode channel (FLTMODE_CH)
switches to FLTMODE1..6 by ArduCopter's PWM bands when its position changes.

Sans-IO and parameter-free: autopilot/flight.py pushes a RadioConfig, the endpoint
hands in the messages' fields with the sim time, FlightStack.step calls `update`."""
from __future__ import annotations

import math
from dataclasses import dataclass

from .common.messages import PilotInput

N_CHANNELS = 18
UINT16_MAX = 65535
INT16_MAX = 32767
# ArduCopter's mode switch: the PWM bands of positions 1..6 (RC_Channel::read_6pos_switch),
# and what counts as a valid reading
FLTMODE_BANDS = (1230, 1360, 1490, 1620, 1749)
PWM_VALID = (900, 2200)


@dataclass(frozen=True, slots=True)
class RadioConfig:
    mins: tuple = (1100,) * N_CHANNELS        # RCn_MIN (channels 17, 18: ArduPilot has no parameters)
    maxs: tuple = (1900,) * N_CHANNELS        # RCn_MAX
    trims: tuple = (1500,) * N_CHANNELS       # RCn_TRIM
    dzs: tuple = (0,) * N_CHANNELS            # RCn_DZ
    reversed: tuple = (False,) * N_CHANNELS   # RCn_REVERSED
    rcmap: tuple = (1, 2, 3, 4)               # RCMAP_ROLL, _PITCH, _THROTTLE, _YAW (1-based)
    override_time_s: float = 3.0              # RC_OVERRIDE_TIME (0: no overrides, < 0: no timeout)
    fltmode_ch: int = 5                       # FLTMODE_CH (0: none)
    fltmodes: tuple = (None,) * 6             # FLTMODE1..6 as the core's Modes (None: not a uqh mode)


def stick_angle(pwm: int, lo: int, hi: int, trim: int, dz: int, rev: bool) -> float:
    """RC_Channel::pwm_to_angle_dz_trim, as -1..1: 0 within dz of the trim."""
    if pwm > trim + dz and hi > trim + dz:
        v = (pwm - trim - dz) / (hi - trim - dz)
    elif pwm < trim - dz and trim - dz > lo:
        v = (pwm - trim + dz) / (trim - dz - lo)
    else:
        v = 0.0
    v = min(max(v, -1.0), 1.0)
    return -v if rev else v


def stick_range(pwm: int, lo: int, hi: int, dz: int, rev: bool) -> float:
    """RC_Channel::pwm_to_range_dz, as 0..1 (the throttle): 0 up to lo + dz."""
    if rev:
        pwm = hi - (pwm - lo)
    top = hi - (lo + dz)
    v = (pwm - lo - dz) / top if top > 0 else 0.0
    return min(max(v, 0.0), 1.0)


def switch_position(pwm: int) -> int | None:
    """The flight-mode switch's position 0..5 (FLTMODE1..6), None for an invalid reading."""
    if not PWM_VALID[0] < pwm < PWM_VALID[1]:
        return None
    for i, top in enumerate(FLTMODE_BANDS):
        if pwm <= top:
            return i
    return 5


class Radio:
    def __init__(self, cfg: RadioConfig | None = None):
        self.cfg = cfg or RadioConfig()
        self._ovr = [0] * N_CHANNELS            # the overrides' PWM (0: none)
        self._ovr_t = [-math.inf] * N_CHANNELS  # when each was set (sim time)
        self._n_ovr = 0
        self._expiry = math.inf                 # the earliest override's timeout
        self._dirty = True                      # the channels changed since the last update
        self._switch = None                     # the mode switch's position last seen
        self.t = 0.0
        self.pilot = PilotInput()
        self.channels = self._radio()

    def configure(self, cfg: RadioConfig) -> None:
        self.cfg = cfg
        self._dirty = True
        self._next_expiry()              # (a new RC_OVERRIDE_TIME applies to the overrides held)

    # -- the transmitter ------------------------------------------------------------------
    def _radio(self) -> list:
        """The simulated transmitter: sticks at their trims, the throttle at its bottom."""
        c = self.cfg
        out = list(c.trims)
        thr = c.rcmap[2] - 1
        out[thr] = c.maxs[thr] if c.reversed[thr] else c.mins[thr]
        return out

    # -- ground-station input -------------------------------------------------------------
    def override(self, values, t: float) -> None:
        """RC_CHANNELS_OVERRIDE's chan1..chan18 raw values (MAVLink's rules): channels
        1-8 UINT16_MAX ignore, 0 release; 9-18 0 or UINT16_MAX ignore, UINT16_MAX - 1
        release."""
        if self.cfg.override_time_s == 0:
            return                                     # RC_OVERRIDE_TIME 0: overrides off
        for i, v in enumerate(values[:N_CHANNELS]):
            v = int(v)
            if i < 8:
                if v == UINT16_MAX:
                    continue
                self._set(i, 0 if v == 0 else v, t)
            else:
                if v in (0, UINT16_MAX):
                    continue
                self._set(i, 0 if v == UINT16_MAX - 1 else v, t)

    def manual_control(self, x: int, y: int, z: int, r: int, t: float) -> None:
        """MANUAL_CONTROL (GCS_MAVLINK::handle_manual_control_axes): x forward pitch
        (reversed onto the channel), y roll, r yaw in -1000..1000, z throttle 0..1000,
        each to its channel's RCn_MIN..MAX; INT16_MAX releases an axis."""
        if self.cfg.override_time_s == 0:
            return
        roll, pitch, thr, yaw = (ch - 1 for ch in self.cfg.rcmap)
        for ch, v, offset, scale, rev in ((roll, y, 1000, 2000, False), (pitch, x, 1000, 2000, True),
                                          (thr, z, 0, 1000, False), (yaw, r, 1000, 2000, False)):
            if v == INT16_MAX:
                self._set(ch, 0, t)
                continue
            v = -v if rev else v
            lo, hi = self.cfg.mins[ch], self.cfg.maxs[ch]
            self._set(ch, int(lo + (hi - lo) * (v + offset) / scale), t)

    def _set(self, i: int, pwm: int, t: float) -> None:
        had = self._ovr[i] != 0
        self._ovr[i] = pwm
        self._ovr_t[i] = t
        self._n_ovr += (pwm != 0) - had
        self._dirty = True
        if pwm:
            self._next_expiry()

    def _next_expiry(self) -> None:
        ot = self.cfg.override_time_s
        if ot < 0 or self._n_ovr == 0:
            self._expiry = math.inf
            return
        self._expiry = min(tt for v, tt in zip(self._ovr, self._ovr_t) if v) + ot

    # -- the step ---------------------------------------------------------------------------
    def update(self, t: float):
        """At sim time t -> (PilotInput or None if unchanged, the Mode the switch moved
        to or None)."""
        self.t = t
        if t > self._expiry:
            ot = self.cfg.override_time_s
            for i, (v, tt) in enumerate(zip(self._ovr, self._ovr_t)):
                if v and t - tt > ot:
                    self._ovr[i] = 0
                    self._n_ovr -= 1
            self._next_expiry()
            self._dirty = True
        if not self._dirty:
            return None, None
        self._dirty = False
        radio = self._radio()
        ch = self.channels = [o if o else r for o, r in zip(self._ovr, radio)]
        c = self.cfg
        ri, pi, ti, yi = (k - 1 for k in c.rcmap)

        def ang(i):
            return stick_angle(ch[i], c.mins[i], c.maxs[i], c.trims[i], c.dzs[i], c.reversed[i])
        live = any(self._ovr[i] for i in (ri, pi, ti, yi))
        # pitch: a low PWM is the stick forward, the nose down (ArduCopter's channel_pitch)
        p = PilotInput(ang(ri), -ang(pi), stick_range(ch[ti], c.mins[ti], c.maxs[ti], c.dzs[ti], c.reversed[ti]),
                       ang(yi), live)
        new = None
        if p != self.pilot:
            self.pilot = new = p
        return new, self._mode_switch(ch)

    def _mode_switch(self, ch):
        n = self.cfg.fltmode_ch
        if not 1 <= n <= N_CHANNELS:
            return None
        pos = switch_position(ch[n - 1])
        if pos is None or pos == self._switch:
            return None
        first = self._switch is None
        self._switch = pos
        # the position at start is where the switch is, not a move (uqh boots in STABILIZE)
        return None if first else self.cfg.fltmodes[pos]

    def effective(self) -> tuple:
        """The channels now: the overrides over the transmitter (as update will see them)."""
        return tuple(o if o else r for o, r in zip(self._ovr, self._radio()))

    def live_channels(self) -> int:
        """How many channels a ground station overrides now."""
        return self._n_ovr
