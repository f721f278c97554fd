"""The links (autopilot/mavlink/links.py, wire.py): the URL grammar, a parser and a
sequence counter per peer (UDP and TCP), peers that expire, several TCP clients at
once, reconnection, and signing that verifies before it trusts a timestamp. Real
sockets on 127.0.0.1 (free ports, bounded waits), no processes."""
import socket
import time

import pytest

from autopilot.mavlink import links as L
from autopilot.mavlink.dialect import mav
from autopilot.mavlink.links import LinkError, open_link, parse_url
from autopilot.mavlink.wire import MavWire

HB = mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)


@pytest.mark.parametrize("url,kind,host,port", [
    ("udpin:127.0.0.1:14550", "udpin", "127.0.0.1", 14550),
    ("udp:127.0.0.1:14550", "udpin", "127.0.0.1", 14550),       # MAVProxy: udp = listen
    ("udp::14550", "udpin", "0.0.0.0", 14550),
    ("udpout:localhost:14550", "udpout", "localhost", 14550),
    ("tcpin:0.0.0.0:5760", "tcpin", "0.0.0.0", 5760),
    ("tcp:127.0.0.1:5760", "tcp", "127.0.0.1", 5760),
    ("udpin://:14540", "udpin", "0.0.0.0", 14540),                # MAVSDK's spelling
    ("TCP:127.0.0.1:5760", "tcp", "127.0.0.1", 5760),
])
def test_urls_as_mavproxy_and_mavsdk_spell_them(url, kind, host, port):
    s = parse_url(url)
    assert (s.kind, s.host, s.port) == (kind, host, port)


@pytest.mark.parametrize("url", ["serial:/dev/ttyUSB0", "udpin:127.0.0.1", "udpin:127.0.0.1:99999",
                                 "tcp::5760", "udpout:host:0", "udpin:127.0.0.1:x", "", "127.0.0.1:14550"])
def test_bad_urls_are_one_line_errors(url):
    with pytest.raises(LinkError) as e:
        parse_url(url)
    assert "\n" not in str(e.value) and (url in str(e.value) or repr(url) in str(e.value))


def wait_recv(link, n=1, timeout=2.0):
    out = []
    end = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < end:
        out += link.recv()
        time.sleep(0.005)
    return out


def udp_sender():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s


def test_udp_a_partial_frame_from_one_sender_never_costs_another_its_messages():
    link = open_link("udpin:127.0.0.1:0", 1, 1)
    try:
        a, b = udp_sender(), udp_sender()
        wa, wb = MavWire(250, 1), MavWire(251, 1)
        frame = wa.pack(HB)
        for _ in range(5):
            a.sendto(frame[:7], ("127.0.0.1", link.port))              # half a header
            b.sendto(wb.pack(HB), ("127.0.0.1", link.port))
        got = wait_recv(link, 5)
        assert [m.get_srcSystem() for m, _p in got] == [251] * 5
        assert link.peers == [b.getsockname()]                         # garbage makes no peer
    finally:
        link.close()


def test_udp_peers_expire_and_one_shot_senders_are_capped(monkeypatch):
    link = open_link("udpout:127.0.0.1:9", 1, 1)                      # one configured peer
    try:
        socks = [udp_sender() for _ in range(40)]
        w = MavWire(250, 1)
        for s in socks:
            s.sendto(w.pack(HB), ("127.0.0.1", link.port))
        wait_recv(link, 40)
        assert len(link.peers) == L.MAX_PEERS + 1 and ("127.0.0.1", 9) in link.peers
        assert link.dropped_peers == 40 - L.MAX_PEERS
        link.tick(time.monotonic() + L.PEER_TIMEOUT_S + 1)
        assert link.peers == [("127.0.0.1", 9)]                        # only the configured one stays
        for s in socks:
            s.close()
    finally:
        link.close()


def test_every_peer_sees_contiguous_sequence_numbers():
    link = open_link("udpin:127.0.0.1:0", 1, 1)
    try:
        peers = [udp_sender() for _ in range(3)]
        w = MavWire(250, 1)
        for s in peers:
            s.sendto(w.pack(HB), ("127.0.0.1", link.port))
        wait_recv(link, 3)
        addrs = [s.getsockname() for s in peers]
        for i in range(300):                 # broadcasts and replies to one peer, mixed
            if i % 3:
                link.send(mav.MAVLink_attitude_message(i, 0, 0, 0, 0, 0, 0))
            else:
                link.send(mav.MAVLink_command_ack_message(1, 0, 0, 0, 0, 0), addrs[i % 2])
        for s in peers:
            s.settimeout(0.1)       # loopback: what was sent is in the buffer already
            r = MavWire(255, 1)
            seqs = []
            while True:
                try:
                    data = s.recv(65535)
                except socket.timeout:
                    break
                seqs += [m.get_seq() for m in r.parse(data)]
            assert seqs and all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:])), seqs[:20]
            assert seqs[0] == 0
    finally:
        link.close()


def tcp_client(port):
    c = socket.create_connection(("127.0.0.1", port), timeout=2.0)
    c.settimeout(1.0)
    return c


def test_tcpin_serves_several_clients_each_with_its_own_stream():
    srv = open_link("tcpin:127.0.0.1:0", 1, 1)
    try:
        clients = [tcp_client(srv.port) for _ in range(3)]
        wires = [MavWire(240 + i, 1) for i in range(3)]
        deadline = time.monotonic() + 2
        while len(srv.peers) < 3 and time.monotonic() < deadline:
            srv.recv()
            time.sleep(0.01)
        assert len(srv.peers) == 3
        # client 0 sends half a frame; 1 and 2 whole ones; then 0 the rest
        f0 = wires[0].pack(HB)
        clients[0].sendall(f0[:9])
        for c, w in zip(clients[1:], wires[1:]):
            c.sendall(w.pack(HB) + w.pack(HB))
        got = wait_recv(srv, 4)
        assert sorted(m.get_srcSystem() for m, _p in got) == [241, 241, 242, 242]
        clients[0].sendall(f0[9:])
        got = wait_recv(srv, 1)
        assert [m.get_srcSystem() for m, _p in got] == [240]
        for i in range(50):
            srv.send(mav.MAVLink_attitude_message(i, 0, 0, 0, 0, 0, 0))
        srv.tick()
        for c in clients:
            r, seqs, data = MavWire(255, 1), [], b""
            end = time.monotonic() + 2
            while len(seqs) < 50 and time.monotonic() < end:
                try:
                    data = c.recv(65535)
                except socket.timeout:
                    break
                seqs += [m.get_seq() for m in r.parse(data, datagram=False)]
            assert seqs == list(range(50))
        clients[1].close()
        end = time.monotonic() + 2
        while len(srv.peers) > 2 and time.monotonic() < end:
            srv.recv()
            time.sleep(0.01)
        assert len(srv.peers) == 2
        for c in clients:
            c.close()
    finally:
        srv.close()


def test_tcp_client_finds_a_server_that_starts_later_and_reconnects(monkeypatch):
    monkeypatch.setattr(L, "RECONNECT_S", 0.1)     # the retries, not their 1 s period, are tested
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    cli = open_link(f"tcp:127.0.0.1:{port}", 1, 1)
    assert not cli.connected
    srv = open_link(f"tcpin:127.0.0.1:{port}", 255, 190)
    try:
        end = time.monotonic() + 5
        while not cli.connected and time.monotonic() < end:
            cli.tick()
            srv.recv()
            time.sleep(0.05)
        assert cli.connected
        srv.send(HB)
        srv.tick()
        got = wait_recv(cli, 1)
        assert got and got[0][0].get_type() == "HEARTBEAT"
        # the server goes away and comes back: the client connects again
        srv.close()
        end = time.monotonic() + 3
        while cli.connected and time.monotonic() < end:
            cli.recv()
            time.sleep(0.05)
        assert not cli.connected
        srv = open_link(f"tcpin:127.0.0.1:{port}", 255, 190)
        end = time.monotonic() + 5
        while not cli.connected and time.monotonic() < end:
            cli.tick()
            srv.recv()
            time.sleep(0.05)
        assert cli.connected
        cli.send(HB)
        cli.tick()
        assert wait_recv(srv, 1)
    finally:
        srv.close()
        cli.close()


def test_a_tcp_client_link_serves_recv_raw_and_parse_as_the_ground_station_uses_them():
    srv = open_link("tcpin:127.0.0.1:0", 1, 1)
    cli = open_link(f"tcp:127.0.0.1:{srv.port}", 255, 190)
    try:
        end = time.monotonic() + 2
        while not srv.peers and time.monotonic() < end:
            srv.recv()
            time.sleep(0.01)
        frame = srv.pack_for(HB, srv.peers[0])
        srv.send_bytes(frame[:5])
        srv.send_bytes(frame[5:] + srv.pack_for(HB, srv.peers[0]))
        msgs = []
        end = time.monotonic() + 2
        while len(msgs) < 2 and time.monotonic() < end:
            got = cli.recv_raw(0.2)
            if got:
                msgs += cli.parse(got[0])
        assert [m.get_type() for m in msgs] == ["HEARTBEAT", "HEARTBEAT"]
    finally:
        cli.close()
        srv.close()


# -- signing ---------------------------------------------------------------------------
KEY = bytes(range(32))


def signed(key, unix, link_id=1):
    w = MavWire(255, 190, link_id)
    w.set_signing(key, unix)
    return w


def vehicle_wire(unix=1.8e9):
    w = MavWire(1, 1, 1)
    w.set_signing(KEY, unix)
    return w


def test_signing_timestamp_moves_only_on_verified_frames():
    v = vehicle_wire()
    t0 = v.signing.timestamp
    evil = signed(bytes(32), 2.5e9)                     # wrong key, 22 years ahead
    m = v.parse(evil.pack(HB))[0]
    assert not m.get_signed() and v.signing.timestamp == t0 and not v.signing.stream_timestamps
    good = signed(KEY, 1.8e9 + 5)
    assert v.parse(good.pack(HB))[0].get_signed()
    assert v.signing.timestamp >= t0 + 5 * 100000 - 10


def test_replays_and_old_new_streams_are_refused():
    v = vehicle_wire()
    g = signed(KEY, 1.8e9)
    frame = g.pack(HB)
    assert v.parse(frame)[0].get_signed()
    assert not v.parse(frame)[0].get_signed()           # the same frame again
    old = signed(KEY, 1.8e9 - 120, link_id=5)           # a new stream two minutes behind
    assert not v.parse(old.pack(HB))[0].get_signed()
    recent = signed(KEY, 1.8e9 - 30, link_id=6)          # 30 s behind: within the window
    assert v.parse(recent.pack(HB))[0].get_signed()


def test_repacked_frames_are_valid_for_every_peer_signed_or_not():
    w = MavWire(1, 1, 1)
    r = MavWire(255, 1)
    m = mav.MAVLink_attitude_message(5, 0.1, 0.2, 0.3, 0, 0, 0)
    base = w.pack(m)
    seq = [200]
    again = w.repack(base, seq)
    got = r.parse(again)[0]
    assert got.get_seq() == 200 and got.roll == pytest.approx(0.1) and seq == [201]
    w.set_signing(KEY, 1.8e9)
    r.set_signing(KEY, 1.8e9)
    base = w.pack(m)
    got = [r.parse(w.repack(base, [i]))[0] for i in (7, 8)]
    assert all(g.get_signed() for g in got) and [g.get_seq() for g in got] == [7, 8]
