"""The checkpoints shipped inside the package, trained by this project (docs/results-exp1.md,
docs/results-exp2.md), so that planning and inference work right after install:

- ``"exp1b"``: Experiment 1's network on the 2D agent's set ``a`` (the demo's, 1B and 1C);
- ``"exp1a"``: Experiment 1A's network on ``lr4`` (7 training goals);
- ``"exp2"``: Experiment 2's humanoid network (its input scaling beside it, ``exp2_scaling.json``).

    from tglean_rs.shipped import shipped_network
    net = shipped_network("exp1b")
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict

from tglean_rs._core import Network

#: Where they live.
DATA_DIR = Path(__file__).resolve().parent / "data"
#: Name -> checkpoint file.
SHIPPED: Dict[str, Path] = {
    "exp1b": DATA_DIR / "exp1b_a.tgl",
    "exp1a": DATA_DIR / "exp1a_lr4.tgl",
    "exp2": DATA_DIR / "exp2_net.tgl",
}


def shipped_network(name: str = "exp1b") -> Network:
    """Loads the shipped checkpoint ``name`` (one of :data:`SHIPPED`)."""
    if name not in SHIPPED:
        raise ValueError(f"no shipped network {name!r}; there are {', '.join(sorted(SHIPPED))}")
    path = SHIPPED[name]
    if not path.exists():
        raise FileNotFoundError(f"the shipped checkpoint {path} is missing from this installation")
    return Network.load(path)
