"""The regression engine through the Python API: closed-loop reaching and goal inference with
the authors' network and with a network trained by this project, batched samples, bad input."""

import re
import sys
from pathlib import Path

import numpy as np
import pytest

import tglean_rs
from conftest import run_interrupted
from tglean_rs import GoalInferencer, Network, NetworkConfig, Planner, run_episode
from tglean_rs.worlds import Mobile2D, mobile2d

SHIPPED = Path(tglean_rs.__file__).parent / "data" / "exp1b_a.tgl"


@pytest.fixture(scope="module")
def authors_net(reference_dir):
    return Network.from_libpvrnn(reference_dir / "parameters", NetworkConfig.experiment1())


@pytest.fixture(scope="module")
def our_net():
    if not SHIPPED.exists():
        pytest.skip(f"{SHIPPED} (the shipped 1B network) is not in this checkout")
    return Network.load(SHIPPED)


def reach(net, gx, seed=0):
    ep = run_episode(Planner(net, seed=seed), Mobile2D(), goal=(gx, 1.0), max_steps=80)
    return ep, float(np.hypot(*(ep.final_position - (gx, 0.9))))


def infer_reach(net, row):
    data = mobile2d.dataset("gi_reach", seed=0)
    results = GoalInferencer(net).run(data[row, :, :2])
    return results, float(data[row, 0, 2])


def test_closed_loop_reach_authors_network(authors_net):
    ep, err = reach(authors_net, 0.35)
    assert ep.stopped, "the stop rule never fired"
    assert err <= 0.02, err
    # One observation per call; the stopping call does not move: moves + 1 positions.
    assert ep.positions.shape == (len(ep.results), 2) and ep.observations.shape == (len(ep.results), 2)
    assert all(c == "reach" for c in ep.categories[-5:])
    assert np.isfinite(ep.free_energy).all() and np.isfinite(ep.expected_fe).all()


def test_goal_inference_reach_left_authors_network(authors_net):
    results, true_x = infer_reach(authors_net, 0)
    last = results[-1]
    assert last.category == "reach", last
    assert abs(last.goal_x - true_x) <= 0.03, (last.goal_x, true_x)


def test_closed_loop_reach_our_network(our_net):
    _, err = reach(our_net, 0.35)
    assert err <= 0.02, err


def test_goal_inference_reach_left_our_network(our_net):
    results, true_x = infer_reach(our_net, 0)
    assert results[-1].category == "reach"
    assert abs(results[-1].goal_x - true_x) <= 0.03, (results[-1].goal_x, true_x)


def small_net():
    cfg = NetworkConfig.from_toml_str(
        "[layers]\nd=[10,6]\nz=[2,2]\ntau=[2.0,4.0]\nw=[0.001,0.001]\n[output]\ndims=5\n"
    )
    net = Network(cfg, seed=0)
    net.train(mobile2d.dataset("lr8"), epochs=3)
    return net


def test_step_result_fields_and_batched_samples():
    net = small_net()
    p = Planner(net, window=70, iterations=5, samples=4, seed=1)
    r = p.step([-0.6747, 0.6403], [0.4, 1.0])
    assert r.plans.shape == (4, 70, 5) and r.plan.shape == (70, 5)
    assert r.best == int(np.argmin(r.free_energies))
    assert np.isclose(r.free_energy, r.free_energies[r.best])
    assert np.isclose(r.free_energy, r.evidence_fe + r.expected_fe + 0.0 * r.gamma)
    assert r.z_info.shape == (2, 70) and np.all(r.z_info >= -1e-9)
    assert r.distal_p.shape == (70,) and np.isclose(r.distal_p.sum(), 1.0)
    assert r.expected_goal.shape == (70, 2) and r.next_sensory.shape == (2,)
    assert r.category in ("reach", "cw", "ccw") and 0 <= r.category_confidence <= 1
    assert (r.window_start, r.past, r.current) == (0, 1, 1)
    # Same seed, same result; another seed, another.
    q = Planner(net, window=70, iterations=5, samples=4, seed=1).step([-0.6747, 0.6403], [0.4, 1.0])
    assert np.array_equal(q.plans, r.plans)
    s = Planner(net, window=70, iterations=5, samples=4, seed=2).step([-0.6747, 0.6403], [0.4, 1.0])
    assert not np.array_equal(s.plans, r.plans)


def test_window_slides_after_half():
    net = small_net()
    p = Planner(net, window=10, iterations=2)
    for i in range(7):
        r = p.step([-0.6747, 0.6403], [0.4, 1.0])
    assert (r.window_start, r.past, r.current) == (2, 5, 7)


def test_ttm_adds_gamma_to_the_free_energy():
    net = small_net()
    obs, goal = [-0.6747, 0.6403], [0.4, 1.0]
    r = Planner(net, iterations=3, ttm=0.1).step(obs, goal)
    parts = r.evidence_fe + r.expected_fe + 0.1 * r.gamma
    assert np.isclose(r.free_energy, parts) and 0.05 < r.gamma <= 1
    # One iteration from A = 0 with one seed: the same forward pass with and without TTM, so F
    # differs by exactly k gamma; with more iterations TTM's gradient changes the plan.
    plain, ttm = (Planner(net, iterations=1, ttm=k).step(obs, goal) for k in (0.0, 0.1))
    assert plain.gamma == 0.0 and ttm.evidence_fe == plain.evidence_fe
    assert np.isclose(ttm.free_energy - plain.free_energy, 0.1 * ttm.gamma, rtol=1e-9)
    plain3 = Planner(net, iterations=3).step(obs, goal)
    assert not np.array_equal(plain3.plan, r.plan)


def test_bad_planner_inputs():
    net = small_net()
    p = Planner(net, iterations=2)
    with pytest.raises(tglean_rs.ShapeError, match="observation"):
        p.step([0.1, 0.2, 0.3], [0.4, 1.0])
    with pytest.raises(tglean_rs.ShapeError, match="goal"):
        p.step([0.1, 0.2], [0.4])
    with pytest.raises(tglean_rs.NonFiniteError, match="observation"):
        p.step([np.nan, 0.2], [0.4, 1.0])
    with pytest.raises(tglean_rs.RangeError, match="goal"):
        p.step([0.1, 0.2], [0.4, 2.0])
    with pytest.raises(ValueError, match="iterations"):
        Planner(net, iterations=0)
    with pytest.raises(ValueError, match="samples = 0 must be >= 1"):
        Planner(net, samples=0)
    with pytest.raises(ValueError, match="samples = -1 must be >= 1"):
        Planner(net, samples=-1)
    with pytest.raises(ValueError, match="window"):
        Planner(net, window=1)
    with pytest.raises(ValueError, match="lr"):
        Planner(net, lr=-1.0)
    with pytest.raises(ValueError, match="threads"):
        Planner(net, threads=0)
    with pytest.raises(ValueError, match="window 1000000000 x 16 samples needs"):
        Planner(net, window=10**9, samples=16)
    with pytest.raises(ValueError, match="window 70 x 10000000 samples needs"):
        Planner(net, samples=10**7)  # parts of 16 each fit; all of them do not
    Planner(net, seed=2**64 - 1)  # every u64 seed
    with pytest.raises(ValueError, match="seed = 18446744073709551616 must be at most"):
        Planner(net, seed=2**64)
    for kw, least in (("iterations", 1), ("samples", 1), ("seed", 0), ("threads", 1), ("window", 2)):
        with pytest.raises(ValueError, match=f"{kw} = -1 must be >= {least}"):
            Planner(net, **{kw: -1})
    with pytest.raises(ValueError, match="restarts = -2 must be >= 0"):
        GoalInferencer(net, restarts=-2)
    with pytest.raises(ValueError, match=r"sensory_dims\[1\] = -1 must be >= 0"):
        Planner(net, sensory_dims=[0, -1])
    with pytest.raises(ValueError, match="marker_dim = -4 must be >= 0"):
        GoalInferencer(net, marker_dim=-4)
    with pytest.raises(ValueError, match=r"observed_dims\[0\] = -1 must be >= 0"):
        tglean_rs.regress_sequence(net, np.zeros((3, 1)), observed_dims=[-1])
    for t in (2.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="distal_threshold = .* must be a probability"):
            Planner(net, distal_threshold=t)
    with pytest.raises(ValueError, match="must not be empty"):
        GoalInferencer(net, observed_dims=[])
    # a network without Experiment 1's layout: the message names each class's own argument
    other = Network(NetworkConfig.from_toml_str("[layers]\nd=[4]\nz=[1]\ntau=[1.0]\nw=[0.1]\n[output]\ndims=3\n"))
    with pytest.raises(ValueError, match="3-dim network needs observed_dims and goal_dims"):
        GoalInferencer(other)
    with pytest.raises(ValueError, match="3-dim network needs sensory_dims and goal_dims"):
        Planner(other)
    with pytest.raises(ValueError, match="iterations = -3 must be >= 1"):
        p.step([0.1, 0.2], [0.4, 1.0], iterations=-3)
    gi = GoalInferencer(net, iterations=2)
    with pytest.raises(tglean_rs.ShapeError, match="observations"):
        gi.run(np.zeros((5, 3)))
    with pytest.raises(TypeError):
        run_episode(object(), Mobile2D(), goal=(0.4, 1.0))
    with pytest.raises(ValueError, match="goal"):
        run_episode(p, Mobile2D())


def test_a_diverging_call_raises_instead_of_returning_nan(our_net):
    """A step size or TTM weight far too large makes every sample's posterior non-finite: the
    call raises (never a NaN plan, nor a goal read from one) and the next call starts again at
    A = 0, so a sane call on the same engine still works."""
    obs = [-0.6747, 0.6403]
    for make, call in ((lambda: Planner(our_net, lr=1e30, iterations=3), lambda e: e.step(obs, [0.35, 1.0])),
                       (lambda: Planner(our_net, ttm=1e300, iterations=3, samples=3), lambda e: e.step(obs, [0.35, 1.0])),
                       (lambda: GoalInferencer(our_net, lr=1e30, iterations=3), lambda e: e.step(obs))):
        with pytest.raises(tglean_rs.NonFiniteError, match="diverged.*a lower lr may help"):
            call(make())
    with pytest.raises(tglean_rs.NonFiniteError, match="diverged"):
        run_episode(Planner(our_net, lr=1e30, iterations=3), Mobile2D(), goal=(0.35, 1.0), max_steps=3)
    with pytest.raises(tglean_rs.NonFiniteError, match="diverged"):
        tglean_rs.regress_sequence(our_net, np.tile(obs, (4, 1)), observed_dims=[0, 1], lr=1e30, iterations=3)
    p = Planner(our_net, lr=1e30, iterations=2)
    with pytest.raises(tglean_rs.NonFiniteError):
        p.step(obs, [0.35, 1.0])
    r = p.step(obs, [0.35, 1.0], iterations=1)  # from A = 0 again: one step of any size is finite
    assert np.isfinite(r.free_energy) and np.all(np.isfinite(r.plan)) and r.past == 2


def test_a_bad_observation_is_named_where_the_caller_put_it(our_net):
    """A sequence is checked whole before any step, its bad entry named [row, col]; a single
    observation's index is the caller's order, not the network's dims."""
    seq = np.tile([-0.5, 0.6], (10, 1))
    seq[6, 1] = 3.0
    gi, calls = GoalInferencer(our_net, iterations=2), []
    with pytest.raises(tglean_rs.RangeError, match=r"observations\[6, 1\] \(softmax range\) value 3"):
        gi.run(seq, callback=calls.append)
    assert calls == []  # no step ran
    seq[6, 1] = np.nan
    with pytest.raises(tglean_rs.NonFiniteError, match=r"sequence\[6, 1\] contains"):
        tglean_rs.regress_sequence(our_net, seq, observed_dims=[0, 1], iterations=2)
    with pytest.raises(tglean_rs.RangeError, match=r"observation \(softmax range\) value 5 at flat index 1"):
        Planner(our_net, sensory_dims=[1, 0], iterations=2).step([0.0, 5.0], (0.35, 1.0))
    with pytest.raises(tglean_rs.RangeError, match=r"goal \(softmax range\) value 2 at flat index 0"):
        Planner(our_net, iterations=2).step([0.0, 0.5], (2.0, 1.0))


def test_z_information_stays_finite_where_sigma_underflows(our_net):
    """A large step drives some log sigma_q so low that sigma_q is 0 in f32: the Z information
    KL[q || N(0, 1)] is taken from log sigma_q, so it stays finite (and large) like the KL terms."""
    obs = [-0.5, 0.6]
    for e, call in ((Planner(our_net, iterations=200, lr=10.0), lambda e: e.step(obs, (0.35, 1.0))),
                    (GoalInferencer(our_net, iterations=200, lr=30.0), lambda e: e.step(obs))):
        r = call(e)
        z = np.asarray(r.z_info)
        assert np.isfinite(r.free_energy) and np.all(np.isfinite(z)), type(e).__name__
        assert z.max() > 50  # such a posterior is far from N(0, 1): the value is not clipped away


def test_a_stop_during_a_diverging_call_is_what_it_raises(our_net):
    """A stop request (Ctrl-C's, from another thread) taken during a call that then diverges is
    what the call raises, and no later call raises it again."""
    import threading

    from tglean_rs import _core

    obs = [-0.6747, 0.6403]
    p = Planner(our_net, lr=1e30, iterations=10**7)  # NaN within a few iterations
    stopper = threading.Timer(0.5, _core._request_stop, args=(True,))
    stopper.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            p.step(obs, [0.35, 1.0])
    finally:
        stopper.join()
        _core._request_stop(False)
    r = p.step(obs, [0.35, 1.0], iterations=1)
    assert np.isfinite(r.free_energy) and r.past == 2


def test_bools_are_refused_where_numbers_are_taken():
    """`samples=True` ran one sample and `lr=True` planned with a step of 1: PyO3's own int and
    float conversions take a bool as 1. Every numeric argument now refuses bools (numpy's too)
    with a TypeError that PyO3 notes with the argument's name; numpy numbers still pass."""
    net = small_net()
    obs, goal = [-0.6747, 0.6403], [0.4, 1.0]
    calls = {
        "samples": lambda v: Planner(net, samples=v),
        "iterations": lambda v: Planner(net, iterations=v),
        "window": lambda v: GoalInferencer(net, window=v),
        "seed": lambda v: Network(NetworkConfig.experiment1(), seed=v),
        "restarts": lambda v: GoalInferencer(net, samples=2, restarts=v),
        "threads": lambda v: tglean_rs.regress_sequence(net, np.zeros((3, 2)), threads=v),
        "lr": lambda v: Planner(net, lr=v),
        "kappa": lambda v: Planner(net, kappa=v),
        "ttm": lambda v: Planner(net, ttm=v),
        "time_budget": lambda v: Planner(net, iterations=2).step(obs, goal, time_budget=v),
        "sensory_dims": lambda v: Planner(net, sensory_dims=[v, 0]),
        "marker_dim": lambda v: GoalInferencer(net, marker_dim=v),
        "dim_weights": lambda v: Planner(net, dim_weights=[1.0, v]),
        "epochs": lambda v: NetworkConfig.experiment1().with_train(epochs=v),
        "beta1": lambda v: NetworkConfig.experiment1().with_train(beta1=v),
        "steps": lambda v: net.prior(v),
        "eps_scale": lambda v: net.posterior(eps_scale=v),
        "max_step": lambda v: Mobile2D().step_toward(0.5, 0.5, max_step=v),
    }
    for arg, call in calls.items():
        for v in (True, np.bool_(True)):
            with pytest.raises(TypeError, match="not a bool") as e:
                call(v)
            if sys.version_info >= (3, 11):  # exception notes
                assert e.value.__notes__ == [f"while processing '{arg}'"], arg
    for call, says in ((lambda: Planner(net, lr=np.array(True)), "not a bool"),
                       (lambda: Planner(net, iterations=2).step(obs, (0.4, True)), r"goal\[1\] is one"),
                       (lambda: Planner(net, iterations=2).step(np.array([True, False]), goal), "observation is one"),
                       (lambda: GoalInferencer(net, iterations=2).run([[0.1, 0.2], [0.3, np.True_]]),
                        r"observations\[1, 1\] is one"),
                       # run_episode converts them itself: the bindings would see 1.0
                       (lambda: run_episode(Planner(net, iterations=2), Mobile2D(), goal=(0.4, True)), "goal: want"),
                       (lambda: run_episode(GoalInferencer(net, iterations=2), Mobile2D(),
                                            trajectory=np.array([[0.5, 0.2], [True, 0.3]], dtype=object)),
                        "trajectory: want")):
        with pytest.raises(TypeError, match=says):
            call()
    # other wrong types say what was given (PyO3: "'float' object cannot be interpreted as an integer")
    for call, says in ((lambda: Planner(net, samples=1.5), "want an int, got 1.5"),
                       (lambda: Planner(net, lr="0.04"), "want a number, got '0.04'")):
        with pytest.raises(TypeError, match=re.escape(says)):
            call()
    assert Planner(net, iterations=np.int64(2), samples=np.int32(2), lr=np.float32(0.04),
                   kappa=1, sensory_dims=[np.int64(0), 1]).step(obs, goal).iterations == 2


def test_sizes_that_would_overflow_are_refused():
    """A time budget beyond the clock's range (1e300 s raised a PanicException), and a batch
    whose parts' weight copies alone outgrow the working-memory limit (it aborted)."""
    net = small_net()
    obs, goal = [-0.6747, 0.6403], [0.4, 1.0]
    with pytest.raises(ValueError, match="time_budget = 1e300 must be .* at most 1e9"):
        Planner(net, time_budget=1e300)
    with pytest.raises(ValueError, match="at most 1e9"):
        Planner(net, iterations=2).step(obs, goal, time_budget=1e19)
    with pytest.raises(ValueError, match="at most 1e9"):
        tglean_rs.regress_sequence(net, np.zeros((3, 5)), time_budget=1e300)
    assert Planner(net, iterations=2, time_budget=1e9).step(obs, goal).iterations == 2
    wide = Network(NetworkConfig.from_toml_str(
        "[layers]\nd=[1000]\nz=[1]\ntau=[2.0]\nw=[0.001]\n[output]\ndims=5\n"), seed=0)
    with pytest.raises(ValueError, match="window 2 x 5000 samples needs .* working memory"):
        Planner(wide, window=2, samples=5000)


def test_per_call_iterations_and_time_budget():
    net = small_net()
    p = Planner(net, iterations=4)
    assert p.step([-0.6747, 0.6403], [0.4, 1.0]).iterations == 4
    assert p.step([-0.6747, 0.6403], [0.4, 1.0], iterations=2).iterations == 2
    # A budget far below the work asked for ends the call early (after at least one iteration).
    slow = Planner(net, iterations=10_000_000, time_budget=0.02)
    r = slow.step([-0.6747, 0.6403], [0.4, 1.0])
    assert 1 <= r.iterations < 10_000_000 and np.isfinite(r.free_energy)
    r = slow.step([-0.6747, 0.6403], [0.4, 1.0], time_budget=1e-9)
    assert r.iterations == 1
    gi = GoalInferencer(net, iterations=3)
    assert gi.step([-0.6747, 0.6403], iterations=1).iterations == 1
    with pytest.raises(ValueError, match="iterations"):
        p.step([-0.6747, 0.6403], [0.4, 1.0], iterations=0)
    with pytest.raises(ValueError, match="time_budget"):
        p.step([-0.6747, 0.6403], [0.4, 1.0], time_budget=-1.0)
    with pytest.raises(ValueError, match="time_budget"):
        Planner(net, time_budget=float("nan"))


def test_plan_smoothing_blends_the_last_three_plans():
    net = small_net()
    plain = Planner(net, iterations=2, seed=3)
    smooth = Planner(net, iterations=2, seed=3, smooth=True)
    assert smooth.smooth and not plain.smooth
    obs, goal = [-0.6747, 0.6403], [0.4, 1.0]
    windows = []
    for _ in range(4):
        a, b = plain.step(obs, goal), smooth.step(obs, goal)
        assert a.smoothed is None
        # Smoothing changes what is executed, not the optimisation.
        assert np.array_equal(a.plan, b.plan)
        windows.append((b.window_start, b.plan))
    assert b.smoothed.shape == (5, 5)
    nxt = b.window_start + b.past  # global row of the next step
    u = np.array([0.0, 0.2, 0.4, 0.6, 0.8])
    for h in range(5):
        g = nxt + h
        rows = [plan[g - s] for s, plan in windows[-3:]]
        want = (1 - u[h]) * np.mean(rows, axis=0) + u[h] * windows[-1][1][g - windows[-1][0]]
        assert np.allclose(b.smoothed[h], want), h
    assert np.allclose(b.next_sensory, b.smoothed[0, :2])


def test_commit_optimises_the_first_calls_best_sample_alone():
    net = small_net()
    obs, goal = [-0.6747, 0.6403], [0.4, 1.0]
    for seed in range(3):
        free = Planner(net, iterations=3, samples=4, seed=seed, commit=False)
        kept = Planner(net, iterations=3, samples=4, seed=seed)  # commits by default
        assert kept.commit and not free.commit
        # The first call is the batch's, and the choice its lowest-F_plan sample.
        a, b = free.step(obs, goal), kept.step(obs, goal)
        assert np.array_equal(a.plans, b.plans) and np.array_equal(a.free_energies, b.free_energies)
        assert b.best == a.best == int(np.argmin(a.free_energies))
        # From then on only the chosen sample is optimised: results hold it alone.
        for _ in range(6):
            a, b = free.step(obs, goal), kept.step(obs, goal)
            assert a.plans.shape[0] == 4 and a.best == int(np.argmin(a.free_energies))
            assert b.plans.shape[0] == 1 and b.best == 0 and b.free_energies.shape == (1,)
            assert np.array_equal(b.plan, b.plans[0]) and np.isclose(b.free_energy, b.free_energies[0])
        # After a reset the planner is as new: the whole batch, a fresh choice.
        kept.reset()
        r, fresh = kept.step(obs, [0.7, 1.0]), Planner(net, iterations=3, samples=4, seed=seed).step(obs, [0.7, 1.0])
        assert r.plans.shape[0] == 4
        assert np.array_equal(r.plans, fresh.plans) and r.best == fresh.best


def test_run_episode_can_ignore_the_stop_rule(our_net):
    ep = run_episode(Planner(our_net, iterations=60, seed=0), Mobile2D(), goal=(0.35, 1.0),
                     max_steps=60)
    assert ep.stopped and len(ep.results) < 60
    ep2 = run_episode(Planner(our_net, iterations=60, seed=0), Mobile2D(), goal=(0.35, 1.0),
                      max_steps=len(ep.results) + 3, stop=False)
    assert len(ep2.results) == len(ep.results) + 3 and ep2.stopped


def test_an_episode_that_fails_keeps_what_it_did(our_net):
    """An exception mid-episode carries the episode so far: a driven agent that goes into the
    bottom-left corner observes a bearing outside the network's range (RangeError), and a
    Ctrl-C (here raised by the callback) keeps the calls made before it."""
    w = Mobile2D()
    corner = np.linspace(w.position, [0.02, 0.05], 12)
    with pytest.raises(tglean_rs.RangeError, match="outside the allowed range") as info:
        run_episode(GoalInferencer(our_net, iterations=3), w, trajectory=corner)
    ep = info.value.episode
    n = len(ep.results)
    assert 1 <= n < len(corner) - 1
    assert ep.observations.shape == (n + 1, 2) and abs(ep.observations[-1, 0]) > 1.25
    assert ep.positions.shape == (n + 1, 2) and np.allclose(ep.positions, corner[: n + 1], atol=1e-6)
    if sys.version_info >= (3, 11):  # add_note
        assert any("partial Episode" in note for note in info.value.__notes__)

    def interrupt(step, r):
        if step == 2:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt) as info:
        run_episode(Planner(our_net, iterations=5), Mobile2D(), goal=(0.35, 1.0), callback=interrupt)
    ep = info.value.episode
    assert len(ep.results) == 3 and ep.positions.shape == (3, 2) and ep.observations.shape == (3, 2)

    class Blind(Mobile2D):  # fails before the first call: empty arrays of the right shapes
        def observe(self):
            raise RuntimeError("no sensor")
    with pytest.raises(RuntimeError) as info:
        run_episode(Planner(our_net, iterations=2), Blind(), goal=(0.35, 1.0))
    ep = info.value.episode
    assert ep.results == [] and ep.positions.shape == (1, 2) and ep.observations.shape == (0, 2)
    assert ep.plans.shape == (0, 0, 0)
    ep = run_episode(GoalInferencer(our_net, iterations=2), Mobile2D(), trajectory=np.zeros((0, 2)))
    assert ep.observations.shape == (0, 2) and ep.positions.shape == (1, 2)
    # the observed agent starts where its trajectory does (not at the world's default start)
    path = np.linspace([0.2, 0.2], [0.25, 0.3], 4)
    ep = run_episode(GoalInferencer(our_net, iterations=2), Mobile2D(), trajectory=path)
    there = Mobile2D()
    there.reset(x=0.2, y=0.2)
    assert np.allclose(ep.positions, path, atol=1e-6) and np.allclose(ep.observations[0], there.observe())

    class Wrong(Mobile2D):  # observes 3 values: the Planner's ShapeError is what propagates
        def observe(self):
            return np.zeros(3)
    with pytest.raises(tglean_rs.ShapeError) as info:
        run_episode(Planner(our_net, iterations=2), Wrong(), goal=(0.35, 1.0))
    assert len(info.value.episode.observations) == 1 and info.value.episode.observations[0].shape == (3,)


def test_ttm_episode_reaches_the_goal_with_the_stop_rule_off(our_net):
    # The README's TTM line: the stop rule is off (TTM's plans fire it early), the step limit ends
    # the episode, and the agent is then at the goal.
    ep = run_episode(Planner(our_net, ttm=0.1, seed=0), Mobile2D(), goal=(0.35, 1.0), max_steps=45,
                     stop=False)
    assert len(ep.results) == 45
    assert np.hypot(*(ep.final_position - (0.35, 0.9))) <= 0.03, ep.final_position


def _expectation_bias_inverse(v):
    """numpy copy of the spec's coding (10 bins on [-1.25, 1.25], sigma 0.05) and the inverse of
    v -> decode(encode(v)), to check the engine's calibrated decoding independently."""
    r = np.linspace(-0.1, 1.1, 10)
    grid = np.linspace(-1.25, 1.25, 20001)
    y = np.exp(-(r[None, :] - ((grid + 1.25) / 2.5)[:, None]) ** 2 / 0.05)
    g = (y / y.sum(1, keepdims=True) * r).sum(1) * 2.5 - 1.25
    return np.interp(v, g, grid)


def test_calibrated_decode_inverts_the_expectation_bias(our_net):
    plain = Planner(our_net, iterations=30, seed=4)
    cal = Planner(our_net, iterations=30, seed=4, calibrated_decode=True)
    assert cal.calibrated_decode and not plain.calibrated_decode
    obs = mobile2d.to_polar(np.array([[0.5, 0.1]]))[0]
    a, b = plain.step(obs, (0.3, 1.0)), cal.step(obs, (0.3, 1.0))
    # Same optimisation (the objective does not change), only the returned decoding differs.
    assert a.free_energy == pytest.approx(b.free_energy, rel=1e-12)
    np.testing.assert_allclose(b.plan, _expectation_bias_inverse(a.plan), atol=2e-5)
    # The bias is towards the centre, so the calibrated plan is farther out where |v| is large
    # (below 1.1: beyond g(1.25) = 1.146 the calibration clamps to the range end).
    far = (np.abs(a.plan) > 0.5) & (np.abs(a.plan) < 1.1)
    assert far.any()
    assert np.all(np.abs(b.plan[far]) > np.abs(a.plan[far]))
    # The reach category decodes to ~0.963 plainly and to ~1 calibrated.
    assert a.category == b.category == "reach"
    inf = GoalInferencer(our_net, iterations=5, calibrated_decode=True)
    assert inf.calibrated_decode


def test_dim_weights_scale_each_dims_reconstruction_error(our_net):
    obs = mobile2d.to_polar(np.array([[0.5, 0.1]]))[0]

    def first_iteration(weights):
        p = Planner(our_net, iterations=1, seed=3, dim_weights=weights)
        return p.step(obs, (0.4, 1.0))

    one, two, no_sensory = first_iteration(None), first_iteration([2.0] * 5), first_iteration([0, 0, 1, 1, 1])
    # Same noise, same first forward pass: the reconstruction terms scale with the weights.
    assert two.evidence_rec == pytest.approx(2 * one.evidence_rec, rel=1e-6)
    assert two.expected_rec == pytest.approx(2 * one.expected_rec, rel=1e-6)
    # Zero weight on the sensory dims leaves the goal dims' error: smaller evidence, and the
    # future rows (goal dims only) unchanged.
    assert 0 < no_sensory.evidence_rec < one.evidence_rec
    assert no_sensory.expected_rec == pytest.approx(one.expected_rec, rel=1e-9)
    assert Planner(our_net, dim_weights=[3, 1, 1, 1, 1]).dim_weights == [3, 1, 1, 1, 1]
    assert Planner(our_net).dim_weights is None
    for bad in ([1.0, 1.0], [1, -1, 1, 1, 1], [float("nan")] * 5):
        with pytest.raises(ValueError, match="dim_weights"):
            Planner(our_net, dim_weights=bad)
    with pytest.raises(ValueError, match="dim_weights"):
        GoalInferencer(our_net, dim_weights=[1.0])
    # a dim in two roles names both (the 5-dim default marker_dim is 4)
    with pytest.raises(ValueError, match=r"dim 4 is in both goal_dims \[2, 3, 4\] and marker_dim \[4\]"):
        Planner(our_net, goal_dims=[2, 3, 4])
    with pytest.raises(ValueError, match=r"dim 1 is in both sensory_dims \[0, 1\] and goal_dims \[1, 2\]$"):
        Planner(our_net, goal_dims=[1, 2])  # no marker in it: no marker hint
    with pytest.raises(ValueError, match=r"dim 2 is in both observed_dims \[2\] and goal_dims \[2, 3\]"):
        GoalInferencer(our_net, observed_dims=[2])
    # weights the engine's f32 cannot hold are refused when built, not reported as a divergence
    with pytest.raises(ValueError, match=r"dim_weights\[0\] = 1e39 must be >= 0 and finite in f32"):
        Planner(our_net, dim_weights=[1e39] * 5)
    with pytest.raises(ValueError, match=r"kappa = 1e300 must be >= 0 and finite in f32"):
        GoalInferencer(our_net, kappa=1e300)


def test_restarts_let_goal_inference_leave_the_reaching_basin(our_net):
    # The teaching cw row observed: warm-started samples stay in the default (reaching) basin
    # while the loop is observed; one fresh sample per step finds the cycle. 4 samples x 200
    # iterations, "cw" over the last 10 steps: 76 of 96 seeds with one restart (session 16),
    # 0 of 8 without. Seeds 1 and 3 are among the 76, and fail without restarts. The seeds are
    # picked for the noise stream of session 16: a change to the stream needs them re-picked.
    cw = np.ascontiguousarray(mobile2d.dataset("a")[26, :, :2])
    for seed in (1, 3):
        last = {}
        for restarts in (0, 1):
            gi = GoalInferencer(our_net, iterations=200, samples=4, restarts=restarts, seed=seed)
            last[restarts] = [r.category for r in gi.run(cw)][-10:]
        assert last[1] == ["cw"] * 10, (seed, last)
        assert last[0] != ["cw"] * 10, (seed, last)
    with pytest.raises(ValueError, match="restarts"):
        GoalInferencer(our_net, samples=2, restarts=2)


def test_goal_inference_run_reports_each_step_and_can_stop_early(our_net):
    obs = mobile2d.dataset("gi_reach", seed=0)[0, :12, :2]
    seen = []
    full = GoalInferencer(our_net, iterations=5).run(obs, callback=seen.append)
    assert [r.current for r in seen] == list(range(1, 13)) and len(full) == 12
    assert all(a is b for a, b in zip(seen, full))  # the very results returned
    part = GoalInferencer(our_net, iterations=5).run(obs, callback=lambda r: r.current < 4)
    assert [r.current for r in part] == [1, 2, 3, 4]
    assert len(GoalInferencer(our_net, iterations=5).run(obs, callback=lambda r: 0)) == 12  # only False stops
    assert part[3].goal_x == full[3].goal_x  # the same steps, only fewer


def test_a_call_into_a_busy_inferencer_says_why(our_net):
    """A second call into an object that is in a call (here from run's callback; the same on
    another thread) raises a RuntimeError that says so, not PyO3's 'Already borrowed'."""
    gi = GoalInferencer(our_net, iterations=2)
    obs = mobile2d.dataset("gi_reach", seed=0)[0, :3, :2]
    with pytest.raises(RuntimeError, match="this GoalInferencer is in use by another call"):
        gi.run(obs, callback=lambda r: gi.step(obs[0]))
    with pytest.raises(RuntimeError, match="this GoalInferencer is in use by another call"):
        gi.run(obs, callback=lambda r: gi.reset())
    with pytest.raises(RuntimeError, match="this GoalInferencer is in use by another call"):
        gi.run(obs, callback=lambda r: gi.observed_dims)  # its attributes too
    assert len(gi.run(obs)) == 3  # and it works on
    # a Planner's attributes read from another thread during its call (ended by a stop request
    # once seen)
    import threading
    import time

    from tglean_rs import _core

    p, seen = Planner(our_net, iterations=10**6), []

    def call():
        try:
            p.step([-0.6747, 0.6403], [0.35, 1.0])
        except KeyboardInterrupt:
            pass
    t = threading.Thread(target=call)
    t.start()
    try:
        while t.is_alive() and not seen:
            try:
                p.window
            except RuntimeError as e:
                seen.append(str(e))
            time.sleep(0.005)
    finally:
        _core._request_stop(True)
        t.join()
        _core._request_stop(False)
    assert seen and "this Planner is in use by another call" in seen[0], seen
    assert p.window == 70


def test_ctrl_c_ends_a_long_planning_call():
    """A call of 10^7 iterations (about 15 minutes) ends within a fraction of a second of
    SIGINT with KeyboardInterrupt; the planner then works on. The same for goal inference."""
    import textwrap

    script = textwrap.dedent(
        """
        import signal, threading, time
        signal.signal(signal.SIGINT, signal.default_int_handler)
        # imported first off the main thread: signals must still be looked for on the main one
        t = threading.Thread(target=lambda: __import__("tglean_rs")); t.start(); t.join()
        import tglean_rs
        net = tglean_rs.shipped_network("exp1b")
        p = tglean_rs.Planner(net, iterations=10**7, samples=20, threads=2)
        g = tglean_rs.GoalInferencer(net, iterations=10**7)
        print("ready", flush=True)
        for what, call in (("plan", lambda: p.step([-0.6747, 0.6403], [0.35, 1.0])),
                           ("infer", lambda: g.run([[-0.6747, 0.6403]] * 3))):
            t0 = time.perf_counter()
            try:
                call()
            except KeyboardInterrupt:
                print(what, "stopped after", round(time.perf_counter() - t0, 2), flush=True)
            signal.signal(signal.SIGINT, signal.default_int_handler)
            if what == "plan":
                print("again", p.step([-0.6747, 0.6403], [0.35, 1.0], iterations=2).iterations, flush=True)
                print("ready", flush=True)
        """
    )
    code, out, err = run_interrupted(script, after=1.0, again=1.0)
    lines = out.decode().splitlines()
    assert code == 0 and lines[0].startswith("plan stopped after"), (out, err)
    assert float(lines[0].split()[-1]) < 3.0, lines
    assert lines[1] == "again 2" and lines[2] == "ready", lines
    assert lines[3].startswith("infer stopped after") and float(lines[3].split()[-1]) < 3.0, lines


def test_a_stop_request_ends_calls_before_they_change_anything():
    """``_core._request_stop(True)``: every training, planning and inference call raises
    KeyboardInterrupt at once, the planner not having taken the observation."""
    from tglean_rs import _core

    net = small_net()
    p, g = Planner(net, iterations=2), GoalInferencer(net, iterations=2)
    epoch, weights = net.epoch, net.parameters()
    _core._request_stop(True)
    try:
        for call in (lambda: p.step([-0.6, 0.6], [0.4, 1.0]), lambda: g.step([-0.6, 0.6]),
                     lambda: g.run(np.zeros((3, 2))), lambda: net.train(mobile2d.dataset("lr8"), epochs=1)):
            with pytest.raises(KeyboardInterrupt, match="stop requested"):
                call()
        assert p.observed == 0
    finally:
        _core._request_stop(False)
    assert net.epoch == epoch and all(np.array_equal(v, weights[k]) for k, v in net.parameters().items())
    r = p.step([-0.6, 0.6], [0.4, 1.0])
    assert r.iterations == 2 and p.observed == 1
    # as if the stopped calls had never been made
    assert np.array_equal(r.plan, Planner(net, iterations=2).step([-0.6, 0.6], [0.4, 1.0]).plan)


def test_inputs_that_numpy_would_bend_are_refused_by_type():
    """numpy took "0.5" as 0.5, dropped an imaginary part with a warning, turned None into NaN
    (reported as a shape or non-finite error) and read a masked array's masked values."""
    net = small_net()
    p = Planner(net, iterations=2)
    obs, goal = [-0.6747, 0.6403], (0.4, 1.0)
    for bad_obs, says in ((np.array([-0.6 + 5j, 0.6]), "observation: want real numbers, got an array of complex128"),
                          (["-0.6", "0.6"], "observation: want real numbers, got an array of <U4"),
                          ([-0.6, None], "observation: want real numbers, got None in it"),
                          (np.ma.array(obs, mask=[True, False]), "observation: a masked array"),
                          ([np.ma.array([0.1], mask=[False]), np.ma.array([0.2], mask=[True])],
                           "a masked array with masked values (observation[1])")):
        with pytest.raises(TypeError, match=re.escape(says)):
            p.step(bad_obs, goal)
    with pytest.raises(TypeError, match="goal: want real numbers, got None"):
        p.step(obs, None)
    # what numpy reads as real numbers still passes: f32, ints, an object array of reals (big
    # ints, Fractions, Decimals, a frame's nullable floats), a masked array with nothing masked
    from decimal import Decimal
    from fractions import Fraction

    first = Planner(net, iterations=2, seed=3).step(obs, goal).plan
    for same_obs, same_goal in ((np.array(obs, dtype=np.float32), np.array([0.4, 1])),
                                (np.array(obs, dtype=object), [Fraction(2, 5), 10**0]),
                                (np.ma.array(obs, mask=[False, False]), [Decimal("0.4"), 1])):
        again = Planner(net, iterations=2, seed=3).step(same_obs, same_goal).plan
        assert np.allclose(again, first, atol=1e-6)
    # run_episode converts goal and trajectory itself: the same refusals there
    for kw, says in ((dict(goal=["0.4", "1"]), "goal: want real numbers"),
                     (dict(goal=np.array([0.4 + 3j, 1.0])), "goal: want real numbers"),
                     (dict(goal=np.ma.array([0.4, 1.0], mask=[0, 1])), "goal: a masked array")):
        with pytest.raises(TypeError, match=says):
            run_episode(Planner(net, iterations=2), Mobile2D(), **kw)
    with pytest.raises(TypeError, match="trajectory: want real numbers"):
        run_episode(GoalInferencer(net, iterations=2), Mobile2D(), trajectory=[["0.5", "0.2"], ["0.5", "0.25"]])
    with pytest.raises(ValueError, match="trajectory is for a GoalInferencer"):
        run_episode(Planner(net, iterations=2), Mobile2D(), goal=goal, trajectory=[[0.2, 0.2]])
