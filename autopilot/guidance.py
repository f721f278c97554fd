"""Path-following guidance laws: state relative to a leg in, reference heading out.

The paper's law (Eq. 4-8) and the two baselines it is compared with. Headings are ENU
(psi counter-clockwise from East); eps > 0 is to the right of the direction of travel.
"""
from __future__ import annotations

import math

from .frames import wrap_pi


class Leg:
    """Straight leg from P_k to P_k+1 (ENU m)."""

    __slots__ = ("x0", "y0", "x1", "y1", "ux", "uy", "length", "psi_p")

    def __init__(self, p0, p1):
        self.x0, self.y0 = float(p0[0]), float(p0[1])
        self.x1, self.y1 = float(p1[0]), float(p1[1])
        dx, dy = self.x1 - self.x0, self.y1 - self.y0
        self.length = math.hypot(dx, dy)
        L = self.length if self.length > 0.0 else 1.0
        self.ux, self.uy = dx / L, dy / L
        self.psi_p = math.atan2(dy, dx)  # path-tangent angle

    def along(self, x: float, y: float) -> float:
        """Along-track distance from P_k (m)."""
        return (x - self.x0) * self.ux + (y - self.y0) * self.uy

    def xtrack(self, x: float, y: float) -> float:
        """Eq. 4 with the unit tangent precomputed: > 0 right of travel."""
        return self.uy * (x - self.x0) - self.ux * (y - self.y0)

    def point_at(self, s: float):
        return self.x0 + s * self.ux, self.y0 + s * self.uy


def cross_track(x: float, y: float, xk: float, yk: float, xk1: float, yk1: float) -> float:
    """Eq. 4 literally: eps for the leg (xk, yk) -> (xk1, yk1)."""
    return ((yk1 - yk) * x + (xk - xk1) * y + yk * xk1 - xk * yk1) / math.hypot(yk1 - yk, xk - xk1)


def predict_xtrack(eps: float, Uf: float, dpsi: float, Ts: float) -> float:
    """Eq. 5: eps_hat = eps + Uf Ts sin(dpsi), dpsi = psi_p - psi."""
    return eps + Uf * Ts * math.sin(dpsi)


def saturation(eps: float, T1: float, T2: float, T3: float) -> float:
    """Eq. 7: f(eps) = T1 sign(eps) / (1 + exp(-T2 (|eps| - T3))), f(0) = 0."""
    if eps == 0.0:
        return 0.0
    a = abs(eps)
    z = -T2 * (a - T3)
    val = T1 / (1.0 + math.exp(z)) if z < 700.0 else 0.0
    return val if eps > 0.0 else -val


def paper_heading(psi_p: float, eps_hat: float, Kc: float, T1: float, T2: float, T3: float) -> float:
    """Eq. 8: psi_d = psi_p + Kc f(eps_hat)."""
    return wrap_pi(psi_p + Kc * saturation(eps_hat, T1, T2, T3))


def proportional_heading(psi_p: float, eps: float, Kc: float) -> float:
    """Eq. 6 without prediction or saturation (clamped to a right angle to the path)."""
    return wrap_pi(psi_p + max(-math.pi / 2, min(math.pi / 2, Kc * eps)))


def l1_heading(leg: Leg, x: float, y: float, vx: float, vy: float, psi: float,
               L1: float, tau: float) -> float:
    """Park, Deyst & How (2007): a_cmd = 2 V^2 / L1 sin(eta), eta the angle from the
    velocity to the reference point at distance L1 on the path. Realised as a heading
    command psi + tau * a_cmd / V, which the yaw PD (error ~ tau * rate in a steady turn)
    turns into the commanded turn rate a_cmd / V."""
    eps = leg.xtrack(x, y)
    s = leg.along(x, y)
    half = math.sqrt(max(L1 * L1 - eps * eps, 0.0))
    rx, ry = leg.point_at(s + half) if abs(eps) < L1 else leg.point_at(s)
    V = math.hypot(vx, vy)
    if V < 0.5:
        return math.atan2(ry - y, rx - x)
    eta = wrap_pi(math.atan2(ry - y, rx - x) - math.atan2(vy, vx))
    if abs(eta) > math.pi / 2:  # reference point behind: turn hard towards it
        eta = math.copysign(math.pi / 2, eta)
    rate = 2.0 * V * math.sin(eta) / L1
    return wrap_pi(psi + tau * rate)
