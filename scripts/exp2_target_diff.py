#!/usr/bin/env python3
"""Where a closed-loop 2A place trial departs from the teacher: prints, per control step, the
planner's motor targets minus the scripted teacher's for the same object and goal, and whether
the object is grasped.

Trial ``--trial`` of ``tglean exp2a --seed S`` (the same draws of goal and object position), for
``--steps`` control steps::

    python scripts/exp2_target_diff.py --network CKPT --scaling scaling.json --seed 0 --trial 0
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--network", default=None, help="checkpoint (default: the shipped network)")
    ap.add_argument("--scaling", default=None, help="scaling.json (default: the network's)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trial", type=int, default=0)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--from-step", type=int, default=24)
    a = ap.parse_args(argv)

    from tglean_rs.experiments import exp2a
    from tglean_rs.experiments import humanoid_loop as hl
    from tglean_rs.worlds import humanoid as hw

    net, _ = hl.load_network(a.network)
    sc = json.load(open(a.scaling)) if a.scaling else hl.scaling_for(a.network)
    lo, hi = np.asarray(sc["lo"]), np.asarray(sc["hi"])
    data = hl.teaching_data()
    starts = np.asarray(data["object_start"])
    g, xy = exp2a.place_draws(np.random.default_rng(a.seed + 2000), starts, a.trial + 1)[-1]
    teacher = hw.teach(xy, g)
    res = hl.run_closed_loop(exp2a._planner(net, 100, a.seed + a.trial), hw.Humanoid(xy, g), g, lo, hi,
                             steps=a.steps, settle_steps=0, target_offset=hl.squeeze_offset_from_data(data))
    print(f"object ({xy[0]:.3f}, {xy[1]:+.3f}) goal {g:+.3f} grasp events {res.grasp_events}")
    np.set_printoptions(precision=2, suppress=True, linewidth=200)
    for s in range(a.from_step, a.steps):
        print(s, res.targets[s] - teacher["targets"][s], "grasped" if res.grasped[s + 1] else "")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
