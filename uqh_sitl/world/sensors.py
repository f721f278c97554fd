"""Sensors (seeded noise on the plant's truth) and wind (mean + Gauss-Markov gusts)."""
from __future__ import annotations

import math
import random

from autopilot.common.frames import imu_body_frd, isa_pressure_pa, isa_temperature_c
from autopilot.common.messages import ImuSample, Measurement
from autopilot.mavlink.simlink import HIL_SENSOR_FIELDS


class Sensors:
    """White Gaussian noise per exchange step, 1-sigma per axis.

    noise keys: position (m), velocity (m/s), heading_deg, attitude_deg (roll, pitch),
    rate_dps (angular rates)."""

    def __init__(self, noise: dict | None = None, seed: int = 0):
        n = noise or {}
        self.sp = float(n.get("position", 0.0))
        self.sv = float(n.get("velocity", 0.0))
        self.sh = math.radians(float(n.get("heading_deg", 0.0)))
        self.sa = math.radians(float(n.get("attitude_deg", 0.0)))
        self.sr = math.radians(float(n.get("rate_dps", 0.0)))
        self.rng = random.Random(seed * 7919 + 1)
        self.noisy = any((self.sp, self.sv, self.sh, self.sa, self.sr))

    def measure(self, s, t: float) -> Measurement:
        """s: plant state vector (see uqh_sitl.model.plant)."""
        return Measurement(t, *self.values(s.tolist()))

    def values(self, s) -> tuple:
        """The measured (x, y, z, vx, vy, vz, phi, theta, psi, phi_rate, theta_rate,
        psi_rate) from the plant state as a list of floats (measure() without the
        Measurement: the same noise draws in the same order)."""
        if not self.noisy:
            return tuple(s[:12])
        g = self.rng.gauss
        sp, sv, sa, sr = self.sp, self.sv, self.sa, self.sr
        return (s[0] + g(0, sp), s[1] + g(0, sp), s[2] + g(0, sp),
                s[3] + g(0, sv), s[4] + g(0, sv), s[5] + g(0, sv),
                s[6] + g(0, sa), s[7] + g(0, sa), s[8] + g(0, self.sh),
                s[9] + g(0, sr), s[10] + g(0, sr), s[11] + g(0, sr))


class Imu:
    """The IMU and barometer of one step, from the truth (noise-free [decision]):
    specific force (the plant's acceleration minus gravity, in body FRD), body angular
    rates from the Euler rates, ISA static pressure and temperature at the AMSL altitude
    (home altitude + z)."""

    def __init__(self, home_alt_m: float = 0.0, gravity_mps2: float = 9.81):
        self.alt0 = float(home_alt_m)
        self.g = gravity_mps2

    def hil_sensor_fields(self, plant, t_us: int) -> tuple:
        """HIL_SENSOR's fields now (autopilot/mavlink/simlink.py hil_sensor_fields),
        built directly: this runs at every exchange step."""
        s = plant.s.tolist()
        ax, ay, az = plant.accel_enu()
        h = self.alt0 + s[2]
        fx, fy, fz, p, q, r = imu_body_frd(s[6], s[7], s[8], ax, ay, az + self.g, s[9], s[10], s[11])
        return (t_us, fx, fy, fz, p, q, r, 0.0, 0.0, 0.0, isa_pressure_pa(h) / 100.0, 0.0, h,
                isa_temperature_c(h), HIL_SENSOR_FIELDS, 0)

    def sample(self, plant, t: float) -> ImuSample:
        f = self.hil_sensor_fields(plant, 0)
        return ImuSample(t, *f[1:7], f[10] * 100.0, f[13])


class Wind:
    """ENU wind (m/s): mean plus first-order Gauss-Markov gusts of std `gust_std` and
    correlation time `tau_s`, advanced once per exchange step."""

    def __init__(self, mean=(0.0, 0.0), gust_std: float = 0.0, tau_s: float = 2.0, seed: int = 0):
        self.mean = (float(mean[0]), float(mean[1]))
        self.std = gust_std
        self.tau = tau_s
        self.gx = self.gy = 0.0
        self.rng = random.Random(seed * 104729 + 3)
        self._still = (self.mean[0] + 0.0, self.mean[1] + 0.0, 0.0)   # what step returns without gusts

    def step(self, dt: float):
        if not self.std > 0.0:
            return self._still
        a = math.exp(-dt / self.tau)
        b = self.std * math.sqrt(1.0 - a * a)
        self.gx = a * self.gx + b * self.rng.gauss(0, 1)
        self.gy = a * self.gy + b * self.rng.gauss(0, 1)
        return (self.mean[0] + self.gx, self.mean[1] + self.gy, 0.0)
