"""What every uqh command line shares: the exit codes (docs/contract.md §2), and bad
flags ending with one line naming the problem and exit code 2 (no usage dump, no
traceback)."""
from __future__ import annotations

import argparse
import enum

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


class OneLineParser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")
