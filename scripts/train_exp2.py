#!/usr/bin/env python3
"""Trains the Experiment 2 network (paper Table 4) on the humanoid teaching data.

Dataset: 120 grasp-place + 80 grasp-swing trajectories from the scripted teacher, seed 0
(``tglean_rs.worlds.humanoid.dataset``). Network: ``NetworkConfig.experiment2()``, Adam lr 0.001
(the config's). Outputs under ``--out`` (default ``results/exp2``):

- ``dataset.npz``: the teaching data (scaled, raw, lo, hi, object_start, goal, success ...);
- ``net.tgl``: the checkpoint, saved every ``--save-every`` epochs and at the end;
- ``curve.csv``: epoch, rec_err, kld per layer (every ``--log-every`` epochs, appended live);
- ``train.json``: config, seeds, version, timing, final values.

Run it in the background, e.g.::

    nohup python scripts/train_exp2.py --epochs 20000 > results/exp2/train.log 2>&1 &

A later run with ``--resume`` continues from ``net.tgl``. ``--init CHECKPOINT`` starts from another
network's weights (e.g. the shipped one, a stripped checkpoint: fresh posterior A and Adam state);
``--snapshot-every N`` also keeps a copy ``net_<epoch>.tgl`` every N epochs.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np


def strip_checkpoint(src: str, dst: str) -> dict:
    """Writes a copy of checkpoint ``src`` without the per-sequence posterior A and the Adam
    state: the weights and config only, enough for planning and inference (the file to ship).
    Returns {"bytes_in", "bytes_out"}."""
    import tglean_rs

    tglean_rs.Network.load(src).save(dst, optimizer=False, posterior=False)
    return {"bytes_in": os.path.getsize(src), "bytes_out": os.path.getsize(dst)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--epochs", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=0, help="network initialisation seed")
    ap.add_argument("--data-seed", type=int, default=0)
    ap.add_argument("--n-place", type=int, default=120)
    ap.add_argument("--n-swing", type=int, default=80)
    ap.add_argument("--out", default="results/exp2")
    ap.add_argument("--save-every", type=int, default=500)
    ap.add_argument("--log-every", type=int, default=100)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--init", metavar="CHECKPOINT",
                    help="start from this checkpoint's weights (fresh A and Adam state unless it has them)")
    ap.add_argument("--snapshot-every", type=int, default=0,
                    help="also save net_<epoch>.tgl every N epochs (0: no snapshots)")
    ap.add_argument("--ship", nargs=2, metavar=("SRC", "DST"),
                    help="only strip checkpoint SRC to the weights (no A, no Adam state) into DST")
    args = ap.parse_args(argv)
    if args.ship:
        print(strip_checkpoint(*args.ship))
        return 0

    import tglean_rs
    from tglean_rs.worlds import humanoid as hw

    os.makedirs(args.out, exist_ok=True)
    t0 = time.time()
    data = hw.dataset(seed=args.data_seed, n_place=args.n_place, n_swing=args.n_swing, threads=2)
    t_data = time.time() - t0
    print(data["report"], flush=True)
    print(f"dataset: {data['scaled'].shape} in {t_data:.1f} s", flush=True)
    goals = np.array([np.nan if g is None else g for g in data["goal"]], dtype=np.float64)
    np.savez_compressed(
        os.path.join(args.out, "dataset.npz"),
        scaled=data["scaled"], raw=data["raw"], lo=data["lo"], hi=data["hi"],
        object_start=data["object_start"], goal=goals, success=np.asarray(data["success"]),
        object_path=data["object_path"], targets=data["targets"],
        distal_step=np.array([np.nan if s is None else s for s in data["distal_step"]], dtype=np.float64),
    )

    flat = data["raw"].reshape(-1, data["raw"].shape[-1])
    with open(os.path.join(args.out, "scaling.json"), "w") as f:
        json.dump({"lo": list(map(float, data["lo"])), "hi": list(map(float, data["hi"])),
                   "min": list(map(float, flat.min(0))), "max": list(map(float, flat.max(0))),
                   "data_seed": args.data_seed, "n_place": args.n_place, "n_swing": args.n_swing}, f, indent=1)

    cfg = tglean_rs.NetworkConfig.experiment2()
    ck = os.path.join(args.out, "net.tgl")
    if args.resume and os.path.exists(ck):
        net = tglean_rs.Network.load(ck)
        print(f"resumed from {ck}", flush=True)
    elif args.init:
        net = tglean_rs.Network.load(args.init)
        print(f"initialised from {args.init} (epoch {net.epoch})", flush=True)
    else:
        net = tglean_rs.Network(cfg, args.seed)
    curve_path = os.path.join(args.out, "curve.csv")
    new_curve = not (args.resume and os.path.exists(curve_path))
    fh = open(curve_path, "w" if new_curve else "a")
    if new_curve:
        fh.write("epoch,rec_err," + ",".join(f"kld{l}" for l in range(len(cfg.d))) + ",seconds\n")
    start = time.time()
    last = {"epoch": None, "rec": None, "kld": None, "n": 0}

    def cb(epoch, rec, kld):
        el = time.time() - start
        last.update(epoch=int(epoch), rec=float(rec), kld=[float(k) for k in kld], n=last["n"] + args.log_every)
        fh.write(f"{epoch},{rec:.6g}," + ",".join(f"{k:.6g}" for k in kld) + f",{el:.1f}\n")
        fh.flush()
        if epoch % (10 * args.log_every) == 0:
            print(f"epoch {epoch} rec {rec:.5g} kld {[round(float(k), 6) for k in kld]} {el:.0f} s", flush=True)
        return True

    data_arr = np.ascontiguousarray(data["scaled"], dtype=np.float64)
    chunk = args.snapshot_every if args.snapshot_every > 0 else args.epochs
    done, curve, interrupted = 0, None, False
    try:
        while done < args.epochs:
            n = min(chunk, args.epochs - done)
            curve = net.train(data_arr, epochs=n, callback=cb, callback_every=args.log_every,
                              checkpoint=ck, save_every=args.save_every)
            done += n
            if args.snapshot_every > 0:
                net.save(os.path.join(args.out, f"net_{net.epoch}.tgl"))
    except KeyboardInterrupt:
        interrupted = True
    elapsed = time.time() - start
    fh.close()
    net.save(ck)
    info = {
        "version": tglean_rs.__version__,
        "build": tglean_rs.__build__,
        "config_toml": cfg.to_toml(),
        "seed": args.seed, "data_seed": args.data_seed, "init": args.init,
        "n_place": args.n_place, "n_swing": args.n_swing,
        "epochs_requested": args.epochs, "interrupted": interrupted,
        "train_seconds": elapsed, "epochs_this_run": last["n"],
        "seconds_per_epoch": elapsed / max(1, last["n"]),
        "dataset_seconds": t_data, "place_rate": data["place_rate"], "swing_rate": data["swing_rate"],
        "argv": sys.argv,
    }
    if last["epoch"] is not None:
        info["final_epoch"], info["final_rec_err"], info["final_kld"] = last["epoch"], last["rec"], last["kld"]
    if curve is not None and len(curve["epoch"]):
        info["final_epoch"] = int(curve["epoch"][-1])
        info["final_rec_err"] = float(curve["rec_err"][-1])
        info["final_kld"] = [float(v) for v in curve["kld"][-1]]
    with open(os.path.join(args.out, "train.json"), "w") as f:
        json.dump(info, f, indent=2)
    print(json.dumps({k: v for k, v in info.items() if k != "config_toml"}, indent=2), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
