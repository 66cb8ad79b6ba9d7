//! The whole pipeline, one call per frame (thesis Algorithm 7, SPEC §2–3).
//!
//! [`Pipeline`] owns every buffer; its shape (maximum frame size `W`×`H` with
//! `PIX = W·H`, median window `T`, scratch words `SCR`) is in the type, the values
//! ([`Params`]) at runtime. Build one with [`Pipeline::new`] (a `const fn`, so it can
//! initialise a `static`), then call [`Pipeline::step`] per frame and read
//! [`Pipeline::output`]. See [`crate::preset`] for the named shapes.
//!
//! Work per frame is bounded by the shape alone: each stage is a fixed number of passes
//! over at most `PIX` pixels plus work bounded by the capacities (`D_MAX` detections,
//! `M_MAX` trackers of `N_PARTICLES` particles), whatever the pixels contain.

use crate::background::{Background, BackgroundError, BackgroundParams};
use crate::detect::{self, DetectCounters, DetectParams, Detections};
use crate::flow::{self, Flow, FlowParams, Motion};
use crate::image::ImageView;
use crate::ingest::{self, Frame, IngestError, IngestParams};
use crate::median::{MedianParams, TemporalMedian};
use crate::param::{FieldInfo, ParamError, Tunable};
use crate::tracks::{GaborScorer, TrackCounters, TrackParams, TrackPool, Tracks};

/// Every runtime parameter of the pipeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Crop, de-interlace, downscale.
    pub ingest: IngestParams,
    /// Temporal median window.
    pub median: MedianParams,
    /// Background subtraction.
    pub background: BackgroundParams,
    /// Motion estimation.
    pub flow: FlowParams,
    /// Line detection.
    pub detect: DetectParams,
    /// Tracking.
    pub track: TrackParams,
    /// Seed of every random stream.
    pub seed: u64,
}

impl Params {
    /// The documented defaults (thesis values where it gives them).
    pub const DEFAULT: Self = Self {
        ingest: IngestParams::DEFAULT,
        median: MedianParams::DEFAULT,
        background: BackgroundParams::DEFAULT,
        flow: FlowParams::DEFAULT,
        detect: DetectParams::DEFAULT,
        track: TrackParams::DEFAULT,
        seed: 0,
    };

    /// The sections and their field tables, in configuration-file order.
    pub const SECTIONS: &'static [(&'static str, &'static [FieldInfo])] = &[
        (IngestParams::SECTION, IngestParams::FIELDS),
        (MedianParams::SECTION, MedianParams::FIELDS),
        (BackgroundParams::SECTION, BackgroundParams::FIELDS),
        (FlowParams::SECTION, FlowParams::FIELDS),
        (DetectParams::SECTION, DetectParams::FIELDS),
        (TrackParams::SECTION, TrackParams::FIELDS),
    ];

    /// Reads `section.field`.
    pub fn get(&self, section: &str, name: &str) -> Option<f64> {
        match section {
            IngestParams::SECTION => self.ingest.get(name),
            MedianParams::SECTION => self.median.get(name),
            BackgroundParams::SECTION => self.background.get(name),
            FlowParams::SECTION => self.flow.get(name),
            DetectParams::SECTION => self.detect.get(name),
            TrackParams::SECTION => self.track.get(name),
            _ => None,
        }
    }

    /// Sets `section.field` after checking its range.
    pub fn set(&mut self, section: &str, name: &str, value: f64) -> Result<(), ParamError> {
        match section {
            IngestParams::SECTION => self.ingest.set(name, value),
            MedianParams::SECTION => self.median.set(name, value),
            BackgroundParams::SECTION => self.background.set(name, value),
            FlowParams::SECTION => self.flow.set(name, value),
            DetectParams::SECTION => self.detect.set(name, value),
            TrackParams::SECTION => self.track.set(name, value),
            _ => Err(ParamError::Unknown),
        }
    }

    /// Checks every section, and `median.t` against the capacity `t_max`.
    pub fn validate(&self, t_max: usize) -> Result<(), ParamError> {
        self.ingest.validate()?;
        self.median.validate()?;
        if self.median.t > t_max {
            return Err(ParamError::OutOfRange {
                field: "t",
                value: self.median.t as f64,
                min: 1.0,
                max: t_max as f64,
            });
        }
        self.background.validate()?;
        self.flow.validate()?;
        self.detect.validate()?;
        self.track.validate()
    }
}

impl Default for Params {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Errors of [`Pipeline::step`] and friends.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum PipelineError {
    /// The frame could not be ingested (size, crop, buffer).
    Ingest(IngestError),
    /// A parameter is invalid.
    Param(ParamError),
    /// A background frame could not be learned.
    Background(BackgroundError),
}

impl core::fmt::Display for PipelineError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PipelineError::Ingest(e) => write!(f, "{e}"),
            PipelineError::Param(e) => write!(f, "{e}"),
            PipelineError::Background(e) => write!(f, "{e}"),
        }
    }
}

impl core::error::Error for PipelineError {}

impl From<IngestError> for PipelineError {
    fn from(e: IngestError) -> Self {
        PipelineError::Ingest(e)
    }
}
impl From<ParamError> for PipelineError {
    fn from(e: ParamError) -> Self {
        PipelineError::Param(e)
    }
}
impl From<BackgroundError> for PipelineError {
    fn from(e: BackgroundError) -> Self {
        PipelineError::Background(e)
    }
}

/// Per-frame counters; cumulative totals are in [`Pipeline::totals`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Frames processed (cumulative in totals; 1 per frame).
    pub frames: u32,
    /// Frames without a motion estimate.
    pub no_motion: u32,
    /// Detector counters.
    pub detect: DetectCounters,
    /// Tracker counters.
    pub track: TrackCounters,
    /// Frames whose output broke a rule of [`crate::invariants`] (checked in debug and
    /// fuzz builds only; always 0 in release builds, see that module).
    pub invariant_violations: u32,
}

impl Counters {
    fn add(&mut self, o: &Counters) {
        self.frames = self.frames.saturating_add(o.frames);
        self.no_motion = self.no_motion.saturating_add(o.no_motion);
        self.detect.add(&o.detect);
        self.track.add(&o.track);
        self.invariant_violations = self
            .invariant_violations
            .saturating_add(o.invariant_violations);
    }
}

/// What one frame produced, borrowed from the pipeline.
#[derive(Debug, Clone)]
pub struct Output {
    /// Frame index (from 0).
    pub frame: u64,
    /// Working-frame width.
    pub width: usize,
    /// Working-frame height.
    pub height: usize,
    /// Tracks with stable ids.
    pub tracks: Tracks,
    /// Detections.
    pub detections: Detections,
    /// Motion from the previous frame.
    pub motion: Motion,
    /// This frame's counters.
    pub counters: Counters,
}

impl Counters {
    /// All zero.
    pub const ZERO: Self = Self {
        frames: 0,
        no_motion: 0,
        detect: DetectCounters::ZERO,
        track: TrackCounters::ZERO,
        invariant_violations: 0,
    };
}

impl Output {
    /// No frame yet.
    pub const EMPTY: Self = Self {
        frame: 0,
        width: 0,
        height: 0,
        tracks: heapless::Vec::new(),
        detections: heapless::Vec::new(),
        motion: Motion::NONE,
        counters: Counters::ZERO,
    };
}

/// The per-frame scratch arena, shared by stages that run one after another.
pub struct Scratch<const PIX: usize, const SCR: usize> {
    /// Word scratch (flow pyramids, Canny gradients and edge stack, Hough accumulator).
    pub words: [u32; SCR],
    /// Byte scratch (edge map).
    pub bytes: [u8; PIX],
}

impl<const PIX: usize, const SCR: usize> Scratch<PIX, SCR> {
    const fn new() -> Self {
        Self {
            words: [0; SCR],
            bytes: [0; PIX],
        }
    }
}

/// Bytes of each part of a [`Pipeline`]'s state (what `memory_budget.md` derives and
/// its test checks).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Budget {
    /// Temporal median ring.
    pub median: usize,
    /// Background estimate.
    pub background: usize,
    /// Current and previous preprocessed frames.
    pub frames: usize,
    /// Per-frame scratch arena.
    pub scratch: usize,
    /// Motion estimator state.
    pub flow: usize,
    /// The motion estimator's pyramid cache (0 when the preset has none).
    pub flow_cache: usize,
    /// Tracker pool.
    pub tracks: usize,
    /// The frame's output (tracks, detections, motion, counters).
    pub output: usize,
    /// Parameters, totals, frame index, background frame count, two flags.
    pub scalars: usize,
    /// `size_of` the whole pipeline (the parts plus alignment padding).
    pub total: usize,
}

/// A point in [`Pipeline::step_probed`] right after a stage has finished. Callers that
/// measure time or instructions per stage (the host's profiler, the Cortex-M7 firmware)
/// read their own clock there: the core itself reads no clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Stage {
    /// Ingest, temporal median and background subtraction (steps 1–3).
    Preprocess,
    /// Global affine motion (step 4).
    Motion,
    /// Edges, lines and Gabor strength (steps 5–6).
    Detect,
    /// Matching, particle filters and track management (steps 7–9).
    Track,
}

/// The whole pipeline state for frames up to `W`×`H` (`PIX = W·H`), median window
/// up to `T`, `SCR` scratch words and `FC` values of the motion estimator's pyramid
/// cache (0: none; else at least [`flow::cache_len`]`(W, H)`). The cache changes no
/// output: it keeps each frame's pyramid halves for the next frame's estimate, a fifth
/// of the motion stage, for about 3.7 bytes per pixel.
pub struct Pipeline<
    const W: usize,
    const H: usize,
    const PIX: usize,
    const T: usize,
    const SCR: usize,
    const FC: usize,
> {
    params: Params,
    median: TemporalMedian<PIX, T>,
    background: Background<PIX>,
    /// The current preprocessed frame.
    cur: [u8; PIX],
    /// The previous preprocessed frame (for motion).
    prev: [u8; PIX],
    has_prev: bool,
    /// Background frames went through the median ring since the last step.
    learning: bool,
    /// Background frames offered since the last reset.
    bg_frames: u32,
    scratch: Scratch<PIX, SCR>,
    flow: Flow,
    /// The current frame's pyramid halves and the frame, for the next estimate.
    flow_cache: [u16; FC],
    tracks: TrackPool,
    output: Output,
    totals: Counters,
    frame: u64,
}

impl<
        const W: usize,
        const H: usize,
        const PIX: usize,
        const T: usize,
        const SCR: usize,
        const FC: usize,
    > Pipeline<W, H, PIX, T, SCR, FC>
{
    const CHECK: () = {
        assert!(PIX == W * H, "PIX must equal W * H");
        assert!(W >= 8 && H >= 8, "frames of at least 8x8");
        assert!(T >= 1, "T_MAX >= 1");
        assert!(
            SCR >= flow::scratch_words(W, H),
            "SCR too small for the flow stage"
        );
        assert!(
            SCR >= detect::scratch_words(W, H),
            "SCR too small for the detector"
        );
        assert!(
            FC == 0 || FC >= flow::cache_len(W, H),
            "FC must be 0 or at least flow::cache_len(W, H)"
        );
    };

    /// Maximum working width.
    pub const MAX_WIDTH: usize = W;
    /// Maximum working height.
    pub const MAX_HEIGHT: usize = H;
    /// Median window capacity.
    pub const T_MAX: usize = T;

    /// Bytes of each part of the state.
    pub const BUDGET: Budget = {
        use core::mem::size_of;
        let scalars =
            size_of::<Params>() + size_of::<Counters>() + size_of::<u64>() + size_of::<u32>() + 2;
        Budget {
            median: size_of::<TemporalMedian<PIX, T>>(),
            background: size_of::<Background<PIX>>(),
            frames: 2 * size_of::<[u8; PIX]>(),
            scratch: size_of::<Scratch<PIX, SCR>>(),
            flow: size_of::<Flow>(),
            flow_cache: size_of::<[u16; FC]>(),
            tracks: size_of::<TrackPool>(),
            output: size_of::<Output>(),
            scalars,
            total: size_of::<Self>(),
        }
    };

    /// A pipeline with default parameters and no background; a `const fn`, so
    /// `static mut`-free embedded code can place it in a `static` cell.
    pub const fn new() -> Self {
        #[allow(clippy::let_unit_value)]
        let _ = Self::CHECK;
        Self {
            params: Params::DEFAULT,
            median: TemporalMedian::new(),
            background: Background::new(),
            cur: [0; PIX],
            prev: [0; PIX],
            has_prev: false,
            learning: false,
            bg_frames: 0,
            scratch: Scratch::new(),
            flow: Flow::new(),
            flow_cache: [0; FC],
            tracks: TrackPool::new(),
            output: Output::EMPTY,
            totals: Counters::ZERO,
            frame: 0,
        }
    }

    /// Current parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Replaces the parameters (validated first; nothing changes on error). Thresholds,
    /// `t` and the background settings take effect from the next frame; a changed
    /// ingest geometry restarts the median and motion history.
    pub fn set_params(&mut self, p: Params) -> Result<(), PipelineError> {
        p.validate(T)?;
        if p.ingest != self.params.ingest {
            self.median.reset();
            self.has_prev = false;
        }
        self.params = p;
        Ok(())
    }

    /// Sets one parameter by `section` and `name`.
    pub fn set(&mut self, section: &str, name: &str, value: f64) -> Result<(), PipelineError> {
        let mut p = self.params;
        p.set(section, name, value)?;
        self.set_params(p)
    }

    /// Forgets the background (subtraction off until frames are learned again).
    pub fn reset_background(&mut self) {
        self.background.reset();
        self.bg_frames = 0;
    }

    /// Learns one background frame (same ingest as the clip).
    ///
    /// While learning, the temporal-median ring is idle, so each frame is first
    /// median-filtered with the last `k = min(T, 5)` background frames and those
    /// medians are what the estimator learns: marine snow must cover a pixel in three
    /// of `k` consecutive frames to reach the estimator at all. The estimator's robust
    /// start (median of its first three samples) takes three *disjoint* windows
    /// (frames `0..k`, `k..2k`, `2k..3k`); from then on every frame's window median is
    /// learned. Until `k` frames have arrived the background is the median of those so
    /// far, so a one-frame background is that frame. The next [`step`](Self::step)
    /// restarts the ring and motion history so the clip never mixes with background
    /// frames.
    pub fn learn_background(&mut self, frame: &Frame<'_>) -> Result<(), PipelineError> {
        if !self.learning {
            self.median.reset();
            self.learning = true;
        }
        let (w, h) = ingest::ingest(frame, &self.params.ingest, self.median.next_slot(), W, H)?;
        let n = w * h;
        if self.background.len() != n {
            self.bg_frames = 0;
        }
        self.median.commit(n);
        let k: u32 = if T < 5 { T as u32 } else { 5 };
        let i = self.bg_frames;
        self.bg_frames = self.bg_frames.saturating_add(1);
        let feed = i >= 3 * k - 1 || (i + 1) % k == 0 || i < k;
        if !feed {
            return Ok(());
        }
        self.median
            .median_into(k as usize, &mut self.scratch.bytes[..n]);
        if i < k {
            // the background so far is the median of the frames so far
            self.background.reset();
        }
        self.background.learn(&self.scratch.bytes[..n])?;
        Ok(())
    }

    /// The learned background.
    pub fn background(&self) -> &Background<PIX> {
        &self.background
    }

    /// Forgets every frame, track and counter (parameters and background are kept).
    pub fn reset(&mut self) {
        self.median.reset();
        self.has_prev = false;
        self.flow = Flow::new();
        self.tracks.reset();
        self.output = Output::EMPTY;
        self.totals = Counters::ZERO;
        self.frame = 0;
    }

    /// Processes one frame: ingest → median → background → motion → detection →
    /// tracking. On error the state is unchanged except that a frame-size change
    /// restarts the history.
    pub fn step(&mut self, frame: &Frame<'_>) -> Result<&Output, PipelineError> {
        self.step_probed(frame, |_| {})
    }

    /// [`step`](Self::step), calling `probe` right after each [`Stage`] finishes (in
    /// pipeline order; none after an ingest error). The probe sees no data and cannot
    /// change the result; with an empty closure this compiles to `step`.
    pub fn step_probed(
        &mut self,
        frame: &Frame<'_>,
        mut probe: impl FnMut(Stage),
    ) -> Result<&Output, PipelineError> {
        let p = self.params;
        if self.learning {
            self.median.reset();
            self.has_prev = false;
            self.learning = false;
        }
        // 1. ingest straight into the median ring's next slot
        let (w, h) = ingest::ingest(frame, &p.ingest, self.median.next_slot(), W, H)?;
        let n = w * h;
        if n != self.output.width * self.output.height || w != self.output.width {
            self.has_prev = false;
        }
        self.median.commit(n);
        // 2. temporal median
        self.median
            .median_into(p.median.t, &mut self.scratch.bytes[..n]);
        // 3. background subtraction
        self.background
            .subtract(&self.scratch.bytes[..n], &mut self.cur[..n], &p.background);
        probe(Stage::Preprocess);
        let mut counters = Counters {
            frames: 1,
            ..Counters::default()
        };
        // 4. motion
        let motion = if self.has_prev {
            match (
                ImageView::new(&self.prev[..n], w, h),
                ImageView::new(&self.cur[..n], w, h),
            ) {
                (Ok(a), Ok(b)) => self.flow.estimate_cached(
                    a,
                    b,
                    &p.flow,
                    &mut self.scratch.words,
                    &mut self.scratch.bytes,
                    &mut self.flow_cache,
                ),
                _ => Motion::NONE,
            }
        } else {
            Motion::NONE
        };
        probe(Stage::Motion);
        if !motion.valid {
            counters.no_motion = 1;
        }
        let out = &mut self.output;
        out.frame = self.frame;
        out.width = w;
        out.height = h;
        out.motion = motion;
        if let Ok(img) = ImageView::new(&self.cur[..n], w, h) {
            // 5–6. detection
            counters.detect = detect::detect(
                img,
                &p.detect,
                &mut self.scratch.words,
                &mut self.scratch.bytes,
                &mut out.detections,
            );
            probe(Stage::Detect);
            // 7–9. tracking
            // The trackers measure edges with the detector's Gabor filters.
            let scorer = GaborScorer {
                img,
                params: p.detect.gabor,
            };
            counters.track = self.tracks.step(
                &scorer,
                &motion,
                &out.detections,
                &p.track,
                p.seed,
                &mut out.tracks,
            );
            probe(Stage::Track);
        }
        out.counters = counters;
        #[cfg(any(debug_assertions, fuzzing))]
        crate::invariants::record(out, &crate::invariants::Bounds::new(W, H));
        self.totals.add(&out.counters);
        self.prev[..n].copy_from_slice(&self.cur[..n]);
        self.has_prev = true;
        self.frame += 1;
        Ok(&self.output)
    }

    /// The last frame's output.
    pub fn output(&self) -> &Output {
        &self.output
    }

    /// Details of the last motion estimate (its conditioning, residual, whether it was
    /// warm-started and whether the previous frame's pyramid came from the cache).
    pub fn flow_report(&self) -> &crate::flow::FlowReport {
        self.flow.report()
    }

    /// Counters summed over every frame since creation or [`reset`](Self::reset).
    pub fn totals(&self) -> &Counters {
        &self.totals
    }

    /// The current preprocessed (median-filtered, background-subtracted) frame.
    pub fn preprocessed(&self) -> &[u8] {
        &self.cur[..self.output.width * self.output.height]
    }
}

impl<
        const W: usize,
        const H: usize,
        const PIX: usize,
        const T: usize,
        const SCR: usize,
        const FC: usize,
    > Default for Pipeline<W, H, PIX, T, SCR, FC>
{
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use crate::preset::Tiny;

    #[test]
    fn oversize_frame_is_an_error_and_leaves_no_output() {
        let mut p = Tiny::new();
        let px = [0u8; 100 * 100];
        let e = p.step(&crate::ingest::Frame::gray(&px, 100, 100));
        assert!(matches!(e, Err(super::PipelineError::Ingest(_))));
        assert_eq!(p.totals().frames, 0);
    }

    /// Frame `k` of a 64x48 stream: two bars and a texture drifting a pixel and a bit
    /// per frame, with specks of snow that do not follow them.
    fn drifting(k: usize) -> [u8; 64 * 48] {
        let mut f = [0u8; 64 * 48];
        let (dx, dy) = (1.3 * k as f32, 0.4 * k as f32);
        for (i, p) in f.iter_mut().enumerate() {
            let (x, y) = ((i % 64) as f32 - dx, (i / 64) as f32 - dy);
            let tex = 40.0 + 12.0 * crate::math::sin(0.5 * x + 0.3 * y);
            let bar = crate::math::rem_euclid(y - 0.3 * x, 24.0) < 6.0;
            *p = (tex + if bar { 70.0 } else { 0.0 }) as u8;
        }
        for s in 0..6 {
            f[(s * 523 + k * 97) % (64 * 48)] = 250;
        }
        f
    }

    #[test]
    fn the_pyramid_cache_changes_no_output() {
        type NoCache =
            super::Pipeline<64, 48, { 64 * 48 }, 3, { crate::preset::scratch_words(64, 48) }, 0>;
        let (mut a, mut b) = (Tiny::new(), NoCache::new());
        let (mut valid, mut tracked) = (0, 0);
        for k in 0..40 {
            let f = drifting(k);
            let frame = crate::ingest::Frame::gray(&f, 64, 48);
            let (x, y) = (a.step(&frame).unwrap(), b.step(&frame).unwrap());
            assert_eq!(x.motion, y.motion, "frame {k}");
            assert_eq!(x.tracks, y.tracks, "frame {k}");
            assert_eq!(x.detections, y.detections, "frame {k}");
            assert_eq!(x.counters, y.counters, "frame {k}");
            valid += x.motion.valid as usize;
            tracked += !x.tracks.is_empty() as usize;
            if k == 20 {
                // a setting of the flow's pyramid changes mid-stream: the cache is redone
                for p in [&mut a.params, &mut b.params] {
                    p.flow.despeckle = 1;
                }
            }
        }
        assert!(
            valid >= 30 && tracked >= 20,
            "{valid} motions, {tracked} frames tracked"
        );
        assert!(a.flow_report().cached_previous && !b.flow_report().cached_previous);
    }

    #[test]
    fn t_above_capacity_is_refused_by_name() {
        let mut p = Tiny::new();
        let e = p.set("median", "t", 9.0).unwrap_err();
        assert!(matches!(
            e,
            super::PipelineError::Param(crate::param::ParamError::OutOfRange { field: "t", .. })
        ));
        p.set("median", "t", 3.0).unwrap();
        assert_eq!(p.params().median.t, 3);
    }

    #[test]
    fn probe_sees_every_stage_in_order_and_none_after_an_error() {
        use super::Stage;
        let mut p = Tiny::new();
        let px = [7u8; 64 * 48];
        let mut seen = [None; 8];
        let mut k = 0;
        p.step_probed(&crate::ingest::Frame::gray(&px, 64, 48), |s| {
            if let Some(slot) = seen.get_mut(k) {
                *slot = Some(s);
            }
            k += 1;
        })
        .unwrap();
        assert_eq!(k, 4);
        assert_eq!(
            seen[..4],
            [
                Some(Stage::Preprocess),
                Some(Stage::Motion),
                Some(Stage::Detect),
                Some(Stage::Track)
            ]
        );
        let big = [0u8; 100 * 100];
        let mut calls = 0;
        let r = p.step_probed(&crate::ingest::Frame::gray(&big, 100, 100), |_| calls += 1);
        assert!(r.is_err());
        assert_eq!(calls, 0);
    }
}
