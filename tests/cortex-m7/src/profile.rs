//! A closer look at the detector, the stage that dominates a frame: its three steps
//! (Canny edges, Hough segments, Gabor strength of each segment) timed one by one.
//!
//! On a profiled frame, after `step`, the firmware runs the detector's public steps
//! again, in the order `snowline_core::detect::detect` calls them, on the frame the
//! pipeline just preprocessed, with scratch of its own in external RAM (so the
//! pipeline's state is untouched and the outputs stay those of `step`). What
//! `detect` adds around the steps (threshold, capacity, sorting) is small; the test
//! checks that the three steps add up to the measured detect stage within a few
//! per cent, which is how a drift between this copy of the sequence and `detect`
//! would show.

use snowline_core::detect::DetectParams;
use snowline_core::flow::{Flow, FlowParams, FlowPhase};
use snowline_core::image::ImageView;
use snowline_core::{canny, gabor, hough};

use crate::clock::Clock;

/// Instructions of the detector's steps on one frame.
#[derive(Default, Clone, Copy)]
pub struct DetectSplit {
    /// Smoothing, gradient, non-maximum suppression, hysteresis.
    pub canny: u64,
    /// Hough voting, peaks, segment extraction and merging.
    pub hough: u64,
    /// Gabor strength of every segment.
    pub gabor: u64,
    /// Segments scored.
    pub segments: u64,
    /// Canny's phases ([`canny::CannyPhase`] order: smoothing, gradient with the
    /// suppression and histogram, thresholds, classification, hysteresis).
    pub canny_phases: [u64; 5],
}

/// Times the detector's steps on `img`.
#[inline(never)]
pub fn detect_split(
    img: ImageView<'_, u8>,
    p: &DetectParams,
    words: &mut [u32],
    bytes: &mut [u8],
    clock: &Clock,
) -> DetectSplit {
    let (w, h) = (img.width(), img.height());
    let mut marks = [0u32; 5];
    let t0 = clock.now();
    let edges_ok = canny::canny_probed(img.data(), w, h, &p.canny, words, bytes, |ph| {
        if let Some(m) = marks.get_mut(ph as usize) {
            *m = clock.now();
        }
    })
    .is_ok();
    let t1 = clock.now();
    let mut canny_phases = [0u64; 5];
    let mut from = t0;
    for (c, &m) in canny_phases.iter_mut().zip(marks.iter()) {
        *c = clock.instructions(from, m);
        from = m;
    }
    let mut segs = hough::Segments::new();
    if edges_ok {
        let _ = hough::segments(bytes, w, h, &p.hough, words, &mut segs);
    }
    let t2 = clock.now();
    let mut sum = 0.0f32;
    for s in segs.iter() {
        sum += gabor::strength(img, s, &p.gabor);
    }
    core::hint::black_box(sum);
    let t3 = clock.now();
    DetectSplit {
        canny: clock.instructions(t0, t1),
        hough: clock.instructions(t1, t2),
        gabor: clock.instructions(t2, t3),
        segments: segs.len() as u64,
        canny_phases,
    }
}

/// Instructions of one motion estimate's phases and of the whole estimate: level 0's
/// smoothing, level 1's build, the rest of the pyramid, the start, levels 0..=3 (each
/// 0 when not run).
#[derive(Default, Clone, Copy)]
pub struct MotionSplit {
    /// Smoothing, level 1, rest of the pyramid, start, level 0, 1, 2, 3.
    pub phases: [u64; 8],
    /// The whole estimate.
    pub whole: u64,
}

/// A second motion estimator fed the frames the pipeline preprocessed, every frame, so
/// that its state (the warm start) and its estimates are the pipeline's, timed phase by
/// phase (`Flow::estimate_probed`).
pub struct MotionProfile {
    flow: Flow,
    have_prev: bool,
}

impl MotionProfile {
    pub const fn new() -> Self {
        Self {
            flow: Flow::new(),
            have_prev: false,
        }
    }

    /// Estimates the motion from `prev` (the previous call's frame) to `cur` and keeps
    /// `cur` in `prev` for the next call; `None` on the first frame.
    #[allow(clippy::too_many_arguments)]
    #[inline(never)]
    pub fn estimate(
        &mut self,
        cur: &[u8],
        w: usize,
        h: usize,
        p: &FlowParams,
        prev: &mut [u8],
        words: &mut [u32],
        bytes: &mut [u8],
        clock: &Clock,
    ) -> Option<MotionSplit> {
        let n = w * h;
        let mut split = None;
        if self.have_prev {
            if let (Ok(a), Ok(b)) = (
                ImageView::new(prev.get(..n)?, w, h),
                ImageView::new(cur, w, h),
            ) {
                // each phase's instructions since the phase before it (they run in
                // order: the pyramid, the start, then coarse to fine); a phase without a
                // column (a fifth level) is left out, so the parts no longer add up
                let mut phases = [0u64; 8];
                let t0 = clock.now();
                let mut last = t0;
                let _ = self.flow.estimate_probed(a, b, p, words, bytes, |ph| {
                    let now = clock.now();
                    let i = match ph {
                        FlowPhase::Smoothed => 0,
                        FlowPhase::Level1Built => 1,
                        FlowPhase::Pyramid => 2,
                        FlowPhase::Start => 3,
                        FlowPhase::Level(k) => 4 + k as usize,
                    };
                    if let Some(d) = phases.get_mut(i) {
                        *d += clock.instructions(last, now);
                    }
                    last = now;
                });
                let t1 = clock.now();
                split = Some(MotionSplit {
                    phases,
                    whole: clock.instructions(t0, t1),
                });
            }
        }
        if let Some(dst) = prev.get_mut(..n) {
            if let Some(src) = cur.get(..n) {
                dst.copy_from_slice(src);
                self.have_prev = true;
            }
        }
        split
    }
}
