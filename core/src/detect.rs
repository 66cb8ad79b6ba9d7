//! The line detector: Canny → Hough segments → Gabor strength → detections (SPEC §3.5–6).
//!
//! STUB: the foundation only fixes the interface; the detector lands with the
//! line-detector issue. Until then no lines are detected.

use crate::geometry::Line;
use crate::image::ImageView;
use crate::param::{field, FieldInfo, Tunable};

/// Capacity of the per-frame detection list.
pub const D_MAX: usize = 64;

/// One detected line with its Gabor edge strength G (0..1 contrast scale).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Detection {
    /// The segment, oriented by the bright-side convention of [`crate::geometry`].
    pub line: Line,
    /// Gabor edge strength G.
    pub strength: f32,
}

/// The frame's detections.
pub type Detections = heapless::Vec<Detection, D_MAX>;

/// Detector configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectParams {
    /// Minimum Gabor strength of a detection (thesis γdetect).
    pub gamma_detect: f32,
}

impl DetectParams {
    /// Defaults.
    pub const DEFAULT: Self = Self { gamma_detect: 0.02 };
}

impl Default for DetectParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl Tunable for DetectParams {
    const SECTION: &'static str = "detect";
    const FIELDS: &'static [FieldInfo] = &[field(
        "gamma_detect",
        "minimum Gabor edge strength of a detection (contrast, 0..1)",
        0.0,
        1.0,
        false,
    )];
    fn get(&self, name: &str) -> Option<f64> {
        match name {
            "gamma_detect" => Some(self.gamma_detect as f64),
            _ => None,
        }
    }
    fn set_unchecked(&mut self, name: &str, value: f64) {
        if name == "gamma_detect" {
            self.gamma_detect = value as f32;
        }
    }
}

/// What the detector did on one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DetectCounters {
    /// Candidate segments evaluated.
    pub candidates: u32,
    /// Detections dropped because the list was full (weakest first).
    pub dropped: u32,
}

impl DetectCounters {
    /// All zero.
    pub const ZERO: Self = Self {
        candidates: 0,
        dropped: 0,
    };
}

/// `u32` scratch words the detector needs for a `w`×`h` frame.
pub const fn scratch_words(w: usize, h: usize) -> usize {
    w * h
}

/// Detects lines in `img` into `out` (cleared first).
pub fn detect(
    _img: ImageView<'_, u8>,
    _params: &DetectParams,
    _words: &mut [u32],
    _bytes: &mut [u8],
    out: &mut Detections,
) -> DetectCounters {
    out.clear();
    DetectCounters::default()
}
