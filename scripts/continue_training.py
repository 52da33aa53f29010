"""Continues training a checkpoint (with its Adam state) in stages, saving after each.

    python scripts/continue_training.py results/full/networks/a_seed0_e10000.tgl a 10000 40000

trains in stages of the third number of epochs (10,000 here) up to the fourth, and writes
<dir>/<dataset>_seed<seed>_e<epochs>.tgl after each stage.
"""

import sys
import time
from pathlib import Path

from tglean_rs import Network
from tglean_rs.worlds import mobile2d

src, ds, step, last = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
net = Network.load(Path(src))
data = mobile2d.dataset(ds)
while net.epoch < last:
    t0 = time.perf_counter()
    c = net.train(data, epochs=min(step, last - net.epoch))
    out = Path(src).parent / f"{ds}_seed{net.seed}_e{net.epoch}.tgl"
    net.save(out)
    print(f"epoch {net.epoch}: rec_err {c['rec_err'][-1]:.3e} kld {c['kld'][-1]} ({time.perf_counter() - t0:.0f} s) -> {out}",
          flush=True)
