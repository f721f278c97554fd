"""Motion control: targets in, four PWM commands out.

    velocity target + heading  --velocity loop-->  theta_d, phi_d, psi_d
    height target              --PID Eq. 14----->  uz (+ hover feed-forward)
    attitude targets           --fuzzy-PD Eq. 15-17-->  u_theta, u_phi, u_psi
    (uz, u_theta, u_phi, u_psi) --inverse Eq. 2, Eq. 3-->  uc1..uc4 / uc_max

Plain floats throughout: this runs at 250 Hz.
"""
from __future__ import annotations

import math

from uqh_sitl.vehicle import unmix

from .frames import wrap_pi

# Zhao, Tomizuka & Isaka (1993) rule tables; rows e NB..PB, columns de NB..PB; B=1, S=0
_KP_RULES = ["BBBBBBB", "SBBBBBS", "SSBBBSS", "SSSBSSS", "SSBBBSS", "SBBBBBS", "BBBBBBB"]
_KD_RULES = ["SSSSSSS", "BBSSSBB", "BBBSBBB", "BBBBBBB", "BBBSBBB", "BBSSSBB", "SSSSSSS"]
KP_TABLE = tuple(tuple(1.0 if c == "B" else 0.0 for c in row) for row in _KP_RULES)
KD_TABLE = tuple(tuple(1.0 if c == "B" else 0.0 for c in row) for row in _KD_RULES)
# per cell (i, j) of the 6x6 grid between set centres: the corner values
# (p00, p01, p10, p11, d00, d01, d10, d11), flat for the 250 Hz loop
_CELLS = tuple(
    (KP_TABLE[i][j], KP_TABLE[i][j + 1], KP_TABLE[i + 1][j], KP_TABLE[i + 1][j + 1],
     KD_TABLE[i][j], KD_TABLE[i][j + 1], KD_TABLE[i + 1][j], KD_TABLE[i + 1][j + 1])
    for i in range(6) for j in range(6))


def fuzzy_gains(e_n: float, de_n: float):
    """(K'p, K'd) in [0, 1] from normalised e and de (clamped to [-1, 1]).

    Seven triangular sets NB..PB centred at -1, -2/3, ..., 1, product inference and
    weighted-average defuzzification with singletons Small = 0, Big = 1. With
    complementary triangles this is exactly bilinear interpolation of the rule table
    between set centres, which is how it is computed (4 rules fire at most)."""
    fe = (e_n + 1.0) * 3.0
    fd = (de_n + 1.0) * 3.0
    fe = 0.0 if fe < 0.0 else (6.0 if fe > 6.0 else fe)
    fd = 0.0 if fd < 0.0 else (6.0 if fd > 6.0 else fd)
    i = int(fe)
    j = int(fd)
    if i > 5:
        i = 5
    if j > 5:
        j = 5
    a = fe - i
    b = fd - j
    p00, p01, p10, p11, d00, d01, d10, d11 = _CELLS[i * 6 + j]
    kp0 = p00 + (p01 - p00) * b
    kd0 = d00 + (d01 - d00) * b
    return (kp0 + (p10 + (p11 - p10) * b - kp0) * a,
            kd0 + (d10 + (d11 - d10) * b - kd0) * a)


class FuzzyPD:
    """Eq. 15 with gains scheduled by Eq. 16-17: u = Kp e + Kd (rate_d - rate), rate_d = 0."""

    def __init__(self, kp_min, kp_max, kd_min, kd_max, e_range, de_range):
        self.configure(kp_min, kp_max, kd_min, kd_max, e_range, de_range)
        self.kp = kp_min
        self.kd = kd_min

    def configure(self, kp_min, kp_max, kd_min, kd_max, e_range, de_range):
        self.kp_min, self.kp_span = kp_min, kp_max - kp_min
        self.kd_min, self.kd_span = kd_min, kd_max - kd_min
        self.e_range = e_range
        self.inv_e = 1.0 / e_range
        self.inv_de = 1.0 / de_range

    def torque(self, e: float, rate: float) -> float:
        # the error is clamped to the fuzzy universe: a large heading step then turns at
        # a bounded rate instead of saturating the rotors
        if e > self.e_range:
            e = self.e_range
        elif e < -self.e_range:
            e = -self.e_range
        kpn, kdn = fuzzy_gains(e * self.inv_e, -rate * self.inv_de)
        self.kp = self.kp_min + self.kp_span * kpn   # Eq. 16
        self.kd = self.kd_min + self.kd_span * kdn
        return self.kp * e - self.kd * rate


class Controller:
    """Velocity/height/attitude loops and the mixer; reads gains from Params."""

    def __init__(self, params):
        self.p = params
        self._version = -1
        self.z_int = 0.0
        self.u_int = 0.0
        self.turn_sign = 0.0
        self.yaw = FuzzyPD(0, 0, 0, 0, 1, 1)
        self.pitch = FuzzyPD(0, 0, 0, 0, 1, 1)
        self.roll = FuzzyPD(0, 0, 0, 0, 1, 1)
        self._refresh()
        self.last = (0.0, 0.0, 0.0, 0.0)  # theta_d, phi_d, psi_d, uz

    def _refresh(self):
        p = self.p
        self._version = p.version
        for pid, pre in ((self.yaw, "YAW"), (self.pitch, "PIT"), (self.roll, "ROL")):
            pid.configure(p[pre + "_KP_MIN"], p[pre + "_KP_MAX"], p[pre + "_KD_MIN"],
                          p[pre + "_KD_MAX"], p[pre + "_E_RNG"], p[pre + "_DE_RNG"])
        self.m = p["VEH_MASS"]
        self.L = p["VEH_ARM_L"]
        self.Cm = p["VEH_CM"]
        self.Km = p["VEH_KM"]
        self.uc_max = p["VEH_UC_MAX"]
        self.u_max = self.Km * self.uc_max
        self.tilt_max = math.radians(p["ANGLE_MAX"])
        self.hgt = (p["HGT_KP"], p["HGT_KI"], p["HGT_KD"], p["HGT_IMAX"])
        self.vel_kp = p["VEL_KP"]
        self.vel_lat_kp = p["VEL_LAT_KP"]
        self.vel_ki = p["VEL_KI"]

    def reset(self):
        self.z_int = 0.0
        self.u_int = 0.0

    def attitude_targets(self, ax_fwd: float, ay_right: float):
        """Horizontal acceleration in the heading frame -> (theta_d, phi_d).
        theta > 0 accelerates along the heading, phi > 0 to its right (Eq. 1)."""
        g = 9.81
        tmax = self.tilt_max
        th = math.atan2(ax_fwd, g)
        ph = math.atan2(ay_right, g)
        return (tmax if th > tmax else (-tmax if th < -tmax else th),
                tmax if ph > tmax else (-tmax if ph < -tmax else ph))

    def cruise_accel(self, dt: float, U_ref: float, psi_d: float, vx: float, vy: float, psi: float):
        """Speed and course loops (PAPER-NOTES 4: speed loop, loop against sideslip).

        The velocity vector is turned towards psi_d at constant speed: a lateral
        acceleration U * VEL_LAT_KP * (psi_d - course), limited by the tilt, and a
        speed loop (P + I against drag) along the velocity. The yaw loop (Eq. 15)
        turns the nose to psi_d in parallel; closing the course through the yaw
        instead (yaw, then sideslip) lags ~0.8 s and makes Eq. 5-8 limit-cycle.
        Returns the acceleration in the body heading frame (forward, right)."""
        U = math.hypot(vx, vy)
        # below 2 m/s the course is undefined: accelerate along psi_d
        chi = math.atan2(vy, vx) if U > 2.0 else psi_d
        c, s = math.cos(chi), math.sin(chi)
        e_u = U_ref - U
        self.u_int += self.vel_ki * e_u * dt
        self.u_int = min(max(self.u_int, -1.0), 1.0)
        a_along = self.vel_kp * e_u + self.u_int
        a_lim = 9.81 * math.tan(self.tilt_max)
        err = wrap_pi(psi_d - chi)
        # near a reversal the sign of the error flips from step to step: keep turning
        # the way the turn started
        if abs(err) > 2.6 and self.turn_sign and err * self.turn_sign < 0:
            err = self.turn_sign * (2.0 * math.pi - abs(err))
        self.turn_sign = (1.0 if err > 0 else -1.0) if abs(err) > 1.0 else 0.0
        a_left = max(U, 2.0) * self.vel_lat_kp * err
        a_left = min(max(a_left, -a_lim), a_lim)
        # the turn has priority over speed changes within the tilt limit
        room = math.sqrt(max(a_lim * a_lim - a_left * a_left, 0.0))
        a_along = min(max(a_along, -room), room)
        ax = a_along * c - a_left * s
        ay = a_along * s + a_left * c
        ch, sh = math.cos(psi), math.sin(psi)
        return ax * ch + ay * sh, ax * sh - ay * ch

    def hold_accel(self, vx_d: float, vy_d: float, vx: float, vy: float, psi: float):
        """Velocity target (ENU) -> acceleration in the heading frame."""
        ax = self.vel_lat_kp * (vx_d - vx)
        ay = self.vel_lat_kp * (vy_d - vy)
        c, s = math.cos(psi), math.sin(psi)
        return ax * c + ay * s, ax * s - ay * c

    def step(self, dt: float, z_d: float, vz_d: float, theta_d: float, phi_d: float,
             psi_d: float, meas, armed: bool = True):
        """-> four PWM commands in 0..1 of uc_max."""
        if self._version != self.p.version:
            self._refresh()
        if not armed:
            self.z_int = 0.0
            return (0.0, 0.0, 0.0, 0.0)
        z = meas.z
        phi, th = meas.phi, meas.theta
        # Eq. 14: PID on height, derivative on -z' (here relative to a climb-rate target),
        # plus the hover feed-forward m g / (cos theta cos phi)
        kp, ki, kd, imax = self.hgt
        e = z_d - z
        self.z_int += ki * e * dt
        if self.z_int > imax:
            self.z_int = imax
        elif self.z_int < -imax:
            self.z_int = -imax
        ct = math.cos(th) * math.cos(phi)
        ct = ct if ct > 0.5 else 0.5
        uz = (self.m * 9.81 + kp * e + self.z_int + kd * (vz_d - meas.vz)) / ct
        # Eq. 15-17
        u_th = self.pitch.torque(theta_d - th, meas.theta_rate)
        u_ph = self.roll.torque(phi_d - phi, meas.phi_rate)
        u_ps = self.yaw.torque(wrap_pi(psi_d - meas.psi), meas.psi_rate)
        self.last = (theta_d, phi_d, psi_d, uz)
        return self.mix(uz, u_th, u_ph, u_ps)

    def mix(self, uz, u_th, u_ph, u_ps):
        """Inverse Eq. 2 and Eq. 3 (steady state u_i = Km uc_i) with priorities:
        thrust and tilt torques first, yaw gets what is left (as PX4's mixer)."""
        umax = self.u_max
        uz = min(max(uz, 0.0), 4.0 * umax)
        a = 0.25 * uz
        t = u_th / (2.0 * self.L)
        r = u_ph / (2.0 * self.L)
        # tilt torques limited to what the collective leaves
        room = min(a, umax - a)
        lim = max(room, 0.0)
        t = min(max(t, -lim), lim)
        r = min(max(r, -lim), lim)
        # yaw: u1,u2 get +b, u3,u4 get -b
        b = u_ps / (4.0 * self.Cm)
        b_hi = min(umax - (a + abs(t)), (a - abs(r)))
        b_lo = -min(a - abs(t), umax - (a + abs(r)))
        b = min(max(b, b_lo), b_hi) if b_hi >= b_lo else 0.0
        u1, u2, u3, u4 = unmix(uz, 2.0 * self.L * t, 2.0 * self.L * r, 4.0 * self.Cm * b,
                               self.L, self.Cm)
        k = 1.0 / umax
        return (u1 * k, u2 * k, u3 * k, u4 * k)
