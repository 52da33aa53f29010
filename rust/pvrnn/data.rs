//! Training data: raw sequences (sequences, steps, dims), validated and softmax-encoded into the
//! engine's time-major row layout (row = t * sequences + s).

use super::softmax::Coding;
use crate::error::{Error, Result};

/// A validated set of equal-length raw sequences.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub n_seq: usize,
    pub steps: usize,
    pub dims: usize,
    /// Raw values, sequence-major (s, t, dim).
    pub raw: Vec<f64>,
}

impl Dataset {
    /// Checks the shape against the coding, finiteness and the softmax range.
    pub fn new(raw: Vec<f64>, shape: [usize; 3], coding: &Coding) -> Result<Self> {
        let [n_seq, steps, dims] = shape;
        if dims != coding.dims {
            return Err(Error::shape(
                "data",
                format!("(sequences, steps, {})", coding.dims),
                shape,
            ));
        }
        if n_seq == 0 || steps == 0 {
            return Err(Error::shape(
                "data",
                "at least one sequence of at least one step",
                shape,
            ));
        }
        if raw.len() != n_seq * steps * dims {
            return Err(Error::shape("data", n_seq * steps * dims, raw.len()));
        }
        coding.check_raw("data", &raw)?;
        Ok(Dataset {
            n_seq,
            steps,
            dims,
            raw,
        })
    }

    /// Softmax targets in time-major rows (steps x sequences x units).
    pub fn targets_time_major(&self, coding: &Coding) -> Vec<f32> {
        let units = coding.units();
        let mut out = vec![0.0f32; self.steps * self.n_seq * units];
        let mut block = vec![0.0; coding.bins];
        for s in 0..self.n_seq {
            for t in 0..self.steps {
                for k in 0..self.dims {
                    coding.encode_value(self.raw[(s * self.steps + t) * self.dims + k], &mut block);
                    let base = (t * self.n_seq + s) * units + k * coding.bins;
                    for (o, v) in out[base..base + coding.bins].iter_mut().zip(&block) {
                        *o = *v as f32;
                    }
                }
            }
        }
        out
    }
}

/// Reorders a time-major array (steps, batch, n) into batch-major (batch, steps, n).
pub fn to_batch_major<T: Copy>(src: &[T], steps: usize, batch: usize, n: usize) -> Vec<T> {
    let mut out = Vec::with_capacity(src.len());
    for b in 0..batch {
        for t in 0..steps {
            let i = (t * batch + b) * n;
            out.extend_from_slice(&src[i..i + n]);
        }
    }
    out
}

/// Reorders a batch-major array (batch, steps, n) into time-major (steps, batch, n).
pub fn to_time_major<T: Copy + Default>(src: &[T], steps: usize, batch: usize, n: usize) -> Vec<T> {
    let mut out = vec![T::default(); src.len()];
    for b in 0..batch {
        for t in 0..steps {
            let i = (b * steps + t) * n;
            let o = (t * batch + b) * n;
            out[o..o + n].copy_from_slice(&src[i..i + n]);
        }
    }
    out
}
