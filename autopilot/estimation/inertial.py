"""The IMU integration that bridges a step without a position (docs/contract.md §3):
velocity and position integrated (trapezoid) from the last measurement with the IMU's
specific force turned to ENU by the measured attitude, plus gravity. The sim-link codec
(mavlink/simlink.py StepDecoder) calls it; the bounds of what it hands out stay the
codec's."""
from __future__ import annotations

from ..common.frames import body_frd_to_enu


def integrate_imu(prev, m, acc_prev, imu, dt: float, g_mps2: float) -> tuple:
    """m (a Measurement with the attitude of this step) gets the velocity and position
    integrated from prev over dt with the ImuSample imu; acc_prev is the ENU acceleration
    of the previous prediction (None: this is the first, the trapezoid uses this one's
    twice). -> this step's ENU acceleration (m/s^2), for the next call."""
    e, n, u = body_frd_to_enu(m.phi, m.theta, m.psi, imu.ax_mps2, imu.ay_mps2, imu.az_mps2)
    acc = (e, n, u - g_mps2)
    a0 = acc_prev or acc
    m.vx = prev.vx + 0.5 * (a0[0] + acc[0]) * dt
    m.vy = prev.vy + 0.5 * (a0[1] + acc[1]) * dt
    m.vz = prev.vz + 0.5 * (a0[2] + acc[2]) * dt
    m.x = prev.x + 0.5 * (prev.vx + m.vx) * dt
    m.y = prev.y + 0.5 * (prev.vy + m.vy) * dt
    m.z = prev.z + 0.5 * (prev.vz + m.vz) * dt
    return acc
