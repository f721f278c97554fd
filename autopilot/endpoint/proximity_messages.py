"""The proximity sensor as telemetry (issue 16): OBSTACLE_DISTANCE (the last scan, as it
came in: body frame or north aligned) and DISTANCE_SENSOR, as ArduCopter sends its
proximity sensor: one message per 45-degree sector (orientation MAV_SENSOR_ROTATION_NONE
... YAW_315, the nearest return in it), a sector per message in turn. Nothing before a
scan has come, nor once it is older than STALE_S."""
from __future__ import annotations

import math

from ..common.frames import bearing_enu_to_frd_deg, sector_bearing_enu
from ..mavlink.dialect import mav
from ..mavlink.proximity import encode, obstacle_distance_fields
from .fields import MessageBuilder, _i

STALE_S = 1.0     # a scan older than this (s of sim time) is not sent
U16 = (0, 65535)


class ProximityMessages(MessageBuilder):
    def __init__(self, vs):
        super().__init__(vs)
        self._sector = 0

    def _scan(self):
        sc = self._st().proximity
        meas = self.vs.meas
        if sc is None or meas is None or meas.t - sc.t > STALE_S or len(sc.angles_deg) < 2:
            return None
        return sc

    def obstacle_distance(self):
        sc = self._scan()
        if sc is None:
            return None
        inc = sc.angles_deg[1] - sc.angles_deg[0]
        frame = mav.MAV_FRAME_BODY_FRD if sc.body_frd else mav.MAV_FRAME_GLOBAL
        f = obstacle_distance_fields(int(sc.t * 1e6), sc.ranges_m, sc.min_m, sc.max_m, inc, sc.angles_deg[0],
                                     frame=frame)
        return encode(f)

    def distance_sensor(self):
        sc = self._scan()
        if sc is None:
            return None
        k = self._sector
        self._sector = (k + 1) % 8
        psi = self.vs.meas.psi
        best = math.inf
        for a, r in zip(sc.angles_deg, sc.ranges_m):
            if r != r:
                continue
            body = a % 360.0 if sc.body_frd else bearing_enu_to_frd_deg(sector_bearing_enu(a, psi, False), psi)
            if int(((body + 22.5) % 360.0) // 45.0) == k:
                best = min(best, r)
        cur = sc.max_m + 0.01 if best == math.inf else best
        return mav.MAVLink_distance_sensor_message(
            self._ms(), _i(sc.min_m * 100, U16), _i(sc.max_m * 100, U16), _i(cur * 100, U16),
            mav.MAV_DISTANCE_SENSOR_LASER, 0, k, 0)
