//! The window engine: one mechanism for planning and goal inference (spec/planning.md "One
//! call"). Each call appends an observation (sliding the window when its past part is full),
//! builds the masked targets, resets Adam on A and iterates forward -> F_plan -> BPTT into A
//! only -> Adam, with fresh noise each iteration and the weights frozen. Up to
//! [`PART_SAMPLES`] independent samples (own noise, same targets) run together as the batch of
//! one forward pass; [`Regressor`](super::regressor::Regressor) runs larger batches as parts.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

pub use super::config::{Budget, RegressConfig};
use super::distal::{distal_probs, marker_values, DISTAL_TEMPERATURE};
use super::objective::{gammas, plan_grad, PlanObjective, Ttm};
pub use super::result::StepResult;
use super::window::{slide, WindowPos};
use crate::error::{check_finite, Error, Result};
use crate::pvrnn::adam::Adam;
use crate::pvrnn::objective::{kl_coeff, neg_entropy, rec_rows};
use crate::pvrnn::softmax::{Calibration, Coding};
use crate::pvrnn::{forward_posterior, forward_prior, Arch, Network, Objective, Tape};

/// Samples one [`WindowEngine`] holds at most: larger batches run as parts of this size (a
/// bigger tape outgrows L2 and costs more per sample: 74 us per sample-iteration at 32, 120 at
/// 128, 127 at 250).
pub const PART_SAMPLES: usize = 16;

/// One window over a trained network (weights frozen) for a batch of samples in one tape.
pub struct WindowEngine {
    arch: Arch,
    coding: Coding,
    /// Set when `cfg.calibrated_decode`.
    calibration: Option<Calibration>,
    w: Vec<f32>,
    wt: Vec<f32>,
    pub cfg: RegressConfig,
    pos: WindowPos,
    tape: Tape<f32>,
    latent: Vec<f32>,
    grad: Vec<f32>,
    adam: Adam<f32>,
    targets: Vec<f32>,
    mask: Vec<f32>,
    ylogy: Vec<f32>,
    gx: Vec<f32>,
    scratch_p: Vec<f64>,
    scratch_m: Vec<f64>,
    /// The window's observed rows (per dim: Some(value) or not observed), oldest first: as
    /// many as its past part (`pos.past`), so a controller that runs for hours holds 35 rows,
    /// not every row it has seen.
    history: VecDeque<Vec<Option<f64>>>,
    /// Whether the episode has had a call that optimised (`prior_init` acts at its first).
    started: bool,
    rng: ChaCha8Rng,
    stream: u64,
}

/// The noise generator of a part: ChaCha8 from `seed`, on stream `stream`.
fn noise_rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    if stream != 0 {
        rng.set_stream(stream);
    }
    rng
}

/// How often the calling thread runs a call's [`Interrupt`] poll.
pub const POLL_PERIOD: Duration = Duration::from_millis(100);

/// A request to end a call early (Ctrl-C, from Python): a flag every part's loop reads each
/// iteration, and, on the calling thread, a poll run about every [`POLL_PERIOD`] that sets it.
/// The call then ends as at a spent time budget: the current iteration is its scored last.
#[derive(Default)]
pub struct Interrupt<'a> {
    pub flag: Option<&'a AtomicBool>,
    pub poll: Option<&'a mut (dyn FnMut() -> bool + Send)>,
    pub last_poll: Option<Instant>,
}

impl Interrupt<'_> {
    /// Whether the call should end now.
    fn requested(&mut self) -> bool {
        let Some(flag) = self.flag else {
            return false;
        };
        if flag.load(Ordering::Relaxed) {
            return true;
        }
        if let Some(poll) = self.poll.as_mut() {
            let now = Instant::now();
            if self.last_poll.is_none_or(|t| now - t >= POLL_PERIOD) {
                self.last_poll = Some(now);
                if poll() {
                    flag.store(true, Ordering::Relaxed);
                    return true;
                }
            }
        }
        false
    }
}

/// What an engine holds of its network: the layout, the coding, the weights (and transposed).
struct NetSide {
    arch: Arch,
    coding: Coding,
    calibration: Option<Calibration>,
    w: Vec<f32>,
    wt: Vec<f32>,
}

impl WindowEngine {
    /// `stream`: the ChaCha stream of this engine's noise (0 for the first part of a batch).
    pub fn new(net: &Network, cfg: RegressConfig, stream: u64) -> Result<Self> {
        cfg.validate(net.arch.dims)?;
        let what = format!("window {} x {} samples", cfg.window, cfg.samples);
        Tape::<f32>::check_size(&net.arch, cfg.window, cfg.samples, &what)?;
        let (arch, w) = (net.arch.clone(), net.weights.clone());
        let mut wt = vec![0.0; w.len()];
        arch.transpose_weights(&w, &mut wt);
        let calibration = match cfg.calibrated_decode {
            true => Some(net.coding.calibration()?),
            false => None,
        };
        let net_side = NetSide {
            arch,
            coding: net.coding.clone(),
            calibration,
            w,
            wt,
        };
        Ok(Self::assemble(net_side, cfg, stream))
    }

    /// A fresh engine (t = 1, A = 0) over `net` for `cfg.samples` samples.
    fn assemble(net: NetSide, cfg: RegressConfig, stream: u64) -> Self {
        let NetSide {
            arch,
            coding,
            calibration,
            w,
            wt,
        } = net;
        let (steps, batch) = (cfg.window, cfg.samples);
        let rows = steps * batch;
        let n = arch.latent_len(rows);
        let mut tape = Tape::new(&arch, steps, batch);
        tape.use_padded_weights(&arch, &w, &wt);
        WindowEngine {
            tape,
            latent: vec![0.0; n],
            grad: vec![0.0; n],
            adam: Adam::new(n),
            targets: vec![0.0; rows * arch.units()],
            mask: vec![0.0; rows * arch.dims],
            ylogy: vec![0.0; rows * arch.dims],
            gx: vec![0.0; rows * arch.units()],
            scratch_p: vec![0.0; steps],
            scratch_m: vec![0.0; steps],
            coding,
            calibration,
            pos: WindowPos::with_past(steps, cfg.max_past()),
            history: VecDeque::new(),
            started: false,
            rng: noise_rng(cfg.seed, stream),
            stream,
            arch,
            w,
            wt,
            cfg,
        }
    }

    /// A one-sample engine that carries on sample `b` of this one where this one stands: the
    /// window position and history, b's A over the window and its states of the last forward
    /// pass (the start state, and the state after row 0 that the next call's slide keeps). Its
    /// noise comes from its own `stream`. The samples of a batch never interact, so b goes on
    /// as it would have in the batch, with other noise (and other roundings: one row's
    /// products split k in two, a batch's do not).
    pub fn narrowed(&self, b: usize, stream: u64) -> Self {
        assert!(b < self.cfg.samples, "sample {b} of {}", self.cfg.samples);
        let net_side = NetSide {
            arch: self.arch.clone(),
            coding: self.coding.clone(),
            calibration: self.calibration.clone(),
            w: self.w.clone(),
            wt: self.wt.clone(),
        };
        // No restarts (they pick a batch's worst samples; a valid config has fewer than samples).
        let cfg = RegressConfig {
            samples: 1,
            restarts: 0,
            ..self.cfg.clone()
        };
        let mut one = Self::assemble(net_side, cfg, stream);
        one.pos = self.pos;
        one.history.clone_from(&self.history);
        one.started = self.started;
        one.latent = self
            .sample_ranges(b)
            .flat_map(|r| self.latent[r].iter().copied())
            .collect();
        let batch = self.cfg.samples;
        let layers = self.tape.layers.iter().zip(&self.arch.layers);
        for (dst, (src, la)) in one.tape.layers.iter_mut().zip(layers) {
            let n = la.d;
            for slot in 0..=self.cfg.window {
                let from = (slot * batch + b) * n..(slot * batch + b + 1) * n;
                dst.d[slot * n..(slot + 1) * n].copy_from_slice(&src.d[from.clone()]);
                dst.h[slot * n..(slot + 1) * n].copy_from_slice(&src.h[from]);
            }
        }
        one
    }

    /// The network's softmax coding (its raw range).
    pub fn coding(&self) -> &Coding {
        &self.coding
    }

    /// Raw dims of a row.
    pub fn dims(&self) -> usize {
        self.arch.dims
    }

    /// Observations taken so far.
    pub fn observed(&self) -> usize {
        self.pos.observed()
    }

    /// Forgets the episode: empty history, window at t = 1, A = 0.
    pub fn reset(&mut self) {
        self.pos = WindowPos::with_past(self.cfg.window, self.cfg.max_past());
        self.history.clear();
        self.started = false;
        self.latent.fill(0.0);
        self.tape.clear_start(&self.arch);
        self.rng = noise_rng(self.cfg.seed, self.stream);
    }

    fn check_row(&self, name: &str, row: &[Option<f64>]) -> Result<()> {
        if row.len() != self.arch.dims {
            return Err(Error::shape(name, self.arch.dims, row.len()));
        }
        let vals: Vec<f64> = row.iter().flatten().copied().collect();
        check_finite(name, &vals)?;
        self.coding.check_raw(name, &vals)
    }

    /// Checks a call's observation and goal rows (length, finite, in the coding's range).
    pub(crate) fn check_rows(&self, observed: &[Option<f64>], goal: &[Option<f64>]) -> Result<()> {
        self.check_row("observation", observed)?;
        self.check_row("goal", goal)
    }

    /// Appends an observed row (per raw dim, None = not observed) without optimising: the rows
    /// before the last of an offline regression ([`super::offline`]). Only while the window
    /// keeps room for the next call's row: a slide needs the state of a forward pass.
    pub fn preload(&mut self, observed: &[Option<f64>]) -> Result<()> {
        self.check_row("observation", observed)?;
        if self.pos.past + 1 >= self.pos.max_past() {
            return Err(Error::InvalidArgument(format!(
                "a window of {} observed rows takes at most {} preloaded rows (the next call's row must not slide it)",
                self.pos.max_past(),
                self.pos.max_past() - 1
            )));
        }
        self.history.push_back(observed.to_vec());
        self.pos.advance();
        Ok(())
    }

    /// One sensorimotor step: append `observed` (per raw dim, None = not observed) and optimise
    /// the window against it, with `goal` (per raw dim, None = free) as the target of every row,
    /// for `budget`'s iterations and time (where given; else the config's).
    pub fn step_with(
        &mut self,
        observed: &[Option<f64>],
        goal: &[Option<f64>],
        budget: Budget,
    ) -> Result<StepResult> {
        self.step_until(observed, goal, budget, &mut Interrupt::default())
    }

    /// [`WindowEngine::step_with`] that also ends early when `interrupt` asks.
    pub fn step_until(
        &mut self,
        observed: &[Option<f64>],
        goal: &[Option<f64>],
        budget: Budget,
        interrupt: &mut Interrupt<'_>,
    ) -> Result<StepResult> {
        budget.validate()?;
        self.check_rows(observed, goal)?;
        self.take_observation(observed);
        self.begin_call(goal);
        let n_iter = budget.iterations.unwrap_or(self.cfg.iterations);
        let deadline = budget
            .time
            .or(self.cfg.time_budget)
            .map(|t| Instant::now() + Duration::from_secs_f64(t));
        Ok(self.iterate(n_iter, deadline, interrupt))
    }

    /// Appends an observed row to the history, sliding the window (and A) when its past part
    /// is full (spec/planning.md "One call", step 1).
    fn take_observation(&mut self, observed: &[Option<f64>]) {
        self.history.push_back(observed.to_vec());
        if self.pos.past > 0 && self.pos.advance() {
            slide(&self.arch, &mut self.tape, &mut self.latent);
            self.history.pop_front();
        } else if self.pos.past == 0 {
            self.pos.advance();
        }
        debug_assert_eq!(self.history.len(), self.pos.past);
    }

    /// The call's targets toward `goal`, the first call's prior start (`prior_init`) and a
    /// fresh Adam on A (steps 1-2).
    fn begin_call(&mut self, goal: &[Option<f64>]) {
        self.build_targets(goal);
        if self.cfg.prior_init && !self.started {
            self.init_from_prior();
        }
        self.started = true;
        self.tape.initial = self.pos.initial();
        self.adam.reset();
    }

    /// The call's weights of F_plan (eq. 12, + k gamma of eq. 14): kappa (1/W by default) on
    /// the complexity term, and the TTM term when `ttm > 0`.
    fn plan_weights(&self) -> (f32, Option<Ttm>) {
        let kappa = self.cfg.kappa.unwrap_or(1.0 / self.cfg.window as f64) as f32;
        let ttm = (self.cfg.ttm > 0.0).then(|| Ttm {
            k: self.cfg.ttm,
            marker_dim: self.cfg.marker_dim.unwrap_or(0),
        });
        (kappa, ttm)
    }

    /// Step 3: forward with fresh noise -> F_plan -> BPTT into A -> Adam, for `n_iter`
    /// iterations or until `deadline` or `interrupt`; the last forward pass is scored and
    /// decoded (it also takes its Adam step, so the next call starts from it).
    fn iterate(
        &mut self,
        n_iter: usize,
        deadline: Option<Instant>,
        interrupt: &mut Interrupt<'_>,
    ) -> StepResult {
        let (kappa, ttm) = self.plan_weights();
        for it in 0..n_iter {
            let last = it + 1 == n_iter
                || deadline.is_some_and(|d| Instant::now() >= d)
                || interrupt.requested();
            // the scored (last) iteration decodes every output and needs the log-sum-exps; the
            // others compute only what the gradient of F_plan reads
            self.tape.partial = !last;
            self.tape.fill_noise(&mut self.rng, 1.0);
            forward_posterior(&self.arch, &self.wt, &self.latent, &mut self.tape);
            let po = PlanObjective {
                obj: Objective {
                    targets: &self.targets,
                    mask: &self.mask,
                    ylogy: &self.ylogy,
                    row_weight: None,
                    rec_scale: 1.0,
                    kl_scale: kappa,
                },
                ttm,
            };
            let result = last.then(|| self.collect(&po, it + 1));
            plan_grad(
                &self.arch,
                &self.coding,
                &self.w,
                &mut self.tape,
                &po,
                &mut self.grad,
                &mut self.gx,
                &mut self.scratch_p,
                &mut self.scratch_m,
            );
            self.adam.step(&self.cfg.adam, &mut self.latent, &self.grad);
            if let Some(result) = result {
                return result;
            }
        }
        unreachable!("Budget::validate requires iterations >= 1")
    }

    /// Sets A of every sample and row to the prior along one prior sample path (eq. 4; row 0 of
    /// an initial window: N(0, 1), A = 0).
    fn init_from_prior(&mut self) {
        self.tape.initial = self.pos.initial();
        self.tape.fill_noise(&mut self.rng, 1.0);
        forward_prior(&self.arch, &self.wt, &mut self.tape);
        let rows = self.cfg.window * self.cfg.samples;
        let lim = 1.0 - 1e-6;
        for l in 0..self.arch.n_layers() {
            let (rm, rs) = self.arch.latent_slots(rows, l);
            let lt = &self.tape.layers[l];
            for (a, &m) in self.latent[rm].iter_mut().zip(&lt.mu_p) {
                *a = m.clamp(-lim, lim).atanh();
            }
            self.latent[rs].copy_from_slice(&lt.s_p[..rows * self.arch.layers[l].z]);
        }
    }

    /// The ranges of `latent` that hold sample `b`'s A: per layer mu then sigma, one range of
    /// z values per window row.
    fn sample_ranges(&self, b: usize) -> impl Iterator<Item = std::ops::Range<usize>> + '_ {
        let (batch, window) = (self.cfg.samples, self.cfg.window);
        (0..self.arch.n_layers()).flat_map(move |l| {
            let z = self.arch.layers[l].z;
            let (rm, rs) = self.arch.latent_slots(window * batch, l);
            [rm.start, rs.start].into_iter().flat_map(move |start| {
                (0..window).map(move |t| {
                    let i = start + (t * batch + b) * z;
                    i..i + z
                })
            })
        })
    }

    /// A of sample `b`, every layer and row (mu then sigma per layer).
    #[cfg(test)]
    pub(crate) fn latent_of(&self, b: usize) -> Vec<f32> {
        self.sample_ranges(b)
            .flat_map(|r| self.latent[r].iter().copied())
            .collect()
    }

    /// Re-initialises A (to 0, over every window row) of the given samples (see
    /// [`RegressConfig::restarts`]).
    pub fn restart(&mut self, samples: &[usize]) {
        for &b in samples {
            let ranges: Vec<_> = self.sample_ranges(b).collect();
            for r in ranges {
                self.latent[r].fill(0.0);
            }
        }
    }

    /// Targets and masks of every window row for every sample.
    fn build_targets(&mut self, goal: &[Option<f64>]) {
        let (dims, bins, units) = (self.arch.dims, self.arch.bins, self.arch.units());
        let batch = self.cfg.samples;
        let mut block = vec![0.0; bins];
        for t in 0..self.cfg.window {
            let hist = (t < self.pos.past).then(|| &self.history[t]);
            for k in 0..dims {
                let v = hist.and_then(|h| h[k]).or(goal[k]);
                if let Some(v) = v {
                    self.coding.encode_value(v, &mut block);
                }
                for b in 0..batch {
                    let r = t * batch + b;
                    self.mask[r * dims + k] = match v {
                        Some(_) => self.cfg.dim_weights.as_ref().map_or(1.0, |w| w[k] as f32),
                        None => 0.0,
                    };
                    let tb = &mut self.targets[r * units + k * bins..r * units + (k + 1) * bins];
                    match v {
                        Some(_) => tb.iter_mut().zip(&block).for_each(|(o, &y)| *o = y as f32),
                        None => tb.fill(0.0),
                    }
                }
            }
        }
        self.ylogy = neg_entropy(bins, &self.targets);
        self.set_out_spans();
    }

    /// Each row's span of output units that the iterations need (Tape::out_span): its masked
    /// blocks, and the marker's block under TTM (its gamma reads it).
    fn set_out_spans(&mut self) {
        let marker = (self.cfg.ttm > 0.0).then(|| self.cfg.marker_dim.unwrap_or(0));
        self.tape.set_out_spans(&self.arch, &self.mask, marker);
    }

    /// Scores the last forward pass and decodes it.
    fn collect(&self, po: &PlanObjective<f32>, iterations: usize) -> StepResult {
        let mut res = self.empty_result(iterations);
        self.add_rows(po, &mut res);
        self.add_distal(po.ttm, &mut res);
        let k = po.ttm.map_or(0.0, |t| t.k);
        let nl = res.layers;
        for b in 0..res.samples {
            let kl: f64 = (0..nl)
                .map(|l| res.evidence_kl[b * nl + l] + res.expected_kl[b * nl + l])
                .sum();
            res.free_energy[b] = res.evidence_rec[b] + res.expected_rec[b] + kl + k * res.gamma[b];
        }
        res.best = res.lowest_fe_sample();
        res
    }

    /// A result of this call's sizes with every figure 0.
    fn empty_result(&self, iterations: usize) -> StepResult {
        let (w, batch, dims, nl) = (
            self.cfg.window,
            self.cfg.samples,
            self.arch.dims,
            self.arch.n_layers(),
        );
        StepResult {
            window_start: self.pos.start,
            past: self.pos.past,
            initial: self.tape.initial,
            samples: batch,
            window: w,
            dims,
            layers: nl,
            iterations,
            plan: vec![0.0; batch * w * dims],
            free_energy: vec![0.0; batch],
            evidence_rec: vec![0.0; batch],
            evidence_kl: vec![0.0; batch * nl],
            expected_rec: vec![0.0; batch],
            expected_kl: vec![0.0; batch * nl],
            z_info: vec![0.0; batch * nl * w],
            distal_p: Vec::new(),
            gamma: vec![0.0; batch],
            best: 0,
        }
    }

    /// Per row and sample: the decoded plan, the reconstruction and kappa-scaled KL into the
    /// evidence (past rows) or expected (future rows) free energy, and the Z information
    /// KL[q || N(0, 1)] per layer.
    fn add_rows(&self, po: &PlanObjective<f32>, res: &mut StepResult) {
        let (w, batch, dims, nl, past) = (res.window, res.samples, res.dims, res.layers, res.past);
        let tape = &self.tape;
        let mut rec = vec![0.0; w * batch];
        rec_rows(&self.arch, tape, &po.obj, &mut rec);
        let kappa = po.obj.kl_scale as f64;
        let log_sigma: Vec<&[f32]> = (0..nl)
            .map(|l| &self.latent[self.arch.latent_slots(w * batch, l).1])
            .collect();
        let mut decoded = crate::pvrnn::generate::decode_rows_with(&self.coding, &tape.x);
        if let Some(cal) = &self.calibration {
            decoded.iter_mut().for_each(|v| *v = cal.apply(*v));
        }
        for t in 0..w {
            for b in 0..batch {
                let r = t * batch + b;
                res.plan[(b * w + t) * dims..(b * w + t + 1) * dims]
                    .copy_from_slice(&decoded[r * dims..(r + 1) * dims]);
                let (rec_slot, kl_slot) = if t < past {
                    (&mut res.evidence_rec, &mut res.evidence_kl)
                } else {
                    (&mut res.expected_rec, &mut res.expected_kl)
                };
                rec_slot[b] += rec[r];
                for l in 0..nl {
                    let lt = &tape.layers[l];
                    let c = kappa * kl_coeff(&self.arch, l, r, batch, tape.initial);
                    kl_slot[b * nl + l] += c * lt.kl[r] as f64;
                    let z = self.arch.layers[l].z;
                    // from log sigma_q (A_sigma), finite where sigma_q underflows f32
                    let zi: f64 = (r * z..(r + 1) * z)
                        .map(|j| {
                            let (m, ls) = (lt.mu_q[j] as f64, log_sigma[l][j] as f64);
                            -ls + 0.5 * (m * m + (2.0 * ls).exp()) - 0.5
                        })
                        .sum();
                    res.z_info[(b * nl + l) * w + t] = zi;
                }
            }
        }
    }

    /// Each sample's distal probabilities (with a marker dim) and its TTM gamma.
    fn add_distal(&self, ttm: Option<Ttm>, res: &mut StepResult) {
        let (w, batch, tape) = (res.window, res.samples, &self.tape);
        let (mut sp, mut sm) = (vec![0.0; w], vec![0.0; w]);
        if let Some(md) = self.cfg.marker_dim {
            res.distal_p = vec![0.0; batch * w];
            for b in 0..batch {
                marker_values(&self.coding, &tape.x, w, batch, b, md, &mut sm);
                distal_probs(
                    &sm,
                    DISTAL_TEMPERATURE,
                    &mut res.distal_p[b * w..(b + 1) * w],
                );
            }
        }
        res.gamma = gammas(&self.coding, tape, ttm, &mut sp, &mut sm);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NetworkConfig;

    fn step(e: &mut WindowEngine, obs: &[Option<f64>], goal: &[Option<f64>]) -> Result<StepResult> {
        e.step_with(obs, goal, Budget::default())
    }

    fn engine(window: usize, samples: usize) -> WindowEngine {
        let net = Network::new(NetworkConfig::two_layers([6, 4], [2, 2], 0.01), 0).unwrap();
        let rc = RegressConfig {
            window,
            samples,
            iterations: 1,
            ..RegressConfig::experiment1()
        };
        WindowEngine::new(&net, rc, 0).unwrap()
    }

    /// mask[t][dim] of sample `b`.
    fn masks(e: &WindowEngine, b: usize) -> Vec<Vec<f32>> {
        let (dims, batch) = (e.arch.dims, e.cfg.samples);
        (0..e.cfg.window)
            .map(|t| e.mask[(t * batch + b) * dims..(t * batch + b + 1) * dims].to_vec())
            .collect()
    }

    /// With distinct observations: each call's observed rows are the targets of the history
    /// from the window's start (before and after slides), only those rows are kept, and a slide
    /// moves A up one row and makes the state after the dropped row the start state.
    #[test]
    fn a_sliding_window_targets_its_own_history_and_shifts_a() {
        let mut e = engine(6, 2);
        e.cfg.adam.lr = 0.0; // A stays as set: the slide alone moves it
        let (bins, units, dims) = (e.arch.bins, e.arch.units(), e.arch.dims);
        let x = |k: usize| -0.6 + 0.05 * k as f64;
        let goal = [None, None, Some(0.4), Some(1.0), None];
        for k in 0..7 {
            let (a_before, tape_before) = (e.latent.clone(), e.tape.clone());
            let r = step(&mut e, &[Some(x(k)), Some(0.3), None, None, None], &goal).unwrap();
            assert_eq!(
                (r.window_start, r.past),
                (k.saturating_sub(2), (k + 1).min(3))
            );
            let mut want = vec![0.0; bins];
            for t in 0..r.past {
                e.coding.encode_value(x(r.window_start + t), &mut want);
                for b in 0..2 {
                    let at = ((t * 2 + b) * units)..((t * 2 + b) * units + bins);
                    let got: Vec<f64> = e.targets[at].iter().map(|&v| v as f64).collect();
                    let want32: Vec<f64> = want.iter().map(|&v| v as f32 as f64).collect();
                    assert_eq!(got, want32, "call {k} row {t} sample {b}");
                    assert_eq!(e.mask[(t * 2 + b) * dims], 1.0);
                }
            }
            // the engine keeps the window's observed rows only, not the episode's
            assert_eq!(e.history.len(), r.past, "call {k}");
            if k >= 3 {
                // this call slid: A up one row per layer slot, the start state from slot 1
                for l in 0..e.arch.n_layers() {
                    let row = 2 * e.arch.layers[l].z;
                    let (rm, rs) = e.arch.latent_slots(6 * 2, l);
                    for rg in [rm, rs] {
                        let (a, b) = (rg.start, rg.start + row);
                        assert_eq!(e.latent[a..a + 5 * row], a_before[b..b + 5 * row]);
                    }
                    let n = 2 * e.arch.layers[l].d;
                    assert_eq!(e.tape.layers[l].d[..n], tape_before.layers[l].d[n..2 * n]);
                }
            }
            // distinct A for the next call to move
            for (i, v) in e.latent.iter_mut().enumerate() {
                *v = (i % 97) as f32 * 0.01 + k as f32;
            }
        }
    }

    #[test]
    fn planning_masks_observed_rows_and_goal_on_every_row() {
        let mut e = engine(8, 2);
        let obs = [Some(-0.6), Some(0.6), None, None, None];
        let goal = [None, None, Some(0.4), Some(1.0), None];
        for _ in 0..3 {
            step(&mut e, &obs, &goal).unwrap();
        }
        for b in 0..2 {
            let m = masks(&e, b);
            for (t, row) in m.iter().enumerate() {
                let want: [f32; 5] = if t < 3 {
                    [1., 1., 1., 1., 0.]
                } else {
                    [0., 0., 1., 1., 0.]
                };
                assert_eq!(row.as_slice(), want, "row {t}");
            }
        }
        // The goal's targets sit on future rows too; unobserved blocks are zero.
        let units = e.arch.units();
        let bins = e.arch.bins;
        let future = &e.targets[(7 * 2) * units..(7 * 2 + 1) * units];
        assert!((future[2 * bins..3 * bins].iter().sum::<f32>() - 1.0).abs() < 1e-5);
        assert!(future[..2 * bins].iter().all(|&v| v == 0.0));
    }

    #[test]
    fn dim_weights_scale_the_masks_and_bad_ones_are_rejected() {
        let mut e = engine(8, 1);
        e.cfg.dim_weights = Some(vec![3.0, 0.5, 1.0, 2.0, 7.0]);
        let obs = [Some(-0.6), Some(0.6), None, None, None];
        let goal = [None, None, Some(0.4), Some(1.0), None];
        for _ in 0..2 {
            step(&mut e, &obs, &goal).unwrap();
        }
        for (t, row) in masks(&e, 0).iter().enumerate() {
            let want: [f32; 5] = if t < 2 {
                [3., 0.5, 1., 2., 0.]
            } else {
                [0., 0., 1., 2., 0.]
            };
            assert_eq!(row.as_slice(), want, "row {t}");
        }
        for bad in [
            vec![1.0; 4],
            vec![1.0, -1.0, 1.0, 1.0, 1.0],
            vec![f64::NAN; 5],
        ] {
            let cfg = RegressConfig {
                dim_weights: Some(bad.clone()),
                ..RegressConfig::experiment1()
            };
            let err = cfg.validate(5).unwrap_err().to_string();
            assert!(err.contains("dim_weights"), "{bad:?}: {err}");
        }
    }

    #[test]
    fn restart_zeroes_the_given_samples_only() {
        let mut e = engine(6, 3);
        let obs = [Some(-0.6), Some(0.6), None, None, None];
        let goal = [None, None, Some(0.5), Some(1.0), None];
        step(&mut e, &obs, &goal).unwrap();
        let before: Vec<Vec<f32>> = (0..3).map(|b| e.latent_of(b)).collect();
        assert!(before.iter().all(|a| a.iter().any(|&v| v != 0.0)));
        e.restart(&[0, 2]);
        for (b, was) in before.iter().enumerate() {
            let after = e.latent_of(b);
            if b == 1 {
                assert_eq!(&after, was, "sample 1 is kept");
            } else {
                assert!(after.iter().all(|&v| v == 0.0), "sample {b} restarted");
            }
        }
        let bad = RegressConfig {
            samples: 2,
            restarts: 2,
            ..RegressConfig::experiment1()
        };
        assert!(bad
            .validate(5)
            .unwrap_err()
            .to_string()
            .contains("restarts"));
    }

    /// Steps `e` `calls` times toward the same goal.
    fn steps(e: &mut WindowEngine, calls: usize) -> Vec<StepResult> {
        let obs = [Some(-0.6), Some(0.6), None, None, None];
        let goal = [None, None, Some(0.4), Some(1.0), None];
        (0..calls).map(|_| step(e, &obs, &goal).unwrap()).collect()
    }

    #[test]
    fn a_narrowed_engine_carries_on_its_sample() {
        // Window 6, batch 3: narrowed while the past grows (after calls 1, 2) and once the window
        // slides (from call 4), to samples 1 and 2. Given sample b's noise, the narrowed engine's
        // forward pass redoes the batch's for b: every state slot and every output.
        for calls in [1, 2, 4, 6] {
            for b in [1, 2] {
                let mut e = engine(6, 3);
                steps(&mut e, calls);
                let mut one = e.narrowed(b, 9);
                assert_eq!((one.cfg.samples, one.pos), (1, e.pos));
                assert_eq!(one.observed(), calls);
                for (l, la) in e.arch.layers.iter().enumerate() {
                    let z = la.z;
                    for t in 0..6 {
                        let from = &e.tape.layers[l].eps[(t * 3 + b) * z..(t * 3 + b + 1) * z];
                        one.tape.layers[l].eps[t * z..(t + 1) * z].copy_from_slice(from);
                    }
                }
                for en in [&mut e, &mut one] {
                    en.tape.initial = en.pos.initial();
                    en.tape.partial = false;
                    forward_posterior(&en.arch, &en.wt, &en.latent, &mut en.tape);
                }
                let close =
                    |x: &[f32], y: &[f32]| x.iter().zip(y).all(|(p, q)| (p - q).abs() <= 1e-5);
                for (l, la) in e.arch.layers.iter().enumerate() {
                    let n = la.d;
                    for slot in 0..=6 {
                        let batch_d = &e.tape.layers[l].d[(slot * 3 + b) * n..][..n];
                        let one_d = &one.tape.layers[l].d[slot * n..][..n];
                        assert!(
                            close(batch_d, one_d),
                            "calls {calls}, b {b}, layer {l}, slot {slot}"
                        );
                    }
                }
                let u = e.arch.units();
                for t in 0..6 {
                    let (bx, ox) = (&e.tape.x[(t * 3 + b) * u..][..u], &one.tape.x[t * u..][..u]);
                    assert!(close(bx, ox), "calls {calls}, b {b}, output row {t}");
                }
            }
        }
        // And nothing else is needed: a one-sample engine narrowed on its own noise stream goes on
        // exactly as the engine itself, through slides (window 6: every call from the fourth).
        let mut a = engine(6, 1);
        steps(&mut a, 4);
        let mut b = a.narrowed(0, a.stream);
        b.rng = a.rng.clone();
        for (x, y) in steps(&mut a, 3).iter().zip(&steps(&mut b, 3)) {
            assert_eq!(
                (x.window_start, x.past, x.samples),
                (y.window_start, y.past, 1)
            );
            assert_eq!(x.plan, y.plan);
            assert_eq!(x.free_energy, y.free_energy);
        }
    }

    #[test]
    fn prior_init_starts_the_posterior_on_a_prior_path() {
        let mut e = engine(6, 2);
        e.cfg.prior_init = true;
        e.cfg.iterations = 1;
        // The init's prior pass, redone from the same rng state.
        let mut rng = e.rng.clone();
        let mut tape = Tape::new(&e.arch, 6, 2);
        tape.initial = true;
        tape.fill_noise(&mut rng, 1.0);
        forward_prior(&e.arch, &e.wt, &mut tape);
        e.pos.advance();
        e.init_from_prior();
        let rows = 12;
        for l in 0..e.arch.n_layers() {
            let (rm, rs) = e.arch.latent_slots(rows, l);
            let lt = &tape.layers[l];
            for (a, &m) in e.latent[rm.clone()].iter().zip(&lt.mu_p) {
                assert!((a.tanh() - m).abs() < 1e-5, "{} vs {m}", a.tanh());
            }
            assert_eq!(&e.latent[rs.clone()], &lt.s_p[..rows * e.arch.layers[l].z]);
            // Row 0 of an initial window (both samples): the N(0, 1) prior, A = 0 exactly;
            // the later rows follow the learned prior.
            let z = e.arch.layers[l].z;
            for r in [rm, rs] {
                let a = &e.latent[r];
                assert!(a[..2 * z].iter().all(|&v| v == 0.0), "layer {l} row 0");
            }
            let (rm, _) = e.arch.latent_slots(rows, l);
            assert!(e.latent[rm][2 * z..].iter().any(|&v| v != 0.0), "layer {l}");
        }
    }

    /// Calls of an engine on the padded weight copies (its default) give the same bits as on
    /// the plain weights: results, A (so dF/dA of every partial and full pass) and the tape of
    /// the last pass, through window slides, with TTM, at batch 1 and 3, for layer widths that
    /// are and are not multiples of 16.
    #[test]
    fn padded_weights_change_no_bits() {
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let bits32 = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let shapes: [(&[usize], &[usize]); 2] = [
            (&[60, 40, 20], &[6, 4, 2]),
            (&[33, 17, 16, 8], &[3, 2, 2, 1]),
        ];
        for (d, z) in shapes {
            let mut nc = NetworkConfig::experiment1();
            nc.layers.d = d.to_vec();
            nc.layers.z = z.to_vec();
            nc.layers.tau = (0..d.len()).map(|l| 2.0 * (l + 1) as f64).collect();
            nc.layers.w = vec![1e-3; d.len()];
            let net = Network::new(nc, 3).unwrap();
            for samples in [1, 3] {
                let rc = RegressConfig {
                    window: 8,
                    samples,
                    iterations: 3,
                    ttm: 0.1,
                    ..RegressConfig::experiment1()
                };
                let mut padded = WindowEngine::new(&net, rc.clone(), 0).unwrap();
                let mut plain = WindowEngine::new(&net, rc, 0).unwrap();
                assert!(padded.tape.padded.is_some());
                plain.tape.padded = None;
                let goal = [None, None, Some(0.45), Some(1.0), None];
                for k in 0..7 {
                    let obs = [Some(-0.6 + 0.02 * k as f64), Some(0.6), None, None, None];
                    let a = step(&mut padded, &obs, &goal).unwrap();
                    let b = step(&mut plain, &obs, &goal).unwrap();
                    let what = format!("d {d:?}, {samples} samples, call {k}");
                    for (x, y, name) in [
                        (&a.plan, &b.plan, "plan"),
                        (&a.free_energy, &b.free_energy, "F_plan"),
                        (&a.gamma, &b.gamma, "gamma"),
                        (&a.z_info, &b.z_info, "z_info"),
                        (&a.distal_p, &b.distal_p, "distal_p"),
                    ] {
                        assert_eq!(bits(x), bits(y), "{name}: {what}");
                    }
                    assert_eq!(bits32(&padded.latent), bits32(&plain.latent), "A: {what}");
                    let (ta, tb) = (&padded.tape, &plain.tape);
                    assert_eq!(bits32(&ta.logits), bits32(&tb.logits), "logits: {what}");
                    assert_eq!(bits32(&ta.x), bits32(&tb.x), "x: {what}");
                    for (la, lb) in ta.layers.iter().zip(&tb.layers) {
                        assert_eq!(bits32(&la.d), bits32(&lb.d), "d: {what}");
                        assert_eq!(bits32(&la.du), bits32(&lb.du), "du: {what}");
                    }
                }
                assert!(padded.pos.start > 0, "the window slid");
            }
        }
    }

    #[test]
    fn inference_masks_only_observed_exteroception() {
        let mut e = engine(6, 1);
        let obs = [Some(-0.6), Some(0.6), None, None, None];
        let none = [None; 5];
        for _ in 0..5 {
            step(&mut e, &obs, &none).unwrap();
        }
        // W = 6: past grows to 3, then slides: after 5 observations start = 2, past = 3.
        assert_eq!((e.pos.start, e.pos.past), (2, 3));
        for (t, row) in masks(&e, 0).iter().enumerate() {
            let want: [f32; 5] = if t < 3 { [1., 1., 0., 0., 0.] } else { [0.; 5] };
            assert_eq!(row.as_slice(), want, "row {t}");
        }
        assert!(!e.tape.initial);
    }

    #[test]
    fn bad_rows_are_rejected() {
        let mut e = engine(6, 1);
        assert!(matches!(
            step(&mut e, &[None; 4], &[None; 5]),
            Err(Error::Shape { .. })
        ));
        assert!(matches!(
            step(
                &mut e,
                &[Some(f64::NAN), None, None, None, None],
                &[None; 5]
            ),
            Err(Error::NonFinite { .. })
        ));
        assert!(matches!(
            step(&mut e, &[None; 5], &[Some(3.0), None, None, None, None]),
            Err(Error::OutOfRange { .. })
        ));
        assert_eq!(e.observed(), 0, "a rejected row is not appended");
    }

    #[test]
    fn budgets_bound_the_iterations() {
        let mut e = engine(6, 2);
        let obs = [Some(-0.6), Some(0.6), None, None, None];
        let goal = [None, None, Some(0.5), Some(1.0), None];
        e.cfg.iterations = 7;
        assert_eq!(step(&mut e, &obs, &goal).unwrap().iterations, 7);
        let three = Budget {
            iterations: Some(3),
            time: None,
        };
        assert_eq!(e.step_with(&obs, &goal, three).unwrap().iterations, 3);
        // A spent time budget still runs (and returns) one iteration.
        e.cfg.iterations = 1_000_000;
        let tiny = Budget {
            iterations: None,
            time: Some(1e-9),
        };
        assert_eq!(e.step_with(&obs, &goal, tiny).unwrap().iterations, 1);
        for bad in [
            Budget {
                iterations: Some(0),
                time: None,
            },
            Budget {
                iterations: None,
                time: Some(-1.0),
            },
            Budget {
                iterations: None,
                time: Some(f64::NAN),
            },
        ] {
            assert!(matches!(
                e.step_with(&obs, &goal, bad),
                Err(Error::InvalidArgument(_))
            ));
        }
    }
}
