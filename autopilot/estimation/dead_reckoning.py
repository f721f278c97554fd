"""Dead reckoning while the position stream is lost (Measurement.pos_valid False).

The attitude and rates are still measured; position and velocity are predicted from
the last valid fix with the paper's translational dynamics (Eq. 1, drag neglected):
the collective thrust the mixer commanded (sum of the four PWM commands times
Km * uc_max) through the rotors' first-order lag (Eq. 3, omega_m), along the body z
axis tilted by the measured attitude, minus gravity. The guidance and control then keep flying on this estimate
(a position hold brakes the vehicle to a stop instead of letting it drift at the speed
it had), and the EKF failsafe lands on it (docs/contract.md, failsafes).

The estimate's error grows with the thrust model's error (mass, Km, omega_m, drag
neglected): a few centimetres per second in the tests, which is why a landing on a
dead-reckoned height still sets its height floor well below the ground.
"""
from __future__ import annotations

import math

from ..common.frames import GRAVITY_MPS2
from ..common.messages import Measurement


ROTOR_BANDWIDTH_RADPS = 15.0   # omega_m of Eq. 3 (the Qball-X4's, docs/paper.md §1)


class DeadReckoning:
    def __init__(self, mass_kg: float = 1.4, thrust_per_pwm_N: float = 6.0):
        self.mass_kg = mass_kg
        self.thrust_per_pwm_N = thrust_per_pwm_N   # Km * uc_max: one rotor at full command
        self.est = Measurement(pos_valid=False)
        self.have_fix = False
        self.active = False          # predicting now
        self._fix = None             # (x, y, z, vx, vy, vz, t) of the last valid measurement
        self.since_t = None          # when the position was lost (s)
        self._uz_cmd = 0.0           # the collective thrust last commanded (N)
        self._uz = 0.0               # ... as the rotors give it (the lag of Eq. 3)
        self._t = None

    def configure(self, mass_kg: float, thrust_per_pwm_N: float) -> None:
        self.mass_kg = mass_kg
        self.thrust_per_pwm_N = thrust_per_pwm_N

    def update(self, m) -> Measurement:
        """A measurement in -> the one the flight stack flies on (m itself when valid)."""
        e = self.est
        t = m.t
        dt = t - self._t if self._t is not None else 0.0
        self._t = t
        if dt > 0.0:    # the rotors follow the last command (Eq. 3), valid position or not
            g = ROTOR_BANDWIDTH_RADPS * dt
            self._uz += (1.0 if 1.0 < g else g) * (self._uz_cmd - self._uz)   # min(g, 1.0)
        if m.pos_valid:
            # the fix, copied into the estimate only when the position is lost (250 Hz)
            self._fix = (m.x, m.y, m.z, m.vx, m.vy, m.vz, t)
            if self.active or not self.have_fix:
                self.have_fix = True
                self.active = False
                self.since_t = None
            return m
        if not self.active:
            self.active = True
            self.since_t = m.t
            if not self.have_fix:       # never had a position: start where the fields say
                e.x, e.y, e.z, e.vx, e.vy, e.vz = m.x, m.y, m.z, 0.0, 0.0, 0.0
                e.t = m.t
            else:                       # from the last fix
                e.x, e.y, e.z, e.vx, e.vy, e.vz, e.t = self._fix
        dt = m.t - e.t
        e.t = m.t
        if dt > 0.0:
            ax, ay, az = self.accel(m.phi, m.theta, m.psi)
            # semi-implicit Euler at the exchange rate (4 ms): plenty for a landing
            e.vx += ax * dt
            e.vy += ay * dt
            e.vz += az * dt
            e.x += e.vx * dt
            e.y += e.vy * dt
            e.z += e.vz * dt
        e.phi, e.theta, e.psi = m.phi, m.theta, m.psi
        e.phi_rate, e.theta_rate, e.psi_rate = m.phi_rate, m.theta_rate, m.psi_rate
        e.pos_valid = False
        return e

    def set_thrust(self, pwm) -> None:
        """The PWM commands just sent (0..1 of uc_max): the rotors' input until the next."""
        # min(max(c, 0.0), 1.0) of each, as conditional expressions (the same floats, NaN
        # included): this runs at every step
        a, b, c, d = pwm
        a = 0.0 if 0.0 > a else a
        b = 0.0 if 0.0 > b else b
        c = 0.0 if 0.0 > c else c
        d = 0.0 if 0.0 > d else d
        self._uz_cmd = ((1.0 if 1.0 < a else a) + (1.0 if 1.0 < b else b) + (1.0 if 1.0 < c else c) +
                        (1.0 if 1.0 < d else d)) * self.thrust_per_pwm_N

    def accel(self, phi: float, theta: float, psi: float):
        """Eq. 1 without drag: (ax, ay, az) ENU in m/s^2 for the last commanded thrust."""
        k = self._uz / self.mass_kg
        sps, cps = math.sin(psi), math.cos(psi)
        sph, cph = math.sin(phi), math.cos(phi)
        sth, cth = math.sin(theta), math.cos(theta)
        return ((sps * sph + cps * sth * cph) * k,
                (sps * sth * cph - cps * sph) * k,
                cth * cph * k - GRAVITY_MPS2)
