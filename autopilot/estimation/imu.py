"""The inertial figures telemetry reports (docs/architecture.md, estimation): ArduPilot's
vibration metric and, until the simulator sends ImuSample, the specific force, vibration
and constant-velocity residuals derived from the measurement stream."""
from __future__ import annotations

import math

from ..common.frames import GRAVITY_MPS2, enu_to_ned, yaw_enu_to_ned


def _finite(*vals) -> bool:
    return all(math.isfinite(v) for v in vals)


def _yaw(psi: float) -> float:
    """The paper's yaw -> MAVLink yaw; NaN when it is not a number."""
    return yaw_enu_to_ned(psi) if math.isfinite(psi) else math.nan


def world_to_body(v, roll: float, pitch: float, yaw: float):
    """A NED vector in the body frame (x forward, y right, z down), ZYX angles (NaN
    components when an angle is not a number)."""
    if not _finite(roll, pitch, yaw):
        return math.nan, math.nan, math.nan
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    x, y, z = v
    # R^T with R = Rz(yaw) Ry(pitch) Rx(roll)
    bx = cp * cy * x + cp * sy * y - sp * z
    by = (sr * sp * cy - cr * sy) * x + (sr * sp * sy + cr * cy) * y + sr * cp * z
    bz = (cr * sp * cy + sr * sy) * x + (cr * sp * sy - sr * cy) * y + cr * cp * z
    return bx, by, bz



class VibeMeter:
    """ArduPilot's vibration metric: per body axis, the RMS of the acceleration about
    its slow average (the high-passed signal), averaged over TAU_S."""

    TAU_S = 1.0

    def __init__(self):
        self.t = None
        self.slow = [0.0, 0.0, 0.0]
        self.ms = [0.0, 0.0, 0.0]

    def update(self, t: float, acc) -> None:
        if not all(math.isfinite(a) for a in acc) or not math.isfinite(t):
            return
        if self.t is None:
            self.slow = list(acc)
        elif t > self.t:
            k = (t - self.t) / (self.TAU_S + t - self.t)
            for i, a in enumerate(acc):
                self.slow[i] += k * (a - self.slow[i])
                hp = a - self.slow[i]
                self.ms[i] += k * (hp * hp - self.ms[i])
            if not _finite(*self.slow, *self.ms):
                self.__init__()
                return
        self.t = t

    def value(self):
        return [math.sqrt(max(v, 0.0)) for v in self.ms]


class ImuEstimate:
    """Inertial data derived from the measurement stream, for the IMU, pressure and
    vibration messages until the simulator sends ImuSample (flight.imu): the specific
    force from the velocity change (low-passed), body rates from the Euler rates, the
    vibration metric as ArduPilot's (RMS of the high-passed acceleration), and residuals
    of a constant-velocity prediction for EKF_STATUS_REPORT's test ratios."""

    TAU_ACC_S = 0.02      # low-pass of the differentiated velocity
    TAU_VIBE_S = 1.0      # averaging of the vibration and residual figures
    PERIOD_S = 0.02       # updated at 50 Hz of sim time at most (it costs the lockstep)

    def __init__(self):
        self.t = None
        self.v = (0.0, 0.0, 0.0)
        self.p = (0.0, 0.0, 0.0)
        self.psi = 0.0
        self.acc = (0.0, 0.0, 0.0)          # NED, m/s^2 (kinematic acceleration)
        self.acc_slow = (0.0, 0.0, 0.0)
        self.vibe = VibeMeter()
        self.pos_res2 = self.vel_res2 = self.yaw_res2 = 0.0
        self.samples = 0

    def update(self, m) -> None:
        t = self.t
        if t is not None and t <= m.t < t + self.PERIOD_S - 1e-9:
            return
        if not math.isfinite(m.t + m.x + m.y + m.z + m.vx + m.vy + m.vz + m.psi):
            return
        v = enu_to_ned(m.vx, m.vy, m.vz)
        p = enu_to_ned(m.x, m.y, m.z)
        if self.t is not None and m.t > self.t:
            dt = m.t - self.t
            raw = tuple((a - b) / dt for a, b in zip(v, self.v))
            k = dt / (self.TAU_ACC_S + dt)
            self.acc = tuple(a + k * (r - a) for a, r in zip(self.acc, raw))
            ks = dt / (self.TAU_VIBE_S + dt)
            self.acc_slow = tuple(a + ks * (r - a) for a, r in zip(self.acc_slow, self.acc))
            self.vibe.update(m.t, self.specific_force_body(m))
            pred = tuple(a + b * dt for a, b in zip(self.p, self.v))
            self.pos_res2 += ks * (sum((a - b) * (a - b) for a, b in zip(p, pred)) - self.pos_res2)
            self.vel_res2 += ks * (sum((a - b - c * dt) * (a - b - c * dt) for a, b, c in zip(v, self.v, self.acc_slow))
                                   - self.vel_res2)
            dyaw = math.remainder(m.psi - self.psi - m.psi_rate * dt, 2 * math.pi) if math.isfinite(m.psi_rate) else 0.0
            self.yaw_res2 += ks * (dyaw * dyaw - self.yaw_res2)
            self.samples += 1
            if not _finite(self.pos_res2, self.vel_res2, self.yaw_res2, *self.acc, *self.acc_slow):
                self.__init__()             # overflowed on absurd values: start again
                return
        self.t, self.v, self.p, self.psi = m.t, v, p, m.psi

    def specific_force_body(self, m):
        """What an accelerometer reads (m/s^2, body frame): acceleration minus gravity."""
        ax, ay, az = self.acc
        return world_to_body((ax, ay, az - GRAVITY_MPS2), m.phi, -m.theta, _yaw(m.psi))
