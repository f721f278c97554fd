"""The endpoint never dies on input (issue 9), in memory: every handler fed nonsense
(hypothesis over message fields: NaN, +-inf, extreme integers, wrong targets, unknown
enums), every stream built from extreme measurements and packed, an exception inside a
handler caught and logged, signing that cannot be locked out or replayed, storage that
is checked on load, parameters in ArduCopter's units and ranges."""
import json
import math
import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tools.examples import n_examples

from autopilot.common.events import StatusText
from autopilot.common.frames import GeoOrigin
from autopilot.common.messages import Measurement
from autopilot.endpoint import commands
from autopilot.endpoint.server import VehicleServer
from autopilot.endpoint.storage import Storage
from autopilot.flight import FlightStack
from autopilot.mavlink.dialect import mav
from autopilot.mavlink.items import MISSION, Item, scenario_mission_items
from autopilot.mavlink.wire import MavWire, fit
from autopilot.params import SPECS, Params
from uqh_sitl.scenarios.scenario import load_scenario
from vehicle import Vehicle

SCN = load_scenario("paper-2")
ORIGIN = GeoOrigin(*SCN.home)
MISSION_ITEMS = scenario_mission_items(SCN, ORIGIN)
NASTY_FLOATS = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, 0.5, 3.4028234663852886e38,
                -3.4028234663852886e38, 1e-45, 1e30, -1e30, 2147483648.0, -2147483649.0, 4294967296.0, 21196.0]
FLOATS = st.one_of(st.sampled_from(NASTY_FLOATS), st.floats(width=32))
INT_RANGES = {"int8_t": (-2 ** 7, 2 ** 7 - 1), "uint8_t": (0, 2 ** 8 - 1), "int16_t": (-2 ** 15, 2 ** 15 - 1),
              "uint16_t": (0, 2 ** 16 - 1), "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint32_t": (0, 2 ** 32 - 1),
              "int64_t": (-2 ** 63, 2 ** 63 - 1), "uint64_t": (0, 2 ** 64 - 1)}
SETTINGS = settings(max_examples=n_examples(150), deadline=None, suppress_health_check=list(HealthCheck))


def _int(t):
    lo, hi = INT_RANGES[t]
    return st.one_of(st.sampled_from([lo, hi, 0, 1, -1 if lo < 0 else 2, hi - 1]), st.integers(lo, hi))


def _field(ftype, length):
    base = ftype.split("[")[0]
    if base == "char":
        return st.binary(max_size=max(length, 1))
    one = FLOATS if base in ("float", "double") else _int(base)
    return st.lists(one, min_size=length, max_size=length) if length else one


def message_of(cls, target=st.sampled_from([1, 0, 1, 1, 2, 255])):
    """A strategy for messages of class cls with any field values (targets mostly us)."""
    alen = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    fields = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        if name == "target_system":
            fields.append(target)
        elif name == "target_component":
            fields.append(st.sampled_from([1, 0, 1, 190]))
        else:
            fields.append(_field(ftype, alen[name]))
    return st.tuples(*fields).map(lambda args: cls(*args))


@pytest.fixture(scope="module")
def flying():
    """One vehicle hovering in GUIDED at 10 m, shared by the examples of a test."""
    v = Vehicle("paper-2")
    v.step(5)
    assert v.command(mav.MAV_CMD_DO_SET_MODE, 1, 4) == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == mav.MAV_RESULT_ACCEPTED
    v.run_until(lambda: v.pos[2] > 9.5, 20, "the climb")
    return v


def _still_fine(v):
    """No internal error, finite navigation target, and a parameter read answered."""
    assert v.server.errors == 0
    tgt = v.flight.nav.target
    for f in getattr(tgt, "__slots__", ()):
        val = getattr(tgt, f)
        if isinstance(val, float) and f not in ("z_m", "radius_m", "next_speed_mps", "next_z_m"):   # NaN: keep, default, unchanged
            assert math.isfinite(val), (tgt, f)
    v.inbox.clear()
    v.send(mav.MAVLink_param_request_read_message(1, 1, b"GD_TS", -1))
    assert v.take("PARAM_VALUE")


CMDS = sorted(commands.HANDLERS) + [31999, 0, 65535]


@SETTINGS
@given(data=st.data())
def test_every_command_with_any_parameters_gets_one_ack(flying, data):
    v = flying
    is_int = data.draw(st.booleans())
    cmd = data.draw(st.sampled_from(CMDS))
    params = data.draw(st.lists(FLOATS, min_size=7, max_size=7))
    if is_int:
        x, y = data.draw(_int("int32_t")), data.draw(_int("int32_t"))
        frame = data.draw(st.sampled_from([0, 3, 5, 6, 1, 255]))
        m = mav.MAVLink_command_int_message(1, 1, frame, cmd, 0, 0, *params[:4], x, y, params[6])
    else:
        m = mav.MAVLink_command_long_message(1, 1, cmd, 0, *params)
    # keep the vehicle flying: commands that would end the flight are sent to another system
    if cmd in (mav.MAV_CMD_COMPONENT_ARM_DISARM, mav.MAV_CMD_NAV_LAND, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH,
               mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN) and not any(map(math.isinf, params)):
        m.target_system = 2
    v.inbox.clear()
    v.send(m)
    acks = v.take("COMMAND_ACK")
    if m.target_system == 2:
        assert not acks
    else:
        assert len(acks) == 1 and acks[0].command == cmd
        assert acks[0].result in (0, 1, 2, 3, 4, 5)
        if any(isinstance(p, float) and math.isinf(p) for p in params[:4] + ([] if is_int else params[4:])):
            if cmd in commands.HANDLERS:
                assert acks[0].result == mav.MAV_RESULT_DENIED
    v.step(2)
    _still_fine(v)


TYPES = [getattr(mav, n) for n in dir(mav) if n.startswith("MAVLink_") and n.endswith("_message")
         and n not in ("MAVLink_message",)]
# what would legitimately end the flight or change the vehicle's identity is left out
# here (it has its own tests): arming, modes, signing, reboots, mission changes
SKIP = {"SETUP_SIGNING", "SET_MODE", "MISSION_CLEAR_ALL", "MISSION_COUNT", "COMMAND_LONG", "COMMAND_INT",
        "MISSION_SET_CURRENT", "COMMAND_ACK", "COMMAND_CANCEL"}


@SETTINGS
@given(data=st.data())
def test_any_message_of_any_type_with_any_fields(flying, data):
    v = flying
    cls = data.draw(st.sampled_from([c for c in TYPES if c.msgname not in SKIP]))
    m = data.draw(message_of(cls))
    if cls.msgname == "PARAM_SET":
        m.param_value = data.draw(st.sampled_from([math.nan, math.inf, -math.inf, 1e30, -1e30]))
    if cls.msgname in ("SET_POSITION_TARGET_GLOBAL_INT", "SET_POSITION_TARGET_LOCAL_NED"):
        m.type_mask |= 0b111                       # no go-to: the flight stays where it is
    v.inbox.clear()
    v.send(m)
    v.step(1)
    _still_fine(v)


@SETTINGS
@given(m=message_of(mav.MAVLink_set_position_target_local_ned_message, st.just(1)))
def test_position_targets_with_bad_numbers_are_ignored(flying, m):
    v = flying
    before = v.flight.nav.target
    m.coordinate_frame = mav.MAV_FRAME_LOCAL_NED
    m.type_mask = 0b110111111000
    bad = not all(math.isfinite(f) and abs(f) <= 1e5 for f in (m.x, m.y, m.z))
    v.send(m)
    if bad:
        assert v.flight.nav.target is before
    v.step(1)
    _still_fine(v)
    if not bad:   # fly back
        v.send(mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0b110111111000, -20.0, 5.0, -10.0,
                                                                  0, 0, 0, 0, 0, 0, 0, 0))


def test_the_crashers_of_issue_9_are_answered():
    """The measured killers: SET_MESSAGE_INTERVAL whose answer does not fit,
    COMMAND_* with NaN or huge parameters, MISSION_ITEM_INT with extreme values, a
    legacy MISSION_ITEM with NaN coordinates, SET_POSITION_TARGET_GLOBAL_INT with NaN."""
    v = Vehicle()
    v.step(5)
    for p1, p2 in ((30, 1e12), (30, math.nan), (1e9, 1000), (math.inf, 1), (30, -math.inf), (-1, 10)):
        assert v.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, p1, p2) == mav.MAV_RESULT_DENIED
    assert v.command(mav.MAV_CMD_GET_MESSAGE_INTERVAL, 1e9) == mav.MAV_RESULT_DENIED
    assert v.command(mav.MAV_CMD_REQUEST_MESSAGE, math.nan) == mav.MAV_RESULT_DENIED
    assert v.command(mav.MAV_CMD_DO_SET_MODE, 1, 1e30) == mav.MAV_RESULT_DENIED
    assert v.command(mav.MAV_CMD_DO_SET_MODE, math.nan, 4) == mav.MAV_RESULT_DENIED
    assert v.command(mav.MAV_CMD_DO_CHANGE_SPEED, 1, math.nan) == mav.MAV_RESULT_DENIED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, math.nan) == mav.MAV_RESULT_DENIED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 2) == mav.MAV_RESULT_UNSUPPORTED
    assert v.command(mav.MAV_CMD_DO_REPOSITION, -1, 0, 0, 0, 2 ** 31 - 1, 2 ** 31 - 1, 10, is_int=True,
                     frame=6) == mav.MAV_RESULT_DENIED
    assert v.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, math.inf) == mav.MAV_RESULT_DENIED
    v.poll()
    assert any("refused" in t.text for t in v.take("STATUSTEXT"))
    # MISSION_ITEM_INT / MISSION_ITEM: the upload ends with the field's error, the old mission stays
    from test_endpoint import upload
    assert upload(v, MISSION_ITEMS) == mav.MAV_MISSION_ACCEPTED
    v.send(mav.MAVLink_mission_count_message(1, 1, 3, MISSION))
    v.send(Item(0, 5, 16).to_msg(1, 1))
    v.send(mav.MAVLink_mission_item_message(1, 1, 1, 6, 16, 0, 1, 0, 0, 0, 0, math.nan, 6.0, 10, MISSION))
    acks = v.take("MISSION_ACK")
    assert [a.type for a in acks] == [mav.MAV_MISSION_INVALID_PARAM5_X]
    v.send(mav.MAVLink_mission_count_message(1, 1, 2, MISSION))
    v.send(Item(0, 5, 16).to_msg(1, 1))
    v.send(mav.MAVLink_mission_item_int_message(1, 1, 1, 6, 16, 0, 1, math.inf, 0, 0, 0, 1, 1, 10, MISSION))
    assert [a.type for a in v.take("MISSION_ACK")] == [mav.MAV_MISSION_INVALID_PARAM1]
    v.send(mav.MAVLink_mission_count_message(1, 1, 2, MISSION))
    v.send(Item(0, 5, 16).to_msg(1, 1))
    v.send(mav.MAVLink_mission_item_int_message(1, 1, 1, 6, 178, 0, 1, 1, 5, 0, 0, 2 ** 31 - 1, -2 ** 31, 3.4e38,
                                                MISSION))
    v.take("MISSION_ACK")
    from test_endpoint import download
    got = download(v)          # whatever the mission check kept downloads (the packer never fails)
    assert len(got) >= 1 and v.server.errors == 0
    # a go-to with NaN: ignored, the target stays
    assert v.command(mav.MAV_CMD_DO_SET_MODE, 1, 4) == mav.MAV_RESULT_ACCEPTED
    tgt = v.flight.nav.target
    v.send(mav.MAVLink_set_position_target_global_int_message(0, 1, 1, 6, 0b110111111000, 1, 1, math.nan,
                                                               0, 0, 0, 0, 0, 0, 0, 0))
    assert v.flight.nav.target is tgt
    v.step(5)
    assert v.server.errors == 0


def _extreme_measurement(v):
    return Measurement(1.0, v, v, v, v, v, v, v, v, v, v, v, v, pos_valid=bool(int(abs(v)) % 2) if math.isfinite(v)
                       else False)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 1e30, -1e30, 1e300, 3e9, -3e9, 0.0])
def test_every_stream_builds_and_packs_with_extreme_measurements(value):
    """Whatever the measurement holds, every builder makes a message, and the link's
    packer (the one path to the wire) packs it: integer fields are already in range
    (the builders clamp), so only floats beyond float32 (1e300, which the sim link
    cannot carry) ever need the packer's fit()."""
    v = Vehicle()
    v.step(3)
    srv = v.server
    for _ in range(3):
        srv.on_measurement(_extreme_measurement(value))
    srv.origin = GeoOrigin(48.0, 6.0, value if math.isfinite(value) and abs(value) < 1e5 else 200.0)
    w = MavWire(1, 1)
    built = 0
    for mid in srv.streams._builders:
        msg = srv.streams.build(mid)
        if msg is None:
            continue
        built += 1
        got = w.parse(w.pack(msg))
        assert len(got) == 1 and got[0].get_msgId() == mid
    assert built >= 20 and srv.errors == 0
    if not abs(value) > 3.4e38:
        assert w.refits == 0


def test_fit_brings_every_field_type_into_range():
    m = mav.MAVLink_global_position_int_message(2 ** 40, 2 ** 40, -2 ** 40, math.nan, math.inf, 10 ** 9, -10 ** 9,
                                                2 ** 20, -5)
    assert fit(m) >= 7
    assert (m.time_boot_ms, m.lat, m.lon, m.alt, m.relative_alt) == (2 ** 32 - 1, 2 ** 31 - 1, -2 ** 31, 0, 2 ** 31 - 1)
    assert (m.vx, m.vy, m.vz, m.hdg) == (32767, -32768, 32767, 0)
    h = mav.MAVLink_vfr_hud_message(1e300, -1e300, 2 ** 20, -1, math.nan, math.inf)
    fit(h)
    assert h.airspeed == 3.4028234663852886e38 and h.groundspeed == -3.4028234663852886e38
    assert math.isnan(h.alt) and math.isinf(h.climb) and h.heading == 32767 and h.throttle == 0
    b = mav.MAVLink_battery_status_message(0, 0, 0, 0, [70000, -1] + [0] * 8, 0, 0, 0, 200)
    fit(b)
    assert b.voltages[:2] == [65535, 0] and b.battery_remaining == 127
    w = MavWire(1, 1)
    bad = mav.MAVLink_message_interval_message(10 ** 9, 10 ** 12)
    assert w.parse(w.pack(bad))[0].message_id == 65535 and w.refits == 1


def test_an_exception_in_a_handler_is_logged_answered_and_the_flight_goes_on(monkeypatch, capfd):
    v = Vehicle()
    v.step(5)

    def broken(vs, m, is_int, after):
        raise OverflowError("boom")
    monkeypatch.setitem(commands.HANDLERS, mav.MAV_CMD_DO_CHANGE_SPEED, broken)
    assert v.command(mav.MAV_CMD_DO_CHANGE_SPEED, 1, 5) == mav.MAV_RESULT_FAILED
    err = capfd.readouterr().err
    assert "internal error" in err and "OverflowError: boom" in err and "COMMAND_LONG" in err
    assert v.server.errors == 1
    # a builder that fails: that message is skipped, every other stream goes on
    monkeypatch.setitem(v.server.streams._builders, mav.MAVLINK_MSG_ID_ATTITUDE,
                        lambda: 1 / 0)
    v.inbox.clear()
    v.step(250)
    assert v.take("GLOBAL_POSITION_INT") and not v.take("ATTITUDE")
    err = capfd.readouterr().err
    assert "ZeroDivisionError" in err and "(10 times)" in err and err.count("uqh-autopilot: internal error") == 2
    assert v.command(mav.MAV_CMD_DO_SET_MODE, 1, 4) == mav.MAV_RESULT_ACCEPTED


# -- signing --------------------------------------------------------------------------
KEY = bytes(range(32))


def _signer(key, unix=1.8e9, link_id=0):
    w = MavWire(255, 190, link_id=link_id)
    w.set_signing(key, unix)
    return w


def test_a_wrong_key_with_a_far_future_timestamp_does_not_lock_the_owner_out():
    v = Vehicle(signing_key=KEY)
    v.step(5)
    owner = _signer(KEY)
    mode = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)
    attacker = _signer(bytes(32 * [7]), unix=1.8e9 + 10 * 365 * 86400)   # ten years ahead
    attacker.signing.link_id = owner.signing.link_id
    v.send(mode, signed_by=attacker)
    assert v.take("COMMAND_ACK")[0].result == mav.MAV_RESULT_DENIED     # counts as unsigned
    ts_before = v.ap_gcs.signing.timestamp
    assert ts_before < int((1.9e9 - 1420070400) * 1e5)                 # not moved to the future
    v.send(mode, signed_by=owner)
    assert v.take("COMMAND_ACK")[0].result == mav.MAV_RESULT_ACCEPTED


def test_a_replayed_signed_frame_is_refused():
    v = Vehicle(signing_key=KEY)
    v.step(5)
    owner = _signer(KEY)
    frame = owner.pack(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0))
    v.send_bytes(frame)
    assert v.take("COMMAND_ACK")[0].result == mav.MAV_RESULT_ACCEPTED
    v.send_bytes(frame)                                                  # the same bytes again
    assert v.take("COMMAND_ACK")[0].result == mav.MAV_RESULT_DENIED
    old = _signer(KEY, unix=1.8e9 - 3600)                                # a new stream, an hour old
    old.signing.link_id = 9
    v.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 5, 0, 0, 0, 0, 0), signed_by=old)
    assert v.take("COMMAND_ACK")[0].result == mav.MAV_RESULT_DENIED


def test_setup_signing_refused_while_armed_and_unsigned_once_a_key_is_set(tmp_path):
    v = Vehicle(storage=tmp_path)
    v.step(5)
    assert v.command(mav.MAV_CMD_DO_SET_MODE, 1, 4) == mav.MAV_RESULT_ACCEPTED
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    v.send(mav.MAVLink_setup_signing_message(1, 1, list(KEY), 0))
    assert v.server.signing_key is None
    v.poll()
    assert any("SETUP_SIGNING refused" in t.text for t in v.take("STATUSTEXT"))
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mav.MAV_RESULT_ACCEPTED
    v.send(mav.MAVLink_setup_signing_message(1, 1, list(KEY), 0))        # no key yet: unsigned is fine
    assert v.server.signing_key == KEY
    other = bytes(32 * [9])
    v.send(mav.MAVLink_setup_signing_message(1, 1, list(other), 0))      # unsigned, with a key set
    assert v.server.signing_key == KEY
    v.send(mav.MAVLink_setup_signing_message(1, 1, [0] * 32, 0), signed_by=_signer(KEY))
    assert v.server.signing_key is None and json.loads((tmp_path / "signing.json").read_text()) is None


# -- storage --------------------------------------------------------------------------
def test_bad_stored_files_are_moved_aside_and_the_vehicle_boots_with_the_rest(tmp_path):
    good = Vehicle(storage=tmp_path)
    good.step(5)
    from test_endpoint import upload
    assert upload(good, MISSION_ITEMS) == mav.MAV_MISSION_ACCEPTED
    good.send(mav.MAVLink_param_set_message(1, 1, b"GD_KC", 0.7, mav.MAV_PARAM_TYPE_REAL32))
    (tmp_path / "fence.json").write_text("{not json")
    (tmp_path / "signing.json").write_text(json.dumps({"key": "xyz"}))
    v = Vehicle(storage=tmp_path)
    v.step(5)
    v.poll()
    texts = [t.text for t in v.take("STATUSTEXT")]
    assert any(t.startswith("fence.json: not valid JSON") for t in texts), texts
    assert any(t.startswith("signing.json") for t in texts), texts
    assert (tmp_path / "fence.json.bad-1").exists() and not (tmp_path / "fence.json").exists()
    assert (tmp_path / "signing.json.bad-1").exists() and v.server.signing_key is None
    assert v.flight.p["GD_KC"] == pytest.approx(0.7)                    # the rest loaded
    assert len(v.flight.nav.mission) == len(MISSION_ITEMS) - 1
    # a stored mission that is not valid (here: latitude 95 degrees) is not flown
    items = json.loads((tmp_path / "mission.json").read_text())
    items[3]["x"] = 950000000                     # a waypoint
    (tmp_path / "mission.json").write_text(json.dumps(items))
    params = json.loads((tmp_path / "params.json").read_text())
    params["WPNAV_SPEED"] = 1e9
    params["NO_SUCH_PARAM"] = 1
    (tmp_path / "params.json").write_text(json.dumps(params))
    v = Vehicle(storage=tmp_path)
    v.step(5)
    v.poll()
    texts = [t.text for t in v.take("STATUSTEXT")]
    assert any(t.startswith("mission.json") for t in texts) and not v.flight.nav.mission
    assert any("params.json: 2 entries refused" in t for t in texts), texts
    assert v.flight.p["GD_KC"] == pytest.approx(0.7) and v.flight.p["WPNAV_SPEED"] == 1000.0
    assert json.loads((tmp_path / "params.json").read_text()) == {"GD_KC": pytest.approx(0.7)}
    assert (tmp_path / "params.json.bad-1").exists() and (tmp_path / "mission.json.bad-1").exists()


def test_nothing_invalid_is_persisted(tmp_path):
    v = Vehicle(storage=tmp_path)
    v.step(5)
    # refused: below WPNAV_SPEED's and FS_GCS_TIMEOUT's safe bounds, a battery voltage of
    # 1e30 V, NaN and infinity (out of range but safe would be stored: test_params.py)
    for name, value in ((b"WPNAV_SPEED", 0.0), (b"FS_GCS_TIMEOUT", -1e30), (b"BATT_LOW_VOLT", 1e30),
                        (b"WPNAV_SPEED", math.nan), (b"GD_KC", math.nan), (b"GD_KC", math.inf)):
        v.send(mav.MAVLink_param_set_message(1, 1, name, value, mav.MAV_PARAM_TYPE_REAL32))
    assert not (tmp_path / "params.json").exists()
    from test_endpoint import upload
    bad = list(MISSION_ITEMS)
    bad[3] = Item(**{**bad[3].__dict__, "x": 95 * 10 ** 7})
    assert upload(v, bad) == mav.MAV_MISSION_INVALID_PARAM5_X
    assert not (tmp_path / "mission.json").exists()


# -- parameters in ArduCopter's units --------------------------------------------------
def test_parameters_share_arducopters_units_and_reach_the_stages_in_si():
    v = Vehicle()
    v.step(2)
    for name, value in (("WPNAV_SPEED", 500.0), ("WPNAV_RADIUS", 150.0), ("WPNAV_ACCEL", 250.0),
                        ("LAND_SPEED", 50), ("ANGLE_MAX", 3000), ("RTL_ALT", 1500)):
        v.send(mav.MAVLink_param_set_message(1, 1, name.encode(), value, mav.MAV_PARAM_TYPE_REAL32))
        assert v.take("PARAM_VALUE")[0].param_value == value
    v.step(1)
    f = v.flight
    assert f.nav.cfg.cruise_mps == pytest.approx(5.0) and f.nav.cfg.rtl_alt_m == pytest.approx(15.0)
    assert f.follower.cfg.radius_m == pytest.approx(1.5) and f.follower.cfg.accel_mps2 == pytest.approx(2.5)
    assert f.guidance.cfg.land_mps == pytest.approx(0.5)
    assert f.control.cfg.angle_max_deg == pytest.approx(30.0)
    # outside ArduCopter's documented range (10 to 2000 cm/s): stored as ArduCopter does, with a warning
    v.send(mav.MAVLink_param_set_message(1, 1, b"WPNAV_SPEED", 2500.0, mav.MAV_PARAM_TYPE_REAL32))
    assert not v.take("PARAM_ERROR") and v.take("PARAM_VALUE")[0].param_value == 2500.0
    v.poll()
    assert [t.text for t in v.take("STATUSTEXT") if "WPNAV_SPEED" in t.text] == \
        ["WPNAV_SPEED 2500 outside 10..2000: stored"]
    v.step(1)
    assert f.nav.cfg.cruise_mps == pytest.approx(25.0)
    # 0 cm/s is unsafe: refused with the reason, the old value echoed
    v.send(mav.MAVLink_param_set_message(1, 1, b"WPNAV_SPEED", 0.0, mav.MAV_PARAM_TYPE_REAL32))
    err = v.take("PARAM_ERROR")
    assert err and err[0].error == mav.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE and err[0].param_id == "WPNAV_SPEED"
    assert v.take("PARAM_VALUE")[0].param_value == 2500.0
    v.poll()
    assert any("WPNAV_SPEED" in t.text and "unsafe" in t.text for t in v.take("STATUSTEXT"))


def test_integer_parameters_round_as_ardupilot_and_say_so(tmp_path):
    v = Vehicle(storage=tmp_path)
    for asked, kept in ((1.5, 2), (2.5, 3), (3.49, 3), (7.0, 7)):
        v.send(mav.MAVLink_param_set_message(1, 1, b"SYSID_THISMAV", asked, mav.MAV_PARAM_TYPE_REAL32))
        pv = v.take("PARAM_VALUE")[0]
        assert pv.param_value == kept and pv.param_type == mav.MAV_PARAM_TYPE_INT16   # AP_Int16 in ArduCopter
    assert json.loads((tmp_path / "params.json").read_text())["SYSID_THISMAV"] == 7
    assert isinstance(json.loads((tmp_path / "params.json").read_text())["SYSID_THISMAV"], int)
    v.poll()
    assert any("1.5 set as 2" in t.text for t in v.take("STATUSTEXT"))
    v.send(mav.MAVLink_param_set_message(1, 1, b"NOPE", 1.0, mav.MAV_PARAM_TYPE_REAL32))
    v.send(mav.MAVLink_param_request_read_message(1, 1, b"NOPE", -1))
    v.send(mav.MAVLink_param_request_read_message(1, 1, b"", 30000))
    errs = v.take("PARAM_ERROR")
    assert [e.error for e in errs] == [mav.MAV_PARAM_ERROR_DOES_NOT_EXIST] * 3


@settings(max_examples=n_examples(300), deadline=None)
@given(name=st.sampled_from(sorted(SPECS)), frac=st.floats(-2, 3))
def test_every_parameter_keeps_to_its_range(name, frac):
    """uqh's own parameters keep to their range; ArduCopter's keep to their safe bounds
    and are outside their documented range only with a warning."""
    spec = SPECS[name]
    p = Params()
    assert spec.lo <= p[name] <= spec.hi
    lo, hi = spec.safe
    span = (spec.hi - spec.lo) if math.isfinite(spec.hi - spec.lo) else 1e6
    value = (spec.lo if math.isfinite(spec.lo) else -1e6) + frac * (span if span else 1.0)
    try:
        kept = p.set(name, value)
    except ValueError:
        assert spec.readonly or not lo <= value <= hi
        assert p[name] == spec.default
        return
    assert lo <= kept <= hi and type(kept) is spec.kind and p[name] == kept
    assert (Params.range_warning(name, kept) is None) == (spec.lo <= kept <= spec.hi)
    assert spec.arducopter or spec.lo <= kept <= spec.hi


def test_compatibility_parameters_have_ranges():
    for name in ("FS_GCS_TIMEOUT", "BATT_LOW_VOLT", "BATT_LOW_MAH", "BATT_CRT_VOLT", "BATT_FS_LOW_ACT",
                 "FS_GCS_ENABLE", "FS_OPTIONS", "COMPASS_DEV_ID", "INS_ACCOFFS_X", "RC1_MIN", "SR0_EXTRA1"):
        s = SPECS[name]
        assert math.isfinite(s.lo) and math.isfinite(s.hi), name


# -- STATUSTEXT chunks -------------------------------------------------------------------
def _reassemble(msgs):
    by_id = {}
    for m in msgs:
        by_id.setdefault(m.id, []).append(m)
    out = []
    for mid, parts in by_id.items():
        parts.sort(key=lambda m: m.chunk_seq)
        assert [p.chunk_seq for p in parts] == list(range(len(parts)))
        out.append("".join(p.text for p in parts))
    return out


@pytest.mark.parametrize("n", [10, 50, 51, 99, 100, 150, 199, 300])
def test_long_statustext_is_chunked_and_reassembles(n):
    v = Vehicle()
    text = "".join(chr(ord("a") + i % 26) for i in range(n))
    v.server.emit(StatusText(text))
    v.server.emit(StatusText(text.upper()))
    v.poll()
    msgs = v.take("STATUSTEXT")
    if n <= 50:
        assert [m.id for m in msgs] == [0, 0] and [m.text for m in msgs] == [text, text.upper()]
        return
    assert all(m.id != 0 for m in msgs) and len({m.id for m in msgs}) == 2
    want = text[:199]
    assert _reassemble(msgs) == [want, want.upper()]
    # the last chunk is shorter than 50 (NUL-terminated), as receivers expect
    assert all(len(m._text_raw.rstrip(b"\0")) < 50 for m in msgs if m.chunk_seq == max(
        x.chunk_seq for x in msgs if x.id == m.id))


def test_a_server_without_storage_or_links_still_boots_and_polls():
    srv = VehicleServer(FlightStack(Params()), Storage(None), sysid=None)
    assert srv.sysid == 1 and srv.poll(0.0)           # a heartbeat
    assert os.environ.get("MAVLINK20") == "1"
