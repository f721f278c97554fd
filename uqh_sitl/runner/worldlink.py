"""A simulator's link to the world hub (`uqh-sitl --world HOST:PORT`; the hub:
runner/worldhub.py, the frames: uqh_sitl/world/shared.py)."""
from __future__ import annotations

import select
import socket

from ..world.shared import ACK, MAGIC, STEP, decode_answer, encode_join

CONNECT_S = 5.0          # the hub must answer the join within this long
BATCH = 25               # positions sent together while the lease lasts (REFRESH_STEPS of the hub's answers)


class WorldClosed(Exception):
    """The hub went away (or answered out of turn): the shared world is over."""


def parse_address(text: str):
    """HOST:PORT (tcp:HOST:PORT accepted) -> (host, port); ValueError naming the problem."""
    t = text.removeprefix("tcp:")
    host, sep, port = t.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--world {text}: expected HOST:PORT of a `uqh-sitl world` hub")
    return host, int(port)


class WorldLink:
    def __init__(self, address: str, sysid: int, dt_us: int, radius_m: float, home, group: str = "",
                 start=(0.0, 0.0, 0.0)):
        host, port = parse_address(address)
        self.address = address
        try:
            self.sock = socket.create_connection((host, port), timeout=CONNECT_S)
        except OSError as e:
            raise ValueError(f"--world {address}: no world hub there ({e.strerror or e})") from None
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.buf = bytearray()
        try:
            self.sock.sendall(encode_join(sysid, dt_us, radius_m, home, group) + STEP.pack(0, *start))
            head = self._read_exactly(ACK.size)
            magic, ok, n = ACK.unpack(head)
            msg = self._read_exactly(n).decode(errors="replace") if n else ""
        except (OSError, WorldClosed) as e:
            self.sock.close()
            raise ValueError(f"--world {address}: the hub did not answer the join ({e})") from None
        if magic != MAGIC or not ok:
            self.sock.close()
            raise ValueError(f"--world {address}: refused: {msg or 'not a uqh world hub'}")
        self.sock.settimeout(None)
        self.sock.setblocking(False)
        self.free_until = -1      # the lease: no contact possible up to this step
        self.bodies = ()          # the others, as of the hub's last answer
        self.out = []             # positions reported, not sent yet

    def _read_exactly(self, n: int) -> bytes:
        while len(self.buf) < n:
            data = self.sock.recv(65536)
            if not data:
                raise WorldClosed("closed")
            self.buf += data
        out = bytes(self.buf[:n])
        del self.buf[:n]
        return out

    def report(self, k: int, x: float, y: float, z: float) -> None:
        """Step k's position; sent at once near the lease's end, else BATCH at a time (the
        hub needs them only to judge steps no contact is possible in: it wakes less)."""
        self.out.append(STEP.pack(k, x, y, z))
        if len(self.out) >= BATCH or k + BATCH > self.free_until:
            self.flush()

    def flush(self) -> None:
        if not self.out:
            return
        data = b"".join(self.out)
        self.out.clear()
        try:
            self.sock.setblocking(True)
            self.sock.sendall(data)
            self.sock.setblocking(False)
        except OSError as e:
            raise WorldClosed(f"the world hub at {self.address} went away ({e})") from None

    def _drain(self, block: bool, running, poll_s: float) -> bool:
        """Read what the hub sent (waiting for something when block); -> False when
        running() turned false while waiting."""
        while True:
            try:
                data = self.sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                if not block:
                    return True
                if not running():
                    return False
                try:
                    select.select([self.sock], [], [], poll_s)
                except InterruptedError:
                    pass
                continue
            except OSError as e:
                raise WorldClosed(f"the world hub at {self.address} went away ({e})") from None
            if not data:
                raise WorldClosed(f"the world hub at {self.address} closed the world")
            self.buf += data
            return True

    def _take(self):
        """The answers in the buffer, in order: the lease and the others' positions kept,
        the first contact returned (or None)."""
        touched = None
        while self.buf:
            got = decode_answer(bytes(self.buf))
            if got is None:
                break
            ans, n = got
            del self.buf[:n]
            self.free_until = max(self.free_until, ans.free_until)
            self.bodies = ans.bodies
            if ans.touched and touched is None:
                touched = ans
        return touched

    def at(self, k: int, running, poll_s: float = 0.2):
        """Step k in the world (reported already) -> the Answer of a contact at k or
        before, False for none, None when running() turns false while waiting. Waits
        only when k is past the lease (uqh_sitl/world/shared.py). Within the lease it
        reads the hub's answers every 16th step only (no contact can be among them;
        the others' positions for the rangefinder are then at most 64 ms older)."""
        if k <= self.free_until - BATCH and k & 15:
            return False
        self._drain(False, running, poll_s)
        while True:
            hit = self._take()
            if hit is not None:
                return hit
            if k <= self.free_until:
                return False
            self.flush()
            if not self._drain(True, running, poll_s):
                return None

    def close(self) -> None:
        try:
            self.flush()              # where it was last: its body stays there
        except WorldClosed:
            pass
        self.sock.close()
