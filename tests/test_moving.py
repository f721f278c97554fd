"""Issue 16, continued (docs/notes/h-moving.md): the obstacle database's points as
ADSB_VEHICLE "OA_DB", moving obstacles in the world and the sensor, the database's
tracking of a moving cluster and flights with an obstacle crossing the leg."""
import math

import numpy as np
import pytest

from autopilot.mavlink.dialect import mav
from autopilot.mavlink.proximity import encode, obstacle_distance_fields


# -- 1. ADSB_VEHICLE "OA_DB" -----------------------------------------------------------------------
def _vehicle(params=None):
    from vehicle import Vehicle
    v = Vehicle(params=params)
    v.step(5)
    return v


def _companion_scan(v, ranges):
    """OBSTACLE_DISTANCE from a companion on the GCS link, body frame, 5 deg sectors."""
    v.send(encode(obstacle_distance_fields(int(v.t * 1e6), ranges, 0.2, 30.0, 5.0)))


def _wall_ahead(d=20.0, half=4):
    r = [math.inf] * 72
    for k in list(range(half + 1)) + list(range(72 - half, 72)):
        r[k] = d / math.cos(math.radians(5.0 * min(k, 72 - k)))
    return r


def _oa_db(v):
    return [m for m in v.take("ADSB_VEHICLE") if m.callsign == "OA_DB"]


def test_the_database_points_go_out_as_adsb_vehicle_oa_db_with_ardupilots_fields():
    v = _vehicle()
    _companion_scan(v, _wall_ahead())
    v.step(2)
    db = v.flight.sensed.db
    live = np.nonzero(db.alive(v.t))[0]
    assert len(live) == 9
    v.step(int(3.0 / 0.004))                       # SR0_ADSB 5 Hz: one point per 0.2 s
    got = _oa_db(v)
    assert sorted(m.ICAO_address for m in got) == sorted(live.tolist())
    o = v.origin
    alt_mm = (o.alt_m + v.flight.status().meas.z) * 1000.0
    for m in got:
        k = m.ICAO_address
        x, y = o.to_enu(m.lat / 1e7, m.lon / 1e7)[:2]
        assert math.hypot(x - db.p[k, 0], y - db.p[k, 1]) < 0.05
        assert m.squawk == int(db.w[k] * 100.0) and 80 < m.squawk < 180      # 20 m x tan 2.5 deg ~ 0.87 m
        assert (m.emitter_type, m.tslc, m.flags, m.heading, m.hor_velocity, m.ver_velocity) == (255, 0, 0, 0, 0, 0)
        assert m.altitude_type == 0 and abs(m.altitude - alt_mm) < 1000
    # nothing new: nothing more is sent; a scan that reads clear removes them: radius 0, lat/lon 0
    v.step(250)
    assert _oa_db(v) == []
    _companion_scan(v, [math.inf] * 72)
    v.step(int(3.0 / 0.004))
    gone = _oa_db(v)
    assert sorted(m.ICAO_address for m in gone) == sorted(live.tolist())
    assert all(m.squawk == 0 and m.lat == 0 and m.lon == 0 for m in gone)


def test_a_point_seen_again_is_sent_again_and_oa_db_output_below_2_sends_none():
    v = _vehicle()
    for _ in range(8):                              # the same wall every 0.5 s for 4 s
        _companion_scan(v, _wall_ahead())
        v.step(125)
    n = len(_oa_db(v))
    assert n > 9 + 5                                # re-sent as ArduPilot does (seen again >= 0.5 s later)
    w = _vehicle({"OA_DB_OUTPUT": 1})
    _companion_scan(w, _wall_ahead())
    w.step(750)
    assert len(w.flight.sensed.db.points(w.t)) == 9 and _oa_db(w) == []


@pytest.mark.process
def test_a_pymavlink_client_receives_the_oa_db_points_of_an_obstacle_the_simulator_senses(tmp_path):
    import yaml
    from pymavlink import mavutil
    from sitl import Sitl, free_port
    from autopilot.common.frames import GeoOrigin
    scn = {"name": "oa-db", "start": [0, 0], "path": [[0, 0], [120, 0]], "speed": 5, "duration": 60,
           "obstacles": [{"circle": {"center": [15, 0], "radius": 2}, "known": False}]}
    path = tmp_path / "oa.yaml"
    path.write_text(yaml.safe_dump(scn))
    port = free_port()
    with Sitl(tmp_path / "st", scenario=str(path), speed="4", gcs_ports=[port]) as s:
        c = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
        try:
            got, origin = {}, None
            for _ in range(3000):                  # each wait 0.1 s: bounded
                m = c.recv_match(type=["ADSB_VEHICLE", "HOME_POSITION"], blocking=True, timeout=0.1)
                if m is None:
                    continue
                if m.get_type() == "HOME_POSITION":
                    origin = origin or GeoOrigin(m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)
                elif m.callsign == "OA_DB" and m.squawk > 0:
                    got[m.ICAO_address] = m
                if origin is not None and len(got) >= 3:
                    break
            assert s.sim.poll() is None and s.ap.poll() is None
        finally:
            c.close()
    assert origin is not None and len(got) >= 3, f"{len(got)} OA_DB points heard"
    for m in got.values():
        x, y = origin.to_enu(m.lat / 1e7, m.lon / 1e7)
        assert abs(math.hypot(x - 15.0, y) - 2.0) < 0.3, (x, y)      # on the circle the sensor sees
        assert m.emitter_type == 255 and 0 < m.squawk < 100
