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
        # the measurement, written in place at each update (filterpy keeps a deepcopy of it)
        self._z = np.zeros((2, 1))
        self.Uf = 0.0          # the state as floats, read twice per update by the follower
        self.dpsi = 0.0
        self.tune(q_u, q_dpsi, r_vel)

    def tune(self, q_u: float, q_dpsi: float, r_vel: float) -> None:
        self.kf.Q = np.diag([q_u * q_u, q_dpsi * q_dpsi])
        self.kf.R = np.eye(2) * (r_vel * r_vel)

    def rebase(self, d_psi_p: float) -> None:
        """The leg changed: psi_p moved by d_psi_p, so dpsi = psi_p - course does too."""
        x = self.kf.x
        x[1, 0] = wrap_pi(x[1, 0] + d_psi_p)
        self.dpsi = float(x[1, 0])

    def update(self, v_along: float, v_cross: float) -> None:
        kf = self.kf
        if not self.initialised:
            U = math.hypot(v_along, v_cross)
            kf.x = np.array([[U], [math.atan2(v_cross, v_along)]])
            self.initialised = True
            self.Uf, self.dpsi = float(kf.x[0, 0]), float(kf.x[1, 0])
            return
        kf.predict()
        z = self._z
        z[0, 0] = v_along
        z[1, 0] = v_cross
        kf.update(z, _H, _hx)
        # keep the representation unique: U >= 0, dpsi in (-pi, pi]
        x = kf.x
        U = float(x[0, 0])
        if U < 0.0:
            U = -U
            x[0, 0] = U
            x[1, 0] += math.pi
        x[1, 0] = d = wrap_pi(x[1, 0])
        self.Uf = U
        self.dpsi = float(d)
