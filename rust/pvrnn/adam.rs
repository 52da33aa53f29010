//! Adam with bias correction (Kingma & Ba), as the reference uses it: eps 1e-4 by default
//! (spec/model.md "Optimiser"), no weight decay, no clipping.

use super::real::Real;

/// Adam hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamConfig {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        AdamConfig {
            lr: 0.001,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-4,
        }
    }
}

/// Adam moments and step count over one flat parameter vector.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam<F> {
    pub m: Vec<F>,
    pub v: Vec<F>,
    pub t: u64,
}

impl<F: Real> Adam<F> {
    pub fn new(n: usize) -> Self {
        Adam {
            m: vec![F::zero(); n],
            v: vec![F::zero(); n],
            t: 0,
        }
    }

    /// Forgets the moments and the step count (the planner does this at every call).
    pub fn reset(&mut self) {
        self.m.fill(F::zero());
        self.v.fill(F::zero());
        self.t = 0;
    }

    /// One step: p -= lr * m_hat / (sqrt(v_hat) + eps).
    pub fn step(&mut self, cfg: &AdamConfig, params: &mut [F], grads: &[F]) {
        debug_assert_eq!(params.len(), grads.len());
        self.t += 1;
        let t = self.t as i32;
        let (b1, b2) = (F::c(cfg.beta1), F::c(cfg.beta2));
        let c1 = F::c(1.0 / (1.0 - cfg.beta1.powi(t)));
        let c2 = F::c(1.0 / (1.0 - cfg.beta2.powi(t)));
        let (lr, eps) = (F::c(cfg.lr), F::c(cfg.eps));
        super::elementwise::adam_update(
            b1,
            b2,
            c2,
            lr * c1,
            eps,
            grads,
            &mut self.m,
            &mut self.v,
            params,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_step_moves_by_about_lr() {
        let cfg = AdamConfig::default();
        let mut a = Adam::<f64>::new(1);
        let mut p = [1.0];
        a.step(&cfg, &mut p, &[0.5]);
        // m_hat = 0.5, v_hat = 0.25: step = lr * 0.5 / (0.5 + 1e-4)
        assert!((1.0 - p[0] - 0.001 * 0.5 / 0.5001).abs() < 1e-15);
    }
}
