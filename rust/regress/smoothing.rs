//! Plan smoothing as in the reference's scripts (spec/planning.md "Plan sampling and
//! execution"): the next rows executed are a blend of the last 3 plans, (1 - u) * mean + u *
//! newest, with u = 0, .2, .4, .6, .8 for the next 5 rows. It damps the step-to-step jitter of
//! single-sample plans; off by default.

use std::collections::VecDeque;

/// Plans blended.
pub const SMOOTH_PLANS: usize = 3;
/// Weight of the newest plan for each of the next rows.
pub const SMOOTH_WEIGHTS: [f64; 5] = [0.0, 0.2, 0.4, 0.6, 0.8];

/// One remembered plan: decoded rows of a window starting at global row `start`.
#[derive(Debug, Clone)]
struct Remembered {
    start: usize,
    rows: usize,
    plan: Vec<f64>,
}

impl Remembered {
    fn row(&self, g: usize, dims: usize) -> Option<&[f64]> {
        let t = g.checked_sub(self.start)?;
        (t < self.rows).then(|| &self.plan[t * dims..(t + 1) * dims])
    }
}

/// The last [`SMOOTH_PLANS`] plans of an episode.
#[derive(Debug, Clone, Default)]
pub struct PlanSmoother {
    plans: VecDeque<Remembered>,
}

impl PlanSmoother {
    pub fn reset(&mut self) {
        self.plans.clear();
    }

    /// Remembers the newest plan (`rows` x `dims` decoded rows from global row `start`) and
    /// returns the blended rows from global row `next` on: up to 5 rows x `dims`, fewer when
    /// the newest plan ends sooner.
    pub fn push(
        &mut self,
        start: usize,
        rows: usize,
        dims: usize,
        plan: Vec<f64>,
        next: usize,
    ) -> Vec<f64> {
        if self.plans.len() == SMOOTH_PLANS {
            self.plans.pop_front();
        }
        self.plans.push_back(Remembered { start, rows, plan });
        let newest = self.plans.back().expect("just pushed");
        let mut out = Vec::with_capacity(SMOOTH_WEIGHTS.len() * dims);
        for (h, &u) in SMOOTH_WEIGHTS.iter().enumerate() {
            let g = next + h;
            let Some(new) = newest.row(g, dims) else {
                break;
            };
            let covering: Vec<&[f64]> = self.plans.iter().filter_map(|p| p.row(g, dims)).collect();
            let n = covering.len() as f64;
            for d in 0..dims {
                let mean = covering.iter().map(|r| r[d]).sum::<f64>() / n;
                out.push((1.0 - u) * mean + u * new[d]);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Plans of one dim whose row at global index g holds `level + g`.
    fn plan(start: usize, rows: usize, level: f64) -> Vec<f64> {
        (0..rows).map(|t| level + (start + t) as f64).collect()
    }

    #[test]
    fn blends_the_last_three_plans_with_the_spec_weights() {
        let mut s = PlanSmoother::default();
        // The first plan alone: the blend is the plan itself.
        let out = s.push(0, 10, 1, plan(0, 10, 0.0), 1);
        assert_eq!(out, plan(0, 10, 0.0)[1..6].to_vec());
        s.push(0, 10, 1, plan(0, 10, 3.0), 2);
        let out = s.push(1, 10, 1, plan(1, 10, 6.0), 3);
        // Rows 3..8 are covered by all three plans: mean level 3, newest level 6.
        for (h, &u) in SMOOTH_WEIGHTS.iter().enumerate() {
            let g = (3 + h) as f64;
            let want = (1.0 - u) * (3.0 + g) + u * (6.0 + g);
            assert!(
                (out[h] - want).abs() < 1e-12,
                "row {h}: {} vs {want}",
                out[h]
            );
        }
        // A fourth plan pushes the first out: mean of levels 3, 6, 9 = 6.
        let out = s.push(2, 10, 1, plan(2, 10, 9.0), 4);
        assert!((out[0] - (6.0 + 4.0)).abs() < 1e-12);
    }

    #[test]
    fn stops_where_the_newest_plan_ends_and_skips_plans_that_do_not_reach() {
        let mut s = PlanSmoother::default();
        s.push(0, 4, 2, vec![0.0; 8], 1);
        // The newest window covers global rows 3..9; the old one only up to row 3.
        let out = s.push(3, 6, 2, vec![1.0; 12], 3);
        assert_eq!(out.len(), 5 * 2);
        // Row 3: mean over both plans (0 and 1) with u = 0.
        assert!((out[0] - 0.5).abs() < 1e-12);
        // Row 4 on: only the newest covers it.
        assert!(out[2..].iter().all(|&v| (v - 1.0).abs() < 1e-12));
        let out = s.push(3, 6, 2, vec![1.0; 12], 7);
        assert_eq!(out.len(), 2 * 2, "rows 7 and 8 only");
    }
}
