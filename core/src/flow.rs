//! Global affine motion between consecutive working frames (SPEC §3.4, thesis §2.2 and
//! §3.2.2, Algorithm 1, eqs. 2.1–2.4), refined beyond the thesis for fast camera motion.
//!
//! # The thesis's one-step estimate
//!
//! Both frames are smoothed with a Gaussian (σ = `sigma`); with I1 the previous and I2
//! the current frame, Gx = (I1 + I2) ∗ [0.25, 0, −0.25] along x (a true convolution, so
//! Gx = +∂/∂x of the mean image), Gy likewise along y, Gt = I1 − I2. Every interior pixel
//! gives one row of A f = −Gt,
//!
//! ```text
//! [Gx, Gy, xGx + yGy, xGy − yGx, xGx − yGy, yGx + xGy] · [vx0, vy0, d, r, s1, s2] = −Gt
//! ```
//!
//! with (x, y) relative to the image centre ((w−1)/2, (h−1)/2); the 6×6 normal equations
//! are solved by Gaussian elimination with partial pivoting. The flow at (x, y) is
//! vx = vx0 + (d + s1)x + (s2 − r)y, vy = vy0 + (s2 + r)x + (d − s1)y ([`ThesisParams`]).
//!
//! **Sign.** Linearising I2(p + u) = I1(p) gives ∇I·u = I1 − I2 = Gt for the
//! displacement u from the previous to the current frame; the thesis solves
//! A f = −Gt, so f is −u: the displacement that takes a *current*-frame point back to
//! the previous frame. [`ThesisParams::cur_to_prev`] is the map x ↦ x + v(x);
//! [`Motion::map`] is its exact inverse, the previous → current map that particles and
//! `motion.csv` need. `one_step_sign_matches_known_translation` pins this down.
//!
//! # Refinement (beyond the thesis)
//!
//! One linearisation only holds for motions well under the smoothing scale; the thesis
//! failed most under fast camera motion. [`Flow::estimate`]:
//!
//! 1. builds a Gaussian pyramid of both frames (`levels`, level k at 1/2^k size; see
//!    `pyramid`), two 16-bit pixels per scratch word; level 1 and coarser come from
//!    frames opened with a (2·`despeckle`+1)² square, which removes marine snow, and
//!    full-resolution pixels far above that opening (`speck_level`) are left out;
//! 2. from the coarsest level down to `finest_level`, up to `iterations` times per
//!    level (`final_iterations` on the finest), each step at most 2 level pixels long: resamples the previous frame through the current estimate W (current →
//!    previous) with bilinear interpolation, solves the thesis's system between the
//!    resampled previous frame and the current one for an increment B (same
//!    derivatives, same six columns), and composes W ← W ∘ B. A level stops early once
//!    the increment moves no frame corner by more than `tolerance`·2^k pixels;
//! 3. reports the inverse of W as the previous → current map.
//!
//! **Gradient-selected blocks.** Levels 0 and 1 solve only the best `fine_fraction` of
//! their 32×16-pixel blocks, scored by the current frame's gradient energy on the next
//! coarser level (`select`; a fixed count, so the work stays bounded); levels 2 and 3,
//! and the thesis's one step, are dense.
//!
//! With `levels` = 1 and `iterations` = 1, no robust weight and no saturation mask this
//! is exactly the thesis's estimate ([`one_step`]).
//!
//! **Warm start.** When the previous frame had a valid estimate, it is also tried as the
//! starting point: at the coarsest level the mean squared residual after resampling with
//! it is compared with that of the identity, and the better one is used (the camera's
//! motion is smooth from frame to frame, and a wrong guess costs nothing).
//!
//! **Robust weights.** Each pixel's equations are multiplied by a weight w:
//!
//! * w = 0 for *saturated* pixels: a raw pixel ≥ `saturation` in either frame taints
//!   every pixel within the smoothing radius + 1 (its smoothed value and derivatives are
//!   clipped); the taint follows the pyramid and the resampling;
//! * w = 0 outside the previous frame after resampling;
//! * w = 1 / (1 + Gt²/c²)² on the residual Gt (Geman–McClure's IRLS weight, c =
//!   `robust_scale` gray levels), from the second solve on (the first, at the coarsest
//!   level, has no estimate yet to measure residuals against). Marine snow is bright,
//!   small, and moves on its own, so after resampling it leaves large residuals where
//!   the scene leaves small ones: a flake 60 gray levels above the water gets w ≈ 0.01
//!   at c = 12, scene pixels aligned to within a few gray levels keep w ≈ 1.
//!
//! Pixels the background stage has flattened (its subtraction leaves a constant there)
//! have no gradient and add nothing; static artefacts that survive it are handled like
//! snow by the residual weight when they disagree with the scene's motion.
//!
//! # No estimate
//!
//! The result is "no estimate" ([`Motion::valid`] false, a [`NoMotion`] reason, never a
//! NaN) when, on the finest level's last system: the mean gradient energy of the used
//! pixels is below `min_energy` or too few pixels are usable ([`NoMotion::Blank`]:
//! blank, constant or saturated frames); the Jacobi-equilibrated normal matrix has a
//! reciprocal condition number below `min_rcond` or a zero pivot
//! ([`NoMotion::IllConditioned`]: e.g. one straight edge, where sliding along the edge
//! changes nothing); the solution is not finite ([`NoMotion::NonFinite`]); or the map
//! left the plausible range ([`NoMotion::Diverged`]).
//!
//! **What the pipeline carries then.** The last valid motion, for at most `hold_frames`
//! frames in a row (default 2), then the identity. A camera's motion is smooth, so
//! for a frame or two without texture (a flake swamping the view, a blank patch) the last
//! motion is the best guess of where the scene went; after that, the longer it is
//! extrapolated the more it drifts the trackers, and "not moving" is the safer guess.
//! The state behind this is the small [`Flow`] struct; `pipeline.rs` only reports it.
//!
//! # Cost and memory
//!
//! Scratch: [`scratch_words`] = the pyramid planes (4/3·w·h words for five levels)
//! plus six rows and the block selections of levels 0 and 1, 86 413 words at 340x185
//! (under the 3/2·w·h budget), and
//! [`scratch_bytes`] = 32·w + 32 bytes (the opening's row rings and the min/max
//! filter's two padded rows). Work is bounded by
//! `levels × max(iterations, final_iterations)` passes whatever the pixels hold:
//! each pass is one resampling and one accumulation over a level (the accumulation is
//! 15 multiply-adds per pixel in 4 SIMD lanes, see `lk`), plus a 6×6 solve and a fixed
//! number of Jacobi sweeps. Measured figures and accuracy are in `docs/motion.md`.

mod bytes;
mod lk;
mod pyramid;
mod select;
mod solve;

use crate::geometry::Affine;
use crate::image::ImageView;
use crate::math;
use crate::param::{field, FieldInfo, ParamError, Tunable};

pub use pyramid::LEVELS_MAX;

/// Largest `despeckle` radius.
pub const DESPECKLE_MAX: usize = 4;

/// Default `fine_fraction` (see `docs/motion.md` §6 for how it was chosen).
const FINE_FRACTION: f32 = 0.5;

/// Motion-estimation configuration (section `flow`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowParams {
    /// Estimate motion at all (off: every frame carries the identity, reason
    /// [`NoMotion::Unavailable`]).
    pub enabled: bool,
    /// Pyramid levels, 1 (no pyramid) ..= [`LEVELS_MAX`]; levels smaller than 8 px
    /// are skipped.
    pub levels: u8,
    /// The finest level solved (0 = full resolution).
    pub finest_level: u8,
    /// Most solves per level above the finest.
    pub iterations: u8,
    /// Most solves on the finest level.
    pub final_iterations: u8,
    /// Fraction of the full-resolution level's 32×8-pixel blocks solved when it is the
    /// finest: those whose level-1 gradient energy is highest (1 = every pixel).
    pub fine_fraction: f32,
    /// Gaussian smoothing σ in pixels (thesis Algorithm 1 step 1).
    pub sigma: f32,
    /// Radius r of the grayscale opening ((2r+1)² square) that removes bright specks —
    /// marine snow — from the coarse pyramid levels (0 = off).
    pub despeckle: u8,
    /// Top-hat level τ in gray levels: a pixel more than τ above the despeckle opening
    /// is a bright speck (snow) and is left out of the full-resolution solve with its
    /// neighbourhood (0 = keep them).
    pub speck_level: u8,
    /// Robust weight scale c in gray levels (0 = plain least squares).
    pub robust_scale: f32,
    /// Raw gray level at or above which a pixel counts as saturated (256 = none).
    pub saturation: u16,
    /// Smallest reciprocal condition number of the equilibrated normal matrix.
    pub min_rcond: f32,
    /// Smallest mean gradient energy (gray levels/px)² of the used pixels.
    pub min_energy: f32,
    /// Largest predicted uncertainty of a corner's displacement, in pixels of the level
    /// solved: coarser levels above it are skipped, the finest gives no estimate.
    pub max_uncertainty: f32,
    /// Largest misfit after alignment, RMS(Gt) / RMS(|∇I|), in pixels: the residual
    /// expressed as a displacement. Aligned structure leaves a fraction of a pixel
    /// (sensor noise); two frames of unrelated noise leave about the smoothing scale.
    pub max_misfit: f32,
    /// A level stops when its increment moves no corner by more than this ·2^k px.
    pub tolerance: f32,
    /// Try the previous frame's motion as the starting point.
    pub warm_start: bool,
    /// Frames the last valid motion is carried through frames without an estimate.
    pub hold_frames: u8,
}

impl FlowParams {
    /// Defaults (see the module docs and `docs/motion.md` for how they were chosen).
    pub const DEFAULT: Self = Self {
        enabled: true,
        levels: 4,
        finest_level: 0,
        iterations: 4,
        final_iterations: 1,
        fine_fraction: FINE_FRACTION,
        sigma: 1.2,
        despeckle: 2,
        speck_level: 60,
        robust_scale: 6.0,
        saturation: 250,
        min_rcond: 1e-3,
        min_energy: 0.001,
        max_uncertainty: 0.5,
        max_misfit: 1.0,
        tolerance: 0.06,
        warm_start: true,
        hold_frames: 2,
    };

    /// The thesis's estimate: one level, one solve, plain least squares, no mask.
    pub const THESIS: Self = Self {
        levels: 1,
        finest_level: 0,
        iterations: 1,
        final_iterations: 1,
        fine_fraction: 1.0,
        despeckle: 0,
        speck_level: 0,
        robust_scale: 0.0,
        saturation: 256,
        warm_start: false,
        ..Self::DEFAULT
    };
}

impl Default for FlowParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl Tunable for FlowParams {
    const SECTION: &'static str = "flow";
    const FIELDS: &'static [FieldInfo] = &[
        field(
            "enabled",
            "estimate the camera motion at all (0/1)",
            0.0,
            1.0,
            true,
        ),
        field(
            "levels",
            "pyramid levels (1 = thesis single scale); each halves the size",
            1.0,
            LEVELS_MAX as f64,
            true,
        ),
        field(
            "finest_level",
            "finest pyramid level solved (0 = full resolution)",
            0.0,
            (LEVELS_MAX - 1) as f64,
            true,
        ),
        field(
            "iterations",
            "most warp-and-solve steps per level above the finest",
            1.0,
            20.0,
            true,
        ),
        field(
            "final_iterations",
            "most warp-and-solve steps on the finest level",
            1.0,
            20.0,
            true,
        ),
        field(
            "fine_fraction",
            "fraction of the full-resolution blocks solved, highest gradient first (1 = all)",
            0.0,
            1.0,
            false,
        ),
        field(
            "sigma",
            "Gaussian smoothing sigma before derivatives (px)",
            0.5,
            2.0,
            false,
        ),
        field(
            "despeckle",
            "radius of the opening that removes snow from the coarse levels (0 = off)",
            0.0,
            DESPECKLE_MAX as f64,
            true,
        ),
        field(
            "speck_level",
            "top-hat gray levels above which a pixel is snow, left out at full resolution (0 = keep)",
            0.0,
            255.0,
            true,
        ),
        field(
            "robust_scale",
            "residual scale of the robust weight, gray levels (0 = least squares)",
            0.0,
            255.0,
            false,
        ),
        field(
            "saturation",
            "raw gray level counted as saturated, excluded with its neighbours (256 = none)",
            1.0,
            256.0,
            true,
        ),
        field(
            "min_rcond",
            "smallest reciprocal condition number of the equilibrated system",
            0.0,
            1.0,
            false,
        ),
        field(
            "min_energy",
            "smallest mean gradient energy of used pixels, (gray levels/px)^2",
            0.0,
            1e6,
            false,
        ),
        field(
            "max_uncertainty",
            "largest predicted corner uncertainty, px of the level solved (else skipped / no estimate)",
            0.0,
            1e6,
            false,
        ),
        field(
            "max_misfit",
            "largest residual after alignment expressed as a displacement, px (else no estimate)",
            0.0,
            1e6,
            false,
        ),
        field(
            "tolerance",
            "a level stops when an update moves no corner more than this (px, times 2^level)",
            0.0,
            10.0,
            false,
        ),
        field(
            "warm_start",
            "try the previous frame's motion as the starting point (0/1)",
            0.0,
            1.0,
            true,
        ),
        field(
            "hold_frames",
            "frames the last valid motion is carried without an estimate, then identity",
            0.0,
            255.0,
            true,
        ),
    ];

    fn get(&self, name: &str) -> Option<f64> {
        Some(match name {
            "enabled" => self.enabled as u8 as f64,
            "levels" => self.levels as f64,
            "finest_level" => self.finest_level as f64,
            "iterations" => self.iterations as f64,
            "final_iterations" => self.final_iterations as f64,
            "fine_fraction" => self.fine_fraction as f64,
            "sigma" => self.sigma as f64,
            "despeckle" => self.despeckle as f64,
            "speck_level" => self.speck_level as f64,
            "robust_scale" => self.robust_scale as f64,
            "saturation" => self.saturation as f64,
            "min_rcond" => self.min_rcond as f64,
            "min_energy" => self.min_energy as f64,
            "max_uncertainty" => self.max_uncertainty as f64,
            "max_misfit" => self.max_misfit as f64,
            "tolerance" => self.tolerance as f64,
            "warm_start" => self.warm_start as u8 as f64,
            "hold_frames" => self.hold_frames as f64,
            _ => return None,
        })
    }

    fn set_unchecked(&mut self, name: &str, value: f64) {
        match name {
            "enabled" => self.enabled = value != 0.0,
            "levels" => self.levels = value as u8,
            "finest_level" => self.finest_level = value as u8,
            "iterations" => self.iterations = value as u8,
            "final_iterations" => self.final_iterations = value as u8,
            "fine_fraction" => self.fine_fraction = value as f32,
            "sigma" => self.sigma = value as f32,
            "despeckle" => self.despeckle = value as u8,
            "speck_level" => self.speck_level = value as u8,
            "robust_scale" => self.robust_scale = value as f32,
            "saturation" => self.saturation = value as u16,
            "min_rcond" => self.min_rcond = value as f32,
            "min_energy" => self.min_energy = value as f32,
            "max_uncertainty" => self.max_uncertainty = value as f32,
            "max_misfit" => self.max_misfit = value as f32,
            "tolerance" => self.tolerance = value as f32,
            "warm_start" => self.warm_start = value != 0.0,
            "hold_frames" => self.hold_frames = value as u8,
            _ => {}
        }
    }

    fn validate_rules(&self) -> Result<(), ParamError> {
        if self.finest_level >= self.levels {
            return Err(ParamError::Inconsistent {
                field: "finest_level",
                rule: "finest_level must be below levels",
            });
        }
        Ok(())
    }
}

/// Why a frame has no motion estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum NoMotion {
    /// The estimate exists (`Motion::valid` is true).
    None,
    /// There is no previous frame (first frame, or after a size change).
    NoPrevious,
    /// Not enough texture: blank, constant or saturated frames.
    Blank,
    /// The normal equations are singular or ill-conditioned (e.g. a single straight edge).
    IllConditioned,
    /// The solution was not finite.
    NonFinite,
    /// The estimator is switched off (`flow.enabled = 0`).
    Unavailable,
    /// The iterations left the plausible range of frame-to-frame motion (area change
    /// outside 0.7..1.4, rotation or shear beyond ~17°, or a shift beyond a quarter of
    /// the frame).
    Diverged,
    /// The frames differ in size, are smaller than 8x8, or the scratch is too small.
    BadInput,
    /// The data determine the motion too loosely: the predicted uncertainty of a frame
    /// corner's displacement exceeds `max_uncertainty`, or the residual left after
    /// alignment exceeds `max_misfit` (faint texture at noise level, unrelated frames).
    Uncertain,
}

impl core::fmt::Display for NoMotion {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            NoMotion::None => "motion estimated",
            NoMotion::NoPrevious => "no previous frame",
            NoMotion::Blank => "not enough texture (blank, constant or saturated frame)",
            NoMotion::IllConditioned => {
                "ill-conditioned motion equations (e.g. a single straight edge)"
            }
            NoMotion::NonFinite => "motion estimate not finite",
            NoMotion::Unavailable => "motion estimation switched off",
            NoMotion::Diverged => "motion estimate left the plausible range",
            NoMotion::BadInput => "frame sizes differ, frames below 8x8, or scratch too small",
            NoMotion::Uncertain => "motion too loosely determined (faint texture at noise level)",
        })
    }
}

impl core::error::Error for NoMotion {}

/// One frame's motion estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Map from the previous frame's working coordinates to the current frame's. When
    /// `valid` is false this is the motion the pipeline carries instead (the last valid
    /// one for up to `hold_frames` frames, then the identity).
    pub map: Affine,
    /// Whether `map` was estimated on this frame.
    pub valid: bool,
    /// Why not, when `valid` is false.
    pub reason: NoMotion,
}

impl Motion {
    /// No estimate, identity carried.
    pub const NONE: Self = Self {
        map: Affine::IDENTITY,
        valid: false,
        reason: NoMotion::NoPrevious,
    };
}

/// The thesis's six flow parameters (eq. 2.1), in pixels of the working frame with
/// coordinates relative to its centre: the displacement v(x, y) that takes a point of
/// the *current* frame back to the previous one.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ThesisParams {
    /// x translation vx0 (px).
    pub vx0: f32,
    /// y translation vy0 (px).
    pub vy0: f32,
    /// Dilation d.
    pub d: f32,
    /// Rotation r.
    pub r: f32,
    /// Skew along the primary axis s1.
    pub s1: f32,
    /// Skew along the secondary axis s2.
    pub s2: f32,
}

impl ThesisParams {
    /// The flow (vx, vy) at centred coordinates (x, y), eq. 2.1.
    pub fn flow_at(&self, x: f32, y: f32) -> (f32, f32) {
        (
            self.vx0 + (self.d + self.s1) * x + (self.s2 - self.r) * y,
            self.vy0 + (self.s2 + self.r) * x + (self.d - self.s1) * y,
        )
    }

    /// The current → previous map X ↦ X + v(X − c) in absolute pixel coordinates, for
    /// the centre c = (`cx`, `cy`).
    pub fn cur_to_prev(&self, cx: f32, cy: f32) -> Affine {
        let a11 = 1.0 + self.d + self.s1;
        let a12 = self.s2 - self.r;
        let a21 = self.s2 + self.r;
        let a22 = 1.0 + self.d - self.s1;
        Affine {
            a11,
            a12,
            a21,
            a22,
            tx: self.vx0 + cx - (a11 * cx + a12 * cy),
            ty: self.vy0 + cy - (a21 * cx + a22 * cy),
        }
    }

    /// The previous → current map: the inverse of [`cur_to_prev`](Self::cur_to_prev)
    /// (`None` if singular).
    ///
    /// ```
    /// use snowline_core::flow::ThesisParams;
    /// // the current frame's content sits 2 px right of the previous frame's: v = −2
    /// let f = ThesisParams { vx0: -2.0, ..Default::default() };
    /// let m = f.prev_to_cur(169.5, 92.0).unwrap();
    /// assert_eq!(m.apply(10.0, 20.0), (12.0, 20.0));
    /// ```
    pub fn prev_to_cur(&self, cx: f32, cy: f32) -> Option<Affine> {
        self.cur_to_prev(cx, cy).inverse()
    }

    /// The parameters of a current → previous map, centre c = (`cx`, `cy`).
    pub fn from_cur_to_prev(m: &Affine, cx: f32, cy: f32) -> Self {
        let (l11, l12, l21, l22) = (m.a11 - 1.0, m.a12, m.a21, m.a22 - 1.0);
        let (px, py) = m.apply(cx, cy);
        Self {
            vx0: px - cx,
            vy0: py - cy,
            d: 0.5 * (l11 + l22),
            r: 0.5 * (l21 - l12),
            s1: 0.5 * (l11 - l22),
            s2: 0.5 * (l12 + l21),
        }
    }
}

/// Details of the last estimate, for diagnostics and reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowReport {
    /// The estimate in the thesis's parameters (current → previous, centred).
    pub thesis: ThesisParams,
    /// Reciprocal condition number of the finest level's last system.
    pub rcond: f32,
    /// Mean gradient energy of its used pixels, (gray levels/px)².
    pub energy: f32,
    /// Fraction of its interior pixels used, weighted by the robust weight.
    pub used: f32,
    /// Root-mean-square weighted residual Gt of its pixels (gray levels).
    pub residual: f32,
    /// Predicted standard deviation of a frame corner's displacement from that system,
    /// in pixels of the working frame: √(Jᵀ N⁻¹ J)·residual at the worst corner.
    pub uncertainty: f32,
    /// Systems solved in all.
    pub solves: u32,
    /// Whether the previous motion was used as the starting point.
    pub warm_started: bool,
    /// Whether the previous frame's pyramid came from the cache
    /// ([`Flow::estimate_cached`]) instead of being built again.
    pub cached_previous: bool,
    /// Outcome.
    pub reason: NoMotion,
}

impl FlowReport {
    /// Nothing estimated yet.
    pub const EMPTY: Self = Self {
        thesis: ThesisParams {
            vx0: 0.0,
            vy0: 0.0,
            d: 0.0,
            r: 0.0,
            s1: 0.0,
            s2: 0.0,
        },
        rcond: 0.0,
        energy: 0.0,
        used: 0.0,
        residual: 0.0,
        uncertainty: 0.0,
        solves: 0,
        warm_started: false,
        cached_previous: false,
        reason: NoMotion::NoPrevious,
    };
}

/// `u16` values of the pyramid cache ([`Flow::estimate_cached`]) for a `w`×`h` frame:
/// a key (the frame size and the settings the halves depend on), the current frame's
/// halves of every pyramid level (taint bits included), and the frame itself, two bytes
/// per value, to recognise it when it comes back as the previous one.
pub const fn cache_len(w: usize, h: usize) -> usize {
    KEY_LEN + pyramid::Layout::new(w, h).ring + (w * h).div_ceil(2)
}

/// `u16` values of the cache's key.
const KEY_LEN: usize = 8;

/// What the pyramid cache holds: the frame size and every setting its halves depend on.
/// It is stored in the cache itself, beside the frame's bytes, so the cache describes
/// its own content whoever wrote it.
#[derive(Debug, Clone, Copy)]
struct CacheKey {
    w: u32,
    h: u32,
    sigma: u32,
    saturation: Option<u8>,
    /// Level 0 was built from the frames (not skipped for a coarser finest level).
    level0: bool,
    /// Level 1 is the despeckled one, with this opening radius (0: reduced from level 0).
    despeckle: u8,
    /// Speck marks on level 0 (0: none).
    speck_level: u8,
    /// Levels built (1..=LEVELS_MAX).
    levels: u8,
}

impl CacheKey {
    /// The key as stored. An all-zero cache reads as a 0x0 frame, which no call has.
    fn encode(&self) -> [u16; KEY_LEN] {
        let lo = |v: u32| v as u16;
        let hi = |v: u32| (v >> 16) as u16;
        [
            lo(self.w),
            hi(self.w),
            lo(self.h),
            hi(self.h),
            lo(self.sigma),
            hi(self.sigma),
            self.saturation.map_or(0x100, u16::from),
            self.level0 as u16
                | (self.despeckle as u16) << 1
                | (self.levels as u16) << 4
                | (self.speck_level as u16) << 8,
        ]
    }
}

/// `u32` scratch words the estimator needs for a `w`×`h` frame: the five pyramid
/// planes (two pixels per word), six rows of row buffers and the block selections of
/// levels 0 and 1.
pub const fn scratch_words(w: usize, h: usize) -> usize {
    pyramid::Layout::new(w, h).total
}

/// `u8` scratch bytes the estimator needs for a `w`×`h` frame: the despeckle rings at the
/// largest radius (the smoothing's taint rows, `4w + 2h`, are fewer), plus the two padded
/// rows of the min/max filter. With at least `4w + 2h` but fewer than this, the estimate
/// runs without the despeckled levels or with the slower direct min/max filter (same
/// result).
pub const fn scratch_bytes(w: usize, h: usize) -> usize {
    let a = 2 * w + 2 * h + pyramid::hfilter_bytes(w);
    let b = pyramid::open_bytes(w, DESPECKLE_MAX) + pyramid::hfilter_bytes(w);
    if a > b {
        a
    } else {
        b
    }
}

/// The phases of one [`Flow::estimate`], in order, as [`Flow::estimate_probed`] reports
/// them (an estimate refused at once reports none).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlowPhase {
    /// Level 0 is smoothed (both frames; only when level 0 is solved or level 1 is
    /// reduced from it).
    Smoothed,
    /// Level 1 is built (despeckled from the frames, or reduced from level 0).
    Level1Built,
    /// The pyramid is built (the coarser levels reduced).
    Pyramid,
    /// The starting point is chosen (identity or the warm start, two passes on the top
    /// level) and the full-resolution blocks are selected.
    Start,
    /// Pyramid level `k`'s iterations (passes and solves) are done.
    Level(u8),
}

/// The estimator's persistent state (small; frames live in the pipeline).
#[derive(Debug, Clone)]
pub struct Flow {
    /// The last valid previous → current motion.
    last_good: Affine,
    /// Frames since it was estimated (0: on the previous frame; `u32::MAX`: never).
    since_good: u32,
    /// Frame size of the last call.
    size: (usize, usize),
    /// A caller's guess for the next frame's motion (previous → current).
    prior: Option<Affine>,
    report: FlowReport,
}

impl Default for Flow {
    fn default() -> Self {
        Self::new()
    }
}

/// The clamped, derived configuration of one call.
#[derive(Debug, Clone, Copy)]
struct Config {
    levels: usize,
    finest: usize,
    iterations: usize,
    final_iterations: usize,
    fine_fraction: f32,
    sigma: f32,
    despeckle: usize,
    speck_level: u8,
    inv_c2: f32,
    saturation: Option<u8>,
    min_rcond: f32,
    min_energy: f32,
    max_uncertainty: f32,
    max_misfit: f32,
    tolerance: f32,
}

impl Config {
    fn of(p: &FlowParams) -> Self {
        let levels = (p.levels as usize).clamp(1, LEVELS_MAX);
        let c = p.robust_scale;
        Self {
            levels,
            finest: (p.finest_level as usize).min(levels - 1),
            iterations: (p.iterations as usize).clamp(1, 20),
            final_iterations: (p.final_iterations as usize).clamp(1, 20),
            fine_fraction: math::clamp(p.fine_fraction, 0.0, 1.0),
            sigma: math::clamp(p.sigma, 0.5, 2.0),
            despeckle: (p.despeckle as usize).min(DESPECKLE_MAX),
            speck_level: p.speck_level,
            inv_c2: if c > 0.0 && c.is_finite() {
                1.0 / (c * c)
            } else {
                0.0
            },
            saturation: (p.saturation <= 255).then_some(p.saturation as u8),
            min_rcond: math::clamp(p.min_rcond, 0.0, 1.0),
            min_energy: math::clamp(p.min_energy, 0.0, 1e6),
            max_uncertainty: math::clamp(p.max_uncertainty, 0.0, 1e6),
            max_misfit: math::clamp(p.max_misfit, 0.0, 1e6),
            tolerance: math::clamp(p.tolerance, 0.0, 10.0),
        }
    }
}

/// `a ≥ b`, false when either is NaN (so a NaN never passes a check).
#[inline]
fn ge(a: f32, b: f32) -> bool {
    a >= b
}

/// Smallest usable pyramid level side.
const MIN_SIDE: usize = 8;

impl Flow {
    /// Fresh state.
    pub const fn new() -> Self {
        Self {
            last_good: Affine::IDENTITY,
            since_good: u32::MAX,
            size: (0, 0),
            prior: None,
            report: FlowReport::EMPTY,
        }
    }

    /// Offers a guess of the next frame's previous → current motion (e.g. from the
    /// vehicle's odometry or thruster commands, the thesis's future work). The next
    /// [`estimate`](Self::estimate) starts from it instead of the last motion when it
    /// fits the coarsest level better than the identity; it is used once.
    pub fn set_prior(&mut self, map: Affine) {
        self.prior = map.is_finite().then_some(map);
    }

    /// Details of the last call's estimate.
    pub fn report(&self) -> &FlowReport {
        &self.report
    }

    /// Estimates the motion from `prev` to `cur` (same size), using `words` (at least
    /// [`scratch_words`]) and `bytes` (at least [`scratch_bytes`]) as scratch.
    ///
    /// Bounded work: at most `levels × iterations` passes over pyramid levels.
    ///
    /// ```
    /// use snowline_core::flow::{scratch_words, Flow, FlowParams};
    /// use snowline_core::image::ImageView;
    /// let (w, h) = (64, 48);
    /// // a smooth pattern, and the same pattern 1.5 px further right
    /// let pat = |x: f32, y: f32| 128.0 + 60.0 * (0.3 * x).sin() * (0.25 * y + 1.0).cos();
    /// let a: Vec<u8> = (0..w * h).map(|i| pat((i % w) as f32, (i / w) as f32) as u8).collect();
    /// let b: Vec<u8> = (0..w * h).map(|i| pat((i % w) as f32 - 1.5, (i / w) as f32) as u8).collect();
    /// let mut words = vec![0u32; scratch_words(w, h)];
    /// let mut bytes = vec![0u8; w * h];
    /// let mut flow = Flow::new();
    /// let m = flow.estimate(
    ///     ImageView::new(&a, w, h).unwrap(),
    ///     ImageView::new(&b, w, h).unwrap(),
    ///     &FlowParams::DEFAULT,
    ///     &mut words,
    ///     &mut bytes,
    /// );
    /// assert!(m.valid);
    /// assert!((m.map.tx - 1.5).abs() < 0.1 && m.map.ty.abs() < 0.1);
    /// ```
    pub fn estimate(
        &mut self,
        prev: ImageView<'_, u8>,
        cur: ImageView<'_, u8>,
        params: &FlowParams,
        words: &mut [u32],
        bytes: &mut [u8],
    ) -> Motion {
        self.estimate_probed(prev, cur, params, words, bytes, |_| {})
    }

    /// [`Flow::estimate`] with `probe` called after each phase of the estimate (see
    /// [`FlowPhase`]): a profiler's hook (the Cortex-M7 firmware reads its instruction
    /// clock there). `estimate` is this with an empty closure.
    pub fn estimate_probed<F: FnMut(FlowPhase)>(
        &mut self,
        prev: ImageView<'_, u8>,
        cur: ImageView<'_, u8>,
        params: &FlowParams,
        words: &mut [u32],
        bytes: &mut [u8],
        probe: F,
    ) -> Motion {
        self.run(prev, cur, params, words, bytes, None, probe)
    }

    /// [`Flow::estimate`] for a stream of frames: `cache` (at least [`cache_len`]
    /// values; shorter means no cache) keeps the current frame's pyramid halves, and
    /// when the next call's `prev` is that frame, byte for byte, with the same settings,
    /// its halves are taken from there instead of built again. The result is the same
    /// bits as [`Flow::estimate`]'s (`FlowReport::cached_previous` says which way it
    /// went); the previous frame's half of the pyramid is about a fifth of an estimate's
    /// instructions.
    ///
    /// The check is exact: the cache holds a copy of the frame and a key of the settings
    /// it was built with, and compares them with `prev` and this call's settings, so a
    /// caller that passes any other frame, or shares the buffer between estimators, only
    /// loses the saving. Nothing but this function should write the buffer.
    pub fn estimate_cached(
        &mut self,
        prev: ImageView<'_, u8>,
        cur: ImageView<'_, u8>,
        params: &FlowParams,
        words: &mut [u32],
        bytes: &mut [u8],
        cache: &mut [u16],
    ) -> Motion {
        self.run(prev, cur, params, words, bytes, Some(cache), |_| {})
    }

    #[allow(clippy::too_many_arguments)]
    fn run<F: FnMut(FlowPhase)>(
        &mut self,
        prev: ImageView<'_, u8>,
        cur: ImageView<'_, u8>,
        params: &FlowParams,
        words: &mut [u32],
        bytes: &mut [u8],
        cache: Option<&mut [u16]>,
        mut probe: F,
    ) -> Motion {
        let size = (cur.width(), cur.height());
        if size != self.size {
            self.since_good = u32::MAX;
            self.size = size;
        }
        let warm = match self.prior.take() {
            Some(p) => p.inverse(),
            None => (params.warm_start && self.since_good == 0)
                .then(|| self.last_good.inverse())
                .flatten(),
        };
        let result = if params.enabled {
            estimate_with(
                prev,
                cur,
                &Config::of(params),
                warm,
                words,
                bytes,
                cache,
                &mut probe,
            )
        } else {
            Err((NoMotion::Unavailable, FlowReport::EMPTY))
        };
        match result {
            Ok((map, report)) => {
                self.report = report;
                self.last_good = map;
                self.since_good = 0;
                Motion {
                    map,
                    valid: true,
                    reason: NoMotion::None,
                }
            }
            Err((reason, report)) => {
                self.report = FlowReport { reason, ..report };
                self.since_good = self.since_good.saturating_add(1);
                let map = if self.since_good <= params.hold_frames as u32 {
                    self.last_good
                } else {
                    Affine::IDENTITY
                };
                Motion {
                    map,
                    valid: false,
                    reason,
                }
            }
        }
    }
}

/// The thesis's one-step estimate (Algorithm 1) between `prev` and `cur`: one solve at
/// full resolution, plain least squares, no saturation mask; σ and the checks
/// (`min_rcond`, `min_energy`, `max_uncertainty`, `max_misfit`) from `params`. Returns the six parameters, the previous → current map
/// and the diagnostics.
pub fn one_step(
    prev: ImageView<'_, u8>,
    cur: ImageView<'_, u8>,
    params: &FlowParams,
    words: &mut [u32],
    bytes: &mut [u8],
) -> Result<(ThesisParams, Affine, FlowReport), NoMotion> {
    let cfg = Config::of(&FlowParams {
        sigma: params.sigma,
        min_rcond: params.min_rcond,
        min_energy: params.min_energy,
        max_uncertainty: params.max_uncertainty,
        max_misfit: params.max_misfit,
        ..FlowParams::THESIS
    });
    match estimate_with(prev, cur, &cfg, None, words, bytes, None, &mut |_| {}) {
        Ok((map, report)) => Ok((report.thesis, map, report)),
        Err((reason, _)) => Err(reason),
    }
}

type Outcome = Result<(Affine, FlowReport), (NoMotion, FlowReport)>;

/// Bytes `a` packed two per value (little-endian), equal to `packed`.
fn same_frame(a: &[u8], packed: &[u16]) -> bool {
    let Some(packed) = packed.get(..a.len().div_ceil(2)) else {
        return false;
    };
    // 64 bytes at a time without an early exit inside (vectorises), then the rest
    const C: usize = 64;
    let (bytes, words) = (a.chunks_exact(C), packed.chunks_exact(C / 2));
    let (br, wr) = (bytes.remainder(), words.remainder());
    for (b, q) in bytes.zip(words) {
        let diff = b.chunks_exact(2).zip(q).fold(0u16, |d, (p, &q)| {
            d | (u16::from_le_bytes([p[0], p[1]]) ^ q)
        });
        if diff != 0 {
            return false;
        }
    }
    br.chunks(2)
        .zip(wr)
        .all(|(p, &q)| u16::from_le_bytes([p[0], p.get(1).copied().unwrap_or(0)]) == q)
}

/// Writes the bytes of `a` two per value into `packed` (an odd last byte alone).
fn pack_frame(a: &[u8], packed: &mut [u16]) {
    let pairs = a.chunks_exact(2);
    let (n, last) = (pairs.len(), pairs.remainder().first().copied());
    for (q, p) in packed.iter_mut().zip(pairs) {
        *q = u16::from_le_bytes([p[0], p[1]]);
    }
    if let (Some(b), Some(q)) = (last, packed.get_mut(n)) {
        *q = b as u16;
    }
}

/// What one solve did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    /// Updated the estimate; keep iterating this level.
    Continue,
    /// Updated it by less than the tolerance: go to the next level.
    Converged,
    /// No usable system: keep the estimate, go to the next level (final if finest).
    Fail(NoMotion),
}

/// W restricted to level k: same linear part, translation / 2^k.
fn at_level(w: &Affine, k: usize) -> Affine {
    let s = 1.0 / (1u32 << k) as f32;
    Affine {
        tx: w.tx * s,
        ty: w.ty * s,
        ..*w
    }
}

/// The increment B (current → resampled previous) of a level-k solution, as a map of
/// level-0 pixel coordinates.
fn increment(f: &[f32; 6], k: usize, fr: &lk::Frame) -> Affine {
    let n = fr.norm;
    let t = ThesisParams {
        vx0: f[0],
        vy0: f[1],
        d: f[2] / n,
        r: f[3] / n,
        s1: f[4] / n,
        s2: f[5] / n,
    };
    let b = t.cur_to_prev(fr.cx, fr.cy);
    let s = (1u32 << k) as f32;
    Affine {
        tx: b.tx * s,
        ty: b.ty * s,
        ..b
    }
}

/// Longest step (corner displacement, in pixels of the level) one solve may take.
const MAX_STEP: f32 = 2.0;

/// I + s·(b − I): the step `b` shortened by the factor `s`.
fn shorten(b: &Affine, s: f32) -> Affine {
    Affine {
        a11: 1.0 + s * (b.a11 - 1.0),
        a12: s * b.a12,
        a21: s * b.a21,
        a22: 1.0 + s * (b.a22 - 1.0),
        tx: s * b.tx,
        ty: s * b.ty,
    }
}

/// Largest corner displacement of `b` on a w×h frame.
fn corner_motion(b: &Affine, w: f32, h: f32) -> f32 {
    let mut m = 0f32;
    for (x, y) in [
        (0.0, 0.0),
        (w - 1.0, 0.0),
        (0.0, h - 1.0),
        (w - 1.0, h - 1.0),
    ] {
        let (u, v) = b.apply(x, y);
        m = m.max(math::hypot(u - x, v - y));
    }
    if m.is_finite() {
        m
    } else {
        f32::INFINITY
    }
}

/// Checks a final current → previous map and inverts it.
fn finish(w_map: &Affine, width: usize, height: usize) -> Result<Affine, NoMotion> {
    if !w_map.is_finite() {
        return Err(NoMotion::NonFinite);
    }
    // plausible frame-to-frame motion: area change within 0.7..1.4, rotation or shear
    // under ~17°, the centre moved by less than a quarter of the frame
    let det = w_map.det();
    let (cx, cy) = (0.5 * (width as f32 - 1.0), 0.5 * (height as f32 - 1.0));
    let (px, py) = w_map.apply(cx, cy);
    let shift = math::hypot(px - cx, py - cy);
    let skew = math::abs(w_map.a12).max(math::abs(w_map.a21));
    if !(0.7..=1.4).contains(&det) || !ge(0.3, skew) || !ge(0.25 * width.max(height) as f32, shift)
    {
        return Err(NoMotion::Diverged);
    }
    w_map.inverse().ok_or(NoMotion::NonFinite)
}

/// Fewest blocks a level needs for its solve to use a selection of them.
const MIN_BLOCKS: usize = 32;

/// The blocks level `k` solves (`select`), scored on level k + 1; `None`: all pixels.
fn choose_blocks<'a>(
    k: usize,
    finest: usize,
    levels: usize,
    fraction: f32,
    layout: &pyramid::Layout,
    planes: &[u32],
    region: &'a mut [u32],
) -> Option<&'a [u32]> {
    let (w0, h0) = layout.dims[k];
    let (spans, bands) = select::grid(w0, h0);
    // small levels stay dense: their pass is cheap, and a budget of a few blocks is too
    // coarse (64x48 frames have six; 340x185 has 132 on level 0 and 36 on level 1)
    if finest > k
        || levels <= k + 1
        || !ge(1.0, fraction)
        || fraction >= 1.0
        || spans * bands < MIN_BLOCKS
    {
        return None;
    }
    let (lw1, lh1) = layout.dims[k + 1];
    let l1 = planes.get(layout.offset[k + 1]..layout.offset[k + 1] + lw1 * lh1)?;
    select::select(l1, lw1, lh1, w0, h0, fraction, region).map(|(m, _)| m)
}

#[allow(clippy::too_many_arguments)]
fn estimate_with<F: FnMut(FlowPhase)>(
    prev: ImageView<'_, u8>,
    cur: ImageView<'_, u8>,
    cfg: &Config,
    warm: Option<Affine>,
    words: &mut [u32],
    bytes: &mut [u8],
    cache: Option<&mut [u16]>,
    probe: &mut F,
) -> Outcome {
    let mut report = FlowReport::EMPTY;
    let (w, h) = (cur.width(), cur.height());
    let layout = pyramid::Layout::new(w, h);
    if prev.width() != w
        || prev.height() != h
        || w < MIN_SIDE
        || h < MIN_SIDE
        || words.len() < layout.total
        || bytes.len() < 4 * w + 2 * h
    {
        return Err((NoMotion::BadInput, report));
    }
    let (planes, rest) = words[..layout.total].split_at_mut(layout.ring);
    let (ring, sel_words) = rest.split_at_mut(layout.blocks - layout.ring);
    // 1. pyramid: level 0 (if solved) from the frames; level 1 from the despeckled frames
    //    when asked (and the byte scratch holds the rings), else from level 0
    let usable = |k: usize| layout.dims[k].0 >= MIN_SIDE && layout.dims[k].1 >= MIN_SIDE;
    let mut levels = 1;
    while levels < cfg.levels && usable(levels) {
        levels += 1;
    }
    let finest = cfg.finest.min(levels - 1);
    let despeckle =
        levels > 1 && cfg.despeckle > 0 && bytes.len() >= pyramid::open_bytes(w, cfg.despeckle);
    let level0 = finest == 0 || !despeckle;
    // snow specks taint the full-resolution plane when it is solved
    let specks_marked = despeckle && finest == 0 && cfg.speck_level > 0;
    // sizes fit u32 (a pyramid this large would not fit any scratch); the radius is at
    // most DESPECKLE_MAX (3 bits), the levels at most LEVELS_MAX (4 bits)
    let key = CacheKey {
        levels: levels as u8,
        w: w as u32,
        h: h as u32,
        sigma: cfg.sigma.to_bits(),
        saturation: cfg.saturation,
        level0,
        despeckle: if despeckle { cfg.despeckle as u8 } else { 0 },
        speck_level: if specks_marked { cfg.speck_level } else { 0 },
    };
    // the plane words each frame's pyramid occupies: level 0 when it is built, and the
    // levels above it, which lie one after another
    let upper = layout.offset[1]..layout.offset.get(levels).copied().unwrap_or(layout.ring);
    let built = [(0..if level0 { w * h } else { 0 }), upper];
    // the cache: its key, every level's halves (as in the planes), the frame
    let cache = cache.and_then(|c| c.get_mut(..cache_len(w, h)));
    let hit = cache.as_deref().is_some_and(|c| {
        let (stored, c) = c.split_at(KEY_LEN);
        stored == key.encode() && same_frame(prev.data(), &c[layout.ring..])
    });
    let halves = if hit {
        let c = cache.as_deref().map_or(&[][..], |c| &c[KEY_LEN..]);
        for r in built.clone() {
            for (p, &v) in planes[r.clone()].iter_mut().zip(&c[r]) {
                *p = v as u32;
            }
        }
        report.cached_previous = true;
        pyramid::Halves::CurrentOnly
    } else {
        pyramid::Halves::Both
    };
    if level0 {
        let kernel = pyramid::Kernel::gaussian(cfg.sigma);
        pyramid::smooth_level0(
            prev.data(),
            cur.data(),
            w,
            h,
            &kernel,
            cfg.saturation,
            &mut planes[..w * h],
            ring,
            bytes,
            halves,
        );
        probe(FlowPhase::Smoothed);
    }
    for k in 1..levels {
        let (lw, lh) = layout.dims[k];
        let (sw, sh) = layout.dims[k - 1];
        let (lo, hi) = planes.split_at_mut(layout.offset[k]);
        let dst = &mut hi[..lw * lh];
        if k == 1 && despeckle {
            let specks = specks_marked.then(|| {
                let reach = pyramid::Kernel::gaussian(cfg.sigma).radius + 1;
                (&mut lo[..w * h], cfg.speck_level, reach)
            });
            pyramid::opened_level1(
                prev.data(),
                cur.data(),
                w,
                h,
                cfg.despeckle,
                cfg.saturation,
                dst,
                bytes,
                specks,
                halves,
            );
        } else {
            let src = &lo[layout.offset[k - 1]..layout.offset[k - 1] + sw * sh];
            pyramid::reduce_halves(src, sw, sh, dst, ring, halves);
        }
        if k == 1 {
            probe(FlowPhase::Level1Built);
        }
    }
    // keep the current frame's halves for the next call, with the key that says what
    // they are
    if let Some(c) = cache {
        let (stored, c) = c.split_at_mut(KEY_LEN);
        stored.copy_from_slice(&key.encode());
        let (halves, cf) = c.split_at_mut(layout.ring);
        for r in built {
            for (v, &p) in halves[r.clone()].iter_mut().zip(&planes[r]) {
                *v = (p >> 16) as u16;
            }
        }
        pack_frame(cur.data(), cf);
    }
    probe(FlowPhase::Pyramid);
    // without a saturation level or speck marks no pixel is tainted
    let tainted = cfg.saturation.is_some() || specks_marked;
    let plane = |k: usize| {
        let (lw, lh) = layout.dims[k];
        (
            &planes[layout.offset[k]..layout.offset[k] + lw * lh],
            lw,
            lh,
        )
    };
    // 2. starting point: the identity, or the previous motion if it fits better
    let mut wmap = Affine::IDENTITY;
    if let Some(guess) = warm {
        let top = levels - 1;
        let (pl, lw, lh) = plane(top);
        let fr = lk::Frame::of(lw, lh);
        let a = lk::pass(pl, lw, lh, None, &fr, 0.0, tainted, ring);
        let b = lk::pass(
            pl,
            lw,
            lh,
            Some(&at_level(&guess, top)),
            &fr,
            0.0,
            tainted,
            ring,
        );
        let mean = |m: &lk::Moments| {
            if m.weight > 0.0 {
                m.residual / m.weight
            } else {
                f32::INFINITY
            }
        };
        if mean(&b) < mean(&a) {
            wmap = guess;
            report.warm_started = true;
        }
    }
    // the full-resolution solve's blocks, chosen on level 1 (despeckled when asked)
    let (sel0, sel1) = sel_words.split_at_mut(select::words(w, h));
    let fraction = cfg.fine_fraction;
    let blocks = [
        choose_blocks(0, finest, levels, fraction, &layout, planes, sel0),
        choose_blocks(1, finest, levels, fraction, &layout, planes, sel1),
    ];
    probe(FlowPhase::Start);
    // 3. coarse to fine
    let mut robust = report.warm_started;
    let mut last = Step::Fail(NoMotion::Blank);
    let mut last_system = None;
    for k in (finest..levels).rev() {
        let (pl, lw, lh) = plane(k);
        let fr = lk::Frame::of(lw, lh);
        let interior = ((lw - 2) * (lh - 2)) as f32;
        // too few usable pixels to fit six parameters reliably
        let min_used = 64.0f32.min(0.05 * interior);
        let iterations = if k == finest {
            cfg.final_iterations
        } else {
            cfg.iterations
        };
        let level_start = wmap;
        for it in 0..iterations {
            let wk = at_level(&wmap, k);
            let warp = (wk != Affine::IDENTITY).then_some(&wk);
            // annealed scale: 4c, 2c, then c, so that scene pixels still misaligned by
            // the coarser level's error are not taken for outliers
            let anneal = [1.0 / 16.0, 1.0 / 4.0, 1.0][it.min(2)];
            let inv_c2 = if robust { cfg.inv_c2 * anneal } else { 0.0 };
            let m = match blocks.get(k).copied().flatten() {
                Some(masks) => lk::pass_blocks(
                    pl,
                    lw,
                    lh,
                    warp,
                    &fr,
                    inv_c2,
                    tainted,
                    ring,
                    masks,
                    select::span(lw),
                ),
                _ => lk::pass(pl, lw, lh, warp, &fr, inv_c2, tainted, ring),
            };
            let (n, rhs) = m.normal_equations();
            // the report's conditioning figure is the last system's (after the levels)
            last_system = Some(n);
            report.uncertainty = (1u32 << k) as f32
                * solve::corner_sigma(&n, lw as f32 / fr.norm, lh as f32 / fr.norm)
                * math::sqrt(m.residual / m.weight.max(1.0));
            report.energy = m.energy();
            report.used = m.weight / interior;
            report.residual = if m.weight > 0.0 {
                math::sqrt(m.residual / m.weight)
            } else {
                0.0
            };
            last = if !ge(m.weight, min_used) || !ge(report.energy, cfg.min_energy) {
                Step::Fail(NoMotion::Blank)
            } else if !solve::rcond_at_least(&n, cfg.min_rcond) {
                // the gate without the eigenvalues where it can (the same answer)
                Step::Fail(NoMotion::IllConditioned)
            } else if !ge(
                cfg.max_uncertainty * (1u32 << k) as f32 * if it == 0 { 4.0 } else { 1.0 },
                report.uncertainty,
            ) {
                // the first solve of a level may still be misaligned (residuals inflate
                // the estimate); after a step, a level that stays this uncertain is
                // undone: its data cannot tell the motion
                wmap = level_start;
                Step::Fail(NoMotion::Uncertain)
            } else {
                match solve::solve6(n, rhs).map(|f| increment(&f, k, &fr)) {
                    None => Step::Fail(NoMotion::IllConditioned),
                    Some(b) if !b.is_finite() => Step::Fail(NoMotion::NonFinite),
                    Some(b) => {
                        report.solves += 1;
                        // trust region: one linearisation holds for about a pixel of
                        // its level; a longer step is shortened to MAX_STEP level pixels
                        let scale = (1u32 << k) as f32;
                        let moved = corner_motion(&b, w as f32, h as f32);
                        let b = if moved > MAX_STEP * scale {
                            shorten(&b, MAX_STEP * scale / moved)
                        } else {
                            b
                        };
                        wmap = wmap.compose(&b);
                        robust = true;
                        if moved <= cfg.tolerance * scale {
                            Step::Converged
                        } else {
                            Step::Continue
                        }
                    }
                }
            };
            if last != Step::Continue {
                break;
            }
        }
        probe(FlowPhase::Level(k as u8));
    }
    if let Some(n) = last_system {
        report.rcond = solve::rcond(&n);
    }
    let last = match last {
        // the last system must pin the motion down (a first solve may pass at 4×)
        Step::Continue | Step::Converged
            if !ge(
                cfg.max_uncertainty * (1u32 << finest) as f32,
                report.uncertainty,
            ) =>
        {
            Err(NoMotion::Uncertain)
        }
        // and leave a residual that aligned structure leaves, not one that unrelated
        // noise leaves
        Step::Continue | Step::Converged
            if !ge(
                cfg.max_misfit * math::sqrt(report.energy),
                report.residual * (1u32 << finest) as f32,
            ) =>
        {
            Err(NoMotion::Uncertain)
        }
        Step::Continue | Step::Converged => Ok(()),
        Step::Fail(e) => Err(e),
    };
    report.thesis =
        ThesisParams::from_cur_to_prev(&wmap, 0.5 * (w as f32 - 1.0), 0.5 * (h as f32 - 1.0));
    match last.and_then(|()| finish(&wmap, w, h)) {
        Ok(map) => {
            report.reason = NoMotion::None;
            Ok((map, report))
        }
        Err(e) => Err((e, report)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_buf::TestBuf;

    const W: usize = 96;
    const H: usize = 72;

    /// A smooth random-looking texture: a sum of sinusoids and Gaussian blobs.
    fn texture(x: f32, y: f32) -> f32 {
        let mut v = 110.0
            + 35.0 * math::sin(0.23 * x + 0.11 * y)
            + 25.0 * math::cos(0.07 * x - 0.19 * y + 1.0)
            + 15.0 * math::sin(0.41 * x + 0.37 * y + 2.0);
        for k in 0..12 {
            let (bx, by) = ((k * 37 % 97) as f32, (k * 53 % 71) as f32);
            let d2 = (x - bx) * (x - bx) + (y - by) * (y - by);
            v += 40.0 * math::exp(-d2 / 30.0) * if k % 2 == 0 { 1.0 } else { -1.0 };
        }
        v
    }

    /// Renders `scene` in the previous frame and through `m` (previous → current) in
    /// the current one.
    fn pair(scene: impl Fn(f32, f32) -> f32, m: &Affine) -> (TestBuf<u8>, TestBuf<u8>) {
        let inv = m.inverse().unwrap();
        let mut a = TestBuf::new(0u8, W * H);
        let mut b = TestBuf::new(0u8, W * H);
        for y in 0..H {
            for x in 0..W {
                let (xf, yf) = (x as f32, y as f32);
                a[y * W + x] = math::clamp(math::round(scene(xf, yf)), 0.0, 255.0) as u8;
                let (sx, sy) = inv.apply(xf, yf);
                b[y * W + x] = math::clamp(math::round(scene(sx, sy)), 0.0, 255.0) as u8;
            }
        }
        (a, b)
    }

    /// The textured pair under `truth` with level 0 smoothed (σ = 1, saturation 200) into
    /// the scratch words' planes: the set-up of the passes' naive-reference tests.
    fn smoothed_texture_pair(truth: &Affine) -> TestBuf<u32> {
        let (a, b) = pair(texture, truth);
        let (mut words, mut bytes) = scratch();
        let (planes, ring) = words.split_at_mut(pyramid::Layout::new(W, H).ring);
        pyramid::smooth_level0(
            &a,
            &b,
            W,
            H,
            &pyramid::Kernel::gaussian(1.0),
            Some(200),
            &mut planes[..W * H],
            ring,
            &mut bytes,
            pyramid::Halves::Both,
        );
        words
    }

    fn v(p: &[u8]) -> ImageView<'_, u8> {
        ImageView::new(p, W, H).unwrap()
    }

    fn scratch() -> (TestBuf<u32>, TestBuf<u8>) {
        (TestBuf::new(0, scratch_words(W, H)), TestBuf::new(0, W * H))
    }

    fn estimate(a: &[u8], b: &[u8], p: &FlowParams) -> (Motion, FlowReport) {
        let (mut words, mut bytes) = scratch();
        let mut f = Flow::new();
        let m = f.estimate(
            ImageView::new(a, W, H).unwrap(),
            ImageView::new(b, W, H).unwrap(),
            p,
            &mut words,
            &mut bytes,
        );
        (m, *f.report())
    }

    fn rotation_zoom(deg: f32, zoom: f32, tx: f32, ty: f32) -> Affine {
        let (s, c) = math::sin_cos(deg.to_radians());
        let k = 1.0 + zoom;
        let (cx, cy) = (0.5 * (W as f32 - 1.0), 0.5 * (H as f32 - 1.0));
        let (a11, a12, a21, a22) = (k * c, -k * s, k * s, k * c);
        Affine {
            a11,
            a12,
            a21,
            a22,
            tx: cx - (a11 * cx + a12 * cy) + tx,
            ty: cy - (a21 * cx + a22 * cy) + ty,
        }
    }

    #[test]
    fn one_step_sign_matches_known_translation() {
        // the current frame shows the scene 0.6 px further right and 0.4 px higher
        let truth = Affine::translation(0.6, -0.4);
        let (a, b) = pair(texture, &truth);
        let (mut words, mut bytes) = scratch();
        let (f, map, _) = one_step(
            ImageView::new(&a, W, H).unwrap(),
            ImageView::new(&b, W, H).unwrap(),
            &FlowParams::DEFAULT,
            &mut words,
            &mut bytes,
        )
        .unwrap();
        // thesis parameters: current → previous, so the opposite sign
        assert!(
            math::abs(f.vx0 + 0.6) < 0.05 && math::abs(f.vy0 - 0.4) < 0.05,
            "{f:?}"
        );
        // the reported map: previous → current
        assert!(
            math::abs(map.tx - 0.6) < 0.05 && math::abs(map.ty + 0.4) < 0.05,
            "{map:?}"
        );
    }

    #[test]
    fn refined_estimate_recovers_fast_rotation_zoom_and_shift() {
        let truth = rotation_zoom(4.0, 0.04, 6.0, -4.0);
        let (a, b) = pair(texture, &truth);
        let (m, r) = estimate(&a, &b, &FlowParams::DEFAULT);
        assert!(m.valid, "{r:?}");
        let err = m.map.mean_endpoint_error(&truth, W as f32, H as f32);
        assert!(err < 0.1, "endpoint error {err}: {:?}", m.map);
        // the thesis's single step cannot follow this
        let (m1, _) = estimate(&a, &b, &FlowParams::THESIS);
        assert!(m1.map.mean_endpoint_error(&truth, W as f32, H as f32) > 5.0 * err);
    }

    #[test]
    fn thesis_configuration_equals_one_step() {
        let truth = rotation_zoom(0.3, 0.005, 0.4, 0.2);
        let (a, b) = pair(texture, &truth);
        let (m, r) = estimate(&a, &b, &FlowParams::THESIS);
        let (mut words, mut bytes) = scratch();
        let (f, map, _) = one_step(
            ImageView::new(&a, W, H).unwrap(),
            ImageView::new(&b, W, H).unwrap(),
            &FlowParams::DEFAULT,
            &mut words,
            &mut bytes,
        )
        .unwrap();
        assert_eq!(m.map, map);
        assert_eq!(r.thesis, f);
        assert_eq!(r.solves, 1);
    }

    #[test]
    fn thesis_params_convert_both_ways() {
        let t = ThesisParams {
            vx0: 1.5,
            vy0: -2.0,
            d: 0.01,
            r: -0.02,
            s1: 0.003,
            s2: 0.004,
        };
        let (cx, cy) = (50.0, 30.0);
        let m = t.cur_to_prev(cx, cy);
        // the map moves each point by the flow of eq. 2.1
        let (x, y) = (70.0, 10.0);
        let (vx, vy) = t.flow_at(x - cx, y - cy);
        let (px, py) = m.apply(x, y);
        assert!(math::abs(px - (x + vx)) < 1e-4 && math::abs(py - (y + vy)) < 1e-4);
        let back = ThesisParams::from_cur_to_prev(&m, cx, cy);
        for (u, v) in [
            (back.vx0, t.vx0),
            (back.vy0, t.vy0),
            (back.d, t.d),
            (back.r, t.r),
            (back.s1, t.s1),
            (back.s2, t.s2),
        ] {
            assert!(math::abs(u - v) < 1e-5, "{back:?}");
        }
        let p2c = t.prev_to_cur(cx, cy).unwrap();
        assert!(
            p2c.compose(&m)
                .mean_endpoint_error(&Affine::IDENTITY, 100.0, 60.0)
                < 1e-4
        );
    }

    #[test]
    fn blank_and_constant_frames_give_no_estimate() {
        for v in [0u8, 117, 255] {
            let a = TestBuf::new(v, W * H);
            for p in [FlowParams::DEFAULT, FlowParams::THESIS] {
                let (m, _) = estimate(&a, &a, &p);
                assert!(!m.valid);
                assert_eq!(m.reason, NoMotion::Blank, "value {v}");
                assert!(m.map.is_finite());
            }
        }
    }

    #[test]
    fn single_straight_edge_is_ill_conditioned() {
        // a step edge at 30°, shifted along its normal: the aperture problem
        let edge = |x: f32, y: f32| {
            let d = (x - 48.0) * math::sin(0.52) - (y - 36.0) * math::cos(0.52);
            if d > 0.0 {
                160.0
            } else {
                40.0
            }
        };
        let (a, b) = pair(edge, &Affine::translation(0.5, 0.3));
        for p in [FlowParams::DEFAULT, FlowParams::THESIS] {
            let (m, r) = estimate(&a, &b, &p);
            assert!(!m.valid, "{r:?}");
            assert_eq!(m.reason, NoMotion::IllConditioned, "{r:?}");
            assert!(m.map.is_finite());
        }
    }

    #[test]
    fn noisy_single_edge_and_noise_alone_give_no_estimate() {
        // sensor noise gives the edge's direction some texture, but not a motion
        let mut seed = 12345u32;
        let mut noise = move || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            ((seed >> 16) % 7) as f32 - 3.0
        };
        let edge = |x: f32, y: f32| {
            let d = (x - 48.0) * math::sin(1.1) - (y - 36.0) * math::cos(1.1);
            40.0 + 120.0 / (1.0 + math::exp(-2.0 * d))
        };
        let (mut a, mut b) = pair(edge, &Affine::translation(0.8, -0.5));
        for v in a.iter_mut().chain(b.iter_mut()) {
            *v = math::clamp(*v as f32 + noise(), 0.0, 255.0) as u8;
        }
        let (m, r) = estimate(&a, &b, &FlowParams::DEFAULT);
        assert!(!m.valid, "{r:?}");
        assert!(
            matches!(m.reason, NoMotion::IllConditioned | NoMotion::Uncertain),
            "{r:?}"
        );
        // independent noise in two otherwise flat frames
        let mut a = TestBuf::new(0u8, W * H);
        let mut b = TestBuf::new(0u8, W * H);
        for v in a.iter_mut().chain(b.iter_mut()) {
            *v = (100.0 + noise()) as u8;
        }
        let (m, r) = estimate(&a, &b, &FlowParams::DEFAULT);
        assert!(!m.valid && m.map.is_finite(), "{r:?}");
    }

    #[test]
    fn non_finite_map_is_rejected() {
        let mut bad = Affine::IDENTITY;
        bad.tx = f32::NAN;
        assert_eq!(finish(&bad, W, H), Err(NoMotion::NonFinite));
        bad.tx = 0.0;
        bad.a11 = 5.0;
        assert_eq!(finish(&bad, W, H), Err(NoMotion::Diverged));
        assert!(finish(&Affine::translation(3.0, 1.0), W, H).is_ok());
    }

    #[test]
    fn fully_saturated_frames_have_no_usable_pixels() {
        let truth = Affine::translation(1.0, 0.0);
        let (mut a, mut b) = pair(texture, &truth);
        for v in a.iter_mut().chain(b.iter_mut()) {
            *v = (*v).max(250);
        }
        let (m, _) = estimate(&a, &b, &FlowParams::DEFAULT);
        assert_eq!(m.reason, NoMotion::Blank);
    }

    #[test]
    fn invalid_frame_carries_last_motion_then_identity() {
        let truth = Affine::translation(1.2, -0.7);
        let (a, b) = pair(texture, &truth);
        let blank = TestBuf::new(90u8, W * H);
        let (mut words, mut bytes) = scratch();
        let p = FlowParams {
            hold_frames: 2,
            ..FlowParams::DEFAULT
        };
        let mut f = Flow::new();
        let good = f.estimate(v(&a), v(&b), &p, &mut words, &mut bytes);
        assert!(good.valid);
        for k in 0..4 {
            let m = f.estimate(v(&blank), v(&blank), &p, &mut words, &mut bytes);
            assert!(!m.valid);
            if k < 2 {
                assert_eq!(m.map, good.map, "frame {k} carries the last motion");
            } else {
                assert_eq!(m.map, Affine::IDENTITY, "frame {k} falls back to identity");
            }
        }
    }

    #[test]
    fn warm_start_follows_steady_fast_motion() {
        let truth = Affine::translation(7.0, 4.5);
        let (a, b) = pair(texture, &truth);
        let (mut words, mut bytes) = scratch();
        let mut f = Flow::new();
        let p = FlowParams::DEFAULT;
        let m1 = f.estimate(v(&a), v(&b), &p, &mut words, &mut bytes);
        assert!(m1.valid, "{:?}", f.report());
        let m2 = f.estimate(v(&a), v(&b), &p, &mut words, &mut bytes);
        assert!(f.report().warm_started, "{:?}", f.report());
        for m in [m1, m2] {
            assert!(m.valid && m.map.mean_endpoint_error(&truth, W as f32, H as f32) < 0.1);
        }
    }

    /// Frame `k` of a stream: the texture turned, zoomed and shifted a little more on
    /// every frame, with bright specks (snow, for the speck marks) and a saturated patch
    /// (for the taint of levels 0 and 1) that move independently of it.
    fn stream_frame(k: usize) -> TestBuf<u8> {
        let kf = k as f32;
        let m = rotation_zoom(0.4 * kf, 0.004 * kf, 1.3 * kf, -0.8 * kf);
        let inv = m.inverse().unwrap();
        let mut a = TestBuf::new(0u8, W * H);
        for y in 0..H {
            for x in 0..W {
                let (sx, sy) = inv.apply(x as f32, y as f32);
                a[y * W + x] = math::clamp(math::round(texture(sx, sy)), 0.0, 255.0) as u8;
            }
        }
        for s in 0..9 {
            let (x, y) = ((s * 31 + k * 17) % (W - 2), (s * 23 + k * 11) % (H - 2));
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                a[(y + dy) * W + x + dx] = 235;
            }
        }
        // wider than the opening: level 1 keeps it (and its taint)
        let (px, py) = ((k * 7) % (W - 8), (k * 5) % (H - 8));
        for dy in 0..7 {
            for dx in 0..7 {
                a[(py + dy) * W + px + dx] = 255;
            }
        }
        a
    }

    /// Every bit of a motion and a report but `cached_previous`.
    fn outcome_bits(m: &Motion, r: &FlowReport) -> [u32; 22] {
        let t = &r.thesis;
        let a = &m.map;
        [
            a.a11.to_bits(),
            a.a12.to_bits(),
            a.a21.to_bits(),
            a.a22.to_bits(),
            a.tx.to_bits(),
            a.ty.to_bits(),
            m.valid as u32,
            m.reason as u32,
            t.vx0.to_bits(),
            t.vy0.to_bits(),
            t.d.to_bits(),
            t.r.to_bits(),
            t.s1.to_bits(),
            t.s2.to_bits(),
            r.rcond.to_bits(),
            r.energy.to_bits(),
            r.used.to_bits(),
            r.residual.to_bits(),
            r.uncertainty.to_bits(),
            r.solves,
            r.warm_started as u32,
            r.reason as u32,
        ]
    }

    #[test]
    fn the_pyramid_cache_gives_the_same_bits_and_is_used_only_for_the_last_frame() {
        let frames: [TestBuf<u8>; 11] = core::array::from_fn(stream_frame);
        let p = FlowParams::DEFAULT;
        let coarse = FlowParams {
            finest_level: 1,
            ..p
        };
        let plain = FlowParams {
            despeckle: 0,
            saturation: 256,
            ..p
        };
        // (previous, current, settings, whether the cache holds the previous frame)
        let calls = [
            (0, 1, p, false),
            (1, 2, p, true),
            (2, 3, p, true),
            (3, 4, coarse, false), // other settings: other halves
            (4, 5, coarse, true),
            (5, 6, plain, false),
            (6, 7, plain, true),
            (2, 8, p, false), // not the last frame
            (8, 9, p, true),
            (9, 9, p, true), // the same frame twice
            (9, 10, p, true),
        ];
        assert!(p.despeckle > 0 && p.speck_level > 0 && p.saturation < 256);
        let (mut words, mut bytes) = scratch();
        let (mut words2, mut bytes2) = scratch();
        let mut cache = TestBuf::new(0u16, cache_len(W, H));
        let (mut plain_flow, mut cached_flow, mut short_flow) =
            (Flow::new(), Flow::new(), Flow::new());
        let mut short = TestBuf::new(0u16, cache_len(W, H) - 1);
        for (i, &(a, b, params, hit)) in calls.iter().enumerate() {
            let (va, vb) = (v(&frames[a]), v(&frames[b]));
            let m0 = plain_flow.estimate(va, vb, &params, &mut words, &mut bytes);
            let r0 = *plain_flow.report();
            let m1 =
                cached_flow.estimate_cached(va, vb, &params, &mut words2, &mut bytes2, &mut cache);
            let r1 = *cached_flow.report();
            assert_eq!(outcome_bits(&m0, &r0), outcome_bits(&m1, &r1), "call {i}");
            assert_eq!(r1.cached_previous, hit, "call {i}");
            assert!(m0.valid, "call {i}: {r0:?}");
            let m2 =
                short_flow.estimate_cached(va, vb, &params, &mut words2, &mut bytes2, &mut short);
            assert_eq!(
                outcome_bits(&m0, &r0),
                outcome_bits(&m2, short_flow.report())
            );
            assert!(!short_flow.report().cached_previous, "call {i}");
        }
        // the cache's copy of the frame is what decides: one byte changed, no hit
        let mut other = stream_frame(10);
        other[W * H / 2] ^= 1;
        cached_flow.estimate_cached(
            v(&other),
            v(&frames[0]),
            &p,
            &mut words2,
            &mut bytes2,
            &mut cache,
        );
        assert!(!cached_flow.report().cached_previous);
        // a failed call writes nothing, so the cache still holds frame 0 (the last
        // current frame), and says so
        let mut tiny = TestBuf::new(0u32, 10);
        let failed = cached_flow.estimate_cached(
            v(&frames[1]),
            v(&frames[2]),
            &p,
            &mut tiny,
            &mut bytes2,
            &mut cache,
        );
        assert_eq!(failed.reason, NoMotion::BadInput);
        let cold = FlowParams {
            warm_start: false,
            ..p
        };
        let m1 = cached_flow.estimate_cached(
            v(&frames[0]),
            v(&frames[3]),
            &cold,
            &mut words2,
            &mut bytes2,
            &mut cache,
        );
        assert!(cached_flow.report().cached_previous);
        let (m0, r0) = estimate(&frames[0], &frames[3], &cold);
        assert_eq!(
            outcome_bits(&m0, &r0),
            outcome_bits(&m1, cached_flow.report())
        );
        assert!(m1.valid);
    }

    #[test]
    fn a_cache_shared_by_two_estimators_with_other_settings_describes_itself() {
        // one buffer, two estimators with different pyramid settings, the same frames:
        // each must see that the other's halves are not its own
        let frames: [TestBuf<u8>; 6] = core::array::from_fn(stream_frame);
        let p = FlowParams::DEFAULT;
        let q = FlowParams { despeckle: 1, ..p };
        let (mut words, mut bytes) = scratch();
        let mut cache = TestBuf::new(0u16, cache_len(W, H));
        let (mut a, mut b) = (Flow::new(), Flow::new());
        let (mut pa, mut pb) = (Flow::new(), Flow::new());
        for k in 0..5 {
            let (x, y) = (v(&frames[k]), v(&frames[k + 1]));
            let ma = a.estimate_cached(x, y, &p, &mut words, &mut bytes, &mut cache);
            let hit_a = a.report().cached_previous;
            let mb = b.estimate_cached(x, y, &q, &mut words, &mut bytes, &mut cache);
            let hit_b = b.report().cached_previous;
            assert_eq!(
                ma,
                pa.estimate(x, y, &p, &mut words, &mut bytes),
                "frame {k}"
            );
            assert_eq!(
                mb,
                pb.estimate(x, y, &q, &mut words, &mut bytes),
                "frame {k}"
            );
            // a finds b's halves of frame k (other settings); b finds a's of frame k + 1
            assert!(!hit_a && !hit_b, "frame {k}");
        }
    }

    #[test]
    fn mismatched_sizes_and_short_scratch_are_bad_input() {
        let a = TestBuf::new(0u8, W * H);
        let mut words = TestBuf::new(0u32, 10);
        let mut bytes = TestBuf::new(0u8, W * H);
        let mut f = Flow::new();
        let m = f.estimate(
            ImageView::new(&a, W, H).unwrap(),
            ImageView::new(&a, W, H).unwrap(),
            &FlowParams::DEFAULT,
            &mut words,
            &mut bytes,
        );
        assert_eq!(m.reason, NoMotion::BadInput);
        let mut words = TestBuf::new(0u32, scratch_words(W, H));
        let m = f.estimate(
            ImageView::new(&a, W, H).unwrap(),
            ImageView::new(&a[..W * (H - 1)], W, H - 1).unwrap(),
            &FlowParams::DEFAULT,
            &mut words,
            &mut bytes,
        );
        assert_eq!(m.reason, NoMotion::BadInput);
    }

    #[test]
    fn disabled_estimator_reports_unavailable() {
        let (a, b) = pair(texture, &Affine::translation(1.0, 0.0));
        let p = FlowParams {
            enabled: false,
            ..FlowParams::DEFAULT
        };
        let (m, _) = estimate(&a, &b, &p);
        assert_eq!((m.valid, m.reason), (false, NoMotion::Unavailable));
    }

    #[test]
    fn scratch_fits_three_halves_words_per_pixel_for_presets() {
        for (w, h) in [(340, 185), (384, 288), (64, 48)] {
            assert!(scratch_words(w, h) <= 3 * w * h / 2, "{w}x{h}");
            assert!(scratch_bytes(w, h) <= w * h);
        }
    }

    #[test]
    fn params_table_round_trips_and_checks_levels() {
        let mut p = FlowParams::DEFAULT;
        assert!(p.validate().is_ok());
        for f in FlowParams::FIELDS {
            let v = p.get(f.name).unwrap();
            p.set(f.name, v).unwrap();
        }
        assert_eq!(p, FlowParams::DEFAULT);
        // the table names every field: copying THESIS field by field through it gives THESIS
        let mut q = FlowParams::DEFAULT;
        for f in FlowParams::FIELDS {
            q.set(f.name, FlowParams::THESIS.get(f.name).unwrap())
                .unwrap();
        }
        assert_eq!(q, FlowParams::THESIS);
        p.set("levels", 2.0).unwrap();
        p.set("finest_level", 2.0).unwrap();
        assert!(matches!(
            p.validate(),
            Err(ParamError::Inconsistent {
                field: "finest_level",
                ..
            })
        ));
        assert!(FlowParams::THESIS.validate().is_ok());
    }

    #[test]
    fn pass_matches_naive_reference_with_and_without_warp() {
        let truth = rotation_zoom(2.0, 0.02, 3.0, -2.0);
        let mut words = smoothed_texture_pair(&truth);
        let (planes, ring) = words.split_at_mut(pyramid::Layout::new(W, H).ring);
        let fr = lk::Frame::of(W, H);
        let warp = truth.inverse().unwrap();
        for (warp, inv_c2) in [(None, 0.0), (Some(&warp), 0.0), (Some(&warp), 1.0 / 144.0)] {
            let m = lk::pass(&planes[..W * H], W, H, warp, &fr, inv_c2, true, ring);
            let (n, rhs) = m.normal_equations();
            let (n0, rhs0) = lk::naive_pass(&planes[..W * H], W, H, warp, &fr, inv_c2);
            let scale = n0[0][0].max(n0[1][1]);
            for i in 0..6 {
                for j in 0..6 {
                    let d = (n[i][j] as f64 - n0[i][j]).abs();
                    assert!(d < 1e-4 * scale, "N[{i}][{j}] {} vs {}", n[i][j], n0[i][j]);
                }
                let bscale = rhs0.iter().map(|v| v.abs()).fold(1.0, f64::max);
                assert!((rhs[i] as f64 - rhs0[i]).abs() < 1e-4 * bscale, "b[{i}]");
            }
        }
    }

    #[test]
    fn block_pass_matches_naive_reference_on_the_selected_pixels() {
        let truth = rotation_zoom(2.0, 0.02, 3.0, -2.0);
        let mut words = smoothed_texture_pair(&truth);
        let (planes, ring) = words.split_at_mut(pyramid::Layout::new(W, H).ring);
        let fr = lk::Frame::of(W, H);
        let warp = truth.inverse().unwrap();
        let span = select::span(W);
        let (spans, bands) = select::grid(W, H);
        // every block, none, and a scattered third of them (runs of one and two spans)
        for pattern in [u64::MAX, 0, 0b1011_0010_0101] {
            let mut masks = [0u32; 32];
            for band in 0..bands {
                let m = (pattern >> (band % 4)) & ((1u64 << spans) - 1);
                masks[2 * band] = m as u32;
                masks[2 * band + 1] = (m >> 32) as u32;
            }
            let masks = &masks[..2 * bands];
            let keep = |x: usize, y: usize| {
                let (bb, j) = ((y - 1) / lk::BLOCK_ROWS, x / span);
                bb < bands && (masks[2 * bb + j / 32] >> (j % 32)) & 1 == 1
            };
            for (warp, inv_c2) in [(None, 0.0), (Some(&warp), 1.0 / 144.0)] {
                let m = lk::pass_blocks(
                    &planes[..W * H],
                    W,
                    H,
                    warp,
                    &fr,
                    inv_c2,
                    true,
                    ring,
                    masks,
                    span,
                );
                let (n, rhs) = m.normal_equations();
                let (n0, rhs0) =
                    lk::naive_pass_where(&planes[..W * H], W, H, warp, &fr, inv_c2, keep);
                let scale = n0[0][0].max(n0[1][1]).max(1.0);
                for i in 0..6 {
                    for j in 0..6 {
                        let d = (n[i][j] as f64 - n0[i][j]).abs();
                        assert!(d < 1e-4 * scale, "N[{i}][{j}] {} vs {}", n[i][j], n0[i][j]);
                    }
                    let bscale = rhs0.iter().map(|v| v.abs()).fold(1.0, f64::max);
                    assert!((rhs[i] as f64 - rhs0[i]).abs() < 1e-4 * bscale, "b[{i}]");
                }
                if pattern == 0 {
                    assert_eq!(m.weight, 0.0);
                }
            }
        }
    }
}
