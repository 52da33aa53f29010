"""Benchmarks through the public Python API (the binding layer's cost included).

    python benches/bench.py [--repeats 7]

Prints one line per workload as `<workload> <median> <unit>` followed by the spread
(min..max) over the repeats; the machine is shared and noisy, so compare ratios within one run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import tglean_rs
from tglean_rs import Network, NetworkConfig, Planner


def toy_data(n_seq: int, steps: int) -> np.ndarray:
    i = np.arange(n_seq * steps * 5, dtype=np.float64).reshape(n_seq, steps, 5)
    return 0.9 * np.sin(i % 5 + 0.07 * (i // 5) + 0.3 * (i // (5 * steps)))


def timeit(fn, repeats: int) -> list:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def report(name: str, times: list, per: float, unit: str) -> None:
    scale = {"ms": 1e3, "us": 1e6}[unit]
    v = [t / per * scale for t in times]
    print(f"{name} {statistics.median(v):.3g} {unit}  (min {min(v):.3g}, max {max(v):.3g}, n={len(v)})", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    r = args.repeats
    print(f"# tglean_rs {tglean_rs.__version__} (build {tglean_rs.__build__})")
    for n_seq in (27, 54, 108):
        net = Network(NetworkConfig.experiment1(), seed=0)
        d = toy_data(n_seq, 70)
        net.train(d, epochs=3)
        epochs = 50
        name = "train_epoch_exp1" if n_seq == 27 else f"train_epoch_exp1_{n_seq}seq"
        report(name, timeit(lambda: net.train(d, epochs=epochs), r), epochs, "ms")
    net = Network(NetworkConfig.experiment1(), seed=0)
    net.train(toy_data(27, 70), epochs=5)
    # 32 samples: 30-iteration calls (about 80 ms each), so that a call's own cost (appending the
    # observation, decoding 32 windows) weighs about as little per iteration as at batch 1
    for window, samples, iters, threads in ((70, 1, 100, 1), (35, 1, 100, 1), (140, 1, 100, 1), (70, 32, 30, 1),
                                            (70, 32, 30, 2)):
        # commit=False: a committed planner optimises only its chosen sample after the first call
        p = Planner(net, window=window, iterations=iters, samples=samples, threads=threads, commit=False)
        p.step([-0.6747, 0.6403], [0.35, 1.0])
        name = f"plan_iteration_w{window}_b{samples}" + (f"_t{threads}" if threads > 1 else "")
        report(name, timeit(lambda: p.step([-0.6747, 0.6403], [0.35, 1.0]), r), iters, "us")
    p = Planner(net, iterations=500)
    report("plan_step_500_iterations", timeit(lambda: p.step([-0.6747, 0.6403], [0.35, 1.0]), max(3, r // 2)), 1, "ms")


if __name__ == "__main__":
    main()
