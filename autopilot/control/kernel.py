"""The 250 Hz attitude stage compiled (issue 13): the three fuzzy-PD torques (Eq. 15-17,
FuzzyPD.torque) and the mixer (Mixer.mix) as one numba function, ~5 us less per step
than the interpreted calls.

Bit for bit the interpreted code: the same IEEE operations (+ - * /, comparisons,
int() of a value in [0, 6]) in the same order, no fastmath (no fused multiply-add),
no libm function. Where the interpreted code raises (int(NaN): a NaN error or rate) or
meets a NaN, the kernel returns NaN and the controller runs the interpreted path,
which then does exactly what it always did. The kernel is checked against the
interpreted code at its first use (numba's cache does not follow edits of attitude.py
or mixer.py): on any difference, or without numba (UQH_NO_NUMBA=1), it is not used.
"""
from __future__ import annotations

import math
import os
import random
import struct
import warnings

from .attitude import _CELLS, FuzzyPD
from .mixer import Mixer

# cfg layout: per axis (pitch, roll, yaw) e_range, inv_e, inv_de, kp_min, kp_span,
# kd_min, kd_span; then the mixer's u_max, 2 L, 4 Cm, 1 / u_max
N_CFG = 25

try:  # pragma: no cover - exercised by whichever branch the machine has
    if os.environ.get("UQH_NO_NUMBA"):
        raise ImportError
    import numpy as np
    from numba import njit
except ImportError:  # pragma: no cover
    njit = None


def kernel_config(pitch: FuzzyPD, roll: FuzzyPD, yaw: FuzzyPD, mixer: Mixer) -> list:
    out = []
    for pd in (pitch, roll, yaw):
        out += [pd.e_range, pd.inv_e, pd.inv_de, pd.kp_min, pd.kp_span, pd.kd_min, pd.kd_span]
    return out + [mixer.u_max, mixer._l2, mixer._c4, mixer._k]


if njit is not None:
    _jit = njit(cache=True, fastmath=False)
    _C = np.array(_CELLS, dtype=np.float64)

    @_jit
    def _torque(e, rate, c, o, gains, g):
        # FuzzyPD.torque, line for line; NaN out where int() would meet a NaN
        e_range = c[o]
        if e > e_range:
            e = e_range
        elif e < -e_range:
            e = -e_range
        fe = (e * c[o + 1] + 1.0) * 3.0
        fd = (-rate * c[o + 2] + 1.0) * 3.0
        fe = 0.0 if fe < 0.0 else (6.0 if fe > 6.0 else fe)
        fd = 0.0 if fd < 0.0 else (6.0 if fd > 6.0 else fd)
        if fe != fe or fd != fd:
            return math.nan
        i = int(fe)
        j = int(fd)
        if i > 5:
            i = 5
        if j > 5:
            j = 5
        a = fe - i
        b = fd - j
        k = i * 6 + j
        p00, p01, p10, p11 = _C[k, 0], _C[k, 1], _C[k, 2], _C[k, 3]
        d00, d01, d10, d11 = _C[k, 4], _C[k, 5], _C[k, 6], _C[k, 7]
        kp0 = p00 + (p01 - p00) * b
        kd0 = d00 + (d01 - d00) * b
        kp = c[o + 3] + c[o + 4] * (kp0 + (p10 + (p11 - p10) * b - kp0) * a)
        kd = c[o + 5] + c[o + 6] * (kd0 + (d10 + (d11 - d10) * b - kd0) * a)
        gains[g] = kp
        gains[g + 1] = kd
        return kp * e - kd * rate

    @_jit
    def attitude_mix(c, gains, uz, e_th, r_th, e_ph, r_ph, e_ps, r_ps):
        """-> Mixer.mix(uz, pitch.torque(e_th, r_th), roll.torque(...), yaw.torque(...)),
        the gains written to gains[0:6] (pitch kp, kd, roll, yaw); NaN x 4 when the
        interpreted path must decide."""
        nan = math.nan
        u_th = _torque(e_th, r_th, c, 0, gains, 0)
        if u_th != u_th:
            return nan, nan, nan, nan
        u_ph = _torque(e_ph, r_ph, c, 7, gains, 2)
        if u_ph != u_ph:
            return nan, nan, nan, nan
        u_ps = _torque(e_ps, r_ps, c, 14, gains, 4)
        if u_ps != u_ps:
            return nan, nan, nan, nan
        # Mixer.mix, line for line
        umax = c[21]
        l2 = c[22]
        c4 = c[23]
        if 0.0 > uz:
            uz = 0.0
        hi = 4.0 * umax
        if hi < uz:
            uz = hi
        a = 0.25 * uz
        t = u_th / l2
        r = u_ph / l2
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
        k = c[24]
        return (a + ut + bb) * k, (a - ut + bb) * k, (a + ur - bb) * k, (a - ur - bb) * k


# the interpreted definitions the kernel reproduces (a test that replaces one of them,
# e.g. to fly another mixer, gets the interpreted path: see compiled_for)
_TORQUE, _MIX = FuzzyPD.torque, Mixer.mix


def interpreted(pitch, roll, yaw, mixer, uz, e_th, r_th, e_ph, r_ph, e_ps, r_ps):
    """What the kernel computes, by the interpreted classes."""
    return _MIX(mixer, uz, _TORQUE(pitch, e_th, r_th), _TORQUE(roll, e_ph, r_ph), _TORQUE(yaw, e_ps, r_ps))


def compiled_for(pitch, roll, yaw, mixer):
    """The kernel, if these objects compute what it does (their classes' own torque and
    mix), else None."""
    for pd in (pitch, roll, yaw):
        if type(pd).torque is not _TORQUE:
            return None
    if type(mixer).mix is not _MIX:
        return None
    return attitude_kernel()


SPECIAL = (0.0, -0.0, 1e-300, -1e-300, 0.3, -0.3, 1.0, -1.0, 1.5, -1.5, 1e300, -1e300,
           math.inf, -math.inf, math.nan)


def check_values():
    """Inputs (uz, e_th, r_th, e_ph, r_ph, e_ps, r_ps) the kernel must reproduce the
    interpreted path on: seeded random states around hover and the fuzzy universes'
    edges, saturating demands, and special values (signed zeros, huge, inf, NaN)."""
    rng = random.Random(20261222)
    out = []
    for _ in range(400):
        out.append((rng.uniform(-5.0, 30.0),) + tuple(rng.gauss(0.0, 1.0) * rng.choice((0.01, 0.3, 2.0, 50.0))
                                                     for _ in range(6)))
    for _ in range(400):
        out.append(tuple(rng.choice(SPECIAL) if rng.random() < 0.5 else rng.gauss(0.0, 0.5) for _ in range(7)))
    # the cell boundaries of the fuzzy grid: e, de on the set centres exactly
    for i in range(7):
        for j in range(7):
            e = (i / 3.0 - 1.0) * 0.3
            out.append((12.0, e, -(j / 3.0 - 1.0) * 1.5, -e, (j / 3.0 - 1.0) * 1.5, e, (j / 3.0 - 1.0)))
    return out


def _bits(x):
    return "nan" if x != x else struct.pack("<d", x)


def kernel_matches(kernel) -> bool:
    """The kernel against the interpreted classes on check_values(), bit for bit (the
    sign of zero counts; where the kernel gives NaN the interpreted path runs anyway)."""
    from .controller import ControlConfig, _fz
    cfg = ControlConfig()
    a = cfg.airframe
    pds = [FuzzyPD(*_fz(r)) for r in (cfg.pitch, cfg.roll, cfg.yaw)]
    mixer = Mixer(a.arm_m, a.cm_m, a.km_N, a.uc_max)
    c = np.array(kernel_config(*pds, mixer))
    gains = np.zeros(6)
    for v in check_values():
        got = kernel(c, gains, *v)
        if got[0] != got[0]:
            continue
        try:
            want = interpreted(*pds, mixer, *v)
        except ValueError:
            return False
        if list(map(_bits, got)) != list(map(_bits, want)):
            return False
        if list(map(_bits, gains)) != list(map(_bits, (pds[0].kp, pds[0].kd, pds[1].kp, pds[1].kd,
                                                         pds[2].kp, pds[2].kd))):
            return False
    return True


_KERNEL = []


def attitude_kernel():
    """attitude_mix compiled (or loaded from numba's cache) and checked, at the first
    call; None without numba or when it does not reproduce the interpreted path."""
    if not _KERNEL:
        k = None
        if njit is not None:
            if kernel_matches(attitude_mix):
                k = attitude_mix
            else:
                attitude_mix.recompile()
                if kernel_matches(attitude_mix):
                    k = attitude_mix
                else:
                    warnings.warn("the compiled attitude stage differs from the interpreted one; using the "
                                  "interpreted (same flight, slower)", RuntimeWarning, stacklevel=2)
        _KERNEL.append(k)
    return _KERNEL[0]
