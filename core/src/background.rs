//! Background: learn the scene without targets, subtract it (SPEC §3.3, thesis §3.2.1).
//!
//! **Estimator.** The thesis takes the per-pixel temporal median of ~90 background frames.
//! An exact median would need every frame stored; instead each pixel keeps one running
//! estimate `b` in 8.8 fixed point (u16) and moves it towards each new value by a
//! decreasing step (stochastic approximation of the median, a "frugal" median):
//!
//! ```text
//! frames 0, 1: held in the high and low byte of b
//! frame 2:     b = 256 · median(x0, x1, x2)           (one snow hit in three is gone)
//! frame k≥3:   b += sign(256·x − b) · max(⌊S / (k − 1)⌋, S_min)   S = 2048, S_min = 16
//! ```
//!
//! The step starts at 4 gray levels and decays like 1/k to 1/16 gray level (about 1/11
//! at frame 90; the steps sum to ~30 gray levels over 90 frames). Decaying steps of
//! size c/k converge to the median at rate 1/√k; c ≈ 8 gray levels is near the optimum
//! 1/f(median) for sensor noise of σ ≈ 3 gray levels. The median is where as many
//! values lie above as below: the fixed point of the sign walk. A background of only
//! two frames uses the first.
//!
//! [`Pipeline::learn_background`](crate::pipeline::Pipeline::learn_background) feeds
//! this estimator the temporal median of the last five background frames rather than
//! the raw frame (the median ring is idle while learning), so marine snow has to hit a
//! pixel in three of five consecutive frames to reach the estimate. Its error against the exact median is measured in
//! `tests/background_error.rs` on real and synthetic clips and reported in
//! `memory_budget.md`'s companion `docs/background.md`.
//!
//! **Subtraction.** `out = clamp(x − round(b/256) + offset, 0, 255)` with `offset` = 128
//! by default: structures darker than the background stay visible below 128, brighter
//! ones above. Downstream stages only look at differences, so the offset does not change
//! their results except through clipping.
//!
//! **Adaptation** (beyond the thesis, its future work): with `adapt_step > 0`, after each
//! frame `b` moves towards the frame by `adapt_step`/256 gray levels, i.e. a slowly
//! drifting median that follows auto-gain and light changes over hundreds of frames.
//!
//! Cost: learning and subtraction are one pass each over the frame; memory `2 · PIX`
//! bytes.

use crate::param::{field, FieldInfo, Tunable};

/// Background configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BackgroundParams {
    /// Added after subtraction so darker-than-background pixels survive (gray levels).
    pub offset: u8,
    /// Per-frame adaptation step in 1/256 gray levels while running (0 = frozen).
    pub adapt_step: u16,
}

impl BackgroundParams {
    /// Offset 128, no adaptation.
    pub const DEFAULT: Self = Self {
        offset: 128,
        adapt_step: 0,
    };
}

impl Default for BackgroundParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl Tunable for BackgroundParams {
    const SECTION: &'static str = "background";
    const FIELDS: &'static [FieldInfo] = &[
        field(
            "offset",
            "gray level added after subtraction (keeps darker-than-background structure)",
            0.0,
            255.0,
            true,
        ),
        field(
            "adapt_step",
            "running adaptation per frame in 1/256 gray levels (0 = frozen background)",
            0.0,
            4096.0,
            true,
        ),
    ];
    fn get(&self, name: &str) -> Option<f64> {
        match name {
            "offset" => Some(self.offset as f64),
            "adapt_step" => Some(self.adapt_step as f64),
            _ => None,
        }
    }
    fn set_unchecked(&mut self, name: &str, value: f64) {
        match name {
            "offset" => self.offset = value as u8,
            "adapt_step" => self.adapt_step = value as u16,
            _ => {}
        }
    }
}

/// Errors of the background stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum BackgroundError {
    /// A learning frame's size differs from the first learning frame's.
    SizeMismatch {
        /// Pixels in the background learned so far.
        learned: usize,
        /// Pixels in the frame given.
        given: usize,
    },
    /// The frame has more pixels than the state holds.
    TooLarge {
        /// Pixels given.
        given: usize,
        /// Capacity.
        capacity: usize,
    },
}

impl core::fmt::Display for BackgroundError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            BackgroundError::SizeMismatch { learned, given } => write!(
                f,
                "background frame has {given} pixels but the background has {learned}"
            ),
            BackgroundError::TooLarge { given, capacity } => {
                write!(
                    f,
                    "frame has {given} pixels, the background holds {capacity}"
                )
            }
        }
    }
}

impl core::error::Error for BackgroundError {}

const STEP0: u32 = 2048;
const STEP_MIN: u32 = 16;

/// The learned background of up to `PIX` pixels.
pub struct Background<const PIX: usize> {
    est: [u16; PIX],
    len: usize,
    frames: u32,
}

impl<const PIX: usize> Default for Background<PIX> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const PIX: usize> Background<PIX> {
    /// No background (subtraction off).
    pub const fn new() -> Self {
        Self {
            est: [0; PIX],
            len: 0,
            frames: 0,
        }
    }

    /// Forgets the background: subtraction is off until frames are learned again.
    pub fn reset(&mut self) {
        self.len = 0;
        self.frames = 0;
    }

    /// Frames learned so far (0 = no background).
    pub fn frames_learned(&self) -> u32 {
        self.frames
    }

    /// Pixels in the learned background (0 = none).
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when no background has been learned.
    pub fn is_empty(&self) -> bool {
        self.frames == 0
    }

    /// Learns one background frame (gray, `len` pixels of the working size).
    pub fn learn(&mut self, frame: &[u8]) -> Result<(), BackgroundError> {
        let n = frame.len();
        if n > PIX {
            return Err(BackgroundError::TooLarge {
                given: n,
                capacity: PIX,
            });
        }
        if self.frames == 0 {
            for (e, &x) in self.est[..n].iter_mut().zip(frame) {
                *e = (x as u16) << 8;
            }
            self.len = n;
            self.frames = 1;
            return Ok(());
        }
        if n != self.len {
            return Err(BackgroundError::SizeMismatch {
                learned: self.len,
                given: n,
            });
        }
        match self.frames {
            1 => {
                for (e, &x) in self.est[..n].iter_mut().zip(frame) {
                    *e = (*e & 0xff00) | x as u16;
                }
            }
            2 => {
                for (e, &x) in self.est[..n].iter_mut().zip(frame) {
                    let a = (*e >> 8) as u8;
                    let b = (*e & 0xff) as u8;
                    let m = a.min(b).max(a.max(b).min(x));
                    *e = (m as u16) << 8;
                }
            }
            k => {
                let step = (STEP0 / (k - 1)).max(STEP_MIN) as u16;
                step_towards(&mut self.est[..n], frame, step);
            }
        }
        self.frames = self.frames.saturating_add(1);
        Ok(())
    }

    /// The background as gray levels (rounded), for display or inspection.
    pub fn gray_into(&self, out: &mut [u8]) {
        let half = self.rounding();
        for (o, &e) in out.iter_mut().zip(&self.est[..self.len]) {
            *o = ((e as u32 + half) >> 8) as u8;
        }
    }

    /// Rounding constant for reading the estimate: with two frames learned the low byte
    /// holds frame 1, not a fraction, and the first frame is used as it is.
    fn rounding(&self) -> u32 {
        if self.frames == 2 {
            0
        } else {
            128
        }
    }

    /// Subtracts the background from `frame` into `out` (see the module doc), then
    /// adapts by `params.adapt_step`. Without a background, or when sizes differ, copies.
    /// Returns whether subtraction happened.
    pub fn subtract(&mut self, frame: &[u8], out: &mut [u8], params: &BackgroundParams) -> bool {
        let n = frame.len().min(out.len());
        if self.frames == 0 || n != self.len {
            out[..n].copy_from_slice(&frame[..n]);
            return false;
        }
        let off = params.offset as i16;
        let half = self.rounding();
        for ((o, &x), &e) in out[..n].iter_mut().zip(&frame[..n]).zip(&self.est[..n]) {
            let b = ((e as u32 + half) >> 8) as i16;
            *o = (x as i16 - b + off).clamp(0, 255) as u8;
        }
        if params.adapt_step > 0 && self.frames >= 3 {
            step_towards(&mut self.est[..n], &frame[..n], params.adapt_step);
        }
        true
    }
}

/// Moves every estimate one signed `step` towards its frame value, never past it.
fn step_towards(est: &mut [u16], frame: &[u8], step: u16) {
    for (e, &x) in est.iter_mut().zip(frame) {
        let t = (x as u16) << 8;
        *e = if t > *e {
            e.saturating_add(step).min(t)
        } else {
            e.saturating_sub(step).max(t)
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_clip_learns_exactly() {
        let mut b: Background<16> = Background::new();
        for _ in 0..10 {
            b.learn(&[77; 16]).unwrap();
        }
        let mut g = [0u8; 16];
        b.gray_into(&mut g);
        assert_eq!(g, [77; 16]);
    }

    #[test]
    fn snow_in_first_frame_is_forgotten() {
        // frames 0 and 3 have bright particles; the rest of the clip is 20.
        let mut b: Background<4> = Background::new();
        b.learn(&[250, 20, 20, 20]).unwrap();
        b.learn(&[20; 4]).unwrap();
        b.learn(&[20; 4]).unwrap();
        b.learn(&[20, 250, 20, 20]).unwrap();
        for _ in 0..86 {
            b.learn(&[20; 4]).unwrap();
        }
        let mut g = [0u8; 4];
        b.gray_into(&mut g);
        assert_eq!(g, [20; 4]);
    }

    #[test]
    fn two_frame_background_uses_the_first() {
        let mut b: Background<2> = Background::new();
        b.learn(&[100, 100]).unwrap();
        b.learn(&[200, 0]).unwrap();
        let mut g = [0u8; 2];
        b.gray_into(&mut g);
        assert_eq!(g, [100, 100]);
    }

    #[test]
    fn subtraction_sign_and_offset() {
        let mut b: Background<3> = Background::new();
        b.learn(&[100, 100, 100]).unwrap();
        let mut out = [0u8; 3];
        assert!(b.subtract(&[110, 90, 255], &mut out, &BackgroundParams::DEFAULT));
        assert_eq!(out, [138, 118, 255]);
    }

    #[test]
    fn no_background_copies_and_reset_turns_off() {
        let mut b: Background<3> = Background::new();
        let mut out = [0u8; 3];
        assert!(!b.subtract(&[1, 2, 3], &mut out, &BackgroundParams::DEFAULT));
        assert_eq!(out, [1, 2, 3]);
        b.learn(&[5, 5, 5]).unwrap();
        b.reset();
        assert!(b.is_empty());
        assert!(!b.subtract(&[1, 2, 3], &mut out, &BackgroundParams::DEFAULT));
    }

    #[test]
    fn learning_frame_of_other_size_is_refused() {
        let mut b: Background<8> = Background::new();
        b.learn(&[1; 8]).unwrap();
        assert_eq!(
            b.learn(&[1; 4]),
            Err(BackgroundError::SizeMismatch {
                learned: 8,
                given: 4
            })
        );
        assert!(matches!(
            b.learn(&[0; 9]),
            Err(BackgroundError::TooLarge { .. })
        ));
    }

    #[test]
    fn adaptation_follows_a_slow_brightening() {
        let mut b: Background<1> = Background::new();
        for _ in 0..3 {
            b.learn(&[50]).unwrap();
        }
        let p = BackgroundParams {
            adapt_step: 64,
            ..BackgroundParams::DEFAULT
        };
        let mut out = [0u8; 1];
        for _ in 0..200 {
            b.subtract(&[60], &mut out, &p);
        }
        let mut g = [0u8; 1];
        b.gray_into(&mut g);
        assert_eq!(g, [60]);
    }
}
