//! Many particle-filter trackers sharing the frame's motion (SPEC §3.8–9, thesis §3.2.7,
//! Algorithm 7 lines 6–22).
//!
//! [`TrackPool`] holds up to [`M_MAX`] trackers, each a [`particle::Filter`] plus a stable
//! id, an age and its current mean line. [`TrackPool::step`] does one frame:
//!
//! 1. **Match.** Every tracker's last mean is carried by the frame's motion (the
//!    prediction). Each detection goes to the tracker whose prediction is most similar
//!    (signed [`similarity`], so the top and bottom edges of a bar never match each
//!    other), if S < `match_threshold`. A tracker matched by several detections uses the
//!    most similar one (thesis: "in the case of multiple matches, the best match is used").
//! 2. **Track.** Every tracker moves its particles by the motion, proposes with α around
//!    its matched detection (α = 0 without one), weights by the Gabor strength of each
//!    particle and resamples ([`particle`]).
//! 3. **Survive.** A tracker *passes* a frame when its mean's modified Gabor strength
//!    (Algorithm 5) is at least `gamma_track` and its mean's Gabor strength at least
//!    `min_strength` (a blank patch has no edge for the modified Gabor's ratio to
//!    measure); while it is unconfirmed its mean must also have stayed within
//!    `match_threshold` (similarity) of its prediction — a rigid edge moves with the
//!    frame, a tracker hopping between snow flakes does not. A tracker that fails is
//!    removed — unless it is *confirmed* (it passed its first `confirm` frames in a row)
//!    and has not failed on more than `patience` frames in a row: a confirmed edge may
//!    coast, unreported, through a short occlusion or a blanked-out stretch. Trackers
//!    whose mean leaves the frame are removed as well (`exited`).
//!    A tracker that passed is then **fitted to the image** ([`step_evidence`] along its
//!    mean line extended by `trim_extend` at both ends; unsupported stretches of at most
//!    `trim_gap` bridged): an end reaching more than `trim_gap` past the supported run
//!    that overlaps it most is cut back (an occluding member, the edge's end), an end
//!    short of it grows to it, particles alike. So a track does not span an occluder (the
//!    piece beyond gets its own detection's tracker) and fragments of one edge grow until
//!    they merge. `trim_contrast` = 0 turns this off.
//! 4. **Spawn.** Detections that matched no tracker start new trackers, strongest first,
//!    with particles drawn around the detection (eq. 3.4); a newborn then runs one
//!    filter step on the same frame with zero motion (Algorithm 7 line 9) and the
//!    survival test (a newborn is not confirmed, so it must pass at once).
//!    The pool holds at most `pool_size` trackers (`M`, a runtime parameter up to
//!    [`M_MAX`]; lowering it never kills a tracker, it only stops spawning until the pool
//!    has shrunk below it). **Full pool:** spawning happens after step 3 has freed the
//!    slots of this frame's dead trackers. A detection that still finds the pool full
//!    may *replace* the weakest unprotected tracker (`replace` = 1), if the detection's
//!    G × length exceeds that tracker's mean's G × length and the newborn passes its
//!    survival test (counted in [`TrackCounters::replaced`] and `spawned`); otherwise it
//!    is dropped and counted in [`TrackCounters::pool_full`]. *Protected* — never
//!    replaced — are trackers born this frame, trackers that passed this frame with a
//!    matched detection, and confirmed trackers that passed this frame and were matched
//!    within the last `stale_after` frames: an established, well-supported track keeps
//!    its id, and marine snow (short, and never confirmed) can only displace unconfirmed,
//!    coasting or stale trackers weaker than itself. Replaceable trackers are ranked by
//!    score, then the younger (higher id) first, so the choice does not depend on slots.
//!
//!    **Pieces beyond an occluder** (4b). Each confirmed tracker that passed looks along its
//!    line beyond both ends (`stub_beyond`, `stub_reach` px): a supported run at least
//!    `stub_length` long, beyond a stretch with no step that a visible track crosses (the
//!    occluder's edge), ending inside the probe (a short piece between two occluders or
//!    an occluder and the border, which the detector does not report), starts a *short*
//!    tracker in a free slot unless a tracker already covers it. A short tracker's lines
//!    may be as short as `stub_length`; a frame whose fit finds no run that long fails
//!    it; it is reported once confirmed. `stub_length` = 0 turns this off.
//! 5. **Merge.** Trackers are visited strongest first and each removes every weaker
//!    tracker whose mean is within `merge_threshold` of its own (thesis: "only the
//!    particle filter with the strongest mean edge strength is retained"). "Stronger"
//!    is ordered by: confirmed before unconfirmed (a newborn duplicate never replaces the
//!    established track of the same edge, so ids stay stable), then the mean's Gabor
//!    strength times its length (G is contrast per unit length; a short segment on a
//!    snow flake can out-score a long edge on G alone), then age, then lower id. The
//!    result does not depend on where trackers sit in the pool.
//! 6. **Join** (`join_gap` > 0; off by default). Two reported tracks that are collinear
//!    fragments of one edge, with the image showing the edge along the gap between them
//!    (at most `join_gap`), are reported as one line (`join_fragments`); the trackers
//!    are not changed.
//!
//! The frame's [`Tracks`] are the trackers that passed this frame (a coasting tracker is
//! alive but not reported), sorted by id, except those whose line lies wholly within
//! 3 px of the border or outside the frame, where the Gabor filter's taps only see the
//! clamped border (they live on, unreported). Ids count up from 0 from the pool's creation
//! or [`reset`](TrackPool::reset) and are never reused while their tracker lives.
//!
//! **Randomness.** Tracker `id` draws from its own stream,
//! [`particle::stream`]`(seed, id)`, created at its birth: results do not depend on the
//! order in which trackers are processed or on which slot they occupy. Changing `seed`
//! between frames affects trackers born afterwards.
//!
//! **Cost per frame**: at most `M_MAX·D_MAX` cheap similarity pre-tests (+ exact S for
//! the plausible pairs) for matching, `M_MAX²/2` for merging, and per tracker
//! `particles` coarse + 1 full Gabor strengths and one modified Gabor strength (reusing that full strength); everything else is
//! O(particles); at most `D_MAX` newborns (one filter step each) per frame, whether or
//! not the pool is full. The particles' likelihood uses the coarse Gabor filter sampled
//! on pixel columns ([`gabor::strength_coarse_axis`]: 48 taps of 2 pixel reads instead
//! of 96 taps of 4); the mean's strength and modified strength the full filter sampled
//! the same way ([`gabor::strength_axis`], [`gabor::modified_strength_axis_given`]).
//! With 32 trackers × 30 particles that is 960 coarse
//! and 32 full Gabor evaluations and 32 modified Gabor evaluations, whatever the image
//! contains. The fit reads at most [`STATIONS`]·4 pixels per tracker and one more full
//! Gabor strength when it moved an end. No allocation; the pool is `M_MAX`·540 + 4 bytes,
//! `const fn new()`.

use crate::detect::Detection;
use crate::flow::Motion;
use crate::gabor::{self, GaborParams};
use crate::geometry::{Affine, Line};
use crate::image::ImageView;
use crate::param::{field, FieldInfo, ParamError, Tunable};
use crate::particle::{self, Filter, FilterConfig, Particle, Spread};
use crate::similarity::similarity;
use crate::{detect, math};

/// Tracker pool capacity (the largest `pool_size`).
pub const M_MAX: usize = 48;
/// Particles per tracker `N` (capacity; the `particles` parameter may use fewer).
pub const N_PARTICLES: usize = particle::N_MAX;

/// One reported track.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Track {
    /// Stable id for the tracker's whole life.
    pub id: u32,
    /// The mean particle as a line (bright side on the right walking p1→p2).
    pub line: Line,
    /// Gabor strength of the mean line.
    pub strength: f32,
    /// Frames since the tracker was born (0 on its first frame).
    pub age: u32,
}

/// The frame's tracks.
pub type Tracks = heapless::Vec<Track, M_MAX>;

/// Tracker configuration (section `track`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackParams {
    /// Minimum modified-Gabor strength of a tracker's mean to pass a frame (γtrack).
    pub gamma_track: f32,
    /// Minimum Gabor strength of a tracker's mean to pass a frame.
    pub min_strength: f32,
    /// Fraction α of proposals drawn around the matched detection (eq. 3.5).
    pub alpha: f32,
    /// σ of the observation likelihood exp(−(1 − G)²/2σ²) (eq. 3.6), strength units.
    pub sigma_obs: f32,
    /// Random-walk σ of the centre, pixels (eq. 3.3).
    pub walk_pos: f32,
    /// Random-walk σ of the orientation, degrees.
    pub walk_theta: f32,
    /// Random-walk σ of the half-length, pixels.
    pub walk_len: f32,
    /// σ of the centre around a detection, pixels (eqs. 3.4, 3.5).
    pub det_pos: f32,
    /// σ of the orientation around a detection, degrees.
    pub det_theta: f32,
    /// σ of the half-length around a detection, pixels.
    pub det_len: f32,
    /// σ of a matched detection's length as a measurement of the track's, relative.
    pub det_len_obs: f32,
    /// A detection matches a tracker when S(prediction, detection) is below this (px).
    pub match_threshold: f32,
    /// Two trackers merge when S between their means is below this (px).
    pub merge_threshold: f32,
    /// Failing frames in a row a confirmed tracker survives.
    pub patience: u32,
    /// Passing frames that confirm a tracker.
    pub confirm: u32,
    /// Shortest line a particle may describe (pixels).
    pub min_length: f32,
    /// Particles per tracker (at most `N_PARTICLES`).
    pub particles: u32,
    /// Trackers the pool may hold, `M` (at most `M_MAX`).
    pub pool_size: u32,
    /// Full pool: 1 lets a stronger unmatched detection replace the weakest unprotected
    /// tracker, 0 drops it.
    pub replace: u32,
    /// Frames without a matched detection after which a confirmed tracker is no longer
    /// protected from replacement (0: confirmed trackers are never stale).
    pub stale_after: u32,
    /// Edge evidence: the local step (contrast, 0..1 like G) a stretch of a track's line
    /// needs to count as supported by the image; a track is trimmed to its supported
    /// run (0: no trimming).
    pub trim_contrast: f32,
    /// Longest unsupported stretch (px) that does not cut a track's line.
    pub trim_gap: f32,
    /// How far (px) beyond its ends a track's line is checked for edge evidence, and
    /// grown per frame where the image supports it (0: trim only).
    pub trim_extend: f32,
    /// Shortest supported run (px) beyond an occluder that starts a tracker of its own
    /// on a confirmed track's line, and the shortest line such a tracker may describe
    /// (0: no such trackers).
    pub stub_length: f32,
    /// How far (px) beyond a confirmed track's ends the image is searched for such a
    /// run (the occluder's width plus the run).
    pub stub_reach: f32,
    /// Longest gap (px) across which two reported collinear fragments of one edge are
    /// reported as one line, when the image shows the edge along the gap (0: off).
    pub join_gap: f32,
}

impl TrackParams {
    /// Defaults: the thesis's γtrack = 0.4 and N = 30; the rest documented choices (see
    /// `docs/tracking.md`).
    pub const DEFAULT: Self = Self {
        gamma_track: 0.4,
        min_strength: 0.01,
        alpha: 0.25,
        sigma_obs: 0.05,
        walk_pos: 1.0,
        walk_theta: 1.5,
        walk_len: 3.0,
        det_pos: 1.0,
        det_theta: 2.0,
        det_len: 3.0,
        det_len_obs: 0.1,
        match_threshold: 3.0,
        merge_threshold: 1.5,
        patience: 5,
        confirm: 5,
        min_length: 30.0,
        particles: N_PARTICLES as u32,
        pool_size: M_MAX as u32,
        replace: 1,
        stale_after: 0,
        trim_contrast: 0.015,
        trim_gap: 3.0,
        trim_extend: 10.0,
        stub_length: 10.0,
        stub_reach: 40.0,
        join_gap: 0.0,
    };

    fn filter_config(&self, width: usize, height: usize) -> FilterConfig {
        let deg = core::f32::consts::PI / 180.0;
        // no line longer than the frame's diagonal: that caps the shortest one too (a
        // `min_length` beyond the diagonal would otherwise force every particle, and the
        // reported track, to reach far outside the frame)
        let max_half_len = 0.5 * math::hypot(width as f32, height as f32);
        FilterConfig {
            particles: self.particles as usize,
            alpha: self.alpha,
            walk: Spread {
                pos: self.walk_pos,
                theta: self.walk_theta * deg,
                len: self.walk_len,
            },
            detection: Spread {
                pos: self.det_pos,
                theta: self.det_theta * deg,
                len: self.det_len,
            },
            sigma_obs: self.sigma_obs,
            det_len_obs: self.det_len_obs,
            min_half_len: (0.5 * self.min_length).min(max_half_len),
            max_half_len,
        }
    }
}

impl Default for TrackParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl Tunable for TrackParams {
    const SECTION: &'static str = "track";
    const FIELDS: &'static [FieldInfo] = &[
        field(
            "gamma_track",
            "minimum modified-Gabor strength of a track's mean to pass a frame (0..1)",
            0.0,
            1.0,
            false,
        ),
        field(
            "min_strength",
            "minimum Gabor strength (contrast) of a track's mean to pass a frame",
            0.0,
            1.0,
            false,
        ),
        field(
            "alpha",
            "fraction of particles proposed around the matched detection (eq. 3.5)",
            0.0,
            0.95,
            false,
        ),
        field(
            "sigma_obs",
            "sigma of the likelihood exp(-(1-G)^2/2sigma^2), strength units (eq. 3.6)",
            0.005,
            1.0,
            false,
        ),
        field("walk_pos", "random-walk sigma of the centre (px)", 0.0, 20.0, false),
        field("walk_theta", "random-walk sigma of the angle (degrees)", 0.0, 45.0, false),
        field("walk_len", "random-walk sigma of the half-length (px)", 0.0, 50.0, false),
        field("det_pos", "sigma of the centre around a detection (px)", 0.01, 20.0, false),
        field("det_theta", "sigma of the angle around a detection (degrees)", 0.01, 45.0, false),
        field("det_len", "sigma of the half-length around a detection (px)", 0.01, 50.0, false),
        field(
            "det_len_obs",
            "sigma of a matched detection's length as a measurement of the track's (fraction; 0 = off)",
            0.0,
            2.0,
            false,
        ),
        field(
            "match_threshold",
            "a detection matches a track when their similarity is below this (px)",
            0.0,
            100.0,
            false,
        ),
        field(
            "merge_threshold",
            "two tracks merge when their similarity is below this (px)",
            0.0,
            100.0,
            false,
        ),
        field(
            "patience",
            "failing frames in a row a confirmed track survives",
            0.0,
            1000.0,
            true,
        ),
        field("confirm", "passing frames that confirm a track", 1.0, 1000.0, true),
        field("min_length", "shortest line a particle may describe (px)", 2.0, 1000.0, false),
        field(
            "particles",
            "particles per tracker (at most the build's N_PARTICLES = 30)",
            1.0,
            N_PARTICLES as f64,
            true,
        ),
        field(
            "pool_size",
            "trackers the pool may hold (at most the build's M_MAX = 48)",
            1.0,
            M_MAX as f64,
            true,
        ),
        field(
            "replace",
            "full pool: 1 = a stronger unmatched detection replaces the weakest unprotected track, 0 = it is dropped",
            0.0,
            1.0,
            true,
        ),
        field(
            "stale_after",
            "frames without a matched detection after which a confirmed track may be replaced (0 = never)",
            0.0,
            1000.0,
            true,
        ),
        field(
            "trim_contrast",
            "local edge step (0..1 contrast) a stretch of a track needs to count as seen; unsupported stretches longer than trim_gap cut the track (0 = off)",
            0.0,
            1.0,
            false,
        ),
        field(
            "trim_gap",
            "longest unsupported stretch (px) that does not cut a track",
            0.0,
            1000.0,
            false,
        ),
        field(
            "trim_extend",
            "how far (px) beyond its ends a track is checked for edge evidence and grown per frame where it continues (0 = trim only)",
            0.0,
            1000.0,
            false,
        ),
        field(
            "stub_length",
            "shortest supported run (px) beyond an occluder on a confirmed track's line that starts a tracker of its own, and the shortest line such a tracker describes (0 = off)",
            0.0,
            1000.0,
            false,
        ),
        field(
            "stub_reach",
            "how far (px) beyond a confirmed track's ends such a run is searched for",
            0.0,
            1000.0,
            false,
        ),
        field(
            "join_gap",
            "longest gap (px) across which two reported collinear fragments of one edge are reported as one line where the image shows the edge along the gap (0 = off)",
            0.0,
            1000.0,
            false,
        ),

    ];

    fn get(&self, name: &str) -> Option<f64> {
        Some(match name {
            "gamma_track" => self.gamma_track as f64,
            "min_strength" => self.min_strength as f64,
            "alpha" => self.alpha as f64,
            "sigma_obs" => self.sigma_obs as f64,
            "walk_pos" => self.walk_pos as f64,
            "walk_theta" => self.walk_theta as f64,
            "walk_len" => self.walk_len as f64,
            "det_pos" => self.det_pos as f64,
            "det_theta" => self.det_theta as f64,
            "det_len" => self.det_len as f64,
            "det_len_obs" => self.det_len_obs as f64,
            "match_threshold" => self.match_threshold as f64,
            "merge_threshold" => self.merge_threshold as f64,
            "patience" => self.patience as f64,
            "confirm" => self.confirm as f64,
            "min_length" => self.min_length as f64,
            "particles" => self.particles as f64,
            "pool_size" => self.pool_size as f64,
            "replace" => self.replace as f64,
            "stale_after" => self.stale_after as f64,
            "trim_contrast" => self.trim_contrast as f64,
            "trim_gap" => self.trim_gap as f64,
            "trim_extend" => self.trim_extend as f64,
            "stub_length" => self.stub_length as f64,
            "stub_reach" => self.stub_reach as f64,
            "join_gap" => self.join_gap as f64,
            _ => return None,
        })
    }

    fn set_unchecked(&mut self, name: &str, value: f64) {
        let v = value as f32;
        match name {
            "gamma_track" => self.gamma_track = v,
            "min_strength" => self.min_strength = v,
            "alpha" => self.alpha = v,
            "sigma_obs" => self.sigma_obs = v,
            "walk_pos" => self.walk_pos = v,
            "walk_theta" => self.walk_theta = v,
            "walk_len" => self.walk_len = v,
            "det_pos" => self.det_pos = v,
            "det_theta" => self.det_theta = v,
            "det_len" => self.det_len = v,
            "det_len_obs" => self.det_len_obs = v,
            "match_threshold" => self.match_threshold = v,
            "merge_threshold" => self.merge_threshold = v,
            "patience" => self.patience = value as u32,
            "confirm" => self.confirm = value as u32,
            "min_length" => self.min_length = v,
            "particles" => self.particles = value as u32,
            "pool_size" => self.pool_size = value as u32,
            "replace" => self.replace = value as u32,
            "stale_after" => self.stale_after = value as u32,
            "trim_contrast" => self.trim_contrast = v,
            "trim_gap" => self.trim_gap = v,
            "trim_extend" => self.trim_extend = v,
            "stub_length" => self.stub_length = v,
            "stub_reach" => self.stub_reach = v,
            "join_gap" => self.join_gap = v,
            _ => {}
        }
    }

    fn validate_rules(&self) -> Result<(), ParamError> {
        if self.merge_threshold > self.match_threshold {
            return Err(ParamError::Inconsistent {
                field: "merge_threshold",
                rule: "merge_threshold must not exceed match_threshold (a detection this close to a track would spawn a duplicate that is merged at once)",
            });
        }
        Ok(())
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
    /// Trackers removed because their mean left the frame (or stopped being finite).
    pub exited: u32,
    /// Detections that matched an existing tracker.
    pub matched: u32,
    /// Trackers replaced by a stronger unmatched detection when the pool was full (each
    /// replacement is also counted in `spawned`).
    pub replaced: u32,
}

impl TrackCounters {
    /// All zero.
    pub const ZERO: Self = Self {
        spawned: 0,
        removed: 0,
        merged: 0,
        pool_full: 0,
        exited: 0,
        matched: 0,
        replaced: 0,
    };

    /// Adds `o` into `self` (saturating).
    pub fn add(&mut self, o: &TrackCounters) {
        self.spawned = self.spawned.saturating_add(o.spawned);
        self.removed = self.removed.saturating_add(o.removed);
        self.merged = self.merged.saturating_add(o.merged);
        self.pool_full = self.pool_full.saturating_add(o.pool_full);
        self.exited = self.exited.saturating_add(o.exited);
        self.matched = self.matched.saturating_add(o.matched);
        self.replaced = self.replaced.saturating_add(o.replaced);
    }
}

/// How trackers score a line: the Gabor strength G (weights, reported strength, merge
/// order) and the modified Gabor strength (survival). The pipeline uses [`GaborScorer`];
/// tests and accelerated targets may plug in their own.
pub trait EdgeScorer {
    /// Frame width and height in pixels.
    fn size(&self) -> (usize, usize);
    /// Gabor strength G of `line` (≈ contrast of a step edge, signed by the bright side).
    fn strength(&self, line: &Line) -> f32;
    /// Modified Gabor strength of `line` (≈ 1 for a long uniform edge).
    fn support(&self, line: &Line) -> f32;
    /// The strength a particle's likelihood uses (eq. 3.6): by default [`strength`]
    /// (`Self::strength`); [`GaborScorer`] uses the coarser [`gabor::strength_coarse_axis`].
    fn likelihood(&self, line: &Line) -> f32 {
        self.strength(line)
    }
    /// [`support`](Self::support) when the caller already has `strength` =
    /// `self.strength(line)` (a scorer may reuse it).
    fn support_given(&self, line: &Line, strength: f32) -> f32 {
        let _ = strength;
        self.support(line)
    }
    /// Where the image shows the edge along `line`: bit i of the mask is set when
    /// station i of `n` (evenly spaced over the line, station i covering
    /// [i, i + 1)·L/n from p1) sees a step of at least `min_step` (contrast, 0..1) with
    /// the line's bright side. Returns (mask, n), n ≤ [`STATIONS`]; n = 0 (the default)
    /// means no evidence, and the track is neither trimmed nor grown.
    fn evidence(&self, line: &Line, min_step: f32) -> (u64, usize) {
        let _ = (line, min_step);
        (0, 0)
    }
}

/// Stations of [`EdgeScorer::evidence`] along a line (at most; one per 2 px).
pub const STATIONS: usize = 64;

/// The image's local edge step along `line` (see [`EdgeScorer::evidence`]): at each
/// station the mean of the pixels 1.5 and 2.5 px on the bright side minus those on the
/// dark side (nearest pixels), against `min_step`·255; a station whose taps would leave
/// the frame is unsupported (a clamped border would fake an edge). Each station stands
/// alone (no averaging with its neighbours). 4 pixel reads per station, at most 256 per
/// call.
pub fn step_evidence(img: ImageView<'_, u8>, line: &Line, min_step: f32) -> (u64, usize) {
    let len = line.length();
    if !len.is_finite() || len < 2.0 {
        return (0, 0);
    }
    let n = ((len * 0.5) as usize).clamp(1, STATIONS);
    let (dx, dy) = ((line.x2 - line.x1) / len, (line.y2 - line.y1) / len);
    // bright-side normal (crate::geometry): n = (−dy, dx)
    let (nx, ny) = (-dy, dx);
    let sp = len / n as f32;
    let (data, w) = (img.data(), img.width());
    // nearest pixel of a tap of a station inside the frame: the station's centre lies in
    // [2.5, w − 3.5] (resp. h) and a tap is at most 2.5·|n| ≤ 2.5 (+ an ulp) from it, so
    // x + ½ ∈ (0, w) and truncation is the floor, in the frame (no clamping needed)
    let px = |x: f32, y: f32| -> i32 {
        // (`math::trunc_i32`: one instruction, the cast's value for a tap inside the frame)
        let (xi, yi) = (
            math::trunc_i32(x + 0.5) as usize,
            math::trunc_i32(y + 0.5) as usize,
        );
        data.get(yi * w + xi).map_or(0, |&v| i32::from(v))
    };
    let (wf, hf) = (img.width() as f32, img.height() as f32);
    // (d, inside): d = Σ over the two depths of bright − dark; a station whose taps would
    // leave the frame sees no edge (a clamped border would fake one)
    let station = |i: usize| -> (i32, bool) {
        let u = (i as f32 + 0.5) * sp;
        let (cx, cy) = (line.x1 + u * dx, line.y1 + u * dy);
        let inside = (2.5..=wf - 3.5).contains(&cx) && (2.5..=hf - 3.5).contains(&cy);
        if !inside {
            return (0, false);
        }
        let mut d = 0;
        for v in [1.5f32, 2.5] {
            d += px(cx + v * nx, cy + v * ny) - px(cx - v * nx, cy - v * ny);
        }
        (d, true)
    };
    // d/2 ≥ min_step·255
    let need = min_step * 255.0 * 2.0;
    let mut mask = 0u64;
    for i in 0..n {
        let (d, inside) = station(i);
        if inside && d as f32 >= need {
            mask |= 1u64 << i;
        }
    }
    (mask, n)
}

/// The Gabor filters of [`crate::gabor`] on one frame.
#[derive(Debug, Clone, Copy)]
pub struct GaborScorer<'a> {
    /// The preprocessed frame.
    pub img: ImageView<'a, u8>,
    /// The filters' shape.
    pub params: GaborParams,
}

impl EdgeScorer for GaborScorer<'_> {
    fn size(&self) -> (usize, usize) {
        (self.img.width(), self.img.height())
    }
    fn strength(&self, line: &Line) -> f32 {
        gabor::strength_axis(self.img, line, &self.params)
    }
    fn support(&self, line: &Line) -> f32 {
        self.support_given(line, self.strength(line))
    }
    fn likelihood(&self, line: &Line) -> f32 {
        gabor::strength_coarse_axis(self.img, line, &self.params)
    }
    fn support_given(&self, line: &Line, strength: f32) -> f32 {
        gabor::modified_strength_axis_given(self.img, line, &self.params, strength)
    }
    fn evidence(&self, line: &Line, min_step: f32) -> (u64, usize) {
        step_evidence(self.img, line, min_step)
    }
}

/// One live tracker.
#[derive(Debug, Clone)]
struct Tracker {
    id: u32,
    age: u32,
    hits: u32,
    missed: u32,
    filter: Filter,
    line: Line,
    strength: f32,
    /// Frames since a detection last matched (0: matched this frame).
    since_match: u16,
    visible: bool,
    /// Started on a run beyond an occluder (`stub_beyond`): its lines may be as short
    /// as `stub_length` instead of `min_length`.
    short: bool,
}

/// Why a tracker died on this frame.
enum Fate {
    Lives,
    Weak,
    Exited,
}

impl Tracker {
    /// Scores the filter's new mean and applies the survival rule.
    fn judge<S: EdgeScorer>(
        &mut self,
        mean: &Particle,
        pred: &Line,
        scorer: &S,
        p: &TrackParams,
        size: (f32, f32),
    ) -> Fate {
        let (w, h) = size;
        let line = mean.line();
        let inside = (0.0..=w - 1.0).contains(&mean.cx) && (0.0..=h - 1.0).contains(&mean.cy);
        if !line.is_finite() || !inside {
            return Fate::Exited;
        }
        let g = scorer.strength(&line);
        let support = scorer.support_given(&line, g);
        let strength = if g.is_finite() { g } else { 0.0 };
        // A rigid edge moves with the frame's motion: while a tracker is unconfirmed, a
        // mean that jumped away from its prediction is chasing snow and fails. (A
        // confirmed tracker may jump back onto its edge after coasting.)
        let steady = self.hits >= p.confirm || sim(pred, &line) < p.match_threshold;
        let pass = strength >= p.min_strength && support >= p.gamma_track && steady;
        self.line = line;
        self.strength = strength;
        self.visible = pass;
        if pass {
            self.hits = self.hits.saturating_add(1);
            self.missed = 0;
            Fate::Lives
        } else {
            self.fail(p)
        }
    }

    /// The survival rule for a frame the tracker failed: it is not visible, and a
    /// confirmed tracker coasts through up to `patience` failed frames in a row.
    fn fail(&mut self, p: &TrackParams) -> Fate {
        self.visible = false;
        self.missed = self.missed.saturating_add(1);
        if self.hits >= p.confirm && self.missed <= p.patience {
            Fate::Lives
        } else {
            Fate::Weak
        }
    }
}

/// Cheap necessary condition for a finite S(a, b) (SPEC §3.7's first step, with a
/// little slack so it never rejects a pair the exact measure would accept).
#[inline]
fn may_be_similar(a: &Line, b: &Line) -> bool {
    let (ax, ay) = (a.x2 - a.x1, a.y2 - a.y1);
    let (bx, by) = (b.x2 - b.x1, b.y2 - b.y1);
    let la = norm(ax, ay);
    let lb = norm(bx, by);
    // orientations more than 45° apart (with slack): cos Δθ < cos 45°
    let dot = ax * bx + ay * by;
    if dot < 0.70 * la * lb {
        return false;
    }
    let dx = 0.5 * (a.x1 + a.x2 - b.x1 - b.x2);
    let dy = 0.5 * (a.y1 + a.y2 - b.y1 - b.y2);
    let reach = 0.5 * (la + lb) * 1.01 + 1e-3;
    dx * dx + dy * dy <= reach * reach
}

/// |(x, y)|: the square root of the sum of squares (within an ulp of `hypot`, far inside
/// the pre-test's 1% slack, and cheaper), `hypot` where the squares overflow.
#[inline]
fn norm(x: f32, y: f32) -> f32 {
    let s = x * x + y * y;
    if s.is_finite() {
        math::sqrt(s)
    } else {
        math::hypot(x, y)
    }
}

/// S(a, b) if it can be finite, else ∞ (skips the exact measure for hopeless pairs).
#[inline]
fn sim(a: &Line, b: &Line) -> f32 {
    if may_be_similar(a, b) {
        let s = similarity(a, b);
        if s.is_nan() {
            f32::INFINITY
        } else {
            s
        }
    } else {
        f32::INFINITY
    }
}

/// G × length of a line (0 for a non-finite or non-positive product): the replacement
/// policy's measure of a tracker's mean and of a detection, the same as the merge order's.
fn score(strength: f32, line: &Line) -> f32 {
    let v = strength * line.length();
    if v.is_finite() && v > 0.0 {
        v
    } else {
        0.0
    }
}

fn usable(d: &Detection) -> bool {
    d.line.is_finite() && d.strength.is_finite() && d.strength > 0.0 && d.line.length() > 0.0
}

/// The supported run of an evidence mask of `n` stations (unsupported stretches of at
/// most `gap` stations bridged) that overlaps the stations [`pa`, `pb`] most, as an
/// inclusive station range; ties go to the longer, then the first. At most
/// [`STATIONS`] stations: bounded work.
fn supported_run(mask: u64, n: usize, gap: usize, pa: usize, pb: usize) -> Option<(usize, usize)> {
    let key = |r: (usize, usize)| {
        let lo = r.0.max(pa);
        let hi = r.1.min(pb);
        (if hi >= lo { hi - lo + 1 } else { 0 }, r.1 - r.0 + 1)
    };
    let mut best: Option<(usize, usize)> = None;
    let mut offer = |r: (usize, usize)| {
        if best.is_none_or(|b| key(r) > key(b)) {
            best = Some(r);
        }
    };
    let mut run: Option<(usize, usize)> = None;
    for i in 0..n.min(STATIONS) {
        if mask >> i & 1 == 0 {
            continue;
        }
        run = match run {
            Some((a, last)) if i - last - 1 <= gap => Some((a, i)),
            Some(r) => {
                offer(r);
                Some((i, i))
            }
            None => Some((i, i)),
        };
    }
    if let Some(r) = run {
        offer(r);
    }
    best
}

/// Fits a visible tracker's mean line, and its particles, to the stretch of the edge the
/// image supports ([`EdgeScorer::evidence`] along the line extended by `trim_extend` px at
/// both ends): unsupported stretches of at most `trim_gap` px are bridged; the supported
/// run that overlaps the mean most is kept — an end beyond it by more than `trim_gap` is
/// cut back to it (an occluder, the edge's end), an end short of it by more than one
/// station grows to it (at most `trim_extend` px per frame, so fragments of one edge
/// grow until they meet and merge). A piece of the edge beyond an occluder is left to
/// its own detection, which no longer matches this tracker. Nothing changes when no run
/// is `min_length` long (the survival test decides about such a tracker). At most
/// [`STATIONS`] stations: bounded work.
fn trim<S: EdgeScorer>(t: &mut Tracker, scorer: &S, p: &TrackParams, cfg: &FilterConfig) -> bool {
    let min_length = 2.0 * cfg.min_half_len;
    if p.trim_contrast <= 0.0 || !t.visible {
        return true;
    }
    let line = t.line;
    let len = line.length();
    if !len.is_finite() || len <= 0.0 {
        return true;
    }
    let dir = ((line.x2 - line.x1) / len, (line.y2 - line.y1) / len);
    let ext = if p.trim_extend > 0.0 {
        p.trim_extend
    } else {
        0.0
    };
    let total = len + 2.0 * ext;
    // u measured from the extended line's start: the mean spans [ext, ext + len]
    let (ox, oy) = (line.x1 - ext * dir.0, line.y1 - ext * dir.1);
    let at = |u0: f32, u1: f32| {
        Line::new(
            ox + u0 * dir.0,
            oy + u0 * dir.1,
            ox + u1 * dir.0,
            oy + u1 * dir.1,
        )
    };
    let (mask, n) = scorer.evidence(&at(0.0, total), p.trim_contrast);
    if n == 0 {
        return true;
    }
    let sp = total / n as f32;
    let gap = (p.trim_gap / sp) as usize;
    // saturating casts (NaN → 0), clamped to the last station
    let pa = ((ext / sp) as usize).min(n - 1);
    let pb = (((ext + len) / sp) as usize).min(n - 1);
    let Some((a, b)) = supported_run(mask, n, gap, pa, pb) else {
        return false;
    };
    let min_st = min_length / sp;
    if ((b - a + 1) as f32) < min_st {
        return false;
    }
    let (u0, u1) = (a as f32 * sp, (b + 1) as f32 * sp);
    // > 0: cut, < 0: grow (by whole stations beyond the first, so the ends do not jitter)
    let end = |d: f32| if d > p.trim_gap || d < -sp { d } else { 0.0 };
    let lo = end(u0 - ext);
    let hi = end(ext + len - u1);
    if lo != 0.0 || hi != 0.0 {
        t.filter.trim(lo, hi, dir, cfg);
        t.line = at(ext + lo, ext + len - hi);
        let g = scorer.strength(&t.line);
        t.strength = if g.is_finite() { g } else { 0.0 };
    }
    true
}

/// Where a confirmed track's edge shows again beyond an occluder, past one of its ends
/// (`forward`: past p2, else past p1), as a line of the same orientation (so the same
/// bright side): [`EdgeScorer::evidence`] along the line's continuation for `stub_reach`
/// px, each station needing a step of `trim_contrast` and half the track's own strength
/// G ([`STUB_STEP`]); the first supported run (holes of at most `trim_gap` bridged) that
/// - lies beyond an unsupported stretch at least [`STUB_GAP`] wide whose Gabor strength
///   is below [`STUB_GAP_STEP`]·`trim_contrast` (an occluder leaves no step; a weak
///   stretch of the same edge keeps part of it, and is not a gap between two pieces),
/// - is at least `stub_length` long,
/// - ends inside the probe (a piece between two occluders, or an occluder and the frame
///   border, whose stations see nothing): a run reaching the probe's far end is a long
///   piece, which the detector sees, and may be the same edge beyond a weak stretch.
///
/// A run that starts at the end itself is the track's own continuation (its fit grows
/// into it) and is passed over. At most [`STATIONS`] stations and one Gabor strength
/// per candidate run: bounded work.
fn stub_beyond<S: EdgeScorer, C: Fn(&Line) -> bool>(
    line: &Line,
    strength: f32,
    scorer: &S,
    p: &TrackParams,
    forward: bool,
    crossed: C,
) -> Option<Line> {
    let len = line.length();
    let reach = p.stub_reach;
    if !(len.is_finite() && len > 0.0 && reach >= p.stub_length && p.stub_length > 0.0) {
        return None;
    }
    let dir = ((line.x2 - line.x1) / len, (line.y2 - line.y1) / len);
    // the probe runs in the line's direction (same bright side); u from its start
    let (ox, oy) = if forward {
        (line.x2, line.y2)
    } else {
        (line.x1 - reach * dir.0, line.y1 - reach * dir.1)
    };
    let at = |u0: f32, u1: f32| {
        Line::new(
            ox + u0 * dir.0,
            oy + u0 * dir.1,
            ox + u1 * dir.0,
            oy + u1 * dir.1,
        )
    };
    let need = p.trim_contrast.max(STUB_STEP * strength);
    let (mask, n) = scorer.evidence(&at(0.0, reach), need);
    let n = n.min(STATIONS);
    if n == 0 {
        return None;
    }
    let sp = reach / n as f32;
    let gap = (p.trim_gap / sp) as usize;
    // k counts stations outward from the track's end
    let seen = |k: usize| {
        let i = if forward { k } else { n - 1 - k };
        mask >> i & 1 == 1
    };
    let mut k = 0;
    let mut first = true;
    while k < n {
        // the next run, holes of at most `gap` stations bridged
        let k0 = (k..n).find(|&j| seen(j))?;
        let mut k1 = k0;
        let mut j = k0 + 1;
        while j < n && j - k1 - 1 <= gap {
            if seen(j) {
                k1 = j;
            }
            j += 1;
        }
        let beyond = !first || k0 > gap;
        first = false;
        let wide = (k0 - k) as f32 * sp >= STUB_GAP;
        let bounded = k1 + 1 < n;
        if beyond && wide && bounded && ((k1 - k0 + 1) as f32) * sp >= p.stub_length {
            let gap_line = if forward {
                at(k as f32 * sp, k0 as f32 * sp)
            } else {
                at(reach - k0 as f32 * sp, reach - k as f32 * sp)
            };
            // (a NaN strength counts as a step)
            let quiet = scorer.strength(&gap_line) < STUB_GAP_STEP * p.trim_contrast;
            if !quiet || !crossed(&gap_line) {
                k = k1 + 1;
                continue;
            }
            let (u0, u1) = (k0 as f32 * sp, (k1 + 1) as f32 * sp);
            return Some(if forward {
                at(u0, u1)
            } else {
                at(reach - u1, reach - u0)
            });
        }
        k = k1 + 1;
    }
    None
}

/// How far (px) inside the frame a reported track's line must reach somewhere: the
/// Gabor filter's across taps at their narrowest (`N_ACROSS` · the default `min_step` =
/// 3 px). A line
/// that lies wholly in this band along the border (or outside the frame) is measured only
/// by taps clamped onto the border, which replicate whatever the border row shows (the
/// light beam's edge along the top, an edge running out of the frame): such a tracker
/// lives on (it may come back inside) but is not reported.
const REPORT_INSET: f32 = gabor::N_ACROSS as f32 * GaborParams::DEFAULT.min_step;

/// True when some part of `line` lies at least `inset` px inside a `w`×`h` frame (pixel
/// centres 0..w−1, 0..h−1): the segment clipped to [inset, w−1−inset]×[inset, h−1−inset]
/// (Liang–Barsky) is not empty. A line with a non-finite coordinate counts as inside (it is
/// reported as before; the pool never makes one).
fn reaches_inside(line: &Line, w: f32, h: f32, inset: f32) -> bool {
    let (x1, y1, dx, dy) = (line.x1, line.y1, line.x2 - line.x1, line.y2 - line.y1);
    if !(x1.is_finite() && y1.is_finite() && dx.is_finite() && dy.is_finite()) {
        return true;
    }
    let (lo_x, hi_x, lo_y, hi_y) = (inset, w - 1.0 - inset, inset, h - 1.0 - inset);
    let (mut t0, mut t1) = (0.0f32, 1.0f32);
    for (p, q) in [
        (-dx, x1 - lo_x),
        (dx, hi_x - x1),
        (-dy, y1 - lo_y),
        (dy, hi_y - y1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return false;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    t0 <= t1
}

/// Step a station of a run beyond an occluder needs, as a fraction of the track's own
/// strength G (the same edge shows the same contrast there; snow and the clutter of a
/// crossing seldom do over `stub_length`).
const STUB_STEP: f32 = 0.5;
/// Largest Gabor strength of the stretch between the track's end and such a run, as a
/// fraction of `trim_contrast`: an occluder leaves no step, a weak stretch of the same
/// visible edge keeps part of it.
const STUB_GAP_STEP: f32 = 0.3;
/// Narrowest occluder (px) between a track and a run beyond it (the synthetic truth's
/// occluded gaps are at least 6 px).
const STUB_GAP: f32 = 6.0;

/// How far (px) beyond the ends of the stretch between a track and a run beyond it a
/// crossing track may cross it (an occluder's edge lies at the stretch's end).
const CROSS_SLACK: f32 = 2.0;
/// sin of the smallest angle between an occluder's edge and the track it occludes (20°).
const CROSS_ANGLE_SIN: f32 = 0.342;

/// True when segment `a` crosses segment `b` extended by `slack` px at both ends, at an
/// angle of at least 20° ([`CROSS_ANGLE_SIN`]; a collinear neighbour is no occluder).
fn crosses(a: &Line, b: &Line, slack: f32) -> bool {
    let (la, lb) = (a.length(), b.length());
    if !(la > 0.0 && la.is_finite() && lb > 0.0 && lb.is_finite()) {
        return false;
    }
    let (ux, uy) = ((b.x2 - b.x1) / lb, (b.y2 - b.y1) / lb);
    let sin = math::abs(ux * (a.y2 - a.y1) - uy * (a.x2 - a.x1)) / la;
    let steep = sin >= CROSS_ANGLE_SIN;
    if !steep {
        return false;
    }
    let b1 = (b.x1 - slack * ux, b.y1 - slack * uy);
    let b2 = (b.x2 + slack * ux, b.y2 + slack * uy);
    crate::similarity::segments_cross((a.x1, a.y1), (a.x2, a.y2), b1, b2)
}

/// The pool of trackers.
pub struct TrackPool {
    slots: [Option<Tracker>; M_MAX],
    next_id: u32,
}

impl Default for TrackPool {
    fn default() -> Self {
        Self::new()
    }
}

impl TrackPool {
    /// An empty pool (a `const fn`: it can live in a `static`).
    pub const fn new() -> Self {
        Self {
            slots: [const { None }; M_MAX],
            next_id: 0,
        }
    }

    /// Removes every tracker and restarts ids from 0.
    pub fn reset(&mut self) {
        for s in self.slots.iter_mut() {
            *s = None;
        }
        self.next_id = 0;
    }

    /// Live trackers (reported or coasting).
    pub fn len(&self) -> usize {
        self.slots.iter().filter(|s| s.is_some()).count()
    }

    /// True when no tracker lives.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The particles of tracker `id`, if it lives (for overlays like thesis fig. 3.7).
    pub fn particles(&self, id: u32) -> Option<&[Particle]> {
        self.slots
            .iter()
            .flatten()
            .find(|t| t.id == id)
            .map(|t| t.filter.particles())
    }

    /// The tracker a stronger unmatched detection may replace when the pool is full, and
    /// its score (G × length of its mean): the lowest-scoring tracker that is not
    /// *protected*. Protected are trackers born this frame, trackers that passed this
    /// frame with a matched detection, and confirmed trackers that passed this frame and
    /// were matched within the last `stale_after` frames (well-supported established
    /// tracks keep their ids). Ties go to the younger tracker (higher id), so the choice
    /// does not depend on slot order.
    fn weakest_unprotected(&self, p: &TrackParams) -> Option<(usize, f32)> {
        let mut best: Option<(usize, f32, u32)> = None;
        for (slot, t) in self.slots.iter().enumerate() {
            let Some(t) = t else { continue };
            let fresh = p.stale_after == 0 || u32::from(t.since_match) < p.stale_after;
            let protected = t.age == 0
                || (t.visible && t.since_match == 0)
                || (t.visible && t.hits >= p.confirm && fresh);
            if protected {
                continue;
            }
            let mine = score(t.strength, &t.line);
            let weaker = match best {
                None => true,
                Some((_, s, id)) => mine < s || (mine == s && t.id > id),
            };
            if weaker {
                best = Some((slot, mine, t.id));
            }
        }
        best.map(|(slot, s, _)| (slot, s))
    }

    /// A tracker started on `line` (a detection, or a run beyond an occluder when
    /// `short`) under a fresh id, after its first filter step, and what the survival
    /// rule says of it. `birth` is the filter configuration, the run's seed and the frame
    /// size.
    fn newborn<S: EdgeScorer>(
        &mut self,
        line: Line,
        strength: f32,
        short: bool,
        birth: (&FilterConfig, u64, (f32, f32)),
        scorer: &S,
        params: &TrackParams,
    ) -> (Tracker, Fate) {
        let (cfg, seed, size) = birth;
        let id = self.alloc_id();
        let mu = line.params();
        let mut filter = Filter::new(&mu, cfg, particle::stream(seed, id));
        let est = filter.step(Some(&mu), cfg, |l| scorer.likelihood(l));
        let mut t = Tracker {
            id,
            age: 0,
            hits: 0,
            missed: 0,
            filter,
            line,
            strength,
            since_match: 0,
            visible: false,
            short,
        };
        let fate = t.judge(&est.mean, &line, scorer, params, size);
        (t, fate)
    }

    fn alloc_id(&mut self) -> u32 {
        // Skip ids still in use after a (very long) wrap-around: at most M_MAX + 1 tries.
        for _ in 0..=M_MAX {
            let id = self.next_id;
            self.next_id = self.next_id.wrapping_add(1);
            if !self.slots.iter().flatten().any(|t| t.id == id) {
                return id;
            }
        }
        self.next_id
    }

    /// One frame of tracking: `scorer` measures edges on the current preprocessed frame
    /// (in the pipeline a [`GaborScorer`]), `motion` maps the previous frame to this one,
    /// `detections` are this frame's; the frame's tracks are written into `out`.
    /// Bounded work: see the module docs.
    pub fn step<S: EdgeScorer>(
        &mut self,
        scorer: &S,
        motion: &Motion,
        detections: &[Detection],
        params: &TrackParams,
        seed: u64,
        out: &mut Tracks,
    ) -> TrackCounters {
        let mut c = TrackCounters::ZERO;
        out.clear();
        let (w, h) = scorer.size();
        let (wf, hf) = (w as f32, h as f32);
        let cfg = params.filter_config(w, h);
        // trackers started beyond an occluder may describe lines down to `stub_length`
        let cfg_short = FilterConfig {
            min_half_len: cfg.min_half_len.min(0.5 * params.stub_length),
            ..cfg
        };
        let map = if motion.map.is_finite() {
            motion.map
        } else {
            Affine::IDENTITY
        };
        let dets = detections.get(..detect::D_MAX).unwrap_or(detections);

        // 1. match each detection to the most similar prediction
        let mut pred = [Line::default(); M_MAX];
        for (p, t) in pred.iter_mut().zip(self.slots.iter()) {
            if let Some(t) = t {
                *p = map.apply_line(&t.line);
            }
        }
        let mut det_matched = [false; detect::D_MAX];
        let mut best_det: [Option<(f32, usize)>; M_MAX] = [None; M_MAX];
        for ((di, d), m) in dets.iter().enumerate().zip(det_matched.iter_mut()) {
            if !usable(d) {
                continue;
            }
            let mut best: Option<(f32, usize)> = None;
            for (slot, (t, p)) in self.slots.iter().zip(pred.iter()).enumerate() {
                if t.is_none() {
                    continue;
                }
                let s = sim(p, &d.line);
                if s < params.match_threshold && best.is_none_or(|(b, _)| s < b) {
                    best = Some((s, slot));
                }
            }
            if let Some((s, slot)) = best {
                *m = true;
                c.matched += 1;
                if let Some(bd) = best_det.get_mut(slot) {
                    if bd.is_none_or(|(b, _)| s < b) {
                        *bd = Some((s, di));
                    }
                }
            }
        }

        // 2–3. track and judge every existing tracker, fit it to its supported stretch
        for ((slot, bd), pr) in self.slots.iter_mut().zip(best_det.iter()).zip(pred.iter()) {
            let Some(t) = slot else { continue };
            let cfg = if t.short { &cfg_short } else { &cfg };
            t.filter.apply_motion(&map, cfg);
            let det = bd.and_then(|(_, di)| dets.get(di)).map(|d| d.line.params());
            t.since_match = if det.is_some() {
                0
            } else {
                t.since_match.saturating_add(1)
            };
            let est = t.filter.step(det.as_ref(), cfg, |l| scorer.likelihood(l));
            t.age = t.age.saturating_add(1);
            let missed = t.missed;
            match t.judge(&est.mean, pr, scorer, params, (wf, hf)) {
                Fate::Lives => {
                    // a tracker started beyond an occluder lives on its run alone
                    if !trim(t, scorer, params, cfg) && t.short {
                        // the frame counts as failed after all: undo judge's pass
                        t.hits = t.hits.saturating_sub(1);
                        t.missed = missed;
                        if let Fate::Weak = t.fail(params) {
                            c.removed += 1;
                            *slot = None;
                        }
                    }
                }
                Fate::Weak => {
                    c.removed += 1;
                    *slot = None;
                }
                Fate::Exited => {
                    c.exited += 1;
                    *slot = None;
                }
            }
        }

        // 4. spawn for unmatched detections, strongest first
        let mut order: heapless::Vec<usize, { detect::D_MAX }> = heapless::Vec::new();
        for (di, (d, &m)) in dets.iter().zip(det_matched.iter()).enumerate() {
            if !m && usable(d) {
                let _ = order.push(di);
            }
        }
        math::sort_by_key_desc(&mut order, |&di| dets.get(di).map_or(0.0, |d| d.strength));
        let cap = (params.pool_size as usize).clamp(1, M_MAX);
        let mut live = self.slots.iter().filter(|s| s.is_some()).count();
        for &di in order.iter() {
            let Some(d) = dets.get(di) else { continue };
            let free = if live < cap {
                self.slots.iter().position(|s| s.is_none())
            } else {
                None
            };
            // Full pool: the weakest unprotected tracker, if this detection is stronger.
            let victim = match free {
                Some(_) => None,
                None if params.replace != 0 => self
                    .weakest_unprotected(params)
                    .filter(|&(_, s)| score(d.strength, &d.line) > s),
                None => None,
            };
            let Some(slot) = free.or(victim.map(|(v, _)| v)) else {
                c.pool_full += 1;
                continue;
            };
            let birth = (&cfg, seed, (wf, hf));
            let (t, fate) = self.newborn(d.line, d.strength, false, birth, scorer, params);
            match fate {
                Fate::Lives => {
                    c.spawned += 1;
                    if victim.is_some() {
                        c.replaced += 1;
                    } else {
                        live += 1;
                    }
                    if let Some(s) = self.slots.get_mut(slot) {
                        *s = Some(t);
                    }
                }
                // a newborn that fails at once takes no slot (and evicts nobody)
                Fate::Weak => {
                    c.spawned += 1;
                    c.removed += 1;
                }
                Fate::Exited => {
                    c.spawned += 1;
                    c.exited += 1;
                }
            }
        }

        // 4b. where a confirmed track's edge shows again beyond an occluder, start a
        // tracker on that run (trackers by id, so the result does not depend on slots)
        if params.stub_length > 0.0 && params.trim_contrast > 0.0 {
            let mut order: heapless::Vec<(u32, usize), M_MAX> = heapless::Vec::new();
            for (slot, t) in self.slots.iter().enumerate() {
                if let Some(t) = t {
                    if t.visible && t.age > 0 && t.hits >= params.confirm {
                        let _ = order.push((t.id, slot));
                    }
                }
            }
            math::sort_by_key_desc(&mut order, |&(id, _)| u32::MAX - id);
            for &(_, slot) in order.iter() {
                let Some((line, g)) = self
                    .slots
                    .get(slot)
                    .and_then(|t| t.as_ref())
                    .map(|t| (t.line, t.strength))
                else {
                    continue;
                };
                for forward in [false, true] {
                    if live >= cap {
                        break;
                    }
                    // the occluder's own edges are tracks that cross the gap
                    let crossed = |gap: &Line| {
                        self.slots
                            .iter()
                            .flatten()
                            .any(|t| t.visible && crosses(&t.line, gap, CROSS_SLACK))
                    };
                    let Some(stub) = stub_beyond(&line, g, scorer, params, forward, crossed) else {
                        continue;
                    };
                    let covered = self
                        .slots
                        .iter()
                        .flatten()
                        .any(|t| sim(&t.line, &stub) < params.match_threshold);
                    let Some(free) = self.slots.iter().position(|s| s.is_none()) else {
                        break;
                    };
                    if covered {
                        continue;
                    }
                    let birth = (&cfg_short, seed, (wf, hf));
                    let (t, fate) = self.newborn(stub, 0.0, true, birth, scorer, params);
                    // not counted in `spawned`, which counts the detections that started
                    // trackers (spawned + pool_full <= detections); a candidate that fails
                    // at once is simply not started
                    if let Fate::Lives = fate {
                        live += 1;
                        if let Some(s) = self.slots.get_mut(free) {
                            *s = Some(t);
                        }
                    }
                }
            }
        }

        // 5. merge similar trackers, strongest first
        let mut live: heapless::Vec<usize, M_MAX> = heapless::Vec::new();
        for (slot, t) in self.slots.iter().enumerate() {
            if t.is_some() {
                let _ = live.push(slot);
            }
        }
        let confirm = params.confirm;
        let rank = |slot: &usize| -> (bool, f32, u32, u32) {
            match self.slots.get(*slot).and_then(|t| t.as_ref()) {
                Some(t) => (
                    t.hits >= confirm,
                    t.strength * t.line.length(),
                    t.age,
                    u32::MAX - t.id,
                ),
                None => (false, f32::NEG_INFINITY, 0, 0),
            }
        };
        math::sort_by_key_desc(&mut live, rank);
        for i in 0..live.len() {
            let Some(a) = live
                .get(i)
                .and_then(|&s| self.slots.get(s))
                .and_then(|t| t.as_ref())
            else {
                continue;
            };
            let la = a.line;
            for j in i + 1..live.len() {
                let Some(&sj) = live.get(j) else { continue };
                let Some(slot_b) = self.slots.get_mut(sj) else {
                    continue;
                };
                if let Some(b) = slot_b {
                    if sim(&la, &b.line) < params.merge_threshold {
                        *slot_b = None;
                        c.merged += 1;
                    }
                }
            }
        }

        // the frame's tracks: passed this frame, by id
        for t in self.slots.iter().flatten() {
            // a tracker started beyond an occluder is reported once confirmed
            if t.visible
                && !(t.short && t.hits < params.confirm)
                && reaches_inside(&t.line, wf, hf, REPORT_INSET)
            {
                let _ = out.push(Track {
                    id: t.id,
                    line: t.line,
                    strength: t.strength,
                    age: t.age,
                });
            }
        }
        math::sort_by_key_desc(out, |t| u32::MAX - t.id);
        // 6. collinear fragments of one edge with the edge visible between them
        if params.join_gap > 0.0 && params.trim_contrast > 0.0 {
            join_fragments(out, scorer, params);
        }
        c
    }
}

/// Where `b` lies along `a`'s line: `b`'s ends projected on `a`'s unit direction from
/// `a`'s p1, sorted; `None` unless `b` runs the same way within 3° and its ends lie
/// within 1.5 px of `a`'s line.
fn collinear_span(a: &Line, b: &Line) -> Option<(f32, f32)> {
    let (la, lb) = (a.length(), b.length());
    if !(la > 1.0 && lb > 1.0) {
        return None;
    }
    let (ux, uy) = ((a.x2 - a.x1) / la, (a.y2 - a.y1) / la);
    let (vx, vy) = ((b.x2 - b.x1) / lb, (b.y2 - b.y1) / lb);
    // cos 3°
    if ux * vx + uy * vy < 0.998_63 {
        return None;
    }
    let off = |px: f32, py: f32, l: &Line, dx: f32, dy: f32| {
        math::abs((px - l.x1) * dy - (py - l.y1) * dx)
    };
    // `a` (the stronger, as a rule the longer) carries the line: `b`'s ends near it
    if off(b.x1, b.y1, a, ux, uy) > 1.5 || off(b.x2, b.y2, a, ux, uy) > 1.5 {
        return None;
    }
    let t = |px: f32, py: f32| (px - a.x1) * ux + (py - a.y1) * uy;
    let (t1, t2) = (t(b.x1, b.y1), t(b.x2, b.y2));
    Some((t1.min(t2), t1.max(t2)))
}

/// Step 6 of [`TrackPool::step`] (`join_gap` > 0): two reported tracks that are
/// collinear fragments of one edge (same direction within 3°, the weaker's ends within
/// 1.5 px of the stronger's line, disjoint, the gap at most `join_gap`) are reported as
/// one line, the stronger's (G × length) extended over both, when the image shows the
/// edge along the gap: at least 80% of its stations (one per 2 px,
/// [`EdgeScorer::evidence`]) see a step of at least max(`trim_contrast`, half the weaker
/// fragment's G), and no two stations in a row fail. A snow flake breaks an edge for a
/// few pixels; a crossing member in front of it, or behind it with nearly its
/// brightness, leaves no step over its whole width (6 px or more). The weaker track is
/// not reported that frame (its tracker lives on). Tracks are visited strongest first,
/// each absorbing weaker ones until none joins its (growing) line: at most `out.len()`
/// joins, each after at most `out.len()` pair tests with one evidence call per
/// geometric candidate.
fn join_fragments<S: EdgeScorer>(out: &mut Tracks, scorer: &S, params: &TrackParams) {
    // strongest first; the sort is stable, so ties go to the lower id
    let mut order: heapless::Vec<(f32, usize), M_MAX> = heapless::Vec::new();
    for (i, t) in out.iter().enumerate() {
        let _ = order.push((t.strength * t.line.length(), i));
    }
    math::sort_by_key_desc(&mut order, |&(s, _)| s);
    let mut gone = [false; M_MAX];
    for (k, &(_, i)) in order.iter().enumerate() {
        if gone.get(i).copied().unwrap_or(true) {
            continue;
        }
        'grow: while let Some(a) = out.get(i).copied() {
            for &(_, j) in order.get(k + 1..).unwrap_or(&[]) {
                if gone.get(j).copied().unwrap_or(true) {
                    continue;
                }
                let Some(b) = out.get(j) else { continue };
                if let Some(line) = joined(&a, b, scorer, params) {
                    if let (Some(t), Some(g)) = (out.get_mut(i), gone.get_mut(j)) {
                        t.line = line;
                        *g = true;
                    }
                    continue 'grow;
                }
            }
            break;
        }
    }
    let mut k = 0;
    out.retain(|_| {
        k += 1;
        !gone.get(k - 1).copied().unwrap_or(false)
    });
}

/// `a`'s line extended over `b` when they are fragments of one edge with the edge seen
/// along the gap between them (the tests of [`join_fragments`]), else `None`.
fn joined<S: EdgeScorer>(a: &Track, b: &Track, scorer: &S, params: &TrackParams) -> Option<Line> {
    let (b0, b1) = collinear_span(&a.line, &b.line)?;
    let la = a.line.length();
    let (g0, g1) = crate::geometry::facing_gap(b0, b1, la)?;
    if !(g1 - g0 > 0.0 && g1 - g0 <= params.join_gap) {
        return None;
    }
    let (ux, uy) = ((a.line.x2 - a.line.x1) / la, (a.line.y2 - a.line.y1) / la);
    let at = |t0: f32, t1: f32| {
        Line::new(
            a.line.x1 + t0 * ux,
            a.line.y1 + t0 * uy,
            a.line.x1 + t1 * ux,
            a.line.y1 + t1 * uy,
        )
    };
    let need = params.trim_contrast.max(0.5 * a.strength.min(b.strength));
    let (mask, n) = scorer.evidence(&at(g0, g1), need);
    if n == 0 || 5 * mask.count_ones() < 4 * n as u32 {
        return None;
    }
    // no two failing stations in a row: holes of one station bridged, the run spans the
    // gap but for at most one station at either end
    let (r0, r1) = supported_run(mask, n, 1, 0, n - 1)?;
    if r0 > 1 || r1 + 2 < n {
        return None;
    }
    Some(at(b0.min(0.0), b1.max(la)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flow::NoMotion;

    /// An analytic world of straight edges: G = c·cos Δθ·exp(−d²/2)·(fraction of the
    /// line beside the edge) for a line whose centre lies within an edge's extent at
    /// distance d from it; the modified strength is 1 where G ≥ c/2 and 0 elsewhere. No
    /// pixels: these tests are about the pool.
    struct World {
        edges: heapless::Vec<(Line, f32), 48>,
    }

    impl World {
        fn new(edges: &[(Line, f32)]) -> Self {
            let mut v = heapless::Vec::new();
            for e in edges {
                v.push(*e).unwrap();
            }
            Self { edges: v }
        }
        fn best(&self, l: &Line) -> (f32, f32) {
            let (cx, cy) = l.centre();
            let th = l.theta();
            // points at 1/4 and 3/4 of the line: their distances pin position and angle
            let q = [
                (0.75 * l.x1 + 0.25 * l.x2, 0.75 * l.y1 + 0.25 * l.y2),
                (0.25 * l.x1 + 0.75 * l.x2, 0.25 * l.y1 + 0.75 * l.y2),
            ];
            let mut best = (0.0f32, 0.0f32);
            for (e, c) in self.edges.iter() {
                let (ex, ey) = e.centre();
                let p = e.params();
                let (s, co) = math::sin_cos(p.theta);
                let along = (cx - ex) * co + (cy - ey) * s;
                if math::abs(along) > p.half_len {
                    continue;
                }
                let mut d2 = 0.0;
                for (x, y) in q {
                    let d = -(x - ex) * s + (y - ey) * co;
                    d2 += d * d;
                }
                // the part of the line beside the edge sees it, the rest sees nothing (as
                // the Gabor's envelope does: a line longer than the edge or slid along it
                // past its end scores less)
                let half = 0.5 * l.length();
                let lo = (along - half).max(-p.half_len);
                let hi = (along + half).min(p.half_len);
                let cover = if half > 0.0 && hi > lo {
                    (hi - lo) / (2.0 * half)
                } else {
                    0.0
                };
                let g = c * cover * math::cos(th - p.theta) * math::exp(-0.25 * d2);
                if g > best.0 {
                    best = (g, *c);
                }
            }
            best
        }
    }

    impl EdgeScorer for World {
        fn size(&self) -> (usize, usize) {
            (340, 185)
        }
        fn strength(&self, line: &Line) -> f32 {
            self.best(line).0
        }
        fn support(&self, line: &Line) -> f32 {
            let (g, c) = self.best(line);
            if c > 0.0 && g >= 0.5 * c {
                1.0
            } else {
                0.0
            }
        }
    }

    fn still() -> Motion {
        Motion {
            map: Affine::IDENTITY,
            valid: true,
            reason: NoMotion::None,
        }
    }

    fn det(l: Line, g: f32) -> Detection {
        Detection {
            line: l,
            strength: g,
        }
    }

    const EDGE: Line = Line::new(100.0, 80.0, 200.0, 80.0);

    #[test]
    fn collinear_fragments_are_joined_only_where_the_image_shows_the_edge_between() {
        // a step edge along y = 19.5 (dark 30 above, bright 60 below) and two reported
        // fragments of it with a 15 px gap; in the second image a bright block over
        // x = 58..78 (a crossing member in front) hides the edge along the gap
        const W: usize = 120;
        let (w, h) = (W, 40usize);
        let clear: [u8; W * 40] = core::array::from_fn(|i| if i / W >= 20 { 60 } else { 30 });
        let hidden: [u8; W * 40] = core::array::from_fn(|i| {
            if (58..78).contains(&(i % W)) {
                60
            } else {
                clear[i]
            }
        });
        let g = 30.0 / 255.0;
        let track = |id: u32, x1: f32, x2: f32| Track {
            id,
            line: Line::new(x1, 19.5, x2, 19.5),
            strength: g,
            age: 10,
        };
        let frags = |b1: f32, b2: f32| -> Tracks {
            let mut t = Tracks::new();
            t.push(track(1, 10.0, 60.0)).unwrap();
            t.push(track(2, b1, b2)).unwrap();
            t
        };
        let p = TrackParams {
            join_gap: 20.0,
            ..TrackParams::DEFAULT
        };
        let run = |px: &[u8], mut t: Tracks, p: &TrackParams| -> Tracks {
            let scorer = GaborScorer {
                img: ImageView::new(px, w, h).unwrap(),
                params: crate::gabor::GaborParams::DEFAULT,
            };
            join_fragments(&mut t, &scorer, p);
            t
        };
        // the edge is visible along the gap: one line over both, the stronger's id
        let out = run(&clear, frags(75.0, 110.0), &p);
        assert_eq!(out.len(), 1, "{out:?}");
        let l = out[0].line;
        assert_eq!(out[0].id, 1);
        assert!(
            (l.x1 - 10.0).abs() < 1e-3 && (l.x2 - 110.0).abs() < 1e-3,
            "{l:?}"
        );
        assert!(
            (l.y1 - 19.5).abs() < 1e-3 && (l.y2 - 19.5).abs() < 1e-3,
            "{l:?}"
        );
        // hidden along the gap: both stay
        assert_eq!(run(&hidden, frags(75.0, 110.0), &p).len(), 2);
        // a gap longer than join_gap, or off: both stay
        assert_eq!(run(&clear, frags(85.0, 110.0), &p).len(), 2);
        let off = TrackParams { join_gap: 0.0, ..p };
        assert_eq!(run(&clear, frags(75.0, 110.0), &off).len(), 2);
        // (the pool calls it only with join_gap > 0, which the defaults leave off)
        assert_eq!(TrackParams::DEFAULT.join_gap, 0.0);
        // the other orientation (the edge's other side) or 2 px off the line: no join
        let mut t = frags(75.0, 110.0);
        t[1].line = Line::new(110.0, 19.5, 75.0, 19.5);
        assert_eq!(run(&clear, t, &p).len(), 2);
        let mut t = frags(75.0, 110.0);
        t[1].line = Line::new(75.0, 21.5, 110.0, 21.5);
        assert_eq!(run(&clear, t, &p).len(), 2);
        // a 40 px gap has 20 stations (centres x = 61, 63, …, 99): one failing station
        // (a speck over x = 75) still joins, two in a row (x = 75..78) do not, though
        // 90% of the stations see the edge
        let speck = |x0: usize, x1: usize| -> [u8; W * 40] {
            core::array::from_fn(|i| {
                if (x0..x1).contains(&(i % W)) {
                    60
                } else {
                    clear[i]
                }
            })
        };
        let p40 = TrackParams {
            join_gap: 50.0,
            ..TrackParams::DEFAULT
        };
        assert_eq!(run(&speck(75, 76), frags(100.0, 110.0), &p40).len(), 1);
        assert_eq!(run(&speck(75, 79), frags(100.0, 110.0), &p40).len(), 2);
        assert_eq!(run(&clear, frags(100.0, 110.0), &p40).len(), 1);
        // a chain of three fragments becomes one line
        let mut t = frags(65.0, 80.0);
        t.push(track(3, 86.0, 110.0)).unwrap();
        let out = run(&clear, t, &p);
        assert_eq!(out.len(), 1, "{out:?}");
        assert!((out[0].line.x2 - 110.0).abs() < 1e-3);
    }

    #[test]
    fn a_track_lying_in_the_border_band_is_kept_but_not_reported() {
        // one edge along the top border (1.5 px inside: the Gabor's across taps leave the
        // frame), one crossing the left border, one well inside
        let top = Line::new(100.0, 1.5, 200.0, 1.5);
        let across = Line::new(-20.0, 60.0, 40.0, 60.0);
        let inner = Line::new(100.0, 100.0, 200.0, 100.0);
        let w = World::new(&[(top, 0.2), (across, 0.2), (inner, 0.2)]);
        let mut pool = TrackPool::new();
        let mut out = Tracks::new();
        let p = TrackParams::DEFAULT;
        let dets = [det(top, 0.2), det(across, 0.2), det(inner, 0.2)];
        let c = pool.step(&w, &still(), &dets, &p, 1, &mut out);
        // three trackers live; the one in the band is not among the frame's tracks
        assert_eq!((c.spawned, pool.len()), (3, 3));
        assert_eq!(out.len(), 2, "{out:?}");
        assert!(out.iter().all(|t| t.line.centre().1 > 10.0), "{out:?}");
        // the rule itself: some part at least 3 px inside the frame
        let inside = |l: Line| reaches_inside(&l, 340.0, 185.0, REPORT_INSET);
        assert!(!inside(top));
        assert!(inside(across) && inside(inner));
        assert!(inside(Line::new(3.0, 3.0, 3.0, 3.0)));
        assert!(!inside(Line::new(2.9, 50.0, 2.9, 150.0)));
        assert!(!inside(Line::new(336.5, -40.0, 336.5, 300.0)));
        assert!(inside(Line::new(336.0, -40.0, 336.0, 300.0)));
        assert!(!inside(Line::new(-50.0, -10.0, 400.0, -10.0)));
        assert!(inside(Line::new(f32::NAN, 1.0, 2.0, 3.0)));
    }

    #[test]
    fn detection_spawns_a_track_with_a_stable_id_and_growing_age() {
        let w = World::new(&[(EDGE, 0.2)]);
        let mut pool = TrackPool::new();
        let mut out = Tracks::new();
        let p = TrackParams::DEFAULT;
        let c = pool.step(&w, &still(), &[det(EDGE, 0.2)], &p, 1, &mut out);
        assert_eq!((c.spawned, out.len()), (1, 1));
        let id = out[0].id;
        assert_eq!(out[0].age, 0);
        for k in 1..20 {
            pool.step(&w, &still(), &[], &p, 1, &mut out);
            assert_eq!(out.len(), 1);
            assert_eq!((out[0].id, out[0].age), (id, k));
            assert!(similarity(&out[0].line, &EDGE) < 1.0, "{:?}", out[0].line);
        }
    }

    #[test]
    fn detection_matching_a_track_does_not_spawn_a_second_one() {
        let w = World::new(&[(EDGE, 0.2)]);
        let mut pool = TrackPool::new();
        let mut out = Tracks::new();
        let p = TrackParams::DEFAULT;
        let shifted = Line::new(102.0, 80.6, 198.0, 80.4);
        pool.step(&w, &still(), &[det(EDGE, 0.2)], &p, 1, &mut out);
        for _ in 0..10 {
            let c = pool.step(&w, &still(), &[det(shifted, 0.2)], &p, 1, &mut out);
            assert_eq!((c.spawned, c.matched), (0, 1));
        }
        assert_eq!(pool.len(), 1);
    }

    #[test]
    fn unconfirmed_track_on_no_edge_is_removed_at_once() {
        let w = World::new(&[]);
        let mut pool = TrackPool::new();
        let mut out = Tracks::new();
        let c = pool.step(
            &w,
            &still(),
            &[det(EDGE, 0.3)],
            &TrackParams::DEFAULT,
            1,
            &mut out,
        );
        assert_eq!((c.spawned, c.removed, out.len(), pool.len()), (1, 1, 0, 0));
    }

    #[test]
    fn confirmed_track_coasts_hidden_for_patience_frames_then_is_removed() {
        let p = TrackParams::DEFAULT;
        let present = World::new(&[(EDGE, 0.2)]);
        let gone = World::new(&[]);
        let mut pool = TrackPool::new();
        let mut out = Tracks::new();
        pool.step(&present, &still(), &[det(EDGE, 0.2)], &p, 1, &mut out);
        for _ in 0..5 {
            pool.step(&present, &still(), &[], &p, 1, &mut out);
        }
        let id = out[0].id;
        for k in 0..p.patience {
            let c = pool.step(&gone, &still(), &[], &p, 1, &mut out);
            assert!(out.is_empty(), "a coasting track is not reported");
            assert_eq!((pool.len(), c.removed), (1, 0), "frame {k} of the gap");
        }
        // the edge comes back on the last frame of patience: same id resumes
        pool.step(&present, &still(), &[], &p, 1, &mut out);
        assert_eq!(out.first().map(|t| t.id), Some(id));
        for _ in 0..p.patience {
            pool.step(&gone, &still(), &[], &p, 1, &mut out);
        }
        let c = pool.step(&gone, &still(), &[], &p, 1, &mut out);
        assert_eq!((c.removed, pool.len()), (1, 0));
    }

    #[test]
    fn duplicate_trackers_merge_into_the_stronger() {
        let strong = Line::new(100.0, 80.0, 200.0, 80.0);
        let weak = Line::new(100.0, 81.0, 200.0, 81.0);
        let w = World::new(&[(strong, 0.3), (weak, 0.1)]);
        let mut pool = TrackPool::new();
        let mut out = Tracks::new();
        let p = TrackParams::DEFAULT;
        let c = pool.step(
            &w,
            &still(),
            &[det(weak, 0.1), det(strong, 0.3)],
            &p,
            1,
            &mut out,
        );
        assert_eq!((c.spawned, c.merged, out.len()), (2, 1, 1));
        assert!(
            out[0].strength > 0.2,
            "the stronger one is kept: {:?}",
            out[0]
        );
    }

    #[test]
    fn opposite_edges_of_a_bar_are_not_merged() {
        let top = Line::new(100.0, 80.0, 200.0, 80.0);
        let bottom = Line::new(200.0, 86.0, 100.0, 86.0);
        let w = World::new(&[(top, 0.2), (bottom, 0.2)]);
        let mut pool = TrackPool::new();
        let mut out = Tracks::new();
        let p = TrackParams::DEFAULT;
        pool.step(
            &w,
            &still(),
            &[det(top, 0.2), det(bottom, 0.2)],
            &p,
            1,
            &mut out,
        );
        for _ in 0..30 {
            pool.step(
                &w,
                &still(),
                &[det(top, 0.2), det(bottom, 0.2)],
                &p,
                1,
                &mut out,
            );
        }
        assert_eq!(out.len(), 2);
        let d = math::wrap_pi(out[0].line.theta() - out[1].line.theta());
        assert!(math::abs(math::abs(d) - core::f32::consts::PI) < 0.2, "{d}");
    }

    fn grid_edges() -> heapless::Vec<(Line, f32), 48> {
        let mut v = heapless::Vec::new();
        for i in 0..40 {
            let (x, y) = (20.0 + 40.0 * (i % 8) as f32, 15.0 + 35.0 * (i / 8) as f32);
            v.push((Line::new(x, y, x + 30.0, y), 0.05 + 0.005 * i as f32))
                .unwrap();
        }
        v
    }

    /// A pool of 32 for the 40 edges of the grid.
    const P32: TrackParams = TrackParams {
        pool_size: 32,
        ..TrackParams::DEFAULT
    };

    #[test]
    fn full_pool_drops_extra_detections_counts_them_and_keeps_established_tracks() {
        let edges = grid_edges();
        let w = World::new(&edges);
        let p = P32;
        let mut pool = TrackPool::new();
        let mut out = Tracks::new();
        let dets: heapless::Vec<Detection, 64> = edges.iter().map(|(l, c)| det(*l, *c)).collect();
        // first only the 32 weakest until they are confirmed, then all 40: the 8 stronger
        // detections find 32 established, matched tracks and are dropped
        let c = pool.step(&w, &still(), &dets[..32], &p, 1, &mut out);
        assert_eq!((c.spawned, c.pool_full, pool.len()), (32, 0, 32), "{c:?}");
        let ids: heapless::Vec<u32, 32> = out.iter().map(|t| t.id).collect();
        for _ in 0..p.confirm {
            pool.step(&w, &still(), &dets[..32], &p, 1, &mut out);
        }
        let c = pool.step(&w, &still(), &dets, &p, 1, &mut out);
        assert_eq!(
            (c.spawned, c.pool_full, c.matched, c.replaced),
            (0, 8, 32, 0),
            "{c:?}"
        );
        assert_eq!(
            out.iter().map(|t| t.id).collect::<heapless::Vec<u32, 32>>(),
            ids
        );
    }

    /// Ids of the live trackers, sorted.
    fn live_ids(pool: &TrackPool) -> heapless::Vec<u32, M_MAX> {
        let mut v: heapless::Vec<u32, M_MAX> = pool.slots.iter().flatten().map(|t| t.id).collect();
        v.sort_unstable();
        v
    }

    #[test]
    fn full_pool_replaces_the_weakest_unconfirmed_trackers_by_stronger_detections() {
        let edges = grid_edges();
        let w = World::new(&edges);
        let p = P32;
        let mut pool = TrackPool::new();
        let mut out = Tracks::new();
        let dets: heapless::Vec<Detection, 64> = edges.iter().map(|(l, c)| det(*l, *c)).collect();
        // 32 newborns on the 32 weakest edges, spawned strongest first: id 31 − i on edge i
        pool.step(&w, &still(), &dets[..32], &p, 1, &mut out);
        // next frame only the 8 strongest edges are detected: the unmatched, unconfirmed
        // trackers are not protected, and the 8 weakest of them give way
        let c = pool.step(&w, &still(), &dets[32..], &p, 1, &mut out);
        assert_eq!(
            (c.spawned, c.replaced, c.pool_full, pool.len()),
            (8, 8, 0, 32),
            "{c:?}"
        );
        // edges 0..8 (ids 24..32) gave way to ids 32..40
        let want: heapless::Vec<u32, M_MAX> = (0..24).chain(32..40).collect();
        assert_eq!(live_ids(&pool), want);
        // detections weaker than every tracker replace nothing
        let mut pool = TrackPool::new();
        pool.step(&w, &still(), &dets[8..], &p, 1, &mut out);
        let weak: heapless::Vec<Detection, 8> = edges
            .iter()
            .take(8)
            .map(|(l, c)| det(*l, 0.3 * c))
            .collect();
        let c = pool.step(&w, &still(), &weak, &p, 1, &mut out);
        assert_eq!((c.spawned, c.replaced, c.pool_full), (0, 0, 8), "{c:?}");
        // and with replace = 0 nothing is replaced at all
        let q = TrackParams { replace: 0, ..P32 };
        let mut pool = TrackPool::new();
        pool.step(&w, &still(), &dets[..32], &q, 1, &mut out);
        let c = pool.step(&w, &still(), &dets[32..], &q, 1, &mut out);
        assert_eq!((c.spawned, c.replaced, c.pool_full), (0, 0, 8), "{c:?}");
    }

    #[test]
    fn confirmed_trackers_become_replaceable_only_after_stale_after_unmatched_frames() {
        let edges = grid_edges();
        let w = World::new(&edges);
        let p = TrackParams {
            stale_after: 10,
            ..P32
        };
        let mut pool = TrackPool::new();
        let mut out = Tracks::new();
        let dets: heapless::Vec<Detection, 64> = edges.iter().map(|(l, c)| det(*l, *c)).collect();
        for _ in 0..=p.confirm {
            pool.step(&w, &still(), &dets[..32], &p, 1, &mut out);
        }
        // the edges stay visible but the detector stops finding them: the tracks carry on
        // (what trackers are for) and are protected for stale_after frames
        for k in 1..p.stale_after {
            let c = pool.step(&w, &still(), &dets[32..], &p, 1, &mut out);
            assert_eq!((c.replaced, c.pool_full), (0, 8), "frame {k}: {c:?}");
        }
        let c = pool.step(&w, &still(), &dets[32..], &p, 1, &mut out);
        assert_eq!((c.replaced, c.pool_full, pool.len()), (8, 0, 32), "{c:?}");
        // stale_after = 0: never stale
        let q = TrackParams {
            stale_after: 0,
            ..p
        };
        let mut pool = TrackPool::new();
        for _ in 0..=q.confirm {
            pool.step(&w, &still(), &dets[..32], &q, 1, &mut out);
        }
        for _ in 0..30 {
            let c = pool.step(&w, &still(), &dets[32..], &q, 1, &mut out);
            assert_eq!(c.replaced, 0, "{c:?}");
        }
    }

    #[test]
    fn a_min_length_beyond_the_diagonal_is_capped_by_it() {
        // found by the fuzzer: track.min_length = 479 on a 64x48 frame made every
        // particle, and the reported track, 480 px long
        let p = TrackParams {
            min_length: 479.0,
            ..TrackParams::DEFAULT
        };
        let c = p.filter_config(64, 48);
        assert_eq!(c.max_half_len, 40.0);
        assert_eq!(c.min_half_len, 40.0);
        assert!(c.clamp_len(300.0) <= 40.0);
        // the default is untouched
        let d = TrackParams::DEFAULT.filter_config(340, 185);
        assert_eq!(d.min_half_len, 15.0);
    }

    #[test]
    fn pool_size_bounds_the_live_trackers_up_to_m_max() {
        let mut edges = grid_edges();
        for i in 0..8 {
            let x = 20.0 + 40.0 * i as f32;
            edges
                .push((Line::new(x, 170.0, x + 30.0, 170.0), 0.3))
                .unwrap();
        }
        let w = World::new(&edges);
        let dets: heapless::Vec<Detection, 64> = edges.iter().map(|(l, c)| det(*l, *c)).collect();
        for (size, want) in [(8u32, 8usize), (32, 32), (M_MAX as u32, 48)] {
            let p = TrackParams {
                pool_size: size,
                ..TrackParams::DEFAULT
            };
            assert!(p.validate().is_ok());
            let mut pool = TrackPool::new();
            let mut out = Tracks::new();
            let c = pool.step(&w, &still(), &dets, &p, 1, &mut out);
            assert_eq!(pool.len(), want.min(edges.len()), "{size}: {c:?}");
            assert_eq!(c.pool_full as usize, edges.len() - pool.len(), "{c:?}");
        }
        let mut p = TrackParams::DEFAULT;
        assert!(p.set("pool_size", (M_MAX + 1) as f64).is_err());
    }

    #[test]
    fn output_does_not_depend_on_detection_order() {
        let edges = grid_edges();
        let w = World::new(&edges);
        let p = TrackParams::DEFAULT;
        let run = |rev: bool| {
            let mut pool = TrackPool::new();
            let mut out = Tracks::new();
            let mut dets: heapless::Vec<Detection, 64> =
                edges.iter().take(20).map(|(l, c)| det(*l, *c)).collect();
            if rev {
                dets.reverse();
            }
            for _ in 0..10 {
                pool.step(&w, &still(), &dets, &p, 9, &mut out);
            }
            out
        };
        assert_eq!(run(false), run(true));
    }

    #[test]
    fn track_follows_the_motion_without_detections_and_exits_the_frame() {
        let p = TrackParams::DEFAULT;
        let mut pool = TrackPool::new();
        let mut out = Tracks::new();
        let mut edge = EDGE;
        let w = World::new(&[(edge, 0.2)]);
        pool.step(&w, &still(), &[det(edge, 0.2)], &p, 1, &mut out);
        let m = Motion {
            map: Affine::translation(3.0, 1.0),
            ..still()
        };
        let mut exited = 0;
        for _ in 0..100 {
            edge = m.map.apply_line(&edge);
            let w = World::new(&[(edge, 0.2)]);
            let c = pool.step(&w, &m, &[], &p, 1, &mut out);
            exited += c.exited;
            if let Some(t) = out.first() {
                assert!(similarity(&t.line, &edge) < 1.5);
            }
        }
        assert_eq!((exited, pool.len()), (1, 0));
    }

    #[test]
    fn garbage_inputs_never_panic_and_outputs_stay_finite() {
        let w = World::new(&[(EDGE, 0.2)]);
        let p = TrackParams::DEFAULT;
        let mut pool = TrackPool::new();
        let mut out = Tracks::new();
        let bad = [
            det(Line::new(f32::NAN, 0.0, 1.0, 1.0), 0.5),
            det(EDGE, f32::NAN),
            det(Line::new(5.0, 5.0, 5.0, 5.0), 0.5),
            det(Line::new(-1e30, 0.0, 1e30, 0.0), 0.5),
            det(EDGE, 0.2),
        ];
        let motions = [
            Motion {
                map: Affine {
                    a11: f32::NAN,
                    ..Affine::IDENTITY
                },
                ..still()
            },
            Motion {
                map: Affine {
                    a11: 0.0,
                    a22: 0.0,
                    ..Affine::IDENTITY
                },
                ..still()
            },
            Motion {
                map: Affine::translation(1e20, 0.0),
                ..still()
            },
            still(),
        ];
        for k in 0..40 {
            pool.step(&w, &motions[k % 4], &bad, &p, k as u64, &mut out);
            for t in out.iter() {
                assert!(t.line.is_finite() && t.strength.is_finite());
            }
        }
    }

    #[test]
    fn every_field_round_trips_and_merge_above_match_is_refused() {
        let mut p = TrackParams::DEFAULT;
        assert!(p.validate().is_ok());
        for f in TrackParams::FIELDS {
            let v = p.get(f.name).unwrap();
            p.set(f.name, v).unwrap();
            assert_eq!(p.get(f.name), Some(v), "{}", f.name);
        }
        assert_eq!(p, TrackParams::DEFAULT);
        p.set("merge_threshold", 5.0).unwrap();
        assert!(matches!(
            p.validate(),
            Err(ParamError::Inconsistent {
                field: "merge_threshold",
                ..
            })
        ));
    }

    #[test]
    fn pool_is_m_slots_of_540_bytes_plus_the_next_id() {
        // the formula in memory_budget.md; the same on 32- and 64-bit targets
        assert_eq!(core::mem::size_of::<Option<Tracker>>(), 540);
        assert_eq!(core::mem::size_of::<TrackPool>(), M_MAX * 540 + 4);
    }

    /// A bright bar (rows 90..110, x 20..320, 140 on 100), with `occluder` a vertical
    /// band of x (120) painted over it; the pool runs 40 still frames with `dets(frame)`
    /// as the detections and returns the reported tracks on the bar's top edge (y 89.5,
    /// bright side below: p1 → p2 walks +x) of the last frame.
    fn top_edge_tracks(
        p: &TrackParams,
        occluder: core::ops::Range<usize>,
        dets: impl Fn(usize) -> heapless::Vec<Detection, 8>,
    ) -> heapless::Vec<Track, M_MAX> {
        top_edge_tracks_behind(p, &[occluder], dets)
    }

    fn top_edge_tracks_behind(
        p: &TrackParams,
        occluders: &[core::ops::Range<usize>],
        dets: impl Fn(usize) -> heapless::Vec<Detection, 8>,
    ) -> heapless::Vec<Track, M_MAX> {
        const W: usize = 340;
        const H: usize = 185;
        let mut px = [100u8; W * H];
        for y in 0..H {
            for x in 0..W {
                let bar = (90..110).contains(&y) && (20..320).contains(&x);
                px[y * W + x] = if occluders.iter().any(|o| o.contains(&x)) {
                    120
                } else if bar {
                    140
                } else {
                    100
                };
            }
        }
        let img = ImageView::new(&px, W, H).unwrap();
        let scorer = GaborScorer {
            img,
            params: GaborParams::DEFAULT,
        };
        let mut pool = TrackPool::new();
        let mut out = Tracks::new();
        for f in 0..40 {
            pool.step(&scorer, &still(), &dets(f), p, 3, &mut out);
        }
        out.iter()
            .filter(|t| math::abs(0.5 * (t.line.y1 + t.line.y2) - 89.5) < 2.0)
            .copied()
            .collect()
    }

    fn top(x1: f32, x2: f32) -> Detection {
        det(Line::new(x1, 89.5, x2, 89.5), 40.0 / 255.0)
    }

    /// The two vertical edges of the occluder band x0..x0 + w (brighter than the
    /// background, which is most of their length), as detections.
    fn side_edges(x0: f32, w: f32) -> [Detection; 2] {
        let g = 20.0 / 255.0;
        [
            det(Line::new(x0 - 0.5, 180.0, x0 - 0.5, 5.0), g),
            det(Line::new(x0 + w - 0.5, 5.0, x0 + w - 0.5, 180.0), g),
        ]
    }

    /// Detections of the bar's top edge pieces `tops` (x1, x2) and of the sides of the
    /// occluder bands `sides` (x0, width).
    fn pieces(tops: &[(f32, f32)], sides: &[(f32, f32)]) -> heapless::Vec<Detection, 8> {
        let mut v = heapless::Vec::new();
        for &(x1, x2) in tops {
            v.push(top(x1, x2)).unwrap();
        }
        for &(x0, w) in sides {
            for e in side_edges(x0, w) {
                v.push(e).unwrap();
            }
        }
        v
    }

    fn extent(t: &Track) -> (f32, f32) {
        (t.line.x1.min(t.line.x2), t.line.x1.max(t.line.x2))
    }

    #[test]
    fn a_track_is_cut_at_an_occluder_so_each_visible_piece_gets_its_own() {
        // 10 frames the detector bridges the 15 px occluder with one line, then it sees
        // the two pieces
        let dets = |f: usize| {
            if f < 10 {
                pieces(&[(20.0, 320.0)], &[])
            } else {
                pieces(&[(20.0, 150.0), (165.0, 320.0)], &[])
            }
        };
        let spans = |t: &Track| extent(t).0 < 140.0 && extent(t).1 > 175.0;
        // without edge evidence the track stays across the occluder and takes both pieces
        let off = TrackParams {
            trim_contrast: 0.0,
            ..TrackParams::DEFAULT
        };
        let tracks = top_edge_tracks(&off, 150..165, dets);
        assert!(tracks.iter().any(spans), "{tracks:?}");
        // with it: cut at the occluder, one track per piece
        let tracks = top_edge_tracks(&TrackParams::DEFAULT, 150..165, dets);
        assert!(!tracks.iter().any(spans), "{tracks:?}");
        let on = |a: f32, b: f32| {
            tracks.iter().any(|t| {
                let (lo, hi) = extent(t);
                lo > a && hi < b && hi - lo > 90.0
            })
        };
        assert!(on(10.0, 156.0) && on(159.0, 330.0), "{tracks:?}");
    }

    #[test]
    fn a_short_piece_between_two_occluders_gets_a_tracker_from_its_neighbours_line() {
        // occluders at 150..160 and 175..185: the piece 160..175 (15 px) is too short for
        // the detector, which sees the two long pieces only
        let dets = |_: usize| {
            pieces(
                &[(20.0, 150.0), (185.0, 320.0)],
                &[(150.0, 10.0), (175.0, 10.0)],
            )
        };
        let occ = [150..160, 175..185];
        let stub = |t: &Track| {
            let (lo, hi) = extent(t);
            lo > 156.0 && hi < 179.0 && hi - lo >= 9.0
        };
        let off = TrackParams {
            stub_length: 0.0,
            ..TrackParams::DEFAULT
        };
        let tracks = top_edge_tracks_behind(&off, &occ, dets);
        assert!(!tracks.iter().any(stub), "{tracks:?}");
        assert_eq!(tracks.len(), 2, "{tracks:?}");
        let tracks = top_edge_tracks_behind(&TrackParams::DEFAULT, &occ, dets);
        assert!(tracks.iter().any(stub), "{tracks:?}");
        // the gaps must be crossed by the occluders' own tracks: without them, nothing
        let lone = |f: usize| {
            let mut v = dets(f);
            v.truncate(2);
            v
        };
        let alone = top_edge_tracks_behind(&TrackParams::DEFAULT, &occ, lone);
        assert!(!alone.iter().any(stub), "{alone:?}");
        // the long pieces keep their tracks, and nothing spans an occluder
        assert_eq!(tracks.len(), 3, "{tracks:?}");
        for t in tracks.iter() {
            let (lo, hi) = extent(t);
            assert!(
                !((lo < 148.0 && hi > 162.0) || (lo < 173.0 && hi > 187.0)),
                "{tracks:?}"
            );
        }
    }

    #[test]
    fn no_short_tracker_beyond_an_edge_that_ends_or_continues_long() {
        // a bar edge 20..320 with one occluder at 150..165: the piece beyond is long (its
        // own detection's), and past the bar's ends there is no edge
        let dets = |_: usize| pieces(&[(20.0, 150.0), (165.0, 320.0)], &[(150.0, 15.0)]);
        let tracks = top_edge_tracks(&TrackParams::DEFAULT, 150..165, dets);
        assert_eq!(tracks.len(), 2, "{tracks:?}");
        assert!(tracks.iter().all(|t| t.line.length() > 100.0), "{tracks:?}");
    }

    #[test]
    fn fragments_of_one_edge_grow_along_it_and_merge_into_one_track() {
        // the detector sees two fragments once
        let dets = |f: usize| {
            if f == 0 {
                pieces(&[(40.0, 110.0), (210.0, 290.0)], &[])
            } else {
                pieces(&[], &[])
            }
        };
        let off = TrackParams {
            trim_contrast: 0.0,
            ..TrackParams::DEFAULT
        };
        let tracks = top_edge_tracks(&off, 0..0, dets);
        assert_eq!(tracks.len(), 2, "{tracks:?}");
        let tracks = top_edge_tracks(&TrackParams::DEFAULT, 0..0, dets);
        assert_eq!(tracks.len(), 1, "{tracks:?}");
        let (lo, hi) = extent(&tracks[0]);
        assert!(lo < 26.0 && hi > 314.0, "{tracks:?}");
        // growth stops where the edge does
        assert!(lo > 14.0 && hi < 326.0, "{tracks:?}");
    }

    #[test]
    fn supported_run_bridges_short_holes_and_prefers_the_overlapping_piece() {
        // stations 0..10 and 30..60 set, a hole of 2 at 4..6
        let mut m = 0u64;
        for i in (0..4).chain(6..10).chain(30..60) {
            m |= 1 << i;
        }
        assert_eq!(supported_run(m, 64, 2, 0, 63), Some((30, 59)));
        assert_eq!(supported_run(m, 64, 2, 0, 12), Some((0, 9)));
        assert_eq!(supported_run(m, 64, 1, 0, 8), Some((0, 3)));
        assert_eq!(supported_run(m, 64, 1, 5, 8), Some((6, 9)));
        assert_eq!(supported_run(m, 40, 30, 0, 5), Some((0, 39)));
        assert_eq!(supported_run(0, 64, 2, 0, 63), None);
    }

    #[test]
    fn evidence_sees_the_step_on_the_bright_side_and_nothing_outside_the_frame() {
        let (w, h) = (100usize, 60usize);
        let px: heapless::Vec<u8, 6000> = (0..w * h)
            .map(|i| if i / w >= 30 && i % w < 50 { 130 } else { 100 })
            .collect();
        let img = ImageView::new(&px, w, h).unwrap();
        // bright below walking +x: x 10..50 supported (30 levels ≥ 0.1·255), beyond not
        let (m, n) = step_evidence(img, &Line::new(10.0, 29.5, 90.0, 29.5), 0.1);
        assert_eq!(n, 40);
        assert_eq!(m, (1u64 << 20) - 1);
        // the other direction has the bright side above: nothing
        assert_eq!(
            step_evidence(img, &Line::new(90.0, 29.5, 10.0, 29.5), 0.1).0,
            0
        );
        // off the frame's edge no station is supported
        // (stations at x = −39, −37, … 39: those from x = 3 on are inside)
        let (m, n) = step_evidence(img, &Line::new(-40.0, 29.5, 40.0, 29.5), 0.1);
        assert_eq!((m, n), (((1u64 << 19) - 1) << 21, 40), "{m:b}");
    }

    #[test]
    fn evidence_equals_a_reference_with_rounded_and_clamped_taps() {
        // the reference rounds each tap with floor(x + ½) and clamps it into the frame;
        // step_evidence truncates, which must pick the same pixel for every station it reads
        let (w, h) = (97usize, 61usize);
        let mut rng = 12345u32;
        let mut next = || {
            rng = rng.wrapping_mul(1664525).wrapping_add(1013904223);
            rng >> 8
        };
        let px: heapless::Vec<u8, 6000> = (0..w * h).map(|_| (next() >> 16) as u8).collect();
        let img = ImageView::new(&px, w, h).unwrap();
        let reference = |l: &Line, min_step: f32| -> (u64, usize) {
            let len = l.length();
            let n = ((len * 0.5) as usize).clamp(1, STATIONS);
            let (dx, dy) = ((l.x2 - l.x1) / len, (l.y2 - l.y1) / len);
            let (nx, ny) = (-dy, dx);
            let sp = len / n as f32;
            let at = |x: f32, y: f32| -> i32 {
                let xi = math::floor(x + 0.5) as isize;
                let yi = math::floor(y + 0.5) as isize;
                i32::from(img.get_clamped(xi, yi))
            };
            let mut mask = 0u64;
            for i in 0..n {
                let u = (i as f32 + 0.5) * sp;
                let (cx, cy) = (l.x1 + u * dx, l.y1 + u * dy);
                let inside =
                    (2.5..=w as f32 - 3.5).contains(&cx) && (2.5..=h as f32 - 3.5).contains(&cy);
                if !inside {
                    continue;
                }
                let d: i32 = [1.5f32, 2.5]
                    .iter()
                    .map(|&v| at(cx + v * nx, cy + v * ny) - at(cx - v * nx, cy - v * ny))
                    .sum();
                if d as f32 >= min_step * 255.0 * 2.0 {
                    mask |= 1u64 << i;
                }
            }
            (mask, n)
        };
        let mut seen = 0u32;
        for _ in 0..4000 {
            let f = |v: u32, m: f32| (v % 100_000) as f32 / 100_000.0 * m;
            let l = Line::new(
                f(next(), 130.0) - 15.0,
                f(next(), 90.0) - 15.0,
                f(next(), 130.0) - 15.0,
                f(next(), 90.0) - 15.0,
            );
            if l.length() < 2.0 {
                continue;
            }
            let (m, n) = step_evidence(img, &l, 0.05);
            assert_eq!((m, n), reference(&l, 0.05), "{l:?}");
            seen += m.count_ones();
        }
        assert!(seen > 1000, "{seen}");
    }

    #[test]
    fn insertion_sort_is_stable_and_descending() {
        let mut v = [(1, 0.5f32), (2, 0.9), (3, 0.5), (4, f32::NAN), (5, 0.9)];
        math::sort_by_key_desc(&mut v, |x| x.1);
        let ids: [i32; 5] = v.map(|x| x.0);
        assert_eq!(ids, [2, 5, 1, 3, 4]);
    }
}
