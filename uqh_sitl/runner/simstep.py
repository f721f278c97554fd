"""What the simulator measures and sends at each exchange step (docs/contract.md §3),
in one place for the simulator process, `uqh-sitl run` and the in-memory test vehicle,
so that all three fly the same: noisy position, velocity and attitude (sensors.py), the
IMU and barometer, the battery (battery.py), and the injected loss of the position."""
from __future__ import annotations

import math
import os
import random
import struct
import warnings

from autopilot.common import frames
from autopilot.mavlink import simlink
from autopilot.mavlink.simlink import BATTERY_PERIOD_US, ID_ATT, ID_BATT, ID_HIL_SENSOR, ID_LPN, att_fields, \
    battery_fields, lpn_att_values, lpn_fields

from ..model.battery import Battery
from ..world.sensors import Imu, Sensors


def exchange_period_us(exchange_hz: float) -> int:
    """The exchange period, a whole number of microseconds (docs/contract.md §3), or
    ValueError naming the rate."""
    if isinstance(exchange_hz, bool) or not isinstance(exchange_hz, (int, float)) or \
            not (math.isfinite(exchange_hz) and 0 < exchange_hz <= 1e6):
        raise ValueError(f"--exchange-hz: {exchange_hz!r} is not a rate in (0, 1000000] Hz")
    period = 1e6 / exchange_hz
    dt_us = round(period)
    if dt_us <= 0 or abs(period - dt_us) > 1e-6:
        raise ValueError(f"--exchange-hz: {exchange_hz:g} Hz is not a whole number of microseconds per step "
                         f"(1e6 / {exchange_hz:g} = {period:.4f}); e.g. 200, 250, 400, 500 or 1000")
    return int(dt_us)


class SimSensors:
    def __init__(self, vehicle, dt_us: int, noise: dict | None = None, seed: int = 0, home_alt_m: float = 0.0,
                 charge_pct: float = 100.0, drain: float = 1.0, position_lost_at: float | None = None,
                 position_lost_for: float = math.inf):
        self.dt_us = int(dt_us)
        self.sensors = Sensors(noise, seed)
        self.imu = Imu(home_alt_m, vehicle.g_mps2)
        self.battery = Battery(vehicle, charge_pct, drain)
        self._work = None              # (t, plant.rotor_work) at the last battery update
        # the position is lost on [lost_from_us, lost_to_us)
        if position_lost_at is None:
            self.lost_from_us = self.lost_to_us = None
        else:
            self.lost_from_us = int(round(position_lost_at * 1e6))
            self.lost_to_us = math.inf if math.isinf(position_lost_for) else \
                self.lost_from_us + int(round(position_lost_for * 1e6))

    @classmethod
    def for_scenario(cls, scn, vehicle, dt_us: int, seed: int = 0, **override):
        kw = dict(noise=scn.noise, seed=seed, home_alt_m=scn.home[2], charge_pct=scn.battery_charge_pct,
                  drain=scn.battery_drain, position_lost_at=scn.position_lost_at,
                  position_lost_for=scn.position_lost_for)
        kw.update({k: v for k, v in override.items() if v is not None})
        return cls(vehicle, dt_us, **kw)

    def position_ok(self, t_us: int) -> bool:
        return self.lost_from_us is None or not self.lost_from_us <= t_us < self.lost_to_us

    def step(self, plant, k: int, imu: bool = True) -> list:
        """[(msgid, fields)] of step k (time k * dt), the plant being at that time. The
        battery is updated and reported every 100 ms of sim time. imu=False leaves
        HIL_SENSOR out except while the position is lost, where the autopilot's
        prediction needs it (`uqh-sitl run`, which has no telemetry to fill)."""
        t_us = k * self.dt_us
        t = t_us / 1e6
        m = self.sensors.measure(plant.s, t)
        pos = self.lost_from_us is None or not self.lost_from_us <= t_us < self.lost_to_us
        # the order of autopilot/mavlink/simlink.py step_fields
        out = [(ID_HIL_SENSOR, self.imu.hil_sensor_fields(plant, t_us))] if imu or not pos else []
        if pos:
            out.append((ID_LPN, lpn_fields(t_us, m)))
        out.append((ID_ATT, att_fields(t_us, m)))
        if t_us % BATTERY_PERIOD_US < self.dt_us:
            out.append((ID_BATT, battery_fields(self.battery_at(plant, t), self.battery.energy_j)))
        return out

    def position_enu(self, plant, k: int, sv=None):
        """The usual step of `uqh-sitl run` (position, attitude, no battery, imu=False):
        the measured ENU values (Sensors.values), or None when step k is not one (then
        step(): nothing has been drawn). sv: plant.s as a list of floats, when the
        caller has it."""
        t_us = k * self.dt_us
        if t_us % BATTERY_PERIOD_US < self.dt_us:
            return None
        lost = self.lost_from_us       # (position_ok written out: one call less per step)
        if lost is not None and lost <= t_us < self.lost_to_us:
            return None
        return self.sensors.values(plant.s.tolist() if sv is None else sv)

    def position_values(self, plant, k: int, sv=None):
        """position_enu as the messages' fields (lpn_att_values), or None."""
        v = self.position_enu(plant, k, sv)
        return None if v is None else lpn_att_values(k * self.dt_us, *v)

    def battery_at(self, plant, t: float):
        """Update the pack with the rotors' mean power since the last update (at the
        first, their power now) -> BatteryState."""
        w = plant.rotor_work
        if self._work is None or t <= self._work[0]:
            p = self.battery.power_w(plant.s[12:16].tolist())
        else:
            p = self.battery.mean_power_w(w - self._work[1], t - self._work[0])
        self._work = (t, w)
        return self.battery.update(t, p)


# -- the usual step through the link, compiled --------------------------------------------
LINK_REJECTED, LINK_OK, LINK_INTERPRETED = 0, 1, 2
_NOTHING = (0.0,) * 12


def link_reference(values):
    """What the autopilot decodes of the usual step with these measured ENU values
    (lpn_att_values, the float32 wire, measurement_from_lpn_att): (LINK_OK, 12 values),
    (LINK_REJECTED, ...) when the step is rejected, (LINK_INTERPRETED, ...) when the
    interpreted path raises (a non-finite heading: wrap_pi's math domain error). The
    definition link_kernel is checked against."""
    try:
        w = simlink.wire_lpn_att_values(lpn_att_values(0, *values))
    except ValueError:
        return (LINK_INTERPRETED,) + _NOTHING
    if w is None:       # a value beyond float32: clamped, then out of every range
        return (LINK_REJECTED,) + _NOTHING
    m = simlink.measurement_from_lpn_att(w, 0.0)
    if m is None:
        return (LINK_REJECTED,) + _NOTHING
    return (LINK_OK, m.x, m.y, m.z, m.vx, m.vy, m.vz, m.phi, m.theta, m.psi, m.phi_rate, m.theta_rate, m.psi_rate)


try:  # pragma: no cover - exercised by whichever branch the machine has
    if os.environ.get("UQH_NO_NUMBA"):
        raise ImportError
    import numpy as np
    from numba import njit
    from numba.extending import overload, register_jitable
except ImportError:  # pragma: no cover
    njit = None

if njit is not None:
    @overload(math.fmod)
    def _fmod(a, b):      # (numba has np.fmod, not math.fmod; fmod is exact, so the same)
        return lambda a, b: np.fmod(a, b)

    for _fn in (frames.wrap_pi, frames.yaw_enu_to_ned, frames.yaw_ned_to_enu):
        register_jitable(_fn)
    _jit = njit(cache=True, fastmath=False)
    # the conversions compiled from common/frames.py's source
    _e2n, _n2e = _jit(frames.enu_to_ned), _jit(frames.ned_to_enu)
    _a2n, _a2e = _jit(frames.attitude_enu_to_ned), _jit(frames.attitude_ned_to_enu)
    _r2n, _r2e = _jit(frames.rates_enu_to_ned), _jit(frames.rates_ned_to_enu)
    _H, _V, _W = simlink.POS_H_MAX_M, simlink.POS_V_MAX_M, simlink.VEL_MAX_MPS
    _A, _R = simlink.ANGLE_MAX_RAD, simlink.RATE_MAX_RADPS
    _f32 = np.float32

    @_jit
    def _link_kernel(x, y, z, vx, vy, vz, phi, theta, psi, phi_rate, theta_rate, psi_rate):
        if math.isinf(psi):             # the interpreted path raises (math.fmod): let it
            return 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        a, b, c = _e2n(x, y, z)
        xn, ye, zd = float(_f32(a)), float(_f32(b)), float(_f32(c))
        a, b, c = _e2n(vx, vy, vz)
        vxn, vye, vzd = float(_f32(a)), float(_f32(b)), float(_f32(c))
        a, b, c = _a2n(phi, theta, psi)
        roll, pitch, yaw = float(_f32(a)), float(_f32(b)), float(_f32(c))
        a, b, c = _r2n(phi_rate, theta_rate, psi_rate)
        rr, pr, yr = float(_f32(a)), float(_f32(b)), float(_f32(c))
        # beyond float32 the wire clamps, then the range check rejects: inf is rejected too
        H, V, W, A, R = _H, _V, _W, _A, _R
        if not (-H < xn < H and -H < ye < H and -V < zd < V and -W < vxn < W and -W < vye < W and -W < vzd < W
                and -A < roll < A and -A < pitch < A and -A < yaw < A and -R < rr < R and -R < pr < R
                and -R < yr < R):
            return 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        x, y, z = _n2e(xn, ye, zd)
        vx, vy, vz = _n2e(vxn, vye, vzd)
        phi, theta, psi = _a2e(roll, pitch, yaw)
        a, b, c = _r2e(rr, pr, yr)
        return 1, x, y, z, vx, vy, vz, phi, theta, psi, a, b, c


def _compile_link_kernel():
    """link_reference compiled by numba (~1.5 us less per step than the interpreted
    path): the frame conversions of common/frames.py compiled from their source, the
    float32 rounding of the wire, the range checks of simlink. None without numba
    (UQH_NO_NUMBA=1), or when the compiled kernel does not reproduce link_reference on
    link_check_values (numba's cache of the kernel does not follow changes in
    frames.py or simlink.py: then it is compiled afresh and checked again)."""
    if njit is None:
        return None
    if _link_kernel_ok(_link_kernel):
        return _link_kernel
    _link_kernel.recompile()
    if _link_kernel_ok(_link_kernel):
        return _link_kernel
    warnings.warn("uqh-sitl run: the compiled sim link differs from the interpreted one; using the interpreted "
                  "(same flight, slower)", RuntimeWarning, stacklevel=2)
    return None


def link_check_values():
    """Inputs link_kernel must reproduce link_reference on: each range's limits from
    inside and outside, yaw across +-pi, non-finite values, float32 overflow, and
    seeded random states."""
    base = [1.0, -2.0, 3.0, 0.5, -0.25, 0.125, 0.02, -0.03, 0.3, 0.01, -0.02, 0.03]
    limits = [simlink.POS_H_MAX_M] * 2 + [simlink.POS_V_MAX_M] + [simlink.VEL_MAX_MPS] * 3 + \
        [simlink.ANGLE_MAX_RAD] * 3 + [simlink.RATE_MAX_RADPS] * 3
    out = [tuple(base)]
    for i, lim in enumerate(limits):
        for v in (lim * 0.999999, lim, lim * 1.000001, 1e39, math.inf, math.nan, 3.0, math.pi / 2.0 + math.pi):
            for sign in (1.0, -1.0):
                row = list(base)
                row[i] = sign * v
                out.append(tuple(row))
    rng = random.Random(20261215)
    for _ in range(200):
        out.append(tuple(rng.gauss(0.0, 1.0) * rng.choice((0.01, 1.0, 10.0, 1e3, 1e5)) for _ in range(12)))
    return out


def _link_kernel_ok(kernel) -> bool:
    def same(a, b):     # bit for bit: the sign of zero counts, NaN equals NaN
        return a[0] == b[0] and all(struct.pack("<d", x) == struct.pack("<d", y) or (x != x and y != y)
                                    for x, y in zip(a[1:], b[1:]))
    return all(same(kernel(*v), link_reference(v)) for v in link_check_values())


_KERNEL = []


def link_kernel():
    """The compiled link_reference (numba), or None; compiled (or loaded from numba's
    cache) at the first call."""
    if not _KERNEL:
        _KERNEL.append(_compile_link_kernel())
    return _KERNEL[0]
