//! Softmax quantisation of raw values (paper eq. 7; spec/model.md "Softmax quantisation").
//!
//! A raw value is normalised to n in [0, 1] over [raw_min, raw_max]; its target over `bins`
//! reference points r_i = linspace(-0.1, 1.1, bins) is y_i ∝ exp(-(r_i - n)^2 / sigma) (divided by
//! sigma itself, not 2 sigma^2), normalised to sum 1. Decoding takes the expectation sum_i x_i r_i.
//!
//! That expectation is biased towards the centre (1.0 decodes to 0.963): the spec keeps it, so
//! it is the default everywhere. [`Calibration`] is its inverse, for world-facing outputs (motor
//! targets, inferred goals) that should mean what the targets meant.

use crate::config::OutputConfig;
use crate::error::{Error, Result};

/// Encoder/decoder between raw values and softmax blocks.
#[derive(Debug, Clone)]
pub struct Coding {
    pub dims: usize,
    pub bins: usize,
    pub raw_min: f64,
    pub raw_max: f64,
    pub sigma: f64,
    refs: Vec<f64>,
}

impl Coding {
    pub fn new(cfg: &OutputConfig) -> Self {
        let b = cfg.bins;
        let refs = (0..b)
            .map(|i| -0.1 + 1.2 * i as f64 / (b - 1) as f64)
            .collect();
        Coding {
            dims: cfg.dims,
            bins: b,
            raw_min: cfg.raw_min,
            raw_max: cfg.raw_max,
            sigma: cfg.sigma,
            refs,
        }
    }

    /// Softmax units per row (dims x bins).
    pub fn units(&self) -> usize {
        self.dims * self.bins
    }

    /// The target distribution of one raw value into `out` (bins).
    pub fn encode_value(&self, raw: f64, out: &mut [f64]) {
        let n = (raw - self.raw_min) / (self.raw_max - self.raw_min);
        let mut sum = 0.0;
        for (o, r) in out.iter_mut().zip(&self.refs) {
            *o = (-(r - n) * (r - n) / self.sigma).exp();
            sum += *o;
        }
        for o in out.iter_mut() {
            *o /= sum;
        }
    }

    /// Decodes one block of `bins` probabilities to a raw value.
    pub fn decode_block(&self, x: &[f64]) -> f64 {
        let n: f64 = x.iter().zip(&self.refs).map(|(a, r)| a * r).sum();
        n * (self.raw_max - self.raw_min) + self.raw_min
    }

    /// Derivative of the decoded raw value with respect to bin i's probability.
    pub fn decode_weight(&self, i: usize) -> f64 {
        self.refs[i] * (self.raw_max - self.raw_min)
    }

    /// Fails when any raw value is non-finite or outside [raw_min, raw_max]; names `what`.
    pub fn check_raw(&self, what: &str, raw: &[f64]) -> Result<()> {
        self.check_each(raw, |_| what.to_string())
    }

    /// [`Coding::check_raw`] for a table of rows of `cols` values (a sequence of observations),
    /// naming the bad entry as `what[row, col]`.
    pub fn check_table(&self, what: &str, raw: &[f64], cols: usize) -> Result<()> {
        let cols = cols.max(1);
        self.check_each(raw, |i| format!("{what}[{}, {}]", i / cols, i % cols))
    }

    /// The first non-finite value, else the first outside [raw_min, raw_max], as an error whose
    /// name is `name(flat index)`.
    pub fn check_each(&self, raw: &[f64], name: impl Fn(usize) -> String) -> Result<()> {
        if let Some(index) = raw.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                name: name(index),
                index,
            });
        }
        if let Some(index) = raw
            .iter()
            .position(|&v| v < self.raw_min || v > self.raw_max)
        {
            return Err(Error::OutOfRange {
                name: format!("{} (softmax range)", name(index)),
                value: raw[index],
                index,
                min: self.raw_min,
                max: self.raw_max,
            });
        }
        Ok(())
    }

    /// Encodes rows of `dims` raw values into rows of `dims * bins` targets.
    pub fn encode_rows(&self, raw: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; raw.len() * self.bins];
        for (v, block) in raw.iter().zip(out.chunks_exact_mut(self.bins)) {
            self.encode_value(*v, block);
        }
        out
    }

    /// The inverse of this coding's decoding bias (see [`Calibration`]); an error when the
    /// coding's decoding is not strictly increasing (a tiny sigma).
    pub fn calibration(&self) -> Result<Calibration> {
        Calibration::new(self)
    }

    /// Decodes rows of `dims * bins` probabilities into rows of `dims` raw values.
    pub fn decode_rows(&self, x: &[f64]) -> Vec<f64> {
        x.chunks_exact(self.bins)
            .map(|b| self.decode_block(b))
            .collect()
    }
}

/// The inverse of g(v) = decode(encode(v)) over [raw_min, raw_max]: `apply(decode(encode(v)))
/// = v`, so an output block equal to a value's target distribution means that value. g is
/// tabulated at 4,097 points (it must increase strictly: a coding with so small a sigma that it
/// is flat somewhere has no calibration) and inverted by linear interpolation; decoded values
/// beyond g's range (g(+-1.25) = +-1.146 for the default coding) clamp to the range ends. It
/// maps 0 to 0; elsewhere it moves values outwards (0.963 -> 1.0).
#[derive(Debug, Clone)]
pub struct Calibration {
    raw: Vec<f64>,
    decoded: Vec<f64>,
}

impl Calibration {
    const POINTS: usize = 4097;

    fn new(c: &Coding) -> Result<Self> {
        let mut block = vec![0.0; c.bins];
        let (raw, decoded): (Vec<f64>, Vec<f64>) = (0..Self::POINTS)
            .map(|i| {
                let v = c.raw_min + (c.raw_max - c.raw_min) * i as f64 / (Self::POINTS - 1) as f64;
                c.encode_value(v, &mut block);
                (v, c.decode_block(&block))
            })
            .unzip();
        if let Some(i) = decoded.windows(2).position(|w| w[1] <= w[0]) {
            return Err(Error::InvalidArgument(format!(
                "calibrated decoding needs decode(encode(v)) to increase with v; with softmax \
                 sigma = {} it is flat near v = {:.4} (use a larger sigma or the plain decoding)",
                c.sigma, raw[i]
            )));
        }
        Ok(Calibration { raw, decoded })
    }

    /// The raw value whose target distribution decodes to `v`.
    pub fn apply(&self, v: f64) -> f64 {
        let (d, r) = (&self.decoded, &self.raw);
        if v.is_nan() {
            return v;
        }
        if v <= d[0] {
            return r[0];
        }
        if v >= d[d.len() - 1] {
            return r[r.len() - 1];
        }
        let i = d.partition_point(|&x| x <= v).clamp(1, d.len() - 1);
        let f = (v - d[i - 1]) / (d[i] - d[i - 1]);
        r[i - 1] + f * (r[i] - r[i - 1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NetworkConfig;

    #[test]
    fn decode_bias_matches_spec() {
        let c = Coding::new(&NetworkConfig::experiment1().output);
        let mut y = vec![0.0; 10];
        c.encode_value(1.0, &mut y);
        assert!(
            (c.decode_block(&y) - 0.963).abs() < 1e-3,
            "{}",
            c.decode_block(&y)
        );
        c.encode_value(-1.0, &mut y);
        assert!((c.decode_block(&y) + 0.963).abs() < 1e-3);
        c.encode_value(0.0, &mut y);
        assert!(c.decode_block(&y).abs() < 1e-12);
        assert!((y.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn out_of_range_is_named() {
        let c = Coding::new(&NetworkConfig::experiment1().output);
        let e = c
            .check_table("seq", &[0.0, 0.1, 0.2, 1.3], 2)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("seq[1, 1] (softmax range) value 1.3 at flat index 3"),
            "{e}"
        );
        let e = c
            .check_table("seq", &[0.0, 0.1, f64::NAN, 0.3], 2)
            .unwrap_err()
            .to_string();
        assert!(e.contains("seq[1, 0] contains a non-finite value"), "{e}");
        assert!(c.check_table("seq", &[0.0, 1.25, -1.25], 3).is_ok());
        let e = c.check_raw("data", &[0.0, 1.3]).unwrap_err().to_string();
        assert!(e.contains("data") && e.contains("1.3"), "{e}");
        assert!(c.check_raw("data", &[0.0, f64::NAN]).is_err());
    }

    #[test]
    fn calibration_inverts_the_decoding_bias() {
        let c = Coding::new(&crate::config::NetworkConfig::experiment1().output);
        let cal = c.calibration().unwrap();
        let mut y = vec![0.0; c.bins];
        let mut worst = 0.0f64;
        for i in 0..=1000 {
            let v = -1.25 + 2.5 * i as f64 / 1000.0;
            c.encode_value(v, &mut y);
            worst = worst.max((cal.apply(c.decode_block(&y)) - v).abs());
        }
        assert!(worst < 1e-5, "round trip error {worst}");
        c.encode_value(1.0, &mut y);
        assert!((c.decode_block(&y) - 0.963).abs() < 1e-3);
        assert!((cal.apply(c.decode_block(&y)) - 1.0).abs() < 1e-5);
        assert!(cal.apply(0.0).abs() < 1e-12);
        assert_eq!(cal.apply(5.0), 1.25);
        assert_eq!(cal.apply(-5.0), -1.25);
        assert!(cal.apply(f64::NAN).is_nan());
        // A sigma so small that the decoding is flat between bins: an error, not a panic.
        let mut cfg = crate::config::NetworkConfig::experiment1().output;
        cfg.sigma = 1e-4;
        let err = Coding::new(&cfg).calibration().unwrap_err().to_string();
        assert!(err.contains("sigma"), "{err}");
    }
}
