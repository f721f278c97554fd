"""The 250 Hz control stage compiled (issue 13): from the velocity loops on, the course
loop (VelocityLoops.cruise_accel, given math.hypot of the velocity), the attitude
targets (VelocityLoops.attitude_targets), the height loop (HeightPID.thrust, Eq. 14),
the three fuzzy-PD torques (Eq. 15-17, FuzzyPD.torque) and the mixer (Mixer.mix) as
one numba function `stage` (paper-2: 3454 -> 2462 opcodes per step, and their C work).

Bit for bit the interpreted code: the same IEEE operations (+ - * /, sqrt,
comparisons, int() of a value in [0, 6], fmod, which is exact) in the same order, no
fastmath (no fused multiply-add); the libm functions, cos, sin and atan2, are the C
library's that CPython's math.cos, math.sin and math.atan2 call (atan2's special cases in
CPython are C99's, as the C library's). Where the interpreted code raises (int(NaN):
a NaN error or rate; math.cos or math.fmod of an infinite angle) or meets a NaN, the
kernel returns NaN and the controller runs the interpreted path, which then does
exactly what it always did. The kernel is checked against the interpreted classes at
its first use (numba's cache does not follow edits of the classes): on any
difference, or without numba (UQH_NO_NUMBA=1), it is not used.
"""
from __future__ import annotations

import math
import os
import random
import struct
import sys
import warnings

import numpy as np

from ..common.frames import GRAVITY_MPS2, wrap_pi
from .attitude import _CELLS, FuzzyPD
from .height import HeightPID
from .mixer import Mixer
from .velocity import VelocityLoops

# cfg layout: per axis (pitch, roll, yaw) e_range, inv_e, inv_de, kp_min, kp_span,
# kd_min, kd_span; the mixer's u_max, 2 L, 4 Cm, 1 / u_max; the height loop's kp, ki,
# kd, imax, weight, v_up, v_dn, f_max, kpv; the velocity loops' a_lim, g, vel_kp,
# vel_ki, vel_lat_kp
N_CFG = 39


def kernel_config(pitch: FuzzyPD, roll: FuzzyPD, yaw: FuzzyPD, mixer: Mixer, height: HeightPID,
                  vel: VelocityLoops) -> list:
    out = []
    for pd in (pitch, roll, yaw):
        out += [pd.e_range, pd.inv_e, pd.inv_de, pd.kp_min, pd.kp_span, pd.kd_min, pd.kd_span]
    h = height
    return out + [mixer.u_max, mixer._l2, mixer._c4, mixer._k,
                  h.kp, h.ki, h.kd, h.imax, h.weight, h.v_up, h.v_dn, h.f_max, h.kpv, vel.a_lim, GRAVITY_MPS2,
                  vel.vel_kp, vel.vel_ki, vel.vel_lat_kp]


# The kernel's functions, compiled by _compile (the interpreted classes are the definitions)
_C = np.array(_CELLS, dtype=np.float64)   # (a global: numba freezes it in the code)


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
    return _mix(c, uz, u_th, u_ph, u_ps)


def _mix(c, uz, u_th, u_ph, u_ps):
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


def _wrap_pi(a):
    # frames.wrap_pi: fmod is exact, so np.fmod is math.fmod (NaN for an infinite
    # angle, where math.fmod raises: the interpreted path then runs)
    a = np.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def _thrust(c, dt, z_d, vz_d, z, vz, z_int, theta, phi):
    # HeightPID.thrust line for line -> (uz, z_int); cos is the C library's, as
    # CPython's math.cos (the caller refuses the infinite angles math.cos raises on)
    kp = c[25]
    kd = c[27]
    imax = c[28]
    v_up = c[30]
    v_dn = c[31]
    e = z_d - z
    f = kp * e + kd * (vz_d - vz)
    fm = c[32]
    v = vz_d + c[33] * e
    bounded = v > v_up or v < -v_dn or f > fm or f < -fm
    if not bounded:
        z_int = z_int + c[26] * e * dt
        if z_int > imax:
            z_int = imax
        elif z_int < -imax:
            z_int = -imax
    ct = math.cos(theta) * math.cos(phi)
    ct = ct if ct > 0.5 else 0.5
    if bounded:
        v = v_up if v > v_up else (-v_dn if v < -v_dn else v)
        f = kd * (v - vz)
        f = fm if f > fm else (-fm if f < -fm else f)
        return (c[29] + f + z_int) / ct, z_int
    return (c[29] + kp * e + z_int + kd * (vz_d - vz)) / ct, z_int


def _tilt(c, ax_fwd, ay_right):
    # VelocityLoops.attitude_targets line for line; sqrt is IEEE's, atan2 and cos the C
    # library's, as CPython's math.atan2 (whose own special cases are C99's) and math.cos
    g = c[35]
    a2 = ax_fwd * ax_fwd + ay_right * ay_right
    a_lim = c[34]
    if a2 > a_lim * a_lim:
        k = a_lim / math.sqrt(a2)
        ax_fwd *= k
        ay_right *= k
    th = math.atan2(ax_fwd, g)
    return th, math.atan2(ay_right * math.cos(th), g)


def _cruise(c, dt, U_ref, psi_d, vx, vy, psi, a_ff, U, u_int, turn_sign):
    # VelocityLoops.cruise_accel line for line, U = math.hypot(vx, vy) given (CPython's
    # hypot is its own algorithm, not the C library's) -> (ax, ay, u_int, turn_sign)
    low = U <= 2.0
    chi = psi_d if low else math.atan2(vy, vx)
    cc, s = math.cos(chi), math.sin(chi)
    e_u = U_ref - (vx * cc + vy * s if low else U)
    if abs(e_u) < 0.5:
        u = u_int + c[37] * e_u * dt
        u = -1.0 if -1.0 > u else u
        u_int = 1.0 if 1.0 < u else u
    a_along = c[36] * e_u + u_int + a_ff
    a_lim = c[34]
    err = _wrap_pi(psi_d - chi)
    if abs(err) > 2.6 and turn_sign != 0.0 and err * turn_sign < 0:
        err = turn_sign * (2.0 * math.pi - abs(err))
    turn_sign = (1.0 if err > 0 else -1.0) if abs(err) > 1.0 else 0.0
    a_left = (2.0 if 2.0 > U else U) * c[38] * err
    if low:
        a_left -= c[38] * (vy * cc - vx * s)
    a_left = -a_lim if -a_lim > a_left else a_left
    a_left = a_lim if a_lim < a_left else a_left
    r2 = a_lim * a_lim - a_left * a_left
    room = math.sqrt(0.0 if 0.0 > r2 else r2)
    a_along = -room if -room > a_along else a_along
    a_along = room if room < a_along else a_along
    ax = a_along * cc - a_left * s
    ay = a_along * s + a_left * cc
    ch, sh = math.cos(psi), math.sin(psi)
    return ax * ch + ay * sh, ax * sh - ay * ch, u_int, turn_sign


def stage(c, gains, height_on, horizontal, uz, dt, z_d, vz_d, z, vz, z_int, theta_d, theta, r_th, phi_d, phi, r_ph,
          psi_d, psi, r_ps, U_ref, course, vx, vy, a_ff, U, u_int, turn_sign):
    """Controller.step from the velocity loops on: (uz, z_int, theta_d, phi_d, u_int,
    turn_sign, pwm). horizontal 0: the course loop (cruise_accel of U_ref, course, vx,
    vy, psi, a_ff; U their hypot; u_int, turn_sign its state), then the attitude
    targets; 1: the attitude targets of the acceleration (theta_d, phi_d); 2: theta_d,
    phi_d as given. uz the height loop's (height_on) or the given one. pwm NaN x 4 when
    the interpreted path must decide (then nothing here has been kept but the gains,
    which it writes again)."""
    nan = math.nan
    if horizontal == 0:
        # (math.cos and math.fmod raise on an infinite angle; atan2 of two infinities is
        # CPython's own constant)
        if math.isinf(course) or math.isinf(psi) or math.isinf(vx) or math.isinf(vy):
            return nan, nan, nan, nan, nan, nan, (nan, nan, nan, nan)
        theta_d, phi_d, u_int, turn_sign = _cruise(c, dt, U_ref, course, vx, vy, psi, a_ff, U, u_int, turn_sign)
    if horizontal <= 1:
        theta_d, phi_d = _tilt(c, theta_d, phi_d)
    if height_on:
        if math.isinf(theta) or math.isinf(phi):
            return nan, nan, nan, nan, nan, nan, (nan, nan, nan, nan)
        uz, z_int = _thrust(c, dt, z_d, vz_d, z, vz, z_int, theta, phi)
    e_ps = _wrap_pi(psi_d - psi)
    if e_ps != e_ps:
        return nan, nan, nan, nan, nan, nan, (nan, nan, nan, nan)
    return uz, z_int, theta_d, phi_d, u_int, turn_sign, attitude_mix(c, gains, uz, theta_d - theta, r_th,
                                                                     phi_d - phi, r_ph, e_ps, r_ps)


# the interpreted definitions the kernel reproduces (a test that replaces one of them,
# e.g. to fly another mixer, gets the interpreted path: see compiled_for)
_TORQUE, _MIX, _THRUST, _TILT = FuzzyPD.torque, Mixer.mix, HeightPID.thrust, VelocityLoops.attitude_targets
_CRUISE = VelocityLoops.cruise_accel


def interpreted(pitch, roll, yaw, mixer, height, vel, height_on, horizontal, uz, dt, z_d, vz_d, z, vz, z_int,
                theta_d, theta, r_th, phi_d, phi, r_ph, psi_d, psi, r_ps, U_ref, course, vx, vy, a_ff, U, u_int,
                turn_sign):
    """What stage computes, by the interpreted classes (their states set to z_int,
    u_int, turn_sign first), in Controller.step's order; U is not used (cruise_accel
    takes its own hypot)."""
    vel.u_int, vel.turn_sign = u_int, turn_sign
    if horizontal == 0:
        theta_d, phi_d = _CRUISE(vel, dt, U_ref, course, vx, vy, psi, a_ff)
    if horizontal <= 1:
        theta_d, phi_d = _TILT(vel, theta_d, phi_d)
    if height_on:
        height.z_int = z_int
        uz = _THRUST(height, dt, z_d, vz_d, z, vz, theta, phi)
        z_int = height.z_int
    u_th = _TORQUE(pitch, theta_d - theta, r_th)
    u_ph = _TORQUE(roll, phi_d - phi, r_ph)
    u_ps = _TORQUE(yaw, wrap_pi(psi_d - psi), r_ps)
    return uz, z_int, theta_d, phi_d, vel.u_int, vel.turn_sign, _MIX(mixer, uz, u_th, u_ph, u_ps)


def compiled_for(pitch, roll, yaw, mixer, height, vel):
    """The kernel, if these objects compute what it does (their classes' own torque,
    mix, thrust and attitude_targets), else None."""
    for pd in (pitch, roll, yaw):
        if type(pd).torque is not _TORQUE:
            return None
    if type(mixer).mix is not _MIX or type(height).thrust is not _THRUST or type(vel).attitude_targets is not _TILT \
            or type(vel).cruise_accel is not _CRUISE:
        return None
    return attitude_kernel()


SPECIAL = (0.0, -0.0, 1e-300, -1e-300, 0.3, -0.3, 1.0, -1.0, 1.5, -1.5, 3.5, -3.5, math.pi, -math.pi,
           1e300, -1e300, math.inf, -math.inf, math.nan)


def check_values():
    """Inputs (height_on, horizontal, uz, dt, z_d, vz_d, z, vz, z_int, theta_d, theta,
    r_th, phi_d, phi, r_ph, psi_d, psi, r_ps, U_ref, course, vx, vy, a_ff, U, u_int,
    turn_sign) the kernel must reproduce the interpreted path on: seeded random states
    around hover and in cruise (below and above the 2 m/s course threshold, the
    integrator's band, reversals), the height loop's bounds, the fuzzy universes'
    edges, the tilt limit, saturating demands, and special values (signed zeros, huge,
    inf, NaN). U is math.hypot(vx, vy), as the controller passes it."""
    rng = random.Random(20261222)
    out = []

    def cruise():
        sc = rng.choice((0.1, 1.0, 5.0))
        vx, vy = rng.gauss(0.0, sc), rng.gauss(0.0, sc)
        course = rng.uniform(-4.0, 4.0) if rng.random() < 0.7 else math.atan2(vy, vx) + math.pi + rng.gauss(0, 0.3)
        U = math.hypot(vx, vy)
        U_ref = U + rng.gauss(0.0, 0.4) if rng.random() < 0.5 else rng.uniform(0.0, 15.0)
        return [U_ref, course, vx, vy, rng.gauss(0.0, 1.0), rng.uniform(-1.0, 1.0), rng.choice((-1.0, 0.0, 1.0))]

    def state(scale):
        return [rng.uniform(-5.0, 30.0), 0.004, rng.uniform(0.0, 40.0), rng.gauss(0.0, 2.0),
                rng.uniform(0.0, 40.0), rng.gauss(0.0, 2.0), rng.uniform(-3.5, 3.5)] + \
            [rng.gauss(0.0, 1.0) * scale() for _ in range(9)]

    def row(height_on, horizontal, st, cr):
        U = math.hypot(cr[2], cr[3])
        return (height_on, horizontal) + tuple(st) + tuple(cr[:5]) + (U,) + tuple(cr[5:])
    for _ in range(900):
        out.append(row(rng.random() < 0.8, rng.choice((0, 0, 1, 2)), state(lambda: rng.choice((0.01, 0.3, 2.0, 50.0))),
                       cruise()))
    for _ in range(900):
        st = [rng.choice(SPECIAL) if rng.random() < 0.2 else x for x in state(lambda: 1.0)]
        cr = [rng.choice(SPECIAL) if rng.random() < 0.2 else x for x in cruise()]
        cr[6] = rng.choice((-1.0, 0.0, 1.0))            # (turn_sign is one of these)
        out.append(row(rng.random() < 0.8, rng.choice((0, 0, 1, 2)), st, cr))
    # the cell boundaries of the fuzzy grid: e, de on the set centres exactly
    for i in range(7):
        for j in range(7):
            e = (i / 3.0 - 1.0) * 0.3
            out.append(row(True, 2, [0.0, 0.004, 10.0, 0.0, 10.0 + i, -j * 0.5, 0.5, e, 0.0, -(j / 3.0 - 1.0) * 1.5,
                                     -e, 0.0, (j / 3.0 - 1.0) * 1.5, e, 0.0, (j / 3.0 - 1.0)], cruise()))
    # the tilt limit: accelerations at, below and beyond g tan(ANGLE_MAX), any direction
    for _ in range(100):
        a, d = rng.choice((0.5, 0.999999, 1.0, 1.000001, 3.0)) * 9.81 * math.tan(math.radians(35.0)), \
            rng.uniform(-math.pi, math.pi)
        out.append(row(True, 1, [0.0, 0.004, 10.0, 0.0, 10.0, 0.0, 0.0, a * math.cos(d), 0.1, 0.0,
                                 a * math.sin(d), -0.1, 0.0, 0.3, 0.2, 0.0], cruise()))
    return out


def _bits(x):
    return "nan" if x != x else struct.pack("<d", x)


def stage_objects(cfg=None):
    """The interpreted pitch, roll, yaw, mixer, height loop and velocity loops of a ControlConfig."""
    from .controller import ControlConfig, _fz
    cfg = cfg or ControlConfig()
    a = cfg.airframe
    pds = [FuzzyPD(*_fz(r)) for r in (cfg.pitch, cfg.roll, cfg.yaw)]
    height = HeightPID(cfg.hgt_kp, cfg.hgt_ki, cfg.hgt_kd, cfg.hgt_imax_N, a.mass_kg, cfg.hgt_climb_max_mps,
                       cfg.hgt_descent_max_mps, cfg.hgt_accel_max_mps2)
    vel = VelocityLoops(cfg.vel_kp, cfg.vel_ki, cfg.vel_lat_kp, math.radians(cfg.angle_max_deg))
    return pds + [Mixer(a.arm_m, a.cm_m, a.km_N, a.uc_max), height, vel]


def stage_same(kernel, v, objs=None):
    """kernel on v against the interpreted stage, bit for bit (the sign of zero counts):
    True when equal, False when they differ (or the interpreted path raises where the
    kernel does not hand over), None where the kernel hands over (NaN out)."""
    objs = objs or stage_objects()
    pitch, roll, yaw = objs[:3]
    c = np.array(kernel_config(*objs))
    gains = np.zeros(6)
    got = kernel(c, gains, *v)
    pwm = got[6]
    try:
        want = interpreted(*objs, *v)
    except ValueError:
        return None if pwm[0] != pwm[0] else False
    if pwm[0] != pwm[0]:        # handed over: the controller runs the interpreted path
        return None
    if list(map(_bits, got[:6] + pwm)) != list(map(_bits, want[:6] + want[6])):
        return False
    return list(map(_bits, gains)) == [_bits(x) for pd in (pitch, roll, yaw) for x in (pd.kp, pd.kd)]


def kernel_matches(kernel) -> bool:
    """The kernel against the interpreted classes on check_values()."""
    objs = stage_objects()
    return all(stage_same(kernel, v, objs) is not False for v in check_values())


_KERNEL = []
_COMPILED = []


def _compile():
    """The kernel's functions jitted, once (numba resolves the callees as the module's
    globals, so they are replaced by their dispatchers); cached on disk by numba."""
    if not _COMPILED:
        from numba import njit
        jit = njit(cache=True, fastmath=False)
        g = globals()
        for name in ("_torque", "_mix", "attitude_mix", "_wrap_pi", "_thrust", "_tilt", "_cruise", "stage"):
            g[name] = jit(g[name])
        _COMPILED.append(True)


def attitude_kernel():
    """stage compiled (or loaded from numba's cache) and checked, at the first call;
    None without numba, with UQH_NO_NUMBA=1, or when it does not reproduce the
    interpreted path. Only in a process that has loaded numba already (`uqh-sitl run`
    and campaign workers, for the plant's kernel): the autopilot process alone does not
    pay numba's start (~1-3 s, ~130 MB) for ~5 us per step."""
    if not _KERNEL:
        k = None
        if not os.environ.get("UQH_NO_NUMBA") and "numba" in sys.modules:
            _compile()
            if kernel_matches(stage):
                k = stage
            else:
                stage.recompile()
                if kernel_matches(stage):
                    k = stage
                else:
                    warnings.warn("the compiled control stage differs from the interpreted one; using the "
                                  "interpreted (same flight, slower)", RuntimeWarning, stacklevel=2)
        _KERNEL.append(k)
    return _KERNEL[0]
