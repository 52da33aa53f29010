"""Optional dependencies: figures and animations need matplotlib and Pillow (the ``plot`` extra);
training progress uses tqdm when it is installed, else :class:`TextProgress`."""

from __future__ import annotations

import importlib
import sys
import time
from types import ModuleType

#: The command that installs them (from a source checkout: ``pip install '.[plot]'``).
PLOT_EXTRA = "python3 -m pip install 'tglean_rs[plot]' (from a source checkout: pip install '.[plot]')"


def require(module: str) -> ModuleType:
    """Imports ``module`` (matplotlib's or Pillow's), or raises ModuleNotFoundError saying what to
    install."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as err:
        top = module.split(".")[0]
        raise ModuleNotFoundError(
            f"figures and animations need {'Pillow' if top == 'PIL' else top} (the 'plot' extra): {PLOT_EXTRA}",
            name=err.name,
        ) from err


def pyplot() -> ModuleType:
    """matplotlib.pyplot on the non-interactive Agg backend (files only)."""
    require("matplotlib").use("Agg")
    import matplotlib.pyplot as plt

    return plt


class TextProgress:
    """The part of tqdm's interface that ``Network.train(progress=True)`` uses, as a line on
    stderr at most every ``every`` seconds (and at the end)."""

    def __init__(self, total: int, every: float = 5.0) -> None:
        self.total, self.every, self.n, self.postfix = total, every, 0, ""
        self.start = self.last = time.perf_counter()

    def update(self, n: int = 1) -> None:
        self.n += n
        now = time.perf_counter()
        if now - self.last >= self.every:
            self.last = now
            self._print(now)

    def set_postfix_str(self, s: str) -> None:
        self.postfix = s

    def close(self) -> None:
        self._print(time.perf_counter())

    def _print(self, now: float) -> None:
        share = 100.0 * self.n / self.total if self.total else 100.0
        print(f"epoch {self.n}/{self.total} ({share:.0f}%) {self.postfix} {now - self.start:.1f} s",
              file=sys.stderr, flush=True)
