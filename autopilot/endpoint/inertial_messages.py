"""The inertial and air-data telemetry (RAW_IMU, SCALED_IMU, SCALED_PRESSURE, VIBRATION)
and EKF_STATUS_REPORT: the simulator's ImuSample when it sends one, else the figures
estimated from the measurement stream (autopilot/estimation/imu.py)."""
from __future__ import annotations

import math

from ..common.frames import GRAVITY_MPS2, rates_enu_to_ned
from ..estimation.imu import ImuEstimate, VibeMeter, world_to_body
from ..mavlink.dialect import mav
from .fields import (I16, ISA_P0_PA, ISA_T0_C, MAG_NED_MGAUSS, MessageBuilder, _att, _i, _round, euler_rates_to_body,
                     isa_pressure_pa)

# EKF_STATUS_REPORT flags
EKF_ATTITUDE = mav.EKF_ATTITUDE
EKF_GOOD_POSITION = (mav.EKF_VELOCITY_HORIZ | mav.EKF_VELOCITY_VERT | mav.EKF_POS_HORIZ_REL |
                     mav.EKF_POS_VERT_ABS | mav.EKF_PRED_POS_HORIZ_REL)
EKF_GOOD_ABSOLUTE = mav.EKF_POS_HORIZ_ABS | mav.EKF_PRED_POS_HORIZ_ABS
POS_GATE_M, VEL_GATE_MPS, YAW_GATE_RAD = 1.0, 1.0, 0.2   # EKF_STATUS_REPORT test-ratio scales


class InertialMessages(MessageBuilder):
    """The inertial builders and the estimate they fall back on."""

    def __init__(self, vs):
        super().__init__(vs)
        self.imu_est = ImuEstimate()
        self.imu_vibe = VibeMeter()       # from the simulator's ImuSample
        self._imu_seen = None

    def observe(self, m) -> None:
        """Every measurement (for the derived IMU figures), and the simulator's IMU
        sample when there is one (vibration from the simulated accelerations)."""
        self.imu_est.update(m)
        s = self.vs.flight.imu          # (the sample itself: a status every step would cost the lockstep)
        if s is not None and s is not self._imu_seen:
            self._imu_seen = s
            self.imu_vibe.update(s.t, (s.ax_mps2, s.ay_mps2, s.az_mps2))

    def ekf_status(self):
        """The estimator's state as EKF_STATUS_REPORT flags: attitude always measured;
        velocity and position (relative; absolute once the origin is known) while the
        simulator sends them (Measurement.pos_valid), constant-position mode while not.
        Test ratios from the residuals of a constant-velocity prediction."""
        vs = self.vs
        m = vs.meas
        if m is None:
            return mav.MAVLink_ekf_status_report_message(mav.EKF_UNINITIALIZED, 0, 0, 0, 0, 0, 0)
        flags = EKF_ATTITUDE
        if m.pos_valid:
            flags |= EKF_GOOD_POSITION
            if vs.origin is not None:
                flags |= EKF_GOOD_ABSOLUTE
        else:
            flags |= mav.EKF_CONST_POS_MODE
        e = self.imu_est
        return mav.MAVLink_ekf_status_report_message(
            flags, math.sqrt(e.vel_res2) / VEL_GATE_MPS, math.sqrt(e.pos_res2) / POS_GATE_M,
            math.sqrt(e.pos_res2) / POS_GATE_M, math.sqrt(e.yaw_res2) / YAW_GATE_RAD, 0.0, 0.0)

    def _imu(self):
        """(accel body m/s^2, gyro body rad/s, pressure Pa, temperature C) from the
        simulator's ImuSample when it sends one, else derived from the measurement."""
        vs = self.vs
        m = vs.meas
        if m is None:
            return None
        s = self._st().imu
        if s is not None:
            return ((s.ax_mps2, s.ay_mps2, s.az_mps2), (s.gx_radps, s.gy_radps, s.gz_radps), s.pressure_pa,
                    s.temperature_c)
        r, p, _y = _att(m.phi, m.theta, m.psi)
        dr, dp, dy = rates_enu_to_ned(m.phi_rate, m.theta_rate, m.psi_rate)
        alt = (vs.origin.alt_m if vs.origin else 0.0) + m.z
        temp = ISA_T0_C - 0.0065 * min(max(alt, -1000.0), 11000.0) if math.isfinite(alt) else ISA_T0_C
        return (self.imu_est.specific_force_body(m), euler_rates_to_body(r, p, dr, dp, dy),
                isa_pressure_pa(alt) if math.isfinite(alt) else ISA_P0_PA, temp)

    def _mag(self):
        m = self.vs.meas
        r, p, y = _att(m.phi, m.theta, m.psi)
        return world_to_body(MAG_NED_MGAUSS, r, p, y)

    def _imu_fields(self):
        imu = self._imu()
        if imu is None:
            return None
        acc, gyro, _p, temp = imu
        mg = [_i(a * 1000.0 / GRAVITY_MPS2, I16) for a in acc]
        mrad = [_i(g * 1000.0, I16) for g in gyro]
        mag = [_i(v, I16) for v in self._mag()]
        return mg, mrad, mag, _i(_round(temp * 100), I16)

    def raw_imu(self):
        f = self._imu_fields()
        if f is None:
            return None
        mg, mrad, mag, temp = f
        return mav.MAVLink_raw_imu_message(self._us(), *mg, *mrad, *mag, 0, temp)

    def scaled_imu(self):
        f = self._imu_fields()
        if f is None:
            return None
        mg, mrad, mag, temp = f
        return mav.MAVLink_scaled_imu_message(self._ms(), *mg, *mrad, *mag, temp)

    def scaled_pressure(self):
        imu = self._imu()
        if imu is None:
            return None
        _a, _g, pressure, temp = imu
        return mav.MAVLink_scaled_pressure_message(self._ms(), pressure / 100.0, 0.0, _i(_round(temp * 100), I16), 0)

    def vibration(self):
        vs = self.vs
        if vs.meas is None:
            return None
        meter = self.imu_vibe if self._st().imu is not None else self.imu_est.vibe
        vib = meter.value()
        return mav.MAVLink_vibration_message(self._us(), *vib, 0, 0, 0)
