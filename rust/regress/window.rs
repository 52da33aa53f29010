//! The regression window's bookkeeping (spec/planning.md "The window"): a fixed length W, the past
//! part growing by one row per sensorimotor step up to W/2 rows (or up to W: the offline
//! whole-sequence regression, every row observed), then the whole window sliding one step per
//! call. Sliding keeps the state after the dropped row as the start state and shifts
//! A by one row, the new last row starting as a copy of the previous last row.

use crate::pvrnn::{Arch, Real, Tape};

/// Where a window stands in the episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WindowPos {
    /// Length W.
    pub length: usize,
    /// Global index (0-based) of the window's first row.
    pub start: usize,
    /// Observed rows at the front of the window.
    pub past: usize,
    /// The most past rows the window holds before it slides.
    max_past: usize,
}

impl WindowPos {
    /// The spec's online window: the past part grows to W/2 rows.
    pub fn new(length: usize) -> Self {
        Self::with_past(length, length / 2)
    }

    /// A window whose past part grows to `max_past` rows (1..=W; W: every row observed).
    pub fn with_past(length: usize, max_past: usize) -> Self {
        assert!(
            (1..=length).contains(&max_past),
            "past {max_past} of {length}"
        );
        WindowPos {
            length,
            start: 0,
            past: 0,
            max_past,
        }
    }

    /// The most past rows the window holds (W/2 online).
    pub fn max_past(&self) -> usize {
        self.max_past
    }

    /// Whether the next observed row makes the window slide.
    pub fn full(&self) -> bool {
        self.past == self.max_past
    }

    /// Whether the window still starts at t = 1 (row 0's prior is N(0, 1), KL weight w1).
    pub fn initial(&self) -> bool {
        self.start == 0
    }

    /// Advances by one observed row; returns true when the window slid.
    pub fn advance(&mut self) -> bool {
        if !self.full() {
            self.past += 1;
            false
        } else {
            self.start += 1;
            true
        }
    }

    /// Observations taken so far (the global index of the next row).
    pub fn observed(&self) -> usize {
        self.start + self.past
    }
}

/// Slides the network side of a window by one row: the state after row 0 of the last forward
/// pass becomes the start state (tape slot 0), and A moves up one row (the last row kept).
pub fn slide<F: Real>(arch: &Arch, tape: &mut Tape<F>, latent: &mut [F]) {
    let (steps, batch) = (tape.steps, tape.batch);
    for (l, (lt, la)) in tape.layers.iter_mut().zip(&arch.layers).enumerate() {
        let n = batch * la.d;
        lt.d.copy_within(n..2 * n, 0);
        lt.h.copy_within(n..2 * n, 0);
        let (rm, rs) = arch.latent_slots(steps * batch, l);
        let row = batch * la.z;
        for r in [rm, rs] {
            latent[r.clone()].copy_within(row.., 0);
            // The last row keeps its old value: a copy of the previous last row.
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NetworkConfig;

    #[test]
    fn past_grows_to_half_then_slides() {
        let mut w = WindowPos::new(6);
        let slid: Vec<bool> = (0..5).map(|_| w.advance()).collect();
        assert_eq!(slid, [false, false, false, true, true]);
        assert_eq!((w.start, w.past, w.observed()), (2, 3, 5));
        assert!(!w.initial());
        let mut w = WindowPos::new(70);
        for _ in 0..35 {
            assert!(!w.advance());
        }
        assert!(w.initial() && w.past == 35);
        assert!(w.advance() && w.start == 1 && w.past == 35);
    }

    #[test]
    fn a_whole_sequence_window_fills_before_it_slides() {
        let mut w = WindowPos::with_past(5, 5);
        let slid: Vec<bool> = (0..5).map(|_| w.advance()).collect();
        assert_eq!(slid, [false; 5]);
        assert!(w.full() && w.initial() && w.past == 5 && w.observed() == 5);
        assert!(w.advance() && (w.start, w.past) == (1, 5));
        assert!(!WindowPos::new(6).full());
    }

    #[test]
    fn slide_moves_state_and_latent() {
        let arch = Arch::new(&NetworkConfig::two_layers([3, 2], [2, 1], 0.1));
        let (steps, batch) = (4, 2);
        let mut tape = Tape::<f64>::new(&arch, steps, batch);
        for (l, lt) in tape.layers.iter_mut().enumerate() {
            for (i, v) in lt.d.iter_mut().enumerate() {
                *v = (1000 * l + i) as f64;
            }
            for (i, v) in lt.h.iter_mut().enumerate() {
                *v = -((1000 * l + i) as f64);
            }
        }
        let before_tape = tape.clone();
        let mut latent: Vec<f64> = (0..arch.latent_len(steps * batch))
            .map(|i| i as f64)
            .collect();
        let before = latent.clone();
        slide(&arch, &mut tape, &mut latent);
        for (l, la) in arch.layers.iter().enumerate() {
            // start state (slot 0) <- the state after row 0 (slot 1), every sample, d and h
            let n = batch * la.d;
            let (new, old) = (&tape.layers[l], &before_tape.layers[l]);
            assert_eq!(new.d[..n], old.d[n..2 * n], "layer {l} d");
            assert_eq!(new.h[..n], old.h[n..2 * n], "layer {l} h");
            // A: row t <- row t + 1 for mu and sigma, every sample and unit; the last row kept
            let row = batch * la.z;
            let (rm, rs) = arch.latent_slots(steps * batch, l);
            for r in [rm, rs] {
                for t in 0..steps - 1 {
                    let (to, from) = (r.start + t * row, r.start + (t + 1) * row);
                    assert_eq!(
                        latent[to..to + row],
                        before[from..from + row],
                        "layer {l} row {t}"
                    );
                }
                let last = r.start + (steps - 1) * row;
                assert_eq!(latent[last..last + row], before[last..last + row]);
            }
        }
    }
}
