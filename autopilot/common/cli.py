"""What every uqh command line shares: the exit codes (docs/contract.md §2), and bad
flags ending with one line naming the problem and exit code 2 (no usage dump, no
traceback)."""
from __future__ import annotations

import argparse
import enum
import re
import signal
import sys

EXIT_OK = 0            # the job was done (a flight: goal reached and landed)
EXIT_BAD_INPUT = 2     # a bad flag, file or value, or no vehicle: one line on stderr
EXIT_NOT_REACHED = 3   # a flight ended without reaching its goal (report still written)


class Outcome(enum.StrEnum):
    """How a flight of `uqh-sitl run` / `uqh-gcs fly` ended: summary.json's `outcome`
    (docs/contract.md §7); the strings are the contract's."""
    GOAL_REACHED = "goal_reached"    # final waypoint reached and landed
    NO_PATH = "no_path"              # the planner found no route (the vehicle holds)
    COLLISION = "collision"          # the body touched an obstacle
    CRASH = "crash"                  # the ground touched faster or more tilted than a landing
    TIMEOUT = "timeout"              # the scenario's duration passed, or landed short of the goal

    @property
    def exit_code(self) -> int:
        return EXIT_OK if self is Outcome.GOAL_REACHED else EXIT_NOT_REACHED


# a flag's value that starts with a minus sign and a digit: a negative number or a list of
# numbers ("--home -35.36,149.16,584", ArduPilot's default site); argparse takes it for a flag
_NEGATIVE_VALUE = re.compile(r"^-\.?\d[\d.,eE+\-]*$")


class OneLineParser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")

    def parse_known_args(self, args=None, namespace=None):
        """As argparse, with a negative number (or number list) after a flag that takes a
        value read as that value: `--home -35.36,149.16,584` = `--home=-35.36,149.16,584`."""
        args = list(sys.argv[1:] if args is None else args)
        takes = _value_flags(self)
        out, i = [], 0
        while i < len(args):
            a = args[i]
            if a in takes and i + 1 < len(args) and _NEGATIVE_VALUE.match(args[i + 1]):
                out.append(f"{a}={args[i + 1]}")
                i += 2
                continue
            out.append(a)
            i += 1
        return super().parse_known_args(out, namespace)


def _value_flags(parser: argparse.ArgumentParser) -> set:
    """The long flags of a parser and its sub-commands that take a value."""
    out = set()
    for act in parser._actions:
        if isinstance(act, argparse._SubParsersAction):
            for sub in act.choices.values():
                out |= _value_flags(sub)
        elif act.nargs != 0:
            out.update(o for o in act.option_strings if o.startswith("--"))
    return out


# -- several vehicles on one machine (docs/contract.md §2, --instance N) -------------------
# ArduPilot's SITL -I N shifts every default port by 10 N; the system id is N + 1 by default
# (sim_vehicle.py --auto-sysid), so that ground stations tell the vehicles apart
SIM_PORT, GCS_PORTS, INSTANCE_STEP = 4560, (14550, 14540), 10
INSTANCE_MAX = 254          # the system id N + 1 must stay a MAVLink system id (<= 255)


def check_instance(n: int | None) -> int:
    """--instance N -> N (0 when not given); ValueError naming the range otherwise."""
    if n is None:
        return 0
    if not 0 <= n <= INSTANCE_MAX:
        raise ValueError(f"--instance: {n} outside 0..{INSTANCE_MAX}")
    return n


def sim_port(instance: int) -> int:
    """The simulator link's default port of an instance."""
    return SIM_PORT + INSTANCE_STEP * instance


def gcs_ports(instance: int) -> tuple:
    """The ground-station links' default ports of an instance."""
    return tuple(p + INSTANCE_STEP * instance for p in GCS_PORTS)


def stop_on_signals(loop) -> None:
    """SIGTERM and SIGINT end a process's main loop cleanly: they set `loop.running`
    False (the autopilot, the simulator, the world hub), which then prints its counters
    and exits 0."""
    def stop(*_):
        loop.running = False
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
