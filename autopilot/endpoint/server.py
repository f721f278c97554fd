"""The vehicle's MAVLink endpoint towards ground stations, sans-IO (docs/contract.md §4):

    handle(msg, link, peer, now_wall) -> [(link, peer | None, msg)]   (None: all peers)
    poll(now_wall)                     -> [(link | None, peer | None, msg)]  streams, timeouts, events

This module dispatches: the target check, the signing policy and the input checks
(validate.py), then each message to its handler (commands.py, parameters.py,
missions.py, streams.py, ftp.py) or to the navigator's public commands; and it turns
the stages' typed events into STATUSTEXT (chunked past 50 characters),
MISSION_ITEM_REACHED and MISSION_CURRENT. The flight stack is stepped by the process
with sensor data (see simport.py); this object only reads its statuses and commands it.

Nothing a ground station sends ends the vehicle: every handler runs under a guard that
logs an unexpected exception (stderr, with the message that caused it), answers with
the protocol's failure result and keeps the flight state; so does every part of poll.
"""
from __future__ import annotations

import math
import sys
import traceback

from ..common.events import ItemReached, ItemStarted, Severity, StatusText
from ..common.frames import GeoOrigin
from ..mavlink.dialect import mav
from ..mavlink.items import FENCE, MISSION, Item, seq_of, validate_fence, validate_mission
from .battery import BatteryEstimate
from .commands import ack
from .dispatch import handler_of
from .ftp import FtpServer
from .missions import MissionStore
from .parameters import ParamServer, param_name
from .storage import Storage
from .streams import Streams
from .system_commands import banner_lines

# messages that change the vehicle: refused unsigned when a signing key is set
GUARDED = {"COMMAND_LONG", "COMMAND_INT", "PARAM_SET", "MISSION_COUNT", "MISSION_ITEM",
           "MISSION_ITEM_INT", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "SET_MODE",
           "SET_POSITION_TARGET_GLOBAL_INT", "SET_POSITION_TARGET_LOCAL_NED", "SETUP_SIGNING",
           "REQUEST_DATA_STREAM", "SET_GPS_GLOBAL_ORIGIN",
           # what flies the vehicle or moves its obstacles: the sticks, a companion's scan
           "RC_CHANNELS_OVERRIDE", "MANUAL_CONTROL", "OBSTACLE_DISTANCE"}
STATUSTEXT_LEN = 50
STATUSTEXT_MAX_CHUNKS = 4           # ArduPilot sends at most 4 chunks (200 characters)
MAX_TRACEBACKS = 20                 # distinct failures logged with their traceback
REFUSAL_PERIOD_S = 1.0              # a repeated refusal reason is told at most this often


class VehicleServer:
    def __init__(self, flight, storage: Storage | None = None, sysid: int | None = 1,
                 compid: int = 1, signing_key: bytes | None = None, make_flight=None):
        self.storage = storage or Storage(None)
        self.sysid_explicit = sysid is not None
        self.sysid, self.compid = (sysid if sysid is not None else 1), compid
        self.cli_signing_key = signing_key
        self.make_flight = make_flight
        self.origin: GeoOrigin | None = None
        self.t_sim = 0.0
        self.wall = 0.0
        self.unix_offset = None            # wall (monotonic) -> unix time, set by the process
        self.errors = 0                    # unexpected exceptions caught (logged)
        self.stick_notices = {}            # system id -> when sticks from it were last refused (dispatch)
        self._error_counts: dict = {}
        self.on_reboot: list = []          # callbacks(new FlightStack) after a reboot
        self.on_sysid: list = []           # callbacks(sysid) when the system id changes
        self.ctx_link = self.ctx_peer = None
        self.link_keys: dict = {}          # link -> SRn index
        self._refused_at: dict = {}
        self._reboot_pending = False
        self._hb_wall = -math.inf
        self._hb_sim = -math.inf
        self._statustext_id = 0
        self._boot(flight)

    def _boot(self, flight) -> None:
        """Everything that a reboot re-initialises: the flight stack, parameters,
        missions and signing key from storage, the battery estimate, stream rates."""
        self.flight = flight
        self.p = flight.p
        self.meas = None
        self.events: list = []           # the endpoint's own (refusals, uploads)
        self.battery = BatteryEstimate(self.p["BATT_CAPACITY"])
        self.params = ParamServer(self.p, self.storage, self.emit)
        self.params.load()
        self._check_stored_items()
        self.missions = MissionStore(self)
        self.missions.load(self.storage)
        streams = getattr(self, "streams", None)
        self.streams = Streams(self)
        if streams is not None:
            for key, lr in streams.links.items():
                self.streams.add_link(key, lr.sr)
        self.ftp = FtpServer({"@PARAM/param.pck": self._param_file}, on_param_open=self._ftp_banner)
        self._ftp_extra: list = []
        self.signing_key = self.cli_signing_key or self._stored_key()
        if not self.sysid_explicit:
            self.sysid = int(self.p["SYSID_THISMAV"])
        if self.origin is not None:
            self.missions.apply(mav.MAV_MISSION_TYPE_MISSION)
            self.missions.apply(mav.MAV_MISSION_TYPE_FENCE)

    def emit(self, ev) -> None:
        self.events.append(ev)

    def refuse(self, text: str, severity=Severity.WARNING) -> None:
        """A refusal's reason as STATUSTEXT, at most once per REFUSAL_PERIOD_S per text."""
        last = self._refused_at.get(text)
        if last is not None and self.wall - last < REFUSAL_PERIOD_S:
            return
        if len(self._refused_at) > 256:
            self._refused_at.clear()
        self._refused_at[text] = self.wall
        self.emit(StatusText(text, severity))

    def add_link(self, link, sr_index: int) -> None:
        """A ground-station link of the process, with its SRn_* parameter index."""
        self.link_keys[link] = sr_index
        self.streams.add_link(link, sr_index)

    # -- storage checks ------------------------------------------------------------------
    def _check_stored_items(self) -> None:
        for name, check in (("mission.json", _check_mission_file), ("fence.json", _check_fence_file)):
            _data, problem = self.storage.load_checked(name, [], check)
            if problem:
                self.emit(StatusText(f"{name}: {problem}; moved aside, not loaded", Severity.ERROR))

    def _stored_key(self):
        data, problem = self.storage.load_checked("signing.json", None, _check_signing_file)
        if problem:
            self.emit(StatusText(f"signing.json: {problem}; moved aside, signing off", Severity.ERROR))
        return bytes.fromhex(data["key"]) if data else None

    # -- from the sim link ------------------------------------------------------------------
    def set_origin(self, lat: float, lon: float, alt: float) -> None:
        if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(alt)
                and abs(lat) <= 90 and abs(lon) <= 180 and abs(alt) <= 1e5):
            return
        o = self.origin
        if o is not None and (o.lat_deg, o.lon_deg, o.alt_m) == (lat, lon, alt):
            return
        self.origin = GeoOrigin(lat, lon, alt)
        self.missions.apply(mav.MAV_MISSION_TYPE_MISSION)
        self.missions.apply(mav.MAV_MISSION_TYPE_FENCE)

    def on_measurement(self, m) -> None:
        """After the flight stack stepped on m (sim time m.t). Never raises (it runs
        in the simulator's lockstep)."""
        self.meas = m
        self.t_sim = m.t
        try:
            self.battery.update(m.t, self.flight.pwm)
            self.streams.observe(m)
        except Exception as e:
            self.report_error("observing a measurement", e)

    def wants_poll(self) -> bool:
        """Events to tell, or a stream due: poll now rather than at the next wall tick."""
        return self.flight.has_events() or bool(self.events or self.missions.server.events) or \
            self.t_sim >= self.streams.next_any or self._reboot_pending

    # -- errors -------------------------------------------------------------------------------
    def report_error(self, what: str, exc: BaseException, msg=None) -> None:
        """An unexpected exception, caught: logged on stderr (with the message that
        caused it), counted; the vehicle goes on. The same failure repeating is logged
        again at its 10th, 100th, ... occurrence, so stderr cannot flood."""
        self.errors += 1
        key = (what, type(exc).__name__)
        n = self._error_counts[key] = self._error_counts.get(key, 0) + 1
        if n > 1 and not math.log10(n).is_integer():
            return
        try:
            text = f"uqh-autopilot: internal error {what}: {exc.__class__.__name__}: {exc}"
            if n > 1:
                text += f" ({n} times)"
            if msg is not None:
                text += f"\n  message: {_describe(msg)}"
            if n == 1 and len(self._error_counts) <= MAX_TRACEBACKS:
                text += "\n" + "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)).rstrip()
            print(text, file=sys.stderr, flush=True)
        except Exception:           # pragma: no cover - logging must not fail either
            pass

    # -- GCS messages -------------------------------------------------------------------------
    def handle(self, m, link, peer, now: float):
        """One ground-station message -> the replies. Never raises."""
        self.wall = now
        try:
            return self._handle(m, link, peer, now)
        except Exception as e:
            self.report_error(f"handling {_type(m)}", e, m)
            try:
                return [(link, peer, r) for r in _failure_reply(self, m)]
            except Exception:
                return []

    def _handle(self, m, link, peer, now: float):
        t = m.get_type()
        if t == "BAD_DATA" or t.startswith("UNKNOWN"):
            return []
        tsys = getattr(m, "target_system", None)
        if tsys not in (None, 0, self.sysid):
            return []
        tcomp = getattr(m, "target_component", None)
        if tcomp not in (None, 0, self.compid):
            return []
        out = []
        self.ctx_link, self.ctx_peer = link, peer

        def reply(msg):
            out.append((link, peer, msg))

        if self.signing_key is not None and t in GUARDED and not m.get_signed():
            self.refuse(f"unsigned {t} refused (signing is on)")
            if t in ("COMMAND_LONG", "COMMAND_INT"):
                reply(ack(m, mav.MAV_RESULT_DENIED))
            elif t in ("MISSION_COUNT", "MISSION_CLEAR_ALL"):
                reply(mav.MAVLink_mission_ack_message(m.get_srcSystem(), m.get_srcComponent(),
                                                      mav.MAV_MISSION_DENIED, getattr(m, "mission_type", 0)))
            elif t == "PARAM_SET":
                name = param_name(m.param_id)
                if self.p.spec(name):
                    reply(self.params.value(name))
            return out
        h = handler_of(t)
        return out if h is None else h(self, m, link, peer, now)

    def take_ftp_extra(self) -> list:
        """The messages the FTP server's callbacks queued (the parameter banner)."""
        out, self._ftp_extra = self._ftp_extra, []
        return out

    def setup_signing(self, m) -> None:
        """SETUP_SIGNING: refused while armed (as ArduPilot); unsigned only while no key
        is set (the GUARDED rule above); an all-zero key turns signing off."""
        if self.flight.status().armed:
            self.refuse("SETUP_SIGNING refused: disarm first", Severity.WARNING)
            return
        key = bytes(m.secret_key)
        self.signing_key = None if not any(key) else key
        self.storage.save("signing.json", {"key": key.hex()} if self.signing_key else None)
        self.emit(StatusText("signing " + ("on" if self.signing_key else "off")))

    def request_data_stream(self, m, link) -> None:
        """REQUEST_DATA_STREAM: the group's SRn_* rate on this link, live and not
        persisted (as ArduCopter), clamped to SRn_*'s range."""
        if m.start_stop not in (0, 1):
            return
        rate = min(int(m.req_message_rate), 50)
        changed = self.streams.request_data_stream(int(m.req_stream_id), rate, bool(m.start_stop), link)
        sr = self.streams.link(link).sr
        if changed and sr is not None:
            for group, hz in changed:
                name = f"SR{sr}_{group}"
                if self.p.spec(name):
                    self.params.set_volatile(name, int(hz))

    # -- reboot -----------------------------------------------------------------------------
    def request_reboot(self) -> bool:
        """PREFLIGHT_REBOOT_SHUTDOWN accepted: reboot at the next poll (after the ACK)."""
        self._reboot_pending = True
        return True

    def reboot(self) -> None:
        """Re-read storage and re-initialise, as a restart would; the links, the
        simulator's origin and the sim clock stay."""
        if self.make_flight is not None:
            flight = self.make_flight()
        else:
            from ..flight import FlightStack
            from ..params import Params
            flight = FlightStack(Params())
        old_sysid = self.sysid
        self._boot(flight)
        self.streams.reset_rates()
        for cb in self.on_reboot:
            cb(flight)
        if self.sysid != old_sysid:
            for cb in self.on_sysid:
                cb(self.sysid)
        for text in banner_lines():
            self.emit(StatusText(text))

    # -- outgoing -------------------------------------------------------------------------------
    def _param_file(self, read_size: int, query: str) -> bytes:
        return self.params.packed(read_size, "withdefaults=1" in query)

    def _ftp_banner(self, src) -> None:
        self._ftp_extra += [mav.MAVLink_statustext_message(int(Severity.INFO), t.encode()[:50])
                            for t in banner_lines()]

    def statustext(self, severity: int, text: str):
        """One STATUSTEXT, or chunks of 50 characters with a common id and chunk_seq
        (MAVLink 2; ArduPilot's limit of 4 chunks), the last one NUL-terminated."""
        data = text.encode("ascii", "replace")
        if len(data) <= STATUSTEXT_LEN:
            return [mav.MAVLink_statustext_message(severity, data, 0, 0)]
        self._statustext_id = self._statustext_id % 65535 + 1
        data = data[:STATUSTEXT_LEN * STATUSTEXT_MAX_CHUNKS - 1]
        chunks = [data[i:i + STATUSTEXT_LEN] for i in range(0, len(data), STATUSTEXT_LEN)]
        if len(chunks[-1]) == STATUSTEXT_LEN:
            chunks.append(b"")            # a full last chunk: an empty one terminates
        return [mav.MAVLink_statustext_message(severity, c, self._statustext_id, i) for i, c in enumerate(chunks)]

    def poll(self, now: float):
        """Streams, protocol timeouts and events -> [(link | None, peer | None, msg)].
        Never raises: each part runs under its own guard."""
        self.wall = now
        out = []
        for part in (self._poll_reboot, self._poll_heartbeat, self._poll_streams, self._poll_params,
                     self._poll_missions, self._poll_events):
            try:
                out += part(now)
            except Exception as e:
                self.report_error(f"in poll ({part.__name__})", e)
        return out

    def _poll_reboot(self, now):
        if self._reboot_pending:
            self._reboot_pending = False
            self.reboot()
        return []

    def _poll_heartbeat(self, now):
        # 1 Hz of sim time, and at least 1 Hz of wall time
        if self.t_sim - self._hb_sim >= 1.0 or now - self._hb_wall >= 1.0:
            self._hb_sim, self._hb_wall = self.t_sim, now
            return [(None, None, self.streams.heartbeat())]
        return []

    def _poll_streams(self, now):
        return [(key, None, msg) for key, msg in self.streams.due(self.t_sim)]

    def _poll_params(self, now):
        return self.params.poll()

    def _poll_missions(self, now):
        ms = self.missions.server
        out = [(lk, pp, msg) for (lk, pp), msg in ms.tick(now)]
        for text in ms.events:
            self.emit(StatusText(text, Severity.WARNING))
        ms.events.clear()
        return out

    def _poll_events(self, now):
        out = []
        events = self.flight.take_events() + self.events
        self.events = []
        for ev in events:
            if isinstance(ev, ItemReached):
                out.append((None, None, mav.MAVLink_mission_item_reached_message(max(0, min(65535, seq_of(ev.index))))))
            elif isinstance(ev, ItemStarted):
                out.append((None, None, self.streams.mission_current()))
            else:
                out += [(None, None, msg) for msg in self.statustext(int(ev.severity), ev.text)]
        return out


# -- stored files -----------------------------------------------------------------------
def _items_of(data, mission_type):
    if not isinstance(data, list):
        raise ValueError("not a list of items")
    items = [Item.from_json(d) for d in data]
    for it in items:
        for v in (it.param1, it.param2, it.param3, it.param4, it.z):
            if not isinstance(v, (int, float)) or math.isinf(v):
                raise ValueError(f"item {it.seq}: {v!r} is not a valid number")
        for v in (it.seq, it.frame, it.command, it.x, it.y, it.current, it.autocontinue):
            if not isinstance(v, int) or not -2 ** 31 <= v < 2 ** 31:
                raise ValueError(f"item {it.seq}: {v!r} is not a 32-bit integer")
        if it.mission_type != mission_type:
            raise ValueError(f"item {it.seq}: mission type {it.mission_type}")
    return items


def _check_mission_file(data):
    items = _items_of(data, MISSION)
    res, text = validate_mission(items) if len(items) > 1 else (mav.MAV_MISSION_ACCEPTED, "")
    return None if res == mav.MAV_MISSION_ACCEPTED else text


def _check_fence_file(data):
    res, text = validate_fence(_items_of(data, FENCE))
    return None if res == mav.MAV_MISSION_ACCEPTED else text


def _check_signing_file(data):
    if data is None:
        return None
    key = data.get("key") if isinstance(data, dict) else None
    if not isinstance(key, str) or len(key) != 64:
        return "no 64-hex-digit key"
    bytes.fromhex(key)
    return None


# -- failures ---------------------------------------------------------------------------
def _type(m) -> str:
    try:
        return m.get_type()
    except Exception:
        return type(m).__name__


def _describe(m) -> str:
    try:
        return f"{m.get_type()} from {m.get_srcSystem()}/{m.get_srcComponent()} {m.to_dict()}"[:2000]
    except Exception:
        return repr(m)[:2000]


def _failure_reply(vs, m):
    """The protocol's failure answer to a message whose handler failed unexpectedly."""
    t = m.get_type()
    if t in ("COMMAND_LONG", "COMMAND_INT"):
        return [ack(m, mav.MAV_RESULT_FAILED)]
    if t in ("MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_CLEAR_ALL"):
        mt = int(getattr(m, "mission_type", 0))
        vs.missions.server.rx.pop(mt, None)
        return [mav.MAVLink_mission_ack_message(m.get_srcSystem(), m.get_srcComponent(), mav.MAV_MISSION_ERROR, mt)]
    if t == "PARAM_SET":
        name = param_name(m.param_id)
        return [vs.params.value(name)] if vs.p.spec(name) else []
    return []
