"""The flight stack, sans-IO: `step(measurement) -> four PWM commands (0..1 of uc_max)`.

    mode / mission sequencing  ->  setpoint (climb, path, hold, land)
    path follower (guidance + avoidance, GD_RATE_HZ)  ->  psi_d
    controller (velocity, height, fuzzy-PD attitude, mixer, 250 Hz)  ->  PWM

Commands (arm, mode, take-off, mission, fence) are plain method calls that return a
result; events for ground stations (STATUSTEXT, item reached) queue in `events`.
"""
from __future__ import annotations

import math

from .avoidance import Avoider
from .control import Controller
from .mission import (DO_CHANGE_SPEED, NAV_LAND, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH,
                      NAV_TAKEOFF, NAV_WAYPOINT, MissionItem)
from .params import Params
from .pathfollow import DONE, PathFollower

# ArduCopter custom_mode numbers (DESIGN.md section 4)
STABILIZE, AUTO, GUIDED, LOITER, RTL, LAND = 0, 3, 4, 5, 6, 9
MODE_NAMES = {STABILIZE: "STABILIZE", AUTO: "AUTO", GUIDED: "GUIDED", LOITER: "LOITER",
              RTL: "RTL", LAND: "LAND"}
MODE_NUMBERS = {v: k for k, v in MODE_NAMES.items()}

# phases of the setpoint generator
IDLE, CLIMB, FOLLOW, HOLD, DESCEND = "idle", "climb", "follow", "hold", "descend"

# severities (MAV_SEVERITY)
SEV_CRITICAL, SEV_WARNING, SEV_NOTICE, SEV_INFO = 2, 4, 5, 6


class FlightStack:
    def __init__(self, params: Params | None = None, obstacles=(), mission=()):
        self.p = params or Params()
        self.ctrl = Controller(self.p)
        self.follower = PathFollower(self.p)
        self.obstacles: list = []
        self._margin = None
        self._pver = -1
        self.set_fence(obstacles)
        self.mission: list[MissionItem] = list(mission)
        self.seq = 0                 # current mission item
        self.armed = False
        self.mode = STABILIZE
        self.phase = IDLE
        self.landed = True
        self.home = (0.0, 0.0, 0.0)  # ENU where armed
        self.events: list[tuple] = []   # ("text", severity, str) | ("reached", seq) | ("current", seq)
        self._speed_override = None   # DO_CHANGE_SPEED; otherwise WPNAV_SPEED (live)
        self.t = None
        self._next_guid = -math.inf
        self._m = None
        self._hold = (0.0, 0.0, 0.0)
        self._psi_d = 0.0
        self._z_d = 0.0
        self._vz_d = 0.0
        self._alt = self.p["TKOFF_ALT"]
        self._climb_to = 0.0
        self._after_follow = None
        self._wp_seqs: list[int] = []
        self._wp_alts: list[float] = []
        self._loiter_until = None
        self._landed_since = None
        self.no_path = False
        self.pwm = (0.0, 0.0, 0.0, 0.0)

    # -- configuration ------------------------------------------------------------
    def set_fence(self, obstacles) -> None:
        self.obstacles = list(obstacles)
        self._margin = (self.p["AVD_MARGIN"], self.p["AVD_GAP"])
        self.follower.set_avoider(Avoider(self.obstacles, *self._margin) if self.obstacles else None)

    def set_mission(self, items) -> None:
        """Replace the mission; in AUTO the new one starts from its first item."""
        self.mission = list(items)
        if self.mode == AUTO and self.armed and not self.landed:
            self._start_item(0)

    def _text(self, sev: int, text: str) -> None:
        self.events.append(("text", sev, text))

    # -- commands (return True if accepted) -------------------------------------
    def arm(self) -> bool:
        if self.armed:
            return True
        if self._m is None:
            return False
        self.armed = True
        self.home = (self._m.x, self._m.y, self._m.z)
        self.ctrl.reset()
        self._hold = self.home
        self._psi_d = self._m.psi
        self.phase = IDLE
        self._text(SEV_INFO, "Arming motors")
        if self.mode == AUTO:
            self._start_item(0)
        return True

    def disarm(self, force: bool = False) -> bool:
        if not self.armed:
            return True
        if not self.landed and not force:
            return False
        self.armed = False
        self.phase = IDLE
        self._text(SEV_INFO, "Disarming motors")
        return True

    def set_mode(self, mode: int) -> bool:
        if mode not in MODE_NAMES:
            return False
        self.mode = mode
        m = self._m
        if m is None:
            return True
        if mode == AUTO:
            if self.armed:
                self._start_item(0 if self.landed else self.seq)
        elif mode == GUIDED or mode == LOITER or mode == STABILIZE:
            self._enter_hold(m.x, m.y, m.z if not self.landed else self._m.z)
        elif mode == LAND:
            self._enter_descend()
        elif mode == RTL:
            self._goto(self.home[0], self.home[1], max(m.z, self.p["RTL_ALT"] / 100.0),
                       then=self._enter_descend)
        self._text(SEV_INFO, f"Mode {MODE_NAMES[mode]}")
        return True

    def takeoff(self, alt_m: float) -> bool:
        if not self.armed or self.mode not in (GUIDED, AUTO):
            return False
        self._climb(alt_m, then=self._hold_here)
        return True

    def start_mission(self) -> bool:
        if not self.armed or not self.mission:
            return False
        self.mode = AUTO
        self._start_item(0 if self.landed else self.seq)
        return True

    def goto(self, x: float, y: float, alt: float) -> bool:
        """GUIDED go-to (ENU m, alt above home)."""
        if not self.armed or self.mode != GUIDED or self.landed:
            return False
        self._goto(x, y, alt, then=self._hold_here)
        return True

    @property
    def speed(self) -> float:
        return self._speed_override if self._speed_override is not None else self.p["WPNAV_SPEED"]

    def set_speed(self, speed: float) -> bool:
        if not speed > 0:
            return False
        self._speed_override = min(speed, 20.0)
        return True

    # -- setpoint generators --------------------------------------------------------
    def _enter_hold(self, x, y, z):
        self.phase = HOLD
        self._hold = (x, y, z)

    def _hold_here(self):
        m = self._m
        self._enter_hold(m.x, m.y, self._z_d if self._z_d > 0.5 else m.z)

    def _climb(self, alt, then):
        m = self._m
        self.phase = CLIMB
        self.landed = False
        self._hold = (m.x, m.y, alt)
        self._climb_to = alt
        self._z_d = m.z
        self._after_climb = then

    def _goto(self, x, y, alt, then):
        m = self._m
        self._alt = alt
        x, y = self.follower.safe_point(x, y)
        if math.hypot(x - m.x, y - m.y) < 2.0:
            self._enter_hold(x, y, alt)
            then()
            return
        self.follower.start([(x, y)], m.x, m.y)
        self.phase = FOLLOW
        self._wp_seqs = []
        self._wp_alts = []
        self._after_follow = lambda: (self._enter_hold(*self.follower.end_point, alt), then())
        self._next_guid = -math.inf

    def _enter_descend(self):
        m = self._m
        hx, hy, _ = self._hold if self.phase == HOLD else (m.x, m.y, m.z)
        self.phase = DESCEND
        self._hold = (hx, hy, 0.0)
        self._z_d = m.z
        self._landed_since = None

    # -- mission sequencing ---------------------------------------------------------
    def _start_item(self, i: int) -> None:
        m = self._m
        while True:
            if i >= len(self.mission):
                self.seq = max(len(self.mission) - 1, 0)
                if not self.landed:
                    self._hold_here()
                return
            it = self.mission[i]
            self.seq = i
            self.events.append(("current", i))
            if it.command == DO_CHANGE_SPEED:
                if it.param2 > 0:
                    self.set_speed(it.param2)
                i += 1
                continue
            break
        alt = it.alt if not math.isnan(it.alt) else self._alt
        nxt = lambda: self._item_done(i)
        if it.command == NAV_TAKEOFF:
            alt = it.alt if not math.isnan(it.alt) else self.p["TKOFF_ALT"]
            self._alt = alt
            if self.landed or m.z < alt - 0.5:
                self._climb(alt, then=nxt)
            else:
                nxt()
        elif it.command == NAV_WAYPOINT:
            if self.landed:  # ArduPilot takes off for a mission that starts with a waypoint
                self._climb(alt if alt > 1 else self.p["TKOFF_ALT"], then=lambda: self._start_item(i))
                return
            pts, radii, seqs, alts = [], [], [], []
            j = i
            while j < len(self.mission) and self.mission[j].command in (NAV_WAYPOINT, DO_CHANGE_SPEED):
                w = self.mission[j]
                if w.command == NAV_WAYPOINT:
                    pts.append((w.x if w.has_position else m.x, w.y if w.has_position else m.y))
                    radii.append(w.param2)
                    seqs.append(j)
                    alts.append(w.alt)
                j += 1
            if len(pts) == 1:
                seqs = [None] + seqs
                alts = [math.nan] + alts
            self._wp_seqs = seqs
            self._wp_alts = alts
            self.follower.start(pts, m.x, m.y, radii)
            self._alt = alt
            self._target_alt(self.follower.k + 1)
            self._mark_joined()
            self.phase = FOLLOW
            self._next_guid = -math.inf
            self._after_follow = lambda: self._start_item(j)
        elif it.command == NAV_LOITER_TIME:
            dur = it.param1 if not math.isnan(it.param1) else 0.0
            x, y = (it.x, it.y) if it.has_position else (m.x, m.y)

            def wait():
                self._loiter_until = self.t + dur
            self._goto(x, y, alt, then=wait)
        elif it.command == NAV_LAND:
            x, y = (it.x, it.y) if it.has_position else (m.x, m.y)
            self._goto(x, y, self._alt if self._alt > 0.5 else m.z, then=self._enter_descend)
        elif it.command == NAV_RETURN_TO_LAUNCH:
            self._goto(self.home[0], self.home[1], max(m.z, self.p["RTL_ALT"] / 100.0),
                       then=self._enter_descend)
        else:
            self._item_done(i)

    def _target_alt(self, point: int) -> None:
        """Fly at the altitude of the waypoint flown to (NaN: keep)."""
        if point < len(self._wp_alts) and not math.isnan(self._wp_alts[point]):
            self._alt = self._wp_alts[point]

    def _mark_joined(self) -> None:
        """The target is the end of the joined leg; earlier waypoints are not flown back to."""
        nxt = self._wp_seqs[self.follower.k + 1]
        if nxt is not None and nxt != self.seq:
            self.seq = nxt
            self.events.append(("current", nxt))

    def _item_done(self, i: int) -> None:
        self.events.append(("reached", i))
        if self.mode == AUTO:
            self._start_item(i + 1)

    # -- the step ---------------------------------------------------------------------
    def step(self, m) -> tuple:
        if self.t is None:
            self.home = (m.x, m.y, m.z)   # home at the first fix, again when armed (ArduPilot)
        dt = 0.004 if self.t is None else max(m.t - self.t, 1e-6)
        self.t = m.t
        self._m = m
        if self.p.version != self._pver:      # zones follow a live AVD_MARGIN / AVD_GAP
            self._pver = self.p.version
            if self._margin != (self.p["AVD_MARGIN"], self.p["AVD_GAP"]):
                self.set_fence(self.obstacles)
        if not self.armed:
            self.landed = True
            self.pwm = self.ctrl.step(dt, 0.0, 0.0, 0.0, 0.0, m.psi, m, armed=False)
            return self.pwm
        p = self.p
        theta_d = phi_d = 0.0
        vz_d = 0.0
        if self.phase == FOLLOW:
            if m.t >= self._next_guid:
                self._next_guid = m.t + 1.0 / p["GD_RATE_HZ"] - 1e-9
                self._psi_d = self.follower.update(m, m.t)
                self._drain_follower()
            if self.phase == FOLLOW:
                ax, ay = self.ctrl.cruise_accel(dt, min(self.speed, self.follower.speed_limit(m.x, m.y, math.hypot(m.vx, m.vy))),
                                                self._psi_d, m.vx, m.vy, m.psi)
                theta_d, phi_d = self.ctrl.attitude_targets(ax, ay)
                # a new leg altitude is approached at the climb rate: a step would ask the
                # height PID for more thrust than the rotors have, leaving none for tilt
                rate = p["TKOFF_SPEED"]
                dz = self._alt - self._z_d
                step = rate * dt
                if abs(dz) > step:
                    self._z_d += step if dz > 0 else -step
                    vz_d = rate if dz > 0 else -rate
                else:
                    self._z_d = self._alt
        if self.phase == IDLE:
            # armed on the ground: rotors at idle
            self.ctrl.reset()
            self.pwm = (0.05, 0.05, 0.05, 0.05)
            return self.pwm
        if self.phase == CLIMB:
            rate = p["TKOFF_SPEED"]
            self._z_d = min(self._climb_to, self._z_d + rate * dt)
            vz_d = rate if self._z_d < self._climb_to else 0.0
            if m.z > 0.3:
                self.landed = False
            if m.z >= self._climb_to - 0.5:
                self._enter_hold(self._hold[0], self._hold[1], self._climb_to)
                self._after_climb()
        if self.phase in (HOLD, CLIMB, DESCEND):
            theta_d, phi_d = self._position_hold(m)
            if self.phase == HOLD:
                self._z_d = self._hold[2]
                if self._loiter_until is not None and m.t >= self._loiter_until:
                    self._loiter_until = None
                    self._item_done(self.seq)
        if self.phase == DESCEND:
            vh = math.hypot(m.vx, m.vy)
            if vh < 1.0 and math.hypot(m.x - self._hold[0], m.y - self._hold[1]) < 1.5 or self._z_d < m.z - 0.5:
                self._z_d = max(-0.5, self._z_d - p["LAND_SPEED"] * dt)
                vz_d = -p["LAND_SPEED"]
            if m.z < 0.15 and abs(m.vz) < 0.3:
                if self._landed_since is None:
                    self._landed_since = m.t
                elif m.t - self._landed_since > 0.5:
                    self.landed = True
                    self.armed = False
                    self.phase = IDLE
                    self._text(SEV_INFO, "Landed")
                    self._item_done(self.seq) if self.mode == AUTO else None
                    self.pwm = (0.0, 0.0, 0.0, 0.0)
                    return self.pwm
        self.pwm = self.ctrl.step(dt, self._z_d, vz_d, theta_d, phi_d, self._psi_d, m)
        return self.pwm

    def _position_hold(self, m):
        """sqrt-controller towards the hold point, then the velocity loop."""
        p = self.p
        hx, hy = self._hold[0], self._hold[1]
        dx, dy = hx - m.x, hy - m.y
        d = math.hypot(dx, dy)
        if d > 1e-6:
            v = min(p["POS_KP"] * d, math.sqrt(2.0 * p["WPNAV_ACCEL"] * d), self.speed)
            vx_d, vy_d = v * dx / d, v * dy / d
        else:
            vx_d = vy_d = 0.0
        ax, ay = self.ctrl.hold_accel(vx_d, vy_d, m.vx, m.vy, m.psi)
        return self.ctrl.attitude_targets(ax, ay)

    def _drain_follower(self) -> None:
        f = self.follower
        for kind, data in f.events:
            if kind == "reached":
                seqs = self._wp_seqs
                self._target_alt(data + 1)
                if data < len(seqs) and seqs[data] is not None:
                    self.events.append(("reached", seqs[data]))
                    nxt = seqs[data + 1] if data + 1 < len(seqs) else None
                    if nxt is not None:
                        self.seq = nxt
                        self.events.append(("current", nxt))
            elif kind == "avoid" or kind == "avoid_clear":
                self._text(SEV_NOTICE, data)
            elif kind == "warn":
                self._text(SEV_WARNING, data)
            elif kind == "no_path":
                self._text(SEV_CRITICAL, data)
                self.no_path = True
                self.mode = LOITER
                self._hold_here()
        f.events.clear()
        if self.phase == FOLLOW and f.mode == DONE:
            self._after_follow()

    # -- telemetry helpers --------------------------------------------------------------
    @property
    def avoiding(self) -> bool:
        return self.phase == FOLLOW and self.follower.mode == "avoid"
