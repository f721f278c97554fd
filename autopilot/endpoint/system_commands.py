"""The endpoint's own commands (docs/contract.md §4.3): telemetry requests per link
(SET_MESSAGE_INTERVAL, GET_MESSAGE_INTERVAL, REQUEST_MESSAGE and its two old forms),
DO_SEND_BANNER and PREFLIGHT_REBOOT_SHUTDOWN. commands.py merges SYSTEM_HANDLERS
into its HANDLERS; a handler is (vs, m, is_int, after) -> MAV_RESULT as there, and
reads the link the command came on from `vs.ctx_link`.
"""
from __future__ import annotations

from ..common.events import Severity
from ..mavlink.dialect import mav
from .streams import VERSION

R = mav
try:
    from importlib.metadata import version as _version
    UQH_VERSION = _version("uqh")
except Exception:                 # pragma: no cover - not installed
    UQH_VERSION = "0.1.0"
FRAME = "QUAD/PLUS"        # Eq. 2: u1, u2 the pitch pair and u3, u4 the roll pair, on the axes


def banner_lines() -> list[str]:
    """What ArduCopter says on DO_SEND_BANNER (and after a boot): firmware, frame."""
    major, minor, patch = VERSION
    return [f"ArduCopter V{major}.{minor}.{patch}-dev (uqh {UQH_VERSION})", "uqh SITL: paper quadrotor model",
            f"Frame: {FRAME}"]


def banner_messages():
    return [mav.MAVLink_statustext_message(int(Severity.INFO), t.encode()[:50]) for t in banner_lines()]


def _set_message_interval(vs, m, is_int, after):
    ok = vs.streams.set_interval(int(m.param1), m.param2, link=vs.ctx_link)
    return R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_UNSUPPORTED


def _get_message_interval(vs, m, is_int, after):
    mid = int(m.param1)
    after(mav.MAVLink_message_interval_message(mid, vs.streams.interval_us(mid, link=vs.ctx_link)))
    return R.MAV_RESULT_ACCEPTED


def _request_message(vs, m, is_int, after):
    mid = {R.MAV_CMD_GET_HOME_POSITION: R.MAVLINK_MSG_ID_HOME_POSITION,
           R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: R.MAVLINK_MSG_ID_AUTOPILOT_VERSION}.get(m.command, None)
    if mid is None:
        mid = int(m.param1)
    if vs.streams.builder(mid) is None:
        return R.MAV_RESULT_UNSUPPORTED
    msg = vs.streams.build(mid)
    if msg is None:
        return R.MAV_RESULT_TEMPORARILY_REJECTED
    after(msg)
    return R.MAV_RESULT_ACCEPTED


def _send_banner(vs, m, is_int, after):
    for msg in banner_messages():
        after(msg)
    return R.MAV_RESULT_ACCEPTED


def _reboot(vs, m, is_int, after):
    """param1 1 (reboot) or 3 (to the bootloader: the same here) while disarmed: the
    vehicle re-reads its storage and re-initialises after the ACK; links stay."""
    if vs.flight.status().armed:
        vs.refuse("Reboot refused: disarm first")
        return R.MAV_RESULT_FAILED
    if m.param1 not in (1.0, 3.0):
        return R.MAV_RESULT_UNSUPPORTED
    if not vs.request_reboot():
        return R.MAV_RESULT_UNSUPPORTED
    return R.MAV_RESULT_ACCEPTED


SYSTEM_HANDLERS = {
    R.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
    R.MAV_CMD_GET_MESSAGE_INTERVAL: _get_message_interval,
    R.MAV_CMD_REQUEST_MESSAGE: _request_message,
    R.MAV_CMD_GET_HOME_POSITION: _request_message,
    R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _request_message,
    R.MAV_CMD_DO_SEND_BANNER: _send_banner,
    R.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: _reboot,
}
