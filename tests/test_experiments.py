"""Every Experiment 1 script in its quick size, the CLI and the demo: outputs exist and are sane
(finite, in range, right shapes). The whole file runs in about two minutes on 2 cores."""

from __future__ import annotations

import csv
import json
import math
import os
import stat
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import tglean_rs
from tglean_rs import Network, NetworkConfig, __build__, __version__
from tglean_rs.experiments import common, exp1a, exp1b, exp1c, exp1d
from tglean_rs.worlds import mobile2d


def _json(path: Path) -> dict:
    doc = json.loads(path.read_text())
    assert doc["package_version"] == __version__ and doc["package_build"] == __build__
    assert doc["timing"]["total_seconds"] > 0
    assert "config" in doc
    for f in doc["files"]:
        assert (path.parent / f).exists(), f
    return doc


def _csv(path: Path) -> list:
    with open(path) as fh:
        return list(csv.DictReader(fh))


def _png(path: Path) -> None:
    from PIL import Image

    assert path.exists() and path.stat().st_size > 5000, path
    with Image.open(path) as im:
        assert im.width > 200 and im.height > 200


def _gif(path: Path, min_frames: int = 2) -> None:
    from PIL import Image

    assert path.exists()
    with Image.open(path) as im:
        assert im.n_frames >= min_frames


def test_shipped_checkpoints_load_and_are_small():
    import tglean_rs

    assert set(common.SHIPPED) == {"exp1b", "exp1a", "exp2"}
    for which, path in common.SHIPPED.items():
        assert path.exists(), path
        assert path.stat().st_size < 600_000, (path, path.stat().st_size)
        net = tglean_rs.shipped_network(which)
        assert net.epoch >= 1000, (which, net.epoch)
    with pytest.raises(ValueError, match="no shipped network 'exp9'; there are exp1a, exp1b, exp2"):
        tglean_rs.shipped_network("exp9")


def test_metrics():
    assert common.reach_nrmsd(np.array([[0.3, 0.9]]), [0.3]) == 0.0
    assert math.isclose(common.reach_nrmsd(np.array([[0.3, 0.96], [0.5, 0.9]]), [0.3, 0.5]),
                        math.sqrt(0.06 ** 2 / 2) / 0.6)
    data = common.mobile2d.dataset("a")
    r = common.dataset_ranges(data)
    assert r.shape == (2,) and np.all(r > 0)
    assert common.cycle_nrmsd(common.mobile2d.from_polar(data[26, :, :2]), data[26], r) < 1e-12
    g = common.untrained_goals(50, 3)
    assert np.all((g >= 0.2) & (g <= 0.8))
    assert np.min(np.abs(g[:, None] - (0.2 + 0.025 * np.arange(25))[None]), axis=1).min() >= 0.002
    assert exp1c.stable_from([False, True, False, True, True]) == 4
    assert exp1c.stable_from([True, False]) is None
    assert exp1c.segments(["cw", "cw", "ccw", "reach"]) == [(0, 2, "cw"), (2, 3, "ccw"), (3, 4, "reach")]


def test_exp1b_quick(tmp_path):
    s = exp1b.run(tmp_path, quick=True, quiet=True)
    doc = _json(tmp_path / "exp1b.json")
    rows = _csv(tmp_path / "exp1b.csv")
    assert len(rows) == 2 + 1 + 1
    for k in ("nrmsd_reaching", "nrmsd_cycling"):
        assert np.isfinite(s[k]) and 0 <= s[k] < 1.0, (k, s[k])
    # The shipped network reaches in the quick size too (60 iterations per step, not 500): at
    # least one of the two goals within 5 cm (the edge goal 0.770 can end blocked under the
    # obstacle with so few iterations; the full protocol reaches all ten).
    errors = [float(r["error"]) for r in rows if r["kind"] == "reach"]
    assert min(errors) < 0.05, errors
    for r in rows:
        assert 0 <= float(r["final_x"]) <= 1 and 0 <= float(r["final_y"]) <= 1
    for k in ("reach", "cw", "ccw"):
        _png(tmp_path / f"fig10_{k}.png")
    _gif(tmp_path / "exp1b_episodes.gif", 3)
    assert doc["summary"]["paper"]["reaching"] == 0.033241


def test_exp1b_plan_samples(tmp_path):
    """``--plan-samples B`` with ``--no-commit`` through exp1b; and a planner's sample counts per
    call, uncommitted (B every call) and committed (B, then its chosen one alone)."""
    s = exp1b.run(tmp_path, quick=True, quiet=True, animate=False, plan_samples=2, commit=False, goals=1,
                  cycles=1)
    cfg = _json(tmp_path / "exp1b.json")["config"]
    assert cfg["plan_samples"] == 2 and cfg["commit"] is False
    assert np.isfinite(s["nrmsd_reaching"]) and np.isfinite(s["nrmsd_cycling"])
    net = common.load_shipped("exp1b")
    ep = common.reach(net, 0.4, iterations=10, max_steps=3, samples=3, commit=False)
    assert [len(r.free_energies) for r in ep.results] == [3, 3, 3]
    ep = common.reach(net, 0.4, iterations=10, max_steps=3, samples=3)
    assert [len(r.free_energies) for r in ep.results] == [3, 1, 1]


def test_exp1a_quick(tmp_path):
    s = exp1a.run(tmp_path, quick=True, quiet=True)
    _json(tmp_path / "exp1a.json")
    table = _csv(tmp_path / "exp1a_table.csv")
    assert [r["dataset"] for r in table] == list(exp1a.DATASETS)
    assert [int(r["training_goals"]) for r in table] == [25, 13, 7, 4]
    trials = _csv(tmp_path / "exp1a.csv")
    assert len(trials) == 4
    for r in table:  # the table's figures are the trials' (pooled RMS / 0.6, mean FE)
        mine = [t for t in trials if t["dataset"] == r["dataset"]]
        fin = np.array([[float(t["final_x"]), float(t["final_y"])] for t in mine])
        want = common.reach_nrmsd(fin, [float(t["goal_x"]) for t in mine])
        assert np.isclose(float(r["nrmsd"]), want, rtol=1e-9), r
        assert np.isclose(float(r["residual_fe"]), np.mean([float(t["residual_fe"]) for t in mine]), rtol=1e-9)
    assert (tmp_path / "networks").is_dir() and len(list((tmp_path / "networks").glob("*.tgl"))) == 4
    _png(tmp_path / "fig8_generalisation.png")
    assert len(s["table"]) == 4


def test_exp1c_quick(tmp_path):
    s = exp1c.run(tmp_path, quick=True, quiet=True)
    _json(tmp_path / "exp1c.json")
    rows = _csv(tmp_path / "exp1c.csv")
    assert len(rows) == 12 + 12 + 40
    for r in rows:
        assert r["category"] in ("reach", "cw", "ccw")
        assert 0 <= float(r["confidence"]) <= 1
        assert np.isfinite(float(r["goal_x"])) and np.isfinite(float(r["free_energy"]))
    assert set(s) == {"reach_left", "cw", "composite"}
    # after 12 observed steps of a reach the shipped network's guess is a reach
    assert s["reach_left"]["final_category"] == "reach"
    segs = s["composite"]["segments"]
    # the quick composite is its first 40 steps: the cw lap's start, one leg
    assert [(g["category"], g["start"], g["end"]) for g in segs] == [("cw", 1, 40)], segs
    assert all(0 <= seg["share_right"] <= 1 for seg in segs)
    assert s["composite"]["switches_recognised"] == all(exp1c.held(g["recognised_step"], g["end"]) for g in segs)
    _png(tmp_path / "fig14_composite.png")
    _png(tmp_path / "exp1c_timeline_cw.png")
    _gif(tmp_path / "exp1c_inference.gif", 3)


def test_exp1d_quick(tmp_path):
    s = exp1d.run(tmp_path, quick=True, quiet=True)
    _json(tmp_path / "exp1d.json")
    rows = _csv(tmp_path / "exp1d.csv")
    assert len(rows) == 4 * 2
    for r in rows:
        ps, pl, pn, pt = (float(r[k]) for k in ("p_short", "p_long", "p_none", "p_through"))
        assert 0 <= ps <= 1 and math.isclose(ps + pl + pn + pt, 1.0)
        # the side rule also counts the through plans on the goal's side as short
        assert ps - 1e-12 <= float(r["p_short_side_rule"]) <= ps + pt + 1e-12
        assert int(r["samples"]) == 16
        for b in (1, 2, 4, 8, 16):
            assert 0 <= float(r[f"p_short_best_of_{b}"]) <= 1
        assert math.isclose(float(r["p_short_best_of_1"]), ps)
        for k in ("marker_ahead_short", "marker_ahead_long"):
            assert r[k] == "" or 0 <= float(r[k]) <= 1
    assert np.asarray(s["p_short_with_ttm"]).shape == (4,)
    assert np.asarray(s["best_of"]["8"]["with_ttm_per_goal"]).shape == (4,)
    _png(tmp_path / "fig17_short_path.png")
    _png(tmp_path / "fig17_short_path_best_of_8.png")


def test_an_interrupted_figure_keeps_the_tables(tmp_path, monkeypatch):
    """Ctrl-C (or any failure) while the figures are drawn leaves the run's tables on disk and
    names the failure in the JSON; the interrupt goes on to the caller."""
    from tglean_rs.experiments import figures

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt("drawing")

    monkeypatch.setattr(figures, "short_path_probabilities", interrupted)
    with pytest.raises(KeyboardInterrupt):
        exp1d.run(tmp_path, quick=True, quiet=True)
    assert len(_csv(tmp_path / "exp1d.csv")) == 4 * 2
    doc = json.loads((tmp_path / "exp1d.json").read_text())
    assert doc["summary"]["figures_error"] == "KeyboardInterrupt: drawing"
    assert np.asarray(doc["summary"]["p_short_with_ttm"]).shape == (4,)
    assert not (tmp_path / "fig17_short_path.png").exists()
    assert all((tmp_path / f).exists() for f in doc["files"]), "only the figures drawn are listed"


def test_marker_lead_counts_rows_from_the_marker_peak_to_the_arrival():
    # a straight path from the start to (0.35, 0.9) in 41 rows, the marker peaking at row 12
    xy = np.column_stack([np.linspace(0.5, 0.35, 41), np.linspace(0.1, 0.9, 41)])
    plan = np.zeros((41, 5))
    plan[:, :2] = mobile2d.to_polar(xy)
    plan[12, 4] = 0.8
    arrival = int(np.argmax(np.hypot(xy[:, 0] - 0.35, xy[:, 1] - 0.9) < exp1d.ARRIVAL_RADIUS))
    assert exp1d.marker_lead(plan, 0.35) == arrival - 12 > exp1d.AHEAD_ROWS
    plan[12, 4], plan[arrival, 4] = 0.0, 0.8
    assert exp1d.marker_lead(plan, 0.35) == 0
    assert exp1d.marker_lead(plan, 0.7) is None  # never within the radius of x = 0.7
    cls = np.array(["short", "long", "short", "long"])
    assert exp1d.share_ahead([9, 0, None, 1], cls, "short") == 1.0
    assert exp1d.share_ahead([9, 0, None, 1], cls, "long") == 0.0
    assert exp1d.share_ahead([None, 0, None, 1], cls, "short") is None


def test_exp1d_on_given_checkpoints(tmp_path, reference_dir):
    """``tglean exp1d --network ...``: the protocol on the authors' network, no training."""
    from tglean_rs.cli import main

    authors = str(reference_dir / "parameters")
    assert main(["exp1d", "--quick", "--out", str(tmp_path), "--network", authors]) == 0
    doc = _json(tmp_path / "exp1d.json")
    assert doc["config"]["networks_given"] == [authors]
    rows = _csv(tmp_path / "exp1d.csv")
    assert len(rows) == 4 * 2 and {r["network"] for r in rows} == {authors}
    # where the plans put the marker: the authors' plans reach the goal even at the quick size,
    # so the shares are there (a cell without arriving plans of a route leaves it empty)
    ahead = [float(r[k]) for r in rows for k in ("marker_ahead_short", "marker_ahead_long") if r[k] != ""]
    assert len(ahead) >= 8 and all(0 <= v <= 1 for v in ahead)
    assert not (tmp_path / "networks").exists()  # nothing trained or cached
    with pytest.raises(FileNotFoundError, match="no-such.tgl"):
        common.load_network(tmp_path / "no-such.tgl")


def test_cli_names_a_missing_checkpoint(tmp_path, capsys):
    from tglean_rs.cli import main

    missing = str(tmp_path / "no-such.tgl")
    for cmd in (["exp1d", "--quick", "--network", missing], ["exp1b", "--quick", "--network", missing],
                ["plan", "--network", missing]):
        assert main(cmd + ["--out", str(tmp_path / "o")]) == 2, cmd
        assert f"network {missing}: no such file" in capsys.readouterr().err, cmd


def test_cli_refuses_bad_numbers_in_one_line(tmp_path, capsys):
    from tglean_rs.cli import main

    out = ["--out", str(tmp_path / "o")]
    for cmd, says in ((["train", "--data", "a", "--epochs", "0"], "--epochs: 0 must be >= 1"),
                      (["train", "--data", "a", "--epochs", "-5"], "--epochs: -5 must be >= 1"),
                      (["train", "--data", "a", "--seed", "-1"], "--seed: -1 must be >= 0"),
                      (["plan", "--steps", "0"], "--steps: 0 must be >= 1"),
                      (["plan", "--goal-x", "5"], "--goal-x: 5.0 is outside the arena's x range [0, 1]"),
                      (["infer", "--iterations", "-1"], "--iterations: -1 must be >= 1"),
                      (["exp1b", "--quick", "--plan-samples", "0"], "--plan-samples: 0 must be >= 1"),
                      (["exp2a", "--quick", "--iterations", "0"], "--iterations: 0 must be >= 1"),
                      (["generate", "a", "--seed", str(2**64)], "--seed: 18446744073709551616 is more than a seed"),
                      (["exp1c", "--quick", "--seed-base", str(2**64)], "--seed-base: 18446744073709551616 is more"),
                      (["exp2b", "--quick", "--data-seed", str(2**64)], "--data-seed: 18446744073709551616 is more")):
        with pytest.raises(SystemExit) as stop:
            main(cmd + out)
        assert stop.value.code == 2, cmd
        assert says in capsys.readouterr().err, cmd
    # a seed that fits, whose run would seed past 64 bits: the option named, no results begun
    assert main(["exp1c", "--quick", "--seed-base", str(2**64 - 1), "--out", str(tmp_path / "c")]) == 2
    assert "seed_base = 18446744073709551615: this run seeds" in capsys.readouterr().err
    assert not (tmp_path / "c" / "exp1c.json").exists()
    assert main(["infer", "--index", "99"] + out) == 2
    assert "--index 99: the set has 2 trajectories (0-1)" in capsys.readouterr().err
    assert main(["train", "--data", "a", "--resume", "x.tgl", "--seed", "3", "--out", "y.tgl"]) == 2
    assert "--config and --seed do not apply with --resume" in capsys.readouterr().err


def test_ctrl_c_ends_parallel_jobs_on_worker_threads():
    """Worker threads get no signals: common.parallel asks their calls to stop. Three jobs of
    10^9 epochs (training) and of 10^7 iterations (planning) on 2 workers end within seconds."""
    import textwrap

    from conftest import run_interrupted

    script = textwrap.dedent(
        """
        import signal, time
        signal.signal(signal.SIGINT, signal.default_int_handler)
        import numpy as np, tglean_rs
        from tglean_rs.experiments import common
        net = tglean_rs.shipped_network("exp1b")
        def train(seed):
            n = tglean_rs.Network(tglean_rs.NetworkConfig.experiment1(), seed=seed)
            n.train(np.zeros((4, 30, 5)), epochs=10**9)
        def plan(seed):
            tglean_rs.Planner(net, iterations=10**7, seed=seed).step([-0.6747, 0.6403], [0.35, 1.0])
        def episode(seed):  # many short calls, as an experiment's episode makes
            p = tglean_rs.Planner(net, iterations=20, seed=seed)
            for _ in range(10**6):
                p.reset() if p.observed > 30 else p.step([-0.6747, 0.6403], [0.35, 1.0])
        print("ready", flush=True)
        for what, fn in (("train", train), ("plan", plan), ("episode", episode)):
            t0 = time.perf_counter()
            try:
                common.parallel(fn, [(s,) for s in range(3)], n=2)
            except KeyboardInterrupt:
                print(what, "stopped after", round(time.perf_counter() - t0, 2), flush=True)
            signal.signal(signal.SIGINT, signal.default_int_handler)
            if what != "episode":
                print("ready", flush=True)
        """
    )
    code, out, err = run_interrupted(script, after=1.0, again=1.0, third=1.0)
    lines = out.decode().splitlines()
    assert code == 0 and len(lines) == 5, (out, err)
    for line, what in ((lines[0], "train"), (lines[2], "plan"), (lines[4], "episode")):
        assert line.startswith(f"{what} stopped after") and float(line.split()[-1]) < 5.0, lines


def test_exp1c_counts_a_leg_recognised_only_when_it_holds_five_steps():
    # the composite's ccw leg ends at step 134
    assert exp1c.held(130, 134) and not exp1c.held(131, 134) and not exp1c.held(None, 134)
    assert exp1c.stable_from([False, True, True]) == 2 and exp1c.stable_from([True, False]) is None


def test_route_classification():
    from tglean_rs.worlds import mobile2d

    def polar(xy):  # positions -> (steps, 5) rows with bearing, distance as the classifier reads them
        rows = np.zeros((len(xy), 5))
        rows[:, :2] = mobile2d.to_polar(np.asarray(xy, dtype=np.float64))
        return rows

    data = mobile2d.dataset("ar")
    cls = exp1d.classify(data, 0.3)  # every teaching row against a left goal
    sides = [exp1d.route(p)[0] for p in data]
    assert set(sides) == {"left", "right"}
    # even rows go left, odd rows right (the dataset's alternation)
    assert all(s == ("left" if i % 2 == 0 else "right") for i, s in enumerate(sides))
    assert list(cls[:2]) == ["short", "long"]
    # a path into the obstacle passes it on no side, even when it ends on the goal's side; one
    # that only grazes its surface or a corner's outside does pass
    rows = np.array([[0.5, 0.1], [0.45, 0.4], [0.4, 0.6], [0.3, 0.9]])
    assert exp1d.route(polar(rows)) == ("left", True)  # the side rule: x < 0.5 at y 0.5
    assert list(exp1d.classify(polar(rows)[None], 0.3)) == ["through"]
    assert list(exp1d.classify(polar(rows)[None], 0.3, through=False)) == ["short"]
    assert not exp1d.enters_box(np.array([[0.30, 0.40], [0.35, 0.475], [0.30, 0.60]]))
    assert exp1d.enters_box(np.array([[0.36, 0.30], [0.36, 0.70]]))  # vertical, inside the x slab
    assert not exp1d.enters_box(np.array([[0.2, 0.5], [0.34, 0.5]]))  # horizontal, short of it
    assert exp1d.enters_box(np.array([[0.2, 0.5], [0.8, 0.5]]))  # straight across
    left = np.array([[0.5, 0.1], [0.3, 0.4], [0.3, 0.6], [0.3, 0.9]])
    assert list(exp1d.classify(np.stack([polar(rows), polar(left)]), 0.3)) == ["through", "short"]


def test_demo_runs(tmp_path):
    from tglean_rs.experiments import demo

    s = demo.run(tmp_path, seed=3, iterations=100, quiet=True, animate_every=4, cycle_steps=30)
    doc = _json(tmp_path / "demo.json")
    assert 0.2 <= s["goal_x"] <= 0.8
    for k in ("nrmsd_reach", "nrmsd_cw", "nrmsd_ccw"):
        assert np.isfinite(s[k]) and s[k] >= 0
    assert s["nrmsd_reach"] < 0.2
    assert s["inferred_category"] == "reach"
    for k in ("reach", "cw", "ccw", "inference"):
        _png(tmp_path / f"demo_{k}.png")
    _gif(tmp_path / "demo.gif", 4)
    assert doc["summary"]["reach_steps"] >= 5


def test_cli_results_record_config_seed_and_version(tmp_path):
    """plan, infer and train --curve write a JSON beside their results with the config, the
    seed and the package version."""
    import json

    from tglean_rs.cli import main

    assert main(["plan", "--iterations", "10", "--steps", "3", "--seed", "4", "--out", str(tmp_path)]) == 0
    assert main(["infer", "--iterations", "5", "--seed", "5", "--data", str(_short_reach(tmp_path)),
                 "--out", str(tmp_path)]) == 0
    curve = tmp_path / "curve.csv"
    assert main(["train", "--data", "lr8", "--epochs", "3", "--seed", "6", "--quiet", "--curve", str(curve),
                 "--out", str(tmp_path / "n.tgl")]) == 0
    for name, seed, rows in (("plan_reach", 4, 3), ("infer", 5, 6), ("curve", 6, 3)):
        doc = json.loads((tmp_path / f"{name}.json").read_text())
        assert doc["package_version"] == __version__ and doc["package_build"] == __build__, name
        assert (doc.get("config") or doc)["seed"] == seed, name
        assert len((tmp_path / f"{name}.csv").read_text().splitlines()) == rows + 1, name


def test_cli_names_an_unreadable_npy(tmp_path, capsys):
    from tglean_rs.cli import main

    empty = tmp_path / "z.npy"
    empty.write_bytes(b"")
    for argv in (["train", "--data", str(empty), "--out", str(tmp_path / "o.tgl"), "--epochs", "1"],
                 ["infer", "--data", str(empty), "--out", str(tmp_path / "inf")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert f"{empty}: not a readable .npy array" in err and "Traceback" not in err


def test_cli_train_that_diverges_writes_its_curve_and_fails(tmp_path, capsys):
    from tglean_rs import NetworkConfig
    from tglean_rs.cli import main

    cfg = tmp_path / "hot.toml"
    cfg.write_text(NetworkConfig.experiment1().to_toml().replace("lr = 0.001", "lr = 10.0"))
    curve = tmp_path / "c.csv"
    assert main(["train", "--data", "a", "--config", str(cfg), "--epochs", "20", "--quiet",
                 "--curve", str(curve), "--out", str(tmp_path / "n.tgl")]) == 2
    assert "diverged at epoch 2" in capsys.readouterr().err
    assert len(curve.read_text().splitlines()) == 2  # header + epoch 1
    assert json.loads((tmp_path / "c.json").read_text())["diverged"].startswith("training diverged")
    assert Network.load(tmp_path / "n.tgl").epoch == 1


def test_cli_train_never_writes_over_its_inputs(tmp_path, capsys, monkeypatch):
    """`--curve victim.npy` turned the training data into CSV, `--curve ck.tgl` destroyed the
    checkpoint being resumed, `--out data.npy` overwrote the data; all exited 0."""
    from tglean_rs.cli import main

    monkeypatch.chdir(tmp_path)
    np.save("victim.npy", mobile2d.dataset("lr8")[:, :10])
    assert main(["train", "--data", "victim.npy", "--epochs", "1", "--quiet", "--out", "res.tgl"]) == 0
    before = {f: open(f, "rb").read() for f in ("victim.npy", "res.tgl")}
    small = ["--epochs", "1", "--quiet"]
    for argv, says in [
        (["--data", "victim.npy", "--out", "n.tgl", "--curve", "victim.npy"], "--curve victim.npy would overwrite --data"),
        (["--data", "victim.npy", "--out", "victim.npy"], "--out victim.npy would overwrite --data"),
        (["--data", "victim.npy", "--out", "./sub/../victim.npy"], "would overwrite --data victim.npy"),
        (["--data", "victim.npy", "--resume", "res.tgl", "--out", "n.tgl", "--curve", "res.tgl"],
         "--curve res.tgl would overwrite --resume"),
        (["--data", "victim.npy", "--out", "n.tgl", "--curve", "n.tgl"], "--out n.tgl is also --curve n.tgl"),
        (["--data", "victim.npy", "--out", "n.json", "--curve", "n.csv"], "--out n.json is also --curve's record n.json"),
    ]:
        os.makedirs("sub", exist_ok=True)
        assert main(["train", *argv, *small]) == 2, argv
        assert says in capsys.readouterr().err, argv
        assert {f: open(f, "rb").read() for f in before} == before, argv
    os.symlink("victim.npy", "link.npy")  # the same file under another name
    assert main(["train", "--data", "link.npy", "--out", "victim.npy", *small]) == 2
    assert "would overwrite --data link.npy" in capsys.readouterr().err
    # resuming into the checkpoint itself is what --out may do
    assert main(["train", "--data", "victim.npy", "--resume", "res.tgl", "--out", "res.tgl", *small]) == 0
    assert Network.load("res.tgl").epoch == 2


def test_cli_dataset_names_and_files(tmp_path, capsys, monkeypatch):
    """A file named like a dataset was trained on silently, a directory so named was an
    errno; complex data trained with a numpy warning."""
    from tglean_rs.cli import main

    monkeypatch.chdir(tmp_path)
    os.mkdir("a")  # a results directory named like the dataset: the dataset is meant
    assert main(["train", "--data", "a", "--epochs", "1", "--quiet", "--out", "n.tgl"]) == 0
    np.save("lr.npy", np.zeros((2, 5, 5)))
    os.rename("lr.npy", "lr")
    assert main(["train", "--data", "lr", "--epochs", "1", "--quiet", "--out", "n.tgl"]) == 2
    assert "both a dataset name and a file here; write ./lr for the file" in capsys.readouterr().err
    np.save("c.npy", np.zeros((2, 5, 5), complex))
    for cmd in (["train", "--data", "c.npy", "--epochs", "1", "--quiet", "--out", "n.tgl"],
                ["infer", "--data", "c.npy", "--out", "o"]):
        assert main(cmd) == 2, cmd
        assert "want an array of real numbers, got dtype complex128" in capsys.readouterr().err, cmd
    assert main(["train", "--data", "lr3", "--epochs", "1", "--quiet", "--out", "n.tgl"]) == 2
    assert "--data lr3: neither a dataset (known: a, ar, lr" in capsys.readouterr().err


def test_a_checkpoint_that_cannot_be_written_stops_training_with_its_curve(tmp_path):
    """A periodic save that failed (its directory gone) raised with no curve, the epochs lost."""
    import shutil

    ck_dir = tmp_path / "ck"
    ck_dir.mkdir()
    net = Network(NetworkConfig.experiment1(), seed=0)
    gone = lambda epoch, rec, kld: shutil.rmtree(ck_dir) if epoch == 3 else None  # noqa: E731
    with pytest.raises(FileNotFoundError, match="writing the checkpoint at epoch 5; the Network keeps") as e:
        net.train(mobile2d.dataset("lr8"), epochs=20, checkpoint=ck_dir / "n.tgl", save_every=5,
                  callback=gone, callback_every=1)
    assert list(e.value.curve["epoch"]) == [1, 2, 3, 4, 5] and net.epoch == 5


def test_what_else_stopped_the_epoch_whose_checkpoint_failed_comes_first(tmp_path):
    """A callback's error (or Ctrl-C) in that epoch was dropped for the OSError; a divergence
    whose checkpoint failed was reported as the OSError alone."""
    import shutil

    ck_dir = tmp_path / "ck"
    ck_dir.mkdir()

    def callback(epoch, rec, kld):
        if epoch == 3:
            shutil.rmtree(ck_dir)
        if epoch == 5:
            raise ValueError("the callback's own error")

    net = Network(NetworkConfig.experiment1(), seed=0)
    with pytest.raises(ValueError, match="the callback's own error") as e:
        net.train(mobile2d.dataset("lr8"), epochs=20, checkpoint=ck_dir / "n.tgl", save_every=5,
                  callback=callback, callback_every=1)
    assert isinstance(e.value.__context__, FileNotFoundError) and len(e.value.curve["epoch"]) == 5
    ck_dir.mkdir()
    hot = Network(NetworkConfig.experiment1().with_train(lr=10.0), seed=0)
    gone = lambda epoch, rec, kld: shutil.rmtree(ck_dir)  # noqa: E731
    with pytest.raises(FileNotFoundError, match="writing the checkpoint after: training diverged at epoch 2"):
        hot.train(mobile2d.dataset("a"), epochs=20, checkpoint=ck_dir / "n.tgl", save_every=0,
                  callback=gone, callback_every=1)


def test_a_directory_that_takes_no_files_is_found_before_training(tmp_path):
    """The run used to train to the end and then find it could not save. Root writes anywhere,
    so as root the run drops its capabilities (it stays root, so it can still import a package
    installed where only root can read, as in CI); any other user runs as itself."""
    import shutil
    import subprocess

    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    prefix = []
    if os.geteuid() == 0:
        prefix = ["setpriv", "--bounding-set=-all", "--inh-caps=-all"]
        if not shutil.which("setpriv") or subprocess.run(prefix + ["true"]).returncode != 0:
            pytest.skip("as root this needs setpriv, allowed to drop capabilities")
    script = ("import tglean_rs, numpy as np\n"
              "net = tglean_rs.Network(tglean_rs.NetworkConfig.experiment1())\n"
              f"try:\n    net.train(np.zeros((1, 5, 5)), epochs=1, checkpoint={str(ro / 'n.tgl')!r})\n"
              "except PermissionError as e:\n    print('refused', net.epoch, e)\n")
    out = subprocess.run(prefix + [sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    ro.chmod(0o755)
    assert out.stdout.startswith("refused 0 ") and str(ro) in out.stdout, (out.stdout, out.stderr)


def test_cli_train_whose_checkpoint_fails_writes_its_curve(tmp_path, capsys, monkeypatch):
    from tglean_rs.cli import main

    def failing(self, data, **kw):
        err = PermissionError("n.tgl: Permission denied (writing the checkpoint at epoch 2)")
        err.curve = {"epoch": [1, 2], "rec_err": np.array([0.1, 0.05]), "kld": np.zeros((2, 3))}
        raise err

    monkeypatch.setattr(Network, "train", failing)
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)  # read TMPDIR again
    curve = tmp_path / "c.csv"
    assert main(["train", "--data", "lr8", "--epochs", "5", "--quiet", "--curve", str(curve),
                 "--out", str(tmp_path / "n.tgl")]) == 2
    out = capsys.readouterr()
    assert "stopped (checkpoint not written) after 2 epochs" in out.out and "Permission denied" in out.err
    rescued = list((tmp_path / "tmp").glob("n.rescue-*.tgl"))
    assert len(rescued) == 1 and f"the trained state (epoch 0) is in {rescued[0]}" in out.err
    assert Network.load(rescued[0]).epoch == 0  # the (mock-)trained network
    assert len(curve.read_text().splitlines()) == 3  # header + 2 epochs
    assert "Permission denied" in json.loads((tmp_path / "c.json").read_text())["checkpoint_error"]


def test_cli_output_paths_under_a_file_are_named(tmp_path, capsys):
    """`--out afile` said "[Errno 17] File exists: 'afile'"."""
    from tglean_rs.cli import main

    (tmp_path / "afile").write_text("x")
    for argv in (["infer", "--out", str(tmp_path / "afile")],
                 ["train", "--data", "lr8", "--epochs", "1", "--quiet", "--out", str(tmp_path / "afile" / "n.tgl")]):
        assert main(argv) == 2, argv
        assert "afile is a file" in capsys.readouterr().err, argv
    assert (tmp_path / "afile").read_text() == "x"
    np.save(tmp_path / "empty.npy", np.zeros((0, 5, 2)))
    assert main(["infer", "--data", str(tmp_path / "empty.npy"), "--out", str(tmp_path / "o")]) == 2
    assert "the set has 0 trajectories (none to infer)" in capsys.readouterr().err


def test_cli_infer_refuses_empty_or_flat_data(tmp_path, capsys):
    from tglean_rs.cli import main

    for shape in ((0, 2), (5,), (4, 1)):
        np.save(tmp_path / "d.npy", np.zeros(shape))
        assert main(["infer", "--data", str(tmp_path / "d.npy"), "--out", str(tmp_path)]) == 2, shape
        assert f"shape {shape}" in capsys.readouterr().err, shape


def test_cli_exp1_hands_each_option_to_its_experiment(monkeypatch, tmp_path):
    """`tglean exp1 --samples 7` sets 1D's plan samples, not 1C's posterior samples too."""
    import importlib

    from tglean_rs.cli import main

    got = {}
    for n in ("exp1a", "exp1b", "exp1c", "exp1d"):
        monkeypatch.setattr(importlib.import_module(f"tglean_rs.experiments.{n}"), "run",
                            lambda out, quick=False, _n=n, **kw: got.setdefault(_n, kw))
    assert main(["exp1", "--quick", "--samples", "7", "--iterations", "9", "--seeds", "2",
                 "--out", str(tmp_path)]) == 0
    assert got["exp1d"]["samples"] == 7 and "samples" not in got["exp1c"]
    assert got["exp1a"]["seeds"] == 2 and "seeds" not in got["exp1d"]
    assert all(kw["iterations"] == 9 for kw in got.values())


def test_cli_ctrl_c_exits_130_with_a_line(tmp_path):
    from conftest import run_interrupted

    # a background job inherits SIGINT ignored; a terminal user's tglean has the default handler
    script = ("import signal, sys\nsignal.signal(signal.SIGINT, signal.default_int_handler)\n"
              "from tglean_rs import cli\nprint('ready', flush=True)\n"
              f"sys.exit(cli.main(['plan', '--iterations', '1000000', '--out', {str(tmp_path)!r}]))\n")
    code, out, err = run_interrupted(script, after=1.5)
    assert code == 130, (code, err)
    assert b"tglean: interrupted (Ctrl-C)" in err and b"Traceback" not in err, err


def test_cli_parses_every_command():
    from tglean_rs.cli import build_parser

    p = build_parser()
    for argv in (["demo", "--seed", "1"], ["exp1a", "--quick"], ["exp1b", "--quick"], ["exp1c", "--quick"],
                 ["exp1d", "--quick"], ["exp1", "--quick"], ["plan", "--goal-x", "0.4"], ["infer"],
                 ["train", "--data", "a", "--out", "x.tgl"], ["bench", "--builtin"], ["generate", "a"]):
        assert callable(p.parse_args(argv).func)


def test_cli_version_is_the_package_version(capsys):
    from tglean_rs import cli

    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"tglean {__version__} (build {__build__})"


def test_the_build_is_a_commit_of_this_repository():
    """__build__ names the git commit the extension was built from (in a checkout: one that
    exists in this repository), and checkpoints record it."""
    import re
    import shutil
    import subprocess

    import tglean_rs

    root = Path(__file__).resolve().parent.parent
    assert __build__ == "unknown" or re.fullmatch(r"[0-9a-f]{12}(\+dirty)?", __build__), __build__
    built_here = Path(tglean_rs._core.__file__).resolve().is_relative_to(root)  # develop / editable
    if shutil.which("git") and (root / ".git").exists() and built_here:
        assert __build__ != "unknown"
        commit = __build__.removesuffix("+dirty")
        ok = subprocess.run(["git", "-C", str(root), "cat-file", "-e", f"{commit}^{{commit}}"])
        assert ok.returncode == 0, f"{commit} is not a commit of {root}"


def _short_reach(tmp_path):
    """The first 6 steps of a generated reach observation, as a .npy (steps, dims)."""
    from tglean_rs.worlds import mobile2d

    path = tmp_path / "reach6.npy"
    np.save(path, mobile2d.dataset("gi_reach")[0, :6])
    return path


def test_cli_plan_and_train(tmp_path):
    from tglean_rs.cli import main

    assert main(["plan", "--goal-x", "0.42", "--iterations", "40", "--steps", "8", "--out", str(tmp_path)]) == 0
    _png(tmp_path / "plan_reach.png")
    assert main(["plan", "--category", "cw", "--iterations", "20", "--steps", "4", "--samples", "3", "--smooth",
                 "--calibrated-decode", "--out", str(tmp_path)]) == 0
    _png(tmp_path / "plan_cw.png")
    assert main(["infer", "--iterations", "10", "--samples", "3", "--restarts", "1", "--data",
                 str(_short_reach(tmp_path)), "--out", str(tmp_path)]) == 0
    _png(tmp_path / "infer_timeline.png")
    cfg = tmp_path / "net.toml"
    from tglean_rs import NetworkConfig

    cfg.write_text(NetworkConfig.experiment1().to_toml())
    assert main(["train", "--data", "lr8", "--config", str(cfg), "--epochs", "20", "--quiet",
                 "--out", str(tmp_path / "n.tgl")]) == 0
    assert Network.load(tmp_path / "n.tgl").epoch == 20


def test_cli_train_on_sequences_of_different_lengths(tmp_path, capsys):
    """tglean train --lengths: NaN padding after each end trains, the curve's sidecar records the
    lengths; lengths from a file give the same network; bad lengths exit 2 naming them."""
    import json

    from tglean_rs import NetworkConfig
    from tglean_rs.cli import main
    from tglean_rs.worlds import mobile2d

    data = mobile2d.dataset("lr8")[:3, :50].copy()
    data[1, 40:] = np.nan
    data[2, 45:] = np.nan
    np.save(tmp_path / "ragged.npy", data)
    np.savetxt(tmp_path / "lengths.txt", [50, 40, 45], fmt="%d")
    cfg = tmp_path / "net.toml"
    cfg.write_text(NetworkConfig.experiment1().to_toml())
    common = ["train", "--data", str(tmp_path / "ragged.npy"), "--config", str(cfg), "--epochs", "6", "--quiet"]
    assert main(common + ["--lengths", "50,40,45", "--out", str(tmp_path / "a.tgl"),
                          "--curve", str(tmp_path / "a.csv")]) == 0
    side = json.loads((tmp_path / "a.json").read_text())
    assert side["lengths"] == [50, 40, 45]
    assert main(common + ["--lengths", str(tmp_path / "lengths.txt"), "--out", str(tmp_path / "b.tgl")]) == 0
    a, b = Network.load(tmp_path / "a.tgl"), Network.load(tmp_path / "b.tgl")
    assert np.array_equal(a.parameters()["layer1.W_dd"], b.parameters()["layer1.W_dd"])
    capsys.readouterr()
    (tmp_path / "header.txt").write_text("lengths\n50\n40\n45\n")
    np.save(tmp_path / "flags.npy", np.array([True, True, True]))
    for bad, says in (("50,40", "lengths"), ("50,41.5,45", "whole numbers"), ("50,x,45", "comma-separated"),
                      ("50,0,45", r"lengths[1] = 0"), ("50,41,45", "data[1, 40, 0] contains"), ("", "is empty"),
                      ("1e300,40,45", "lengths[0] = 1e300 must be a whole number below"),
                      (str(tmp_path / "header.txt"), "'lengths' is not a number"),
                      (str(tmp_path / "flags.npy"), "dtype bool"), (str(tmp_path / "no.npy"), "no such file")):
        assert main(common + ["--lengths", bad, "--out", str(tmp_path / "c.tgl")]) == 2, bad
        assert says in capsys.readouterr().err, bad
    assert main(common + ["--out", str(tmp_path / "c.tgl")]) == 2  # NaN without lengths
    assert "give the lengths" in capsys.readouterr().err
    # a resume takes the checkpoint's lengths unless given
    assert main(["train", "--data", str(tmp_path / "ragged.npy"), "--resume", str(tmp_path / "a.tgl"),
                 "--epochs", "2", "--quiet", "--out", str(tmp_path / "a2.tgl")]) == 0
    assert Network.load(tmp_path / "a2.tgl").trained_lengths == [50, 40, 45]


def test_cli_stop_rule_timing_until_and_names(tmp_path, monkeypatch, capsys):
    """plan: the stop rule is off by default for cycling and --no-stop turns it off for a
    reach; the JSON's total time covers the episode. train --until: up to an epoch count.
    Shipped names and the authors' run directory work wherever a network is asked for; the
    curve's epochs are integers; generate makes the output's directory; exp1c's default
    restarts fit one sample."""
    import csv
    import json

    from tglean_rs.cli import main

    run = tmp_path / "run"
    real_episode = tglean_rs.run_episode

    def slow_episode(*a, **k):  # longer than the figures: a total timed from after it is shorter
        time.sleep(0.6)
        return real_episode(*a, **k)
    monkeypatch.setattr(tglean_rs, "run_episode", slow_episode)
    for cat, flag, rule in (("cw", [], False), ("reach", ["--no-stop"], False), ("reach", [], True),
                            ("reach", ["--ttm", "0.1"], False), ("reach", ["--ttm", "0.1", "--stop"], True)):
        assert main(["plan", "--category", cat, "--iterations", "5", "--steps", "3", "--network", "1a",
                     "--out", str(run)] + flag) == 0
        doc = json.loads((run / f"plan_{cat}.json").read_text())
        assert doc["config"]["stop_rule"] is rule and doc["config"]["network_epoch"] > 0, (cat, flag)
        assert doc["timing"]["episode_seconds"] >= 0.6
        assert doc["timing"]["total_seconds"] >= doc["timing"]["episode_seconds"]
    monkeypatch.setattr(tglean_rs, "run_episode", real_episode)
    ck, curve = tmp_path / "n.tgl", tmp_path / "c.csv"
    assert main(["train", "--data", "lr8", "--epochs", "3", "--quiet", "--out", str(ck)]) == 0
    assert main(["train", "--data", "lr8", "--resume", str(ck), "--until", "5", "--quiet", "--out", str(ck),
                 "--curve", str(curve)]) == 0
    assert Network.load(ck).epoch == 5
    assert [r["epoch"] for r in csv.DictReader(curve.open())] == ["4", "5"]
    capsys.readouterr()
    assert main(["train", "--data", "lr8", "--resume", str(ck), "--until", "4", "--quiet", "--out", str(ck)]) == 0
    assert "nothing to train: the network is at epoch 5, at or past --until 4" in capsys.readouterr().out
    assert Network.load(ck).epoch == 5
    assert main(["train", "--data", "lr8", "--epochs", "2", "--until", "4", "--out", str(ck)]) == 2
    copy = tmp_path / "copy.tgl"  # past the epoch, to another file: written as it is
    assert main(["train", "--data", "lr8", "--resume", str(ck), "--until", "4", "--quiet", "--out", str(copy)]) == 0
    assert Network.load(copy).epoch == 5 and f"wrote it to {copy}" in capsys.readouterr().out
    assert main(["train", "--data", "lr8", "--epochs", "3", "--quiet", "--out", str(tmp_path / "d") + "/"]) == 2
    assert "is not a file path" in capsys.readouterr().err and not (tmp_path / "d").exists()
    assert main(["generate", "lr8", "--out", str(tmp_path / "new" / "dir" / "lr8.npy")]) == 0
    assert np.load(tmp_path / "new" / "dir" / "lr8.npy").shape == (4, 70, 5)
    for cmd in ("plan", "infer"):  # the 2D agent's commands refuse the humanoid's network
        assert main([cmd, "--network", "exp2", "--out", str(run)]) == 2
        assert f"tglean {cmd} is for the 2D agent's 5-dim networks; this one has 20 dims" in capsys.readouterr().err
    # no --network: the shipped network, whatever the working directory holds
    monkeypatch.chdir(tmp_path)
    (tmp_path / "exp1b").mkdir()
    assert main(["plan", "--iterations", "2", "--steps", "2", "--out", str(run)]) == 0
    assert main(["exp1c", "--quick", "--samples", "1", "--out", str(tmp_path / "c")]) == 0
    assert json.loads((tmp_path / "c" / "exp1c.json").read_text())["config"]["restarts"] == 0


def test_an_authors_run_directory_loads_as_its_parameters(tmp_path, reference_dir):
    """The authors' run directory (metadata.toml beside parameters/) loads as parameters/ does,
    in the API and the CLI; Network.load of a directory says to use from_libpvrnn."""
    from tglean_rs.cli import main

    a, b = Network.from_libpvrnn(reference_dir), Network.from_libpvrnn(reference_dir / "parameters")
    assert all(np.array_equal(a.parameters()[k], v) for k, v in b.parameters().items())
    assert common.load_network(reference_dir).config.dims == 5
    assert main(["plan", "--network", str(reference_dir), "--iterations", "5", "--steps", "2",
                 "--out", str(tmp_path)]) == 0
    with pytest.raises(IsADirectoryError, match="from_libpvrnn"):
        Network.load(reference_dir)
    with pytest.raises(NotADirectoryError, match="a file, not a checkpoint directory"):
        Network.from_libpvrnn(reference_dir / "metadata.toml")
    from tglean_rs import CheckpointError

    with pytest.raises(CheckpointError, match="not a checkpoint directory of the authors' library"):
        Network.from_libpvrnn(tmp_path)
    with pytest.raises(ValueError, match="an empty name"):
        common.load_network("")


def test_best_of_probability_is_exact():
    from itertools import combinations

    rng = np.random.default_rng(3)
    fe = rng.random(9)
    short = rng.random(9) < 0.4
    for b in (1, 2, 3, 9):
        subsets = list(combinations(range(9), b))
        direct = np.mean([short[min(c, key=lambda i: fe[i])] for c in subsets])
        assert math.isclose(exp1d.best_of_probability(short, fe, b), direct, rel_tol=0, abs_tol=1e-12)
    assert exp1d.best_of_probability(short, fe, 1) == pytest.approx(short.mean())
    with pytest.raises(ValueError, match="b = 10"):
        exp1d.best_of_probability(short, fe, 10)


def test_results_files_are_replaced_whole(tmp_path):
    """A write interrupted midway (Ctrl-C while a row is written) leaves the previous CSV and
    JSON as they were, and no temporary file; before, the CSV was truncated at its header."""

    class Interrupting:
        def __str__(self):
            raise KeyboardInterrupt

    res = common.Results(tmp_path, "r", dict(seed=1))
    res.add(a=1, b=2.5)
    res.write()
    before = {p.name: p.read_text() for p in tmp_path.iterdir()}
    assert set(before) == {"r.csv", "r.json"}
    res.rows = [dict(a=2, b=Interrupting())]
    with pytest.raises(KeyboardInterrupt):
        res.write()
    assert {p.name: p.read_text() for p in tmp_path.iterdir()} == before
    # a link is written through, a mode kept
    (tmp_path / "r.json").chmod(0o600)
    (tmp_path / "kept").mkdir()
    (tmp_path / "r.json").rename(tmp_path / "kept" / "r.json")
    (tmp_path / "r.json").symlink_to(tmp_path / "kept" / "r.json")
    res.rows = [dict(a=3)]
    res.write()
    assert (tmp_path / "r.json").is_symlink() and (tmp_path / "kept" / "r.json").stat().st_mode & 0o777 == 0o600
    assert json.loads((tmp_path / "kept" / "r.json").read_text())["experiment"] == "r"
    (tmp_path / "r.csv").chmod(0o444)
    with pytest.raises(PermissionError, match="r.csv: a read-only file"):
        res.write()
    assert not list(tmp_path.glob(".*tmp*"))
    (tmp_path / "r.csv").unlink()
    os.mkfifo(tmp_path / "r.csv")  # a pipe, or /dev/null through a link, is not replaced
    with pytest.raises(OSError, match="not a regular file"):
        res.write()
    assert stat.S_ISFIFO(os.stat(tmp_path / "r.csv").st_mode)


def test_a_results_json_says_whether_its_run_finished(tmp_path):
    """An interrupted run left the previous run's complete-looking JSON and CSV; a figure of
    an earlier run stayed listed in files."""
    res = common.Results(tmp_path, "r", dict(seed=1))
    res.add(a=1)
    res.finish()
    assert json.loads((tmp_path / "r.json").read_text())["status"] == "complete"
    (tmp_path / "old.png").write_text("an earlier run's figure")
    os.utime(tmp_path / "old.png", (1e9, 1e9))
    again = common.Results(tmp_path, "r", dict(seed=2))  # a new run into the same directory
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["status"] == "incomplete" and doc["config"]["seed"] == 2
    assert (tmp_path / "r.csv").read_text() == ""  # the replaced run's rows are gone with its JSON

    def draw():
        again.file(tmp_path / "old.png")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        again.write_with_figures(draw)
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["status"] == "incomplete" and "old.png" not in doc["files"]


def test_results_files_take_the_umask_and_are_checked_together(tmp_path):
    old = os.umask(0o022)
    try:
        res = common.Results(tmp_path, "r", dict(seed=1))
        res.add(a=1)
        res.finish()
    finally:
        os.umask(old)
    assert {p.name: p.stat().st_mode & 0o777 for p in tmp_path.iterdir()} == {"r.csv": 0o644, "r.json": 0o644}
    # a rerun keeps a replaced file's mode and writes through a link, the emptied CSV too
    (tmp_path / "r.csv").chmod(0o640)
    (tmp_path / "kept.json").write_text((tmp_path / "r.json").read_text())
    (tmp_path / "r.json").unlink()
    (tmp_path / "r.json").symlink_to("kept.json")
    common.Results(tmp_path, "r", dict(seed=1))
    assert (tmp_path / "r.csv").stat().st_mode & 0o777 == 0o640 and (tmp_path / "r.csv").read_text() == ""
    assert (tmp_path / "r.json").is_symlink() and json.loads((tmp_path / "kept.json").read_text())["status"] == "incomplete"
    res.finish()
    (tmp_path / "r.json").chmod(0o444)
    before = (tmp_path / "r.csv").read_text()
    res.add(a=2)
    with pytest.raises(PermissionError, match="kept.json: a read-only file"):  # r.json's target
        res.write()
    assert (tmp_path / "r.csv").read_text() == before  # not replaced beside the old JSON
    with pytest.raises(PermissionError, match="kept.json: a read-only file"):  # a new run finds out at its start
        common.Results(tmp_path, "r", dict(seed=2))


def test_a_cached_network_is_checked_and_recorded(tmp_path):
    cache = tmp_path / "cache"
    cache.mkdir()
    assert common.network_source("a", 0, 5, cache) == f"a seed 0, 5 epochs: trained here, saved to {cache / 'a_seed0_e5.tgl'}"
    import shutil

    shutil.copy(common.DATA_DIR / "exp1b_a.tgl", cache / "a_seed0_e5.tgl")  # 100,000 epochs, not 5
    assert common.network_source("a", 0, 5, cache).endswith(f"loaded from {cache / 'a_seed0_e5.tgl'}")
    with pytest.raises(ValueError, match="is at epoch 100000 with seed 0 and 27 trained sequences, not the 5 epochs"):
        common.get_network("a", 0, 5, cache)
    shutil.copy(common.DATA_DIR / "exp1b_a.tgl", cache / "lr8_seed0_e100000.tgl")  # a's network under lr8's name
    with pytest.raises(ValueError, match="27 trained sequences, not the 100000 epochs, seed 0 and 4 sequences of lr8"):
        common.get_network("lr8", 0, 100000, cache)
    shutil.copy(common.DATA_DIR / "exp1b_a.tgl", cache / "a_seed0_e100000.tgl")  # the right one loads
    assert common.get_network("a", 0, 100000, cache).epoch == 100000


def test_exp1d_splits_any_sample_count_over_its_calls(tmp_path):
    """--samples 3 ran 2 (3 // 2 per call); --samples 1 failed with samples = 0."""
    for n in (3, 1):
        s = exp1d.run(tmp_path / str(n), quick=True, quiet=True, network=[str(common.DATA_DIR / "exp1b_a.tgl")],
                      samples=n, iterations=2)
        with open(tmp_path / str(n) / "exp1d.csv") as f:
            rows = list(csv.DictReader(f))
        assert rows and all(int(r["samples"]) == n for r in rows), (n, rows)


def test_bad_environment_and_episode_arguments_are_named(monkeypatch, tmp_path, capsys):
    from tglean_rs import Planner, run_episode
    from tglean_rs.cli import main
    from tglean_rs.worlds import Mobile2D

    for bad in ("abc", "", "1.5", "0", "-3"):
        monkeypatch.setenv("TGLEAN_WORKERS", bad)
        with pytest.raises(ValueError, match=f"TGLEAN_WORKERS = {bad!r}: want a whole number"):
            common.workers()
    monkeypatch.delenv("TGLEAN_WORKERS")
    net = common.load_shipped("exp1b")
    for kw, says in ((dict(max_steps=2.5), "max_steps = 2.5 must be a whole number"),
                     (dict(step_size=float("nan")), "step_size = nan must be a distance")):
        with pytest.raises(ValueError, match=says):
            run_episode(Planner(net, iterations=1), Mobile2D(), goal=(0.4, 1.0), **kw)
    assert main(["exp1c", "--quick", "--network", "exp2", "--out", str(tmp_path / "c")]) == 2
    assert "network exp2: 20 dims; Experiment 1 needs the 2D agent's 5" in capsys.readouterr().err
    assert main(["bench", "--epochs", "3"]) == 2
    assert "tglean bench -- --repeats 7" in capsys.readouterr().err
    assert main(["exp1d", "--quick", "--out", ""]) == 2
    assert "--out is empty" in capsys.readouterr().err
    with pytest.raises(ValueError, match="output directory: an empty name"):
        common.output_dir("")


def test_a_refused_network_leaves_the_previous_results(tmp_path):
    """A typo or the humanoid's network emptied a finished run's CSV and JSON before failing."""
    kw = dict(quick=True, quiet=True, samples=2, iterations=2)
    exp1d.run(tmp_path, network=[str(common.DATA_DIR / "exp1b_a.tgl")], **kw)
    before = {f: (tmp_path / f).read_text() for f in ("exp1d.csv", "exp1d.json")}
    for bad in ("exp2", str(tmp_path / "nowhere.tgl")):
        with pytest.raises((ValueError, FileNotFoundError)):
            exp1d.run(tmp_path, network=[bad], **kw)
        assert {f: (tmp_path / f).read_text() for f in before} == before, bad


def test_check_seeds_takes_the_last_seed_that_fits():
    from tglean_rs.experiments.common import check_seeds

    check_seeds("seed_base", 2**64 - 6, 6)  # seeds up to 2**64 - 1: fits
    check_seeds("seed_base", 0, 1)
    with pytest.raises(ValueError, match=r"seed_base = 18446744073709551611: .* \(so seed_base <= 18446744073709551610\)"):
        check_seeds("seed_base", 2**64 - 5, 6)


def test_cli_train_writes_its_curve_into_a_pipe_with_no_record_beside_it(tmp_path, capsys):
    """`--curve /dev/stdout` wrote the curve and then a record as /dev/stdout.json, a file in
    /dev. A pipe stands for the device here."""
    import threading

    from tglean_rs.cli import main

    pipe = tmp_path / "curve"
    os.mkfifo(pipe)
    got = []
    reader = threading.Thread(target=lambda: got.append(pipe.read_text()))
    reader.start()
    assert main(["train", "--data", "lr8", "--epochs", "2", "--quiet", "--out", str(tmp_path / "n.tgl"),
                 "--curve", str(pipe)]) == 0
    reader.join(timeout=30)
    assert got and got[0].startswith("epoch,rec_err") and len(got[0].splitlines()) == 3
    assert "no record beside a device or pipe" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curve", "n.tgl"]
    # a read-only curve file is found before the epochs (the curve is now replaced whole)
    ro = tmp_path / "ro.csv"
    ro.write_text("kept")
    ro.chmod(0o444)
    assert main(["train", "--data", "lr8", "--epochs", "2", "--quiet", "--out", str(tmp_path / "m.tgl"),
                 "--curve", str(ro)]) == 2
    assert "ro.csv: a read-only file" in capsys.readouterr().err
    assert ro.read_text() == "kept" and not (tmp_path / "m.tgl").exists()
