"""ArduCopter's pre-arm checks that uqh has (AP_Arming, Copter's arming checks): each
failing one as its "PreArm: ..." reason."""
from __future__ import annotations

from .arming import ARMING_CHECK_ALL, ARMING_CHECK_BATTERY, check_enabled
from .failsafe import FENCE_ALT_MAX, FENCE_CIRCLE


def prearm_failures(m, pos_ok: bool, fence, home, home_locked: bool, battery, fs_cfg,
                    checks: int = ARMING_CHECK_ALL) -> list[str]:
    """m: the last measurement (None: none yet); fence: the FenceMonitor; home: ENU, kept
    on arming when home_locked; battery: BatteryState or None; fs_cfg: FailsafeConfig;
    checks: ARMING_CHECK. -> the reasons (empty: armable)."""
    if m is None:
        return ["PreArm: Waiting for sensor data"]
    out = []
    if not pos_ok:
        out.append("PreArm: Need Position Estimate")
    if fence.enabled and not fence.present():
        out.append("PreArm: Fences enabled, but none selected")
    elif fence.enabled_fences():
        c = fence.cfg
        if fence.enabled_fences() & FENCE_CIRCLE and c.radius_m < c.margin_m:
            out.append("PreArm: Circle FENCE_MARGIN is greater than FENCE_RADIUS")
        h = (m.x, m.y, m.z) if not home_locked else home
        breached = fence.breached_at(m.x, m.y, m.z - h[2], h) & ~FENCE_ALT_MAX
        if breached:
            out.append(f"PreArm: Vehicle breaching {fence.names(breached)}")
    if battery is not None and check_enabled(checks, ARMING_CHECK_BATTERY):
        out += _battery_failures(battery, fs_cfg)
    return out


def _battery_failures(b, c) -> list[str]:
    out = []
    remaining = c.batt_capacity_mah - b.consumed_mah
    if c.batt_crt_volt > 0 and 0 < b.voltage_v < c.batt_crt_volt:
        out.append("PreArm: Battery 1 below critical voltage failsafe")
    elif c.batt_low_volt > 0 and 0 < b.voltage_v < c.batt_low_volt:
        out.append("PreArm: Battery 1 below low voltage failsafe")
    if c.batt_crt_mah > 0 and remaining < c.batt_crt_mah:
        out.append("PreArm: Battery 1 below critical capacity failsafe")
    elif c.batt_low_mah > 0 and remaining < c.batt_low_mah:
        out.append("PreArm: Battery 1 below low capacity failsafe")
    return out
