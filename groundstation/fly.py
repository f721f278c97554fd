"""`uqh-gcs fly`: the main job (docs/contract.md §2, §7).

Without --connect: start uqh-sitl and uqh-autopilot on loopback (free ports), upload
fence and mission, verify them by download, arm, follow the flight to its end, stop
the processes (also on Ctrl-C and on failure), write the report folder with
flight.tlog; trajectory and times come from the simulator's truth log.

With --connect: the same job on a vehicle that is already running. It is refused
(one line, exit 2, nothing changed on the vehicle) when the vehicle is armed, has no
position, or its home is not the scenario's (unless --rebase). Once it has armed the
vehicle it never leaves it unattended: on a time-out, no path, a lost link, an error or
Ctrl-C it commands RTL (LAND when there is no path or RTL is refused) and says so.
Trajectory and times come from telemetry, in the vehicle's sim time from arming.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from autopilot.common.cli import Outcome, gcs_ports, sim_port
from autopilot.common.frames import attitude_ned_to_enu
from autopilot.mavlink.dialect import mav
from autopilot.mavlink.items import FENCE, MISSION
from autopilot.mavlink.modes import MODE_NAMES, MODE_NUMBERS
from uqh_sitl.api import Impact, RunResult, TruthRow, World, parse_crash_line, path_xtrack, read_truth_log, \
    simulator_command, write_report

from .client import Gcs, GcsError, avoid_state, same_items
from .statustext import StatusTextJoiner
from .formats import Plan, check_home

PIN_LOCKSTEP = True   # at --speed max, both children on one core (see uqh-autopilot --cpu)
TRUTH_HZ = 250        # the truth log at every exchange step: take-off and landing to the step, as `uqh-sitl run`
ROWS_HZ = 50          # trajectory.csv rows, as `uqh-sitl run`
LINK_LOST_S = 5.0     # nothing from the vehicle for this long (wall): the link is lost
CLOCK_STALL_S = 10.0  # the vehicle's sim time has not moved for this long (wall): its simulator stopped
TELEMETRY_HZ = 50     # LOCAL_POSITION_NED and ATTITUDE during a --connect flight
BODY_RADIUS_M = 0.2   # the simulator's body disk (docs/contract.md §3): touching an obstacle
# a uqh vehicle's GD_LAW values (docs/contract.md), as a ground station carries a vehicle's
# parameter metadata: the autopilot's table is not the ground station's to import
# (tests/test_architecture.py checks that the two agree)
GD_LAW_NAMES = {0: "paper", 1: "proportional", 2: "l1"}


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class Processes:
    """The simulator and autopilot children; always stopped on exit."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.procs: list[subprocess.Popen] = []
        self.sim_lines: list[str] = []
        self._readers: list[threading.Thread] = []

    def start(self, args, name, capture=False):
        # stderr to a file, not a pipe nobody reads: a child blocked on a full pipe
        # would not even stop on SIGTERM
        err = open(self.folder / f"{name}.err", "w")
        p = subprocess.Popen(args, stdin=subprocess.DEVNULL,
                             stdout=subprocess.PIPE if capture else subprocess.DEVNULL,
                             stderr=err, text=True, start_new_session=True)
        err.close()
        p.name = name
        self.procs.append(p)
        if capture:
            th = threading.Thread(target=self._read, args=(p,), daemon=True)
            th.start()
            self._readers.append(th)
        return p

    def _read(self, p):
        for line in p.stdout:
            self.sim_lines.append(line.strip())

    def check(self):
        for p in self.procs:
            if p.poll() is not None:
                for th in self._readers:       # its last lines first (a crash ends the simulator)
                    th.join(timeout=2.0)
                err = (self.folder / f"{p.name}.err").read_text(errors="replace").strip().splitlines()
                raise GcsError(f"{p.name} exited ({p.returncode}): {err[-1] if err else 'no message'}")

    def stop(self):
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)


class NoProcesses(Processes):
    """--connect: the vehicle is somebody else's."""

    def __init__(self):
        super().__init__(".")

    def check(self):
        pass


class Progress:
    """Along-path distance / total, ETA and mode on stderr (a bar on a terminal,
    a line every 25 % otherwise). A closed stderr never stops the flight."""

    def __init__(self, path, speed):
        self.path = path
        self.total = sum(math.dist(a, b) for a, b in zip(path[:-1], path[1:]))
        self.speed = speed
        self.tty = sys.stderr.isatty()
        self.last_q = -1

    def along(self, x, y):
        best, acc, s_best = math.inf, 0.0, 0.0
        for (x0, y0), (x1, y1) in zip(self.path[:-1], self.path[1:]):
            L = math.hypot(x1 - x0, y1 - y0) or 1.0
            t = min(max(((x - x0) * (x1 - x0) + (y - y0) * (y1 - y0)) / (L * L), 0.0), 1.0)
            d = math.hypot(x0 + t * (x1 - x0) - x, y0 + t * (y1 - y0) - y)
            if d < best:
                best, s_best = d, acc + t * L
            acc += L
        return s_best

    def show(self, x, y, mode, t_sim):
        s = self.along(x, y)
        frac = s / self.total if self.total else 1.0
        eta = max(self.total - s, 0.0) / max(self.speed, 0.1)
        try:
            if self.tty:
                n = int(frac * 30)
                sys.stderr.write(f"\r[{'#' * n}{'-' * (30 - n)}] {s:6.1f}/{self.total:.1f} m  "
                                 f"ETA {eta:5.1f} s  t={t_sim:6.1f} s  {mode:10s}")
                sys.stderr.flush()
            else:
                q = int(frac * 4)
                if q > self.last_q:
                    self.last_q = q
                    print(f"progress {100 * frac:3.0f} %  {s:.0f}/{self.total:.0f} m  t={t_sim:.1f} s  {mode}",
                          file=sys.stderr)
        except (BrokenPipeError, OSError, ValueError):
            self.tty = False
            self.last_q = 99

    def done(self):
        if self.tty:
            try:
                sys.stderr.write("\n")
            except (OSError, ValueError):
                pass


def say(text: str) -> None:
    try:
        print(f"uqh-gcs: {text}", file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


class Flight:
    """What the ground station saw of one flight: telemetry in the vehicle's sim time,
    from `t0` (the sim time at arming) on."""

    def __init__(self, gcs: Gcs, plan: Plan):
        self.gcs = gcs
        self.t0 = 0.0
        self.sim_t = None
        self.track = []          # (t, x, y, z, vx, vy, vz) ENU from LOCAL_POSITION_NED
        self.attitude = []       # (t, phi, theta, psi)
        self.modes = []          # (t, custom_mode, armed)
        self.est = []            # (t, xt_est)
        self.avoid = []          # (t, 0 leg | 1 detour | 2 no path)
        self.texts = []          # (t, text), chunked STATUSTEXT joined
        self._joiner = StatusTextJoiner()
        self.land_reached_t = None
        self.crash_text_t = None  # when the vehicle said "Crash: Disarming" (its crash check)
        self.crash = None         # the crash (uqh_sitl.api.Impact): the simulator's, else from telemetry
        self.land_seq = len(plan.mission) - 1
        self.last_wp = len(plan.mission) - 2      # [home, take-off, speed, waypoints..., land]
        self.params = {}         # what the report needs: GD_TS, AVD_MARGIN, GD_LAW
        self.speed_before = None  # WPNAV_SPEED before the flight set it
        self.armed_by_us = False  # our arm command was accepted ...
        self.armed_seen = False   # ... a heartbeat has shown it armed ...
        self.landed = False       # ... and one has shown it disarmed again
        gcs.listeners.append(self._listen)

    def may_be_flying(self) -> bool:
        """Armed by us and not seen disarmed since (the heartbeat lags up to 1 s)."""
        return self.armed_by_us and not self.landed

    def t(self) -> float:
        return (self.sim_t or 0.0) - self.t0

    def _listen(self, m):
        t = m.get_type()
        if hasattr(m, "time_boot_ms"):
            self.sim_t = m.time_boot_ms / 1000.0
        now = self.t()
        if t == "LOCAL_POSITION_NED":
            self.track.append((now, m.y, m.x, -m.z, m.vy, m.vx, -m.vz))
        elif t == "ATTITUDE":
            self.attitude.append((now, *attitude_ned_to_enu(m.roll, m.pitch, m.yaw)))
        elif t == "HEARTBEAT" and m.autopilot != mav.MAV_AUTOPILOT_INVALID:
            armed = bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            self.modes.append((now, m.custom_mode, armed))
            if self.armed_by_us:
                self.armed_seen |= armed
                self.landed |= self.armed_seen and not armed
        elif t == "NAMED_VALUE_FLOAT" and m.name.rstrip("\0") == "xt_est":
            self.est.append((now, m.value))
        elif t == "NAMED_VALUE_INT" and m.name.rstrip("\0") == "avoid":
            self.avoid.append((now, m.value))
        elif t == "STATUSTEXT":
            text = self._joiner.feed(m)
            if text is not None:
                self.texts.append((now, text))
                if text.startswith("Crash: Disarming") and self.crash_text_t is None:
                    self.crash_text_t = now
        elif t == "MISSION_ITEM_REACHED" and m.seq == self.land_seq and self.land_reached_t is None:
            self.land_reached_t = now


    def crash_from_telemetry(self) -> Impact | None:
        """A crash the vehicle reported, where telemetry last saw it (a --connect flight
        has no simulator to say where the ground was hit)."""
        if not self.track:
            return None
        t, x, y, _, vx, vy, vz = self.track[-1]
        phi, theta = self.attitude[-1][1:3] if self.attitude else (0.0, 0.0)
        tilt = math.degrees(math.acos(min(1.0, math.cos(phi) * math.cos(theta))))
        return Impact(t, x, y, vz, math.hypot(vx, vy), tilt)


def _sim_crash(lines):
    """The crash the simulator printed (uqh_sitl.api.crash_line), or None."""
    for ln in lines:
        if ln.startswith("uqh-sitl: crash at"):
            return parse_crash_line(ln)
    return None


def fly(plan: Plan, out: Path, speed: str = "max", seed: int = 0, connect: str | None = None,
        connect_timeout: float = 20.0, scenario_path: str | None = None, rebase: bool = False,
        instance: int | None = None, lockstep_core: int | None = None, watch: str | None = None,
        world: tuple = (None, "")) -> dict:
    """instance N: the children as vehicle N (--instance N: SITL -I N's ports, system N + 1),
    this ground station on 14550 + 10 N, 14540 + 10 N left for another (MAVProxy, QGC)
    to watch, and only system N + 1 heard there; without it, free ports. watch (with
    instance): the vehicle's second link goes there instead of 14540 + 10 N (a fleet's
    one watch port, groundstation/fleet.py). lockstep_core:
    the core of the simulator and autopilot pair at --speed max (default the last one;
    `fly --count` spreads its vehicles' pairs over the cores, groundstation/fleet.py).
    world (HOST:PORT, group): the simulator flies in the shared world of that hub
    (`uqh-sitl --world`, a fleet's one world; None: a world of its own)."""
    tmp = tempfile.mkdtemp(prefix="uqh-fly-")
    tlog = Path(tmp) / "flight.tlog"
    procs = Processes(tmp) if connect is None else NoProcesses()
    gcs = None
    wall0 = time.perf_counter()
    try:
        try:
            cpu = []
            if connect is None:
                if instance is None:
                    p_sim, p_gcs = free_udp_port(), free_udp_port()
                    links = ["--sim", f"udpin:127.0.0.1:{p_sim}", "--gcs", f"udpout:127.0.0.1:{p_gcs}"]
                else:
                    p_sim, p_gcs = sim_port(instance), gcs_ports(instance)[0]
                    links = ["--instance", str(instance)]      # its default links: both GCS ports
                    if watch is not None:                       # a fleet's: this one's, and the watch port
                        links += ["--gcs", f"udpout:127.0.0.1:{p_gcs}", "--gcs", watch]
                gcs = Gcs(f"udpin:127.0.0.1:{p_gcs}", tlog=tlog,
                          vehicle_sysid=None if instance is None else instance + 1)
                cores = sorted(os.sched_getaffinity(0))
                if PIN_LOCKSTEP and speed == "max" and len(cores) > 1:
                    core = lockstep_core if lockstep_core in cores else cores[-1]
                    cpu = ["--cpu", str(core)]   # lockstep pair on one core, the GCS elsewhere
                py = sys.executable
                procs.start([py, "-m", "autopilot", *links, "--storage", tmp] + cpu, "uqh-autopilot")
                shared = ["--world", world[0], "--world-group", world[1]] if world[0] else []
                if shared and instance is not None:
                    shared += ["--instance", str(instance)]      # the vehicle's system id in the world
                procs.start(simulator_command(f"udpout:127.0.0.1:{p_sim}", scenario_path, speed, seed,
                                              truth_log=Path(tmp) / "truth.csv", log_hz=TRUTH_HZ,
                                              extra=cpu + shared),
                            "uqh-sitl", capture=True)
                _connect(gcs, procs, connect_timeout)
            else:
                gcs = Gcs(connect, tlog=tlog)
                gcs.connect(timeout=connect_timeout)
                plan = _preflight(gcs, plan, connect, rebase)
            flight = Flight(gcs, plan)
            _prepare(gcs, plan, flight, procs, connected=connect is not None)
            mine = os.sched_getaffinity(0)
            if cpu and len(mine) > 1:   # keep this process off the lockstep core during the flight
                os.sched_setaffinity(0, mine - {int(cpu[1])})
            try:
                outcome, why = _supervise(gcs, plan, flight, procs, connected=connect is not None)
            finally:
                os.sched_setaffinity(0, mine)
            if connect is not None:
                _restore(gcs, flight)
        finally:
            procs.stop()
            if gcs is not None:
                gcs.close()
        if why:
            say(why)
        res = _result(plan, flight, outcome, Path(tmp) / "truth.csv" if connect is None else None,
                      time.perf_counter() - wall0, procs.sim_lines)
        out.mkdir(parents=True, exist_ok=True)
        if not res.rows:
            say("no trajectory to draw (the flight ended before any position arrived)")
        summary = write_report(res, out, plots=bool(res.rows))
        # what the pictures used, for `uqh-gcs plot` (docs/contract.md §7)
        summary.update({"gd_ts_s": res.ts_s, "avd_margin_m": res.margin_m})
        tmp_s = out / ".summary.json.tmp"
        tmp_s.write_text(json.dumps(summary, indent=2) + "\n")
        os.replace(tmp_s, out / "summary.json")
        if tlog.exists():
            shutil.move(str(tlog), str(out / "flight.tlog"))
        return summary
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _connect(gcs: Gcs, procs, timeout: float) -> None:
    end = time.monotonic() + timeout
    while True:
        try:
            gcs.connect(timeout=0.5)
            return
        except GcsError:
            procs.check()
            if time.monotonic() > end:
                raise GcsError(f"no vehicle heartbeat within {timeout:g} s") from None


def _wait_position(gcs: Gcs, procs, timeout: float = 20.0) -> None:
    """Sensor data and the origin (GLOBAL_POSITION_INT needs both); the streams emit
    once while a simulator holds t = 0, so ask for it too."""
    end = time.monotonic() + timeout
    while "GLOBAL_POSITION_INT" not in gcs.latest:
        procs.check()
        if time.monotonic() > end:
            raise GcsError(f"the vehicle reports no position within {timeout:g} s (no simulator or GPS?)")
        gcs.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, timeout=0.3, retries=1)
        gcs.pump(0.1)


def _preflight(gcs: Gcs, plan: Plan, url: str, rebase: bool) -> Plan:
    """A running vehicle: fit for this flight, or GcsError before anything changes."""
    gcs.pump(0.3)
    if gcs.armed():
        raise GcsError(f"the vehicle at {url} is armed (mode {gcs.mode_name()}): fly --connect starts "
                       f"from a vehicle disarmed on the ground")
    ext = gcs.latest.get("EXTENDED_SYS_STATE")
    if ext is not None and ext.landed_state not in (mav.MAV_LANDED_STATE_ON_GROUND, mav.MAV_LANDED_STATE_UNDEFINED):
        raise GcsError(f"the vehicle at {url} is not on the ground (landed state {ext.landed_state})")
    _wait_position(gcs, NoProcesses(), timeout=10.0)
    origin = gcs.origin()
    if origin is None:
        raise GcsError(f"the vehicle at {url} has no home yet: cannot place the scenario")
    return check_home(plan, origin, rebase, plan.scenario.source or plan.scenario.name)


def _set_speed(gcs: Gcs, mps: float) -> float:
    """WPNAV_SPEED to the scenario speed, in the unit the vehicle uses: ArduCopter's
    cm/s (issue 10), or m/s in a uqh whose range is 0.5-20; a value above 20 can only
    be cm/s."""
    current, _ = gcs.param_get("WPNAV_SPEED")
    value = mps * 100.0 if current > 20.0 else mps
    kept = gcs.param_set("WPNAV_SPEED", value)
    if abs(kept - value) > 1e-3 * max(1.0, value):
        raise GcsError(f"the vehicle refused WPNAV_SPEED {value:g} (the scenario's {mps:g} m/s); it kept {kept:g}")
    return current


def _prepare(gcs: Gcs, plan: Plan, flight: Flight, procs, connected: bool) -> None:
    """Fence and mission (obstacles first), verified by download; speed; the figures
    the report needs; AUTO and armed."""
    for name, items, mt in (("fence", plan.fence, FENCE), ("mission", plan.mission, MISSION)):
        gcs.upload(items, mt)
        if not same_items(items, gcs.download(mt)):
            raise GcsError(f"the vehicle's {name} differs from the one uploaded")
    flight.speed_before = _set_speed(gcs, plan.scenario.speed)
    for name in ("GD_TS", "AVD_MARGIN", "GD_LAW"):
        try:
            flight.params[name] = gcs.param_get(name, give_up_s=2.0)[0]
        except GcsError:
            pass                                  # not a uqh vehicle: the report says defaults
    _wait_position(gcs, procs)
    if connected:
        for msg_id in (mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mav.MAVLINK_MSG_ID_ATTITUDE):
            gcs.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / TELEMETRY_HZ)
    gcs.set_mode("AUTO")
    try:
        gcs.check(mav.MAV_CMD_COMPONENT_ARM_DISARM, "arming", 1)
    except GcsError:
        # a lost ACK may hide an armed vehicle taking off: look before giving up on it
        gcs.pump(1.5)
        if not gcs.armed():
            raise
    flight.armed_by_us = True
    gcs.pump(0.0)
    flight.t0 = (flight.sim_t or 0.0) if connected else 0.0
    flight.track.clear()
    flight.attitude.clear()
    # AUTO and armed, both acknowledged: the last HEARTBEAT may predate them (the report's
    # mode column said STABILIZE for the first second of the take-off)
    flight.modes = [(0.0, MODE_NUMBERS["AUTO"], True)]
    flight.est.clear()
    flight.avoid.clear()
    flight.texts.clear()
    gcs.reached.clear()


def _restore(gcs: Gcs, flight: "Flight") -> None:
    """A connected vehicle gets back its stream rates and WPNAV_SPEED (best effort)."""
    for msg_id in (mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mav.MAVLINK_MSG_ID_ATTITUDE):
        try:
            gcs.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 0, timeout=0.5, retries=2)
        except GcsError:
            pass
    if flight.speed_before is not None:
        try:
            gcs.param_set("WPNAV_SPEED", flight.speed_before)
        except GcsError:
            say(f"could not set WPNAV_SPEED back to {flight.speed_before:g}")


def _make_safe(gcs: Gcs, why: str, action: str = "RTL") -> str:
    """The vehicle we armed must not be left flying: RTL (or LAND), and say so."""
    for mode in ([action, "LAND"] if action == "RTL" else [action]):
        try:
            gcs.set_mode(mode)
            return f"{why}: commanded {mode}" + (": the vehicle returns to launch and lands" if mode == "RTL"
                                                  else ": the vehicle lands where it is")
        except GcsError as e:
            last = str(e)
    return f"{why}: could not command {action} ({last}); the vehicle's own failsafes apply"


def _supervise(gcs: Gcs, plan: Plan, flight: Flight, procs, connected: bool) -> tuple[Outcome, str]:
    """Follow the flight to its end -> (outcome, what to tell the user). On a connected
    vehicle every way out but a landing leaves it in RTL or LAND."""
    try:
        outcome, why = _follow(gcs, plan, flight, procs, connected)
    except BaseException as e:            # Ctrl-C, a lost child, a socket error: never unattended
        if connected and flight.may_be_flying():
            what = "interrupted" if isinstance(e, KeyboardInterrupt) else f"{e}"
            say(_make_safe(gcs, what))
        raise
    if connected and flight.may_be_flying() and outcome is not Outcome.GOAL_REACHED:
        why = _make_safe(gcs, why, "LAND" if outcome in (Outcome.NO_PATH, Outcome.COLLISION, Outcome.CRASH)
                         else "RTL")
    return outcome, why


def _follow(gcs: Gcs, plan: Plan, flight: Flight, procs, connected: bool) -> tuple[Outcome, str]:
    scn = plan.scenario
    prog = Progress(scn.path, scn.speed)
    obstacles = None
    if connected and scn.obstacles:
        obstacles = World(scn.obstacles, motion=scn.motion)
    last_t, last_t_wall = None, time.monotonic()
    try:
        while True:
            gcs.pump(0.1)
            try:
                procs.check()
            except GcsError:
                if _sim_crash(procs.sim_lines) is None:   # the simulator ends itself on a crash
                    raise
            now = time.monotonic()
            crash = _sim_crash(procs.sim_lines)
            if crash is not None:
                flight.crash = crash
                into = f" into system {crash.with_system}" if crash.with_system else ""
                return Outcome.CRASH, f"the vehicle crashed{into} at t={crash.t_s:.2f} s, ({crash.x_m:.1f}, " \
                    f"{crash.y_m:.1f}), {math.hypot(crash.vz_mps, crash.vh_mps):.1f} m/s"
            if any("collision" in ln for ln in procs.sim_lines):
                return Outcome.COLLISION, ""
            if connected and flight.crash_text_t is not None:
                flight.crash = flight.crash_from_telemetry()
                return Outcome.CRASH, "the vehicle reported a crash (Crash: Disarming)"
            if flight.avoid and avoid_state(flight.avoid[-1][1])[0] == 2:   # no path (it holds)
                return Outcome.NO_PATH, "the vehicle found no path around the obstacles"
            if flight.track:
                _, x, y = flight.track[-1][:3]
                prog.show(x, y, gcs.mode_name(), flight.t())
                t_sim = flight.sim_t or 0.0            # where a moving obstacle is (the simulator's time)
                if obstacles is not None and float(obstacles.clearance([x], [y], [t_sim]).min()) < BODY_RADIUS_M:
                    return Outcome.COLLISION, f"the vehicle touched an obstacle at ({x:.1f}, {y:.1f})"
            if flight.landed:
                if flight.land_seq in gcs.reached and flight.last_wp in gcs.reached:
                    return Outcome.GOAL_REACHED, ""
                return Outcome.TIMEOUT, "the vehicle landed before the last waypoint"
            if flight.t() > scn.duration:
                return Outcome.TIMEOUT, f"the flight took longer than the scenario's duration ({scn.duration:g} s)"
            if gcs.last_rx is not None and now - gcs.last_rx > LINK_LOST_S:
                return Outcome.TIMEOUT, f"lost the vehicle's link ({LINK_LOST_S:g} s without a message)"
            if flight.sim_t != last_t:
                last_t, last_t_wall = flight.sim_t, now
            elif connected and now - last_t_wall > CLOCK_STALL_S:
                return Outcome.TIMEOUT, f"the vehicle's clock stopped at t={flight.t():.1f} s (is its simulator running?)"
    finally:
        prog.done()


def _truth_rows(truth: Path, cut: bool = True) -> list[TruthRow]:
    """The truth log (every exchange step) -> rows, cut at the landing: the first
    step after take-off on the ground (z < 0.1 m) with every motor command 0: the
    autopilot disarmed (in the air all four can be 0 for a moment: they saturate).
    cut False: to the end (a crash: the simulator's last row is the impact)."""
    rows, airborne = [], False
    for v in read_truth_log(truth):
        rows.append(v)
        airborne |= v.z_m > 0.1
        if cut and airborne and v.z_m < 0.1 and v.motors_off:
            break
    return rows


def _result(plan: Plan, flight: Flight, outcome: Outcome, truth: Path | None, wall: float, sim_lines) -> RunResult:
    scn = plan.scenario
    ts = flight.params.get("GD_TS")
    margin = flight.params.get("AVD_MARGIN")
    law = flight.params.get("GD_LAW")
    res = RunResult(scn, [], [], [], law=GD_LAW_NAMES.get(int(law), "?") if law is not None else "paper")
    if ts is not None:
        res.ts_s = float(ts)
    if margin is not None:
        res.margin_m = float(margin)
    res.outcome = outcome
    res.wall_time_s = wall
    res.reached_goal = flight.last_wp in flight.gcs.reached
    res.collided = outcome is Outcome.COLLISION
    res.crash = flight.crash if outcome is Outcome.CRASH else None
    res.events = [(round(t, 3), text) for t, text in flight.texts]
    modes, est, avoid = flight.modes, flight.est, flight.avoid
    if truth is not None and truth.exists():
        full = _truth_rows(truth, cut=outcome is not Outcome.CRASH)
        res.collided |= any(v.collided for v in full)
    else:   # a connected vehicle: the trajectory from telemetry (attitudes from ATTITUDE, motors unknown)
        att = flight.attitude
        full, ai = [], 0
        for t, x, y, z, vx, vy, vz in flight.track:
            while ai + 1 < len(att) and att[ai + 1][0] <= t:
                ai += 1
            phi, theta, psi = att[ai][1:] if att and att[ai][0] <= t else (0.0, 0.0, 0.0)
            full.append(TruthRow(t, x, y, z, vx, vy, vz, phi, theta, psi, motors=(0.0, 0.0, 0.0, 0.0)))
        if flight.land_reached_t is not None:
            full = [v for v in full if v.t_s <= flight.land_reached_t]
    for v in full:                         # every step: take-off, motion, goal, length as `uqh-sitl run`
        t = v.t_s
        res.xs.append(v.x_m)
        res.ys.append(v.y_m)
        if res.takeoff_t is None and v.z_m > 0.1:
            res.takeoff_t = t
        if res.move_t is None and v.vx_mps ** 2 + v.vy_mps ** 2 > 0.25:
            res.move_t = t
        if res.goal_t is None and math.hypot(v.x_m - scn.goal[0], v.y_m - scn.goal[1]) < 5.0:
            res.goal_t = t
    if truth is not None:
        rows = [v for v in full if abs(v.t_s * ROWS_HZ - round(v.t_s * ROWS_HZ)) < 1e-6]
        if res.crash is not None and res.crash.with_system and full and rows and full[-1] is not rows[-1]:
            rows.append(full[-1])          # the contact between vehicles: where both ended
    else:
        rows = full
    res.sim_time_s = full[-1].t_s if full else 0.0
    if outcome is Outcome.GOAL_REACHED and full:
        res.landed_t = flight.land_reached_t if truth is None and flight.land_reached_t is not None else full[-1].t_s
    mi = ei = ai = 0
    mode_name = "STABILIZE"
    detour = False
    xt = path_xtrack(scn.path, [r.x_m for r in rows], [r.y_m for r in rows]) if rows else []
    for i, v in enumerate(rows):
        t = v.t_s
        while mi < len(modes) and modes[mi][0] <= t:
            mode_name = MODE_NAMES.get(modes[mi][1], str(modes[mi][1]))
            mi += 1
        while ei + 1 < len(est) and est[ei + 1][0] <= t:
            ei += 1
        while ai < len(avoid) and avoid[ai][0] <= t:
            detour = avoid_state(avoid[ai][1])[0] == 1      # also while the safety layer acts (+4)
            ai += 1
        e_est = est[ei][1] if est and est[ei][0] <= t else float(xt[i])
        res.rows.append((t, v.x_m, v.y_m, v.z_m, v.vx_mps, v.vy_mps, v.vz_mps, v.roll_rad, v.pitch_rad, v.yaw_rad,
                         float(xt[i]), e_est, mode_name + (":avoid" if detour else ""), *v.motors))
    for t, x in est:
        res.pred.append((t, x, float("nan"), 0))
    for v, e in zip(rows, xt):
        res.truth_eps.append((v.t_s, float(e), 0))
    return res
