"""EKF on x = [Uf, dpsi] (paper Eq. 9-12), with filterpy's ExtendedKalmanFilter.

Process model: random walk (F = I, small Q). Measurement: the velocity resolved in
the leg's frame, z = [v_along, v_cross] = [U cos dpsi, U sin dpsi] (v_cross > 0 to the
right of travel, so eps' = v_cross). dpsi is then the course error, which is what
really moves eps, with sideslip and wind included (docs/paper.md §2).
"""
from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from ..common.frames import wrap_pi


def _hx(x):
    U, d = x[0, 0], x[1, 0]
    return np.array([[U * math.cos(d)], [U * math.sin(d)]])


def _H(x):
    U, d = x[0, 0], x[1, 0]
    c, s = math.cos(d), math.sin(d)
    return np.array([[c, -U * s], [s, U * c]])


class CrossTrackEKF:
    def __init__(self, q_u: float, q_dpsi: float, r_vel: float):
        self.kf = ExtendedKalmanFilter(dim_x=2, dim_z=2)
        self.kf.F = np.eye(2)
        self.kf.P = np.diag([25.0, 1.0])
        self.initialised = False
        self.tune(q_u, q_dpsi, r_vel)

    def tune(self, q_u: float, q_dpsi: float, r_vel: float) -> None:
        self.kf.Q = np.diag([q_u * q_u, q_dpsi * q_dpsi])
        self.kf.R = np.eye(2) * (r_vel * r_vel)

    @property
    def Uf(self) -> float:
        return float(self.kf.x[0, 0])

    @property
    def dpsi(self) -> float:
        return float(self.kf.x[1, 0])

    def rebase(self, d_psi_p: float) -> None:
        """The leg changed: psi_p moved by d_psi_p, so dpsi = psi_p - course does too."""
        self.kf.x[1, 0] = wrap_pi(self.kf.x[1, 0] + d_psi_p)

    def update(self, v_along: float, v_cross: float) -> None:
        if not self.initialised:
            U = math.hypot(v_along, v_cross)
            self.kf.x = np.array([[U], [math.atan2(v_cross, v_along)]])
            self.initialised = True
            return
        self.kf.predict()
        self.kf.update(np.array([[v_along], [v_cross]]), _H, _hx)
        # keep the representation unique: U >= 0, dpsi in (-pi, pi]
        if self.kf.x[0, 0] < 0.0:
            self.kf.x[0, 0] = -self.kf.x[0, 0]
            self.kf.x[1, 0] += math.pi
        self.kf.x[1, 0] = wrap_pi(self.kf.x[1, 0])
