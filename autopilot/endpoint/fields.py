"""Message-field helpers of the telemetry builders: every integer through `_i` (clamped
to its field's type), angles and positions that are not numbers as NaN, and the
attitude conversions the MAVLink fields need."""
from __future__ import annotations

import math

from ..common.frames import yaw_enu_to_ned
from ..mavlink.wire import clamp_int


# the earth field the magnetometer fields model (no magnetometer is simulated): NED
# milligauss, about central Europe's
MAG_NED_MGAUSS = (220.0, 5.0, 420.0)
ISA_P0_PA, ISA_T0_C = 101325.0, 15.0

I16, U16, I32, U32 = (-32768, 32767), (0, 65535), (-2 ** 31, 2 ** 31 - 1), (0, 2 ** 32 - 1)


def _i(v, rng=I32) -> int:
    return clamp_int(v, *rng)


def _f(v: float) -> float:
    """A float for a message field: anything that is not a number becomes NaN."""
    try:
        return float(v)
    except (TypeError, ValueError, OverflowError):
        return math.nan


def _yaw(psi: float) -> float:
    """The paper's yaw -> MAVLink yaw; NaN when it is not a number (the frames helper
    needs a finite angle)."""
    return yaw_enu_to_ned(psi) if math.isfinite(psi) else math.nan


def _att(phi: float, theta: float, psi: float):
    return phi, -theta, _yaw(psi)


def _latlon(origin, x: float, y: float):
    if math.isfinite(x) and math.isfinite(y):
        return origin.to_latlon(x, y)
    return math.nan, math.nan


def _finite(*vals) -> bool:
    return all(math.isfinite(v) for v in vals)


def _deg7(v: float) -> int:
    return clamp_int(round(v * 1e7) if math.isfinite(v) else v, *I32)


def euler_to_quat(roll: float, pitch: float, yaw: float):
    """NED Euler angles (ZYX) -> quaternion (w, x, y, z); identity when not numbers."""
    if not _finite(roll, pitch, yaw):
        return 1.0, 0.0, 0.0, 0.0
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def euler_rates_to_body(roll: float, pitch: float, droll: float, dpitch: float, dyaw: float):
    """NED Euler-angle rates -> body rates (p, q, r)."""
    if not _finite(roll, pitch):
        return math.nan, math.nan, math.nan
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    return droll - dyaw * sp, dpitch * cr + dyaw * cp * sr, dyaw * cp * cr - dpitch * sr


def isa_pressure_pa(alt_amsl_m: float) -> float:
    """The ICAO standard atmosphere's static pressure at an altitude (troposphere)."""
    h = min(max(alt_amsl_m, -1000.0), 11000.0)
    return ISA_P0_PA * (1.0 - 2.25577e-5 * h) ** 5.25588


def _round(v):
    return round(v) if isinstance(v, float) and math.isfinite(v) else v


def ms_of(t_s: float) -> int:
    """time_boot_ms of a sim time."""
    return _i(t_s * 1000, U32) if math.isfinite(t_s) else 0


def us_of(t_s: float) -> int:
    """time_usec of a sim time."""
    return clamp_int(t_s * 1e6, 0, 2 ** 64 - 1) if math.isfinite(t_s) else 0


class MessageBuilder:
    """What the telemetry builders read: the server `vs` (measurement, origin, sim time,
    parameter table) and the flight stack's published status, nothing else."""

    def __init__(self, vs):
        self.vs = vs

    def _st(self):
        """The flight stack's status (flight.py FlightStatus)."""
        return self.vs.flight.status()

    def _ms(self) -> int:
        return ms_of(self.vs.t_sim)

    def _us(self) -> int:
        return us_of(self.vs.t_sim)
