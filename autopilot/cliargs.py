"""What every uqh command line shares: bad flags end with one line naming the problem
and exit code 2 (no usage dump, no traceback)."""
from __future__ import annotations

import argparse

EXIT_BAD_INPUT = 2


class OneLineParser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")
