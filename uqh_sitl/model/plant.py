"""The paper's nonlinear quadrotor (Eq. 1-3), integrated with fixed-step RK4.

State vector (ENU earth frame, the paper's conventions; angles in rad):
    0-2  x_east, y_north, z_up            [m]
    3-5  vx, vy, vz                       [m/s]
    6-8  phi (roll), theta (pitch), psi (yaw, CCW from East)
    9-11 phi', theta', psi'               [rad/s]
    12-15 rotor thrusts u1..u4            [N]

The kernel is plain scalar code compiled by numba when available (the benchmark in
bench/rtf.py shows the pure-Python RK4 alone eats the 100x real-time budget); set
UQH_NO_NUMBA=1 to run the identical code interpreted.

The ground is z = 0. Touching it from the air is an impact, recorded at the physics
step where it happens, before the ground stops the vehicle (`Plant.impact`); an impact
faster or more tilted than a landing (CRASH_* below) is a crash (`Plant.crash`).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from .vehicle import VehicleParams

NX = 16

# What touching the ground may be and still count as a landing (docs/contract.md §3):
# ArduCopter lands at LAND_SPEED (<= 2 m/s); faster, sliding or tilted is a crash.
CRASH_VZ_MPS = 2.0        # descent speed at contact above this: a crash
CRASH_VH_MPS = 1.0        # horizontal speed at contact above this: a crash
CRASH_TILT_DEG = 30.0     # tilt of the body axis from the vertical above this: a crash
NHIT = 6                  # the impact record of rk4_steps: (step + 1, x, y, vz, vh, tilt)

try:  # pragma: no cover - exercised by whichever branch the machine has
    if os.environ.get("UQH_NO_NUMBA"):
        raise ImportError
    from numba import njit

    _jit = njit(cache=True, fastmath=False)
except ImportError:  # pragma: no cover
    def _jit(f):
        return f


@_jit
def _deriv(s, uc, p, wx, wy, wz, out):
    # p = [m, g, L, Ix, Iy, Iz, K1..K6, Cm, Km, wm, uc_max]
    m = p[0]
    phi = s[6]
    th = s[7]
    psi = s[8]
    u1 = s[12]
    u2 = s[13]
    u3 = s[14]
    u4 = s[15]
    uz = u1 + u2 + u3 + u4                 # Eq. 2
    uth = p[2] * (u1 - u2)
    uph = p[2] * (u3 - u4)
    ups = p[12] * (u1 + u2 - u3 - u4)
    sps = math.sin(psi)
    cps = math.cos(psi)
    sph = math.sin(phi)
    cph = math.cos(phi)
    sth = math.sin(th)
    cth = math.cos(th)
    out[0] = s[3]
    out[1] = s[4]
    out[2] = s[5]
    # Eq. 1; drag acts on the velocity relative to the air
    out[3] = ((sps * sph + cps * sth * cph) * uz - p[6] * (s[3] - wx)) / m
    out[4] = ((sps * sth * cph - cps * sph) * uz - p[7] * (s[4] - wy)) / m
    out[5] = ((cth * cph) * uz - p[8] * (s[5] - wz)) / m - p[1]
    out[6] = s[9]
    out[7] = s[10]
    out[8] = s[11]
    out[9] = (uph - p[9] * s[9]) / p[3]
    out[10] = (uth - p[10] * s[10]) / p[4]
    out[11] = (ups - p[11] * s[11]) / p[5]
    # Eq. 3: u_i' = wm (Km uc_i - u_i)
    km = p[13]
    wm = p[14]
    out[12] = wm * (km * uc[0] - u1)
    out[13] = wm * (km * uc[1] - u2)
    out[14] = wm * (km * uc[2] - u3)
    out[15] = wm * (km * uc[3] - u4)


@_jit
def tilt_rad(phi, theta):
    """The angle between the body's thrust axis and the vertical (rad): from Eq. 1's
    z row, cos(tilt) = cos(theta) cos(phi)."""
    c = math.cos(theta) * math.cos(phi)
    return math.acos(c if c < 1.0 else 1.0)


@dataclass(frozen=True)
class Impact:
    """The vehicle touching the ground from the air, at the physics step of contact, or
    (with_system) another vehicle of a shared world, at the exchange step of contact."""
    t_s: float
    x_m: float
    y_m: float
    vz_mps: float          # ENU: negative is down
    vh_mps: float
    tilt_deg: float
    with_system: int = 0   # a shared world's contact with that vehicle (system id; 0: the ground)

    @property
    def crash(self) -> bool:
        return bool(self.with_system) or is_crash(self.vz_mps, self.vh_mps, self.tilt_deg)

    def as_dict(self) -> dict:
        d = {k: round(getattr(self, k), 4) for k in ("t_s", "x_m", "y_m", "vz_mps", "vh_mps", "tilt_deg")}
        if self.with_system:
            d["with_system"] = self.with_system
        return d


def is_crash(vz_mps: float, vh_mps: float, tilt_deg: float) -> bool:
    """Contact faster or more tilted than a landing (CRASH_*)."""
    return -vz_mps > CRASH_VZ_MPS or vh_mps > CRASH_VH_MPS or tilt_deg > CRASH_TILT_DEG


@_jit
def rk4_steps(s, uc, p, wx, wy, wz, dt, n, work, dout, acc, hit):
    """n RK4 steps of dt with commands uc held (zero-order hold), in place on s; uc
    arrives as 0..1 of uc_max and is left in N per unit command (clamped).
    work: (5, NX) scratch; dout: the derivative at the final state (for the IMU);
    acc[0] += the integral of sum_i max(u_i, 0)^1.5 dt (rotor power, battery.py).
    hit (NHIT): the first impact of these steps (the ground touched from z > 0), as
    it was before the ground stopped it: hit[0] its step counted from 1 (0: none),
    x, y, vz, horizontal speed, tilt (rad).
    Returns True if the ground was touched."""
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    nx = s.shape[0]
    for i in range(4):
        # commands (0..1 of uc_max) saturate to [0, uc_max] (Eq. 3 input); NaN is none
        c = uc[i]
        uc[i] = (0.0 if not c > 0.0 else (1.0 if c > 1.0 else c)) * p[15]
    ground = False
    hit[0] = 0.0
    for j in range(n):
        z0 = s[2]
        _deriv(s, uc, p, wx, wy, wz, k1)
        for i in range(nx):
            tmp[i] = s[i] + 0.5 * dt * k1[i]
        _deriv(tmp, uc, p, wx, wy, wz, k2)
        for i in range(nx):
            tmp[i] = s[i] + 0.5 * dt * k2[i]
        _deriv(tmp, uc, p, wx, wy, wz, k3)
        for i in range(nx):
            tmp[i] = s[i] + dt * k3[i]
        _deriv(tmp, uc, p, wx, wy, wz, k4)
        for i in range(nx):
            s[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        if s[2] <= 0.0:
            if z0 > 0.0 and hit[0] == 0.0:
                hit[0] = j + 1.0
                hit[1] = s[0]
                hit[2] = s[1]
                hit[3] = s[5]
                hit[4] = math.sqrt(s[3] * s[3] + s[4] * s[4])
                hit[5] = tilt_rad(s[6], s[7])
            # The ground: no falling through z = 0; friction stops sliding and the
            # skids hold the airframe level while resting on it.
            s[2] = 0.0
            if s[5] < 0.0:
                s[5] = 0.0
            s[3] = 0.0
            s[4] = 0.0
            s[6] = 0.0
            s[7] = 0.0
            s[9] = 0.0
            s[10] = 0.0
            ground = True
        w = 0.0
        for i in range(12, 16):
            if s[i] > 0.0:
                w += s[i] * math.sqrt(s[i])
        acc[0] += w * dt
    _deriv(s, uc, p, wx, wy, wz, dout)
    return ground


class Plant:
    """Sans-IO plant: `step(uc_norm, t_end_s)` integrates to t_end with the commands held.

    uc_norm are the four PWM commands as 0..1 of uc_max (HIL_ACTUATOR_CONTROLS scale).
    """

    def __init__(self, vehicle: VehicleParams, physics_hz: float = 1000.0,
                 x: float = 0.0, y: float = 0.0, z: float = 0.0, psi: float = 0.0):
        self.v = vehicle
        self.dt = 1.0 / physics_hz
        self.s = np.zeros(NX)
        self.s[0], self.s[1], self.s[2], self.s[8] = x, y, z, psi
        self.t = 0.0
        self._p = np.array([vehicle.m_kg, vehicle.g_mps2, vehicle.L_m, vehicle.Ix_kgm2,
                            vehicle.Iy_kgm2, vehicle.Iz_kgm2, vehicle.K1, vehicle.K2,
                            vehicle.K3, vehicle.K4, vehicle.K5, vehicle.K6, vehicle.Cm_m,
                            vehicle.Km_N, vehicle.wm_radps, vehicle.uc_max])
        self._uc = np.zeros(4)
        self._work = np.zeros((5, NX))
        self._deriv_out = np.zeros(NX)
        self._acc = np.zeros(1)
        self._hit = np.zeros(NHIT)
        self._steps = 0
        self.impact: Impact | None = None     # the last touch of the ground from the air
        self.crash: Impact | None = None      # the first impact that was a crash
        _deriv(self.s, self._uc, self._p, 0.0, 0.0, 0.0, self._deriv_out)

    def set_state(self, state) -> None:
        self.s[:] = state

    def step(self, uc_norm, t_end_s: float, wind_enu=(0.0, 0.0, 0.0)) -> Impact | None:
        """-> the Impact when the ground was touched from the air in this step, else None."""
        # Whole physics steps only, counted from 0 so no step is skipped or repeated.
        target = int(round(t_end_s / self.dt))
        n = target - self._steps
        imp = None
        if n > 0:
            uc = self._uc
            uc[0], uc[1], uc[2], uc[3] = uc_norm     # (cheaper than uc[:] = for 4 values)
            wx, wy, wz = wind_enu
            h = self._hit
            if rk4_steps(self.s, uc, self._p, wx, wy, wz, self.dt, n, self._work, self._deriv_out, self._acc, h) \
                    and h[0] > 0.0:
                imp = self._impact(h)
            self._steps = target
        self.t = self._steps * self.dt
        return imp

    def _impact(self, h) -> Impact:
        j, x, y, vz, vh, tilt = h.tolist()
        imp = Impact((self._steps + int(j)) * self.dt, x, y, vz, vh, math.degrees(tilt))
        self.impact = imp
        if self.crash is None and imp.crash:
            self.crash = imp
        return imp

    @property
    def rotor_work(self) -> float:
        """The integral of sum_i u_i^1.5 dt since the start (N^1.5 s): rotor power
        over time, for the battery (battery.py)."""
        return float(self._acc[0])

    def accel_enu(self):
        """(x'', y'', z'') at the end of the last step, ENU m/s^2 (Eq. 1, with that
        step's wind); resting on the ground, what the ground lets through (no sinking,
        no sliding)."""
        ax, ay, az = self._deriv_out[3:6].tolist()
        if self.s[2] <= 0.0:
            return 0.0, 0.0, az if az > 0.0 else 0.0
        return ax, ay, az
