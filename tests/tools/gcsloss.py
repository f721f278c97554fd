"""Ground stations through the lossy proxy (tests/tools/lossproxy.py): a 100-item
mission upload and a full parameter download by `uqh-gcs`, and MAVProxy's `wp load`
and `param fetch`, each bounded. Used by bench/loss.py and tests/test_lossy_links.py.

    vehicle --gcs udpout:P ─▶ LossProxy(P ⇄ G) ─▶ tool on udpin:127.0.0.1:G
            --gcs udpout:R ─▶ a lossless reference client (param count, read-back)

Each measurement is {"ok", "seconds", "detail"}: the time to complete, or the failure
and its message ("hang" when the bound was reached without the tool finishing).
"""
from __future__ import annotations

import os
import queue
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
for p in (str(REPO), str(REPO / "tests")):
    if p not in sys.path:
        sys.path.insert(0, p)

from autopilot.common.frames import GeoOrigin  # noqa: E402
from autopilot.common.mission import NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT  # noqa: E402
from autopilot.mavlink.items import FRAME_REL_INT, MISSION, Item, home_item  # noqa: E402
from groundstation.client import Gcs, GcsError  # noqa: E402
from groundstation.formats import wpl_text  # noqa: E402
from sitl import Sitl, free_port  # noqa: E402
from uqh_sitl.scenarios.scenario import load_scenario  # noqa: E402

from .lossproxy import LossProxy  # noqa: E402

TOOLS = ("gcs_upload", "gcs_params", "mavproxy_wp", "mavproxy_params")
NAMES = {"gcs_upload": "uqh-gcs upload (100 items, verified)", "gcs_params": "uqh-gcs param list",
         "mavproxy_wp": "MAVProxy wp load (100 items)", "mavproxy_params": "MAVProxy param fetch"}


def child_env() -> dict:
    old = os.environ.get("PYTHONPATH", "")
    return dict(os.environ, PYTHONPATH=str(REPO) + (os.pathsep + old if old else ""), MAVLINK20="1",
                PYTHONUNBUFFERED="1")


def mission_items(n: int = 100, scenario="paper-2"):
    """Home + n items: take-off, n-2 waypoints on a lawnmower over the scenario area, land."""
    scn = load_scenario(scenario)
    o = GeoOrigin(*scn.home)
    items = [home_item(o)]

    def add(cmd, x=None, y=None, z=10.0):
        lat, lon = (0.0, 0.0) if x is None else o.to_latlon(x, y)
        items.append(Item(len(items), FRAME_REL_INT, cmd, 0, 0, 0, 0, 0 if x is None else int(round(lat * 1e7)),
                          0 if x is None else int(round(lon * 1e7)), z))
    add(NAV_TAKEOFF, z=10.0)
    for k in range(n - 2):
        row, col = divmod(k, 10)
        add(NAV_WAYPOINT, (col if row % 2 == 0 else 9 - col) * 25.0, row * 15.0, 10.0 + (k % 5))
    add(NAV_LAND, 0.0, 0.0, 0.0)
    return items


def write_mission(path: Path, n: int = 100) -> Path:
    path.write_text(wpl_text(mission_items(n)))
    return path


def bounded(args, timeout: float, cwd=None):
    """Run a child with a bound: (rc or None if it hung, seconds, stdout, stderr)."""
    t0 = time.monotonic()
    p = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=child_env(), cwd=cwd or str(REPO), start_new_session=True)
    try:
        out, err = p.communicate(timeout=timeout)
        return p.returncode, time.monotonic() - t0, out, err
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate(timeout=10)
        return None, time.monotonic() - t0, out or "", err or ""


def gcs_cli(port: int, *cmd, timeout=150.0, connect_timeout=10.0):
    return bounded([sys.executable, "-m", "groundstation.cli", "--connect", f"udpin:127.0.0.1:{port}",
                    "--timeout", str(connect_timeout), *cmd], timeout)


def _last_line(text: str) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else ""


class MavProxy:
    """mavproxy.py as a child, commands on stdin, lines on stdout (as tests/test_clients.py)."""

    def __init__(self, port: int, state_dir: Path):
        exe = shutil.which("mavproxy.py") or os.path.join(os.path.dirname(sys.executable), "mavproxy.py")
        state_dir.mkdir(parents=True, exist_ok=True)
        self.p = subprocess.Popen(
            [sys.executable, exe, f"--master=udpin:127.0.0.1:{port}", f"--state-basedir={state_dir}",
             "--default-modules=wp,param,cmdlong,misc,fence"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=child_env(), cwd=str(state_dir), start_new_session=True)
        self.lines: queue.Queue = queue.Queue()
        self.recent: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for ln in self.p.stdout:
            self.lines.put(ln.rstrip())

    def send(self, cmd: str):
        self.p.stdin.write(cmd + "\n")
        self.p.stdin.flush()

    def clear(self):
        while True:
            try:
                self.recent.append(self.lines.get_nowait())
            except queue.Empty:
                return

    def expect(self, pattern, timeout: float, fail=None):
        """The first line matching `pattern` -> (line, None); a line matching `fail`
        -> (None, line); the bound -> (None, None)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                ln = self.lines.get(timeout=max(0.0, min(0.2, end - time.monotonic())))
            except queue.Empty:
                if self.p.poll() is not None:
                    return None, f"MAVProxy exited ({self.p.returncode})"
                continue
            self.recent = (self.recent + [ln])[-20:]
            if re.search(pattern, ln):
                return ln, None
            if fail and re.search(fail, ln):
                return None, ln
        return None, None

    def close(self):
        try:
            self.send("exit")
            self.p.stdin.close()
        except OSError:
            pass
        try:
            self.p.wait(10)
        except subprocess.TimeoutExpired:
            self.p.kill()
            self.p.wait(5)


def run_level(loss: float, folder: Path, *, tools=TOOLS, timeout=150.0, dup=0.05, reorder=0.1, seed=0,
              n_items=100, log=print) -> dict:
    """One loss level (both directions): {tool: {"ok", "seconds", "detail"}} plus the
    proxy's statistics."""
    folder.mkdir(parents=True, exist_ok=True)
    mission = write_mission(folder / "mission100.waypoints", n_items)
    gport, rport = free_port(), free_port()
    out = {}
    with LossProxy(gport, drop=loss, dup=dup, reorder=reorder, seed=seed) as proxy:
        with Sitl(folder / "vehicle", scenario="paper-2", speed="1",
                  gcs_ports=[proxy.vehicle_port, rport]) as v:
            ref = Gcs(f"udpin:127.0.0.1:{rport}")
            try:
                end = time.monotonic() + 30
                while True:
                    try:
                        ref.connect(timeout=0.5)
                        break
                    except GcsError:
                        if time.monotonic() > end or v.ap.poll() is not None:
                            raise
                n_params = len(ref.params(timeout=20))
                for tool in tools:
                    r = measure(tool, gport, mission, n_items, n_params, ref, folder, timeout)
                    out[tool] = r
                    log(f"loss {loss:.0%}: {tool}: {'ok' if r['ok'] else 'FAIL'} {r['seconds']:.1f} s {r['detail']}")
                    if v.ap.poll() is not None:
                        out["vehicle"] = "the autopilot exited"
                        break
            finally:
                ref.close()
        out["proxy"] = proxy.stats
    return out


def measure(tool, gport, mission, n_items, n_params, ref, folder, timeout):
    if tool == "gcs_upload":
        rc, dt, so, se = gcs_cli(gport, "upload", str(mission), timeout=timeout)
        if rc is None:
            return {"ok": False, "seconds": dt, "detail": f"hang: killed at the {timeout:g} s bound"}
        if rc != 0:
            return {"ok": False, "seconds": dt, "detail": _last_line(se), "rc": rc,
                    "stderr_lines": len(se.strip().splitlines())}
        got = ref.download(MISSION, timeout=30)
        ok = len(got) == n_items + 1
        return {"ok": ok, "seconds": dt, "detail": "" if ok else f"vehicle holds {len(got) - 1} items", "rc": rc}
    if tool == "gcs_params":
        rc, dt, so, se = gcs_cli(gport, "param", "list", timeout=timeout)
        if rc is None:
            return {"ok": False, "seconds": dt, "detail": f"hang: killed at the {timeout:g} s bound"}
        if rc != 0:
            return {"ok": False, "seconds": dt, "detail": _last_line(se), "rc": rc,
                    "stderr_lines": len(se.strip().splitlines())}
        n = len([ln for ln in so.splitlines() if ln.strip()])
        ok = n == n_params
        return {"ok": ok, "seconds": dt, "detail": "" if ok else f"{n} of {n_params} parameters", "rc": rc}
    if tool in ("mavproxy_wp", "mavproxy_params"):
        return _mavproxy(tool, gport, mission, n_params, folder, timeout)
    raise ValueError(tool)


def _mavproxy(tool, gport, mission, n_params, folder, timeout):
    mp = MavProxy(gport, folder / f"mavproxy-{tool}")
    try:
        t0 = time.monotonic()
        line, err = mp.expect(r"Detected vehicle|online system 1", min(timeout, 60))
        if line is None:
            return {"ok": False, "seconds": time.monotonic() - t0, "detail": err or "no vehicle detected"}
        mp.clear()
        t0 = time.monotonic()
        if tool == "mavproxy_wp":
            mp.send(f"wp load {mission}")
            line, err = mp.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED|Sent all \d+ waypoints", timeout,
                                  fail=r"MISSION_ACK.*(?<!ACCEPTED)$|[Ff]ailed|[Tt]imeout|[Ee]rror")
        else:
            mp.send("param fetch")
            line, err = mp.expect(r"Received \d+ parameters", timeout, fail=r"[Ff]ailed|[Ee]rror")
        dt = time.monotonic() - t0
        if line is None:
            what = err or f"hang: nothing within the {timeout:g} s bound"
            tail = " | ".join(mp.recent[-3:])
            return {"ok": False, "seconds": dt, "detail": f"{what} (last: {tail})" if not err else what}
        if tool == "mavproxy_params":
            n = int(re.search(r"Received (\d+) parameters", line).group(1))
            if n != n_params:
                return {"ok": False, "seconds": dt, "detail": f"{line.strip()} of {n_params}"}
        if "Sent all" in line:     # wait for the vehicle's ACK too
            line2, err2 = mp.expect(r"MISSION_ACK", max(1.0, timeout - dt))
            dt = time.monotonic() - t0
            if line2 is None or "ACCEPTED" not in line2:
                return {"ok": False, "seconds": dt, "detail": err2 or line2 or "no MISSION_ACK"}
        return {"ok": True, "seconds": dt, "detail": ""}
    finally:
        mp.close()


def cell(r: dict | None) -> str:
    if not r:
        return "–"
    if r["ok"]:
        return f"{r['seconds']:.1f} s"
    detail = r["detail"].split(" (last:")[0].replace("uqh-gcs: error: ", "")
    return f"FAIL after {r['seconds']:.1f} s: {detail}"
