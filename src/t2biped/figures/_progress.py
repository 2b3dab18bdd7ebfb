"""The progress of ``t2biped figures`` on stderr: a tqdm bar on a terminal, plain lines in a log."""

from __future__ import annotations

import sys

# Imports inside functions are lazy on purpose: the command line starts without Pinocchio, SciPy or matplotlib
# (`t2biped --help` loads numpy alone); each command loads what it runs.


class _Bar:
    """Progress on stderr: a tqdm bar on a terminal; without one (a log, CI), plain lines.

    ``enabled``: True or False forces the bar on or off; None shows the bar
    on a terminal and writes a line per image and per tenth of the runs
    otherwise.
    """

    def __init__(self, total: int, enabled: bool | None) -> None:
        from tqdm.auto import tqdm

        self.failed = 0
        self.total, self.done = total, 0
        self.lines = enabled is None and not sys.stderr.isatty()
        self.bar = tqdm(total=total, desc="figures", unit="run", file=sys.stderr, dynamic_ncols=True,
                        disable=None if enabled is None else not enabled, smoothing=0.1)
        self.image = ""

    def _line(self, text: str) -> None:
        if self.lines:
            print(f"figures: {text}", file=sys.stderr, flush=True)

    def runs(self, n: int, failed: int = 0) -> None:
        self.failed += failed
        tenth = max(1, self.total // 10)
        before, self.done = self.done, self.done + n
        if self.done // tenth > before // tenth or self.done == self.total:
            self._line(f"{self.done} of {self.total} runs ({self.failed} failed)")
        self.bar.update(n)
        self._postfix()

    def drawing(self, name: str) -> None:
        self.image = name
        if name != "done":
            self._line(f"{name}...")
        self._postfix()

    def _postfix(self) -> None:
        self.bar.set_postfix_str(f"failed={self.failed} image={self.image}", refresh=True)

    def write(self, line: str) -> None:
        """Print ``line`` on stdout above the bar (not into it)."""
        self.bar.write(line, file=sys.stdout)

    def close(self) -> None:
        self.bar.close()
