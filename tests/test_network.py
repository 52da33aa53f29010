"""The PV-RNN's Python API: reference reproduction, training, checkpoints, bad input."""

import os
import signal
import stat
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import tglean_rs
from conftest import run_interrupted
from tglean_rs import Network, NetworkConfig


def small_config(dims=3, bins=6):
    return NetworkConfig.from_toml_str(
        textwrap.dedent(
            f"""
            [layers]
            d = [12, 8]
            z = [3, 2]
            tau = [2.0, 4.0]
            w = [0.001, 0.001]
            [output]
            dims = {dims}
            bins = {bins}
            """
        )
    )


def toy_data(n=4, steps=15, dims=3, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, steps)
    phase = rng.uniform(0, 2 * np.pi, size=(n, 1, dims))
    return 0.8 * np.sin(t[None, :, None] + phase)


# ---- 1. the forward pass against the authors' outputs -------------------------------------


def test_reference_outputs_reproduced(reference_dir):
    net = Network.from_libpvrnn(reference_dir / "parameters", NetworkConfig.experiment1())
    out = reference_dir / "outputs_eps0"
    post = net.posterior(eps_scale=0.0)
    prior = net.prior(70, eps_scale=0.0, samples=27)
    worst = {}
    for mode, g, qs in (("post", post, True), ("prior", prior, False)):
        pairs = [("x", g["x"]), ("sm", g["softmax"])]
        for l, lay in enumerate(g["layers"], start=1):
            names = ["d", "mup", "sigmap"] + (["muq", "sigmaq"] if qs else [])
            keys = ["d", "mu_p", "sigma_p"] + (["mu_q", "sigma_q"] if qs else [])
            pairs += [(f"layer{l}_{n}", lay[k]) for n, k in zip(names, keys)]
        for name, ours in pairs:
            ref = np.load(out / f"{mode}_{name}.npy")
            assert ours.shape == ref.shape, name
            err = np.abs(ours - ref)
            if "sigma" in name:  # relative above 1 (values reach 36): see tests/reference.rs
                err = err / np.maximum(np.abs(ref), 1.0)
            worst[f"{mode}_{name}"] = float(err.max())
    bad = {k: v for k, v in worst.items() if v > 1e-5}
    assert not bad, bad


def test_an_imported_network_records_where_it_came_from(reference_dir, data_dir, tmp_path):
    """from_libpvrnn's network names the authors' checkpoint (epoch 0 alone did not tell an
    imported network from an untrained one), through training and a checkpoint."""
    net = Network.from_libpvrnn(reference_dir / "parameters", NetworkConfig.experiment1())
    where = str((reference_dir / "parameters").resolve())
    assert net.provenance == f"imported from the authors' library (LibPvrnn) checkpoint {where}"
    assert net.epoch == 0
    net.train(np.load(data_dir / "2dagent_a.npy"), epochs=1)
    net.save(tmp_path / "n.tgl")
    back = Network.load(tmp_path / "n.tgl")
    assert back.provenance == net.provenance and back.epoch == 1
    assert Network(NetworkConfig.experiment1()).provenance is None


# ---- 3. training follows (or beats) the reference's learning curve ------------------------


def test_training_beats_reference_curve_short(data_dir, reference_dir):
    data = np.load(data_dir / "2dagent_a.npy")
    ref = np.genfromtxt(reference_dir / "learning_curve.csv", delimiter=",", names=True)
    ref_at = {int(e): r for e, r in zip(ref["epoch"], ref["rec_err"])}
    curves = []
    for seed in (0, 1, 2):
        net = Network(NetworkConfig.experiment1(), seed=seed)
        c = net.train(data, epochs=300)
        assert c["epoch"][-1] == 300 and net.epoch == 300
        curves.append(c["rec_err"])
    med = np.median(np.array(curves), axis=0)
    for epoch in (100, 200, 300):
        assert med[epoch - 1] <= ref_at[epoch], (epoch, med[epoch - 1], ref_at[epoch])
    assert np.all(np.isfinite(med))


def test_the_seed_sets_the_initial_weights_and_the_noise():
    a, b, a2 = (Network(small_config(), seed=s) for s in (1, 2, 1))
    pa, pb, pa2 = a.parameters(), b.parameters(), a2.parameters()
    assert all(np.array_equal(pa[k], pa2[k]) for k in pa)
    assert not all(np.array_equal(pa[k], pb[k]) for k in pa)
    ca, cb, ca2 = (n.train(toy_data(), epochs=5) for n in (a, b, a2))
    assert np.array_equal(ca["rec_err"], ca2["rec_err"]) and not np.array_equal(ca["rec_err"], cb["rec_err"])


def test_learning_curve_figures_are_consistent():
    net = Network(small_config(), seed=3)
    c = net.train(toy_data(), epochs=5)
    assert c["rec_err"].shape == (5,) and c["kld"].shape == (5, 2)
    assert np.all(c["kld"] >= 0) and np.all(c["rec_err"] > 0)
    # The logged KL is w-weighted: the first epoch's forward pass does not depend on w, so
    # doubling one layer's w doubles its figure and leaves the rest; w = 0 logs 0.
    def first(w):
        cfg = NetworkConfig.from_toml_str(small_config().to_toml().replace("w = [0.001, 0.001]", w))
        return Network(cfg, seed=3).train(toy_data(), epochs=1)
    base, doubled, off = first("w = [0.001, 0.001]"), first("w = [0.002, 0.001]"), first("w = [0.0, 0.0]")
    assert base["rec_err"][0] == c["rec_err"][0] == doubled["rec_err"][0] == off["rec_err"][0]
    assert np.isclose(doubled["kld"][0, 0], 2 * base["kld"][0, 0], rtol=1e-12)
    assert doubled["kld"][0, 1] == base["kld"][0, 1] > 0
    assert np.all(off["kld"][0] == 0)


# ---- 4. checkpoints -------------------------------------------------------------------------


def test_checkpoint_round_trip_is_bit_exact(tmp_path):
    net = Network(small_config(), seed=5)
    net.train(toy_data(), epochs=7)
    path = tmp_path / "net.tgl"
    net.save(path)
    back = Network.load(path)
    assert back.epoch == 7 and back.seed == 5 and back.config == net.config
    for k, v in net.parameters().items():
        assert np.array_equal(v, back.parameters()[k]), k
    for (m1, s1), (m2, s2) in zip(net.latent(), back.latent()):
        assert np.array_equal(m1, m2) and np.array_equal(s1, s2)
    g1, g2 = net.posterior(seed=9), back.posterior(seed=9)
    assert np.array_equal(g1["x"], g2["x"]) and g1["lengths"] is None is g2["lengths"]


def test_slimmer_checkpoints_load_and_keep_what_they_say(tmp_path):
    """save(optimizer=False) keeps the weights and A, save(posterior=False) the weights only;
    both are checksummed like a full one; the shipping scripts' strippers go through them."""
    from tglean_rs.experiments.common import strip_optimizer

    net = Network(small_config(), seed=4)
    net.train(toy_data(), epochs=5)
    full, no_adam, bare = tmp_path / "full.tgl", tmp_path / "no_adam.tgl", tmp_path / "bare.tgl"
    net.save(full)
    assert strip_optimizer(full, no_adam) < full.stat().st_size
    net.save(bare, optimizer=False, posterior=False)
    assert np.array_equal(Network.load(no_adam).latent()[0][0], net.latent()[0][0]), "A kept"
    for f in (no_adam, bare):
        back = Network.load(f)
        assert back.epoch == 5 and all(np.array_equal(v, back.parameters()[k]) for k, v in net.parameters().items())
        raw = bytearray(f.read_bytes())
        raw[-1] ^= 0x01
        f.write_bytes(bytes(raw))
        with pytest.raises(tglean_rs.CheckpointError, match="damaged"):
            Network.load(f)
    assert np.array_equal(Network.load(full).latent()[0][0], net.latent()[0][0])
    net.save(bare, optimizer=False, posterior=False)
    with pytest.raises(ValueError, match="no trained posterior"):
        Network.load(bare).latent()


def test_resume_equals_uninterrupted(tmp_path):
    data = toy_data()
    straight = Network(small_config(), seed=11)
    c_straight = straight.train(data, epochs=40)
    first = Network(small_config(), seed=11)
    c1 = first.train(data, epochs=25)
    first.save(tmp_path / "half.tgl")
    resumed = Network.load(tmp_path / "half.tgl")
    c2 = resumed.train(data, epochs=15)
    assert resumed.epoch == 40
    assert np.array_equal(np.concatenate([c1["rec_err"], c2["rec_err"]]), c_straight["rec_err"])
    for k, v in straight.parameters().items():
        assert np.array_equal(v, resumed.parameters()[k]), k


def test_periodic_checkpoints(tmp_path):
    path = tmp_path / "ck.tgl"
    net = Network(small_config(), seed=1)
    seen = []
    net.train(toy_data(), epochs=10, checkpoint=path, save_every=4,
              callback=lambda e, r, k: seen.append(Network.load(path).epoch if path.exists() else 0),
              callback_every=1)
    # After epochs 4 and 8 the file holds those epochs; at the end it holds 10.
    assert seen[3] == 4 and seen[7] == 8 and Network.load(path).epoch == 10


def test_the_configs_save_every_is_the_default_period(tmp_path):
    """train.save_every in the config saves periodically when the call gives no period; the
    call's own save_every (0 included) wins."""
    path = tmp_path / "ck.tgl"
    cfg = small_config().with_train(save_every=3)
    for given, saved_at_4 in ((None, 3), (0, None), (2, 4)):
        if path.exists():
            path.unlink()
        net, seen = Network(cfg, seed=1), []
        net.train(toy_data(), epochs=5, checkpoint=path, save_every=given, callback_every=1,
                  callback=lambda e, r, k: seen.append(Network.load(path).epoch if path.exists() else None))
        assert seen[3] == saved_at_4 and Network.load(path).epoch == 5, given
    Network(cfg, seed=1).train(toy_data(), epochs=2)  # no checkpoint: the config's period is moot
    with pytest.raises(ValueError, match="save_every = 2 needs a checkpoint"):
        Network(cfg, seed=1).train(toy_data(), epochs=2, save_every=2)


def test_a_checkpoint_path_ending_in_a_separator_is_refused_before_training(tmp_path):
    net = Network(small_config(), seed=0)
    with pytest.raises(ValueError, match="is not a file path"):
        net.train(toy_data(), epochs=5, checkpoint=f"{tmp_path}/not-yet/", save_every=2)
    assert net.epoch == 0


def test_sequences_of_different_lengths_train_on_their_own_rows_only():
    """With lengths, what the rows after each end hold (NaN, junk, the last row) changes no bit
    of training; without them the padding is learned. Bad lengths name the problem."""
    data = toy_data(n=3, steps=15)
    lengths = [15, 9, 4]
    padded = {}
    for name in ("nan", "junk", "hold"):
        d = data.copy()
        for s, n in enumerate(lengths):
            d[s, n:] = {"nan": np.nan, "junk": -0.5, "hold": d[s, n - 1]}[name]
        padded[name] = d
    runs = {}
    for name, d in padded.items():
        net = Network(small_config(), seed=1)
        curve = net.train(d, epochs=20, lengths=lengths)
        runs[name] = (curve["rec_err"], net.parameters()["layer1.W_dd"])
        for a_mu, a_sigma in net.latent():  # the rows past each end are never updated: A = 0
            for s, n in enumerate(lengths):
                assert np.all(a_mu[s, n:] == 0) and np.all(a_sigma[s, n:] == 0), (name, s)
                assert np.any(a_mu[s, :n] != 0), (name, s)
    for name in ("junk", "hold"):
        assert np.array_equal(runs[name][0], runs["nan"][0]), name
        assert np.array_equal(runs[name][1], runs["nan"][1]), name
    assert np.isfinite(runs["nan"][0]).all()
    unmasked = Network(small_config(), seed=1)
    unmasked.train(padded["junk"], epochs=20)
    assert not np.array_equal(unmasked.parameters()["layer1.W_dd"], runs["junk"][1])
    net = Network(small_config(), seed=1)
    for bad, says in [([15, 9], r"lengths"), ([15, 9, 0], r"lengths\[2\] = 0"),
                      ([15, 16, 4], r"lengths\[1\] = 16: .* from 1 to 15"), ([15, -2, 4], r"lengths\[1\] = -2")]:
        with pytest.raises(ValueError, match=says):
            net.train(padded["hold"], epochs=1, lengths=bad)
    for bad, says in [([15, True, 4], r"lengths\[1\] = True: want an int, not a bool"),
                      ([15, 2**200, 4], r"lengths\[1\] = .* must be a whole number below"),
                      ([15, 9.5, 4], r"lengths\[1\] = 9.5 must be a whole number"),
                      ("15,9,4", r"lengths must be a sequence of ints, not str"),
                      (b"\x0f\x09\x04", r"not bytes"), (7, r"not int"), ([15, "9", 4], r"lengths\[1\]: want an int")]:
        with pytest.raises(ValueError, match=says):
            net.train(padded["hold"], epochs=1, lengths=bad)
    # NaN inside a sequence is still refused, named by its place; without lengths, with a hint
    with pytest.raises(ValueError, match=r"data\[1, 9, 0\] contains"):
        net.train(padded["nan"], epochs=1, lengths=[15, 10, 4])
    with pytest.raises(ValueError, match=r"data\[1, 9, 0\] \(padding .* give the lengths\)"):
        net.train(padded["nan"], epochs=1)
    assert net.epoch == 0
    # whole floats (np.loadtxt's) and numpy ints are lengths too
    a, b = Network(small_config(), seed=1), Network(small_config(), seed=1)
    a.train(padded["nan"], epochs=3, lengths=np.array([15.0, 9.0, 4.0]))
    b.train(padded["nan"], epochs=3, lengths=np.array(lengths, dtype=np.int32))
    assert np.array_equal(a.parameters()["layer1.W_dd"], b.parameters()["layer1.W_dd"])


def test_an_imported_posterior_is_kept_when_lengths_are_given(reference_dir):
    """The authors' checkpoint holds its trained A (epoch 0 here): training it on lengths keeps
    that A for the rows inside the sequences instead of starting again from A = 0."""
    from tglean_rs.worlds import mobile2d

    data = mobile2d.dataset("a")
    lengths = [70] * 26 + [60]
    first = {}
    for name, ln in (("none", None), ("lengths", lengths)):
        net = Network.from_libpvrnn(reference_dir / "parameters", NetworkConfig.experiment1())
        first[name] = net.train(data, epochs=1, lengths=ln)["rec_err"][0]
        assert net.trained_lengths == ln
    assert first["none"] < 1e-3 and abs(first["lengths"] - first["none"]) < 0.1 * first["none"], first


def test_a_run_on_sequences_of_different_lengths_resumes_from_its_checkpoint(tmp_path):
    """The checkpoint keeps the lengths: resumed with them, training follows the path of a run
    that never stopped; with other lengths, or none, it is refused with the lengths named."""
    data = toy_data(n=3, steps=15)
    data[1, 9:] = np.nan
    lengths = [15, 9, 15]
    whole = Network(small_config(), seed=3)
    whole.train(data, epochs=12, lengths=lengths)
    part = Network(small_config(), seed=3)
    part.train(data, epochs=5, lengths=lengths, checkpoint=tmp_path / "p.tgl")
    resumed = Network.load(tmp_path / "p.tgl")
    assert resumed.trained_lengths == lengths and Network(small_config()).trained_lengths is None
    assert resumed.posterior(eps_scale=0.0)["lengths"] == lengths  # which rows are past an end
    assert whole.posterior(eps_scale=0.0)["lengths"] == lengths
    resumed.train(data, epochs=7, lengths=lengths)
    assert np.array_equal(resumed.parameters()["layer1.W_dd"], whole.parameters()["layer1.W_dd"])
    for bad, says in (([15, 10, 15], r"trained on sequences of lengths \[15, 9, 15\], not of lengths \[15, 10, 15\]"),
                      (None, r"not all of length 15")):
        with pytest.raises(ValueError, match=says):
            Network.load(tmp_path / "p.tgl").train(np.nan_to_num(data), epochs=1, lengths=bad)


def test_training_settings_change_for_fine_tuning(tmp_path):
    """with_train copies a config with new [train] settings; setting a network's config
    changes its training settings, which the next epochs use and its checkpoint keeps; bad
    values name the key, and the layers and output cannot change."""
    base = small_config()
    assert base.train == {"lr": 0.001, "beta1": 0.9, "beta2": 0.999, "adam_eps": 1e-4, "epochs": 100000,
                          "save_every": 0}
    assert base.with_train(lr=0.01, epochs=7).train == dict(base.train, lr=0.01, epochs=7)
    assert base.with_train() == base and base.with_train(lr=0.01) != base
    a, b = Network(base, seed=2), Network(base, seed=2)
    a.train(toy_data(), epochs=3)
    b.train(toy_data(), epochs=3)
    b.config = b.config.with_train(lr=0.01)
    ca, cb = a.train(toy_data(), epochs=3), b.train(toy_data(), epochs=3)
    assert not np.array_equal(a.parameters()["layer1.W_dd"], b.parameters()["layer1.W_dd"])
    assert ca["rec_err"][0] == cb["rec_err"][0]  # the same state before the first new update
    b.save(tmp_path / "b.tgl")
    assert Network.load(tmp_path / "b.tgl").config.train["lr"] == 0.01
    with pytest.raises(tglean_rs.ConfigError, match="train.lr"):
        b.config = b.config.with_train(lr=0.0)
    with pytest.raises(tglean_rs.ConfigError, match="train.beta2"):
        base.with_train(beta2=1.0)
    with pytest.raises(tglean_rs.ConfigError, match=r"train.epochs = -1 must be a whole number"):
        base.with_train(epochs=-1)
    assert "lr=0.01" in repr(base.with_train(lr=0.01))  # configs that differ print differently
    with pytest.raises(tglean_rs.ConfigError, match=r"only the \[train\] settings"):
        b.config = NetworkConfig.experiment1()
    assert b.config.train["lr"] == 0.01  # a refused change leaves it as it was


def test_killed_save_leaves_previous_checkpoint(tmp_path):
    path = tmp_path / "ck.tgl"
    net = Network(NetworkConfig.experiment1(), seed=0)
    net.save(path)
    script = textwrap.dedent(
        f"""
        import tglean_rs
        net = tglean_rs.Network(tglean_rs.NetworkConfig.experiment1(), seed=1)
        print("ready", flush=True)
        while True:
            net.save({str(path)!r})
        """
    )
    # deterministically: a save replaces the file (a new inode renamed into place), never
    # rewrites it in place, and leaves no temporary behind
    before = os.stat(path).st_ino
    net.save(path)
    assert os.stat(path).st_ino != before
    assert not [f for f in os.listdir(tmp_path) if ".tmp-" in f]
    seeds = []
    for delay in (0.3, 0.45, 0.6):
        proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE)
        assert proc.stdout.readline().strip() == b"ready"
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        back = Network.load(path)  # never torn: either the old or a complete new file
        seeds.append(back.seed)
    assert set(seeds) <= {0, 1} and 1 in seeds, seeds  # the child's saves did land


def test_a_save_is_refused_where_open_would_be_and_keeps_mode_and_links(tmp_path):
    """The rename-based save replaced a read-only file, reset a 0600 file to 0644 and turned a
    symbolic link into a file (the link's target kept its old network)."""
    net0, net1 = Network(NetworkConfig.experiment1(), seed=0), Network(NetworkConfig.experiment1(), seed=1)
    ro = tmp_path / "ro.tgl"
    net0.save(ro)
    ro.chmod(0o444)
    with pytest.raises(PermissionError, match=r"ro.tgl: a read-only file: not replaced") as e:
        net1.save(ro)
    assert ".tmp-" not in str(e.value) and Network.load(ro).seed == 0
    with pytest.raises(PermissionError, match="ro.tgl"):  # before the first epoch, not after
        net1.train(toy_data(dims=5), epochs=1, checkpoint=ro)
    assert net1.epoch == 0
    private = tmp_path / "private.tgl"
    net0.save(private)
    private.chmod(0o600)
    net1.save(private)
    assert (private.stat().st_mode & 0o777) == 0o600 and Network.load(private).seed == 1
    (tmp_path / "link.tgl").symlink_to("private.tgl")
    net0.save(tmp_path / "link.tgl")
    assert (tmp_path / "link.tgl").is_symlink() and Network.load(private).seed == 0
    assert not [f for f in os.listdir(tmp_path) if ".tmp-" in f]
    # a pipe (or a device: /dev/null was replaced by a regular file as root) is no checkpoint
    os.mkfifo(tmp_path / "pipe")
    (tmp_path / "to-pipe.tgl").symlink_to("pipe")
    for target in ("pipe", "to-pipe.tgl"):
        with pytest.raises(OSError, match="pipe: not a regular file"):
            net0.save(tmp_path / target)
        with pytest.raises(OSError, match="not a regular file"):
            net1.train(toy_data(dims=5), epochs=1, checkpoint=tmp_path / target)
    assert stat.S_ISFIFO(os.stat(tmp_path / "pipe").st_mode) and net1.epoch == 0


def test_ctrl_c_stops_cleanly_and_keeps_state(tmp_path):
    path = tmp_path / "ck.tgl"
    # A background job (nohup, `&`) inherits SIGINT ignored and Python then installs no
    # KeyboardInterrupt handler; a terminal user has it, so the child installs it explicitly.
    script = textwrap.dedent(
        f"""
        import signal
        signal.signal(signal.SIGINT, signal.default_int_handler)
        import numpy as np, tglean_rs
        cfg = tglean_rs.NetworkConfig.experiment1()
        net = tglean_rs.Network(cfg, seed=2)
        data = np.zeros((4, 30, 5))
        print("ready", flush=True)
        try:
            net.train(data, epochs=10**9, checkpoint={str(path)!r})
        except KeyboardInterrupt as stop:
            print("stopped", net.epoch, len(stop.curve["epoch"]), stop.curve["epoch"][-1], flush=True)
        """
    )
    code, out, err = run_interrupted(script, after=1.5)
    words = out.decode().split()
    assert code == 0 and words[0] == "stopped", (code, out, err)
    epoch = int(words[1])
    assert epoch > 0
    assert Network.load(path).epoch == epoch
    # the exception carries the learning curve of the epochs that ran
    assert int(words[2]) == epoch and int(words[3]) == epoch


def test_tglean_train_ctrl_c_writes_its_outputs(tmp_path):
    """``tglean train`` interrupted: one line (no traceback), exit 130, the checkpoint and the
    learning curve written, into an output directory it made before training."""
    out, curve = tmp_path / "new" / "n.tgl", tmp_path / "new" / "curve.csv"
    script = textwrap.dedent(
        f"""
        import signal, sys
        signal.signal(signal.SIGINT, signal.default_int_handler)
        from tglean_rs.cli import main
        print("ready", flush=True)
        sys.exit(main(["train", "--data", "lr8", "--epochs", "1000000000", "--quiet", "--out", {str(out)!r},
                       "--curve", {str(curve)!r}]))
        """
    )
    code, stdout, err = run_interrupted(script, after=2.0)
    assert code == 130, (stdout, err)
    assert b"Traceback" not in err, err
    assert b"interrupted (Ctrl-C) after" in stdout, stdout
    epoch = Network.load(out).epoch
    rows = np.loadtxt(curve, delimiter=",", skiprows=1)
    assert epoch > 0 and int(rows[-1, 0]) == epoch


def test_a_checkpoint_in_a_missing_directory_fails_before_training(tmp_path):
    net = Network(small_config(), seed=0)
    with pytest.raises(FileNotFoundError, match="nowhere"):
        net.train(toy_data(), epochs=10**9, checkpoint=tmp_path / "nowhere" / "n.tgl")
    assert net.epoch == 0
    with pytest.raises(FileNotFoundError, match="nowhere"):
        net.save(tmp_path / "nowhere" / "n.tgl")


def test_divergence_stops_training_and_keeps_the_last_finite_state(tmp_path):
    """lr = 10 makes the Experiment 1 network's loss NaN at its second epoch: training stops
    before applying it with NonFiniteError, the network and its checkpoint keep epoch 1."""
    from tglean_rs.worlds import mobile2d

    toml = NetworkConfig.experiment1().to_toml().replace("lr = 0.001", "lr = 10.0")
    assert "lr = 10.0" in toml
    net = Network(NetworkConfig.from_toml_str(toml), seed=0)
    path = tmp_path / "div.tgl"
    with pytest.raises(tglean_rs.NonFiniteError, match="diverged at epoch 2.*after epoch 1") as stop:
        net.train(mobile2d.dataset("a"), epochs=40, checkpoint=path, save_every=5)
    assert list(stop.value.curve["epoch"]) == [1]  # the epochs that ran
    assert net.epoch == 1
    # exactly the state of one epoch: weights and posterior A bit for bit
    one = Network(NetworkConfig.from_toml_str(toml), seed=0)
    one.train(mobile2d.dataset("a"), epochs=1)
    assert all(np.array_equal(v, one.parameters()[k]) for k, v in net.parameters().items())
    assert all(np.array_equal(a, b) for la, lb in zip(net.latent(), one.latent()) for a, b in zip(la, lb))
    assert Network.load(path).epoch == 1
    net.save(tmp_path / "again.tgl")  # still finite: saves
    assert Network.load(tmp_path / "again.tgl").epoch == 1


def test_sizes_from_files_and_data_are_refused_before_they_are_allocated(tmp_path):
    """Each of these used to abort the process (a failed allocation of terabytes) or raise a
    PanicException: a checkpoint or LibPvrnn metadata naming a huge posterior, and training
    data whose targets alone outgrow the working-memory limit."""
    import json
    import struct

    shipped = tglean_rs.shipped_network("exp1b")
    path = tmp_path / "base.tgl"
    shipped.save(path, optimizer=False, posterior=False)
    raw = path.read_bytes()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8:8 + n])
    meta = header["__metadata__"]
    meta.pop("crc32", None)
    meta.update(posterior_sequences="1000000", posterior_steps="1000000")
    h = json.dumps(header).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    (tmp_path / "huge.tgl").write_bytes(struct.pack("<Q", len(h)) + h + raw[8 + n:])
    with pytest.raises(tglean_rs.CheckpointError, match="posterior of 1000000 x 1000000 steps"):
        Network.load(tmp_path / "huge.tgl")
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "metadata.toml").write_text(
        "[data]\nnSeq = 1000000\nseqLen = 1000000\nrawDim = 5\nrawMin = -1.25\nrawMax = 1.25\n")
    with pytest.raises(tglean_rs.CheckpointError, match="nSeq x seqLen = 1000000 x 1000000"):
        Network.from_libpvrnn(lib, NetworkConfig.experiment1())
    # the authors' run layout: metadata.toml beside parameters/, which the error names
    (lib / "parameters").mkdir()
    with pytest.raises(tglean_rs.CheckpointError, match="nSeq x seqLen") as e:
        Network.from_libpvrnn(lib / "parameters", NetworkConfig.experiment1())
    assert f"malformed file {lib / 'metadata.toml'}:" in str(e.value)
    wide = NetworkConfig.from_toml_str("[layers]\nd=[4]\nz=[1]\ntau=[2.0]\nw=[0.001]\n[output]\ndims=5\nbins=2000\n")
    with pytest.raises(ValueError, match="training on 1 x 200000 steps needs .* working memory"):
        Network(wide, seed=0).train(np.zeros((1, 200_000, 5)), epochs=1)


def test_a_checkpoint_without_a_crc_holding_nan_is_named_as_damaged(tmp_path):
    """Checkpoints without a crc32 load (older ones); a NaN weight in one raised a NonFiniteError
    that named no file."""
    import json
    import struct

    path = tmp_path / "n.tgl"
    Network(NetworkConfig.experiment1(), seed=0).save(path, optimizer=False, posterior=False)
    raw = bytearray(path.read_bytes())
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8:8 + n])
    header["__metadata__"].pop("crc32")
    start = next(v["data_offsets"][0] for k, v in header.items() if k != "__metadata__")
    h = json.dumps(header).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    body = raw[8 + n:]
    body[start:start + 4] = struct.pack("<f", float("nan"))
    path.write_bytes(struct.pack("<Q", len(h)) + h + body)
    with pytest.raises(tglean_rs.CheckpointError, match=f"malformed file {path}: checkpoint weights contains a non-finite"):
        Network.load(path)


def test_an_authors_checkpoint_with_a_non_finite_posterior_is_refused(tmp_path, reference_dir):
    import shutil

    shutil.copy(reference_dir / "metadata.toml", tmp_path)  # beside parameters/, as the authors' runs have it
    lib = tmp_path / "parameters"
    shutil.copytree(reference_dir / "parameters", lib)
    with np.load(lib / "layer1" / "A.npz") as z:
        arrays = {k: z[k].copy() for k in z.files}
    first = sorted(arrays)[0]
    arrays[first].flat[0] = np.nan
    np.savez(lib / "layer1" / "A.npz", **arrays)
    # a damaged file: a CheckpointError naming the directory (it was a NonFiniteError naming none)
    with pytest.raises(tglean_rs.CheckpointError, match=f"malformed file {lib}: checkpoint posterior A"):
        Network.from_libpvrnn(lib, NetworkConfig.experiment1())


def _copy_of_the_authors_checkpoint(reference_dir, tmp_path):
    import shutil

    shutil.copy(reference_dir / "metadata.toml", tmp_path)
    lib = tmp_path / "parameters"
    shutil.copytree(reference_dir / "parameters", lib)
    return lib


def test_authors_arrays_saved_in_fortran_order_load_as_the_same_weights(tmp_path, reference_dir):
    """numpy writes a transposed view in Fortran order; such a file was read as if in C order,
    so the network got the transposed matrix without a word (the prior output moved by 1.9)."""
    want = Network.from_libpvrnn(reference_dir / "parameters", NetworkConfig.experiment1())
    lib = _copy_of_the_authors_checkpoint(reference_dir, tmp_path)
    with np.load(lib / "layer1" / "W.npz") as z:
        arrays = {k: z[k].copy() for k in z.files}
    for k in ("Wdh", "Wzh"):
        arrays[k] = np.asfortranarray(arrays[k])
    np.savez(lib / "layer1" / "W.npz", **arrays)
    np.save(lib / "smLayer" / "W.npy", np.asfortranarray(np.load(lib / "smLayer" / "W.npy")))
    with np.load(lib / "layer1" / "W.npz") as z:
        assert np.isfortran(z["Wdh"]) and not np.allclose(z["Wdh"], z["Wdh"].T)  # a real test
    got = Network.from_libpvrnn(lib, NetworkConfig.experiment1())
    for name, value in want.parameters().items():
        assert np.array_equal(got.parameters()[name], value), name


def test_authors_metadata_that_disagrees_with_the_files_is_refused(tmp_path, reference_dir):
    lib = _copy_of_the_authors_checkpoint(reference_dir, tmp_path)
    meta = (tmp_path / "metadata.toml").read_text()
    cases = [
        (meta.replace("rowMajorW = true", "rowMajorW = false"), "rowMajorW = false"),
        (meta.replace("nSeq = 27", "nSeq = 26"), r"more sequences than metadata.toml's nSeq = 26"),
        (meta.replace("nSeq = 27", "nSeq = 0"), "nSeq = 0"),
    ]
    for text, says in cases:
        assert text != meta
        (tmp_path / "metadata.toml").write_text(text)
        with pytest.raises(tglean_rs.CheckpointError, match=says):
            Network.from_libpvrnn(lib, NetworkConfig.experiment1())
    (tmp_path / "metadata.toml").write_text(meta)
    Network.from_libpvrnn(lib, NetworkConfig.experiment1())


def test_a_callback_that_uses_the_network_being_trained_is_told_why():
    net = Network(small_config(), seed=0)
    with pytest.raises(RuntimeError, match="the training callback used the Network being trained") as e:
        net.train(toy_data(), epochs=3, callback=lambda *a: net.epoch, callback_every=1)
    assert "this Network is in use by another call" in str(e.value.__cause__)
    assert net.epoch == 1  # the epoch before the callback is kept
    # planners and inferencers on it too (PyO3 said only "Already mutably borrowed")
    for touch in (lambda: net.config, lambda: net.parameters(), lambda: setattr(net, "config", net.config),
                  lambda: tglean_rs.Planner(net), lambda: tglean_rs.GoalInferencer(net),
                  lambda: tglean_rs.regress_sequence(net, np.zeros((3, 5)))):
        with pytest.raises(RuntimeError, match="the training callback used the Network being trained"):
            net.train(toy_data(), epochs=2, callback=lambda *a: touch(), callback_every=1)
    seen = []  # a repr never raises: a debugger or a log line may ask
    net.train(toy_data(), epochs=1, callback=lambda *a: seen.append(repr(net)), callback_every=1)
    assert seen == ["Network(is in use by another call)"] and repr(net).startswith("Network(d=")
    with pytest.raises(ValueError, match="callback_every = -1 must be >= 1"):
        net.train(toy_data(), epochs=1, callback=print, callback_every=-1)


def test_callback_can_stop_training():
    net = Network(small_config(), seed=0)
    c = net.train(toy_data(), epochs=100, callback=lambda e, r, k: e < 10, callback_every=1)
    assert net.epoch == 10 and len(c["rec_err"]) == 10


# ---- 5. bad input ---------------------------------------------------------------------------


def test_configs_and_errors_pickle_and_copy():
    """A NetworkConfig could not be copied or pickled, and the package's exceptions pickled as
    "_core.ShapeError", which no process could import (a worker's error was lost)."""
    import copy
    import pickle

    cfg = NetworkConfig.experiment1().with_train(lr=0.002)
    for again in (copy.copy(cfg), copy.deepcopy(cfg), pickle.loads(pickle.dumps(cfg))):
        assert again == cfg and again.train["lr"] == 0.002
    for cls in (tglean_rs.ShapeError, tglean_rs.ConfigError, tglean_rs.NonFiniteError, tglean_rs.RangeError,
                tglean_rs.CheckpointError):
        assert cls.__module__ == "tglean_rs._core"
        back = pickle.loads(pickle.dumps(cls("the message")))
        assert type(back) is cls and str(back) == "the message"


def test_config_values_past_f32_are_refused_by_name():
    """w = 1e300 trained as "diverged (a lower train.lr may help)"; lr = 1e39 left every weight
    NaN after an epoch that returned normally."""
    base = NetworkConfig.experiment1().to_toml()
    for old, new, says in (("w = [0.0001, 0.0005, 0.001]", "w = [0.0001, 0.0005, 1e300]", r"layers.w\[2\] = 1e300"),
                           ("raw_max = 1.25", "raw_max = 1e39", "output.raw_min"),
                           ("lr = 0.001", "lr = 1e39", "train.lr = 1e39")):
        assert old in base, old
        with pytest.raises(tglean_rs.ConfigError, match=says):
            NetworkConfig.from_toml_str(base.replace(old, new))
    with pytest.raises(tglean_rs.ConfigError, match="Adam's largest step"):
        NetworkConfig.experiment1().with_train(lr=3.3e38)
    # the largest weight trains (w = 1e30: the KL terms stay finite in f32)
    huge_w = NetworkConfig.from_toml_str(base.replace("w = [0.0001, 0.0005, 0.001]", "w = [1e30, 1e30, 1e30]"))
    assert np.isfinite(Network(huge_w, seed=0).train(toy_data(n=2, dims=5), epochs=2)["rec_err"]).all()


def test_bad_inputs_raise_named_errors(tmp_path):
    net = Network(small_config(), seed=0)
    with pytest.raises(ValueError, match="save_every = 5 needs a checkpoint"):
        net.train(toy_data(), epochs=1, save_every=5)
    tiny = NetworkConfig.experiment1().to_toml().replace("sigma = 0.05", "sigma = 1e-6")
    with pytest.raises(tglean_rs.ConfigError, match="output.sigma .* 0 / 0"):
        NetworkConfig.from_toml_str(tiny)
    with pytest.raises(tglean_rs.ShapeError, match="data"):
        net.train(np.zeros((15, 3)), epochs=1)
    with pytest.raises(tglean_rs.ShapeError, match="data"):
        net.train(np.zeros((2, 15, 4)), epochs=1)
    bad = toy_data()
    bad[1, 3, 2] = np.nan
    with pytest.raises(tglean_rs.NonFiniteError, match="data"):
        net.train(bad, epochs=1)
    bad = toy_data()
    bad[0, 0, 0] = 1.3
    with pytest.raises(tglean_rs.RangeError, match="softmax range"):
        net.train(bad, epochs=1)
    with pytest.raises(TypeError, match="data: want real numbers, got an array of <U1"):
        net.train([["a"]], epochs=1)  # numpy would parse "0.5": strings are refused by type
    with pytest.raises(ValueError, match="float array"):
        net.train([[0.1, 0.2], [0.3]], epochs=1)  # ragged
    with pytest.raises(FileNotFoundError):
        Network.load(tmp_path / "missing.tgl")
    good = tmp_path / "good.tgl"
    net.save(good)
    raw = bytearray(good.read_bytes())
    raw[-3] ^= 0x10  # one bit of the last tensor's data
    (tmp_path / "flipped.tgl").write_bytes(bytes(raw))
    with pytest.raises(tglean_rs.CheckpointError, match="damaged"):
        Network.load(tmp_path / "flipped.tgl")
    (tmp_path / "junk.tgl").write_bytes(b"\x10\x00\x00\x00\x00\x00\x00\x00{not json}" + bytes(40))
    with pytest.raises(tglean_rs.CheckpointError):
        Network.load(tmp_path / "junk.tgl")
    with pytest.raises(FileNotFoundError):
        Network.from_libpvrnn(tmp_path / "nowhere")
    with pytest.raises(tglean_rs.ConfigError, match="binz"):
        NetworkConfig.from_toml_str("[layers]\nd=[2]\nz=[1]\ntau=[1.0]\nw=[0.1]\n[output]\ndims=1\nbinz=3\n")
    with pytest.raises(tglean_rs.ConfigError, match="layers.tau"):
        NetworkConfig.from_toml_str("[layers]\nd=[2]\nz=[1]\ntau=[0.5]\nw=[0.1]\n[output]\ndims=1\n")
    cfg_file = tmp_path / "c.toml"
    cfg_file.write_text(NetworkConfig.experiment1().to_toml())
    assert NetworkConfig.from_toml(cfg_file) == NetworkConfig.experiment1()
    with pytest.raises(FileNotFoundError):
        NetworkConfig.from_toml(tmp_path / "none.toml")
    with pytest.raises(ValueError, match="posterior"):
        net.posterior()
    with pytest.raises(ValueError, match="eps_scale"):
        net.prior(5, eps_scale=float("nan"))
    # A finite but huge noise scale overflows f32: a clear error, not NaN outputs.
    with pytest.raises(tglean_rs.NonFiniteError, match="generated at eps_scale = 1e300"):
        net.prior(5, eps_scale=1e300)
    # Sizes that would not fit in memory are refused, not left to abort the process.
    with pytest.raises(tglean_rs.ConfigError, match="parameters; the limit"):
        NetworkConfig.from_toml_str("[layers]\nd=[100000000]\nz=[1]\ntau=[1.0]\nw=[0.1]\n[output]\ndims=1\n")
    with pytest.raises(ValueError, match="prior generation of 1 samples x 1000000000000 steps needs"):
        net.prior(10**12)
    # Negative counts and seeds are ValueErrors naming the argument (not bare OverflowErrors).
    with pytest.raises(ValueError, match="seed = -1 must be >= 0"):
        Network(small_config(), seed=-1)
    with pytest.raises(ValueError, match="epochs = -5 must be >= 0"):
        net.train(toy_data(), epochs=-5)
    with pytest.raises(ValueError, match="steps = -1 must be >= 0"):
        net.prior(-1)


def test_wrong_config_for_authors_checkpoint(reference_dir):
    with pytest.raises(tglean_rs.CheckpointError, match="shape"):
        Network.from_libpvrnn(reference_dir / "parameters", small_config(dims=5, bins=10))


def test_prior_and_posterior_shapes_and_seeds():
    net = Network(small_config(), seed=0)
    net.train(toy_data(n=3, steps=9), epochs=2)
    p = net.posterior(seed=1)
    assert p["x"].shape == (3, 9, 3) and p["softmax"].shape == (3, 9, 18)
    assert [l["d"].shape for l in p["layers"]] == [(3, 9, 12), (3, 9, 8)]
    assert np.array_equal(p["x"], net.posterior(seed=1)["x"])
    assert not np.array_equal(p["x"], net.posterior(seed=2)["x"])
    q = net.prior(11, samples=4, seed=3)
    assert q["x"].shape == (4, 11, 3)
    z = net.prior(11, samples=2, eps_scale=0.0)
    assert np.array_equal(z["x"][0], z["x"][1])
