"""Optional dependencies: figures and animations need matplotlib and Pillow (the ``plot`` extra)."""

from __future__ import annotations

import importlib
from types import ModuleType

#: The command that installs them.
PLOT_EXTRA = "python3 -m pip install 'tglean_rs[plot]'"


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
