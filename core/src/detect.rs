//! The line detector: Canny → Hough segments → Gabor strength → detections (SPEC §3.5–6,
//! thesis §3.2.3–3.2.4).
//!
//! 1. [`crate::canny`] edge map of the preprocessed frame (σ = 3, MATLAB's automatic
//!    thresholds by default).
//! 2. [`crate::hough`] segments: θ 2°, ρ 3 px, peaks, runs joined across `fill_gap`,
//!    kept from `min_length`, overlapping ones merged.
//! 3. [`crate::gabor::strength`] G of each segment. The Hough lines carry no gradient
//!    sign; G's sign does: a negative G means the bright side is on the other side, so
//!    p1 and p2 are swapped (and G negated) to follow the bright-side convention of
//!    [`crate::geometry`]. The top and bottom edges of a bar come out as opposite lines.
//! 4. Segments with G ≥ `gamma_detect` (thesis: 0.02) are the detections, strongest
//!    first. When more than [`D_MAX`] qualify the weakest are dropped and counted.
//! 5. Beyond the thesis, and off by default (`join_gap` = 0; 40 px is the tested
//!    setting), two detections of one edge separated by at most `join_gap` are joined
//!    when the gap still shows the edge: its Gabor strength is at least `join_ratio`
//!    (0.7) times the weaker piece's (a fading stretch), where a member crossing in
//!    front leaves none (two visible edges); see [`join`]. It cuts the detector's
//!    false positives by a fifth to two fifths, but the full system's errors not.
//!
//! **Defaults for 340x185** (the thesis gives σ, the bins and γdetect; the rest are
//! choices checked by the synthetic-bar and snow tests in `tests/tests/detector.rs` and
//! explained in `docs/detector.md`): `min_votes` 20 and `min_length` 20 px (a line must
//! span 6% of the width), `fill_gap` 15 px with runs at least 70% covered by edge
//! pixels (`min_fill`, see [`crate::hough`]), at most 40 peaks per round, suppression ±1
//! bin (a bar 6 px wide still yields both edges), votes within ±10° of each pixel's
//! gradient, two rounds of voting (`rounds`: the second finds the edges whose bin
//! neighbours a stronger edge's, such as the far piece of a bar behind a crossing
//! member, 1 px off the near piece's line).
//!
//! **Cost.** One Canny run (a fixed number of passes over the frame), `rounds`
//! accumulator passes, ≤ `rounds`·`max_peaks` band walks, ≤ [`crate::hough::S_MAX`] Gabor evaluations of 96
//! taps. Bounded whatever the frame holds; see `host/benches/detect.rs` for timings.
//!
//! **Memory.** [`scratch_words`] u32 words (≤ 1.5·w·h) and w·h bytes of caller scratch
//! (the edge map); a few KiB of stack.

use crate::canny::{self, CannyParams};
use crate::gabor::{self, GaborParams};
use crate::geometry::Line;
use crate::hough::{self, HoughParams, Segments};
use crate::image::ImageView;
use crate::math;
use crate::param::{field, FieldInfo, ParamError, Tunable};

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
    /// Longest gap (px) across which two collinear detections of the same edge are
    /// joined when the gap still shows the edge (0: never).
    pub join_gap: f32,
    /// Smallest Gabor strength of the gap, as a fraction of the weaker detection's, for
    /// a join: a fading stretch keeps part of the step, an occluding member none.
    pub join_ratio: f32,
    /// Edge detection.
    pub canny: CannyParams,
    /// Line extraction.
    pub hough: HoughParams,
    /// Edge strength filters (also the default the tracker evaluates with).
    pub gabor: GaborParams,
}

impl DetectParams {
    /// Defaults (see the module doc).
    pub const DEFAULT: Self = Self {
        gamma_detect: 0.02,
        join_gap: 0.0,
        join_ratio: 0.7,
        canny: CannyParams::DEFAULT,
        hough: HoughParams::DEFAULT,
        gabor: GaborParams::DEFAULT,
    };
}

impl Default for DetectParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl Tunable for DetectParams {
    const SECTION: &'static str = "detect";
    const FIELDS: &'static [FieldInfo] = &[
        field(
            "gamma_detect",
            "minimum Gabor edge strength of a detection (contrast, 0..1)",
            0.0,
            1.0,
            false,
        ),
        field(
            "join_gap",
            "longest gap joined between collinear detections of one edge (px, 0 = never)",
            0.0,
            1000.0,
            false,
        ),
        field(
            "join_ratio",
            "smallest Gabor strength of a joined gap, as a fraction of the weaker detection's",
            0.0,
            10.0,
            false,
        ),
        field(
            "sigma",
            "Canny Gaussian standard deviation (px)",
            0.5,
            canny::SIGMA_MAX as f64,
            false,
        ),
        field(
            "decimate",
            "Canny grid: 1 full resolution; 2 gradient, suppression and hysteresis on every second pixel of the smoothed image",
            1.0,
            2.0,
            true,
        ),
        field(
            "auto_thresholds",
            "1: Canny thresholds from the frame (MATLAB rule); 0: use low/high",
            0.0,
            1.0,
            true,
        ),
        field(
            "not_edges",
            "auto thresholds: fraction of pixels below the high threshold",
            0.01,
            0.999,
            false,
        ),
        field(
            "threshold_ratio",
            "auto thresholds: low / high",
            0.01,
            1.0,
            false,
        ),
        field(
            "low",
            "absolute Canny low threshold (Sobel gray levels)",
            0.0,
            10000.0,
            false,
        ),
        field(
            "high",
            "absolute Canny high threshold (Sobel gray levels)",
            0.0,
            10000.0,
            false,
        ),
        field("theta_step", "Hough θ bin (degrees)", 0.5, 45.0, false),
        field("rho_step", "Hough ρ bin (px)", 0.5, 64.0, false),
        field(
            "dir_window",
            "θ half-range an edge pixel votes for around its gradient (degrees; 90 = all)",
            0.0,
            90.0,
            false,
        ),
        field(
            "min_votes",
            "fewest votes of a Hough peak",
            1.0,
            100000.0,
            true,
        ),
        field(
            "max_peaks",
            "most Hough peaks per frame",
            1.0,
            hough::P_MAX as f64,
            true,
        ),
        field(
            "rounds",
            "Hough rounds: later ones vote with the edge pixels no segment took",
            1.0,
            hough::ROUNDS_MAX as f64,
            true,
        ),
        field(
            "suppress_theta",
            "peak suppression half-size along θ (bins)",
            0.0,
            90.0,
            true,
        ),
        field(
            "suppress_rho",
            "peak suppression half-size along ρ (bins)",
            0.0,
            100.0,
            true,
        ),
        field(
            "fill_gap",
            "largest gap bridged inside a segment (px)",
            0.0,
            1000.0,
            false,
        ),
        field(
            "min_length",
            "shortest segment kept (px)",
            2.0,
            1000.0,
            false,
        ),
        field(
            "border_length",
            "shortest segment kept when an end reaches the frame border (px)",
            2.0,
            1000.0,
            false,
        ),
        field(
            "weak_length",
            "shortest segment of the line-hysteresis round over Canny's refused weak pixels (px; 0 = off)",
            0.0,
            1000.0,
            false,
        ),
        field(
            "merge_distance",
            "largest endpoint distance from another segment's line for a merge (px)",
            0.0,
            50.0,
            false,
        ),
        field(
            "merge_angle",
            "largest angle between merged segments (degrees)",
            0.0,
            45.0,
            false,
        ),
        field(
            "min_fill",
            "smallest fraction of a segment's extent holding edge pixels",
            0.0,
            1.0,
            false,
        ),
        field(
            "gabor_width_per_length",
            "Gabor tap spacing across the edge per px of segment length",
            0.0,
            1.0,
            false,
        ),
        field(
            "gabor_min_step",
            "smallest Gabor tap spacing across the edge (px)",
            0.5,
            8.0,
            false,
        ),
        field(
            "gabor_max_step",
            "largest Gabor tap spacing across the edge (px)",
            0.5,
            8.0,
            false,
        ),
        field(
            "gabor_k",
            "number of small filters of the modified Gabor",
            2.0,
            gabor::K_MAX as f64,
            true,
        ),
        field(
            "gabor_percentile",
            "percentile of the small filters' ratios (modified Gabor)",
            0.0,
            100.0,
            false,
        ),
        field(
            "gabor_min_strength",
            "full-filter response below which the modified Gabor is 0",
            0.0,
            1.0,
            false,
        ),
    ];

    fn get(&self, name: &str) -> Option<f64> {
        let c = &self.canny;
        let h = &self.hough;
        Some(match name {
            "gamma_detect" => self.gamma_detect as f64,
            "join_gap" => self.join_gap as f64,
            "join_ratio" => self.join_ratio as f64,
            "sigma" => c.sigma as f64,
            "decimate" => c.decimate as f64,
            "auto_thresholds" => c.auto as u8 as f64,
            "not_edges" => c.not_edges as f64,
            "threshold_ratio" => c.ratio as f64,
            "low" => c.low as f64,
            "high" => c.high as f64,
            "theta_step" => h.theta_step as f64,
            "rho_step" => h.rho_step as f64,
            "dir_window" => h.dir_window as f64,
            "min_votes" => h.min_votes as f64,
            "max_peaks" => h.max_peaks as f64,
            "rounds" => h.rounds as f64,
            "suppress_theta" => h.suppress_theta as f64,
            "suppress_rho" => h.suppress_rho as f64,
            "fill_gap" => h.fill_gap as f64,
            "min_length" => h.min_length as f64,
            "border_length" => h.border_length as f64,
            "weak_length" => h.weak_length as f64,
            "merge_distance" => h.merge_distance as f64,
            "merge_angle" => h.merge_angle as f64,
            "min_fill" => h.min_fill as f64,
            n => match n.strip_prefix("gabor_") {
                Some(g) => self.gabor.get(g)?,
                None => return None,
            },
        })
    }

    fn set_unchecked(&mut self, name: &str, value: f64) {
        let v = value as f32;
        let c = &mut self.canny;
        let h = &mut self.hough;
        match name {
            "gamma_detect" => self.gamma_detect = v,
            "join_gap" => self.join_gap = v,
            "join_ratio" => self.join_ratio = v,
            "sigma" => c.sigma = v,
            "decimate" => c.decimate = value as u8,
            "auto_thresholds" => c.auto = value != 0.0,
            "not_edges" => c.not_edges = v,
            "threshold_ratio" => c.ratio = v,
            "low" => c.low = v,
            "high" => c.high = v,
            "theta_step" => h.theta_step = v,
            "rho_step" => h.rho_step = v,
            "dir_window" => h.dir_window = v,
            "min_votes" => h.min_votes = value as u32,
            "max_peaks" => h.max_peaks = value as usize,
            "rounds" => h.rounds = value as usize,
            "suppress_theta" => h.suppress_theta = value as usize,
            "suppress_rho" => h.suppress_rho = value as usize,
            "fill_gap" => h.fill_gap = v,
            "min_length" => h.min_length = v,
            "border_length" => h.border_length = v,
            "weak_length" => h.weak_length = v,
            "merge_distance" => h.merge_distance = v,
            "merge_angle" => h.merge_angle = v,
            "min_fill" => h.min_fill = v,
            n => {
                if let Some(g) = n.strip_prefix("gabor_") {
                    self.gabor.set_unchecked(g, value);
                }
            }
        }
    }

    fn validate_rules(&self) -> Result<(), ParamError> {
        if self.canny.low > self.canny.high {
            return Err(ParamError::Inconsistent {
                field: "low",
                rule: "the low Canny threshold must not exceed the high one",
            });
        }
        self.gabor.validate_rules().map_err(|e| match e {
            ParamError::Inconsistent { .. } => ParamError::Inconsistent {
                field: "gabor_min_step",
                rule: "gabor_min_step must not exceed gabor_max_step",
            },
            other => other,
        })
    }
}

/// What the detector did on one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DetectCounters {
    /// Candidate segments evaluated (after merging).
    pub candidates: u32,
    /// Detections dropped because the list was full (weakest first).
    pub dropped: u32,
    /// Canny edge pixels.
    pub edge_pixels: u32,
    /// Hough peaks taken.
    pub peaks: u32,
    /// Hough peaks or peak candidates beyond their caps.
    pub peaks_dropped: u32,
    /// Segments beyond the segment list's capacity.
    pub segments_dropped: u32,
    /// Frames skipped because the scratch or the bins did not fit (0 or 1 per frame).
    pub skipped: u32,
    /// Pairs of detections of one edge joined across a gap.
    pub joined: u32,
}

impl DetectCounters {
    /// All zero.
    pub const ZERO: Self = Self {
        candidates: 0,
        dropped: 0,
        edge_pixels: 0,
        peaks: 0,
        peaks_dropped: 0,
        segments_dropped: 0,
        skipped: 0,
        joined: 0,
    };

    /// Adds `o` into `self` (saturating), for running totals.
    pub fn add(&mut self, o: &DetectCounters) {
        self.candidates = self.candidates.saturating_add(o.candidates);
        self.dropped = self.dropped.saturating_add(o.dropped);
        self.edge_pixels = self.edge_pixels.saturating_add(o.edge_pixels);
        self.peaks = self.peaks.saturating_add(o.peaks);
        self.peaks_dropped = self.peaks_dropped.saturating_add(o.peaks_dropped);
        self.segments_dropped = self.segments_dropped.saturating_add(o.segments_dropped);
        self.joined = self.joined.saturating_add(o.joined);
        self.skipped = self.skipped.saturating_add(o.skipped);
    }
}

/// `u32` scratch words the detector needs for a `w`×`h` frame (Canny's need, which
/// also holds the Hough accumulator at the default bins): 1.5·w·h for frames of at
/// least 64x24.
pub const fn scratch_words(w: usize, h: usize) -> usize {
    canny::scratch_words(w, h)
}

/// Detects lines in `img` into `out` (cleared first), strongest first. `words` needs
/// [`scratch_words`] words and `bytes` w·h bytes; with less (or with Hough bins too fine
/// for the scratch) the frame yields no detections and `skipped` = 1.
///
/// ```
/// use snowline_core::detect::{detect, scratch_words, DetectParams, Detections};
/// use snowline_core::image::ImageView;
/// let (w, h) = (120, 80);
/// // a bright block (contrast 30) on a dark background: four straight edges
/// let px: Vec<u8> = (0..w * h)
///     .map(|i| if (20..100).contains(&(i % w)) && (25..60).contains(&(i / w)) { 60 } else { 30 })
///     .collect();
/// let img = ImageView::new(&px, w, h).unwrap();
/// let mut words = vec![0u32; scratch_words(w, h)];
/// let mut bytes = vec![0u8; w * h];
/// let mut out = Detections::new();
/// let c = detect(img, &DetectParams::DEFAULT, &mut words, &mut bytes, &mut out);
/// assert!(out.len() >= 4 && c.dropped == 0);
/// // the top edge runs left to right (bright side below it)
/// let top = out.iter().find(|d| (d.line.y1 - 24.5).abs() < 1.5 && (d.line.y2 - 24.5).abs() < 1.5).unwrap();
/// assert!(top.line.x2 > top.line.x1 && (top.strength - 30.0 / 255.0).abs() < 0.02);
/// ```
pub fn detect(
    img: ImageView<'_, u8>,
    params: &DetectParams,
    words: &mut [u32],
    bytes: &mut [u8],
    out: &mut Detections,
) -> DetectCounters {
    out.clear();
    let mut c = DetectCounters::ZERO;
    let (w, h) = (img.width(), img.height());
    // 1. edges
    let stats = match canny::canny(img.data(), w, h, &params.canny, words, bytes) {
        Ok(s) => s,
        Err(_) => {
            c.skipped = 1;
            return c;
        }
    };
    c.edge_pixels = stats.edge_pixels;
    // 2. segments
    let mut segs = Segments::new();
    let hc = match hough::segments(bytes, w, h, &params.hough, words, &mut segs) {
        Ok(hc) => hc,
        Err(_) => {
            c.skipped = 1;
            return c;
        }
    };
    c.peaks = hc.peaks;
    c.peaks_dropped = hc.peaks_dropped.saturating_add(hc.candidates_dropped);
    c.segments_dropped = hc.segments_dropped;
    // 3–4. strength, orientation, threshold, capacity
    for s in segs.iter() {
        c.candidates += 1;
        let g = gabor::strength(img, s, &params.gabor);
        let (line, g) = if g < 0.0 { (s.reversed(), -g) } else { (*s, g) };
        if g.is_nan() || g < params.gamma_detect {
            continue;
        }
        let d = Detection { line, strength: g };
        if let Err(d) = out.push(d) {
            // full: replace the weakest when stronger
            c.dropped += 1;
            let weakest = out
                .iter_mut()
                .min_by(|a, b| a.strength.total_cmp(&b.strength));
            if let Some(wk) = weakest {
                if d.strength > wk.strength {
                    *wk = d;
                }
            }
        }
    }
    c.joined = join(img, params, out);
    out.sort_unstable_by(|a, b| b.strength.total_cmp(&a.strength));
    c
}

/// Step 5: joins pairs of detections of one edge separated by a gap of at most
/// `join_gap` px where the edge is still there — same bright side, directions within
/// the Hough `merge_angle`, the shorter's endpoints within `merge_distance` of the
/// longer's line, and the Gabor strength of the gap segment at least `join_ratio` times
/// the weaker's. The joined line runs along the longer's line over both, with its own
/// strength (kept only if it still passes `gamma_detect`). Returns the number of joins.
///
/// Why: the Hough walk ends a run at a gap longer than `fill_gap` whatever caused it.
/// Where a member crosses in front, the edge is gone (the gap's step is zero), and the
/// two pieces are two visible edges; where the edge only fades (it passes in front of a
/// brighter, farther member, or the light falls off), it is one edge, and two
/// detections of it are one false positive under SPEC §5's one-to-one matching.
///
/// Cost: each join removes a detection, and each pass over the pairs either joins or
/// ends, so at most D_MAX passes of D_MAX²/2 cheap tests and one Gabor evaluation per
/// candidate gap.
fn join(img: ImageView<'_, u8>, params: &DetectParams, out: &mut Detections) -> u32 {
    // validated finite and ≥ 0
    if params.join_gap <= 0.0 {
        return 0;
    }
    let h = &params.hough;
    let cos_max = math::cos(h.merge_angle * (core::f32::consts::PI / 180.0));
    let mut joined = 0u32;
    loop {
        let mut found = None;
        'pairs: for i in 0..out.len() {
            for j in i + 1..out.len() {
                let (Some(a), Some(b)) = (out.get(i), out.get(j)) else {
                    continue;
                };
                if let Some(d) = join_pair(img, params, cos_max, a, b) {
                    found = Some((i, j, d));
                    break 'pairs;
                }
            }
        }
        let Some((i, j, d)) = found else {
            return joined;
        };
        if let Some(slot) = out.get_mut(i) {
            *slot = d;
        }
        out.swap_remove(j);
        joined += 1;
    }
}

/// The join of `a` and `b` when [`join`]'s rule allows it.
fn join_pair(
    img: ImageView<'_, u8>,
    params: &DetectParams,
    cos_max: f32,
    a: &Detection,
    b: &Detection,
) -> Option<Detection> {
    let (long, short) = if a.line.length() >= b.line.length() {
        (a, b)
    } else {
        (b, a)
    };
    let (l, s) = (&long.line, &short.line);
    let ll = l.length();
    let ls = s.length();
    if !(ll > 0.0 && ls > 0.0) {
        return None;
    }
    let (ux, uy) = ((l.x2 - l.x1) / ll, (l.y2 - l.y1) / ll);
    // same bright side: the directions agree (signed)
    if ((s.x2 - s.x1) * ux + (s.y2 - s.y1) * uy) / ls < cos_max {
        return None;
    }
    let along = |x: f32, y: f32| (x - l.x1) * ux + (y - l.y1) * uy;
    let across = |x: f32, y: f32| math::abs(-(x - l.x1) * uy + (y - l.y1) * ux);
    let md = params.hough.merge_distance;
    if across(s.x1, s.y1) > md || across(s.x2, s.y2) > md {
        return None;
    }
    let (t0, t1) = (along(s.x1, s.y1), along(s.x2, s.y2));
    let (lo, hi) = (t0.min(t1), t0.max(t1));
    // the gap between the facing ends, along the longer's line
    let (g0, g1) = crate::geometry::facing_gap(lo, hi, ll)?;
    if g1 - g0 > params.join_gap || g1 <= g0 {
        return None;
    }
    let at = |t: f32| (l.x1 + t * ux, l.y1 + t * uy);
    let ((x0, y0), (x1, y1)) = (at(g0), at(g1));
    let gap = gabor::strength(img, &Line::new(x0, y0, x1, y1), &params.gabor);
    // a NaN strength joins nothing
    let strong = gap >= params.join_ratio * long.strength.min(short.strength);
    if !strong {
        return None;
    }
    let ((x0, y0), (x1, y1)) = (at(lo.min(0.0)), at(hi.max(ll)));
    let line = Line::new(x0, y0, x1, y1);
    let g = gabor::strength(img, &line, &params.gabor);
    if g.is_nan() || g < params.gamma_detect {
        return None;
    }
    Some(Detection { line, strength: g })
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 96;
    const H: usize = 64;

    /// A step edge along y = 30 (bright below) from x = 10 to 150, with x in 60..90
    /// either faded to `keep` of its contrast or covered by a bright member in front.
    fn gap_scene(keep: f32, occluded: bool) -> [u8; 160 * 60] {
        let mut img = [30u8; 160 * 60];
        for y in 0..60 {
            for x in 10..150 {
                let gap = (60..90).contains(&x);
                let v = if gap && occluded && (15..45).contains(&y) {
                    60.0
                } else if y < 30 {
                    30.0
                } else if gap {
                    30.0 + 30.0 * keep
                } else {
                    60.0
                };
                img[y * 160 + x] = v as u8;
            }
        }
        img
    }

    fn pieces(img: ImageView<'_, u8>) -> Detections {
        let mut out = Detections::new();
        for l in [
            Line::new(12.0, 29.5, 58.0, 29.5),
            Line::new(92.0, 29.5, 148.0, 29.5),
        ] {
            let strength = gabor::strength(img, &l, &GaborParams::DEFAULT);
            assert!(strength > 0.08, "{strength}");
            out.push(Detection { line: l, strength }).unwrap();
        }
        out
    }

    #[test]
    fn a_faded_stretch_is_joined_and_an_occluded_one_is_not() {
        // the join is off by default (docs/detector.md); the tested setting
        let p = DetectParams {
            join_gap: 40.0,
            ..DetectParams::DEFAULT
        };
        // faded to 80%: one edge, one detection over both pieces
        let px = gap_scene(0.8, false);
        let img = ImageView::new(&px, 160, 60).unwrap();
        let mut out = pieces(img);
        assert_eq!(join(img, &p, &mut out), 1);
        assert_eq!(out.len(), 1);
        let l = out[0].line;
        assert!(
            math::abs(l.x1 - 12.0) < 0.5 && math::abs(l.x2 - 148.0) < 0.5,
            "{l:?}"
        );
        assert!(
            math::abs(l.y1 - 29.5) < 0.1 && math::abs(l.y2 - 29.5) < 0.1,
            "{l:?}"
        );
        // faded to 40%: below join_ratio 0.7, two edges
        let px = gap_scene(0.4, false);
        let img = ImageView::new(&px, 160, 60).unwrap();
        let mut out = pieces(img);
        assert_eq!(join(img, &p, &mut out), 0);
        assert_eq!(out.len(), 2);
        // a member in front: the step is gone over the gap, two visible edges
        let px = gap_scene(1.0, true);
        let img = ImageView::new(&px, 160, 60).unwrap();
        let mut out = pieces(img);
        assert_eq!(join(img, &p, &mut out), 0);
        assert_eq!(out.len(), 2);
        // joining off (the default), or a gap longer than join_gap: nothing joined
        let px = gap_scene(0.8, false);
        let img = ImageView::new(&px, 160, 60).unwrap();
        let mut out = pieces(img);
        assert_eq!(join(img, &DetectParams::DEFAULT, &mut out), 0);
        for (gap, ratio) in [(0.0, 0.7), (30.0, 0.7)] {
            let q = DetectParams {
                join_gap: gap,
                join_ratio: ratio,
                ..DetectParams::DEFAULT
            };
            let mut out = pieces(img);
            assert_eq!(join(img, &q, &mut out), 0, "{gap}");
        }
        // the other bright side (a reversed piece) is another edge
        let mut out = pieces(img);
        out[1].line = out[1].line.reversed();
        assert_eq!(join(img, &p, &mut out), 0);
    }

    #[test]
    fn tunable_table_round_trips_every_field() {
        let mut p = DetectParams::DEFAULT;
        for f in DetectParams::FIELDS {
            let v = p
                .get(f.name)
                .unwrap_or_else(|| panic!("{} unreadable", f.name));
            assert!(f.check(v).is_ok(), "default of {} out of its range", f.name);
            let new = if f.integer {
                f.min
            } else {
                0.5 * (f.min + f.max)
            };
            p.set(f.name, new).unwrap();
            let back = p.get(f.name).unwrap();
            assert!((back - new).abs() < 1e-3 * (1.0 + new.abs()), "{}", f.name);
        }
        assert!(DetectParams::DEFAULT.validate().is_ok());
        let mut q = DetectParams::DEFAULT;
        q.canny.low = 9.0;
        q.canny.high = 3.0;
        assert!(matches!(
            q.validate(),
            Err(ParamError::Inconsistent { field: "low", .. })
        ));
    }

    #[test]
    fn bar_edges_come_out_as_two_opposite_lines() {
        // bright horizontal bar rows 25..=36 on a dark frame
        let mut px = [40u8; W * H];
        for y in 25..37 {
            for x in 10..86 {
                px[y * W + x] = 70;
            }
        }
        let img = ImageView::new(&px, W, H).unwrap();
        let mut words = [0u32; scratch_words(W, H)];
        let mut bytes = [0u8; W * H];
        let mut out = Detections::new();
        detect(
            img,
            &DetectParams::DEFAULT,
            &mut words,
            &mut bytes,
            &mut out,
        );
        let horiz: heapless::Vec<&Detection, 8> = out
            .iter()
            .filter(|d| (d.line.y2 - d.line.y1).abs() < 2.0 && d.line.length() > 40.0)
            .take(8)
            .collect();
        let top = horiz
            .iter()
            .find(|d| (d.line.y1 - 24.5).abs() < 1.5)
            .unwrap();
        let bot = horiz
            .iter()
            .find(|d| (d.line.y1 - 36.5).abs() < 1.5)
            .unwrap();
        // top: bright below, runs left to right; bottom: bright above, right to left
        assert!(top.line.x2 > top.line.x1);
        assert!(bot.line.x2 < bot.line.x1);
        assert!((top.strength - 30.0 / 255.0).abs() < 0.02);
        assert!(crate::similarity::similarity(&top.line, &bot.line).is_infinite());
    }

    #[test]
    fn blank_and_tiny_scratch_give_nothing_and_count_the_skip() {
        let px = [128u8; W * H];
        let img = ImageView::new(&px, W, H).unwrap();
        let mut words = [0u32; scratch_words(W, H)];
        let mut bytes = [0u8; W * H];
        let mut out = Detections::new();
        let c = detect(
            img,
            &DetectParams::DEFAULT,
            &mut words,
            &mut bytes,
            &mut out,
        );
        assert!(out.is_empty());
        assert_eq!(c.skipped, 0);
        let mut few = [0u32; 16];
        let c = detect(img, &DetectParams::DEFAULT, &mut few, &mut bytes, &mut out);
        assert_eq!(c.skipped, 1);
        assert!(out.is_empty());
    }

    #[test]
    fn more_qualifying_lines_than_capacity_keep_the_strongest() {
        // 8 rows of 8 bars (30x10 px, contrast rising bar by bar): 16 horizontal lines
        // of 8 segments each, well over the detection capacity
        const WW: usize = 340;
        const HH: usize = 185;
        let mut px = [20u8; WW * HH];
        for y in 0..HH {
            for x in 0..WW {
                let (bx, by) = (x.wrapping_sub(10) / 40, y.wrapping_sub(6) / 22);
                let (ix, iy) = (x.wrapping_sub(10) % 40, y.wrapping_sub(6) % 22);
                if bx < 8 && by < 8 && ix < 30 && iy < 10 {
                    px[y * WW + x] = 40 + (by * 8 + bx) as u8;
                }
            }
        }
        let img = ImageView::new(&px, WW, HH).unwrap();
        let mut words = [0u32; scratch_words(WW, HH)];
        let mut bytes = [0u8; WW * HH];
        let mut out = Detections::new();
        let p = DetectParams {
            hough: HoughParams {
                max_peaks: 64,
                ..HoughParams::DEFAULT
            },
            canny: CannyParams {
                sigma: 1.5,
                ..CannyParams::DEFAULT
            },
            ..DetectParams::DEFAULT
        };
        let c = detect(img, &p, &mut words, &mut bytes, &mut out);
        assert!(out.len() <= D_MAX);
        // sorted strongest first
        assert!(out.windows(2).all(|w| w[0].strength >= w[1].strength));
        assert!(c.dropped > 0, "{c:?}");
        assert_eq!(out.len(), D_MAX);
        // every kept detection is at least as strong as any dropped qualifying one: the
        // weakest kept beats the gamma bar, and the list holds the top D_MAX strengths
        let weakest = out.last().unwrap().strength;
        assert!(weakest >= p.gamma_detect);
        assert!(c.candidates as usize > D_MAX);
    }
}
