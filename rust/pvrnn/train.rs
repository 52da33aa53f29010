//! Training (paper Sec. 3.2, eq. 8): minimise the evidence free energy over all training
//! sequences, one Adam update of weights and A per epoch, fresh noise each epoch.
//!
//! The noise of epoch e depends only on (seed, e), so a run resumed from a checkpoint follows
//! exactly the path of one that never stopped.

use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::adam::Adam;
use super::backward::backward;
use super::data::Dataset;
use super::forward::forward_posterior;
use super::network::{Network, TrainState, TrainedLatent};
use super::objective::{neg_entropy, rec_rows, weighted, Objective};
use super::params::Arch;
use super::tape::Tape;
use crate::error::{Error, Result};

/// The logged figures of one epoch, defined as the reference's learning curve
/// (spec/model.md "Logged figures").
#[derive(Debug, Clone, PartialEq)]
pub struct EpochLog {
    /// The epoch number after this update (1-based).
    pub epoch: u64,
    /// sum y log(y/x) / (units * steps * sequences); for sequences of several lengths, the
    /// rows inside them in place of steps * sequences.
    pub rec_err: f64,
    /// Per layer (bottom first): w_l * sum KL / (z_l * steps * sequences), rows likewise.
    pub kld: Vec<f64>,
}

/// What the observer tells the training loop after each epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    Continue,
    Stop,
}

/// Periodic checkpointing during training.
#[derive(Debug, Clone, Copy)]
pub struct Checkpointing<'a> {
    pub path: &'a Path,
    /// Save after every this many epochs (and at the end).
    pub every: u64,
}

/// The noise generator of epoch `epoch` of a run seeded with `seed`.
pub fn epoch_rng(seed: u64, epoch: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed ^ 0x7472_6169_6e5f_6e7a);
    r.set_stream(epoch);
    r
}

/// The training buffers of one network and dataset (allocated once).
pub struct Trainer {
    tape: Tape<f32>,
    targets: Vec<f32>,
    mask: Vec<f32>,
    /// The complexity's weight per row (0 after a sequence's end), for ragged data only.
    row_weight: Option<Vec<f32>>,
    ylogy: Vec<f32>,
    g_w: Vec<f32>,
    g_a: Vec<f32>,
    rec: Vec<f64>,
    /// The weights transposed, refreshed after every update.
    wt: Vec<f32>,
}

impl Trainer {
    /// Prepares `net` for training on `data`: A starts at 0 (mu_q = 0, sigma_q = 1) and Adam
    /// fresh, unless the network already trained on data of this shape (resume).
    pub fn new(net: &mut Network, data: &Dataset) -> Result<Self> {
        if data.dims != net.arch.dims {
            return Err(Error::shape(
                "data",
                format!("(.., .., {})", net.arch.dims),
                [data.n_seq, data.steps, data.dims],
            ));
        }
        // before any buffer is allocated (the targets alone may be larger than the tape)
        let what = format!("training on {} x {} steps", data.n_seq, data.steps);
        Tape::<f32>::check_size(&net.arch, data.steps, data.n_seq, &what)?;
        let rows = data.n_seq * data.steps;
        fit_posterior(net, data)?;
        if net.train_state.is_none() {
            net.train_state = Some(TrainState {
                adam_w: Adam::new(net.arch.n_params),
                adam_a: Adam::new(net.arch.latent_len(rows)),
            });
        }
        let targets = data.targets_time_major(&net.coding);
        let ylogy = neg_entropy(net.arch.bins, &targets);
        // The passes read padded copies of the weights (the same bits, fewer masked loads),
        // made here and refreshed in place after each epoch's transpose.
        let mut wt = vec![0.0; net.arch.n_params];
        net.arch.transpose_weights(&net.weights, &mut wt);
        let mut tape = Tape::new(&net.arch, data.steps, data.n_seq);
        tape.use_padded_weights(&net.arch, &net.weights, &wt);
        let counts = |r: usize| if data.row_counts(r) { 1.0 } else { 0.0 };
        let mask = (0..rows * net.arch.dims)
            .map(|i| counts(i / net.arch.dims))
            .collect();
        let row_weight = data.is_ragged().then(|| (0..rows).map(counts).collect());
        Ok(Trainer {
            tape,
            mask,
            row_weight,
            ylogy,
            targets,
            g_w: vec![0.0; net.arch.n_params],
            g_a: vec![0.0; net.arch.latent_len(rows)],
            rec: vec![0.0; rows],
            wt,
        })
    }

    /// Runs the passes on the weights as they are stored instead of padded copies (for the
    /// test that the copies change no bits, and for timing them).
    #[doc(hidden)]
    pub fn without_padded_weights(mut self) -> Self {
        self.tape.padded = None;
        self
    }

    /// One epoch: forward with fresh noise, loss, BPTT, one Adam step on the weights and A. A
    /// non-finite loss or gradient ends it before the step ([`Error::Diverged`]): the network
    /// stays as it was.
    pub fn epoch(&mut self, net: &mut Network) -> Result<EpochLog> {
        let Trainer {
            tape,
            targets,
            mask,
            row_weight,
            ylogy,
            g_w,
            g_a,
            rec,
            wt,
        } = self;
        let n = tape.batch as f32;
        let cfg = net.adam_config();
        let mut rng = epoch_rng(net.seed, net.epoch);
        tape.fill_noise(&mut rng, 1.0);
        let post = net
            .posterior
            .as_mut()
            .expect("Trainer::new set the posterior");
        net.arch.transpose_weights(&net.weights, wt);
        if let Some(p) = tape.padded.as_mut() {
            p.refresh(&net.arch, &net.weights, wt);
        }
        forward_posterior(&net.arch, wt, &post.a, tape);
        let obj = Objective {
            targets,
            mask,
            ylogy,
            row_weight: row_weight.as_deref(),
            rec_scale: 1.0 / n,
            kl_scale: 1.0 / n,
        };
        let (rec_err, kld) = logged_figures(&net.arch, tape, &obj, rec);
        let epoch = net.epoch.checked_add(1).ok_or_else(|| {
            Error::InvalidArgument(format!("the epoch count {} cannot grow", net.epoch))
        })?;
        if !(rec_err.is_finite() && kld.iter().all(|k| k.is_finite())) {
            return Err(Error::Diverged {
                epoch,
                what: "loss",
            });
        }
        backward(&net.arch, &net.weights, tape, &obj, g_a, Some(g_w), None);
        if !(all_finite(g_w) && all_finite(g_a)) {
            return Err(Error::Diverged {
                epoch,
                what: "gradient",
            });
        }
        let ts = net
            .train_state
            .as_mut()
            .expect("Trainer::new set the optimiser");
        ts.adam_w.step(&cfg, &mut net.weights, g_w);
        ts.adam_a.step(&cfg, &mut post.a, g_a);
        net.epoch = epoch;
        Ok(EpochLog {
            epoch,
            rec_err,
            kld,
        })
    }
}

/// Gives `net` a posterior A for `data`: its own when it has one of this shape (trained on these
/// lengths, or not trained yet, e.g. imported), else a fresh one (A = 0, Adam fresh) when it has
/// not trained yet; other data after training is an error.
fn fit_posterior(net: &mut Network, data: &Dataset) -> Result<()> {
    let rows = data.n_seq * data.steps;
    let lengths = data.is_ragged().then(|| data.lengths.clone());
    let (shaped, fits) = match &net.posterior {
        Some(p) if p.n_seq == data.n_seq && p.steps == data.steps => (true, p.lengths == lengths),
        _ => (false, false),
    };
    if let Some(p) = net.posterior.as_ref().filter(|_| !fits && net.epoch > 0) {
        if !shaped {
            return Err(Error::shape(
                "data (this network was trained on other data)",
                [p.n_seq, p.steps, net.arch.dims],
                [data.n_seq, data.steps, data.dims],
            ));
        }
        let say = |l: &Option<Vec<usize>>| match l {
            Some(l) => format!("of lengths {l:?}"),
            None => format!("all of length {}", data.steps),
        };
        return Err(Error::InvalidArgument(format!(
            "this network was trained on sequences {}, not {} (give the lengths it trained on \
             to resume)",
            say(&p.lengths),
            say(&lengths)
        )));
    }
    if let Some(p) = net.posterior.as_mut().filter(|_| shaped && !fits) {
        // not trained yet (e.g. imported with its A): keep A, train it on these lengths
        p.lengths = lengths;
    } else if !fits {
        net.posterior = Some(TrainedLatent {
            n_seq: data.n_seq,
            steps: data.steps,
            lengths,
            a: vec![0.0; net.arch.latent_len(rows)],
        });
        net.train_state = None;
    }
    Ok(())
}

/// rec_err and per-layer kld of a forward pass, as the reference logs them (over the rows inside
/// their sequences, for ragged data).
fn logged_figures(
    arch: &Arch,
    tape: &Tape<f32>,
    obj: &Objective<f32>,
    rec: &mut [f64],
) -> (f64, Vec<f64>) {
    let weight = |r: usize| obj.row_weight.map_or(1.0, |w| w[r] as f64);
    let cells: f64 = (0..tape.rows()).map(weight).sum();
    rec_rows(arch, tape, obj, rec);
    let kld = arch
        .layers
        .iter()
        .zip(&tape.layers)
        .map(|(la, lt)| {
            let kl: f64 = lt
                .kl
                .iter()
                .enumerate()
                .map(|(r, &k)| weighted(weight(r), k as f64))
                .sum();
            la.w * kl / (la.z as f64 * cells)
        })
        .collect();
    (rec.iter().sum::<f64>() / cells, kld)
}

/// Whether every value is finite: one pass with eight sums (a lone chain of adds would cost
/// more than the check is worth), each adding 0 per finite value and NaN for NaN or inf.
fn all_finite(v: &[f32]) -> bool {
    let mut acc = [0.0f32; 8];
    let chunks = v.chunks_exact(8);
    let tail = chunks.remainder();
    for c in chunks {
        for (a, &x) in acc.iter_mut().zip(c) {
            *a += x * 0.0;
        }
    }
    acc.iter().chain(tail).all(|x| x.is_finite())
}

/// Trains `net` on `data` for `epochs` more epochs, calling `observer` after each one and its
/// periodic checkpoint (it may read the checkpoint; it may stop the run; the state stays
/// consistent). Returns the learning curve of the epochs run. On divergence
/// ([`Error::Diverged`]) the network keeps its last finite state, which a checkpointed run
/// also writes before it returns the error. A periodic checkpoint that cannot be written ends
/// the run with its error, after the observer has seen that epoch (the network holds it).
pub fn train(
    net: &mut Network,
    data: &Dataset,
    epochs: u64,
    checkpointing: Option<Checkpointing>,
    observer: &mut dyn FnMut(&EpochLog) -> Control,
) -> Result<Vec<EpochLog>> {
    if let Some(c) = checkpointing {
        // before the epochs, not after them
        crate::checkpoint::atomic::check_target(c.path)?;
    }
    let mut trainer = Trainer::new(net, data)?;
    let mut curve = Vec::with_capacity(epochs.min(1 << 16) as usize);
    for _ in 0..epochs {
        let log = match trainer.epoch(net) {
            Ok(log) => log,
            Err(e) => {
                if let Some(c) = checkpointing {
                    crate::checkpoint::save(net, c.path).map_err(|save| after(save, &e))?;
                }
                return Err(e);
            }
        };
        if let Some(c) = checkpointing {
            if c.every > 0 && net.epoch.is_multiple_of(c.every) {
                if let Err(e) = crate::checkpoint::save(net, c.path) {
                    // the epoch ran (the network holds it): its observer still sees it
                    let _ = observer(&log);
                    return Err(e);
                }
            }
        }
        // after the epoch's checkpoint: the observer may read it
        let stop = observer(&log) == Control::Stop;
        curve.push(log);
        if stop {
            break;
        }
    }
    if let Some(c) = checkpointing {
        crate::checkpoint::save(net, c.path)?;
    }
    Ok(curve)
}

/// A checkpoint's error `save` that came while ending the run on `cause` (a divergence): the
/// save's error, which names the file, with the cause in its message.
fn after(save: Error, cause: &Error) -> Error {
    match save {
        Error::Io { path, source } => {
            let why = format!("{source}, writing the checkpoint after: {cause}");
            Error::io(path, std::io::Error::new(source.kind(), why))
        }
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NetworkConfig;

    #[test]
    fn all_finite_finds_any_nan_or_inf() {
        let mut v = vec![1.0e30f32; 21];
        assert!(all_finite(&v) && all_finite(&[]));
        for (i, bad) in [(0, f32::NAN), (7, f32::INFINITY), (20, f32::NEG_INFINITY)] {
            let keep = v[i];
            v[i] = bad;
            assert!(!all_finite(&v), "{i}");
            v[i] = keep;
        }
    }

    /// Training on the padded weight copies (the default) gives the same bits as on the
    /// weights as stored: weights, A and every logged figure, over epochs of updates.
    #[test]
    fn padded_weights_change_no_training_bits() {
        let (n_seq, steps) = (7, 20);
        let cfg = NetworkConfig::experiment1();
        let raw: Vec<f64> = (0..n_seq * steps * 5)
            .map(|i| 0.9 * ((i % 5) as f64 + 0.07 * (i / 5) as f64).sin())
            .collect();
        let mut a = Network::new(cfg.clone(), 3).unwrap();
        let mut b = Network::new(cfg, 3).unwrap();
        let d = Dataset::new(raw, [n_seq, steps, 5], &a.coding).unwrap();
        let mut ta = Trainer::new(&mut a, &d).unwrap();
        let mut tb = Trainer::new(&mut b, &d).unwrap().without_padded_weights();
        for _ in 0..15 {
            let (la, lb) = (ta.epoch(&mut a).unwrap(), tb.epoch(&mut b).unwrap());
            assert_eq!(la.rec_err.to_bits(), lb.rec_err.to_bits());
            assert_eq!(la.kld, lb.kld);
        }
        assert!(ta.tape.padded.is_some() && tb.tape.padded.is_none());
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.weights), bits(&b.weights));
        let (pa, pb) = (a.posterior.as_ref().unwrap(), b.posterior.as_ref().unwrap());
        assert_eq!(bits(&pa.a), bits(&pb.a));
    }

    /// Ragged data: what the rows past each sequence's end hold changes no bit of training
    /// (weights, A of the rows inside, the logged figures), and the rows past the end get no
    /// update of their A.
    #[test]
    fn rows_past_a_sequence_end_change_nothing() {
        let (n_seq, steps, dims) = (3, 12, 5);
        let lengths = vec![12, 7, 3];
        let raw: Vec<f64> = (0..n_seq * steps * dims)
            .map(|i| 0.9 * ((i % 5) as f64 + 0.07 * (i / 5) as f64).sin())
            .collect();
        let mut other = raw.clone();
        for (s, &len) in lengths.iter().enumerate() {
            for v in &mut other[(s * steps + len) * dims..(s + 1) * steps * dims] {
                *v = -*v * 0.5 + 0.1;
            }
        }
        let run = |raw: Vec<f64>| {
            let mut net = Network::new(NetworkConfig::experiment1(), 5).unwrap();
            let d = Dataset::with_lengths(
                raw,
                [n_seq, steps, dims],
                Some(lengths.clone()),
                &net.coding,
            )
            .unwrap();
            let mut t = Trainer::new(&mut net, &d).unwrap();
            let logs: Vec<EpochLog> = (0..10).map(|_| t.epoch(&mut net).unwrap()).collect();
            (net, logs)
        };
        let ((a, la), (b, lb)) = (run(raw.clone()), run(other));
        assert_eq!(la, lb);
        assert_eq!(a.weights, b.weights);
        let (pa, pb) = (a.posterior.unwrap(), b.posterior.unwrap());
        assert_eq!(pa.a, pb.a);
        // the A of a row past its end stays at its start (0)
        let d = Dataset::with_lengths(raw, [n_seq, steps, dims], Some(lengths), &a.coding).unwrap();
        let rows = n_seq * steps;
        for l in 0..a.arch.n_layers() {
            let z = a.arch.layers[l].z;
            let (m, _) = a.arch.latent_slots(rows, l);
            for r in 0..rows {
                let moved = pa.a[m.start + r * z..m.start + (r + 1) * z]
                    .iter()
                    .any(|&v| v != 0.0);
                assert_eq!(moved, d.row_counts(r), "layer {l} row {r}");
            }
        }
    }

    /// The logged figures of ragged data average over the rows inside the sequences: a tape
    /// whose every row reconstructs at ln(bins) per dim and whose KL grows by row.
    #[test]
    fn the_logged_figures_average_over_the_rows_inside() {
        let net = Network::new(NetworkConfig::experiment1(), 0).unwrap();
        let arch = &net.arch;
        let (steps, batch, lengths) = (4, 2, [4, 1]);
        let rows = steps * batch;
        let mut tape = Tape::<f32>::new(arch, steps, batch);
        tape.logits.fill(0.0);
        tape.lse.fill((arch.bins as f32).ln());
        for lt in tape.layers.iter_mut() {
            for (r, k) in lt.kl.iter_mut().enumerate() {
                *k = (r + 1) as f32;
            }
        }
        let mut targets = vec![0.0f32; rows * arch.units()];
        targets.chunks_exact_mut(arch.bins).for_each(|b| b[0] = 1.0);
        let ylogy = neg_entropy(arch.bins, &targets);
        let inside: Vec<usize> = (0..rows)
            .filter(|r| r / batch < lengths[r % batch])
            .collect();
        let mut row_weight = vec![0.0f32; rows];
        inside.iter().for_each(|&r| row_weight[r] = 1.0);
        let mask: Vec<f32> = (0..rows * arch.dims)
            .map(|i| row_weight[i / arch.dims])
            .collect();
        let obj = Objective {
            targets: &targets,
            mask: &mask,
            ylogy: &ylogy,
            row_weight: Some(&row_weight),
            rec_scale: 1.0,
            kl_scale: 1.0,
        };
        let (rec_err, kld) = logged_figures(arch, &tape, &obj, &mut vec![0.0; rows]);
        let per_row = (arch.bins as f64).ln() * arch.dims as f64 / arch.units() as f64;
        assert!((rec_err - per_row).abs() < 1e-6, "{rec_err} vs {per_row}");
        let kl_inside: f64 = inside.iter().map(|&r| (r + 1) as f64).sum();
        for (la, k) in arch.layers.iter().zip(&kld) {
            let want = la.w * kl_inside / (la.z as f64 * inside.len() as f64);
            assert!((k - want).abs() < 1e-9 * want, "{k} vs {want}");
        }
    }

    /// An epoch count at its largest ends training with an error, not a wrap to epoch 0 (which
    /// would replay epoch 0's noise and mislabel the checkpoint).
    #[test]
    fn the_epoch_count_does_not_wrap() {
        let cfg = NetworkConfig::experiment1();
        let raw: Vec<f64> = (0..2 * 4 * 5).map(|i| 0.1 * (i % 7) as f64).collect();
        let mut net = Network::new(cfg, 1).unwrap();
        let d = Dataset::new(raw, [2, 4, 5], &net.coding).unwrap();
        let mut t = Trainer::new(&mut net, &d).unwrap();
        net.epoch = u64::MAX - 1;
        assert_eq!(t.epoch(&mut net).unwrap().epoch, u64::MAX);
        let w = net.weights.clone();
        let err = t.epoch(&mut net).unwrap_err().to_string();
        assert!(err.contains("cannot grow"), "{err}");
        assert_eq!((net.epoch, &net.weights), (u64::MAX, &w));
    }
}
