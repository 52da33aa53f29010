"""Copies trained networks into the package (python/tglean_rs/data/) without their Adam state.

    python scripts/ship_checkpoints.py results/full/networks/a_seed0_e10000.tgl \
        results/full/networks/lr4_seed0_e10000.tgl

The first is the Experiment 1B network (dataset a) -> exp1b_a.tgl, the second the 1A network
(dataset lr4, 7 goals) -> exp1a_lr4.tgl.
"""

import sys
from pathlib import Path

from tglean_rs.experiments.common import SHIPPED, strip_optimizer

if __name__ == "__main__":
    for key, src in zip(("exp1b", "exp1a"), sys.argv[1:]):
        size = strip_optimizer(Path(src), SHIPPED[key])
        print(f"{src} -> {SHIPPED[key]} ({size / 1024:.0f} KiB)")
