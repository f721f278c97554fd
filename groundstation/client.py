"""A ground-station link to one vehicle: telemetry, commands, parameters, and
mission/fence/rally transfers through the shared sans-IO state machines
(autopilot/mavlink/missionproto.py, groundstation/paramproto.py).

Every wait is bounded; failures raise GcsError with a message fit for one line. The
link is built in one place, `open_link` (docs/contract.md §2 lists the URLs).
"""
from __future__ import annotations

import math
import struct
import time

from autopilot.common.frames import GeoOrigin
from autopilot.mavlink.dialect import mav
from autopilot.mavlink.missionproto import ACCEPTED, TYPE_NAMES, Clearer, Downloader, Uploader
from autopilot.mavlink.modes import MODE_NAMES, MODE_NUMBERS
from autopilot.mavlink import links
from autopilot.mavlink.links import LinkError

from .statustext import StatusTextJoiner

from .paramproto import ParamDownloader, param_name

GCS_SYSID, GCS_COMPID = 255, 190
HEARTBEAT_S = 1.0             # a ground station's heartbeat (the vehicle's GCS failsafe counts on it)
PARAM_RETRY_S = 0.5           # PARAM_SET / PARAM_REQUEST_READ re-sent after this long ...
PARAM_GIVE_UP_S = 9.0         # ... until this long without the PARAM_VALUE


class GcsError(RuntimeError):
    pass


def open_link(url: str, sysid: int = GCS_SYSID, compid: int = GCS_COMPID):
    """The link for a --connect URL: udpin:/udp: (listen), udpout:, tcp: (connect to a
    server such as the vehicle's tcpin:5760) or tcpin: (listen for the vehicle);
    the grammar is docs/contract.md's, parsed by autopilot.mavlink.links."""
    return links.open_link(url, sysid, compid)


class Tlog:
    """Standard MAVLink telemetry log: per message, a big-endian uint64 of
    microseconds since the epoch, then the message bytes (what mavlogdump reads)."""

    def __init__(self, path):
        self.f = open(path, "wb")

    def write(self, msg) -> None:
        self.f.write(struct.pack(">Q", int(time.time() * 1e6)) + bytes(msg.get_msgbuf()))

    def close(self) -> None:
        self.f.close()


class Gcs:
    def __init__(self, url: str = "udpin:127.0.0.1:14550", tlog=None, signing_key: bytes | None = None,
                 vehicle_sysid: int | None = None):
        """vehicle_sysid: hear only that system (`fly --instance N`: N + 1), so that no other
        vehicle's telemetry on the same port can enter this one's report; else the system
        of the last vehicle HEARTBEAT."""
        self.link = open_link(url)
        if signing_key:
            self.link.set_signing(signing_key)
        self.url = url
        self.only = vehicle_sysid
        self.target = (vehicle_sysid or 1, 1)
        self.latest: dict[str, object] = {}
        self.reached: list[int] = []
        self.texts: list[str] = []      # whole texts (chunks joined)
        self._joiner = StatusTextJoiner()
        self.tlog = Tlog(tlog) if tlog else None
        self.listeners = []
        self.vehicle_addr = None
        self.last_rx = None           # monotonic time of the vehicle's last message
        self._hb_sent = -math.inf

    def close(self) -> None:
        if self.tlog:
            self.tlog.close()
            self.tlog = None
        self.link.close()

    # -- receiving -----------------------------------------------------------------------
    def pump(self, timeout: float = 0.05):
        """Receive what arrives within `timeout` s -> [messages]; our heartbeat goes
        out once a second meanwhile."""
        self._heartbeat()
        got = self.link.recv_raw(timeout)
        out = []
        while got is not None:
            data, addr = got
            for m in self.link.parse(data):
                if m.get_srcSystem() != self.target[0] and (m.get_type() != "HEARTBEAT" or self.only is not None):
                    continue
                out.append(m)
                self._record(m, addr)
            got = self.link.recv_raw(0.0)
        return out

    def _heartbeat(self):
        now = time.monotonic()
        # udpout/tcp: the peer is known from the start, and a vehicle listening on
        # udpin learns of us only from what we send
        if now - self._hb_sent >= HEARTBEAT_S and (self.vehicle_addr is not None or getattr(self.link, "peers", None)):
            self._hb_sent = now
            self.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                                    mav.MAV_STATE_ACTIVE, 3))

    def _record(self, m, addr):
        t = m.get_type()
        if t == "HEARTBEAT":
            if m.autopilot == mav.MAV_AUTOPILOT_INVALID:
                return
            self.target = (m.get_srcSystem(), m.get_srcComponent())
            self.vehicle_addr = addr
        self.last_rx = time.monotonic()
        self.latest[t] = m
        if t == "MISSION_ITEM_REACHED":
            self.reached.append(m.seq)
        elif t == "STATUSTEXT":
            text = self._joiner.feed(m, addr)
            if text is not None:
                self.texts.append(text)
        if self.tlog:
            self.tlog.write(m)
        for fn in self.listeners:
            fn(m)

    def send(self, msg) -> None:
        if self.vehicle_addr is not None:
            self.link.send(msg, self.vehicle_addr)
        else:
            self.link.send(msg)

    def wait(self, pred, timeout: float, what: str):
        """First received message with pred(msg) true, else GcsError after timeout."""
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                raise GcsError(f"timed out after {timeout:g} s waiting for {what}")
            for m in self.pump(min(left, 0.1)):
                if pred(m):
                    return m

    def connect(self, timeout: float = 10.0):
        try:
            return self.wait(lambda m: m.get_type() == "HEARTBEAT" and m.autopilot != mav.MAV_AUTOPILOT_INVALID,
                             timeout, "a vehicle heartbeat")
        except GcsError:
            raise GcsError(f"no vehicle at {self.url} (no heartbeat within {timeout:g} s)") from None

    # -- commands -------------------------------------------------------------------------
    def command(self, cmd: int, p1=0.0, p2=0.0, p3=0.0, p4=0.0, p5=0.0, p6=0.0, p7=0.0,
                timeout: float = 1.0, retries: int = 5) -> int:
        for conf in range(retries):
            self.send(mav.MAVLink_command_long_message(*self.target, cmd, min(conf, 255), p1, p2, p3, p4, p5, p6, p7))
            try:
                ack = self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd, timeout,
                                f"COMMAND_ACK for command {cmd}")
                return ack.result
            except GcsError:
                continue
        raise GcsError(f"no COMMAND_ACK for command {cmd} after {retries} tries")

    def check(self, cmd: int, what: str, *params, **kw) -> None:
        n_texts = len(self.texts)
        res = self.command(cmd, *params, **kw)
        if res != mav.MAV_RESULT_ACCEPTED:
            name = mav.enums["MAV_RESULT"][res].name if res in mav.enums["MAV_RESULT"] else str(res)
            self.pump(0.2)                   # a reason (STATUSTEXT "PreArm: ...") follows the ACK
            why = [t for t in self.texts[n_texts:] if t]
            raise GcsError(f"{what} refused by the vehicle: {name}" + (f" ({why[-1]})" if why else ""))

    def set_mode(self, name: str) -> None:
        number = MODE_NUMBERS.get(name.upper())
        if number is None:
            raise GcsError(f"unknown mode {name!r} (one of {', '.join(MODE_NUMBERS)})")
        self.check(mav.MAV_CMD_DO_SET_MODE, f"mode {name.upper()}",
                   mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)

    def mode_name(self) -> str:
        hb = self.latest.get("HEARTBEAT")
        return MODE_NAMES.get(hb.custom_mode, str(hb.custom_mode)) if hb else "?"

    def armed(self) -> bool:
        hb = self.latest.get("HEARTBEAT")
        return bool(hb and hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)

    def request(self, msg_id: int, mtype: str, timeout: float = 3.0):
        """REQUEST_MESSAGE, then the message (None if the vehicle cannot send it yet)."""
        self.latest.pop(mtype, None)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            res = self.command(mav.MAV_CMD_REQUEST_MESSAGE, msg_id, timeout=0.5, retries=2)
            if res != mav.MAV_RESULT_ACCEPTED:
                return None
            if mtype in self.latest:          # it came with the ACK, in the same datagram
                return self.latest[mtype]
            try:
                return self.wait(lambda m: m.get_type() == mtype, min(0.5, max(end - time.monotonic(), 0.01)), mtype)
            except GcsError:
                continue
        return None

    def origin(self, timeout: float = 3.0):
        """The vehicle's local-frame origin (lat, lon, alt AMSL): GPS_GLOBAL_ORIGIN when
        the vehicle answers a request for it, else from HOME_POSITION (home, and home in
        the local frame); None when it has none yet."""
        o = self.request(mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, "GPS_GLOBAL_ORIGIN", min(timeout, 1.0))
        if o is not None:
            self.origin_choices = [(o.latitude / 1e7, o.longitude / 1e7, o.altitude / 1e3)]
            return self.origin_choices[0]
        home = self.latest.get("HOME_POSITION") or self.request(mav.MAVLINK_MSG_ID_HOME_POSITION, "HOME_POSITION",
                                                                timeout)
        if home is None:
            return None
        self.origin_choices = origin_candidates(home)
        return self.origin_choices[0]

    # -- parameters -----------------------------------------------------------------------
    def params(self, timeout: float = 60.0) -> dict:
        """The whole table, name -> (value, MAV_PARAM_TYPE); lost ones are read by index."""
        pd = ParamDownloader(*self.target)
        for m in pd.start(time.monotonic()):
            self.send(m)
        end = time.monotonic() + timeout
        while not pd.done:
            if time.monotonic() > end:
                raise GcsError(f"parameter list incomplete after {timeout:g} s ({len(pd.values)} of {pd.count})")
            for m in self.pump(0.05):
                pd.handle(m, time.monotonic())
            for m in pd.tick(time.monotonic()):
                self.send(m)
        if pd.error:
            raise GcsError(pd.error)
        return pd.params

    def _param_exchange(self, msg, name: str, what: str, give_up_s: float = PARAM_GIVE_UP_S):
        start = last = time.monotonic()
        self.send(msg)
        while True:
            for m in self.pump(0.05):
                if m.get_type() == "PARAM_VALUE" and param_name(m.param_id) == name:
                    return m
            now = time.monotonic()
            if now - start >= give_up_s:
                raise GcsError(f"no answer {what} {name} within {give_up_s:g} s")
            if now - last >= PARAM_RETRY_S:
                last = now
                self.send(msg)

    def param_get(self, name: str, give_up_s: float = PARAM_GIVE_UP_S):
        """(value, MAV_PARAM_TYPE) by PARAM_REQUEST_READ; GcsError if unanswered (an
        unknown name gets no answer)."""
        m = self._param_exchange(mav.MAVLink_param_request_read_message(*self.target, name.encode(), -1),
                                 name, "reading parameter", give_up_s)
        return m.param_value, m.param_type

    def param_set(self, name: str, value: float) -> float:
        """PARAM_SET, re-sent until the PARAM_VALUE echo; -> the value the vehicle kept."""
        n_texts = len(self.texts)
        m = self._param_exchange(mav.MAVLink_param_set_message(*self.target, name.encode(), float(value),
                                                               mav.MAV_PARAM_TYPE_REAL32), name, "setting parameter")
        self.last_param_texts = [t for t in self.texts[n_texts:] if name in t]
        return m.param_value

    # -- missions ---------------------------------------------------------------------------
    def _run(self, machine, timeout: float):
        for msg in machine.start(time.monotonic()):
            self.send(msg)
        end = time.monotonic() + timeout
        while not machine.done:
            if time.monotonic() > end:
                where = machine.where() if hasattr(machine, "where") else ""
                raise GcsError(f"{TYPE_NAMES.get(machine.mt, 'mission')} transfer did not finish within "
                               f"{timeout:g} s{where}: the link loses too much")
            for m in self.pump(0.05):
                for out in machine.handle(m, time.monotonic()):
                    self.send(out)
            for out in machine.tick(time.monotonic()):
                self.send(out)
        if machine.error:
            raise GcsError(machine.error)
        return machine

    @staticmethod
    def _budget(n_items: int) -> float:
        """A bound on one transfer: the machines end a stalled transfer by themselves
        (9 s without progress); this ends one that crawls."""
        return 30.0 + 0.5 * n_items

    def upload(self, items, mission_type: int, timeout: float | None = None) -> None:
        """GcsError on failure; its `unsure` is True when the vehicle may have taken the
        new list all the same (every item was asked for, the final ACK never came)."""
        up = Uploader(items, target_system=self.target[0], target_component=self.target[1], mission_type=mission_type)
        n_texts = len(self.texts)
        try:
            self._run(up, timeout or self._budget(len(items)))
            if up.result != ACCEPTED:
                raise GcsError(up.error or f"upload refused ({up.result})")
        except GcsError as e:
            if up.result is not None and up.result != ACCEPTED:
                # the vehicle's reason follows its MISSION_ACK as a STATUSTEXT
                end = time.monotonic() + 0.5
                why = []
                while not why and time.monotonic() < end:
                    self.pump(0.05)
                    why = [t for t in self.texts[n_texts:] if t.startswith("upload rejected")]
                if why:
                    e = GcsError(f"{e}: {why[-1][len('upload rejected: '):]}")
            e.unsure = up.result is None and up._highest == len(items) - 1
            raise e

    def download(self, mission_type: int, timeout: float | None = None):
        d = Downloader(target_system=self.target[0], target_component=self.target[1], mission_type=mission_type)
        return self._run(d, timeout or self._budget(200)).items

    def clear(self, mission_type: int, timeout: float = 30.0) -> None:
        m = self._run(Clearer(target_system=self.target[0], target_component=self.target[1],
                              mission_type=mission_type), timeout)
        if m.result != ACCEPTED:
            raise GcsError(m.error or f"clear refused ({m.result})")


_name = param_name   # the name it had


def origin_candidates(home) -> list:
    """The local origins a HOME_POSITION allows, best first. Home is (x north, y east)
    from the origin and its latitude/longitude are rounded to 1e-7 degree, so the
    origin (itself in degE7, as GPS_GLOBAL_ORIGIN carries it) is one of the degE7 points
    near the estimate from which the home position rounds to exactly what was reported;
    usually one, sometimes two or three a centimetre apart."""
    h = GeoOrigin(home.latitude * 1e-7, home.longitude * 1e-7, home.altitude * 1e-3)
    lat0, lon0 = h.to_latlon(-home.y, -home.x)
    for _ in range(3):     # the projection is not symmetric: correct the estimate by its residual
        lat, lon = GeoOrigin(lat0, lon0).to_latlon(home.y, home.x)
        lat0, lon0 = lat0 - (lat - home.latitude * 1e-7), lon0 - (lon - home.longitude * 1e-7)
    alt0 = round(home.altitude * 1e-3 + home.z, 3)
    la7, lo7 = int(round(lat0 * 1e7)), int(round(lon0 * 1e7))
    scored = []
    for dla in range(-2, 3):
        for dlo in range(-2, 3):
            cand = ((la7 + dla) / 1e7, (lo7 + dlo) / 1e7, alt0)
            lat, lon = GeoOrigin(*cand).to_latlon(home.y, home.x)
            exact = (int(round(lat * 1e7)), int(round(lon * 1e7))) == (home.latitude, home.longitude)
            scored.append((not exact, abs(lat * 1e7 - home.latitude) + abs(lon * 1e7 - home.longitude), cand))
    scored.sort()
    good = [c for miss, _, c in scored if not miss]
    return good or [scored[0][2]]


def origin_of_home(home):
    return origin_candidates(home)[0]


AVOID_PLANNER = 3   # NAMED_VALUE_INT "avoid": bits 0-1 the planner (0 leg, 1 detour, 2 no path)
AVOID_SAFETY = 4    # bit 2: the safety layer under the planner is limiting the velocity


def avoid_state(value: int) -> tuple[int, bool]:
    """NAMED_VALUE_INT "avoid" -> (planner state 0 leg | 1 detour | 2 no path, safety layer acting)."""
    return int(value) & AVOID_PLANNER, bool(int(value) & AVOID_SAFETY)


def same_items(a, b, tol_deg7: int = 0) -> bool:
    """Uploaded vs downloaded items equal (ignoring item 0 = home and the current flag)."""
    if len(a) != len(b):
        return False
    for x, y in zip(a[1:] if a and a[0].seq == 0 and a[0].mission_type == 0 else a,
                    b[1:] if b and b[0].seq == 0 and b[0].mission_type == 0 else b):
        for f in ("command", "frame", "x", "y"):
            if abs(getattr(x, f) - getattr(y, f)) > (tol_deg7 if f in "xy" else 0):
                return False
        for f in ("param1", "param2", "param3", "param4", "z"):
            u, v = getattr(x, f), getattr(y, f)
            if not (u == v or (math.isnan(u) and math.isnan(v)) or abs(u - v) < 1e-4):
                return False
    return True
