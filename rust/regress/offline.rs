//! Offline regression of a recorded sequence (spec/planning.md "Plan sampling and execution":
//! "a whole-sequence regression (all rows observed) for posterior inference of a recorded
//! sequence is the same engine with a window covering the sequence"). The window is the
//! sequence, every row observed in the dims it gives, no goal (the evidence free energy of
//! eq. 13 over the whole sequence), optimised once for the config's iterations.

use super::engine::RegressConfig;
use super::modes::{finish, DistalTracker, ModeStep};
use super::regressor::{Poll, Regressor};
use crate::error::{Error, Result};
use crate::pvrnn::Network;

/// Infers the posterior A of `rows` (per row and raw dim: Some(value) observed, None not) in
/// one window of `rows.len()` rows; `cfg.window` and `cfg.past` are set to that length. The
/// result's window is the sequence (`past` = its length, no future rows); `poll` as
/// [`Regressor::set_poll`].
pub fn regress_sequence(
    net: &Network,
    cfg: RegressConfig,
    rows: &[Vec<Option<f64>>],
    poll: Option<Poll>,
) -> Result<ModeStep> {
    let steps = rows.len();
    if steps < 2 {
        return Err(Error::InvalidArgument(format!(
            "a sequence of {steps} rows: an offline regression needs at least 2"
        )));
    }
    if cfg.ttm > 0.0 {
        return Err(Error::InvalidArgument(
            "an offline regression has no future rows to shorten (ttm must be 0)".into(),
        ));
    }
    let cfg = RegressConfig {
        window: steps,
        past: Some(steps),
        ..cfg
    };
    let mut engine = Regressor::new(net, cfg)?;
    engine.set_poll(poll);
    for row in &rows[..steps - 1] {
        engine.preload(row)?;
    }
    let result = engine.step(&rows[steps - 1], &vec![None; net.arch.dims])?;
    let threshold = engine.cfg().distal_threshold;
    Ok(finish(
        &engine,
        &mut DistalTracker::default(),
        threshold,
        result,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NetworkConfig;

    /// Two 12-step toy sequences of 5 dims in the coding's range.
    fn toy() -> Vec<Vec<[f64; 5]>> {
        (0..2)
            .map(|s| {
                (0..12)
                    .map(|t| {
                        let x = 0.3 * t as f64 + s as f64;
                        [x.sin() * 0.8, x.cos() * 0.8, 0.2 + 0.4 * s as f64, 1.0, 0.0]
                    })
                    .collect()
            })
            .collect()
    }

    fn observed(seq: &[[f64; 5]], dims: &[usize]) -> Vec<Vec<Option<f64>>> {
        seq.iter()
            .map(|r| (0..5).map(|d| dims.contains(&d).then_some(r[d])).collect())
            .collect()
    }

    fn cfg(iterations: usize) -> RegressConfig {
        RegressConfig {
            iterations,
            marker_dim: Some(4),
            ..RegressConfig::experiment1()
        }
    }

    #[test]
    fn every_row_counts_its_observed_dims() {
        let net = Network::new(NetworkConfig::two_layers([8, 4], [2, 1], 0.01), 0).unwrap();
        let seq = &toy()[1];
        // One iteration from A = 0 with one seed: the same forward pass whatever is observed,
        // so the reconstruction terms of disjoint dim sets add up.
        let rec = |dims: &[usize]| {
            let r = regress_sequence(&net, cfg(1), &observed(seq, dims), None).unwrap();
            assert_eq!(
                (r.result.window, r.result.past, r.result.window_start),
                (12, 12, 0)
            );
            assert_eq!(r.current, 12);
            // no future rows: nothing expected
            assert_eq!(r.result.expected_rec, [0.0]);
            assert!(r.result.expected_kl.iter().all(|&k| k == 0.0));
            r.result.evidence_rec[0]
        };
        let (a, b, all) = (rec(&[0, 1]), rec(&[2, 3]), rec(&[0, 1, 2, 3]));
        assert!(a > 0.0 && b > 0.0);
        assert!((a + b - all).abs() <= 1e-6 * all, "{a} + {b} != {all}");
        // the last row counts too
        let mut rows = observed(seq, &[0, 1]);
        rows[11] = vec![None; 5];
        let r = regress_sequence(&net, cfg(1), &rows, None).unwrap().result;
        assert!(r.evidence_rec[0] < a);
    }

    #[test]
    fn bad_sequences_are_rejected() {
        let net = Network::new(NetworkConfig::two_layers([6, 4], [2, 2], 0.01), 0).unwrap();
        let rows = observed(&toy()[0], &[0, 1]);
        let msg = |r: Result<ModeStep>| r.err().unwrap().to_string();
        assert!(msg(regress_sequence(&net, cfg(2), &rows[..1], None)).contains("at least 2"));
        let ttm = RegressConfig { ttm: 0.1, ..cfg(2) };
        assert!(msg(regress_sequence(&net, ttm, &rows, None)).contains("ttm"));
        let mut short = rows.clone();
        short[3].pop();
        assert!(msg(regress_sequence(&net, cfg(2), &short, None)).contains("observation"));
        let mut nan = rows.clone();
        nan[11][0] = Some(f64::NAN);
        assert!(msg(regress_sequence(&net, cfg(2), &nan, None)).contains("observation"));
    }
}
