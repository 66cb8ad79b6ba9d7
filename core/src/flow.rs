//! Global affine motion between consecutive working frames (SPEC §3.4, thesis
//! Algorithm 1, eqs. 2.1–2.4).
//!
//! STUB: the foundation only fixes the interface; the estimator lands with the motion
//! issue. Until then every frame reports "no estimate".

use crate::geometry::Affine;
use crate::image::ImageView;
use crate::param::{FieldInfo, Tunable};

/// Motion-estimation configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowParams {
    /// Placeholder until the estimator lands.
    pub enabled: bool,
}

impl FlowParams {
    /// Defaults.
    pub const DEFAULT: Self = Self { enabled: true };
}

impl Default for FlowParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl Tunable for FlowParams {
    const SECTION: &'static str = "flow";
    const FIELDS: &'static [FieldInfo] = &[];
    fn get(&self, _name: &str) -> Option<f64> {
        None
    }
    fn set_unchecked(&mut self, _name: &str, _value: f64) {}
}

/// Why a frame has no motion estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum NoMotion {
    /// The estimate exists (`Motion::valid` is true).
    None,
    /// There is no previous frame (first frame, or after a size change).
    NoPrevious,
    /// Not enough texture: blank or constant frames.
    Blank,
    /// The normal equations are singular or ill-conditioned (e.g. a single straight edge).
    IllConditioned,
    /// The solution was not finite.
    NonFinite,
    /// The estimator is not built in.
    Unavailable,
}

/// One frame's motion estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Map from the previous frame's working coordinates to the current frame's. When
    /// `valid` is false this is the motion the pipeline carries instead.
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

/// `u32` scratch words the estimator needs for a `w`×`h` frame.
pub const fn scratch_words(w: usize, h: usize) -> usize {
    w * h
}

/// The estimator's persistent state (small; frames live in the pipeline).
#[derive(Debug, Clone)]
pub struct Flow {
    last: Affine,
}

impl Default for Flow {
    fn default() -> Self {
        Self::new()
    }
}

impl Flow {
    /// Fresh state.
    pub const fn new() -> Self {
        Self {
            last: Affine::IDENTITY,
        }
    }

    /// Estimates the motion from `prev` to `cur`.
    pub fn estimate(
        &mut self,
        _prev: ImageView<'_, u8>,
        _cur: ImageView<'_, u8>,
        _params: &FlowParams,
        _words: &mut [u32],
        _bytes: &mut [u8],
    ) -> Motion {
        Motion {
            map: self.last,
            valid: false,
            reason: NoMotion::Unavailable,
        }
    }
}
