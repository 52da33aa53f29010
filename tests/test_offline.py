"""Offline regression of a recorded sequence (spec/planning.md "Plan sampling and execution":
one window covering the sequence, every row observed), through the Python API."""

import numpy as np
import pytest

import tglean_rs
from conftest import assert_call_interrupted
from tglean_rs import regress_sequence
from tglean_rs.worlds import mobile2d


@pytest.fixture(scope="module")
def net():
    return tglean_rs.shipped_network("exp1b")


def test_the_window_is_the_sequence(net):
    seq = mobile2d.dataset("gi_reach", seed=0)[0]  # (40, 5)
    r = regress_sequence(net, seq[:, :2], observed_dims=[0, 1], iterations=5)
    assert (r.window_start, r.past, r.current) == (0, 40, 40)
    assert r.plan.shape == (40, 5) and r.z_info.shape == (3, 40) and r.distal_p.shape == (40,)
    assert r.expected_fe == 0.0 and r.expected_rec == 0.0 and r.next_sensory is None
    assert r.evidence_fe == pytest.approx(r.free_energy, rel=1e-12)


def test_goals_are_read_off_whole_observed_trajectories(net):
    """Exteroception only, like goal inference, but the whole trajectory in one regression:
    the reach's goal x and category at the last row, and a ccw cycle. (A cw cycle is not
    asserted: from A = 0 its 91 rows mostly end in a reaching minimum, 1 of 5 seeds right;
    docs/results-exp1.md, "Offline regression".)"""
    reach = mobile2d.dataset("gi_reach", seed=0)
    for row in (0, 1):
        r = regress_sequence(net, reach[row, :, :2], observed_dims=[0, 1], samples=4)
        assert r.category == "reach", (row, r)
        assert abs(r.goal_x - reach[row, 0, 2]) <= 0.03, (row, r.goal_x, reach[row, 0, 2])
    ccw = mobile2d.dataset("gi_cycle", seed=0)[1]
    r = regress_sequence(net, ccw[:, :2], observed_dims=[0, 1], samples=16, threads=2)
    assert r.category == "ccw", r
    assert "category='ccw'" in repr(r), repr(r)
    one = regress_sequence(net, ccw[:, :2], observed_dims=[0, 1], samples=16, threads=1)
    assert np.array_equal(one.plans, r.plans)  # the thread count changes no bit


def test_every_dim_observed_fits_teaching_rows_as_training_did(net):
    """With every dim observed, the offline posterior reconstructs teaching rows of "a" (a
    reach, a ccw cycle) as closely as the posterior that training left (eps = 0), per dim, and
    finds the reach's distal step."""
    trained = net.posterior(eps_scale=0.0)["x"]
    data = mobile2d.dataset("a")
    for row in (3, 25):
        fit = regress_sequence(net, data[row], samples=16, threads=2)
        err = np.sqrt(np.mean((fit.plan[:, :4] - data[row, :, :4]) ** 2, axis=0))
        ref = np.sqrt(np.mean((trained[row, :, :4] - data[row, :, :4]) ** 2, axis=0))
        assert (err <= 1.25 * ref + 0.003).all(), (row, err, ref)
    assert fit.category == "ccw"
    reach = regress_sequence(net, data[3], samples=16, threads=2)
    assert abs(reach.distal_step - (np.argmax(data[3, :, 4]) + 1)) <= 1.0, reach.distal_step


def test_bad_sequences_raise(net):
    seq = mobile2d.dataset("gi_reach", seed=0)[0]
    with pytest.raises(tglean_rs.ShapeError, match=r"sequence.*\(steps, 2\)"):
        regress_sequence(net, seq, observed_dims=[0, 1])
    with pytest.raises(tglean_rs.ShapeError, match="sequence"):
        regress_sequence(net, seq[:, 0], observed_dims=[0])
    bad = seq.copy()
    bad[7, 1] = np.nan
    with pytest.raises(tglean_rs.NonFiniteError, match=r"sequence\[7, 1\] contains"):
        regress_sequence(net, bad)
    bad[7, 1] = 3.0
    with pytest.raises(tglean_rs.RangeError, match=r"sequence\[7, 1\] \(softmax range\) value 3"):
        regress_sequence(net, bad)
    with pytest.raises(ValueError, match="at least 2"):
        regress_sequence(net, seq[:1])
    with pytest.raises(ValueError, match="dim 5 out of range"):
        regress_sequence(net, seq[:, :2], observed_dims=[0, 5])
    with pytest.raises(ValueError, match="twice"):
        regress_sequence(net, seq[:, :2], observed_dims=[1, 1])
    with pytest.raises(ValueError, match="empty"):
        regress_sequence(net, seq[:, :0], observed_dims=[])
    with pytest.raises(ValueError, match="iterations"):
        regress_sequence(net, seq, iterations=0)


def test_ctrl_c_ends_an_offline_regression():
    setup = """
        import tglean_rs
        from tglean_rs.worlds import mobile2d
        net = tglean_rs.shipped_network("exp1b")
        seq = mobile2d.dataset("a")[0]
        """
    assert_call_interrupted(setup, "tglean_rs.regress_sequence(net, seq, iterations=10**7)")
