"""Attitude control (docs/paper.md §4): PD on each angle (Eq. 15) with gains scheduled
by fuzzy rules (Eq. 16-17, the Zhao-Tomizuka-Isaka tables). Plain floats: 250 Hz."""
from __future__ import annotations

import numpy as np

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
    """Eq. 16-17's K'p, K'd in [0, 1] from normalised e and de (clamped to [-1, 1]).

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
        # the last gains (kp, kd), in an array the compiled attitude stage writes too
        # (control/kernel.py; Controller.share_gains gives it a view of its own array)
        self.gains = np.array([kp_min, kd_min])

    @property
    def kp(self) -> float:
        return float(self.gains[0])

    @property
    def kd(self) -> float:
        return float(self.gains[1])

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
        # fuzzy_gains(e * inv_e, -rate * inv_de) written out (the same operations, so the
        # same floats; tests/test_equations.py checks it): three calls at 250 Hz
        fe = (e * self.inv_e + 1.0) * 3.0
        fd = (-rate * self.inv_de + 1.0) * 3.0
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
        kp = self.kp_min + self.kp_span * (kp0 + (p10 + (p11 - p10) * b - kp0) * a)   # Eq. 16
        kd = self.kd_min + self.kd_span * (kd0 + (d10 + (d11 - d10) * b - kd0) * a)
        g = self.gains
        g[0] = kp
        g[1] = kd
        return kp * e - kd * rate
