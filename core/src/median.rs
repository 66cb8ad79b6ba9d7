//! Temporal median of each pixel over the last `t` frames (SPEC §3.2, thesis §3.2.1).
//!
//! A ring of `T` frame slots of `PIX` bytes each; the caller ingests the new frame
//! straight into [`TemporalMedian::next_slot`], commits it, and asks for the median of
//! the last `t ≤ T` frames. `t` may change between frames. Until `t` frames have arrived
//! the median is over those that have (so frame 0 passes through). For even `t` the
//! lower median is returned.
//!
//! Cost per frame: t = 1 is a copy; t = 3 and t = 5 are min/max sorting networks over
//! whole rows (auto-vectorised, 4 and 7 min/max pairs per pixel); other `t` sort the `t`
//! values of each pixel (insertion sort, at most `T(T−1)/2` compares). Memory: `T · PIX`
//! bytes, fixed.

use crate::param::{field, FieldInfo, ParamError, Tunable};

/// Median configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MedianParams {
    /// Window length in frames; 1 = off.
    pub t: usize,
}

impl MedianParams {
    /// t = 1 (off), the thesis's best setting on its data.
    pub const DEFAULT: Self = Self { t: 1 };
}

impl Default for MedianParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl Tunable for MedianParams {
    const SECTION: &'static str = "median";
    const FIELDS: &'static [FieldInfo] = &[field(
        "t",
        "temporal median window in frames (1 = off; at most the preset's T_MAX)",
        1.0,
        64.0,
        true,
    )];
    fn get(&self, name: &str) -> Option<f64> {
        match name {
            "t" => Some(self.t as f64),
            _ => None,
        }
    }
    fn set_unchecked(&mut self, name: &str, value: f64) {
        if name == "t" {
            self.t = value as usize;
        }
    }
    fn validate_rules(&self) -> Result<(), ParamError> {
        Ok(())
    }
}

/// The ring buffer of the last `T` working frames.
pub struct TemporalMedian<const PIX: usize, const T: usize> {
    ring: [[u8; PIX]; T],
    /// Index of the slot the next frame goes into.
    head: usize,
    /// Frames held (≤ T).
    filled: usize,
    /// Pixels per frame currently held (all slots share one size).
    len: usize,
}

impl<const PIX: usize, const T: usize> Default for TemporalMedian<PIX, T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const PIX: usize, const T: usize> TemporalMedian<PIX, T> {
    const CHECK: () = assert!(T >= 1 && PIX >= 1, "T and PIX must be positive");

    /// An empty ring (usable in a `static`).
    pub const fn new() -> Self {
        #[allow(clippy::let_unit_value)]
        let _ = Self::CHECK;
        Self {
            ring: [[0; PIX]; T],
            head: 0,
            filled: 0,
            len: 0,
        }
    }

    /// Forgets all frames (e.g. after a frame-size change).
    pub fn reset(&mut self) {
        self.head = 0;
        self.filled = 0;
        self.len = 0;
    }

    /// Frames currently held.
    pub fn filled(&self) -> usize {
        self.filled
    }

    /// The slot the next frame is to be written into (the oldest frame, when full).
    pub fn next_slot(&mut self) -> &mut [u8; PIX] {
        &mut self.ring[self.head % T]
    }

    /// Marks the slot returned by [`next_slot`](Self::next_slot) as holding a frame of
    /// `len` pixels. A size different from the held frames' discards them first.
    pub fn commit(&mut self, len: usize) {
        let len = len.min(PIX);
        if len != self.len {
            // The new frame is already in slot `head`: keep it as the only one.
            let keep = self.head % T;
            if keep != 0 {
                let (a, b) = self.ring.split_at_mut(keep);
                a[0].copy_from_slice(&b[0]);
            }
            self.head = 0;
            self.filled = 0;
            self.len = len;
        }
        self.head = (self.head + 1) % T;
        self.filled = (self.filled + 1).min(T);
    }

    /// The most recently committed frame.
    pub fn latest(&self) -> &[u8] {
        &self.ring[(self.head + T - 1) % T][..self.len]
    }

    /// Writes the median of the last `min(t, filled)` frames into `out[..len]`.
    /// `t` is clamped to `1..=T`. Does nothing before the first commit.
    pub fn median_into(&self, t: usize, out: &mut [u8]) {
        let len = self.len.min(out.len());
        if self.filled == 0 || len == 0 {
            return;
        }
        let k = t.clamp(1, T).min(self.filled);
        let slot = |i: usize| -> &[u8] { &self.ring[(self.head + T - 1 - i) % T][..len] };
        let out = &mut out[..len];
        match k {
            1 => out.copy_from_slice(slot(0)),
            3 => median3_rows(slot(0), slot(1), slot(2), out),
            5 => median5_rows(slot(0), slot(1), slot(2), slot(3), slot(4), out),
            _ => {
                let mut vals = [0u8; T];
                for (p, o) in out.iter_mut().enumerate() {
                    for (i, v) in vals[..k].iter_mut().enumerate() {
                        *v = slot(i)[p];
                    }
                    *o = lower_median(&mut vals[..k]);
                }
            }
        }
    }
}

/// Lower median of a small slice by insertion sort (reference and general path).
pub fn lower_median(v: &mut [u8]) -> u8 {
    for i in 1..v.len() {
        let mut j = i;
        while j > 0 && v[j - 1] > v[j] {
            v.swap(j - 1, j);
            j -= 1;
        }
    }
    v.get((v.len().saturating_sub(1)) / 2).copied().unwrap_or(0)
}

#[inline(always)]
fn med3(a: u8, b: u8, c: u8) -> u8 {
    a.min(b).max(a.max(b).min(c))
}

// Zipped slice iterators carry no bounds checks, so LLVM vectorises these loops
// (16 or 32 pixels per instruction with SSE2/AVX2 u8 min/max).
fn median3_rows(a: &[u8], b: &[u8], c: &[u8], out: &mut [u8]) {
    for (((o, &a), &b), &c) in out.iter_mut().zip(a).zip(b).zip(c) {
        *o = med3(a, b, c);
    }
}

fn median5_rows(a: &[u8], b: &[u8], c: &[u8], d: &[u8], e: &[u8], out: &mut [u8]) {
    // median5 = med3(e, max(min(a,b), min(c,d)), min(max(a,b), max(c,d))): the two
    // middle candidates of {a,b,c,d} bracket the median of all five.
    for (((((o, &a), &b), &c), &d), &e) in out.iter_mut().zip(a).zip(b).zip(c).zip(d).zip(e) {
        let f = a.min(b).max(c.min(d));
        let g = a.max(b).min(c.max(d));
        *o = med3(e, f, g);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::{RngCore, SeedableRng};

    fn naive(frames: &[[u8; 50]], t: usize, p: usize) -> u8 {
        let k = t.min(frames.len());
        let mut v: [u8; 16] = [0; 16];
        for i in 0..k {
            v[i] = frames[frames.len() - 1 - i][p];
        }
        let s = &mut v[..k];
        s.sort_unstable();
        s[(k - 1) / 2]
    }

    #[test]
    fn median_equals_sort_reference_for_every_t_and_fill() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        let mut m: TemporalMedian<50, 9> = TemporalMedian::new();
        let mut history: [[u8; 50]; 40] = [[0; 50]; 40];
        for f in 0..40 {
            let slot = m.next_slot();
            for p in 0..50 {
                // a mix of narrow and full-range values to hit ties and extremes
                let r = rng.next_u32();
                slot[p] = if r & 1 == 0 {
                    (r >> 8) as u8
                } else {
                    100 + ((r >> 8) % 3) as u8
                };
            }
            history[f].copy_from_slice(&slot[..]);
            m.commit(50);
            for t in 1..=9 {
                let mut out = [0u8; 50];
                m.median_into(t, &mut out);
                for p in 0..50 {
                    assert_eq!(out[p], naive(&history[..=f], t, p), "f={f} t={t} p={p}");
                }
            }
        }
    }

    #[test]
    fn first_frame_passes_through_and_size_change_restarts() {
        let mut m: TemporalMedian<16, 5> = TemporalMedian::new();
        m.next_slot()[..16].fill(9);
        m.commit(16);
        let mut out = [0u8; 16];
        m.median_into(5, &mut out);
        assert_eq!(out, [9; 16]);
        m.next_slot()[..16].fill(200);
        m.commit(16);
        m.next_slot()[..8].fill(50);
        m.commit(8);
        assert_eq!(m.filled(), 1);
        let mut out = [0u8; 16];
        m.median_into(5, &mut out);
        assert_eq!(&out[..8], &[50; 8]);
        assert_eq!(m.latest(), &[50; 8]);
    }

    #[test]
    fn t_above_capacity_is_clamped() {
        let mut m: TemporalMedian<4, 3> = TemporalMedian::new();
        for v in [1u8, 5, 3, 9] {
            m.next_slot().fill(v);
            m.commit(4);
        }
        let mut out = [0u8; 4];
        m.median_into(99, &mut out);
        assert_eq!(out, [5; 4]); // median of 5, 3, 9
    }
}
