"""Draws the teaching trajectories of the Experiment 1 datasets to PNGs (like paper Fig. 7/9).

    python scripts/plot_datasets.py [--out-dir DIR] [SET ...]   (default sets: a lr8)
"""

import argparse
import os

from tglean_rs.worlds import mobile2d


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sets", nargs="*", default=["a", "lr8"], choices=mobile2d.DATASET_NAMES)
    p.add_argument("--out-dir", default=".")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    os.makedirs(args.out_dir, exist_ok=True)
    for name in args.sets:
        data = mobile2d.dataset(name, seed=args.seed)
        path = os.path.join(args.out_dir, f"2dagent_{name}.png")
        mobile2d.plot_trajectories(data, path, title=f"set {name}: {data.shape[0]} sequences")
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
