"""`uqh-sitl world`: the hub of one world shared by several simulator processes (issue 17,
docs/contract.md §8 "One world"; the state and frames: uqh_sitl/world/shared.py).

It listens on TCP (default 127.0.0.1:4559; port 0: a free one), prints
`uqh-sitl world: listening on HOST:PORT for N vehicles` first, and serves the
simulators started with `--world HOST:PORT`. It ends once every member that joined has
left (or on SIGTERM / Ctrl-C), printing one line per member.
"""
from __future__ import annotations

import select
import socket
import sys
import time

from autopilot.common.cli import EXIT_BAD_INPUT, EXIT_OK, OneLineParser, stop_on_signals

from ..world.shared import ACK, MAGIC, STEP, SharedWorld, decode_join

DEFAULT_PORT = 4559       # below the first simulator link (4560 + 10 N): never one of an instance's ports
JOIN_WAIT_S = 60.0        # after the first join, wait this long for the rest, then go on without them


def build_parser():
    ap = OneLineParser(prog="uqh-sitl world", description="the hub of one world shared by several simulators")
    ap.add_argument("--vehicles", type=int, required=True, metavar="N",
                    help="members to wait for before the world's first step (1..254)")
    ap.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    ap.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"TCP port (default {DEFAULT_PORT}; 0: a free one)")
    ap.add_argument("--join-wait", type=float, default=JOIN_WAIT_S,
                    help=f"after the first member joins, start without the missing after this many s "
                    f"(default {JOIN_WAIT_S:g})")
    return ap


def _say(text: str) -> None:
    try:
        print(text, flush=True)
    except (OSError, ValueError):
        pass


class Hub:
    def __init__(self, vehicles: int, host: str, port: int, join_wait_s: float = JOIN_WAIT_S):
        if not 1 <= vehicles <= 254:
            raise ValueError(f"--vehicles {vehicles}: expected 1..254")
        if not join_wait_s > 0:
            raise ValueError(f"--join-wait {join_wait_s:g}: expected > 0 s")
        self.world = SharedWorld(vehicles)
        self.join_wait_s = join_wait_s
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind((host, port))
        self.server.listen(64)
        self.address = self.server.getsockname()
        self.conns: dict = {}        # socket -> bytearray of what it sent, not yet read
        self.joined: set = set()     # sockets whose join was accepted
        self.first_join = None
        self.running = True

    def _send(self, answers) -> None:
        for sock, ans in answers:
            try:
                sock.sendall(ans.encode())
            except OSError:
                pass                 # its EOF follows: a leave

    def _drop(self, sock) -> None:
        self.conns.pop(sock, None)
        if sock in self.joined:
            self.joined.discard(sock)
            m = self.world.members[sock]
            _say(f"uqh-sitl world: system {m.sysid} left at step {m.r}")
            self._send(self.world.leave(sock))
        sock.close()

    def _join(self, sock, buf) -> bool:
        j = decode_join(bytes(buf))
        if j is None:
            return False
        sysid, dt_us, radius, home, group, n = j
        del buf[:n]
        try:
            self.world.join(sock, sysid, dt_us, radius, home, group)
        except ValueError as e:
            msg = str(e).encode()
            sock.sendall(ACK.pack(MAGIC, 0, len(msg)) + msg)
            raise
        sock.sendall(ACK.pack(MAGIC, 1, 0))
        self.joined.add(sock)
        self.first_join = self.first_join or time.monotonic()
        return True

    def _read(self, sock) -> None:
        try:
            data = sock.recv(65536)
        except OSError:
            data = b""
        if not data:
            self._drop(sock)
            return
        buf = self.conns[sock]
        buf += data
        try:
            if sock not in self.joined and not self._join(sock, buf):
                return
            while len(buf) >= STEP.size:
                k, x, y, z = STEP.unpack_from(buf)
                del buf[:STEP.size]
                self._send(self.world.report(sock, k, x, y, z))
        except (ValueError, OSError) as e:
            _say(f"uqh-sitl world: dropped a member: {e}")
            self._drop(sock)

    def run(self) -> None:
        while self.running:
            if self.first_join is not None and not self.world.started and \
                    time.monotonic() - self.first_join > self.join_wait_s:
                _say(f"uqh-sitl world: {len(self.world.members)} of {self.world.expected} joined "
                                f"within {self.join_wait_s:g} s: going on with them")
                self._send(self.world.start())
            if self.world.members and not self.world.live():
                return                          # everyone came and went
            try:
                r, _, _ = select.select([self.server, *self.conns], [], [], 0.2)
            except InterruptedError:
                continue
            for sock in r:
                if sock is self.server:
                    try:
                        c, _ = self.server.accept()
                    except OSError:
                        continue
                    c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                    self.conns[c] = bytearray()
                elif sock in self.conns:
                    self._read(sock)

    def close(self) -> None:
        for c in list(self.conns):
            c.close()
        self.server.close()


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        hub = Hub(args.vehicles, args.host, args.port, args.join_wait)
    except (ValueError, OSError) as e:
        print(f"uqh-sitl world: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT

    stop_on_signals(hub)
    host, port = hub.address[:2]
    print(f"uqh-sitl world: listening on {host}:{port} for {args.vehicles} vehicles", flush=True)
    try:
        hub.run()
    finally:
        for sysid, k in hub.world.too_fast.items():
            print(f"uqh-sitl world: warning: system {sysid} moved faster than {hub.world.v_max:g} m/s at step {k}: "
                  f"a contact with it may have been missed")
        cpu = time.process_time()
        print(f"uqh-sitl world: stopped at step {hub.world.k} ({cpu:.2f} CPU s): " +
              ", ".join(f"system {m.sysid} at step {m.r}" for m in hub.world.members.values()), flush=True)
        hub.close()
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
