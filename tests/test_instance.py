"""--instance N on uqh-autopilot and uqh-sitl (issue 17, docs/contract.md §2): every
default port + 10 N as ArduPilot's SITL -I N, SYSID_THISMAV N + 1 unless set, a storage
folder per instance; a bad N is one line and exit 2."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from autopilot.common.cli import check_instance, gcs_ports, sim_port
from autopilot.endpoint.process import build_parser, storage_folder

from sitl import free_instances, recv, stop

ROOT = Path(__file__).resolve().parent.parent


def test_the_ports_of_instance_n_are_sitl_s_plus_ten_n():
    assert (sim_port(0), gcs_ports(0)) == (4560, (14550, 14540))
    assert (sim_port(3), gcs_ports(3)) == (4590, (14580, 14570))
    assert check_instance(None) == 0 and check_instance(254) == 254
    for bad in (-1, 255):
        with pytest.raises(ValueError, match="--instance: .* outside 0..254"):
            check_instance(bad)


def test_the_default_storage_folder_follows_the_instance():
    ap = build_parser()
    assert storage_folder(ap.parse_args(["--instance", "2"])) == "uqh-storage-4580"
    # an explicit --sim names it, whatever the instance
    assert storage_folder(ap.parse_args(["--instance", "2", "--sim", "udpin:127.0.0.1:5123"])) == "uqh-storage-5123"


def _run(args):
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=60,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})


@pytest.mark.process
@pytest.mark.parametrize("prog", [["-m", "autopilot", "--no-storage"], ["-m", "uqh_sitl.cli"]])
@pytest.mark.parametrize("value", ["-1", "255", "two"])
def test_a_bad_instance_is_one_line_and_exit_2(prog, value):
    r = _run([*prog, "--instance", value])
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--instance" in lines[0], r.stderr


def _free_instance() -> int:
    """An instance whose three ports are free on loopback (the test's own, unique)."""
    return free_instances(1, 100 + os.getpid() % 100)


@pytest.mark.process
def test_instance_n_flies_on_its_ports_as_system_n_plus_1(tmp_path):
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil
    n = _free_instance()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    clients = [mavutil.mavlink_connection(f"udpin:127.0.0.1:{p}", source_system=255, source_component=190)
               for p in gcs_ports(n)]
    ap = subprocess.Popen([sys.executable, "-m", "autopilot", "--instance", str(n), "--storage", str(tmp_path)],
                          cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sim = subprocess.Popen([sys.executable, "-m", "uqh_sitl.cli", "--instance", str(n), "--scenario", "paper-2"],
                           cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for c in clients:       # both ground-station defaults, + 10 N
            hb = recv(c, "HEARTBEAT", 20.0, lambda m: m.get_srcComponent() == 1)
            assert hb is not None, f"no heartbeat on {c.address}"
            assert hb.get_srcSystem() == n + 1
        # the simulator found the autopilot on 4560 + 10 N: the lockstep streams positions
        c = clients[0]
        pos = recv(c, "LOCAL_POSITION_NED", 20.0, lambda m: m.time_boot_ms > 500)
        assert pos is not None and pos.get_srcSystem() == n + 1
        c.mav.param_request_read_send(n + 1, 1, b"SYSID_THISMAV", -1)
        pv = recv(c, "PARAM_VALUE", 5.0, lambda m: m.param_id == "SYSID_THISMAV")
        assert pv is not None and pv.param_value == n + 1
        # a command to system 1 is not ours any more; to N + 1 it is
        c.mav.command_long_send(1, 1, 520, 0, 0, 0, 0, 0, 0, 0, 0)
        assert recv(c, "COMMAND_ACK", 1.0) is None
        c.mav.command_long_send(n + 1, 1, 520, 0, 0, 0, 0, 0, 0, 0, 0)
        assert recv(c, "COMMAND_ACK", 5.0, lambda m: m.command == 520) is not None
    finally:
        stop(ap, sim)
        for c in clients:
            c.close()
    out = ap.stdout.read()
    assert f"system {n + 1}, sim udpin:127.0.0.1:{sim_port(n)}" in out
    assert f"udpout:127.0.0.1:{gcs_ports(n)[0]}, udpout:127.0.0.1:{gcs_ports(n)[1]}" in out
    assert f"autopilot udpout:127.0.0.1:{sim_port(n)}" in sim.stdout.read()


@pytest.mark.process
def test_a_sysid_set_in_the_parameter_file_or_by_flag_wins_over_the_instance(tmp_path):
    n = _free_instance()
    pfile = tmp_path / "p.yaml"
    pfile.write_text("SYSID_THISMAV: 42\n")
    for extra, want in ((["--params", str(pfile)], 42), (["--sysid", "7"], 7), ([], n + 1)):
        ap = subprocess.Popen([sys.executable, "-m", "autopilot", "--instance", str(n), "--no-storage", *extra],
                              cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, text=True)
        try:
            line = ap.stdout.readline()
        finally:
            stop(ap)
        assert line.startswith(f"uqh-autopilot: system {want},"), line


@pytest.mark.process
def test_gcs_fly_as_an_instance_flies_on_its_ports_and_leaves_14540_plus_10n_to_a_watcher(tmp_path):
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil
    n = _free_instance()
    watcher = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_ports(n)[1]}", source_system=254,
                                         source_component=190)
    fly = subprocess.Popen([sys.executable, "-m", "groundstation.cli", "fly", "paper-2", "--instance", str(n),
                            "--out", str(tmp_path / "rep")], cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        hb = recv(watcher, "HEARTBEAT", 60.0, lambda m: m.get_srcComponent() == 1)
        assert hb is not None and hb.get_srcSystem() == n + 1
        out, err = fly.communicate(timeout=600)
    finally:
        stop(fly)
        watcher.close()
    assert fly.returncode == 0, err[-2000:]
    assert "goal_reached" in out
    assert (tmp_path / "rep" / "summary.json").exists()


@pytest.mark.process
def test_gcs_fly_refuses_a_bad_instance_and_one_with_connect():
    for extra in (["--instance", "300"], ["--instance", "1", "--connect", "udpin:127.0.0.1:1"]):
        r = _run(["-m", "groundstation.cli", "fly", "paper-2", *extra])
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
