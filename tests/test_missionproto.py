"""The mission protocol state machines (autopilot/mavlink/missionproto.py), both ends,
in memory: real MAVLink bytes through a seeded channel that drops, duplicates and
reorders (tests/lossychannel.py), simulated time. Properties over thousands of seeded
and hypothesis-drawn cases: every transfer ends (bounded time), a completed upload
leaves exactly the uploaded items on the vehicle, a failed one leaves the old or the
new list (never a mix), a completed download returns exactly the vehicle's items."""
import math
import os
import random
import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tools.examples import n_examples

from autopilot.mavlink.dialect import mav
from autopilot.mavlink.items import Item
from autopilot.mavlink.missionproto import (FENCE, GIVE_UP_S, ITEM_TIMEOUT_S, MISSION, RALLY, TIMEOUT_S,
                                            Clearer, Downloader, MissionServer, Uploader)
from autopilot.mavlink.wire import MavWire
from lossychannel import DOWN, UP, LossyChannel, run_transfer

pytestmark = pytest.mark.fast

ACCEPTED = mav.MAV_MISSION_ACCEPTED
# about a thousand cases in the fast tier; UQH_PROTO_SCALE=10 for a long run
SCALE = max(1, int(os.environ.get("UQH_PROTO_SCALE", "1")))


class Store:
    """The MissionServer's store: keeps what it is given, counts the commits."""

    def __init__(self, types=None, refuse=None):
        self.items = {MISSION: [], FENCE: [], RALLY: []}
        self.commits = 0
        self.refuse = refuse               # (mission_type, result) to refuse with
        if types is not None:
            self.mission_types = types

    def items_of(self, mt):
        return self.items.get(mt, [])

    def commit(self, mt, items):
        if mt not in self.items:
            return mav.MAV_MISSION_UNSUPPORTED, f"type {mt}"
        if self.refuse and self.refuse[0] == mt:
            return self.refuse[1], "refused"
        self.items[mt] = [Item(**{**it.__dict__, "seq": i, "mission_type": mt}) for i, it in enumerate(items)]
        self.commits += 1
        return ACCEPTED, ""


def f32(v):
    return struct.unpack("<f", struct.pack("<f", v))[0]


def make_items(n, mt=MISSION, rng=None):
    rng = rng or random.Random(n)
    out = []
    for i in range(n):
        out.append(Item(i, 6, rng.choice([16, 22, 21, 178, 19, 5002, 5004]), f32(rng.uniform(-10, 10)),
                        f32(rng.uniform(0, 5)), 0.0, math.nan if rng.random() < 0.2 else 0.0,
                        rng.randint(-900000000, 900000000), rng.randint(-1800000000, 1800000000),
                        f32(rng.uniform(-100, 500)), 0, 1, mt))
    return out


def same(a, b, tol_deg7=0):
    """Equal item lists (NaN equal to NaN); tol_deg7 for legacy MISSION_ITEM, whose
    float32 degrees lose up to a few 1e-6 degrees."""
    def key(it):
        return tuple("nan" if isinstance(v, float) and math.isnan(v) else v
                     for v in (it.seq, it.frame, it.command, it.param1, it.param2, it.param3, it.param4,
                               it.z, it.mission_type))
    return len(a) == len(b) and [key(x) for x in a] == [key(x) for x in b] and \
        all(abs(x.x - y.x) <= tol_deg7 and abs(x.y - y.y) <= tol_deg7 for x, y in zip(a, b))


def upload(store, items, net, mt=MISSION, linger=GIVE_UP_S + 1):
    srv = MissionServer(store)
    up = Uploader(items, target_system=1, target_component=1, mission_type=mt)
    t = run_transfer(srv, up, net, t_max=(len(items) + 3) * GIVE_UP_S * 2, linger=linger)
    return srv, up, t


# -- no loss: the exact exchange ----------------------------------------------------------
def test_lossless_upload_is_count_items_and_one_ack():
    store = Store()
    items = make_items(20)
    net = LossyChannel(random.Random(0))
    srv, up, t = upload(store, items, net, linger=0)
    assert up.done and up.result == ACCEPTED and same(store.items[MISSION], items)
    assert net.stats[UP][0] == 21 and net.stats[DOWN][0] == 21       # COUNT + 20 items; 20 requests + ACK
    assert up.resent == 0 and store.commits == 1 and t < 0.1


def test_lossless_download_and_clear():
    store = Store()
    store.items[FENCE] = make_items(7, FENCE)
    net = LossyChannel(random.Random(0))
    d = Downloader(mission_type=FENCE)
    run_transfer(MissionServer(store), d, net)
    assert d.result == ACCEPTED and same(d.items, store.items[FENCE])
    assert net.stats[UP][0] == 1 + 7 + 1                              # list, 7 requests, final ACK
    c = Clearer(mission_type=FENCE)
    run_transfer(MissionServer(store), c, LossyChannel(random.Random(0)))
    assert c.result == ACCEPTED and store.items[FENCE] == []


def test_empty_upload_clears_and_empty_download():
    store = Store()
    store.items[MISSION] = make_items(3)
    srv, up, _ = upload(store, [], LossyChannel(random.Random(1)))
    assert up.result == ACCEPTED and store.items[MISSION] == []
    d = Downloader()
    run_transfer(MissionServer(store), d, LossyChannel(random.Random(1)))
    assert d.result == ACCEPTED and d.items == [] and d.count == 0


# -- the protocol's timeouts, one lost message at a time -------------------------------------
class Scripted(LossyChannel):
    """Drops the datagrams whose rank (per direction) is listed."""

    def __init__(self, drop_up=(), drop_down=()):
        super().__init__(random.Random(0))
        self.kill = {UP: set(drop_up), DOWN: set(drop_down)}
        self.rank = {UP: 0, DOWN: 0}

    def send(self, now, direction, data):
        self.rank[direction] += 1
        self.stats[direction][0] += 1
        if self.rank[direction] in self.kill[direction]:
            return
        self.n += 1
        import heapq
        heapq.heappush(self.queue, (now + self.latency, self.n, direction, data))


def test_a_lost_request_is_sent_again_after_the_item_timeout():
    store = Store()
    net = Scripted(drop_down=[3])                  # the vehicle's request for item 2
    srv, up, t = upload(store, make_items(5), net, linger=0)
    assert up.result == ACCEPTED and ITEM_TIMEOUT_S <= t < ITEM_TIMEOUT_S + 0.1


def test_a_lost_count_is_sent_again_after_the_default_timeout():
    store = Store()
    srv, up, t = upload(store, make_items(5), Scripted(drop_up=[1]), linger=0)
    assert up.result == ACCEPTED and TIMEOUT_S <= t < TIMEOUT_S + 0.1


def test_a_lost_final_ack_is_recovered_by_the_item_timeout():
    store = Store()
    net = Scripted(drop_down=[6])                  # 5 requests, then the ACK
    srv, up, t = upload(store, make_items(5), net, linger=0)
    assert up.result == ACCEPTED and ITEM_TIMEOUT_S <= t < ITEM_TIMEOUT_S + 0.1 and store.commits == 1


def test_a_lost_list_request_and_a_lost_item_of_a_download():
    store = Store()
    store.items[MISSION] = make_items(4)
    d = Downloader()
    t = run_transfer(MissionServer(store), d, Scripted(drop_up=[1], drop_down=[3]))
    assert d.result == ACCEPTED and same(d.items, store.items[MISSION])
    assert 2 * ITEM_TIMEOUT_S <= t < 2 * ITEM_TIMEOUT_S + 0.2


def test_silent_ground_station_the_vehicle_gives_up_and_keeps_the_old_items():
    store = Store()
    old = make_items(4)
    store.items[MISSION] = old
    srv = MissionServer(store)
    wire, gcs = MavWire(255, 190), MavWire(1, 1)
    (peer, req), = srv.handle(wire.parse(wire.pack(mav.MAVLink_mission_count_message(1, 1, 9, 0)))[0], "gcs", 0.0)
    assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == 0
    sent = []
    t = 0.0
    while t < GIVE_UP_S + 1:
        t += 0.01
        sent += [m for _, m in srv.tick(t)]
    reqs = [m for m in sent if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST")]
    acks = [m for m in sent if m.get_type() == "MISSION_ACK"]
    # re-requested every 250 ms, then cancelled after 5 default timeouts without an item
    assert abs(len(reqs) - (GIVE_UP_S / ITEM_TIMEOUT_S - 1)) <= 1 and all(r.seq == 0 for r in reqs)
    # the re-sends alternate legacy / INT, the first re-send legacy (ArduPilot's request)
    assert [r.get_type() for r in reqs[:4]] == ["MISSION_REQUEST", "MISSION_REQUEST_INT"] * 2
    assert len(acks) == 1 and acks[0].type == mav.MAV_MISSION_OPERATION_CANCELLED
    assert store.items[MISSION] == old and srv.rx == {} and "timed out" in srv.events[-1]


def test_silent_vehicle_the_ground_station_gives_up_with_a_reason():
    up = Uploader(make_items(3))
    out = up.start(0.0)
    t, resent = 0.0, 0
    while not up.done:
        t += 0.01
        resent += len(up.tick(t))
    assert up.result is None and GIVE_UP_S <= t < GIVE_UP_S + 0.02
    assert resent == RETRIES_AT(TIMEOUT_S) and "MISSION_COUNT unanswered" in up.error
    d = Downloader()
    d.start(0.0)
    t = 0.0
    while not d.done:
        t += 0.01
        d.tick(t)
    assert "no answer from the vehicle for 9 s" in d.error and GIVE_UP_S <= t < GIVE_UP_S + 0.02


def RETRIES_AT(timeout):
    return int(GIVE_UP_S / timeout - 1e-9)


def test_duplicate_count_does_not_restart_and_a_new_count_does():
    store = Store()
    srv = MissionServer(store)
    w, v = MavWire(255, 190), MavWire(1, 1)
    count = w.pack(mav.MAVLink_mission_count_message(1, 1, 3, 0))
    items = make_items(3)
    assert [m.seq for _, m in srv.handle(w.parse(count)[0], "gcs", 0.0)] == [0]
    srv.handle(w.parse(w.pack(items[0].to_msg(1, 1)))[0], "gcs", 0.01)
    assert srv.handle(w.parse(count)[0], "gcs", 0.05) == []           # the network's copy
    assert len(srv.rx[MISSION].items) == 1
    again = w.pack(mav.MAVLink_mission_count_message(1, 1, 3, 0))      # the client's own re-send
    assert [m.seq for _, m in srv.handle(w.parse(again)[0], "gcs", 0.1)] == [0]
    assert srv.rx[MISSION].items == []
    # the same packet much later is a new client on the same address: a new upload
    assert [m.seq for _, m in srv.handle(w.parse(count)[0], "gcs", 5.0)] == [0]


def test_stale_duplicate_items_are_not_answered_more_than_once_per_item_timeout():
    store = Store()
    srv = MissionServer(store)
    w = MavWire(255, 190)
    srv.handle(w.parse(w.pack(mav.MAVLink_mission_count_message(1, 1, 3, 0)))[0], "gcs", 0.0)
    it0 = make_items(3)[0].to_msg(1, 1)
    assert [m.seq for _, m in srv.handle(w.parse(w.pack(it0))[0], "gcs", 0.01)] == [1]
    assert srv.handle(w.parse(w.pack(it0))[0], "gcs", 0.02) == []    # just asked: dropped
    assert [m.seq for _, m in srv.handle(w.parse(w.pack(it0))[0], "gcs", 0.30)] == [1]


def test_second_ground_station_is_denied_during_an_upload_and_accepted_after_it_stalls():
    store = Store()
    srv = MissionServer(store)
    a, b = MavWire(255, 190), MavWire(254, 190)
    srv.handle(a.parse(a.pack(mav.MAVLink_mission_count_message(1, 1, 3, 0)))[0], "A", 0.0)
    (peer, m), = srv.handle(b.parse(b.pack(mav.MAVLink_mission_count_message(1, 1, 2, 0)))[0], "B", 1.0)
    assert peer == "B" and m.type == mav.MAV_MISSION_DENIED
    (peer, m), = srv.handle(b.parse(b.pack(mav.MAVLink_mission_clear_all_message(1, 1, 0)))[0], "B", 1.0)
    assert m.type == mav.MAV_MISSION_DENIED
    (peer, m), = srv.handle(b.parse(b.pack(mav.MAVLink_mission_count_message(1, 1, 2, 0)))[0], "B",
                            GIVE_UP_S + 0.1)
    assert peer == "B" and m.get_type() == "MISSION_REQUEST_INT"


def test_rally_and_unknown_types_and_clear_all():
    store = Store(types=(MISSION, FENCE))          # a vehicle without rally points
    net = LossyChannel(random.Random(2))
    srv, up, t = upload(store, make_items(2, RALLY), net, mt=RALLY, linger=0)
    assert up.result == mav.MAV_MISSION_UNSUPPORTED and "rally points" in up.error and t < 0.1
    store = Store()                                 # a store that says nothing: refused at the end
    srv, up, _ = upload(store, make_items(2, 7), LossyChannel(random.Random(2)), mt=7, linger=0)
    assert up.result == mav.MAV_MISSION_UNSUPPORTED
    for types in ((MISSION, FENCE), None):
        store = Store(types=types)
        store.items[MISSION], store.items[FENCE] = make_items(2), make_items(2, FENCE)
        if types:
            del store.items[RALLY]
        c = Clearer(mission_type=mav.MAV_MISSION_TYPE_ALL)
        run_transfer(MissionServer(store), c, LossyChannel(random.Random(3)))
        assert c.result == ACCEPTED and store.items[MISSION] == [] and store.items[FENCE] == []


def test_refused_commit_is_reported_with_its_result():
    store = Store(refuse=(FENCE, mav.MAV_MISSION_INVALID_PARAM1))
    store.items[FENCE] = make_items(2, FENCE)
    srv, up, _ = upload(store, make_items(4, FENCE), LossyChannel(random.Random(0)), mt=FENCE, linger=0)
    assert up.result == mav.MAV_MISSION_INVALID_PARAM1 and "INVALID_PARAM1" in up.error
    assert len(store.items[FENCE]) == 2 and "upload rejected" in srv.events[-1]


def test_an_item_with_a_nan_position_is_refused_not_raised():
    """The protocol never raises on a legacy MISSION_ITEM with NaN/inf coordinates: the item
    reaches the store's commit with a position that validation refuses (INVALID_PARAM5_X),
    and nothing is stored."""
    from autopilot.mavlink.items import validate_mission

    class Validating(Store):
        def commit(self, mt, items):
            res, text = validate_mission(items)
            return (res, text) if res != ACCEPTED else super().commit(mt, items)

    store = Validating()
    srv = MissionServer(store)
    w = MavWire(255, 190)
    srv.handle(w.parse(w.pack(mav.MAVLink_mission_count_message(1, 1, 2, 0)))[0], "gcs", 0.0)
    home = mav.MAVLink_mission_item_message(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, 48.0, 6.0, 0, 0)
    (_, req), = srv.handle(w.parse(w.pack(home))[0], "gcs", 0.05)
    assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == 1
    bad = mav.MAVLink_mission_item_message(1, 1, 1, 3, 16, 0, 1, 0, 0, 0, 0, math.nan, math.inf, 10, 0)
    (_, m), = srv.handle(w.parse(w.pack(bad))[0], "gcs", 0.1)
    assert m.type == mav.MAV_MISSION_INVALID_PARAM5_X and srv.rx == {} and store.commits == 0
    assert "upload rejected" in srv.events[-1] and "latitude" in srv.events[-1]


def test_a_refused_item_ends_the_upload_at_that_item():
    """A store that checks each item as it arrives (ArduPilot's MissionItemProtocol): item 3
    of 13 refused gets its MISSION_ACK right after it, nothing after it is asked for, the old
    list stays, and the ground station's error names item 3 (a refusal at the commit named
    item 12, the last one asked for)."""
    from autopilot.mavlink.items import validate_mission_item

    class Checking(Store):
        def check_item(self, mt, item, count):
            return validate_mission_item(item, count) if item.seq else (ACCEPTED, "")

    store = Checking()
    old = make_items(4, rng=random.Random(1))
    store.items[MISSION] = old
    items = [Item(i, 3, 16, 0.0, 0.0, 0.0, 0.0, 480000000 + i * 1000, 61000000, 10.0, 0, 1, MISSION)
             for i in range(13)]
    items[3] = Item(3, 3, 115, 30.0, -5.0, 0.0, 0.0, 0, 0, 0.0, 0, 1, MISSION)   # CONDITION_YAW rate < 0
    net = LossyChannel(random.Random(3))
    srv, up, _ = upload(store, items, net, linger=0)
    assert up.result == mav.MAV_MISSION_INVALID_PARAM2
    assert "at item 3 (items 0..12)" in up.error
    assert up._highest == 3 and same(store.items[MISSION], old) and store.commits == 0
    assert srv.events[-1].startswith("upload rejected: item 3: yaw rate")
    assert net.stats[UP][0] == 1 + 4         # COUNT and items 0..3, nothing after the refusal


def test_stale_accepted_ack_does_not_end_a_new_upload():
    up = Uploader(make_items(3))
    up.start(0.0)
    w = MavWire(1, 1)
    stale = w.parse(w.pack(mav.MAVLink_mission_ack_message(255, 190, ACCEPTED, 0)))[0]
    up.handle(stale, 0.01)
    assert not up.done


# -- lossy links: properties over many seeds ------------------------------------------------
def _check_upload(seed, n, drop, dup, reorder, old_n=3):
    rng = random.Random(seed)
    store = Store()
    old = make_items(old_n, rng=random.Random(seed + 1))
    store.items[MISSION] = old
    new = make_items(n, rng=rng)
    net = LossyChannel(rng, drop=drop, dup=dup, reorder=reorder)
    srv, up, t = upload(store, new, net)
    assert up.done, "the uploader never finished"
    if up.result == ACCEPTED:
        assert same(store.items[MISSION], new)
    else:
        assert up.error
        assert same(store.items[MISSION], new) or same(store.items[MISSION], old)   # never a mix
    assert srv.rx == {}, "the vehicle still waits for an upload"
    return up, t


@pytest.mark.parametrize("drop", [0.0, 0.1, 0.3])
def test_uploads_complete_through_loss_duplicates_and_reordering(drop):
    """Every upload completes, except when all six MISSION_COUNTs (the first and 5
    retries, 1.5 s apart) are lost: 0.3^6 = 0.07 % at 30 % loss; after the first request
    has come back the vehicle's 250 ms re-requests carry the transfer."""
    failures = []
    cases = n_examples(150 * SCALE)
    for seed in range(cases):
        up, t = _check_upload(seed, 1 + seed % 25, drop, 0.05, 0.1)
        if up.result != ACCEPTED:
            failures.append((seed, up.error))
    assert all("MISSION_COUNT unanswered" in e for _, e in failures), failures
    assert len(failures) <= drop ** 6 * cases * 3, f"{len(failures)} of {cases} uploads failed at {drop:.0%} loss"


def test_downloads_complete_through_loss_and_match_the_vehicle():
    for seed in range(n_examples(200 * SCALE)):
        rng = random.Random(seed)
        store = Store()
        store.items[FENCE] = make_items(seed % 30, FENCE, rng)
        d = Downloader(mission_type=FENCE)
        net = LossyChannel(rng, drop=[0.0, 0.1, 0.3][seed % 3], dup=0.05, reorder=0.1)
        run_transfer(MissionServer(store), d, net, t_max=1000)
        assert d.result == ACCEPTED and same(d.items, store.items[FENCE]), seed


def test_a_100_item_upload_and_download_at_30_percent_loss_each_way():
    times = []
    for seed in range(10 * SCALE):
        rng = random.Random(1000 + seed)
        items = make_items(101, rng=rng)
        store = Store()
        net = LossyChannel(rng, drop=0.3, dup=0.05, reorder=0.1)
        srv, up, t = upload(store, items, net, linger=0)
        assert up.result == ACCEPTED, (seed, up.error)
        d = Downloader()
        t2 = run_transfer(srv, d, net, t_max=600)
        assert d.result == ACCEPTED and same(d.items, items)
        times.append((t, t2))
    # about 0.26 s lost per item (one 250 ms re-request every second exchange)
    assert max(t for t, _ in times) < 101 * 0.6 and max(t for _, t in times) < 101 * 0.6


def test_at_70_percent_loss_a_100_item_upload_ends_with_a_reason_in_bounded_time():
    ended = []
    for seed in range(10 * SCALE):
        up, t = _check_upload(2000 + seed, 101, 0.7, 0.05, 0.1)
        ended.append((up.result, t, up.error))
    failed = [e for e in ended if e[0] != ACCEPTED]
    assert len(failed) >= 0.8 * len(ended)        # it is expected to fail, with a reason
    assert all("no answer from the vehicle" in e[2] or "OPERATION_CANCELLED" in e[2] for e in failed)
    assert max(e[1] for e in ended) < 101 * 3 * GIVE_UP_S


@settings(max_examples=n_examples(300 * SCALE), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 40), drop_up=st.floats(0, 0.6),
       drop_down=st.floats(0, 0.6), dup=st.floats(0, 0.3), reorder=st.floats(0, 0.5),
       legacy=st.booleans())
def test_any_loss_pattern_ends_and_never_mixes_old_and_new(seed, n, drop_up, drop_down, dup, reorder, legacy):
    rng = random.Random(seed)
    store = Store()
    old = make_items(3, rng=random.Random(seed ^ 1))
    store.items[MISSION] = old
    new = make_items(n, rng=rng)
    net = LossyChannel(rng, dup=dup, reorder=reorder, drop_up=drop_up, drop_down=drop_down)
    srv = MissionServer(store)
    up = Uploader(new)
    if legacy:                                   # a vehicle that asks with MISSION_REQUEST
        orig = srv.handle

        def handle(m, peer, now):
            out = orig(m, peer, now)
            return [(p, mav.MAVLink_mission_request_message(x.target_system, x.target_component, x.seq,
                                                            x.mission_type))
                    if x.get_type() == "MISSION_REQUEST_INT" else (p, x) for p, x in out]
        srv.handle = handle
    t = run_transfer(srv, up, net, t_max=(n + 3) * 4 * GIVE_UP_S, linger=GIVE_UP_S + 1)
    assert up.done
    tol = 0          # the uploader answers a legacy request with MISSION_ITEM_INT too
    if up.result == ACCEPTED:
        assert same(store.items[MISSION], new, tol)
    else:
        assert up.error and (same(store.items[MISSION], new, tol) or same(store.items[MISSION], old))
    assert srv.rx == {}
    d = Downloader()
    run_transfer(srv, d, LossyChannel(rng, dup=dup, reorder=reorder, drop_up=drop_up, drop_down=drop_down),
                 t_max=(len(store.items[MISSION]) + 3) * 4 * GIVE_UP_S)
    assert d.done and (d.result != ACCEPTED or same(d.items, store.items[MISSION]))


@pytest.mark.parametrize("answers", ["MISSION_REQUEST", "MISSION_REQUEST_INT"])
def test_a_client_that_answers_one_kind_of_request_only_uploads_every_item(answers):
    """dronekit answers only the legacy MISSION_REQUEST (what ArduPilot sends); a script
    may read only MISSION_REQUEST_INT. Both upload, over a clean link: the legacy-only
    client gets each item asked for again after the 250 ms item timeout."""
    store = Store()
    srv = MissionServer(store)
    new = make_items(8)
    wire, gcs = MavWire(255, 190), MavWire(1, 1)

    def to_vehicle(m, now):
        return srv.handle(wire.parse(wire.pack(m))[0], "gcs", now)
    out = to_vehicle(mav.MAVLink_mission_count_message(1, 1, len(new), 0), 0.0)
    t, done = 0.0, None
    while t < 10.0 and done is None:
        for _, m in out:
            m = gcs.parse(gcs.pack(m))[0]
            if m.get_type() == "MISSION_ACK":
                done = (m.type, t)
            elif m.get_type() == answers:
                out = to_vehicle(new[m.seq].to_msg(1, 1, legacy=answers == "MISSION_REQUEST"), t)
                break
        else:
            t = round(t + 0.01, 6)
            out = srv.tick(t)
    assert done is not None and done[0] == ACCEPTED
    assert same(store.items[MISSION], new, 2000)
    per_item = ITEM_TIMEOUT_S if answers == "MISSION_REQUEST" else 0.0
    assert done[1] == pytest.approx(per_item * len(new), abs=0.011 * len(new))
