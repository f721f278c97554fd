"""The stream schedule of each ground-station link, in sim time (docs/contract.md §4.2):
ArduCopter's stream groups (SRn_* parameters, REQUEST_DATA_STREAM) with per-message
overrides (SET_MESSAGE_INTERVAL). Only when a message is due; what it holds is built in
streams.py."""
from __future__ import annotations

import math

from ..mavlink.dialect import mav
from ..mavlink.wire import clamp_int
from ..params import SR_DEFAULTS

M = mav
# ArduCopter's stream groups (GCS_MAVLink_Copter.cpp), restricted to what uqh sends;
# SRn_<GROUP> (Hz) sets every message of a group on link n, as REQUEST_DATA_STREAM does
GROUPS = {
    "RAW_SENS": (M.MAVLINK_MSG_ID_RAW_IMU, M.MAVLINK_MSG_ID_SCALED_PRESSURE),
    "EXT_STAT": (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_MISSION_CURRENT, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                 M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT, M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT),
    "RC_CHAN": (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, M.MAVLINK_MSG_ID_RC_CHANNELS),
    "RAW_CTRL": (),
    "POSITION": (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    "EXTRA1": (M.MAVLINK_MSG_ID_ATTITUDE,),
    "EXTRA2": (M.MAVLINK_MSG_ID_VFR_HUD,),
    "EXTRA3": (M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
               M.MAVLINK_MSG_ID_VIBRATION),
    "PARAMS": (),        # the parameter list has its own pacing (parameters.py)
    "ADSB": (M.MAVLINK_MSG_ID_ADSB_VEHICLE,),   # the obstacle database's points (callsign "OA_DB")
}
# uqh's defaults for SRn_* (Hz, params.py): the rates of the contract; ArduCopter's
# are 0 (its ground stations ask for streams at connect, as MAVProxy and Mission Planner do)
GROUP_DEFAULT_HZ = SR_DEFAULTS
GROUP_OF = {mid: g for g, mids in GROUPS.items() for mid in mids}
# REQUEST_DATA_STREAM's MAV_DATA_STREAM ids -> groups (0 = all but PARAMS)
DATA_STREAM_GROUP = {M.MAV_DATA_STREAM_RAW_SENSORS: "RAW_SENS", M.MAV_DATA_STREAM_EXTENDED_STATUS: "EXT_STAT",
                     M.MAV_DATA_STREAM_RC_CHANNELS: "RC_CHAN", M.MAV_DATA_STREAM_RAW_CONTROLLER: "RAW_CTRL",
                     M.MAV_DATA_STREAM_POSITION: "POSITION", M.MAV_DATA_STREAM_EXTRA1: "EXTRA1",
                     M.MAV_DATA_STREAM_EXTRA2: "EXTRA2", M.MAV_DATA_STREAM_EXTRA3: "EXTRA3"}
SR_LINKS = 4              # SR0_* .. SR3_*: the first four --gcs links
# streamed outside ArduCopter's groups (Hz of sim time); 0: on request only
UNGROUPED_RATES = {
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 10.0,   # "xt_est": the EKF prediction of Eq. 5
    M.MAVLINK_MSG_ID_NAMED_VALUE_INT: 4.0,      # "avoid": 1 while a detour is flown, 2 no path, +4 safety layer
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 0.0,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 0.0,
    M.MAVLINK_MSG_ID_SCALED_IMU: 0.0,
    # the proximity sensor (issue 16; endpoint/proximity_messages.py), while it sends scans:
    # DISTANCE_SENSOR one 45-degree sector per message (each sector at 1 Hz)
    M.MAVLINK_MSG_ID_OBSTACLE_DISTANCE: 2.0,
    M.MAVLINK_MSG_ID_DISTANCE_SENSOR: 8.0,
}
# the default rate of each streamed message with the default SRn_* values (the contract)
DEFAULT_RATES = {**{mid: float(GROUP_DEFAULT_HZ[g]) for mid, g in GROUP_OF.items()},
                 **{k: v for k, v in UNGROUPED_RATES.items() if v > 0}}


class LinkRates:
    """The stream schedule of one link: group rates (SRn_*), per-message overrides."""

    def __init__(self, key, sr_index, params):
        self.key = key
        self.sr = sr_index
        self.group_hz = {}
        for g, d in GROUP_DEFAULT_HZ.items():
            v = params.get(f"SR{sr_index}_{g}") if sr_index is not None and sr_index < SR_LINKS else None
            self.group_hz[g] = float(v if v is not None else d)
        self.override: dict[int, float] = {}
        self.next: dict[int, float] = {}
        self.next_any = -math.inf
        self._active = None              # {msgid: period s} of what streams, cached

    def changed(self) -> None:
        self._active = None
        self.next_any = -math.inf

    def active(self, streamable) -> dict:
        if self._active is None:
            self._active = {mid: 1.0 / r for mid in streamable if (r := self.rate(mid)) > 0}
        return self._active

    def rate(self, mid: int) -> float:
        r = self.override.get(mid)
        if r is not None:
            return r
        g = GROUP_OF.get(mid)
        if g is not None:
            return self.group_hz[g]
        return UNGROUPED_RATES.get(mid, 0.0)


class StreamSchedule:
    """The links' rates and when each message is next due. `params()` gives the
    parameter table (SRn_*), `known` the message ids that have a builder, `streamable`
    those that may stream."""

    def __init__(self, params, known, streamable):
        self.params = params
        self.known = known
        self.streamable = streamable
        self.links: dict = {}             # link key -> LinkRates
        self.next_any = -math.inf

    def add_link(self, key, sr_index) -> LinkRates:
        lr = LinkRates(key, sr_index, self.params())
        self.links[key] = lr
        self.next_any = -math.inf
        return lr

    def link(self, key) -> LinkRates:
        lr = self.links.get(key)
        if lr is None:
            if None in self.links and len(self.links) == 1:
                return self.links[None]          # one unnamed link (tests, one-link use)
            lr = self.add_link(key, len(self.links))
        return lr

    def reset_rates(self) -> None:
        """At boot and reboot: every link's rates from its SRn_* parameters."""
        for key, lr in list(self.links.items()):
            self.links[key] = LinkRates(key, lr.sr, self.params())
        self.next_any = -math.inf

    def set_interval(self, msgid: int, interval_us: float, link=None) -> bool:
        """SET_MESSAGE_INTERVAL on a link: < 0 stops, 0 the default rate, else the
        period (us)."""
        if msgid not in self.known or msgid == M.MAVLINK_MSG_ID_HEARTBEAT:
            return False
        lr = self.link(link)
        if interval_us < 0:
            lr.override[msgid] = 0.0
        elif interval_us == 0:
            lr.override.pop(msgid, None)
        else:
            lr.override[msgid] = 1e6 / interval_us
        lr.next.pop(msgid, None)
        lr.changed()
        self.next_any = -math.inf
        return True

    def interval_us(self, msgid: int, link=None) -> int:
        if msgid == M.MAVLINK_MSG_ID_HEARTBEAT:
            return 1_000_000
        rate = self.link(link).rate(msgid) if msgid in self.known else 0.0
        return clamp_int(1e6 / rate, 1, 2 ** 31 - 1) if rate > 0 else -1

    def request_data_stream(self, stream_id: int, rate_hz: int, start: bool, link=None):
        """REQUEST_DATA_STREAM: a group's rate (ALL: every group but PARAMS), replacing the
        per-message intervals of its messages -> [(group, Hz)] changed, or None for an
        unknown stream."""
        lr = self.link(link)
        hz = float(rate_hz) if start else 0.0
        if stream_id == M.MAV_DATA_STREAM_ALL:
            groups = [g for g in GROUPS if g != "PARAMS"]
        elif stream_id in DATA_STREAM_GROUP:
            groups = [DATA_STREAM_GROUP[stream_id]]
        else:
            return None
        for g in groups:
            lr.group_hz[g] = hz
            for mid in GROUPS[g]:
                lr.override.pop(mid, None)
                lr.next.pop(mid, None)
        lr.changed()
        self.next_any = -math.inf
        return [(g, hz) for g in groups]

    def due(self, t_sim: float, build):
        """The streamed messages due at sim time t_sim -> [(link key, message)], each
        built by build(msgid) (None: skipped); a message due on several links is built once."""
        out = []
        if t_sim < self.next_any:
            return out
        if not self.links:
            self.add_link(None, 0)
        built = {}
        nxt_all = math.inf
        for key, lr in self.links.items():
            if t_sim >= lr.next_any:
                nxt_link = math.inf
                nexts = lr.next
                for mid, period in lr.active(self.streamable).items():
                    nxt = nexts.get(mid, -math.inf)
                    if t_sim >= nxt:
                        nxt = max(nxt + period, t_sim) if nxt > -math.inf else t_sim + period
                        nexts[mid] = nxt
                        msg = built[mid] if mid in built else built.setdefault(mid, build(mid))
                        if msg is not None:
                            out.append((key, msg))
                    if nxt < nxt_link:
                        nxt_link = nxt
                lr.next_any = nxt_link
            nxt_all = min(nxt_all, lr.next_any)
        self.next_any = nxt_all
        return out
