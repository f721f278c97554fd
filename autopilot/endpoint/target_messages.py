"""What the vehicle is flying to, as telemetry: POSITION_TARGET_LOCAL_NED,
POSITION_TARGET_GLOBAL_INT (the navigator's destination, the setpoint's velocity and
yaw) and ATTITUDE_TARGET (control's attitude targets and thrust)."""
from __future__ import annotations

import math

from ..common.frames import enu_to_ned
from ..common.messages import COURSE, FlyLeg, HoldAt, LandAt, MotorsIdle, MotorsOff, TakeOff
from ..mavlink.dialect import mav
from .fields import MessageBuilder, _att, _deg7, _latlon, _yaw, euler_to_quat


class TargetMessages(MessageBuilder):
    def _target(self):
        """(x, y, z) ENU of the navigator's destination, the setpoint's velocity (ENU),
        vertical rate, yaw -> or None when the motors are off or idle."""
        vs = self.vs
        fs = self._st()
        tgt = fs.nav.target
        if isinstance(tgt, (MotorsOff, MotorsIdle)) or vs.meas is None:
            return None
        sp = fs.setpoint
        if isinstance(tgt, FlyLeg):
            x, y = tgt.x1_m, tgt.y1_m
        elif isinstance(tgt, (TakeOff, HoldAt)):
            x, y = tgt.x_m, tgt.y_m
        elif isinstance(tgt, LandAt):
            x, y = tgt.x_m, tgt.y_m
        else:
            x, y = vs.meas.x, vs.meas.y
        if sp.horizontal == COURSE:
            vx, vy = sp.speed_mps * math.cos(sp.course_rad), sp.speed_mps * math.sin(sp.course_rad)
        else:
            vx, vy = sp.vx_mps, sp.vy_mps
        return x, y, sp.z_m, vx, vy, sp.vz_mps, sp.yaw_rad

    # position, velocity and yaw used; acceleration, force and yaw rate ignored
    TARGET_MASK = (mav.POSITION_TARGET_TYPEMASK_AX_IGNORE | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE |
                   mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE | mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)

    def position_target_local(self):
        t = self._target()
        if t is None:
            return None
        x, y, z, vx, vy, vz, yaw = t
        n, e, d = enu_to_ned(x, y, z)
        vn, ve, vd = enu_to_ned(vx, vy, vz)
        return mav.MAVLink_position_target_local_ned_message(self._ms(), mav.MAV_FRAME_LOCAL_NED, self.TARGET_MASK,
                                                             n, e, d, vn, ve, vd, 0, 0, 0, _yaw(yaw), 0)

    def position_target_global(self):
        t = self._target()
        if t is None or self.vs.origin is None:
            return None
        x, y, z, vx, vy, vz, yaw = t
        lat, lon = _latlon(self.vs.origin, x, y)
        vn, ve, vd = enu_to_ned(vx, vy, vz)
        return mav.MAVLink_position_target_global_int_message(
            self._ms(), mav.MAV_FRAME_GLOBAL_INT, self.TARGET_MASK, _deg7(lat), _deg7(lon), self.vs.origin.alt_m + z,
            vn, ve, vd, 0, 0, 0, _yaw(yaw), 0)

    def attitude_target(self):
        """Control's attitude targets (ControlStatus) as a quaternion and the collective
        thrust as 0..1 of the four rotors' maximum; body rates ignored."""
        vs = self.vs
        if vs.meas is None:
            return None
        c = self._st().control
        q = euler_to_quat(*_att(c.phi_d, c.theta_d, c.psi_d))
        p = vs.p
        umax = 4.0 * p["VEH_KM"] * p["VEH_UC_MAX"]
        thrust = min(max(c.uz_N / umax, 0.0), 1.0) if math.isfinite(c.uz_N) else 0.0
        mask = (mav.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE | mav.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE |
                mav.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
        return mav.MAVLink_attitude_target_message(self._ms(), mask, list(q), 0, 0, 0, thrust)
