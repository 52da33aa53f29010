"""The ``tglean`` command line. Subcommands register themselves in :data:`COMMANDS`; add one by
writing ``add_<name>(subparsers)`` that sets ``func`` on its parser."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Callable, Dict, List, Optional, Sequence, Tuple

#: The largest seed: the generators take 64 bits.
SEED_MAX = 2**64 - 1


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} must be >= 1")
    return v


def nonnegative_int(text: str) -> int:
    """An argparse type: an integer >= 0."""
    v = int(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"{v} must be >= 0")
    return v


def seed_int(text: str) -> int:
    """An argparse type: a seed, an integer in [0, 2**64 - 1] (the generators take 64 bits)."""
    v = nonnegative_int(text)
    if v > SEED_MAX:
        raise argparse.ArgumentTypeError(f"{v} is more than a seed can be (at most 2**64 - 1)")
    return v


def arena_x(text: str) -> float:
    """An argparse type: an x position in the 2D world's arena, [0, 1]."""
    v = float(text)
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"{v} is outside the arena's x range [0, 1]")
    return v


def _generate(args: argparse.Namespace) -> int:
    from pathlib import Path

    import numpy as np

    from tglean_rs.experiments.common import check_replaceable, replacing
    from tglean_rs.worlds import mobile2d

    out = args.out or f"2dagent_{args.set}.npy"
    if os.path.isdir(out):
        print(f"tglean: error: --out {out} is a directory (give the file to write)", file=sys.stderr)
        return 2
    special = _special(out)
    side = None if special else _generate_record_path(out)  # checked before the data is written
    _output_dir(Path(out).parent)
    if not special:
        check_replaceable(Path(out))  # a read-only file: refused before the set is generated
    data = mobile2d.dataset(args.set, seed=args.seed)
    # the name as given (np.save on a name would append ".npy"); a file replaced whole
    with (open(out, "wb") if special else replacing(Path(out), binary=True)) as fh:
        np.save(fh, data)
    if side is None:
        print(f"wrote {out}: {data.shape} {data.dtype}")
        return 0
    _sidecar(out, {"command": "generate", "set": args.set, "seed": args.seed, "shape": list(data.shape)}, side)
    print(f"wrote {out}: {data.shape} {data.dtype} (and {side}: set, seed, version)")
    return 0


def _generate_record_path(out: str):
    """Where ``generate`` puts its record: ``<out>.json`` (``a.npy.json``: its own name, so that
    no other command's record is taken). A file of that name that is not an earlier record of
    ``generate`` is refused, named."""
    import json
    from pathlib import Path

    side = Path(out).with_name(Path(out).name + ".json")
    if side.exists():
        try:
            earlier = json.loads(side.read_text()).get("command")
        except (ValueError, UnicodeDecodeError, AttributeError):
            earlier = None
        if earlier != "generate":
            raise FileExistsError(f"{side}: exists and is not a record of tglean generate (not replaced)")
    return side


def add_generate(subparsers: argparse._SubParsersAction) -> None:
    """``tglean generate <set> [--seed N] [--out file.npy]``: write a 2D-agent dataset."""
    from tglean_rs.worlds.mobile2d import DATASET_NAMES

    p = subparsers.add_parser(
        "generate", help="write an Experiment 1 (2D agent) dataset as .npy"
    )
    p.add_argument("set", choices=DATASET_NAMES, help="dataset name")
    p.add_argument("--seed", type=seed_int, default=0, help="seed of the gi_* sets (default 0)")
    p.add_argument("--out", default=None, help="output file (default 2dagent_<set>.npy)")
    p.set_defaults(func=_generate)


# ------------------------------------------------------------------------------------ train

def _sidecar(path: str, record: dict, side=None) -> str:
    """Writes ``record`` with the package version as JSON beside the results file ``path``
    (``side``, by default ``<stem>.json``, or ``<name>.meta.json`` when the file is itself
    .json), replaced whole as the results files are (a read-only one is refused)."""
    import json
    import platform

    import tglean_rs
    from tglean_rs.experiments.common import replacing

    side = side or _sidecar_path(path)
    doc = {"package_version": tglean_rs.__version__, "package_build": tglean_rs.__build__,
           "python": platform.python_version(), **record}
    with replacing(side) as fh:
        fh.write(json.dumps(doc, indent=2, default=str))
    return str(side)


def _output_dir(path):
    """``experiments.common.output_dir``: makes it, or names the file in the way."""
    from tglean_rs.experiments.common import output_dir

    return output_dir(path)


def _write_curve(path: str, curve: dict) -> None:
    """The learning curve as CSV: a file replaced whole (as the results files), or written
    into a device or pipe with one open (numpy's ``savetxt`` on a name opens it twice, which
    ends a pipe's reader at the first close)."""
    from pathlib import Path

    import numpy as np

    from tglean_rs.experiments.common import replacing

    layers = curve["kld"].shape[1]
    with (open(path, "w") if _special(path) else replacing(Path(path))) as fh:
        np.savetxt(fh, np.column_stack([curve["epoch"], curve["rec_err"], curve["kld"]]), delimiter=",",
                   header="epoch,rec_err," + ",".join(f"kld_layer{i + 1}" for i in range(layers)),
                   comments="", fmt=["%d"] + ["%.6e"] * (1 + layers))


def _special(path: str) -> bool:
    """``path`` names a device or a pipe (``/dev/stdout``, ``/dev/null``): written into, but with
    no record beside it (that would be a file in ``/dev``)."""
    return os.path.exists(path) and not os.path.isfile(path)


def _sidecar_path(path: str):
    """Where :func:`_sidecar` writes the record of the results file ``path``."""
    from pathlib import Path

    p = Path(path)
    side = p.with_suffix(".json")
    return side if side != p else p.with_name(p.name + ".meta.json")


def _data_file(spec: str) -> Optional[str]:
    """The file ``--data spec`` names, or None when it names a dataset. A dataset's name wins
    over a directory of that name; a file of that name is ambiguous (an error: write ``./name``
    for the file)."""
    from pathlib import Path

    from tglean_rs.worlds import mobile2d

    if spec in mobile2d.DATASET_NAMES:
        if Path(spec).is_file():
            raise ValueError(f"--data {spec}: both a dataset name and a file here; write ./{spec} for the file")
        return None
    if not Path(spec).exists() and not Path(spec).suffix and os.sep not in spec and "/" not in spec:
        raise ValueError(f"--data {spec}: neither a dataset (known: {', '.join(mobile2d.DATASET_NAMES)}) "
                         "nor a file")
    return spec


def _load_data(spec: str):
    from tglean_rs.worlds import mobile2d

    path = _data_file(spec)
    if path is None:
        return mobile2d.dataset(spec)
    return _load_npy(path)


def _check_outputs(outputs: Dict[str, Optional[str]], inputs: Dict[str, Optional[str]],
                   allowed: Sequence[Tuple[str, str]] = ()) -> Optional[str]:
    """Why a command would overwrite one of its inputs or write two outputs to one file (the
    same path, or the same file through a link), else None. ``allowed``: (output, input) pairs
    that may be the same file (``train --out`` over ``--resume``)."""
    def same(a: str, b: str) -> bool:
        if os.path.realpath(a) == os.path.realpath(b):
            return True
        return os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b)

    named = [(k, v, True) for k, v in outputs.items() if v] + [(k, v, False) for k, v in inputs.items() if v]
    for i, (role, path, _) in enumerate(named):
        for other, opath, is_out in named[:i]:
            if is_out and (other, role) not in allowed and same(path, opath):
                verb = "is also" if role in outputs else "would overwrite"
                return f"{other} {opath} {verb} {role} {path}: give each file its own name"
    return None


def _load_npy(path: str):
    """A numeric array from a .npy file; a file numpy cannot read (empty, truncated, not .npy,
    pickled objects) is a ValueError naming it (OSError for a missing one)."""
    import pickle

    import numpy as np

    try:
        data = np.load(path, allow_pickle=False)
    except (EOFError, ValueError, pickle.UnpicklingError) as err:
        raise ValueError(f"{path}: not a readable .npy array ({err or type(err).__name__})") from None
    if not isinstance(data, np.ndarray):  # an .npz archive
        raise ValueError(f"{path}: an .npz archive, want one .npy array")
    if data.dtype.kind not in "iuf":  # complex, bool, strings: numpy would cast or warn
        raise ValueError(f"{path}: want an array of real numbers, got dtype {data.dtype}")
    return data


def _load_lengths(spec: str) -> List[int]:
    """Sequence lengths from a comma-separated list (``40,45,38``) or a file of whole numbers: a
    .npy array, or text with the numbers separated by commas, spaces or lines (``#`` comments)."""
    import re
    from pathlib import Path

    import numpy as np

    what = f"--lengths {spec!r}"
    number = r"\s*[-+]?\d+(\.\d*)?([eE][-+]?\d+)?\s*"
    if not spec.strip():
        raise ValueError(f"{what} is empty: give one length per sequence (e.g. 50,40,45) or a file of them")
    if re.fullmatch(f"{number}(,{number})*,?\\s*", spec):
        values = [float(v) for v in spec.split(",") if v.strip()]
    elif Path(spec).is_file():
        try:
            if spec.lower().endswith(".npy"):
                values = _load_npy(spec).ravel().tolist()
            else:
                text = Path(spec).read_text()
                tokens = re.sub(r"#.*", " ", text).replace(",", " ").split()
                values = []
                for tok in tokens:
                    try:
                        values.append(float(tok))
                    except ValueError:
                        raise ValueError(f"{tok!r} is not a number") from None
        except (ValueError, UnicodeDecodeError) as err:
            raise ValueError(f"{what}: {err}") from None
    elif Path(spec).suffix or "/" in spec or os.sep in spec:
        raise FileNotFoundError(f"{what}: no such file")
    else:
        raise ValueError(f"{what}: not a comma-separated list of whole numbers, nor a file")
    bad = [v for v in values if not (np.isfinite(v) and v == round(v))]
    if bad:
        raise ValueError(f"{what}: want whole numbers, got {bad[0]}")
    return [int(v) for v in values]


def _train(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    import numpy as np

    from tglean_rs import Network, NetworkConfig

    if args.resume and (args.config or args.seed is not None):
        print("tglean: error: --config and --seed do not apply with --resume (the checkpoint holds its "
              "network, settings and seed)", file=sys.stderr)
        return 2
    clash = _check_outputs(
        {"--out": args.out, "--curve": args.curve,
         "--curve's record": str(_sidecar_path(args.curve)) if args.curve and not _special(args.curve) else None},
        {"--data": _data_file(args.data), "--resume": args.resume, "--config": args.config,
         "--lengths": args.lengths if args.lengths and os.path.isfile(args.lengths) else None},
        allowed=[("--out", "--resume")])
    if clash:
        print(f"tglean: error: {clash}", file=sys.stderr)
        return 2
    cfg = NetworkConfig.from_toml(args.config) if args.config else NetworkConfig.experiment1()
    data = _load_data(args.data)
    lengths = _load_lengths(args.lengths) if args.lengths is not None else None
    net = Network.load(args.resume) if args.resume else Network(cfg, seed=args.seed or 0)
    if lengths is None and args.resume:
        lengths = net.trained_lengths  # the checkpoint's (None: sequences of equal length)
    epochs = args.epochs
    if args.until is not None:
        if args.epochs is not None:
            print("tglean: error: give --epochs (how many more) or --until (up to which epoch), not both",
                  file=sys.stderr)
            return 2
        if args.until <= net.epoch:
            same = args.resume and Path(args.out).exists() and Path(args.out).samefile(args.resume)
            if not same:
                _output_dir(Path(args.out).parent)
                net.save(args.out)
            print(f"nothing to train: the network is at epoch {net.epoch}, at or past --until {args.until}; "
                  + (f"{args.out} is left as it is" if same else f"wrote it to {args.out} as it is"))
            return 0
        epochs = args.until - net.epoch
    save_every = args.save_every
    if save_every is None:
        save_every = net.config.train["save_every"] or 1000
    for f in (args.out, args.curve):  # made before the epochs, not found missing after them
        if f and Path(f).is_dir():
            print(f"tglean: error: {f} is a directory (give the file to write)", file=sys.stderr)
            return 2
        if f:
            _output_dir(Path(f).parent)
    if args.curve and not _special(args.curve):  # a read-only curve file found now, not after the epochs
        from tglean_rs.experiments.common import check_replaceable

        check_replaceable(Path(args.curve))
    from tglean_rs import NonFiniteError

    t0 = time.perf_counter()
    interrupted, diverged = False, None
    # a stopped run's exception carries the epochs that ran (one raised before the first epoch
    # has none), and the core has written the checkpoint of the state it kept
    none_ran = {"epoch": [], "rec_err": [], "kld": np.zeros((0, 1))}
    try:
        curve = net.train(data, epochs=epochs, progress=not args.quiet, checkpoint=args.out,
                          save_every=save_every, lengths=lengths)
    except KeyboardInterrupt as stop:
        curve, interrupted = getattr(stop, "curve", None) or none_ran, True
    except (NonFiniteError, OSError) as stop:
        if not hasattr(stop, "curve"):
            raise  # bad data, a checkpoint path refused before the first epoch
        curve, diverged = stop.curve, stop
    dt = time.perf_counter() - t0
    if not interrupted and diverged is None:
        net.save(args.out)
    n = len(curve["rec_err"])
    final = f"final rec_err {curve['rec_err'][-1]:.3e}" if n else "no epochs run"
    failed = isinstance(diverged, OSError)  # its checkpoint could not be written
    rescue = _rescue(net, args.out) if failed else None
    what = ("interrupted (Ctrl-C) after" if interrupted else "stopped (checkpoint not written) after" if failed
            else "diverged after" if diverged else "trained")
    wrote = f"; wrote {args.out}" if (not interrupted or n) and not failed else ""  # the core saved what it ran
    print(f"{what} {n} epochs on {args.data} {tuple(data.shape)} in {dt:.1f} s "
          f"({1e3 * dt / max(n, 1):.2f} ms/epoch; now at epoch {net.epoch}); {final}{wrote}")
    if args.curve:
        _write_curve(args.curve, curve)
        record = {"command": "train", "data": args.data, "checkpoint": args.out, "resume": args.resume,
                  "seed": net.seed, "epochs_run": n, "lengths": lengths, "network_config": net.config.to_toml(),
                  "seconds": round(dt, 3), "interrupted": interrupted,
                  "diverged": str(diverged) if diverged and not failed else None,
                  "checkpoint_error": str(diverged) if failed else None}
        if _special(args.curve):
            print(f"wrote {args.curve} (no record beside a device or pipe)")
        else:
            print(f"wrote {args.curve} and {_sidecar(args.curve, record)}")
    if diverged is not None:
        print(f"tglean: error: {diverged}", file=sys.stderr)
        if failed:
            print(f"tglean: the trained state (epoch {net.epoch}) is in {rescue}" if rescue else
                  "tglean: the trained state could not be saved anywhere", file=sys.stderr)
        return 2
    return 130 if interrupted else 0


def _rescue(net, out: str) -> Optional[str]:
    """Saves ``net`` in the temporary directory when its checkpoint ``out`` could not be
    written (a full disk, a directory gone): the trained epochs are not lost with the process.
    Returns the path, or None when that fails too."""
    import tempfile
    from pathlib import Path

    path = Path(tempfile.gettempdir()) / f"{Path(out).stem}.rescue-{os.getpid()}.tgl"
    try:
        net.save(path)
    except OSError:
        return None
    return str(path)


def add_train(subparsers: argparse._SubParsersAction) -> None:
    """``tglean train --data a [--config net.toml] [--epochs N] [--seed S] --out net.tgl``."""
    p = subparsers.add_parser("train", help="train a network (config from a TOML file, default Experiment 1)")
    p.add_argument("--data", required=True, help="dataset name (a, ar, lr, lr2, lr4, lr8) or a .npy file")
    p.add_argument("--config", default=None, help="network config TOML (default: NetworkConfig.experiment1())")
    p.add_argument("--epochs", type=positive_int, default=None,
                   help="epochs to run (default: the config's train.epochs, 100,000 for Experiment 1); "
                        "with --resume, on top of the checkpoint's")
    p.add_argument("--until", type=nonnegative_int, default=None, metavar="EPOCH",
                   help="instead of --epochs: train until the network's epoch count is EPOCH "
                        "(with --resume, the epochs still to run)")
    p.add_argument("--seed", type=seed_int, default=None,
                   help="seed of the initial weights and the noise (default 0; not with --resume)")
    p.add_argument("--out", required=True, help="checkpoint to write")
    p.add_argument("--resume", default=None,
                   help="continue training this checkpoint (its network, settings and seed; --out may be the same file)")
    p.add_argument("--save-every", type=nonnegative_int, default=None,
                   help="periodic checkpoint every N epochs (0: only at the end; default: the config's "
                        "train.save_every, or 1000 when it is 0)")
    p.add_argument("--curve", default=None, help="write the learning curve CSV here")
    p.add_argument("--lengths", default=None, metavar="LIST_OR_FILE",
                   help="each sequence's length (comma-separated, or a .npy / text file of ints) for data "
                        "padded to a common length; the rows after an end may be NaN (default with --resume: "
                        "the checkpoint's)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_train)


# ------------------------------------------------------------------------------- plan / infer

CATEGORIES = {"reach": 1.0, "cw": 0.0, "ccw": -1.0}


def _network(spec: Optional[str]):
    from tglean_rs.experiments import common

    return common.load_shipped("exp1b") if spec is None else common.load_network(spec)


def _not_2d(net, command: str) -> bool:
    """Whether ``net`` lacks the 2D agent's 5-dim layout (and says so: ``plan`` and ``infer``
    are the 2D agent's commands)."""
    if net.config.dims == 5:
        return False
    print(f"tglean: error: tglean {command} is for the 2D agent's 5-dim networks; this one has "
          f"{net.config.dims} dims (the humanoid's: tglean exp2a / exp2b)", file=sys.stderr)
    return True


def _plan(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    import numpy as np

    from tglean_rs import Planner, run_episode
    from tglean_rs.experiments import common, figures
    from tglean_rs.worlds import Mobile2D

    net = _network(args.network)
    if _not_2d(net, "plan"):
        return 2
    _output_dir(args.out)  # before the episode, not found unwritable after it
    cat = CATEGORIES[args.category]
    gx = args.goal_x if cat == 1.0 else 0.0
    planner = Planner(net, iterations=args.iterations, seed=args.seed, ttm=args.ttm, samples=args.samples,
                      commit=args.commit, smooth=args.smooth, calibrated_decode=args.calibrated)
    steps = args.steps if args.steps is not None else (70 if cat == 1.0 else 69)
    # cycling has no distal step, and TTM's plans fire the rule early
    stop = args.stop if args.stop is not None else (cat == 1.0 and args.ttm == 0)
    res = common.Results(Path(args.out), f"plan_{args.category}", {
        "command": "plan", "network": args.network or "exp1b (shipped)", "category": args.category, "goal_x": gx,
        "iterations": args.iterations, "samples": args.samples, "commit": args.commit, "ttm": args.ttm,
        "smooth": args.smooth, "calibrated_decode": args.calibrated, "max_steps": steps, "stop_rule": stop,
        "seed": args.seed, "network_epoch": net.epoch})
    t0 = time.perf_counter()
    ep = run_episode(planner, Mobile2D(), goal=(gx, cat), max_steps=steps, stop=stop)
    dt = time.perf_counter() - t0
    fp = ep.final_position
    msg = f"{args.category}: {len(ep.results)} steps in {dt:.1f} s, final position ({fp[0]:.4f}, {fp[1]:.4f})"
    err = float("nan")
    if cat == 1.0:
        err = float(np.hypot(fp[0] - gx, fp[1] - 0.9))
        msg += f", error to ({gx:.4f}, 0.9) {err:.4f} (NRMSD {err / 0.6:.5f})"
    rule = "on" if stop else "off"
    print(f"{msg}, stop rule {rule}: {'fired' if ep.stopped else 'did not fire'}")
    for i, ((x, y), r) in enumerate(zip(ep.positions, ep.results)):
        res.add(step=i + 1, x=x, y=y, goal_x=r.goal_x, category=r.category, distal_step=r.distal_step,
                free_energy=r.free_energy)
    res.summary = {"calls": len(ep.results), "final_position": fp, "stop_rule_fired": ep.stopped,
                   "ended_by_stop_rule": bool(ep.stopped and stop)}
    if cat == 1.0:
        res.summary.update(error=err, nrmsd=err / 0.6)
    res.time("episode_seconds", dt)
    png = res.file(res.out / f"plan_{args.category}.png")
    figures.episode_frame(ep.positions, ep.results, len(ep.results) - 1, (gx, cat), path=str(png))
    if args.gif:
        from tglean_rs.experiments import animate

        files = animate.write_gif(animate.episode_frames(ep.positions, ep.results, (gx, cat), every=2),
                                  res.out / f"plan_{args.category}.gif")
        for f in files:
            res.file(f)
    print(f"wrote {png}, {res.name}.csv (per call) and {res.finish()} (config, seed, version)")
    return 0


def add_plan(subparsers: argparse._SubParsersAction) -> None:
    """``tglean plan [--network net.tgl] --category reach --goal-x 0.35``: a closed-loop episode."""
    p = subparsers.add_parser("plan", help="plan and execute one goal in the 2D world")
    p.add_argument("--network", default=None, help="checkpoint (.tgl), LibPvrnn directory, or 1b/1a (shipped; default 1b)")
    p.add_argument("--category", choices=sorted(CATEGORIES), default="reach")
    p.add_argument("--goal-x", type=arena_x, default=0.35,
                   help="goal x of a reach (on y = 0.9), in [0, 1]; the teaching goals span 0.2-0.8; "
                        "unused by cw/ccw")
    p.add_argument("--iterations", type=positive_int, default=500)
    p.add_argument("--samples", type=positive_int, default=1,
                   help="plan samples in the first call (committed: its best is executed throughout and "
                        "optimised alone from the second call; see --commit)")
    p.add_argument("--commit", action=argparse.BooleanOptionalAction, default=True,
                   help="with --samples > 1: execute the first call's best throughout and optimise only it "
                        "from the second call (default); --no-commit: every call optimises all, executes its best")
    p.add_argument("--ttm", type=float, default=0.0, help="travel-time minimisation weight k (paper: 0.1)")
    p.add_argument("--smooth", action="store_true",
                   help="execute the smoothed plan (the reference scripts' blend of the last 3 plans; exp1b's "
                        "default)")
    p.add_argument("--calibrated-decode", dest="calibrated", action="store_true",
                   help="decode plans through the inverse of the softmax expectation's bias towards the centre")
    p.add_argument("--steps", type=positive_int, default=None, help="max calls (default 70 reach, 69 cycling)")
    p.add_argument("--stop", action=argparse.BooleanOptionalAction, default=None,
                   help="end the episode when the stop rule fires (default: on for a reach without --ttm; "
                        "off for cw/ccw, which have no distal step, and with --ttm, whose plans fire it early)")
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--out", default="tglean_plan")
    p.add_argument("--gif", action="store_true", help="also write an animation")
    p.set_defaults(func=_plan)


def _infer(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    import numpy as np

    from tglean_rs import GoalInferencer
    from tglean_rs.experiments import common, figures
    from tglean_rs.worlds import mobile2d

    net = _network(args.network)
    if _not_2d(net, "infer"):
        return 2
    _output_dir(args.out)  # before the inference, not found unwritable after it
    data = _load_npy(args.data) if args.data else mobile2d.dataset(args.set, args.data_seed)
    if data.ndim not in (2, 3) or data.shape[-2] == 0 or data.shape[-1] < 2:
        print(f"tglean: error: --data {args.data}: shape {data.shape}, want (steps, >=2) or (n, steps, >=2) "
              "with at least one step", file=sys.stderr)
        return 2
    if data.ndim == 3 and not args.index < len(data):
        which = f"(0-{len(data) - 1})" if len(data) else "(none to infer)"
        print(f"tglean: error: --index {args.index}: the set has {len(data)} trajectories {which}",
              file=sys.stderr)
        return 2
    seq = data[args.index] if data.ndim == 3 else data
    res = common.Results(Path(args.out), "infer", {
        "command": "infer", "network": args.network or "exp1b (shipped)",
        "data": args.data or f"{args.set} (seed {args.data_seed})", "index": args.index,
        "iterations": args.iterations, "samples": args.samples, "restarts": args.restarts, "seed": args.seed,
        "network_epoch": net.epoch})
    t0 = time.perf_counter()
    inferencer = GoalInferencer(net, iterations=args.iterations, seed=args.seed, samples=args.samples,
                                restarts=args.restarts)

    def show(r):  # as the steps come (progress)
        if (r.current - 1) % args.every == 0:
            print(f"  step {r.current:3d}: {r.category:5s} ({r.category_confidence:.2f}) goal x {r.goal_x:.4f}  "
                  f"F {r.free_energy:.4f}", flush=True)

    results = inferencer.run(np.ascontiguousarray(seq[:, :2]), callback=show)
    dt = time.perf_counter() - t0
    last = results[-1]
    truth = ""
    if seq.shape[1] >= 4:
        truth = f" (observed goal: category {seq[-1, 3]:+.0f}, x {seq[-1, 2]:.4f})"
    print(f"inferred after {len(results)} steps in {dt:.1f} s: {last.category} (confidence "
          f"{last.category_confidence:.2f}), goal x {last.goal_x:.4f}{truth}")
    for r in results:
        res.add(step=r.current, category=r.category, category_confidence=r.category_confidence, goal_x=r.goal_x,
                free_energy=r.free_energy, evidence_fe=r.evidence_fe, expected_fe=r.expected_fe)
    res.summary = {"steps": len(results), "category": last.category, "goal_x": last.goal_x}
    res.time("inference_seconds", dt)
    timeline, frame = res.file(res.out / "infer_timeline.png"), res.file(res.out / "infer_last.png")
    figures.inference_timeline(results, str(timeline), truth_x=seq[:, 2] if seq.shape[1] >= 3 else None)
    figures.episode_frame(mobile2d.from_polar(seq[:, :2]), results, len(results) - 1, None, observed_only=True,
                          path=str(frame))
    print(f"wrote {res.out}/infer_timeline.png, infer_last.png, infer.csv (per step) and {res.finish()} "
          "(config, seed, version)")
    return 0


def add_infer(subparsers: argparse._SubParsersAction) -> None:
    """``tglean infer [--network net.tgl] --set gi_reach --index 0``: online goal inference."""
    p = subparsers.add_parser("infer", help="infer the goal of an observed trajectory")
    p.add_argument("--network", default=None, help="checkpoint, LibPvrnn directory, or 1b (shipped, default)")
    p.add_argument("--set", default="gi_reach", choices=["gi_reach", "gi_cycle", "gi_composite", "gi_composite_long"])
    p.add_argument("--index", type=nonnegative_int, default=0, help="which trajectory of the set")
    p.add_argument("--data-seed", type=seed_int, default=0, help="seed of the generated set")
    p.add_argument("--data", default=None, help="a .npy (steps, >=2) or (n, steps, >=2) instead of --set")
    p.add_argument("--iterations", type=positive_int, default=500)
    p.add_argument("--samples", type=positive_int, default=1,
                   help="posterior samples per step, the lowest-free-energy one reported (exp1c: 8)")
    p.add_argument("--restarts", type=nonnegative_int, default=0,
                   help="samples restarted from A = 0 at each step, the previous step's worst (exp1c: 2)")
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--every", type=positive_int, default=5, help="print every N-th step")
    p.add_argument("--out", default="tglean_infer")
    p.set_defaults(func=_infer)


# ------------------------------------------------------------------------------ experiments

#: Options of ``tglean exp1`` that belong to one experiment although others take the same key.
OWNER = {"samples": "exp1d", "networks": "exp1d", "prior_init": "exp1d", "seeds": "exp1a", "cycles": "exp1b",
         "plan_samples": "exp1b", "commit": "exp1b"}


def _experiment(name: str):
    def run(args: argparse.Namespace) -> int:
        import importlib
        import time

        from pathlib import Path

        t0 = time.perf_counter()
        names = ["exp1a", "exp1b", "exp1c", "exp1d"] if name == "exp1" else [name]
        for n in names:
            mod = importlib.import_module(f"tglean_rs.experiments.{n}")
            kw = {}
            for k in ("epochs", "iterations", "seeds", "goals", "samples", "networks", "cycles", "smooth", "calibrated",
                      "restarts", "seed_base", "prior_init", "plan_samples", "commit"):
                v = getattr(args, k, None)
                if name == "exp1" and OWNER.get(k, n) != n:
                    continue  # `tglean exp1 --samples` is 1D's, not 1C's too
                if v is not None and k in (mod.FULL if hasattr(mod, "FULL") else {}):
                    kw[k] = v
            if getattr(args, "network", None) and n in ("exp1b", "exp1c", "exp1d"):
                kw["network"] = args.network
            if getattr(args, "cache", None) and n in ("exp1a", "exp1b", "exp1d"):
                kw["cache"] = Path(args.cache)
            out = Path(args.out) / n if name == "exp1" else Path(args.out)
            ts = time.perf_counter()
            mod.run(out, quick=args.quick, **kw)
            print(f"{n}: done in {time.perf_counter() - ts:.1f} s, results in {out}", flush=True)
        if name == "exp1":
            print(f"Experiment 1 done in {time.perf_counter() - t0:.1f} s")
        return 0

    return run


def _add_experiment(subparsers: argparse._SubParsersAction, name: str, help_: str) -> None:
    p = subparsers.add_parser(name, help=help_)
    p.add_argument("--quick", action="store_true", help="reduced size (seconds; for tests)")
    p.add_argument("--out", default=f"results/{name}", help="output directory")
    if name != "exp1c":  # 1C trains nothing (the shipped 1B network, or --network)
        p.add_argument("--epochs", type=nonnegative_int, default=None,
                       help="training epochs per network (full default 100000, the paper's)")
    p.add_argument("--iterations", type=positive_int, default=None, help="planning iterations per step (full default 500)")
    if name in ("exp1a", "exp1"):
        p.add_argument("--seeds", type=positive_int, default=None, help="networks per dataset (1A)")
    if name in ("exp1a", "exp1b", "exp1"):
        p.add_argument("--goals", type=positive_int, default=None, help="untrained goals")
    if name in ("exp1b", "exp1"):
        p.add_argument("--cycles", type=positive_int, default=None, help="runs per cycling direction (1B)")
        p.add_argument("--plan-samples", dest="plan_samples", type=positive_int, default=None,
                       help="plan samples in an episode's first planning call; its best is executed throughout "
                            "and optimised alone after it (see --commit) (1B; default 1, the paper's protocol)")
        p.add_argument("--commit", action=argparse.BooleanOptionalAction, default=None,
                       help="with --plan-samples > 1: execute the sample that was best at an episode's first call "
                            "throughout, optimising only it from the second call (the default); --no-commit: each "
                            "call's best (1B)")
    if name in ("exp1d", "exp1"):
        p.add_argument("--samples", type=positive_int, default=None, help="plan samples per goal (1D)")
        p.add_argument("--networks", type=positive_int, default=None, help="networks (1D)")
    if name == "exp1c":
        p.add_argument("--samples", type=positive_int, default=None,
                       help="posterior samples per step, the best by free energy reported (1C, full default 8)")
        p.add_argument("--restarts", type=nonnegative_int, default=None,
                       help="samples restarted from A = 0 at each step, the previous step's worst (full default 2, "
                            "quick 1; 0 = all warm-started)")
        p.add_argument("--seed-base", dest="seed_base", type=seed_int, default=None,
                       help="the inferencer of trajectory k is seeded SEED_BASE + k (default 0)")
    if name in ("exp1a", "exp1b", "exp1"):
        p.add_argument("--smooth", action=argparse.BooleanOptionalAction, default=None,
                       help="execute the smoothed plan (the reference scripts' blend of the last 3 plans; "
                            "the default; --no-smooth for the raw plan)")
    if name in ("exp1a", "exp1b", "exp1c", "exp1"):
        p.add_argument("--calibrated-decode", dest="calibrated", action="store_true", default=None,
                       help="decode plans and inferred goals through the inverse of the softmax expectation's "
                            "bias towards the centre (Planner/GoalInferencer(calibrated_decode=True); 1A-1C; "
                            "1D classifies routes and is unaffected); default: the spec's expectation")
    if name == "exp1d":
        p.add_argument("--prior-init", dest="prior_init", action="store_true", default=None,
                       help="start each plan's posterior on a path of the network's prior instead of A = 0")
    if name in ("exp1b", "exp1c"):
        p.add_argument("--network", default=None, help="use this checkpoint instead of training (1C default: shipped 1B)")
    if name == "exp1d":
        p.add_argument("--network", nargs="+", default=None, metavar="CHECKPOINT",
                       help="run the protocol on these checkpoints (.tgl files or directories of the authors' "
                            "library) instead of training --networks networks on ar")
    if name in ("exp1a", "exp1b", "exp1d", "exp1"):
        p.add_argument("--cache", default=None, help="directory of trained networks to reuse/save")
    p.set_defaults(func=_experiment(name))


def add_experiments(subparsers: argparse._SubParsersAction) -> None:
    """``tglean exp1a|exp1b|exp1c|exp1d|exp1 [--quick] [--out DIR]``."""
    _add_experiment(subparsers, "exp1a", "Experiment 1A: generalisation vs number of training goals (Fig. 8)")
    _add_experiment(subparsers, "exp1b", "Experiment 1B: reaching and cycling NRMSD (Table 2, Fig. 10)")
    _add_experiment(subparsers, "exp1c", "Experiment 1C: goal inference (Figs. 12-14)")
    _add_experiment(subparsers, "exp1d", "Experiment 1D: travel-time minimisation (Fig. 17)")
    _add_experiment(subparsers, "exp1", "all of Experiment 1 (1A-1D), timed")
    for name, help_ in EXP2.items():  # listed for --help; main() hands their arguments on
        subparsers.add_parser(name, help=help_ + " [--quick] (see tglean %s --help)" % name)


# ------------------------------------------------------------------------------ bench / demo

def _bench(args: argparse.Namespace) -> int:
    import runpy
    import time
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "benches" / "bench.py"
    rest = args.rest[1:] if args.rest[:1] == ["--"] else args.rest
    if script.exists() and not args.builtin:
        if args.epochs is not None or args.iterations is not None:
            print("tglean: error: --epochs and --iterations are the built-in timing's (--builtin); "
                  "benches/bench.py takes its own options after --, e.g. tglean bench -- --repeats 7",
                  file=sys.stderr)
            return 2
        sys.argv = [str(script)] + rest
        runpy.run_path(str(script), run_name="__main__")
        return 0
    from tglean_rs import Network, NetworkConfig, Planner
    from tglean_rs.worlds import Mobile2D, mobile2d

    data = mobile2d.dataset("a")
    net = Network(NetworkConfig.experiment1(), seed=0)
    if rest:
        print(f"tglean: error: the built-in timing takes no arguments after -- (got {' '.join(rest)})",
              file=sys.stderr)
        return 2
    epochs, iterations = args.epochs or 200, args.iterations or 200
    net.train(data, epochs=5)
    t0 = time.perf_counter()
    net.train(data, epochs=epochs)
    tr = (time.perf_counter() - t0) / epochs
    pl = Planner(net, iterations=iterations)
    obs = Mobile2D().observe()
    pl.step(obs, (0.35, 1.0))
    t0 = time.perf_counter()
    for _ in range(3):
        pl.step(obs, (0.35, 1.0))
    it = (time.perf_counter() - t0) / (3 * iterations)
    print(f"training (Experiment 1, dataset a, 27 x 70): {1e3 * tr:.2f} ms/epoch")
    print(f"planning (window 70, 1 sample): {1e3 * it:.3f} ms/iteration ({1e3 * it * 500:.0f} ms per 500-iteration step)")
    return 0


def add_bench(subparsers: argparse._SubParsersAction) -> None:
    """``tglean bench``: runs benches/bench.py when present (a source checkout), else a small
    built-in timing of training and planning."""
    p = subparsers.add_parser("bench", help="time training and planning")
    p.add_argument("--builtin", action="store_true", help="the built-in timing even when benches/bench.py exists")
    p.add_argument("--epochs", type=positive_int, default=None, help="the built-in timing's epochs (default 200)")
    p.add_argument("--iterations", type=positive_int, default=None,
                   help="the built-in timing's iterations per call (default 200)")
    p.add_argument("rest", nargs=argparse.REMAINDER,
                   help="after --: arguments for benches/bench.py (tglean bench -- --repeats 7)")
    p.set_defaults(func=_bench)


def _demo(args: argparse.Namespace) -> int:
    from pathlib import Path

    from tglean_rs.experiments import demo

    demo.run(Path(args.out), seed=args.seed, iterations=args.iterations, network=args.network)
    return 0


def add_demo(subparsers: argparse._SubParsersAction) -> None:
    """``tglean demo``: the shipped 1B network reaches, cycles both ways and infers a goal."""
    p = subparsers.add_parser("demo", help="plan, act and infer with the shipped network (under a minute)")
    p.add_argument("--out", default="tglean_demo")
    p.add_argument("--seed", type=seed_int, default=None, help="seed of the random untrained goal (default: random)")
    p.add_argument("--iterations", type=positive_int, default=300, help="planning iterations per step (paper: 500)")
    p.add_argument("--network", default=None,
                   help="instead of the shipped 1B network: a .tgl checkpoint, a directory of the authors' "
                        "library, or a shipped name (1b, 1a)")
    p.set_defaults(func=_demo)


#: Functions adding one subcommand each.
COMMANDS: List[Callable[[argparse._SubParsersAction], None]] = [
    add_generate, add_train, add_plan, add_infer, add_experiments, add_bench, add_demo,
]


def build_parser() -> argparse.ArgumentParser:
    import tglean_rs

    parser = argparse.ArgumentParser(prog="tglean", description="T-GLean tools")
    parser.add_argument("--version", action="version", version=f"tglean {tglean_rs.__version__} (build {tglean_rs.__build__})")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in COMMANDS:
        add(sub)
    return parser


#: Experiment 2 subcommands: their options are the scripts' own (``tglean exp2a --help``).
EXP2 = {"exp2a": "Experiment 2A: humanoid grasp-place and grasp-swing planning (simulated robot)",
        "exp2b": "Experiment 2B: humanoid goal inference from head angles"}
#: Subcommands that write figures or animations: they check for the plot extra before any work,
#: so that a run does not stop at its figures after minutes of planning.
DRAWS = ("plan", "infer", "demo", "exp1", "exp1a", "exp1b", "exp1c", "exp1d", *EXP2)


def _check_plot_extra(argv: List[str]) -> None:
    if argv and argv[0] in DRAWS and not {"-h", "--help"} & set(argv):
        from tglean_rs._extras import pyplot, require

        pyplot()
        require("PIL.Image")


def main(argv: Optional[List[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        _check_plot_extra(argv)
    except ModuleNotFoundError as err:
        print(f"tglean: error: {err}", file=sys.stderr)
        return 2
    if argv and argv[0] in EXP2:
        import importlib

        mod = importlib.import_module(f"tglean_rs.experiments.{argv[0]}")
        return _run(lambda: int(mod.main(argv[1:]) or 0))
    args = build_parser().parse_args(argv)
    if getattr(args, "out", None) == "":
        print("tglean: error: --out is empty (give a path; . for the current directory)", file=sys.stderr)
        return 2
    return _run(lambda: args.func(args))


def _run(job: Callable[[], int]) -> int:
    """Runs a subcommand: the core's errors, a missing extra and file errors end it with a line
    and exit code 2; Ctrl-C with a line and 130 (the shell's code for SIGINT)."""
    try:
        return job()
    except (ValueError, ModuleNotFoundError, OSError) as err:
        print(f"tglean: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tglean: interrupted (Ctrl-C); results already written are kept (their JSON says "
              "status: incomplete)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
