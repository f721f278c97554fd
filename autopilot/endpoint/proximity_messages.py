"""The proximity sensor as telemetry (issue 16): OBSTACLE_DISTANCE (the last scan, as it
came in: body frame or north aligned) and DISTANCE_SENSOR, as ArduCopter sends its
proximity sensor: one message per 45-degree sector (orientation MAV_SENSOR_ROTATION_NONE
... YAW_315, the nearest return in it), a sector per message in turn. Nothing before a
scan has come, nor once it is older than STALE_S.

The obstacle database's points as ADSB_VEHICLE with callsign "OA_DB", as ArduPilot's
AP_OADatabase sends them (docs/contract.md, ADSB_VEHICLE): ICAO_address the point's
slot, lat / lon where it is, squawk its radius (cm), heading, velocities, tslc and
flags 0, emitter_type 255; one message per period of the ADSB stream (SRn_ADSB), the
next point due in turn: one not sent yet, moved or resized since, or seen again 0.5 s
or more after it was last sent; a point that expired or was cleared is sent once more
with radius 0 and lat / lon 0 (the ground station drops it). OA_DB_OUTPUT 0 or 1 sends
none: the points are of ArduPilot's "normal" importance, sent at 2 and 3."""
from __future__ import annotations

import math

from ..common.frames import bearing_enu_to_frd_deg, sector_bearing_enu
from ..mavlink.dialect import mav
from ..mavlink.proximity import encode, obstacle_distance_fields
from .fields import MessageBuilder, _deg7, _i

STALE_S = 1.0     # a scan older than this (s of sim time) is not sent
U16 = (0, 65535)
OA_DB_CALLSIGN = b"OA_DB"
OA_DB_RESEND_S = 0.5     # a point seen again this long after it was sent is due again
OA_DB_NORMAL = 2         # OA_DB_OUTPUT from which "normal" items (all of uqh's) are sent


class ProximityMessages(MessageBuilder):
    def __init__(self, vs):
        super().__init__(vs)
        self._sector = 0
        self._sent: dict = {}     # slot -> (x, y, radius, seen) as last sent
        self._next_slot = 0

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

    def adsb_vehicle(self):
        """The next obstacle-database point due (ADSB_VEHICLE "OA_DB"), or None."""
        db = self._st().oa_db
        if db is None or self.vs.origin is None or self.vs.p["OA_DB_OUTPUT"] < OA_DB_NORMAL:
            return None
        due = self._due_items(db)
        if not due:
            return None
        slot = min(due, key=lambda k: (k - self._next_slot) % (1 << 16))   # in turn from the last one sent
        self._next_slot = slot + 1
        item = due[slot]
        if item is None:                                   # gone: radius 0 tells the ground station
            del self._sent[slot]
            lat = lon = 0
            radius = 0.0
        else:
            self._sent[slot] = item
            lat, lon = (_deg7(v) for v in self.vs.origin.to_latlon(item[0], item[1]))
            radius = item[2]
        m = self.vs.meas
        alt_mm = _i((self.vs.origin.alt_m + m.z) * 1000.0) if m is not None and m.z == m.z else 0
        return mav.MAVLink_adsb_vehicle_message(
            slot, lat, lon, mav.ADSB_ALTITUDE_TYPE_PRESSURE_QNH, alt_mm, 0, 0, 0, OA_DB_CALLSIGN, 255, 0, 0,
            _i(radius * 100.0, U16))

    def _due_items(self, db) -> dict:
        """slot -> (x, y, radius, seen) of the live points due to be sent, or None for a
        point sent before that is no longer live."""
        due = {}
        live = set()
        for k, x, y, r, seen in zip(db.slot, db.x_m, db.y_m, db.radius_m, db.seen_s):
            live.add(k)
            old = self._sent.get(k)
            if old is None or abs(old[0] - x) + abs(old[1] - y) > 0.01 or abs(old[2] - r) > 0.005 or \
                    seen - old[3] >= OA_DB_RESEND_S:
                due[k] = (x, y, r, seen)
        for k in self._sent:
            if k not in live:
                due[k] = None
        return due
