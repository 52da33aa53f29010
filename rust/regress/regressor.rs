//! A batch of plan or inference samples of any size: [`WindowEngine`]s of at most
//! [`PART_SAMPLES`] samples each (own tape and noise stream, the same targets), run one after
//! another or on several threads, their results joined sample by sample. A part is a whole
//! call's work (its samples never interact with another part's), so the parts need no
//! synchronisation within a call; the restarts are chosen over the whole batch.

use crate::pvrnn::softmax::Coding;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use super::engine::{Budget, Interrupt, RegressConfig, StepResult, WindowEngine, PART_SAMPLES};
use super::result::fe_rank;
use crate::error::{Error, Result};
use crate::pvrnn::{Network, Tape};

/// A regression engine over a trained network (weights frozen), for `cfg.samples` samples.
pub struct Regressor {
    /// The batch's settings (each part holds a copy with its own sample count); while narrowed,
    /// the one sample's.
    cfg: RegressConfig,
    parts: Vec<WindowEngine>,
    /// F_plan per sample of the previous call (empty before the first): picks the restarts.
    last_fe: Vec<f64>,
    /// While narrowed to one sample ([`Regressor::narrow_to`]): the whole batch's settings and
    /// parts, back at [`Regressor::reset`].
    parked: Option<(RegressConfig, Vec<WindowEngine>)>,
    /// Run on the calling thread about every [`POLL_PERIOD`](super::engine::POLL_PERIOD) during
    /// a call; true ends the call after the current iteration ([`Regressor::set_poll`]).
    poll: Option<Poll>,
}

/// A [`Regressor`]'s poll: true asks the running call to end.
pub type Poll = Box<dyn FnMut() -> bool + Send + Sync>;

/// The noise stream of the one-sample engine a batch narrows to: past every part's (0, 1, ..),
/// one per sample of the batch.
const NARROWED_STREAM: u64 = 1 << 32;

impl Regressor {
    pub fn new(net: &Network, cfg: RegressConfig) -> Result<Self> {
        cfg.validate(net.arch.dims)?;
        // the parts' tapes together, before any is made (each part checks only its own)
        let what = format!("window {} x {} samples", cfg.window, cfg.samples);
        let sizes = part_sizes(cfg.samples);
        // each part holds the weights, their transpose and padded copies of both
        let copies = sizes.len() as f64 * 4.0 * net.arch.n_params as f64;
        Tape::<f32>::check_size_with(&net.arch, cfg.window, cfg.samples, copies, &what)?;
        let parts = sizes
            .into_iter()
            .enumerate()
            .map(|(k, n)| {
                let pc = RegressConfig {
                    samples: n,
                    restarts: 0,
                    ..cfg.clone()
                };
                WindowEngine::new(net, pc, k as u64)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Regressor {
            cfg,
            parts,
            last_fe: Vec::new(),
            parked: None,
            poll: None,
        })
    }

    /// The settings of the samples it optimises: those it was made with, or while narrowed
    /// ([`Regressor::narrow_to`]) the same for one sample.
    pub fn cfg(&self) -> &RegressConfig {
        &self.cfg
    }

    /// The network's softmax coding (its raw range).
    pub fn coding(&self) -> &Coding {
        self.parts[0].coding()
    }

    /// Raw dims of a row.
    pub fn dims(&self) -> usize {
        self.parts[0].dims()
    }

    /// Observations taken so far.
    pub fn observed(&self) -> usize {
        self.parts[0].observed()
    }

    /// Forgets the episode: empty history, window at t = 1, A = 0, the whole batch again.
    pub fn reset(&mut self) {
        if let Some((cfg, parts)) = self.parked.take() {
            self.cfg = cfg;
            self.parts = parts;
        }
        self.parts.iter_mut().for_each(WindowEngine::reset);
        self.last_fe.clear();
    }

    /// From the next call on, optimises sample `b` (numbered over the batch) alone, from where
    /// it stands ([`WindowEngine::narrowed`]); the other samples are set aside until
    /// [`Regressor::reset`]. Results then hold one sample. A committed planner uses it: the
    /// samples it does not execute would cost their iterations for nothing.
    pub fn narrow_to(&mut self, b: usize) {
        assert!(b < self.cfg.samples, "sample {b} of {}", self.cfg.samples);
        if self.cfg.samples == 1 {
            return;
        }
        let (k, local) = self.locate(b);
        let one = self.parts[k].narrowed(local, NARROWED_STREAM + b as u64);
        let cfg = one.cfg.clone();
        let batch_cfg = std::mem::replace(&mut self.cfg, cfg);
        let batch = std::mem::replace(&mut self.parts, vec![one]);
        self.parked = Some((batch_cfg, batch));
        self.last_fe.clear();
    }

    /// (part, sample within it) of sample `b`, numbered over the batch.
    fn locate(&self, b: usize) -> (usize, usize) {
        let mut first = 0;
        for (k, p) in self.parts.iter().enumerate() {
            if b < first + p.cfg.samples {
                return (k, b - first);
            }
            first += p.cfg.samples;
        }
        panic!("sample {b} of {first}")
    }

    /// A of sample `b` (numbered over the batch), every layer and row.
    #[cfg(test)]
    pub(crate) fn latent_of(&self, b: usize) -> Vec<f32> {
        let (k, local) = self.locate(b);
        self.parts[k].latent_of(local)
    }

    /// Sets the poll every call runs (None: none). Python's bindings poll for Ctrl-C: a long
    /// call then ends after the current iteration, as at a spent time budget, and raises.
    pub fn set_poll(&mut self, poll: Option<Poll>) {
        self.poll = poll;
    }

    /// Whether [`Regressor::narrow_to`] has set the batch aside (until the next reset).
    pub fn narrowed(&self) -> bool {
        self.parked.is_some()
    }

    /// Appends an observed row to every part without optimising (see
    /// [`WindowEngine::preload`]).
    pub fn preload(&mut self, observed: &[Option<f64>]) -> Result<()> {
        self.parts.iter_mut().try_for_each(|p| p.preload(observed))
    }

    /// One sensorimotor step (see [`WindowEngine::step_with`]).
    pub fn step(&mut self, observed: &[Option<f64>], goal: &[Option<f64>]) -> Result<StepResult> {
        self.step_with(observed, goal, Budget::default())
    }

    /// [`Regressor::step`] with this call's iteration count and time budget overridden. With
    /// parts run one after another, each gets an equal share of what is left of the budget.
    pub fn step_with(
        &mut self,
        observed: &[Option<f64>],
        goal: &[Option<f64>],
        budget: Budget,
    ) -> Result<StepResult> {
        budget.validate()?;
        // a rejected call changes nothing (the restarts come after the checks)
        self.parts[0].check_rows(observed, goal)?;
        self.restart_worst();
        let time = budget.time.or(self.cfg.time_budget);
        let threads = self.cfg.threads.min(self.parts.len()).max(1);
        let flag = AtomicBool::new(false);
        // The first poll comes a period in (the caller has just looked for signals itself).
        let mut own = Interrupt {
            flag: Some(&flag),
            poll: self.poll.as_deref_mut().map(|p| p as _),
            last_poll: Some(Instant::now()),
        };
        let results = if threads == 1 {
            run_parts(&mut self.parts, observed, goal, budget, time, &mut own)
        } else {
            // The calling thread runs the first chunk of parts (and the poll), the others theirs.
            let per = self.parts.len().div_ceil(threads);
            let mut chunks = self.parts.chunks_mut(per);
            let first = chunks.next().expect("at least one part");
            std::thread::scope(|s| {
                let flag = &flag;
                let handles: Vec<_> = chunks
                    .map(|chunk| {
                        s.spawn(move || {
                            let mut theirs = Interrupt {
                                flag: Some(flag),
                                ..Interrupt::default()
                            };
                            run_parts(chunk, observed, goal, budget, time, &mut theirs)
                        })
                    })
                    .collect();
                let mut all = run_parts(first, observed, goal, budget, time, &mut own)?;
                for h in handles {
                    all.extend(h.join().expect("a regression part panicked")?);
                }
                Ok(all)
            })
        }?;
        let joined = join(results);
        self.last_fe.clone_from(&joined.free_energy);
        self.restart_diverged(&joined)?;
        Ok(joined)
    }

    /// Samples that diverged in this call ([`StepResult::diverged`]: a step size or TTM weight
    /// too large for the network) start the next call from A = 0; when every sample diverged,
    /// the call fails with [`Error::RegressionDiverged`] instead of returning a NaN plan.
    fn restart_diverged(&mut self, res: &StepResult) -> Result<()> {
        let bad: Vec<usize> = (0..res.samples).filter(|&b| res.diverged(b)).collect();
        if bad.is_empty() {
            return Ok(());
        }
        self.restart_samples(&bad);
        if bad.len() < res.samples {
            return Ok(());
        }
        Err(Error::RegressionDiverged {
            iterations: res.iterations,
            samples: res.samples,
        })
    }

    /// Re-initialises the `cfg.restarts` samples with the highest F_plan of the previous call
    /// (never its best), over the whole batch.
    fn restart_worst(&mut self) {
        if self.cfg.restarts == 0 || self.last_fe.len() != self.cfg.samples {
            return;
        }
        let worst = worst_samples(&self.last_fe, self.cfg.restarts);
        self.restart_samples(&worst);
    }

    /// Re-initialises A of the given samples (indices over the whole batch) to 0.
    fn restart_samples(&mut self, samples: &[usize]) {
        let mut first = 0;
        for part in &mut self.parts {
            let n = part.cfg.samples;
            let local: Vec<usize> = samples
                .iter()
                .filter(|&&b| (first..first + n).contains(&b))
                .map(|&b| b - first)
                .collect();
            part.restart(&local);
            first += n;
        }
    }
}

/// Sizes of the parts of a batch of `samples`: as few as hold at most [`PART_SAMPLES`] each,
/// as equal as possible.
fn part_sizes(samples: usize) -> Vec<usize> {
    let n = samples.div_ceil(PART_SAMPLES).max(1);
    (0..n)
        .map(|k| samples / n + usize::from(k < samples % n))
        .collect()
}

/// The `k` samples with the highest free energy (a non-finite one counts as the highest).
fn worst_samples(fe: &[f64], k: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..fe.len()).collect();
    order.sort_by(|&a, &b| fe_rank(fe[b]).total_cmp(&fe_rank(fe[a])));
    order.truncate(k);
    order
}

/// Runs `parts` one after another, each with an equal share of the time left.
fn run_parts(
    parts: &mut [WindowEngine],
    observed: &[Option<f64>],
    goal: &[Option<f64>],
    budget: Budget,
    time: Option<f64>,
    interrupt: &mut Interrupt<'_>,
) -> Result<Vec<StepResult>> {
    let start = Instant::now();
    let n = parts.len();
    let mut out = Vec::with_capacity(n);
    for (k, part) in parts.iter_mut().enumerate() {
        let share = time.map(|t| {
            let left = (t - start.elapsed().as_secs_f64()).max(1e-9);
            left / (n - k) as f64
        });
        let b = Budget {
            iterations: budget.iterations,
            time: share,
        };
        out.push(part.step_until(observed, goal, b, interrupt)?);
    }
    Ok(out)
}

/// One result from the parts' (samples in part order; `iterations` the fewest any part ran).
fn join(parts: Vec<StepResult>) -> StepResult {
    let mut it = parts.into_iter();
    let mut r = it.next().expect("at least one part");
    for p in it {
        r.samples += p.samples;
        r.iterations = r.iterations.min(p.iterations);
        r.plan.extend(p.plan);
        r.free_energy.extend(p.free_energy);
        r.evidence_rec.extend(p.evidence_rec);
        r.evidence_kl.extend(p.evidence_kl);
        r.expected_rec.extend(p.expected_rec);
        r.expected_kl.extend(p.expected_kl);
        r.z_info.extend(p.z_info);
        r.distal_p.extend(p.distal_p);
        r.gamma.extend(p.gamma);
    }
    r.best = r.lowest_fe_sample();
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NetworkConfig;

    fn net() -> Network {
        Network::new(NetworkConfig::two_layers([6, 4], [2, 2], 0.01), 0).unwrap()
    }

    fn config(samples: usize, threads: usize) -> RegressConfig {
        RegressConfig {
            window: 8,
            samples,
            threads,
            iterations: 3,
            ..RegressConfig::experiment1()
        }
    }

    const OBS: [Option<f64>; 5] = [Some(-0.6), Some(0.6), None, None, None];
    const GOAL: [Option<f64>; 5] = [None, None, Some(0.4), Some(1.0), None];

    #[test]
    fn narrowing_keeps_one_sample_of_its_part_until_reset() {
        let net = net();
        let n = PART_SAMPLES + 4; // two parts of 10
        let mut r = Regressor::new(&net, config(n, 1)).unwrap();
        assert_eq!(r.step(&OBS, &GOAL).unwrap().samples, n);
        let want = r.parts[1].latent_of(3);
        r.narrow_to(13);
        assert!(r.narrowed() && r.parts.len() == 1 && r.cfg().samples == 1);
        assert_eq!(
            r.parts[0].latent_of(0),
            want,
            "sample 13 = part 1's sample 3"
        );
        let one = r.step(&OBS, &GOAL).unwrap();
        assert_eq!((one.samples, one.best, one.free_energy.len()), (1, 0, 1));
        r.reset();
        assert!(!r.narrowed() && r.cfg().samples == n && r.observed() == 0);
        assert_eq!(r.step(&OBS, &GOAL).unwrap().samples, n);
        // Restarts (goal inference's option) never touch the one sample kept.
        let mut r = Regressor::new(
            &net,
            RegressConfig {
                restarts: 2,
                ..config(4, 1)
            },
        )
        .unwrap();
        r.step(&OBS, &GOAL).unwrap();
        r.narrow_to(1);
        assert_eq!(r.cfg().restarts, 0);
        r.step(&OBS, &GOAL).unwrap();
        let kept = r.latent_of(0);
        r.restart_worst(); // what the next call does first: must leave the one sample alone
        assert_eq!(r.latent_of(0), kept);
    }

    #[test]
    fn a_call_whose_every_sample_diverges_fails_and_restarts_them() {
        let net = net();
        let mut cfg = config(PART_SAMPLES + 4, 1); // two parts
        cfg.adam.lr = 1e30;
        let mut r = Regressor::new(&net, cfg).unwrap();
        let err = r.step(&OBS, &GOAL).unwrap_err();
        assert!(
            matches!(err, Error::RegressionDiverged { samples, .. } if samples == PART_SAMPLES + 4)
        );
        assert!(err.to_string().contains("lower lr"), "{err}");
        for b in [0, PART_SAMPLES + 3] {
            assert!(
                r.latent_of(b).iter().all(|&v| v == 0.0),
                "sample {b} starts again at A = 0"
            );
        }
        assert_eq!(r.observed(), 1, "the valid observation is kept");
    }

    #[test]
    fn diverged_samples_rank_last_and_restart() {
        let (neg_nan, inf) = (-f64::NAN, f64::INFINITY);
        assert!(neg_nan.is_sign_negative());
        assert_eq!(worst_samples(&[0.1, neg_nan, 0.5, inf], 2), vec![1, 3]);
        // one sample of a call diverges: the call returns, that sample starts again at A = 0
        let net = net();
        let mut r = Regressor::new(&net, config(4, 1)).unwrap();
        let mut res = r.step(&OBS, &GOAL).unwrap();
        assert!((0..4).all(|b| !res.diverged(b)));
        let kept = r.latent_of(0);
        res.free_energy = vec![1.0, neg_nan, 0.1, inf];
        res.plan[2 * res.window * res.dims] = f64::NAN; // a finite F, a NaN plan
        assert!(res.diverged(1) && res.diverged(2) && res.diverged(3) && !res.diverged(0));
        assert_eq!(
            res.lowest_fe_sample(),
            0,
            "diverged samples rank last, -NaN too"
        );
        res.free_energy[3] = 0.5;
        assert_eq!(res.lowest_fe_sample(), 3);
        res.free_energy[3] = inf;
        r.restart_diverged(&res).unwrap();
        assert_eq!(r.latent_of(0), kept);
        assert!([1, 2, 3]
            .iter()
            .all(|&b| r.latent_of(b).iter().all(|&v| v == 0.0)));
    }

    #[test]
    fn a_poll_that_asks_ends_every_part_early() {
        let net = net();
        for threads in [1, 2] {
            let cfg = RegressConfig {
                iterations: 1_000_000,
                ..config(PART_SAMPLES + 4, threads)
            };
            let mut r = Regressor::new(&net, cfg).unwrap();
            let polls = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
            let seen = polls.clone();
            r.set_poll(Some(Box::new(move || {
                seen.fetch_add(1, std::sync::atomic::Ordering::Relaxed) >= 1 // asks at its 2nd poll
            })));
            let t0 = Instant::now();
            let res = r.step(&OBS, &GOAL).unwrap();
            assert!(t0.elapsed().as_secs_f64() < 5.0, "threads {threads}");
            assert!(res.iterations < 1_000_000 && res.samples == PART_SAMPLES + 4);
            assert!(res.free_energy.iter().all(|f| f.is_finite()));
            assert_eq!(polls.load(std::sync::atomic::Ordering::Relaxed), 2);
            // without a poll the call runs its iterations
            r.set_poll(None);
            let short = Budget {
                iterations: Some(7),
                time: None,
            };
            assert_eq!(r.step_with(&OBS, &GOAL, short).unwrap().iterations, 7);
        }
    }

    #[test]
    fn parts_hold_at_most_part_samples_each() {
        assert_eq!(part_sizes(1), vec![1]);
        assert_eq!(part_sizes(PART_SAMPLES), vec![PART_SAMPLES]);
        assert_eq!(part_sizes(PART_SAMPLES + 1).len(), 2);
        let s = part_sizes(1000);
        assert_eq!(s.iter().sum::<usize>(), 1000);
        assert!(s
            .iter()
            .all(|&n| n <= PART_SAMPLES && n + 1 >= 1000 / s.len()));
    }

    #[test]
    fn a_small_batch_is_one_window_engine() {
        let net = net();
        let mut r = Regressor::new(&net, config(3, 2)).unwrap();
        let mut e = WindowEngine::new(&net, config(3, 1), 0).unwrap();
        for _ in 0..3 {
            let (a, b) = (
                r.step(&OBS, &GOAL).unwrap(),
                e.step_with(&OBS, &GOAL, Budget::default()).unwrap(),
            );
            assert_eq!(a.plan, b.plan);
            assert_eq!(a.free_energy, b.free_energy);
        }
    }

    #[test]
    fn threads_do_not_change_the_results_and_parts_are_joined() {
        let net = net();
        let n = 2 * PART_SAMPLES + 3;
        let mut one = Regressor::new(&net, config(n, 1)).unwrap();
        let mut two = Regressor::new(&net, config(n, 2)).unwrap();
        let (mut a, mut b) = (None, None);
        for _ in 0..2 {
            a = Some(one.step_with(&OBS, &GOAL, Budget::default()).unwrap());
            b = Some(two.step(&OBS, &GOAL).unwrap());
        }
        let (a, b) = (a.unwrap(), b.unwrap());
        assert_eq!(a.plan, b.plan);
        assert_eq!(a.free_energy, b.free_energy);
        assert_eq!(a.samples, n);
        assert_eq!(a.plan.len(), n * 8 * 5);
        assert_eq!(a.z_info.len(), n * 2 * 8);
        assert_eq!(a.distal_p.len(), n * 8);
        let best = (0..n)
            .min_by(|&x, &y| a.free_energy[x].total_cmp(&a.free_energy[y]))
            .unwrap();
        assert_eq!(a.best, best);
        // The parts have their own noise: no two samples share a plan.
        let first = &a.plan[..8 * 5];
        let other = &a.plan[PART_SAMPLES * 8 * 5..(PART_SAMPLES + 1) * 8 * 5];
        assert_ne!(first, other);
    }

    #[test]
    fn a_rejected_call_restarts_nothing() {
        let net = net();
        let cfg = RegressConfig {
            restarts: 1,
            ..config(3, 1)
        };
        let mut r = Regressor::new(&net, cfg).unwrap();
        r.step(&OBS, &GOAL).unwrap();
        let before: Vec<Vec<f32>> = (0..3).map(|b| r.parts[0].latent_of(b)).collect();
        let bad = [Some(f64::NAN), None, None, None, None];
        assert!(r.step(&bad, &GOAL).is_err());
        let after: Vec<Vec<f32>> = (0..3).map(|b| r.parts[0].latent_of(b)).collect();
        assert_eq!(before, after);
        assert_eq!(r.observed(), 1);
    }

    #[test]
    fn every_part_runs_within_a_spent_time_budget() {
        let net = net();
        let mut r = Regressor::new(&net, config(2 * PART_SAMPLES + 1, 1)).unwrap();
        let tiny = Budget {
            iterations: None,
            time: Some(1e-9),
        };
        let res = r.step_with(&OBS, &GOAL, tiny).unwrap();
        assert_eq!((res.iterations, res.samples), (1, 2 * PART_SAMPLES + 1));
        assert!(res.free_energy.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn restarts_pick_the_worst_over_the_whole_batch() {
        assert_eq!(worst_samples(&[0.3, f64::NAN, 0.1, 0.5], 2), vec![1, 3]);
        let net = net();
        let cfg = RegressConfig {
            restarts: 2,
            ..config(PART_SAMPLES + 2, 1)
        };
        let mut r = Regressor::new(&net, cfg).unwrap();
        r.step(&OBS, &GOAL).unwrap();
        // The two worst: sample 0 (part 0) and the last sample (the last of part 1).
        let n = PART_SAMPLES + 2;
        r.last_fe = (0..n).map(|b| b as f64 * 1e-3).collect();
        r.last_fe[0] = 9.0;
        let last = r.parts[1].cfg.samples - 1;
        assert!(r.parts[1].latent_of(last).iter().any(|&v| v != 0.0));
        r.restart_worst();
        assert!(r.parts[0].latent_of(0).iter().all(|&v| v == 0.0));
        assert!(r.parts[1].latent_of(last).iter().all(|&v| v == 0.0));
        assert!(r.parts[0].latent_of(1).iter().any(|&v| v != 0.0));
        assert!(r.parts[1].latent_of(0).iter().any(|&v| v != 0.0));
    }
}
