"""The simulator and the autopilot as children on free loopback ports, for the robustness
tools: stderr to files (one per instance, never a pipe nobody reads), restarts, RSS from
/proc, kernel drop counters, the simulator's truth log, and a flight helper on the
project's ground-station client (`groundstation.client.Gcs`).

Every child is started with this interpreter and PYTHONPATH = the repository, and is
stopped on exit (`with Vehicle(...)`), also on failure.
"""
from __future__ import annotations

import dataclasses
import os
import re
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from autopilot.common.frames import GeoOrigin  # noqa: E402
from autopilot.mavlink.items import FENCE, MISSION, scenario_mission_items  # noqa: E402
from groundstation.client import Gcs, GcsError, same_items  # noqa: E402
from groundstation.formats import read_plan  # noqa: E402
from uqh_sitl.scenarios.scenario import bundled_scenario_path, load_scenario  # noqa: E402


def free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def child_env() -> dict:
    old = os.environ.get("PYTHONPATH", "")
    return dict(os.environ, PYTHONPATH=str(REPO) + (os.pathsep + old if old else ""), MAVLINK20="1",
                PYTHONUNBUFFERED="1")


def rss_kb(pid: int | None) -> int | None:
    """VmRSS of a process (kB), None if it is gone."""
    if pid is None:
        return None
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def udp_drops(port: int) -> int | None:
    """The kernel's drop counter of the UDP socket bound to 127.0.0.1:port (receive
    buffer overflows), from /proc/net/udp."""
    want = f"0100007F:{port:04X}"
    try:
        for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
            f = line.split()
            if f[1] == want:
                return int(f[-1])
    except OSError:
        return None
    return None


_TB_END = re.compile(r"^(\w[\w.]*(Error|Exception|Exit|Interrupt|Warning)\b.*|\w+Error.*)$")


def tracebacks(text: str) -> list[dict]:
    """Python tracebacks in a stderr text: [{exc, where, text}] ('where' = innermost
    frame 'file:line in func', file relative to the repository when inside it)."""
    out = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        if lines[i].startswith("Traceback (most recent call last):"):
            j = i + 1
            where = "?"
            while j < len(lines) and (lines[j].startswith(" ") or lines[j].startswith("\t")):
                m = re.match(r'\s+File "([^"]+)", line (\d+), in (\S+)', lines[j])
                if m:
                    f = m.group(1)
                    try:
                        f = str(Path(f).resolve().relative_to(REPO))
                    except ValueError:
                        f = Path(f).name
                    where = f"{f}:{m.group(2)} in {m.group(3)}"
                j += 1
            exc = lines[j].strip() if j < len(lines) else "?"
            out.append({"exc": exc, "where": where, "text": "\n".join(lines[i:j + 1])})
            i = j + 1
        else:
            i += 1
    return out


def signature(tb: dict) -> str:
    """Exception type and innermost frame: what makes two crashes the same bug."""
    return f"{tb['exc'].split(':', 1)[0]} at {tb['where']}"


class Vehicle:
    """uqh-autopilot (+ uqh-sitl) on free ports, restartable; a folder of logs."""

    def __init__(self, folder, scenario="paper-2", speed="5", sim=True, gcs_ports=None, extra_ap=(),
                 extra_sim=(), truth_log=True, seed=0, log_hz=50):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.scenario, self.speed, self.with_sim, self.seed = scenario, str(speed), sim, seed
        self.gcs_ports = list(gcs_ports) if gcs_ports else [free_port()]
        self.extra_ap, self.extra_sim = list(extra_ap), list(extra_sim)
        self.truth_log = truth_log
        self.log_hz = log_hz          # the sim buffers its log by 64 kB: a higher rate lags less
        self.sim_port = free_port()
        self.storage = self.folder / "storage"
        self.ap = self.sim = None
        self.n_ap = self.n_sim = 0
        self.exits: list[dict] = []      # every autopilot exit seen: code, stderr tail, tracebacks

    # -- children -----------------------------------------------------------------------
    def _popen(self, args, name):
        err_path = self.folder / f"{name}.err"
        err = open(err_path, "w")
        try:
            p = subprocess.Popen([sys.executable, "-m", *args], stdin=subprocess.DEVNULL,
                                 stdout=subprocess.DEVNULL, stderr=err, env=child_env(), cwd=str(REPO),
                                 start_new_session=True)
        finally:
            err.close()
        p.err_path = err_path
        return p

    def start_autopilot(self):
        self.n_ap += 1
        gcs = []
        for port in self.gcs_ports:
            gcs += ["--gcs", f"udpout:127.0.0.1:{port}"]
        self.ap = self._popen(["autopilot", "--sim", f"udpin:127.0.0.1:{self.sim_port}",
                               "--storage", str(self.storage), *gcs, *self.extra_ap], f"autopilot-{self.n_ap}")
        return self.ap

    def start_sim(self):
        self.n_sim += 1
        self.truth = self.folder / f"truth-{self.n_sim}.csv"
        log = ["--log", str(self.truth), "--log-hz", str(self.log_hz)] if self.truth_log else []
        self.sim = self._popen(["uqh_sitl.runner.process", "--autopilot", f"udpout:127.0.0.1:{self.sim_port}",
                                "--scenario", self.scenario, "--speed", self.speed, "--seed", str(self.seed),
                                *log, *self.extra_sim], f"sim-{self.n_sim}")
        return self.sim

    def start(self):
        self.start_autopilot()
        if self.with_sim:
            self.start_sim()
        return self

    @staticmethod
    def _stop(p):
        if p is None:
            return
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)

    def stop(self):
        for p in (self.sim, self.ap):
            if p is not None and p.poll() is None:
                p.terminate()
        for p in (self.sim, self.ap):
            self._stop(p)

    def restart(self, fresh_storage=True):
        """Both children anew (a fresh sim: the vehicle's state went with the autopilot)."""
        self.note_exit()
        self.stop()
        if fresh_storage:
            for f in self.storage.glob("*.json"):
                f.unlink()
        self.start()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    # -- state ---------------------------------------------------------------------------
    def alive(self) -> bool:
        return self.ap is not None and self.ap.poll() is None and (
            not self.with_sim or (self.sim is not None and self.sim.poll() is None))

    def ap_stderr(self) -> str:
        try:
            return self.ap.err_path.read_text(errors="replace") if self.ap else ""
        except OSError:
            return ""

    def note_exit(self) -> dict | None:
        """If the autopilot has exited: record and return {code, tail, tracebacks} (once)."""
        if self.ap is None or self.ap.poll() is None or getattr(self.ap, "noted", False):
            return None
        self.ap.noted = True
        text = self.ap_stderr()
        info = {"code": self.ap.returncode, "instance": self.n_ap, "tail": text.strip().splitlines()[-12:],
                "tracebacks": tracebacks(text)}
        self.exits.append(info)
        return info

    def rss(self) -> dict:
        return {"autopilot": rss_kb(self.ap.pid if self.ap else None),
                "sim": rss_kb(self.sim.pid if self.sim else None)}

    def truth_last(self):
        """The simulator's last truth row: (t, x, y, z) or None."""
        try:
            with open(self.truth, "rb") as f:
                f.seek(0, 2)
                size = f.tell()
                f.seek(max(0, size - 4096))
                lines = f.read().decode(errors="replace").strip().splitlines()
        except (OSError, AttributeError):
            return None
        for ln in reversed(lines):
            v = ln.split(",")
            try:
                return tuple(float(x) for x in v[:4])
            except ValueError:
                continue
        return None


# -- flights on the project's ground-station client -----------------------------------------
@dataclass
class FlightLog:
    """What a ground station sees of the flights: armed periods, reached items, texts."""
    last_wp: int
    land_seq: int
    armed: bool = False
    mode: int | None = None
    reached: set = field(default_factory=set)
    texts: list = field(default_factory=list)
    flights: list = field(default_factory=list)     # finished: {"reached_goal", "landed", ...}
    streams_seen: int = 0
    mode_changes: list = field(default_factory=list)   # (wall time, from, to) while armed

    def listen(self, m):
        t = m.get_type()
        if t == "HEARTBEAT" and m.autopilot != mav.MAV_AUTOPILOT_INVALID:
            armed = bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            if self.mode is not None and m.custom_mode != self.mode and self.armed:
                self.mode_changes.append((time.monotonic(), self.mode, m.custom_mode))
            self.mode = m.custom_mode
            if armed and not self.armed:
                self.reached = set()
            if self.armed and not armed:
                self.flights.append({"end": time.monotonic(), "reached": sorted(self.reached),
                                     "reached_goal": self.last_wp in self.reached and self.land_seq in self.reached})
            self.armed = armed
        elif t == "MISSION_ITEM_REACHED":
            self.reached.add(m.seq)
            # the landing's item-reached comes in the same poll as, and after, the
            # heartbeat that shows the vehicle disarmed: it belongs to the flight just ended
            if not self.armed and self.flights and time.monotonic() - self.flights[-1]["end"] < 2.0:
                f = self.flights[-1]
                f["reached"] = sorted(set(f["reached"]) | {m.seq})
                f["reached_goal"] = self.last_wp in f["reached"] and self.land_seq in f["reached"]
        elif t == "STATUSTEXT":
            self.texts.append(m.text)
        elif t in ("ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"):
            self.streams_seen += 1


class Flight:
    """Mission and fence of a scenario uploaded with `Gcs`, AUTO, armed; after each
    landing the path is flown back (the reversed mission, landing at the path's start)
    and so on, so that every flight is a whole one; landing at the goal is checked
    against the simulator's truth too."""

    def __init__(self, gcs: Gcs, vehicle: Vehicle, scenario="paper-2", alternate=True):
        self.gcs, self.vehicle = gcs, vehicle
        self.scn_path = str(bundled_scenario_path(scenario)) if not Path(scenario).is_file() else scenario
        self.scn = load_scenario(self.scn_path)
        self.plan = read_plan(self.scn_path)
        back = dataclasses.replace(self.scn, path=list(reversed(self.scn.path)))
        self.missions = [(self.plan.mission, tuple(self.scn.path[-1])),
                         (scenario_mission_items(back, GeoOrigin(*self.scn.home)), tuple(back.path[-1]))]
        self.alternate = alternate
        self.leg = 0
        n = len(self.plan.mission)
        self.log = FlightLog(last_wp=n - 2, land_seq=n - 1)
        gcs.listeners.append(self.log.listen)

    @property
    def mission(self):
        return self.missions[self.leg][0]

    @property
    def goal(self):
        return self.missions[self.leg][1]

    def connect(self, timeout=20.0):
        end = time.monotonic() + timeout
        while True:
            try:
                return self.gcs.connect(timeout=0.5)
            except GcsError:
                if not self.vehicle.alive():
                    raise GcsError("the autopilot or the simulator exited while connecting") from None
                if time.monotonic() > end:
                    raise

    def upload(self, fence=True):
        self.gcs.upload(self.mission, MISSION)
        if fence:
            self.gcs.upload(self.plan.fence, FENCE)

    def mission_intact(self, timeout=10.0) -> bool:
        """Mission round trip: download and compare with the uploaded mission."""
        return same_items(self.mission, self.gcs.download(MISSION, timeout=timeout))

    def fence_intact(self, timeout=10.0) -> bool:
        return same_items(self.plan.fence, self.gcs.download(FENCE, timeout=timeout))

    def prepare(self, timeout=30.0):
        """Connect, upload, speed, wait for a position, AUTO, arm (retried until the
        simulator's first fix)."""
        self.connect(timeout)
        self.upload()
        self.gcs.param_set("WPNAV_SPEED", self.scn.speed * 100.0)     # cm/s, as ArduCopter
        self.arm(timeout)

    def arm(self, timeout=30.0):
        g = self.gcs
        end = time.monotonic() + timeout
        g.set_mode("AUTO")
        while True:
            res = g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout=0.5, retries=2)
            if res == mav.MAV_RESULT_ACCEPTED:
                break
            if not self.vehicle.alive() or time.monotonic() > end:
                raise GcsError(f"arming refused ({res})")
            g.pump(0.2)
        self.log.armed = True
        self.log.mode = 3          # AUTO acknowledged: a heartbeat from before it must not count as a change
        self.log.reached = set()

    def landed_at_goal(self) -> bool | None:
        """The simulator's truth: on the ground within 5 m of the goal."""
        last = self.vehicle.truth_last()
        if last is None:
            return None
        _, x, y, z = last
        gx, gy = self.goal
        return z < 0.3 and ((x - gx) ** 2 + (y - gy) ** 2) ** 0.5 < 5.0

    def service(self, rearm: bool = True, settle_s: float = 3.0) -> None:
        """Judge finished flights against the truth log (once it has caught up), then
        re-arm for the next flight."""
        now = time.monotonic()
        pending = False
        for f in self.log.flights:
            if "truth_at_goal" not in f:
                if now - f["end"] >= settle_s:
                    f["truth_at_goal"] = self.landed_at_goal()
                    f["truth"] = self.vehicle.truth_last()
                    f["goal"] = self.goal
                else:
                    pending = True
        if rearm and not self.log.armed and not pending:
            if self.alternate:
                self.leg = 1 - self.leg
                self.gcs.upload(self.mission, MISSION)
            self.arm()

    def wait_landed(self, timeout: float) -> bool:
        """Pump until the current flight ends (disarmed), bounded."""
        end = time.monotonic() + timeout
        n0 = len(self.log.flights)
        while time.monotonic() < end:
            self.gcs.pump(0.1)
            if len(self.log.flights) > n0 or not self.log.armed:
                return True
            if not self.vehicle.alive():
                return False
        return False


def read_param(g, name: str, timeout: float = 3.0) -> float:
    """PARAM_REQUEST_READ by name through a groundstation Gcs -> the value (GcsError on
    no answer within timeout)."""
    from autopilot.mavlink.dialect import mav
    g.send(mav.MAVLink_param_request_read_message(*g.target, name.encode(), -1))
    m = g.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id.split("\0", 1)[0] == name, timeout,
               f"parameter {name}")
    return m.param_value
