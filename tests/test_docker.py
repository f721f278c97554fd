"""What can be checked without a Docker engine: the compose file parses, its services
run commands this package installs, with flags those commands accept, and the
Dockerfile copies what the install needs."""
import shlex
import tomllib
from pathlib import Path

import yaml

from autopilot.endpoint.process import build_parser as autopilot_parser
from uqh_sitl.runner.process import build_parser as sim_parser

ROOT = Path(__file__).resolve().parents[1]


def test_compose_services_run_installed_commands_with_valid_flags():
    compose = yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    parsers = {"uqh-autopilot": autopilot_parser, "uqh-sitl": sim_parser}
    services = compose["services"]
    assert set(services) == {"autopilot", "sitl"}
    for name, svc in services.items():
        cmd = svc["command"]
        assert cmd[0] in scripts
        parsers[cmd[0]]().parse_args(cmd[1:])        # exits 2 on a bad flag
    # the autopilot sends to the host's 14550/14540 ...
    assert "udpout:host.docker.internal:14550" in services["autopilot"]["command"]
    assert "udpout:host.docker.internal:14540" in services["autopilot"]["command"]
    assert services["sitl"]["command"][2] == "udpout:autopilot:4560"
    assert services["autopilot"]["command"][2] == "udpin:0.0.0.0:4560"


def test_dockerfile_copies_the_packages_and_installs():
    text = (ROOT / "docker" / "Dockerfile").read_text()
    assert text.startswith("#") and "FROM python:3.11" in text
    copied = {shlex.split(line)[1] for line in text.splitlines() if line.startswith("COPY ")}
    for need in ("uqh_sitl", "autopilot", "groundstation"):
        assert need in copied, need
    assert "pip install --no-cache-dir ." in text


def test_compose_binds_nothing_a_host_ground_station_needs():
    """QGroundControl (14550), MAVProxy and MAVSDK (14540) must bind those ports on the
    host to receive the vehicle: a published port there would take them first."""
    compose = yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())
    gcs_ports = {14550, 14540, 14555, 14560}
    for name, svc in compose["services"].items():
        assert svc.get("network_mode") != "host", name
        for spec in svc.get("ports", []):
            text = str(spec.get("published", "")) if isinstance(spec, dict) else str(spec)
            host = text.split(":")[-2] if text.count(":") >= 1 else text
            assert int(host.split("/")[0].split("-")[0]) not in gcs_ports, (name, spec)
    assert "EXPOSE 14550" not in (ROOT / "docker" / "Dockerfile").read_text()
