"""Mixing (docs/paper.md §1): Eq. 2 inverted, with priorities (roll and pitch first, the
collective thrust moved to make room for them, yaw gets what is left, as ArduCopter's
AP_MotorsMatrix and PX4's allocator), then Eq. 3 in steady state (u_i = Km uc_i)."""
from __future__ import annotations


def unmix(uz: float, u_theta: float, u_phi: float, u_psi: float, L: float, Cm: float):
    """Inverse of Eq. 2 (det = 8 L^2 Cm): (uz, u_theta, u_phi, u_psi) -> rotor thrusts."""
    a = 0.25 * uz
    b = u_psi / (4.0 * Cm)
    return (a + u_theta / (2.0 * L) + b, a - u_theta / (2.0 * L) + b,
            a + u_phi / (2.0 * L) - b, a - u_phi / (2.0 * L) - b)


class Mixer:
    def __init__(self, L: float, Cm: float, km_N: float, uc_max: float):
        self.L, self.Cm = L, Cm
        self.u_max = km_N * uc_max
        self._l2 = 2.0 * L          # (the products unmix and mix form, computed once)
        self._c4 = 4.0 * Cm
        self._k = 1.0 / self.u_max

    def mix(self, uz, u_th, u_ph, u_ps):
        """(uz, u_theta, u_phi, u_psi) -> four PWM commands in 0..1 of uc_max.

        Written with conditional expressions for min()/max() (x if x < y else y is
        min(y, x) exactly, NaN included) and unmix inlined, at 250 Hz; the operations
        and their order are those of unmix(uz, 2 L t, 2 L r, 4 Cm b, L, Cm)."""
        umax = self.u_max
        l2 = self._l2
        c4 = self._c4
        if 0.0 > uz:                     # uz = min(max(uz, 0), 4 umax)
            uz = 0.0
        hi = 4.0 * umax
        if hi < uz:
            uz = hi
        a = 0.25 * uz
        t = u_th / l2
        r = u_ph / l2
        # roll and pitch first (as ArduCopter's AP_MotorsMatrix and PX4's allocator): each
        # pair's difference is limited only by the rotors' range (+-umax/2 about mid
        # thrust), and the collective is moved to make room for it; the height loop's
        # thrust gets what is left, so a saturated climb can never take the tilt away
        half = 0.5 * umax
        nhalf = -half
        if nhalf > t:
            t = nhalf
        if half < t:
            t = half
        if nhalf > r:
            r = nhalf
        if half < r:
            r = half
        at = abs(t)
        ar = abs(r)
        need = ar if ar > at else at
        if need > a:
            a = need
        if umax - need < a:
            a = umax - need
        # yaw: u1,u2 get +b, u3,u4 get -b
        b = u_ps / c4
        p = umax - (a + at)
        q = a - ar
        b_hi = q if q < p else p
        p = a - at
        q = umax - (a + ar)
        b_lo = -(q if q < p else p)
        if b_hi >= b_lo:
            if b_lo > b:
                b = b_lo
            if b_hi < b:
                b = b_hi
        else:
            b = 0.0
        ut = (l2 * t) / l2
        ur = (l2 * r) / l2
        bb = (c4 * b) / c4
        k = self._k
        return ((a + ut + bb) * k, (a - ut + bb) * k, (a + ur - bb) * k, (a - ur - bb) * k)
