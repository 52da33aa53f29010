//! Training data: raw sequences (sequences, steps, dims), validated and softmax-encoded into the
//! engine's time-major row layout (row = t * sequences + s). Sequences may be shorter than
//! `steps` ([`Dataset::with_lengths`]): the rows after a sequence's end are padding that the
//! free energy leaves out.

use super::softmax::Coding;
use crate::error::{Error, Result};

/// A validated set of raw sequences, padded to a common length.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub n_seq: usize,
    pub steps: usize,
    pub dims: usize,
    /// Raw values, sequence-major (s, t, dim); the rows after a sequence's end repeat its last row.
    pub raw: Vec<f64>,
    /// Each sequence's length (1..=steps; all `steps` unless given).
    pub lengths: Vec<usize>,
}

impl Dataset {
    /// Checks the shape against the coding, finiteness and the softmax range.
    pub fn new(raw: Vec<f64>, shape: [usize; 3], coding: &Coding) -> Result<Self> {
        Self::with_lengths(raw, shape, None, coding)
    }

    /// As [`Dataset::new`], for sequences of the given lengths: row t of sequence s counts only
    /// when t < lengths[s]. The rows after an end may hold anything (NaN too); they are replaced
    /// by the sequence's last row and left out of the free energy (no reconstruction, no KL).
    pub fn with_lengths(
        mut raw: Vec<f64>,
        shape: [usize; 3],
        lengths: Option<Vec<usize>>,
        coding: &Coding,
    ) -> Result<Self> {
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
        let given = lengths.is_some();
        let lengths = match lengths {
            Some(l) => check_lengths(l, n_seq, steps)?,
            None => vec![steps; n_seq],
        };
        for (s, &len) in lengths.iter().enumerate() {
            let seq = &mut raw[s * steps * dims..(s + 1) * steps * dims];
            let (kept, pad) = seq.split_at_mut(len * dims);
            let last = &kept[(len - 1) * dims..];
            pad.chunks_exact_mut(dims)
                .for_each(|row| row.copy_from_slice(last));
        }
        coding.check_each(&raw, |i| {
            let (s, t, k) = (i / (steps * dims), (i / dims) % steps, i % dims);
            let hint = match given || raw[i].is_finite() {
                true => "",
                false => " (padding after a shorter sequence's end? give the lengths)",
            };
            format!("data[{s}, {t}, {k}]{hint}")
        })?;
        Ok(Dataset {
            n_seq,
            steps,
            dims,
            raw,
            lengths,
        })
    }

    /// Whether some sequence is shorter than `steps`.
    pub fn is_ragged(&self) -> bool {
        self.lengths.iter().any(|&l| l < self.steps)
    }

    /// Whether time-major row `row` (t * n_seq + s) is inside its sequence.
    pub fn row_counts(&self, row: usize) -> bool {
        row / self.n_seq < self.lengths[row % self.n_seq]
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

/// Checks one length per sequence, each in 1..=steps.
fn check_lengths(lengths: Vec<usize>, n_seq: usize, steps: usize) -> Result<Vec<usize>> {
    if lengths.len() != n_seq {
        return Err(Error::shape("lengths", n_seq, lengths.len()));
    }
    if let Some((s, &l)) = lengths
        .iter()
        .enumerate()
        .find(|(_, &l)| l == 0 || l > steps)
    {
        return Err(Error::InvalidArgument(format!(
            "lengths[{s}] = {l}: each sequence's length must be from 1 to {steps} (the data's steps)"
        )));
    }
    Ok(lengths)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NetworkConfig;

    fn coding() -> Coding {
        Coding::new(&NetworkConfig::experiment1().output)
    }

    #[test]
    fn rows_past_an_end_repeat_the_last_row_and_may_be_nan() {
        let (n_seq, steps, dims) = (2, 4, 5);
        let mut raw: Vec<f64> = (0..n_seq * steps * dims).map(|i| 0.01 * i as f64).collect();
        raw[(steps + 3) * dims..(steps + 4) * dims].fill(f64::NAN);
        raw[(steps + 2) * dims] = 7.0; // out of range, but past the end
        let d = Dataset::with_lengths(
            raw.clone(),
            [n_seq, steps, dims],
            Some(vec![4, 2]),
            &coding(),
        )
        .unwrap();
        assert!(d.is_ragged());
        let s1 = &d.raw[steps * dims..];
        for t in 2..4 {
            assert_eq!(&s1[t * dims..(t + 1) * dims], &s1[dims..2 * dims]);
        }
        assert_eq!(&d.raw[..steps * dims], &raw[..steps * dims]);
        // time-major rows: t * n_seq + s
        let counts: Vec<bool> = (0..n_seq * steps).map(|r| d.row_counts(r)).collect();
        assert_eq!(counts, [true, true, true, true, true, false, true, false]);
        // inside a sequence, NaN is still refused, named by its place; without lengths, with a hint
        let e = Dataset::with_lengths(
            raw.clone(),
            [n_seq, steps, dims],
            Some(vec![4, 4]),
            &coding(),
        );
        let e = e.unwrap_err().to_string();
        assert!(e.contains("data[1, 3, 0] contains"), "{e}");
        let e = Dataset::new(raw.clone(), [n_seq, steps, dims], &coding()).unwrap_err();
        assert!(e.to_string().contains("give the lengths"), "{e}");
        let e = Dataset::with_lengths(raw, [n_seq, steps, dims], Some(vec![4, 3]), &coding());
        let e = e.unwrap_err().to_string();
        assert!(e.contains("data[1, 2, 0] (softmax range) value 7"), "{e}");
    }

    #[test]
    fn bad_lengths_are_named() {
        let raw = vec![0.0; 2 * 3 * 5];
        for (lengths, says) in [
            (vec![3], "lengths"),
            (vec![3, 0], "lengths[1] = 0"),
            (vec![4, 3], "lengths[0] = 4"),
        ] {
            let e = Dataset::with_lengths(raw.clone(), [2, 3, 5], Some(lengths), &coding())
                .unwrap_err()
                .to_string();
            assert!(e.contains(says), "{e}");
        }
        let d = Dataset::with_lengths(raw, [2, 3, 5], Some(vec![3, 3]), &coding()).unwrap();
        assert!(!d.is_ragged());
    }
}
