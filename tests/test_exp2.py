"""Experiment 2A/2B helpers at quick size: the closed loop runs and times itself, the runners
write sane outputs, the metrics behave. Uses the shipped network when present, else a fresh
(untrained) one; nothing here asserts a paper number (see docs/results-exp2.md for the runs)."""

import csv
import json
import os

import numpy as np
import pytest

import tglean_rs
from tglean_rs.experiments import exp2a, exp2b
from tglean_rs.experiments import humanoid_loop as hl
from tglean_rs.worlds import humanoid as hw


@pytest.fixture(scope="module")
def small_data():
    return hw.dataset(seed=3, n_place=2, n_swing=2)


@pytest.fixture(scope="module")
def net():
    if os.path.exists(hl.SHIPPED_NET):
        return tglean_rs.Network.load(hl.SHIPPED_NET)
    return tglean_rs.Network(tglean_rs.NetworkConfig.experiment2(), 0)


def _planner(net, iterations=5):
    return tglean_rs.Planner(net, window=100, iterations=iterations, lr=0.1, sensory_dims=list(range(16)),
                             goal_dims=[16, 17, 18], marker_dim=19)


def test_goal_vector_and_scaling_roundtrip(small_data):
    assert np.allclose(hl.goal_vector(0.3), [0.3, 1, 0])
    assert np.allclose(hl.goal_vector("swing"), [0, 0, 1])
    lo, hi = small_data["lo"], small_data["hi"]
    obs = {"joints": small_data["raw"][0, 5, :14], "head": small_data["raw"][0, 5, 14:16]}
    row = hl.sensory_row(obs, lo, hi)
    assert np.allclose(row, small_data["scaled"][0, 5, :16], atol=1e-9)
    assert np.allclose(hl.unscale_joints(row, lo, hi), small_data["raw"][0, 5, :14], atol=1e-9)


def test_squeeze_offset_is_small(small_data):
    off = hl.squeeze_offset_from_data(small_data)
    assert off.shape == (14,) and np.all(np.isfinite(off))
    assert np.abs(off).max() < 0.1  # radians: commanded and measured angles differ by a little


def test_closed_loop_runs_and_reports_timing(net, small_data):
    w = hw.Humanoid((0.3, 0.0), 0.4)
    frames = []
    r = hl.run_closed_loop(_planner(net), w, 0.4, small_data["lo"], small_data["hi"], steps=4,
                           settle_steps=2, frames=frames)
    assert r.targets.shape == (4, 14) and np.all(np.isfinite(r.targets))
    assert r.joints.shape == (4 + 1 + 2, 14)
    assert r.expected_goal.shape == (4, 3)
    assert len(frames) == 1 + 4 + 2
    t = r.timing()
    assert t["steps"] == 4 and t["plan_mean_s"] > 0 and t["physics_mean_s"] > 0
    # a measurement, not an assertion: the machine may be loaded
    print(f"\nplanning step (5 iterations, window 100): {1e3 * t['plan_mean_s']:.1f} ms; "
          f"physics step {1e3 * t['physics_mean_s']:.1f} ms; period {1e3 * t['period_s']:.0f} ms")


def test_closed_loop_time_budget_bounds_each_planning_call(net, small_data):
    # 100,000 iterations asked, 20 ms allowed: each call stops on the budget, not the count.
    p = tglean_rs.Planner(net, window=100, iterations=100_000, lr=0.1, sensory_dims=list(range(16)),
                          goal_dims=hl.GOAL_DIMS, marker_dim=hl.MARKER_DIM)
    r = hl.run_closed_loop(p, hw.Humanoid((0.3, 0.0), 0.4), 0.4, small_data["lo"], small_data["hi"],
                           steps=2, settle_steps=0, time_budget=0.02)
    assert r.timing()["plan_max_s"] < 5.0


def test_calibrate_iterations_bounds_by_period(net, small_data):
    c = hl.calibrate_iterations(net, lambda: hw.Humanoid((0.3, 0.0), 0.0), small_data["lo"],
                                small_data["hi"], max_iterations=10, probe_steps=2)
    assert c["iterations"] == max(1, min(10, int(c["budget_s"] // c["seconds_per_iteration"])))
    period = hw.Humanoid((0.3, 0.0), 0.0).control_period
    assert np.isclose(c["budget_s"], c["margin"] * period - c["physics_s"])
    tight = hl.calibrate_iterations(net, lambda: hw.Humanoid((0.3, 0.0), 0.0), small_data["lo"],
                                    small_data["hi"], max_iterations=10, probe_steps=2, margin=1e-6)
    assert tight["iterations"] == 1  # a budget below one iteration still plans once
    print(f"\ncalibration: {1e3 * c['seconds_per_iteration']:.2f} ms/iteration, physics {1e3 * c['physics_s']:.1f} ms "
          f"-> {c['iterations']} iterations (cap 10)")


def test_swing_nrmsd_zero_on_itself(small_data):
    raw = small_data["raw"]
    lo, hi = raw.reshape(-1, 20).min(0), raw.reshape(-1, 20).max(0)
    e, j = exp2a.swing_nrmsd(raw[3, :, :14], raw[2:4], lo, hi)
    assert e == pytest.approx(0.0) and j == 1
    e2, _ = exp2a.swing_nrmsd(raw[3, :, :14] + 0.05, raw[2:4], lo, hi)
    assert e2 > 0


def test_stable_from():
    assert exp2b.stable_from(np.array([0, 1, 1, 0, 1, 1, 1], bool), 7) == 4
    assert exp2b.stable_from(np.array([1, 1, 0], bool), 3) is None
    assert exp2b.stable_from(np.array([1, 1, 0], bool), 2) == 0


def test_still_head_angles_match_world_tracking():
    w = hw.Humanoid((0.25, -0.1), "swing")
    home = hw.constants()["home"][:14]
    for _ in range(20):
        o = w.step(home)
    a = exp2b.still_head_angles(np.asarray([o["object_position"]]))[0]
    assert np.allclose(a, o["head"], atol=5e-3)


def test_exp2a_quick_writes_results(net, small_data, tmp_path):
    with pytest.warns(UserWarning, match="no input scaling for network"):  # a Network given, no scaling
        s = exp2a.run(net, str(tmp_path), n_place=1, n_swing=1, iterations=3, steps=99, gif=True,
                      data=small_data, verbose=False)
    doc = json.loads((tmp_path / "exp2a.json").read_text())
    # Experiment 1's layout: version and machine, then config, timing, summary and files
    assert doc["package_version"] == tglean_rs.__version__ and doc["package_build"] == tglean_rs.__build__
    assert {"experiment", "python", "machine", "cpus", "config", "timing", "summary", "files"} <= set(doc)
    cfg = doc["config"]
    assert cfg["network_epoch"] == net.epoch and cfg["quick"] is False and cfg["seed"] == 0
    assert (cfg["n_place"], cfg["n_swing"], cfg["iterations"], cfg["offset"]) == (1, 1, 3, True)
    assert doc["summary"]["place_nrmsd"] == s["place_nrmsd"] and "place_nrmsd" not in cfg
    assert doc["timing"]["total_seconds"] > 0
    with open(tmp_path / "exp2a.csv") as f:
        assert len(list(csv.DictReader(f))) == 2
    assert {"exp2a.csv", "exp2a_traces.npz", "place_episode.gif", "exp2a.png"} <= set(doc["files"])
    assert all((tmp_path / f).exists() for f in doc["files"])
    assert not list(tmp_path.glob(".*.tmp*"))  # the atomic writes leave nothing behind
    assert np.isfinite(s["place_nrmsd"]) and s["place_nrmsd"] >= 0
    assert np.isfinite(s["swing_nrmsd"]) and s["swing_nrmsd"] >= 0
    assert s["gif"] and os.path.exists(s["gif"])


def test_exp2b_quick_writes_results(net, small_data, tmp_path):
    sc = {"lo": small_data["lo"], "hi": small_data["hi"]}
    for source in ("teacher", "still"):
        s = exp2b.run(net, str(tmp_path), n_each=2, source=source, iterations=3, steps=30,
                      demos=small_data, scaling=sc, verbose=False)
        assert 0 <= s["place_correct"] <= 2 and 0 <= s["swing_correct"] <= 2
        doc = json.loads((tmp_path / f"exp2b_{source}.json").read_text())
        assert doc["config"]["source"] == source and doc["config"]["n_each"] == 2
        assert doc["summary"]["place_correct"] == s["place_correct"]
        with open(tmp_path / f"exp2b_{source}.csv") as f:
            assert len(list(csv.DictReader(f))) == 4
    with pytest.warns(UserWarning, match="exp2b: no input scaling for network"):  # a Network, no scaling
        exp2b.run(net, str(tmp_path), n_each=1, iterations=2, steps=10, demos=small_data, verbose=False)


def test_exp2_refuses_bad_runs_before_any_episode(net, small_data, tmp_path, monkeypatch):
    """An --out that was a file failed after every episode had run; a 5-dim network with a
    dim index error; --hold-gain nan with "joint targets contains a non-finite value"."""
    ran = []
    monkeypatch.setattr(exp2a, "_place_trial", lambda *a, **k: ran.append(a) or (_ for _ in ()).throw(AssertionError))
    (tmp_path / "afile").write_text("x")
    for out in ("afile", "afile/sub"):
        with pytest.raises(NotADirectoryError, match=f"output directory .*{out}: .*afile is a file"):
            exp2a.run(net, str(tmp_path / out), n_place=1, n_swing=0, data=small_data, verbose=False)
        with pytest.raises(NotADirectoryError, match="afile is a file"):
            exp2b.run(net, str(tmp_path / out), n_each=1, demos=small_data, verbose=False)
    with pytest.raises(ValueError, match=r"hold_gain = nan must be in \[0, 10\]"):
        exp2a.run(net, str(tmp_path / "o"), hold_gain=float("nan"), data=small_data, verbose=False)
    flat = tglean_rs.Network(tglean_rs.NetworkConfig.experiment1(), 0)
    with pytest.raises(ValueError, match="5 dims; Experiment 2 needs the humanoid's 20"):
        exp2a.run(flat, str(tmp_path / "o"), data=small_data, verbose=False)
    # planners seed + k and seed + 100 + k, inferencers seed + i: the setting named, nothing begun
    with pytest.raises(ValueError, match=r"seed = 18446744073709551515: this run seeds .* seed <= 18446744073709551513"):
        exp2a.run(net, str(tmp_path / "s"), n_place=1, n_swing=3, seed=2**64 - 101, data=small_data, verbose=False)
    with pytest.raises(ValueError, match="seed = 18446744073709551615: this run seeds"):
        exp2b.run(net, str(tmp_path / "s"), n_each=1, seed=2**64 - 1, demos=small_data, verbose=False)
    assert not ran and not (tmp_path / "s").exists()


def test_cli_has_exp2_subcommands(capsys):
    from tglean_rs import cli

    for name in ("exp2a", "exp2b"):
        with pytest.raises(SystemExit) as e:
            cli.main([name, "--help"])
        assert e.value.code == 0
        assert f"tglean {name}" in capsys.readouterr().out


def test_a_network_is_evaluated_with_its_own_scaling(tmp_path):
    shipped = hl.scaling_for(None)
    assert np.array_equal(shipped["lo"], hl.load_scaling(hl.SHIPPED_SCALING)["lo"])
    assert np.array_equal(hl.scaling_for("exp2")["lo"], shipped["lo"])  # the shipped name too
    from pathlib import Path

    for name in (None, "exp2", hl.SHIPPED_NET, Path(hl.SHIPPED_NET)):  # names, str and Path
        net, what = hl.load_network(name)
        assert isinstance(net, tglean_rs.Network) and net.config.dims == 20 and what, name
        assert np.array_equal(hl.scaling_for(name)["lo"], shipped["lo"]), name  # its own scaling
    ck = tmp_path / "net.tgl"
    ck.write_bytes(b"")  # only the directory matters here
    assert hl.scaling_for(str(ck)) is None  # nothing beside it: the caller's fallback
    mine = {"lo": list(np.arange(20.0) - 30), "hi": list(np.arange(20.0) + 30)}
    (tmp_path / "scaling.json").write_text(json.dumps(mine))
    assert np.array_equal(hl.scaling_for(str(ck))["lo"], mine["lo"])
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"lo": [0.0] * 20, "hi": [1.0] * 20}))
    assert np.array_equal(hl.scaling_for(str(ck), str(other))["hi"], [1.0] * 20)
    for bad, why in (("{", "not JSON"), ("[]", "want an object"), ('{"lo": [0.0]}', "'lo' must be a list of 20"),
                     (json.dumps({"lo": [0.0] * 20}), "'hi' must be a list of 20"),
                     (json.dumps({"lo": [0.0] * 20, "hi": [1.0] * 19 + [0.0]}), r"hi\[19\] = 0.0 must be above lo\[19\]")):
        other.write_text(bad)
        with pytest.raises(ValueError, match=f"scaling file {other}: {why}"):
            hl.scaling_for(str(ck), str(other))
    with pytest.raises(ValueError, match="every hi must be above its lo"):
        hw.scale(np.zeros(20), np.zeros(20), np.zeros(20))
    assert hl.dim_weights() is None
    w = hl.dim_weights(4.0)
    assert len(w) == 20 and w[14] == w[15] == 4.0 and sum(w) == 18 + 8


def test_quick_keeps_the_options_given_and_records_its_data(tmp_path):
    """`exp2b --quick --iterations 50` ran 20 iterations; the record said demos_given: true
    whatever the demonstrations were."""
    exp2b.main(["--quick", "--iterations", "3", "--source", "teacher", "--out", str(tmp_path)])
    cfg = json.loads((tmp_path / "exp2b_teacher.json").read_text())["config"]
    assert (cfg["iterations"], cfg["n_each"], cfg["quick"]) == (3, 1, True)
    assert cfg["demos"] == "generated (data_seed 1, 1 each)"
    assert json.loads((tmp_path / "exp2b_teacher.json").read_text())["status"] == "complete"


def test_an_interrupted_exp2_run_does_not_leave_the_previous_complete_json(net, small_data, tmp_path, monkeypatch):
    sc = {"lo": small_data["lo"], "hi": small_data["hi"]}
    kw = dict(n_each=1, source="teacher", iterations=2, steps=10, demos=small_data, scaling=sc, verbose=False)
    exp2b.run(net, str(tmp_path), **kw)
    assert json.loads((tmp_path / "exp2b_teacher.json").read_text())["status"] == "complete"

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(exp2b, "_infer_demo", interrupted)
    with pytest.raises(KeyboardInterrupt):
        exp2b.run(net, str(tmp_path), **dict(kw, seed=5))
    doc = json.loads((tmp_path / "exp2b_teacher.json").read_text())
    assert doc["status"] == "incomplete" and doc["config"]["seed"] == 5
    assert (tmp_path / "exp2b_teacher.csv").read_text() == ""
