"""The ground station's parameter download (groundstation/paramproto.py) against the
real vehicle server in memory (tests/vehicle.py), through a seeded channel that drops,
duplicates and reorders the vehicle's datagrams (which carry up to 1400 bytes of
PARAM_VALUEs each, as uqh-autopilot sends them) and the requests."""
import os
import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tools.examples import n_examples

from autopilot.mavlink.dialect import mav
from autopilot.mavlink.wire import MavWire
from groundstation.paramproto import GIVE_UP_S, QUIET_S, READ_TIMEOUT_S, WINDOW, ParamDownloader, param_name
from lossychannel import DOWN, UP, LossyChannel
from vehicle import GCS_PEER, Vehicle

pytestmark = pytest.mark.fast
SCALE = max(1, int(os.environ.get("UQH_PROTO_SCALE", "1")))    # UQH_PROTO_SCALE=10 for a long run

_V = Vehicle()
_V.step(2)
_W = MavWire(1, 1)
TABLE = {param_name(m.param_id): (m.param_value, m.param_type)     # as they travel: float32
         for m in (_W.parse(_W.pack(_V.server.params.value(n)))[0] for n in _V.server.params.p.names())}


def run(v: Vehicle, pd: ParamDownloader, net: LossyChannel, t_max=120.0, poll_s=0.005):
    """The vehicle polled every 5 ms, its output batched per poll into <= 1400-byte
    datagrams (as the process does)."""
    gcs = MavWire(255, 190)
    now = 0.0

    def down(out):
        batch = b""
        for _link, _peer, msg in out:
            data = v.ap_gcs.pack(msg)
            if len(batch) + len(data) > 1400:
                net.send(now, DOWN, batch)
                batch = b""
            batch += data
        if batch:
            net.send(now, DOWN, batch)
    for m in pd.start(now):
        net.send(now, UP, gcs.pack(m))
    while now < t_max and not pd.done:
        now = round(now + poll_s, 6)
        for d, data in net.due(now):
            if d == UP:
                for m in v.ap_gcs.parse(data):
                    down(v.server.handle(m, "gcs", GCS_PEER, 1000.0 + now))
            else:
                for m in gcs.parse(data):
                    pd.handle(m, now)
        down(v.server.poll(1000.0 + now))
        for m in pd.tick(now):
            net.send(now, UP, gcs.pack(m))
    return now


def test_lossless_list_is_one_request_and_every_parameter():
    v = Vehicle()
    v.step(2)
    pd = ParamDownloader()
    t = run(v, pd, LossyChannel(random.Random(0)))
    assert pd.done and not pd.error and pd.sent == 1 and t < 0.1
    assert {k: v_ for k, v_ in pd.params.items()} == TABLE and len(TABLE) > 60


def test_a_lost_datagram_of_the_list_is_read_by_index_after_the_quiet_time():
    class DropSecondDown(LossyChannel):
        def send(self, now, direction, data):
            self.k = getattr(self, "k", 0) + (direction == DOWN)
            if direction == DOWN and self.k == 2:
                return
            super().send(now, direction, data)
    v = Vehicle()
    v.step(2)
    pd = ParamDownloader()
    t = run(v, pd, DropSecondDown(random.Random(0)))
    assert pd.done and not pd.error and pd.params == TABLE
    # the reads went out after QUIET_S, WINDOW at a time
    assert QUIET_S <= t < QUIET_S + 0.1 * (len(TABLE) / WINDOW + 1)
    assert pd.sent > 1


def test_no_vehicle_gives_up_with_a_reason():
    pd = ParamDownloader()
    pd.start(0.0)
    t, sent = 0.0, 0
    while not pd.done:
        t += 0.01
        sent += len(pd.tick(t))
    # PARAM_REQUEST_LIST every 0.5 s, then the reason after 9 s without a value
    assert "no parameters from the vehicle" in pd.error and GIVE_UP_S <= t < GIVE_UP_S + 0.02 and sent == 17


def test_a_changed_param_count_starts_over():
    pd = ParamDownloader()
    pd.start(0.0)
    w = MavWire(1, 1)

    def pv(name, idx, count):
        return w.parse(w.pack(mav.MAVLink_param_value_message(name.encode(), 1.0, 9, count, idx)))[0]
    pd.handle(pv("A", 0, 3), 0.1)
    pd.handle(pv("B", 1, 3), 0.1)
    pd.handle(pv("A", 0, 2), 0.2)            # the table shrank
    assert pd.count == 2 and list(pd.values) == [0]
    pd.handle(pv("C", 1, 2), 0.3)
    assert pd.done and pd.params == {"A": (1.0, 9), "C": (1.0, 9)}


@pytest.mark.parametrize("drop", [0.1, 0.3])
def test_full_download_through_loss_each_way(drop):
    v = Vehicle()
    v.step(2)
    times = []
    for seed in range(n_examples(25 * SCALE)):
        pd = ParamDownloader()
        t = run(v, pd, LossyChannel(random.Random(seed), drop=drop, dup=0.05, reorder=0.1))
        assert pd.done and not pd.error and pd.params == TABLE, (seed, pd.error)
        times.append(t)
    assert max(times) < 15.0


def test_at_70_percent_loss_it_ends_with_the_count_of_what_is_missing():
    v = Vehicle()
    v.step(2)
    outcomes = []
    for seed in range(5 * SCALE):
        pd = ParamDownloader()
        t = run(v, pd, LossyChannel(random.Random(seed), drop=0.7, dup=0.05, reorder=0.1), t_max=600)
        assert pd.done
        outcomes.append((pd.error, t))
        if pd.error:
            assert "incomplete" in pd.error or "no parameters" in pd.error
        else:
            assert pd.params == TABLE
    assert max(t for _, t in outcomes) < 300


@settings(max_examples=n_examples(60 * SCALE), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), drop_up=st.floats(0, 0.6), drop_down=st.floats(0, 0.6),
       dup=st.floats(0, 0.3), reorder=st.floats(0, 0.5))
def test_any_loss_pattern_ends_and_what_it_returns_is_the_vehicle_table(seed, drop_up, drop_down, dup, reorder):
    pd = ParamDownloader()
    run(_V, pd, LossyChannel(random.Random(seed), dup=dup, reorder=reorder, drop_up=drop_up, drop_down=drop_down),
        t_max=1000)
    assert pd.done
    assert all(TABLE[name] == val for name, val in pd.params.items())
    assert bool(pd.error) == (len(pd.params) != len(TABLE))


def test_read_timeout_is_what_the_docstring_says():
    assert READ_TIMEOUT_S == 0.5 and WINDOW == 10
