//! Many particle-filter trackers sharing the frame's motion (SPEC §3.8–9, thesis 3.2.7).
//!
//! STUB: the foundation fixes the interface; the trackers land with the tracking issue.

use crate::detect::Detection;
use crate::flow::Motion;
use crate::geometry::Line;
use crate::image::ImageView;
use crate::param::{field, FieldInfo, Tunable};

/// Tracker pool capacity `M`.
pub const M_MAX: usize = 32;
/// Particles per tracker `N`.
pub const N_PARTICLES: usize = 30;

/// One reported track.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Track {
    /// Stable id for the tracker's whole life.
    pub id: u32,
    /// The mean particle as a line.
    pub line: Line,
    /// Gabor strength of the mean line.
    pub strength: f32,
    /// Frames since the tracker was born.
    pub age: u32,
}

/// The frame's tracks.
pub type Tracks = heapless::Vec<Track, M_MAX>;

/// Tracker configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackParams {
    /// Minimum modified-Gabor strength for a track to survive (thesis γtrack).
    pub gamma_track: f32,
}

impl TrackParams {
    /// Defaults.
    pub const DEFAULT: Self = Self { gamma_track: 0.4 };
}

impl Default for TrackParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl Tunable for TrackParams {
    const SECTION: &'static str = "track";
    const FIELDS: &'static [FieldInfo] = &[field(
        "gamma_track",
        "minimum modified-Gabor strength for a track to survive (0..1)",
        0.0,
        1.0,
        false,
    )];
    fn get(&self, name: &str) -> Option<f64> {
        match name {
            "gamma_track" => Some(self.gamma_track as f64),
            _ => None,
        }
    }
    fn set_unchecked(&mut self, name: &str, value: f64) {
        if name == "gamma_track" {
            self.gamma_track = value as f32;
        }
    }
}

/// What the tracker pool did on one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TrackCounters {
    /// Trackers started.
    pub spawned: u32,
    /// Trackers removed for weak edges.
    pub removed: u32,
    /// Trackers merged into a similar one.
    pub merged: u32,
    /// Detections that could not start a tracker because the pool was full.
    pub pool_full: u32,
}

impl TrackCounters {
    /// All zero.
    pub const ZERO: Self = Self {
        spawned: 0,
        removed: 0,
        merged: 0,
        pool_full: 0,
    };
}

/// The pool of trackers.
pub struct TrackPool {
    next_id: u32,
}

impl Default for TrackPool {
    fn default() -> Self {
        Self::new()
    }
}

impl TrackPool {
    /// An empty pool.
    pub const fn new() -> Self {
        Self { next_id: 0 }
    }

    /// Removes every tracker.
    pub fn reset(&mut self) {
        self.next_id = 0;
    }

    /// One frame of tracking: writes the surviving tracks into `out`.
    pub fn step(
        &mut self,
        _img: ImageView<'_, u8>,
        _motion: &Motion,
        _detections: &[Detection],
        _params: &TrackParams,
        _seed: u64,
        out: &mut Tracks,
    ) -> TrackCounters {
        out.clear();
        TrackCounters::default()
    }
}
