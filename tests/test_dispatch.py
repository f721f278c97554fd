"""The server's dispatch table (autopilot/endpoint/dispatch.py), fast tier."""
from autopilot.endpoint import dispatch
from autopilot.endpoint.server import GUARDED
from autopilot.mavlink.dialect import mav
from vehicle import Vehicle


def test_every_guarded_type_has_a_handler_and_the_protocols_take_their_prefixes():
    assert all(dispatch.handler_of(t) is not None for t in GUARDED)
    assert dispatch.handler_of("MISSION_REQUEST_LIST") is dispatch._mission
    assert dispatch.handler_of("MISSION_ITEM_INT") is dispatch._mission_item    # checked first
    assert dispatch.handler_of("PARAM_REQUEST_READ") is dispatch._param
    assert dispatch.handler_of("GPS_RAW_INT") is None and dispatch.handler_of("ATTITUDE") is None


def test_a_handler_registered_in_the_table_is_what_the_server_runs(monkeypatch):
    v = Vehicle()
    v.step(5)
    seen = []

    def timesync(vs, m, link, peer, now):
        seen.append((m.tc1, m.ts1, link))
        return [(link, peer, mav.MAVLink_timesync_message(7, m.ts1))]
    monkeypatch.setitem(dispatch.MESSAGE_HANDLERS, "TIMESYNC", timesync)
    v.inbox.clear()
    v.send(mav.MAVLink_timesync_message(0, 123))
    assert seen == [(0, 123, "gcs")]
    assert [(m.tc1, m.ts1) for m in v.take("TIMESYNC")] == [(7, 123)]
    monkeypatch.undo()
    v.send(mav.MAVLink_timesync_message(0, 456))           # the real one: our time in tc1
    (ans,) = v.take("TIMESYNC")
    assert ans.ts1 == 456 and ans.tc1 == int(v.server.t_sim * 1e9)
