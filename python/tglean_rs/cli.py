"""The ``tglean`` command line. Subcommands register themselves in :data:`COMMANDS`; add one by
writing ``add_<name>(subparsers)`` that sets ``func`` on its parser."""

from __future__ import annotations

import argparse
import sys
from typing import Callable, List, Optional


def _generate(args: argparse.Namespace) -> int:
    import numpy as np

    from tglean_rs.worlds import mobile2d

    data = mobile2d.dataset(args.set, seed=args.seed)
    out = args.out or f"2dagent_{args.set}.npy"
    np.save(out, data)
    print(f"wrote {out}: {data.shape} {data.dtype}")
    return 0


def add_generate(subparsers: argparse._SubParsersAction) -> None:
    """``tglean generate <set> [--seed N] [--out file.npy]``: write a 2D-agent dataset."""
    from tglean_rs.worlds.mobile2d import DATASET_NAMES

    p = subparsers.add_parser(
        "generate", help="write an Experiment 1 (2D agent) dataset as .npy"
    )
    p.add_argument("set", choices=DATASET_NAMES, help="dataset name")
    p.add_argument("--seed", type=int, default=0, help="seed of the gi_* sets (default 0)")
    p.add_argument("--out", default=None, help="output file (default 2dagent_<set>.npy)")
    p.set_defaults(func=_generate)


#: Functions adding one subcommand each.
COMMANDS: List[Callable[[argparse._SubParsersAction], None]] = [add_generate]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tglean", description="T-GLean tools")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as err:  # includes the core's error classes
        print(f"tglean: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
