"""`uqh-gcs fly --count N`: N vehicles fly at once (issue 17, docs/contract.md §2), the
same scenario or one scenario each (`fly A.yaml B.yaml`: vehicle i flies the i-th).

Vehicle i (from 1) is instance K + i - 1 (K: `--instance`, default 0): its own
`uqh-sitl` and `uqh-autopilot` on that instance's ports (sim 4560 + 10 N, this ground
station on 14550 + 10 N), system N + 1, its report in OUT/vehicle-i. Every vehicle's
second link goes to one watch port (`--watch URL`, default udpout:127.0.0.1:14540 + 10 K,
the port a watcher of vehicle 1 already uses), so one MAVProxy or QGC there sees every
vehicle and tells them by system id. Each vehicle is flown by a `uqh-gcs fly --instance N`
process of its own: the one-vehicle job, unchanged, with its clean-up on every way out.
Processes rather than threads because a ground station's share of a flight is Python work
(parsing the telemetry, the report and its pictures: a quarter of one flight's CPU time),
which threads would queue behind one interpreter lock, and because one vehicle's failure
then cannot take the others down. This process only starts them, forwards their progress
lines, stops them on Ctrl-C, SIGTERM and SIGHUP (the same signal, so each removes its own
children and temporary folder), and sums up: a line per vehicle, the closest pair,
OUT/fleet.json, OUT/fleet.png (groundstation/fleetworld.py: the trajectories compared at
equal sim time, a cross-check of the world's), and the exit code of the worst vehicle (2 a
vehicle that could not be flown > 3 a flight that did not reach its goal, a crash or a
collision with another vehicle among them > 0).

The vehicles fly in one world: before them this process starts a world hub
(`uqh-sitl world`, uqh_sitl.api.world_command) on a free loopback port, and every
vehicle's simulator joins it (`fly --world-link`), so the simulators check each vehicle
against the others at every exchange step, at equal sim time (docs/contract.md §2 "One
world"); vehicles flying one scenario file are one group there (copies, not checked
against each other). A vehicle that crashed into another says so in its report
(crash.with_system); the fleet names the other vehicle.

At --speed max each vehicle's lockstep pair gets a core of its own in turn (the last
core first, as one vehicle), and its ground station the others.
"""
from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from autopilot.common.cli import EXIT_BAD_INPUT, EXIT_NOT_REACHED, EXIT_OK, INSTANCE_MAX, gcs_ports, sim_port

from .fleetworld import describe, draw, home_offset, read_track, separations

COUNT_MAX = 32            # vehicles at once: 3 Python processes and ~0.4 GB each (13 GB at 32)
STOP_WAIT_S = 30.0        # a vehicle's own clean-up after a signal (its children: 5 s each, then killed)
SEVERITY = {EXIT_OK: 0, EXIT_NOT_REACHED: 1, EXIT_BAD_INPUT: 2}   # the worst vehicle's code is the fleet's


def check_count(count: int, first: int) -> None:
    """--count N with --instance K (0 when not given): ValueError naming the problem."""
    if not 1 <= count <= COUNT_MAX:
        raise ValueError(f"--count {count}: expected 1..{COUNT_MAX} vehicles")
    if first + count - 1 > INSTANCE_MAX:
        raise ValueError(f"--count {count} from instance {first}: the last, {first + count - 1}, is above "
                         f"{INSTANCE_MAX} (system id N + 1 <= 255): at most {INSTANCE_MAX - first + 1} from there")


def busy_port(instance: int) -> int | None:
    """The first of the ports a started vehicle binds (its sim link, this ground station's)
    that something else holds, or None."""
    for port in (sim_port(instance), gcs_ports(instance)[0]):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return port
        finally:
            s.close()
    return None


def worst(codes) -> int:
    """The fleet's exit code: that of the worst vehicle; a code that is none of the
    contract's (a ground station that died) counts as a flight that did not reach its goal."""
    codes = [c if c in SEVERITY else EXIT_NOT_REACHED for c in codes]
    return max(codes, key=SEVERITY.__getitem__, default=EXIT_OK)


@dataclass
class Vehicle:
    number: int                 # from 1: OUT/vehicle-NUMBER
    instance: int
    folder: Path
    proc: subprocess.Popen | None = None
    crash: dict | None = None   # its report's crash, when it crashed into another vehicle
    out: list = field(default_factory=list)     # its stdout: the summary line
    err: list = field(default_factory=list)     # its stderr's last lines
    readers: list = field(default_factory=list)

    @property
    def sysid(self) -> int:
        return self.instance + 1

    def label(self) -> str:
        return f"vehicle {self.number} (instance {self.instance}, system {self.sysid})"

    def summary_line(self) -> str:
        rc = self.proc.returncode
        if self.out:
            return f"{self.label()}: {self.out[-1]}"
        if rc < 0:
            why = f"its ground station was killed ({signal.Signals(-rc).name}), no report"
        else:
            last = self.err[-1] if self.err else "no message"
            why = (last.removeprefix("uqh-gcs: ") if last.startswith("uqh-gcs: ") else last) + f" (exit {rc})"
        return f"{self.label()}: {why}"


class _Forward:
    """A vehicle's stderr to ours, each line named by its vehicle; a closed stderr of
    ours never stops a flight."""

    lock = threading.Lock()

    def __init__(self, v: Vehicle):
        self.v = v

    def __call__(self, stream):
        prefix = f"vehicle {self.v.number}: "
        for line in stream:
            line = line.rstrip("\n")
            self.v.err[:] = (self.v.err + [line])[-20:]
            text = f"uqh-gcs: {prefix}{line[9:]}" if line.startswith("uqh-gcs: ") else prefix + line
            with self.lock:
                try:
                    print(text, file=sys.stderr, flush=True)
                except (OSError, ValueError):
                    pass


def _collect(v: Vehicle):
    def read(stream):
        for line in stream:
            if line.strip():
                v.out.append(line.rstrip("\n"))
    return read


def default_watch(first: int) -> str:
    """The fleet's watch link: 14540 + 10 K, vehicle 1's second ground-station port (the
    contract's port for a watcher of instance K). None of the fleet's own ground stations
    listens there (theirs are 14550 + 10 N, N >= K)."""
    return f"udpout:127.0.0.1:{gcs_ports(first)[1]}"


def check_watch(url: str, first: int = 0, count: int = 0) -> None:
    """--watch URL: ValueError unless every vehicle can send there (udpout: or tcp:, a
    watcher listening; a listening kind would be bound by the first vehicle only) and,
    on loopback, it is none of the ports the fleet's vehicles use themselves."""
    from autopilot.mavlink.links import LinkError, parse_url
    try:
        spec = parse_url(url)
    except LinkError as e:
        raise ValueError(f"--watch {e}") from None
    if spec.kind not in ("udpout", "tcp"):
        raise ValueError(f"--watch {url}: every vehicle sends there, so udpout:HOST:PORT or tcp:HOST:PORT "
                         f"(the watcher listens: mavproxy.py --master udpin:HOST:PORT)")
    if spec.host in ("127.0.0.1", "localhost", "::1") and spec.kind == "udpout":
        for n in range(first, first + count):
            if spec.port in (sim_port(n), gcs_ports(n)[0]):
                what = "simulator link" if spec.port == sim_port(n) else "own ground-station port"
                raise ValueError(f"--watch {url}: port {spec.port} is vehicle {n - first + 1}'s {what} "
                                 f"(instance {n}): choose another (default {default_watch(first)})")


def vehicle_command(v: Vehicle, scenario: str, speed: str, seed: int, core: int | None,
                    watch: str | None = None, world: str | None = None, group: str = "") -> list:
    cmd = [sys.executable, "-m", "groundstation.cli", "fly", scenario, "--instance", str(v.instance),
           "--out", str(v.folder), "--speed", speed, "--seed", str(seed)]
    if core is not None:
        cmd += ["--lockstep-core", str(core)]
    if watch is not None:
        cmd += ["--watch-link", watch]
    if world is not None:
        cmd += ["--world-link", world] + (["--world-group", group] if group else [])
    return cmd


def world_groups(scenarios) -> list[str]:
    """Each vehicle's group in the shared world: vehicles flying one scenario file are
    copies of one flight (they start on one spot), one group, not checked against each
    other; a scenario flown once: no group."""
    from uqh_sitl.api import ScenarioError, load_scenario

    def key(name):
        try:
            return str(Path(load_scenario(name).source).resolve())
        except (ScenarioError, OSError, TypeError):
            return name              # (the command line has loaded every scenario already)
    keys = [key(s) for s in scenarios]
    return [f"copies-{keys.index(k) + 1}" if keys.count(k) > 1 else "" for k in keys]


def overlapping_starts(scenarios, groups) -> str | None:
    """Two vehicles of different scenarios that would stand closer than their two bodies
    at the start (in the shared world that is a crash at t = 0, before anything flies):
    the problem in one line, else None. Copies of one scenario start on one spot on
    purpose and are never checked against each other."""
    from uqh_sitl.api import ScenarioError, body_radius_m, load_scenario
    try:
        scns = [load_scenario(s) for s in scenarios]
    except (ScenarioError, OSError):
        return None                  # (the command line reports a bad scenario itself)
    home0 = scns[0].home
    pts = []
    for scn in scns:
        off = home_offset(scn.home, home0)
        pts.append((scn.start[0] + off[0], scn.start[1] + off[1]))
    gap = 2 * body_radius_m()
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            if groups[i] and groups[i] == groups[j]:
                continue
            d = math.hypot(pts[i][0] - pts[j][0], pts[i][1] - pts[j][1])
            if d < gap:
                return (f"vehicles {i + 1} ({scns[i].name}) and {j + 1} ({scns[j].name}) start {d:.2f} m apart, "
                        f"closer than their bodies ({gap:.2f} m): in one world that is a crash at t = 0; "
                        f"give one of them another start or home")
    return None


class WorldHub:
    """The fleet's one world: a `uqh-sitl world` process (uqh_sitl.api.world_command) on a
    free loopback port; stopped on every way out."""

    def __init__(self, count: int, timeout_s: float = 20.0):
        from uqh_sitl.api import parse_world_line, world_command
        self.proc = subprocess.Popen(world_command(count), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, start_new_session=True)
        self.lines: list = []
        first = threading.Event()

        def read():
            for line in self.proc.stdout:
                self.lines.append(line.rstrip("\n"))
                first.set()
            first.set()
        self.reader = threading.Thread(target=read, daemon=True)
        self.reader.start()
        first.wait(timeout_s)
        self.address = parse_world_line(self.lines[0]) if self.lines else None
        if self.address is None:
            err = self.proc.stderr.read() if self.proc.poll() is not None else ""
            self.stop()
            raise RuntimeError(f"the fleet's world did not start: {(err or 'no answer').strip()}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        self.reader.join(timeout=2.0)

    def warnings(self) -> list:
        """The hub's warnings (a body faster than its leases' bound)."""
        return [ln for ln in self.lines if "warning" in ln]


def fly_fleet(scenarios, out: Path, count: int, first: int, speed: str = "max", seed: int = 0,
              watch: str | None = None) -> int:
    """Fly `count` vehicles at once (instances first..first + count - 1), vehicle i the
    i-th of `scenarios` (one name or file: all the same); every vehicle's second link to
    `watch` (default default_watch(first)); the exit code of the worst. KeyboardInterrupt
    (Ctrl-C, or cli.Terminated for SIGTERM and SIGHUP) stops every vehicle with the same
    signal before it goes on up."""
    scenarios = [scenarios] * count if isinstance(scenarios, str) else list(scenarios)
    if len(scenarios) != count:
        raise ValueError(f"{len(scenarios)} scenarios for {count} vehicles")
    watch = watch or default_watch(first)
    for n in range(first, first + count):
        port = busy_port(n)
        if port is not None:
            print(f"uqh-gcs: error: --count {count}: instance {n}'s port {port} is in use (another vehicle or "
                  f"ground station?): choose another --instance", file=sys.stderr)
            return EXIT_BAD_INPUT
    cores = sorted(os.sched_getaffinity(0))
    fleet = [Vehicle(i + 1, first + i, out / f"vehicle-{i + 1}") for i in range(count)]
    groups = world_groups(scenarios)
    clash = overlapping_starts(scenarios, groups)
    if clash is not None:
        print(f"uqh-gcs: error: {clash}", file=sys.stderr)
        return EXIT_BAD_INPUT
    wall0 = time.perf_counter()
    try:
        hub = WorldHub(count)
    except RuntimeError as e:
        print(f"uqh-gcs: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        for i, v in enumerate(fleet):
            core = cores[-1 - i % len(cores)] if speed == "max" and len(cores) > 1 else None
            v.proc = subprocess.Popen(vehicle_command(v, scenarios[i], speed, seed, core, watch, hub.address,
                                                      groups[i]),
                                      stdin=subprocess.DEVNULL,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                      start_new_session=True)   # a signal reaches it from us, in order
            for stream, fn in ((v.proc.stdout, _collect(v)), (v.proc.stderr, _Forward(v))):
                th = threading.Thread(target=fn, args=(stream,), daemon=True)
                th.start()
                v.readers.append(th)
        for v in fleet:
            v.proc.wait()
    except BaseException as e:
        stop(fleet, getattr(e, "signum", signal.SIGINT) if isinstance(e, KeyboardInterrupt) else signal.SIGTERM)
        raise
    finally:
        hub.stop()
    for line in hub.warnings():
        print(f"uqh-gcs: {line}", file=sys.stderr)
    wall = time.perf_counter() - wall0
    for v in fleet:
        for th in v.readers:
            th.join(timeout=5.0)
    pairs = _one_world(out, fleet, scenarios)
    contacts = world_contacts(fleet)
    hit = {}                     # the trajectories' collisions the world did not report (a cross-check)
    for p in pairs:
        p.world_contact = contacts.get(p.a) == p.b or contacts.get(p.b) == p.a
        if p.collided and not p.world_contact:
            hit.setdefault(p.a, []).append((p.b, p))
            hit.setdefault(p.b, []).append((p.a, p))
    for v in fleet:
        line = v.summary_line()
        if v.number in contacts:
            c = v.crash
            line += f"; crashed into vehicle {contacts[v.number]} at t={c['t_s']:.2f} s, ({c['x_m']:.1f}, {c['y_m']:.1f})"
        for other, p in hit.get(v.number, []):
            line += f"; collided with vehicle {other} ({p.min_m:.2f} m apart at t={p.t_s:.1f} s)"
        print(line)
    for p in pairs:
        if p.judged and p.collided != p.world_contact:
            print(f"uqh-gcs: warning: vehicles {p.a}-{p.b}: the world says {'contact' if p.world_contact else 'none'}, "
                  f"their trajectories {p.min_m:.2f} m at t={p.t_s:.2f} s", file=sys.stderr)
    codes = [v.proc.returncode for v in fleet]
    _write_fleet(out, fleet, wall, pairs, hit, watch, contacts)
    reached = sum(c == EXIT_OK and v.number not in hit for c, v in zip(codes, fleet))
    near = describe(pairs)
    crashed = sorted({tuple(sorted((a, b))) for a, b in contacts.items()})
    print(f"{count} vehicles: {reached} of {count} goal_reached" + (f" | {near}" if near else "") +
          "".join(f" | {a}-{b} crashed into each other" for a, b in crashed) +
          f" | wall {wall:.1f} s -> {out}")
    return worst(codes + ([EXIT_NOT_REACHED] if hit else []))


def world_contacts(fleet) -> dict:
    """vehicle number -> the number of the vehicle it crashed into in the shared world (its
    report's crash.with_system, a system id), from each vehicle's summary.json."""
    by_sysid = {v.sysid: v.number for v in fleet}
    out = {}
    for v in fleet:
        try:
            crash = json.loads((v.folder / "summary.json").read_text()).get("crash") or {}
        except (OSError, ValueError):
            continue
        other = by_sysid.get(crash.get("with_system"))
        if other is not None:
            v.crash = crash
            out[v.number] = other
    return out


def _one_world(out: Path, fleet, scenarios) -> list:
    """The trajectories in vehicle 1's frame, every pair's closest approach, and
    OUT/fleet.png; nothing when no vehicle wrote its report."""
    if not any((v.folder / "summary.json").exists() for v in fleet):
        return []
    from uqh_sitl.api import body_radius_m, load_scenario
    scns = [load_scenario(s) for s in scenarios]
    home0 = scns[0].home
    entries, tracks = [], []
    for v, scn in zip(fleet, scns):
        off = home_offset(scn.home, home0)
        track = read_track(v.folder, v.number, off)
        entries.append((v.number, f"vehicle {v.number} (system {v.sysid}): {scn.name}", track, scn, off))
        if track is not None:
            tracks.append(track)
    key = [str(Path(s.source).resolve()) for s in scns]
    same = {(a.number, b.number) for a in fleet for b in fleet
            if a.number < b.number and key[a.number - 1] == key[b.number - 1]}
    r = body_radius_m()
    pairs = separations(tracks, {v.number: r for v in fleet}, same)
    near = describe(pairs)
    draw(out / "fleet.png", entries, pairs, f"{len(fleet)} vehicles" + (f": {near}" if near else ""))
    return pairs


def _write_fleet(out: Path, fleet, wall: float, pairs=(), hit=None, watch: str | None = None,
                 contacts=None) -> None:
    """OUT/fleet.json: who flew where (instance, system id, ports, scenario) and how it
    ended (a vehicle that came closer to another than their radii: outcome `collision`,
    its own flight's in `flight_outcome`), every pair's closest approach; written when at
    least one vehicle wrote its report."""
    hit = hit or {}
    contacts = contacts or {}
    if not any((v.folder / "summary.json").exists() for v in fleet):
        return
    rows = []
    for v in fleet:
        row = {"vehicle": v.number, "folder": v.folder.name, "instance": v.instance, "system_id": v.sysid,
               "sim_port": sim_port(v.instance), "gcs_port": gcs_ports(v.instance)[0],
               "watch": watch, "exit_code": v.proc.returncode}
        try:
            s = json.loads((v.folder / "summary.json").read_text())
            row.update({k: s.get(k) for k in ("scenario", "outcome", "flight_time_s", "sim_time_s", "wall_time_s")})
        except (OSError, ValueError):
            row["outcome"] = None
        row["flight_outcome"] = row["outcome"]
        row["crashed_into"] = contacts.get(v.number)
        row["collided_with"] = [other for other, _ in hit.get(v.number, [])]
        if row["collided_with"]:
            row["outcome"] = "collision"
        rows.append(row)
    tmp = out / ".fleet.json.tmp"
    doc = {"vehicles": rows, "pairs": [dict(p.row(), world_contact=getattr(p, "world_contact", False))
                                        for p in pairs], "wall_time_s": round(wall, 3),
           "world": "one shared world (uqh-sitl world): the simulators stepped together, each vehicle's contact "
                    "with the others checked at every exchange step (crashed_into); pairs flying the same "
                    "scenario file are copies, not checked against each other",
           "separation": "a cross-check of the world's: the truth trajectories compared at equal sim time from "
                         "the world's start, in vehicle 1's frame (collision: a contact the world did not "
                         "report; world_contact: the world's)"}
    tmp.write_text(json.dumps(doc, indent=2) + "\n")
    os.replace(tmp, out / "fleet.json")


def stop(fleet, signum: int, wait_s: float = STOP_WAIT_S) -> None:
    """Every vehicle still flying gets `signum` and stops its own children and removes its
    folder; one that has not ended after wait_s is killed, its children first."""
    main = threading.current_thread() is threading.main_thread()
    if main:     # a second Ctrl-C must not cut this short
        before = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        running = [v.proc for v in fleet if v.proc is not None and v.proc.poll() is None]
        for p in running:
            try:
                p.send_signal(signum)
            except OSError:
                pass
        end = time.monotonic() + wait_s
        for p in running:
            try:
                p.wait(timeout=max(end - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                for child in _children(p.pid):
                    _kill(child)
                p.kill()
                p.wait(timeout=5)
    finally:
        if main:
            for s, h in before.items():
                signal.signal(s, h)


def _children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(entry))
            except (OSError, ValueError, IndexError):
                pass
    return out


def _kill(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
    except OSError:
        pass
