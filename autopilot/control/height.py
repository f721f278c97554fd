"""Height control (docs/paper.md §4): PID on z (Eq. 14), the derivative on the climb
rate relative to its target, plus the hover feed-forward m g / (cos theta cos phi).

Bounded (docs/paper.md §9): Eq. 14's P and D terms together are kd (vz_d + kp/kd e - vz),
a climb rate asked of the vehicle; that rate is limited to climb_max / descent_max and
the resulting vertical acceleration to accel_max, so that no height error, however
large, can ask for a free fall or for all the rotors' thrust (which would leave none
for the attitude). Within the limits the law is Eq. 14 exactly, term for term."""
from __future__ import annotations

import math

from ..common.frames import GRAVITY_MPS2


class HeightPID:
    def __init__(self, kp, ki, kd, imax_N, mass_kg, climb_max_mps=3.5, descent_max_mps=3.5,
                 accel_max_mps2=0.5 * GRAVITY_MPS2):
        self.configure(kp, ki, kd, imax_N, mass_kg, climb_max_mps, descent_max_mps, accel_max_mps2)
        self.z_int = 0.0

    def configure(self, kp, ki, kd, imax_N, mass_kg, climb_max_mps=3.5, descent_max_mps=3.5,
                  accel_max_mps2=0.5 * GRAVITY_MPS2):
        self.kp, self.ki, self.kd, self.imax = kp, ki, kd, imax_N
        self.weight = mass_kg * GRAVITY_MPS2
        self.v_up, self.v_dn = climb_max_mps, descent_max_mps
        self.f_max = mass_kg * accel_max_mps2            # the P+D force's bound (N)
        self.kpv = kp / kd if kd > 0.0 else math.inf      # rate asked per metre of error

    def reset(self):
        self.z_int = 0.0

    def thrust(self, dt: float, z_d: float, vz_d: float, z: float, vz: float, theta: float, phi: float) -> float:
        """-> the collective thrust uz (N)."""
        e = z_d - z
        f = self.kp * e + self.kd * (vz_d - vz)          # Eq. 14's P and D terms
        fm = self.f_max
        v = vz_d + self.kpv * e
        bounded = v > self.v_up or v < -self.v_dn or f > fm or f < -fm
        if not bounded:
            # (no integration while bounded: the error a bound lets grow would wind the
            # integrator up and overshoot once the bound lets go)
            self.z_int += self.ki * e * dt
            if self.z_int > self.imax:
                self.z_int = self.imax
            elif self.z_int < -self.imax:
                self.z_int = -self.imax
        ct = math.cos(theta) * math.cos(phi)
        ct = ct if ct > 0.5 else 0.5
        if bounded:
            v = self.v_up if v > self.v_up else (-self.v_dn if v < -self.v_dn else v)
            f = self.kd * (v - vz)
            f = fm if f > fm else (-fm if f < -fm else f)
            return (self.weight + f + self.z_int) / ct
        return (self.weight + self.kp * e + self.z_int + self.kd * (vz_d - vz)) / ct
