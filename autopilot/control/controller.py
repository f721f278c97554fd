"""Motion control, the composition of this layer: a Setpoint in, four PWM commands out.

    course + speed | velocity  --velocity loops-->  theta_d, phi_d   (+ yaw target psi_d)
    height target              --PID Eq. 14----->  uz (+ hover feed-forward)
    attitude targets           --fuzzy-PD Eq. 15-17-->  u_theta, u_phi, u_psi
    (uz, u_theta, u_phi, u_psi) --inverse Eq. 2, Eq. 3-->  uc1..uc4 / uc_max

Gains are pushed in with `configure(ControlConfig)`; plain floats throughout (250 Hz).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..common.frames import wrap_pi
from ..common.frames import GRAVITY_MPS2
from ..common.messages import COURSE, MOTORS_IDLE, MOTORS_OFF, VELOCITY, ControlStatus
from .airframe import QBALL_X4, Airframe
from .attitude import FuzzyPD
from .height import HeightPID
from .kernel import compiled_for, kernel_config
from .mixer import Mixer
from .velocity import VelocityLoops

IDLE_PWM = (0.05, 0.05, 0.05, 0.05)   # armed on the ground
OFF_PWM = (0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class FuzzyRange:
    """Eq. 16's gain ranges and the universes that normalise e and de (Eq. 17)."""
    kp_min: float
    kp_max: float
    kd_min: float
    kd_max: float
    e_range: float
    de_range: float


@dataclass(frozen=True, slots=True)
class ControlConfig:
    yaw: FuzzyRange = FuzzyRange(0.64, 1.44, 0.22, 0.48, 0.3, 1.0)
    pitch: FuzzyRange = FuzzyRange(0.48, 1.08, 0.168, 0.36, 0.3, 1.5)
    roll: FuzzyRange = FuzzyRange(0.48, 1.08, 0.168, 0.36, 0.3, 1.5)
    hgt_kp: float = 5.6
    hgt_ki: float = 1.0
    hgt_kd: float = 5.6
    hgt_imax_N: float = 3.0
    hgt_climb_max_mps: float = 3.5      # the height loop's own bounds (docs/paper.md §9): above
    hgt_descent_max_mps: float = 3.5    # the rates guidance asks (WPNAV_SPEED_UP/_DN, TKOFF_SPEED)
    hgt_accel_max_mps2: float = 7.4     # and 0.75 g of vertical acceleration (what the rotors have above hover)
    vel_kp: float = 1.0
    vel_ki: float = 0.3
    vel_lat_kp: float = 3.0
    angle_max_deg: float = 35.0
    airframe: Airframe = QBALL_X4


class Controller:
    def __init__(self, cfg: ControlConfig | None = None):
        cfg = cfg or ControlConfig()
        self.yaw = FuzzyPD(*_fz(cfg.yaw))
        self.pitch = FuzzyPD(*_fz(cfg.pitch))
        self.roll = FuzzyPD(*_fz(cfg.roll))
        self.height = HeightPID(cfg.hgt_kp, cfg.hgt_ki, cfg.hgt_kd, cfg.hgt_imax_N, cfg.airframe.mass_kg,
                                cfg.hgt_climb_max_mps, cfg.hgt_descent_max_mps, cfg.hgt_accel_max_mps2)
        self.velocity = VelocityLoops(cfg.vel_kp, cfg.vel_ki, cfg.vel_lat_kp, math.radians(cfg.angle_max_deg))
        self.status = ControlStatus()
        # the three laws' last gains in one array, which the compiled stage writes
        self._gains = np.array([self.pitch.kp, self.pitch.kd, self.roll.kp, self.roll.kd, self.yaw.kp, self.yaw.kd])
        self.pitch.gains, self.roll.gains, self.yaw.gains = self._gains[0:2], self._gains[2:4], self._gains[4:6]
        self.configure(cfg)

    def configure(self, cfg: ControlConfig) -> None:
        self.cfg = cfg
        self.yaw.configure(*_fz(cfg.yaw))
        self.pitch.configure(*_fz(cfg.pitch))
        self.roll.configure(*_fz(cfg.roll))
        a = cfg.airframe
        self.height.configure(cfg.hgt_kp, cfg.hgt_ki, cfg.hgt_kd, cfg.hgt_imax_N, a.mass_kg,
                              cfg.hgt_climb_max_mps, cfg.hgt_descent_max_mps, cfg.hgt_accel_max_mps2)
        self.velocity.configure(cfg.vel_kp, cfg.vel_ki, cfg.vel_lat_kp, math.radians(cfg.angle_max_deg))
        self.mixer = Mixer(a.arm_m, a.cm_m, a.km_N, a.uc_max)
        objs = (self.pitch, self.roll, self.yaw, self.mixer, self.height, self.velocity)
        self._kcfg = np.array(kernel_config(*objs))
        self._kernel = compiled_for(*objs)      # None: the interpreted classes

    def reset(self) -> None:
        self.height.reset()
        self.velocity.reset()

    def step(self, sp, m, dt: float):
        """Setpoint sp, measurement m, dt (s) -> four PWM commands in 0..1 of uc_max."""
        st = self.status
        if sp.motors == MOTORS_OFF:
            self.reset()
            st.pwm = OFF_PWM
            return OFF_PWM
        if sp.motors == MOTORS_IDLE:
            self.reset()
            st.pwm = IDLE_PWM
            return IDLE_PWM
        kern = self._kernel
        if kern is None:
            return self._interpreted_step(sp, m, dt)
        # the velocity loops' course loop, the attitude targets, the height loop, Eq.
        # 15-17 and the mixer compiled (control/kernel.py): the same floats; NaN out
        # (where the interpreted code raises, or meets a NaN) runs the interpreted path
        vel = self.velocity
        h = self.height
        theta, phi, psi = m.theta, m.phi, m.psi
        hz = sp.horizontal
        psi_d = sp.yaw_rad
        vx, vy = m.vx, m.vy
        if sp.vertical:          # (after the velocity loops in the interpreted order: a
            try:                 # raise here hands over, so that they run first)
                uz = self.manual_thrust(sp.throttle, theta, phi)
            except ValueError:
                uz = math.nan
            height_on = False
        else:
            uz = 0.0
            height_on = True
        if hz == COURSE:
            uz, zi, theta_d, phi_d, ui, ts, pwm = kern(
                self._kcfg, self._gains, height_on, 0, uz, dt, sp.z_m, sp.vz_mps, m.z, m.vz, h.z_int,
                0.0, theta, m.theta_rate, 0.0, phi, m.phi_rate, psi_d, psi, m.psi_rate,
                sp.speed_mps, sp.course_rad, vx, vy, sp.accel_fwd_mps2, math.hypot(vx, vy), vel.u_int,
                vel.turn_sign)
        else:
            if hz == VELOCITY:
                ax, ay, hz = *vel.hold_accel(sp.vx_mps, sp.vy_mps, vx, vy, psi), 1
            else:
                ax, ay, hz = sp.theta_d_rad, sp.phi_d_rad, 2
            uz, zi, theta_d, phi_d, ui, ts, pwm = kern(
                self._kcfg, self._gains, height_on, hz, uz, dt, sp.z_m, sp.vz_mps, m.z, m.vz, h.z_int,
                ax, theta, m.theta_rate, ay, phi, m.phi_rate, psi_d, psi, m.psi_rate,
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, vel.u_int, vel.turn_sign)
        if pwm[0] != pwm[0]:
            return self._interpreted_step(sp, m, dt)
        h.z_int = zi
        vel.u_int = ui
        vel.turn_sign = ts
        st.theta_d, st.phi_d, st.psi_d, st.uz_N = theta_d, phi_d, psi_d, uz
        st.pwm = pwm
        return pwm

    def _interpreted_step(self, sp, m, dt: float):
        """The step by the classes themselves (the definitions the kernel reproduces):
        without the kernel, or where it hands over."""
        st = self.status
        vel = self.velocity
        theta, phi, psi = m.theta, m.phi, m.psi
        hz = sp.horizontal
        psi_d = sp.yaw_rad
        if hz == COURSE:
            ax, ay = vel.cruise_accel(dt, sp.speed_mps, sp.course_rad, m.vx, m.vy, psi, sp.accel_fwd_mps2)
        elif hz == VELOCITY:
            ax, ay = vel.hold_accel(sp.vx_mps, sp.vy_mps, m.vx, m.vy, psi)
        else:                        # ATTITUDE: a pilot's lean angles (guidance/pilot.py)
            ax, ay = sp.theta_d_rad, sp.phi_d_rad
        tilt = hz == COURSE or hz == VELOCITY
        theta_d, phi_d = vel.attitude_targets(ax, ay) if tilt else (ax, ay)
        if sp.vertical:              # THRUST: STABILIZE's throttle stick
            uz = self.manual_thrust(sp.throttle, theta, phi)
        else:
            uz = self.height.thrust(dt, sp.z_m, sp.vz_mps, m.z, m.vz, theta, phi)
        # Eq. 15-17
        u_th = self.pitch.torque(theta_d - theta, m.theta_rate)
        u_ph = self.roll.torque(phi_d - phi, m.phi_rate)
        u_ps = self.yaw.torque(wrap_pi(psi_d - psi), m.psi_rate)
        st.theta_d, st.phi_d, st.psi_d, st.uz_N = theta_d, phi_d, psi_d, uz
        st.pwm = self.mixer.mix(uz, u_th, u_ph, u_ps)
        return st.pwm

    def manual_thrust(self, throttle: float, theta: float, phi: float) -> float:
        """STABILIZE's throttle stick (0..1) -> the collective uz (N): mid stick the
        hover thrust (Copter::get_pilot_desired_throttle's curve, in two straight
        pieces), full stick all four rotors' thrust, divided by cos theta cos phi as
        ArduCopter's angle boost (ATC_ANGLE_BOOST)."""
        self.height.reset()
        a = self.cfg.airframe
        hover = a.mass_kg * GRAVITY_MPS2
        full = 4.0 * a.km_N * a.uc_max
        t = min(max(throttle, 0.0), 1.0)
        uz = hover * t / 0.5 if t < 0.5 else hover + (full - hover) * (t - 0.5) / 0.5
        ct = math.cos(theta) * math.cos(phi)
        return uz / (ct if ct > 0.5 else 0.5)


def _fz(r: FuzzyRange):
    return r.kp_min, r.kp_max, r.kd_min, r.kd_max, r.e_range, r.de_range
