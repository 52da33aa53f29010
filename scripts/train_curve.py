"""Train Experiment 1 networks and write their learning curves beside the reference's.

    python scripts/train_curve.py --data ../shared/data/tglean-2dagent/2dagent_a.npy \
        --epochs 10000 --seeds 0 1 2 --out results/curve

Writes <out>/curve_seed<N>.csv (epoch, rec_err, kld per layer, every epoch), <out>/summary.json
(config, seeds, package version, wall time, median rec_err at the checkpoints 100/1000/5000/10000
beside the reference's) and, with --save, one checkpoint per seed.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import tglean_rs
from tglean_rs import Network, NetworkConfig

REF = Path(__file__).resolve().parents[1].parent / "shared/reference/libpvrnn-2dagent_1bc/learning_curve.csv"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True)
    ap.add_argument("--epochs", type=int, default=10000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--out", default="results/curve")
    ap.add_argument("--save", action="store_true", help="write <out>/net_seed<N>.tgl")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    data = np.load(args.data)
    cfg = NetworkConfig.experiment1()
    curves, times = {}, {}
    for seed in args.seeds:
        net = Network(cfg, seed=seed)
        t0 = time.perf_counter()
        ck = out / f"net_seed{seed}.tgl" if args.save else None
        c = net.train(data, epochs=args.epochs, checkpoint=ck, save_every=1000 if ck else 0)
        times[seed] = time.perf_counter() - t0
        curves[seed] = c["rec_err"]
        header = "epoch,rec_err," + ",".join(f"kld_layer{i + 1}" for i in range(c["kld"].shape[1]))
        np.savetxt(out / f"curve_seed{seed}.csv", np.column_stack([c["epoch"], c["rec_err"], c["kld"]]),
                   delimiter=",", header=header, comments="", fmt="%.6e")
        print(f"seed {seed}: {args.epochs} epochs in {times[seed]:.1f} s "
              f"({1e3 * times[seed] / args.epochs:.2f} ms/epoch), final rec_err {c['rec_err'][-1]:.3e}", flush=True)
    med = np.median(np.array([curves[s] for s in args.seeds]), axis=0)
    ref = {}
    if REF.exists():
        r = np.genfromtxt(REF, delimiter=",", names=True)
        ref = {int(e): float(v) for e, v in zip(r["epoch"], r["rec_err"])}
    marks = [e for e in (100, 1000, 5000, 10000, 50000, 100000) if e <= args.epochs]
    table = {e: {"median_rec_err": float(med[e - 1]), "reference": ref.get(e)} for e in marks}
    summary = {
        "package_version": tglean_rs.__version__,
        "package_build": tglean_rs.__build__,
        "config": cfg.to_toml(),
        "data": str(args.data),
        "seeds": args.seeds,
        "epochs": args.epochs,
        "wall_seconds": times,
        "checkpoints": table,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    for e, row in table.items():
        print(f"epoch {e:6d}: median rec_err {row['median_rec_err']:.3e}  reference {row['reference']}")


if __name__ == "__main__":
    main()
