"""A lean MAVLink-over-UDP link: one socket, pymavlink's packer/parser, known peers.

`udpin:HOST:PORT` listens and learns its peers from what arrives; `udpout:HOST:PORT`
sends to HOST:PORT from an ephemeral port and also answers anyone who talks to it, so
one link serves several ground stations at once. Processes use it; the sans-IO cores
never see a socket.
"""
from __future__ import annotations

import socket
import time

from pymavlink.dialects.v20 import ardupilotmega as mav

# MAVLink 2 signing timestamps count 10 us since 2015-01-01
_SIGN_EPOCH = 1420070400


class LinkError(ValueError):
    pass


def parse_url(url: str):
    try:
        kind, host, port = url.split(":")
        port = int(port)
    except ValueError:
        raise LinkError(f"{url!r}: expected udpin:HOST:PORT or udpout:HOST:PORT") from None
    if kind not in ("udpin", "udpout") or not 0 <= port <= 65535:
        raise LinkError(f"{url!r}: expected udpin:HOST:PORT or udpout:HOST:PORT")
    return kind, host, port


class UdpLink:
    def __init__(self, url: str, sysid: int, compid: int, link_id: int = 0):
        self.url = url
        self.kind, host, port = parse_url(url)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        if self.kind == "udpin":
            self.sock.bind((host, port))
            self.peers: list = []
        else:
            self.sock.bind(("127.0.0.1" if host.startswith("127.") or host == "localhost" else "0.0.0.0", 0))
            self.peers = [(socket.gethostbyname(host), port)]
        self.sock.setblocking(False)
        self.mav = mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.link_id = link_id
        self.last_rx = None

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def set_signing(self, key: bytes | None) -> None:
        s = self.mav.signing
        if key:
            s.secret_key = key
            s.sign_outgoing = True
            s.link_id = self.link_id
            s.timestamp = max(s.timestamp, int((time.time() - _SIGN_EPOCH) * 1e5))
            s.allow_unsigned_callback = lambda _mav, _msgid: True  # the policy is the server's
        else:
            s.secret_key = None
            s.sign_outgoing = False
            s.allow_unsigned_callback = None

    def recv(self):
        """[(message, peer)] of everything waiting; garbage is skipped."""
        out = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:   # e.g. ICMP port unreachable from a peer that went away
                continue
            if addr not in self.peers:
                self.peers.append(addr)
            self.last_rx = time.monotonic()
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception:          # malformed bytes must never stop the vehicle
                self.mav.buf = bytearray()
                self.mav.buf_index = 0
                continue
            out += [(m, addr) for m in msgs if m.get_type() != "BAD_DATA"]

    def recv_raw(self, timeout: float):
        """Block up to `timeout` s for one datagram -> (bytes, peer) or None."""
        self.sock.settimeout(timeout)
        try:
            data, addr = self.sock.recvfrom(65535)
        except (TimeoutError, BlockingIOError, InterruptedError, OSError):
            return None
        finally:
            self.sock.setblocking(False)
        if addr not in self.peers:
            self.peers.append(addr)
        return data, addr

    def parse(self, data: bytes):
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:          # malformed bytes must never stop the vehicle
            self.mav.buf = bytearray()
            self.mav.buf_index = 0
            return []
        return [m for m in msgs if m.get_type() != "BAD_DATA"]

    def pack(self, msg) -> bytes:
        return msg.pack(self.mav)

    def send_bytes(self, data: bytes, peer=None) -> None:
        for p in ([peer] if peer is not None else self.peers):
            try:
                self.sock.sendto(data, p)
            except OSError:
                pass

    def send(self, msg, peer=None) -> None:
        if not self.peers and peer is None:
            return
        self.send_bytes(self.pack(msg), peer)

    def close(self) -> None:
        self.sock.close()
