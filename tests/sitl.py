"""Helpers for integration tests: start uqh-autopilot and uqh-sitl on free loopback
ports, always stop them (a context manager), and a raw pymavlink client."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from autopilot.common.cli import INSTANCE_MAX, gcs_ports, sim_port  # noqa: E402


from groundstation.fly import free_udp_port as free_port  # noqa: E402,F401


class Sitl:
    """uqh-autopilot (+ optionally uqh-sitl) on free ports; GCS link udpout to gcs_port."""

    def __init__(self, storage, scenario="paper-2", speed="1", sim=True, extra_ap=(), extra_sim=(),
                 gcs_ports=None):
        self.sim_port = free_port()
        self.gcs_ports = gcs_ports or [free_port()]
        self.storage = str(storage)
        self.scenario, self.speed = scenario, speed
        self.extra_ap, self.extra_sim = list(extra_ap), list(extra_sim)
        self.with_sim = sim
        self.ap = self.sim = None

    def start_autopilot(self):
        gcs = []
        for p in self.gcs_ports:
            gcs += ["--gcs", f"udpout:127.0.0.1:{p}"]
        self.ap = subprocess.Popen([sys.executable, "-m", "autopilot", "--sim",
                                    f"udpin:127.0.0.1:{self.sim_port}", "--storage", self.storage,
                                    *gcs, *self.extra_ap],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    def start_sim(self):
        self.sim = subprocess.Popen([sys.executable, "-m", "uqh_sitl.runner.process", "--autopilot",
                                     f"udpout:127.0.0.1:{self.sim_port}", "--scenario", self.scenario,
                                     "--speed", self.speed, *self.extra_sim],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def __enter__(self):
        self.start_autopilot()
        if self.with_sim:
            self.start_sim()
        return self

    def stop_autopilot(self):
        if self.ap and self.ap.poll() is None:
            self.ap.terminate()
            try:
                self.ap.wait(5)
            except subprocess.TimeoutExpired:
                self.ap.kill()

    def __exit__(self, *exc):
        died = {n: p.returncode for n, p in (("autopilot", self.ap), ("simulator", self.sim))
                if p and p.poll() is not None}
        for p in (self.ap, self.sim):
            if p and p.poll() is None:
                p.terminate()
        for p in (self.ap, self.sim):
            if p:
                try:
                    p.wait(5)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(5)
        if exc[0] is not None:
            # what the processes said, for a failure that looks like a silent link
            # (pytest shows this output with the failure)
            print(f"Sitl: ports sim {self.sim_port}, gcs {self.gcs_ports}; exited before the end: {died}")
            for n, p in (("autopilot", self.ap), ("simulator", self.sim)):
                if p and p.stderr is not None:
                    try:
                        tail = p.stderr.read()[-2000:]
                    except (OSError, ValueError):
                        tail = ""
                    if tail:
                        print(f"--- {n} stderr (last 2000 chars) ---\n{tail}")


def free_instances(count: int, first: int) -> int:
    """The first of `count` consecutive instances (--instance N, from `first` on) whose
    ports (sim 4560 + 10 N, 14550 + 10 N, 14540 + 10 N) are all free on loopback; the
    test is skipped when there are none. Each module starts from a range of its own:
    test_instance.py from 100, the fleets (--count) from 20, below it; the free ports of
    the other tests are the system's ephemeral ones (32768 and up), above both."""
    for k in range(first, INSTANCE_MAX - count + 2):
        ports = {p for n in range(k, k + count) for p in (sim_port(n), *gcs_ports(n))}
        socks = []
        try:
            for port in ports:
                socks.append(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
                socks[-1].bind(("127.0.0.1", port))
            return k
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    pytest.skip(f"no {count} consecutive free instances")


def stop(*procs, wait_s: float = 5.0):
    """Processes asked to stop (SIGTERM: their own clean-up), killed after wait_s."""
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(wait_s)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)


def connect(port: int, timeout: float = 15.0, **kw):
    """A raw pymavlink client on udpin:127.0.0.1:port, after the vehicle's heartbeat."""
    c = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190, **kw)
    hb = c.wait_heartbeat(timeout=timeout)
    assert hb is not None, "no heartbeat from the autopilot"
    return c


def recv(c, types, timeout=5.0, cond=None):
    """The next message of `types` (satisfying cond), or None after timeout."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = c.recv_match(type=types, blocking=True, timeout=min(0.2, end - time.monotonic()))
        if m is not None and (cond is None or cond(m)):
            return m
    return None


def arm_and_take_off(c, alt_m: float, timeout: float = 30.0):
    """GUIDED, arm (retried until the simulator's first fix), take off; returns the
    GLOBAL_POSITION_INT that shows the altitude reached."""
    assert command(c, 176, 1, 4) == 0                       # DO_SET_MODE GUIDED
    end = time.monotonic() + 10
    while command(c, 400, 1) != 0:                          # COMPONENT_ARM_DISARM
        assert time.monotonic() < end, "arming refused for 10 s"
        time.sleep(0.2)
    assert command(c, 22, 0, 0, 0, 0, 0, 0, alt_m) == 0     # NAV_TAKEOFF
    pos = recv(c, "GLOBAL_POSITION_INT", timeout, lambda m: m.relative_alt > 900 * alt_m)
    assert pos is not None, f"did not climb to {alt_m} m"
    return pos


def command(c, cmd, *params, timeout=3.0):
    p = list(params) + [0.0] * (7 - len(params))
    c.mav.command_long_send(1, 1, cmd, 0, *p)
    ack = recv(c, "COMMAND_ACK", timeout, lambda m: m.command == cmd)
    assert ack is not None, f"no COMMAND_ACK for {cmd}"
    return ack.result


def write_scenarios(folder, scenarios: dict, head: str = "altitude: 10\nspeed: 5\nduration: 60\n") -> list:
    """Scenario files (name -> the YAML after name and head) in folder -> their paths, in order."""
    files = []
    for name, body in scenarios.items():
        f = Path(folder) / f"{name}.yaml"
        f.write_text(f"name: {name}\n{head}{body}")
        files.append(str(f))
    return files
