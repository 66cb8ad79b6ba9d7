//! Hough transform line segments from a Canny edge map (SPEC §3.5, thesis §3.2.3).
//!
//! 1. **Vote.** Each edge pixel votes in the (θ, ρ) accumulator, ρ = (x − cx) cos θ +
//!    (y − cy) sin θ about the frame centre, θ in [0°, 180°) in `theta_step` bins
//!    (thesis: 2°), ρ in `rho_step` bins (thesis: 3 px). Beyond the thesis, a pixel votes
//!    only for the θ bins within `dir_window` of its own gradient direction (Canny gives
//!    it, see [`crate::canny::direction`]): a line's edge pixels have their gradient
//!    along its normal, so the peaks are the same while the votes cost 2·window/step + 1
//!    bins instead of 180°/step (11 instead of 90 at the defaults), and pixels on a
//!    curve cannot pile up in bins across them. `dir_window` = 90° votes everywhere,
//!    as MATLAB's `hough` does.
//! 2. **Peaks.** Bins with at least `min_votes` votes that are maxima of their 3x3
//!    neighbourhood become candidates (at most [`C_MAX`]; when full, the weaker half is
//!    dropped and counted, and the entry bar rises). Candidates are taken strongest
//!    first, each suppressing the (2·`suppress_theta` + 1) x (2·`suppress_rho` + 1) bins
//!    around it (θ wraps to 180° with ρ mirrored), up to `max_peaks` (the rest counted):
//!    MATLAB's `houghpeaks` run greedily on a sorted list.
//! 3. **Segments.** For each peak, walk the band of pixels whose (θ, ρ) vote fell in the
//!    peak's bin, in order along the line (one column or row at a time, so each pixel is
//!    visited once). Members closer than `fill_gap` along the line join one run; runs at
//!    least `min_length` long (`border_length` when an end lies within [`BORDER_REACH`]
//!    of the frame's border) become segments: the total-least-squares line through their
//!    pixels, between the projections of the first and last pixel (sub-pixel, where
//!    MATLAB's `houghlines` returns the two end pixels). A kept segment's pixels are
//!    marked used, so a later peak of the same edge cannot extract it again. At most
//!    [`S_MAX`] segments (the rest counted).
//! 4. **Rounds.** Steps 1–3 run `rounds` times (default 2). Each later round votes
//!    only with the edge pixels no segment has taken, and skips the bins the round
//!    before walked. The 3x3 maximum rule and the ±1-bin suppression of step 2 keep one
//!    peak per edge, but they also hide a second edge whose bin neighbours a stronger
//!    one's: the two edges of a cable 3 px wide, or the far piece of a bar behind a
//!    crossing member when it lies 1 px off the near piece's line (seen on `inspection`:
//!    a 133 px edge lost that way). Its pixels were never taken, so the next round
//!    finds it. See `docs/detector.md` ("Hough rounds") for what it changes on clips.
//!    The second round's accumulator is the first's less the votes of the pixels the
//!    first took: when those are fewer than the untaken ones (snow: most edge pixels
//!    belong to no segment), their votes are taken back out instead of every untaken
//!    pixel voting again. The counts are the same integers either way (tested), so the
//!    choice changes no output, only the work.
//! 5. **Line hysteresis** (`weak_length` > 0, default 20 px). Canny's map keeps the weak
//!    pixels its hysteresis refused ([`canny::WEAK_REFUSED`]: above the low threshold,
//!    no chain to a strong pixel). One more round of steps 1–3 votes with them only,
//!    each becoming an edge pixel as it votes; its walks take them together with the
//!    untaken edge pixels and keep runs of at least `weak_length` (and `min_length`,
//!    border pieces too). A faint edge under a frame's
//!    automatic thresholds is believed when it is long and straight, where Canny asks
//!    for a connected strong pixel; snow rings are short and curved. See
//!    `docs/detector.md` ("Line hysteresis").
//! 6. **Merge.** Segments of one edge (unsigned angle within `merge_angle`, the shorter's
//!    endpoints within `merge_distance` of the longer's line, overlapping or with a gap
//!    below `fill_gap`) become one, along the longer's line over their union.
//!
//! **Gaps and snow.** Real edges break: a snow particle in front, a crossing member, a
//! stretch where the contrast dips below Canny's low threshold. A short `fill_gap`
//! leaves an edge in fragments (each a false positive under the one-to-one scoring of
//! SPEC §5), a long one chains snow blobs into lines. Both are handled by bridging
//! gaps up to `fill_gap` = 15 px and then refusing runs whose extent is less than
//! `min_fill` = 70% covered by edge pixels (counted per major-axis step). Measured with
//! `snowline run` + `snowline eval` on synthetic clips of seed 7 (not the report's
//! seed), 200 frames, against the earlier `fill_gap` = 5 without `min_fill`:
//! detector false positives fell from 30% to 8% of the truth on `inspection` (FN 42%
//! both), from 25% to 6% on `fast_motion`, 29% to 15% on `heavy_snow`; on the real snow
//! clip `mbari-midwater-snow` (60 frames, no background) 11 → 8 false detections,
//! where `fill_gap` = 15 alone gave 148.
//!
//! **Cost.** Per round: votes ≤ edge pixels × (2·window/step + 1) (later rounds only
//! the untaken pixels, the line-hysteresis round only the refused weak ones); one pass
//! over the accumulator; per peak a walk of at most the frame's diagonal × (band height
//! ≤ ρ step·√2 + 1). Then the merge, ≤ [`S_MAX`]²/2 pair tests. All bounded by the
//! frame size, `rounds` + 1 and the capacities.
//!
//! **Memory.** The accumulator (nθ·nρ u32) in the word scratch; everything else is a few
//! KiB of fixed arrays on the stack.

use crate::canny::{self, EDGE};
use crate::geometry::Line;
use crate::math;

/// Distance (px) from the frame border within which a segment's end counts as reaching
/// it, for [`HoughParams::border_length`]: two σ of the default Canny smoothing, about
/// where the renormalised border smoothing stops placing edges.
pub const BORDER_REACH: f32 = 6.0;
/// Capacity of the peak candidate list.
pub const C_MAX: usize = 256;
/// Largest `max_peaks`.
pub const P_MAX: usize = 64;
/// Largest `rounds`.
pub const ROUNDS_MAX: usize = 3;
/// Capacity of the segment list.
pub const S_MAX: usize = 128;
/// Largest number of θ bins (θ step ≥ 0.5°).
pub const THETA_BINS_MAX: usize = 360;

/// Edge byte state of a pixel already used by a segment.
const USED: u8 = 0x80;

/// Hough configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoughParams {
    /// θ bin width (degrees).
    pub theta_step: f32,
    /// ρ bin width (px).
    pub rho_step: f32,
    /// Half-width of the θ range an edge pixel votes for around its gradient direction
    /// (degrees; 90 = all θ).
    pub dir_window: f32,
    /// Fewest votes of a peak.
    pub min_votes: u32,
    /// Most peaks per round (≤ [`P_MAX`]).
    pub max_peaks: usize,
    /// Rounds of voting (1..=[`ROUNDS_MAX`]): each round after the first votes with the
    /// edge pixels no segment has taken yet, so an edge whose (θ, ρ) bin neighbours a
    /// stronger edge's (not a 3x3 maximum in round one) gets its own peak.
    pub rounds: usize,
    /// Peak suppression half-size along θ (bins).
    pub suppress_theta: usize,
    /// Peak suppression half-size along ρ (bins).
    pub suppress_rho: usize,
    /// Largest gap (px along the line) bridged inside one segment.
    pub fill_gap: f32,
    /// Shortest segment kept (px).
    pub min_length: f32,
    /// Shortest segment kept when one of its ends reaches the frame border (within
    /// [`BORDER_REACH`] px): the frame cuts such an edge, so its visible length is not
    /// evidence against it. At most `min_length` has an effect.
    pub border_length: f32,
    /// Largest distance (px) of a segment's endpoints from another's line for a merge.
    pub merge_distance: f32,
    /// Largest angle (degrees, unsigned) between merged segments.
    pub merge_angle: f32,
    /// Smallest fraction of a run's extent (along its major axis) that holds edge
    /// pixels: a run bridged mostly across `fill_gap`s is a chain of snow blobs.
    pub min_fill: f32,
    /// Line hysteresis: after the rounds, one more round in which the *weak* pixels
    /// Canny's hysteresis refused (above the low threshold, not connected to a strong
    /// one) vote, whose segments (of those and the untaken edge pixels) must be at
    /// least this long (px; border pieces too). 0 = off. See the module doc, step 5.
    pub weak_length: f32,
}

impl HoughParams {
    /// Defaults for 340x185 frames (thesis bins; the rest a documented choice).
    pub const DEFAULT: Self = Self {
        theta_step: 2.0,
        rho_step: 3.0,
        dir_window: 10.0,
        min_votes: 20,
        max_peaks: 40,
        rounds: 2,
        suppress_theta: 1,
        suppress_rho: 1,
        fill_gap: 15.0,
        min_length: 20.0,
        border_length: 10.0,
        merge_distance: 2.0,
        merge_angle: 5.0,
        min_fill: 0.7,
        weak_length: 20.0,
    };
}

impl Default for HoughParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Errors of [`segments`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum HoughError {
    /// The accumulator does not fit the word scratch.
    AccumulatorTooLarge {
        /// Words needed.
        needed: usize,
        /// Words given.
        given: usize,
    },
    /// The edge map is shorter than the frame.
    EdgesTooShort {
        /// Bytes needed.
        needed: usize,
        /// Bytes given.
        given: usize,
    },
    /// θ or ρ step out of range (or more than 1024 ρ bins).
    BadBins,
}

impl core::fmt::Display for HoughError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            HoughError::AccumulatorTooLarge { needed, given } => write!(
                f,
                "Hough accumulator needs {needed} words, the scratch has {given}: coarser bins"
            ),
            HoughError::EdgesTooShort { needed, given } => {
                write!(f, "edge map has {given} bytes, {needed} needed")
            }
            HoughError::BadBins => write!(f, "Hough theta/rho steps out of range"),
        }
    }
}

impl core::error::Error for HoughError {}

/// What one run did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct HoughCounters {
    /// Votes cast.
    pub votes: u32,
    /// Peaks taken.
    pub peaks: u32,
    /// Peak candidates dropped because the candidate list was full.
    pub candidates_dropped: u32,
    /// Unsuppressed peaks beyond `max_peaks`.
    pub peaks_dropped: u32,
    /// Segments beyond [`S_MAX`].
    pub segments_dropped: u32,
    /// Segments merged into another.
    pub merged: u32,
    /// Weak pixels the line-hysteresis round added (0 when it is off).
    pub weak_pixels: u32,
    /// Segments the line-hysteresis round found (before the merge).
    pub weak_segments: u32,
}

/// The frame's segments (unoriented: the Gabor stage orients them).
pub type Segments = heapless::Vec<Line, S_MAX>;

/// Accumulator geometry for a frame; the θ tables live in the word scratch (the core's
/// stack budget is small).
struct Geom<'a> {
    /// Per θ bin t: [cos θ_t · 32768 / ρ step, sin … (i32 bits): ρ bins in fixed point,
    /// half-pixel units; cos θ_t, sin θ_t (f32 bits)], 4 words.
    tab: &'a [u32],
    /// r_max / ρ step · 65536.
    off: i32,
    /// w − 1, h − 1.
    w1: i32,
    h1: i32,
    n_theta: usize,
    n_rho: usize,
    /// Largest |ρ|.
    r_max: f32,
    rho_step: f32,
    cx: f32,
    cy: f32,
    /// Half-window in θ bins.
    k: usize,
    /// [`Geom::window`] of each direction bin, as first θ bin << 16 | count (a table, so
    /// the votes do not divide per pixel).
    wins: [u32; canny::DIR_BINS],
    /// Per θ bin, the two fixed-point factors of `tab` as i16 halves (cos low, sin high),
    /// four zero words after the last bin, when every factor fits in ±32767 (`pairs16`):
    /// the SSE2 votes of [`Geom::vote`] take four bins per `pmaddwd`.
    #[cfg(target_arch = "x86_64")]
    pairs: [u32; THETA_BINS_MAX + 4],
    #[cfg(target_arch = "x86_64")]
    pairs16: bool,
}

/// (θ bins, ρ bins) for a frame, or `BadBins`.
fn dims(w: usize, h: usize, p: &HoughParams) -> Result<(usize, usize), HoughError> {
    if !(p.theta_step >= 0.5 && p.theta_step <= 45.0 && p.rho_step >= 0.5 && p.rho_step <= 64.0) {
        return Err(HoughError::BadBins);
    }
    let n_theta = ((180.0 / p.theta_step + 0.5) as usize).clamp(1, THETA_BINS_MAX);
    let r_max = math::hypot((w as f32 - 1.0) * 0.5, (h as f32 - 1.0) * 0.5);
    let n_rho = (2.0 * r_max / p.rho_step) as usize + 1;
    // peak candidates pack ρ bins in 10 bits
    if n_rho > 1024 {
        return Err(HoughError::BadBins);
    }
    Ok((n_theta, n_rho))
}

impl<'a> Geom<'a> {
    /// Fills `tab` (4 words per θ bin) and describes the accumulator.
    fn new(w: usize, h: usize, p: &HoughParams, tab: &'a mut [u32]) -> Self {
        let (n_theta, n_rho) = dims(w, h, p).unwrap_or((1, 1));
        let cx = (w as f32 - 1.0) * 0.5;
        let cy = (h as f32 - 1.0) * 0.5;
        let r_max = math::hypot(cx, cy);
        let step = 180.0 / n_theta as f32;
        let k = if p.dir_window >= 90.0 {
            n_theta
        } else {
            (math::ceil(math::clamp(p.dir_window, 0.0, 90.0) / step) as usize).min(n_theta)
        };
        let inv = 1.0 / p.rho_step;
        for (t, e) in tab.chunks_exact_mut(4).take(n_theta).enumerate() {
            let th = t as f32 * core::f32::consts::PI / n_theta as f32;
            let (s, co) = math::sin_cos(th);
            e[0] = (math::round(co * inv * 32768.0) as i32) as u32;
            e[1] = (math::round(s * inv * 32768.0) as i32) as u32;
            e[2] = co.to_bits();
            e[3] = s.to_bits();
        }
        let mut g = Self {
            tab,
            off: math::round(r_max * inv * 65536.0) as i32,
            w1: w as i32 - 1,
            h1: h as i32 - 1,
            n_theta,
            n_rho,
            r_max,
            rho_step: p.rho_step,
            cx,
            cy,
            k,
            wins: [0; canny::DIR_BINS],
            #[cfg(target_arch = "x86_64")]
            pairs: [0; THETA_BINS_MAX + 4],
            #[cfg(target_arch = "x86_64")]
            pairs16: false,
        };
        #[cfg(target_arch = "x86_64")]
        {
            let fits = |v: u32| (-32767..=32767).contains(&(v as i32));
            let mut all = n_theta <= THETA_BINS_MAX;
            for (e, q) in g.tab.chunks_exact(4).take(n_theta).zip(g.pairs.iter_mut()) {
                all &= fits(e[0]) && fits(e[1]);
                *q = (e[0] & 0xFFFF) | (e[1] << 16);
            }
            g.pairs16 = all;
        }
        for d in 0..canny::DIR_BINS {
            let (s, n) = g.window_of(d as u8);
            if let Some(v) = g.wins.get_mut(d) {
                *v = ((s as u32) << 16) | n as u32;
            }
        }
        g
    }

    /// (cos θ_t, sin θ_t).
    #[inline]
    fn cos_sin(&self, t: usize) -> (f32, f32) {
        match self.tab.get(4 * t..4 * t + 4) {
            Some(e) => (f32::from_bits(e[2]), f32::from_bits(e[3])),
            None => (1.0, 0.0),
        }
    }

    /// The bins a pixel of direction bin `d` votes for: (first θ index, count).
    #[inline]
    fn window(&self, d: u8) -> (usize, usize) {
        let v = self.wins.get(d as usize).copied().unwrap_or(0);
        ((v >> 16) as usize, (v & 0xFFFF) as usize)
    }

    /// [`Geom::window`] computed.
    fn window_of(&self, d: u8) -> (usize, usize) {
        if 2 * self.k + 1 >= self.n_theta {
            return (0, self.n_theta);
        }
        // gradient angle d·π/64 → nearest θ bin
        let c = (d as usize * self.n_theta + canny::DIR_BINS / 2) / canny::DIR_BINS;
        ((c + self.n_theta - self.k) % self.n_theta, 2 * self.k + 1)
    }

    /// The ρ bin of pixel (x, y) at θ bin `t`, in fixed point so voting and the band
    /// walk agree exactly: ⌊(ρ + r_max) / ρ step⌋ with ρ from the centre.
    #[inline]
    fn rho_bin(&self, t: usize, x: usize, y: usize) -> usize {
        let (c, s) = match self.tab.get(4 * t..4 * t + 2) {
            Some(e) => (e[0] as i32, e[1] as i32),
            None => return 0,
        };
        let xc2 = 2 * x as i32 - self.w1;
        let yc2 = 2 * y as i32 - self.h1;
        let v = (xc2 * c + yc2 * s + self.off) >> 16;
        (v.max(0) as usize).min(self.n_rho - 1)
    }

    /// One vote of pixel (x, y) in each θ bin of `from..from + count` (no wrap), ρ bins
    /// exactly as [`Geom::rho_bin`] computes them.
    #[inline]
    fn vote(&self, acc: &mut [u32], from: usize, count: usize, x: usize, y: usize) {
        #[cfg(target_arch = "x86_64")]
        if self.pairs16 {
            self.vote_sse2(acc, from, count, x, y);
            return;
        }
        self.vote_by::<false>(acc, from, count, x, y);
    }

    /// [`Geom::vote`] with SSE2, four θ bins at a time: `pmaddwd` of the pixel's
    /// (2x − (w − 1), 2y − (h − 1)), both within ±32767 (frames are below 2^15 px), with
    /// the bins' (cos, sin) factors gives the same i32 sums as the scalar products (no
    /// −32768·−32768 pair, as `pairs16` keeps the factors within ±32767, and the sums
    /// wrap alike); `+ off`, the arithmetic shift by 16 and the clamp to [0, n_ρ − 1]
    /// (`packs` saturates to ±32767, above any n_ρ ≤ 1024, then `max`, `min`) are the
    /// scalar ones. The increments are the scalar ones, one per bin.
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    #[inline]
    fn vote_sse2(&self, acc: &mut [u32], from: usize, count: usize, x: usize, y: usize) {
        use core::arch::x86_64::{
            _mm_add_epi32, _mm_loadu_si128, _mm_madd_epi16, _mm_max_epi16, _mm_min_epi16,
            _mm_packs_epi32, _mm_set1_epi16, _mm_set1_epi32, _mm_setzero_si128, _mm_srai_epi32,
            _mm_storeu_si128,
        };
        let xc2 = 2 * x as i32 - self.w1;
        let yc2 = 2 * y as i32 - self.h1;
        let xy = (xc2 as u16 as u32 | (yc2 as u16 as u32) << 16) as i32;
        let top = (self.n_rho - 1).min(1023) as i16;
        let mut base = from * self.n_rho;
        let mut t = from;
        while t < from + count {
            // four bins' factors (`pairs` has four zero words past the last bin)
            let Some(q) = self.pairs.get(t..t + 4) else {
                return;
            };
            let mut bins = [0u16; 8];
            // SAFETY: the SSE2 intrinsics' one precondition is a CPU with SSE2, which
            // every x86-64 target has (it is in the x86-64 baseline, and this function
            // only exists for x86-64); `_mm_loadu_si128` reads the 16 bytes of `q` (four
            // u32) and `_mm_storeu_si128` writes the 16 bytes of `bins` (eight u16), both
            // unaligned.
            unsafe {
                let cs = _mm_loadu_si128(q.as_ptr().cast());
                let v = _mm_srai_epi32(
                    _mm_add_epi32(
                        _mm_madd_epi16(cs, _mm_set1_epi32(xy)),
                        _mm_set1_epi32(self.off),
                    ),
                    16,
                );
                let v = _mm_packs_epi32(v, v);
                let v = _mm_min_epi16(_mm_max_epi16(v, _mm_setzero_si128()), _mm_set1_epi16(top));
                _mm_storeu_si128(bins.as_mut_ptr().cast(), v);
            }
            for &b in bins.iter().take((from + count - t).min(4)) {
                if let Some(a) = acc.get_mut(base + b as usize) {
                    *a += 1;
                }
                base += self.n_rho;
            }
            t += 4;
        }
    }

    /// [`Geom::vote`], or with `UNDO` the same bins each less one.
    #[inline]
    fn vote_by<const UNDO: bool>(
        &self,
        acc: &mut [u32],
        from: usize,
        count: usize,
        x: usize,
        y: usize,
    ) {
        let xc2 = 2 * x as i32 - self.w1;
        let yc2 = 2 * y as i32 - self.h1;
        let top = self.n_rho - 1;
        let tab = self.tab.get(4 * from..4 * (from + count)).unwrap_or(&[]);
        let mut base = from * self.n_rho;
        for e in tab.chunks_exact(4) {
            let v = (xc2 * e[0] as i32 + yc2 * e[1] as i32 + self.off) >> 16;
            if let Some(a) = acc.get_mut(base + (v.max(0) as usize).min(top)) {
                *a = if UNDO { a.saturating_sub(1) } else { *a + 1 };
            }
            base += self.n_rho;
        }
    }

    /// Takes the votes [`one_round`] cast for edge pixel (x, y) of direction bin `d` back
    /// out of `acc`.
    #[inline]
    fn unvote(&self, acc: &mut [u32], d: u8, x: usize, y: usize) {
        let (s, cnt) = self.window(d);
        let first = cnt.min(self.n_theta - s);
        self.vote_by::<true>(acc, s, first, x, y);
        self.vote_by::<true>(acc, 0, cnt - first, x, y);
    }

    /// Whether θ bin `t` is in the window of direction bin `d`.
    #[inline]
    fn in_window(&self, d: u8, t: usize) -> bool {
        let (s, n) = self.window(d);
        (t + self.n_theta - s) % self.n_theta < n
    }
}

/// A peak candidate as one sortable word: votes (13 bits, saturating), θ bin (9 bits),
/// ρ bin (10 bits). Descending order is strongest first, ties by θ then ρ.
#[inline]
fn pack(votes: u32, t: usize, r: usize) -> u32 {
    (votes.min(0x1FFF) << 19) | ((t as u32 & 0x1FF) << 10) | (r as u32 & 0x3FF)
}

#[inline]
fn unpack(p: u32) -> (u32, usize, usize) {
    (p >> 19, ((p >> 10) & 0x1FF) as usize, (p & 0x3FF) as usize)
}

/// Extracts line segments from `edges` (the [`crate::canny`] byte map of a `w`×`h`
/// frame) into `out` (cleared first), using `words` for the accumulator. Marks the
/// pixels of extracted segments in `edges` as used (they stop being
/// [`canny::is_edge`]).
pub fn segments(
    edges: &mut [u8],
    w: usize,
    h: usize,
    p: &HoughParams,
    words: &mut [u32],
    out: &mut Segments,
) -> Result<HoughCounters, HoughError> {
    segments_with(edges, w, h, p, words, out, false).map(|(c, _)| c)
}

/// [`segments`]; with `revote` every round votes afresh instead of the second starting
/// from the accumulator the first left (the same result: a test holds them equal). Also
/// returns whether the second round started from it.
fn segments_with(
    edges: &mut [u8],
    w: usize,
    h: usize,
    p: &HoughParams,
    words: &mut [u32],
    out: &mut Segments,
    revote: bool,
) -> Result<(HoughCounters, bool), HoughError> {
    out.clear();
    let n = w * h;
    if edges.len() < n {
        return Err(HoughError::EdgesTooShort {
            needed: n,
            given: edges.len(),
        });
    }
    let (n_theta, n_rho) = dims(w, h, p)?;
    let cells = n_theta * n_rho;
    // accumulator | θ tables | peak candidates
    let need = cells + 4 * n_theta + C_MAX;
    if words.len() < need {
        return Err(HoughError::AccumulatorTooLarge {
            needed: need,
            given: words.len(),
        });
    }
    let (acc, rest) = words.split_at_mut(cells);
    let (tab, rest) = rest.split_at_mut(4 * n_theta);
    let cand = rest.get_mut(..C_MAX).unwrap_or(&mut []);
    let g = Geom::new(w, h, p, tab);
    let mut c = HoughCounters::default();
    // the peaks of the round before (their bins are walked: a later round skips them)
    let mut peaks: heapless::Vec<(u16, u16), P_MAX> = heapless::Vec::new();
    let rounds = p.rounds.clamp(1, ROUNDS_MAX);
    let mut carry = Carry {
        revote: true,
        ..Carry::default()
    };
    let mut carried = false;
    for round in 0..rounds {
        one_round::<false>(
            edges, w, h, p, &g, acc, cand, &mut carry, &mut peaks, out, &mut c,
        );
        c.peaks = c.peaks.saturating_add(peaks.len() as u32);
        if peaks.is_empty() || out.is_full() {
            break;
        }
        // the second round's votes are the first's less those of the pixels its walks
        // took (the only USED pixels so far): when those are fewer than the rest, take
        // them out of the accumulator instead of voting again (the same integer counts;
        // a later round votes afresh)
        carry.revote = !(round == 0 && rounds > 1 && !revote && 2 * carry.taken < carry.live);
        carried |= !carry.revote;
        if !carry.revote {
            unvote_used(edges, w, h, &g, acc);
            carry.live = carry.live.saturating_sub(carry.taken);
        }
        carry.taken = 0;
    }
    // 5. line hysteresis: the refused weak pixels join the untaken edge pixels
    if p.weak_length > 0.0 && !out.is_full() {
        let long = p.weak_length.max(p.min_length);
        let q = HoughParams {
            min_length: long,
            border_length: long,
            ..*p
        };
        let before = out.len();
        carry.revote = true;
        one_round::<true>(
            edges, w, h, &q, &g, acc, cand, &mut carry, &mut peaks, out, &mut c,
        );
        c.peaks = c.peaks.saturating_add(peaks.len() as u32);
        c.weak_segments = (out.len() - before) as u32;
    }
    // 6. merge
    merge(out, p, &mut c);
    Ok((c, carried))
}

/// How a round's accumulator is filled, and what its walks took.
#[derive(Default)]
struct Carry {
    /// Clear the accumulator and vote (else it holds the votes of the pixels still
    /// EDGE, left by the round before).
    revote: bool,
    /// Votes in the accumulator from pixels still EDGE (what a fresh vote would count).
    live: u32,
    /// Votes of the pixels this round's walks marked used.
    taken: u32,
}

/// Takes the votes of every USED pixel of `edges` (a state only [`Band::close`] sets)
/// out of `acc`.
fn unvote_used(edges: &[u8], w: usize, h: usize, g: &Geom<'_>, acc: &mut [u32]) {
    for (y, row) in edges.chunks_exact(w).take(h).enumerate() {
        for (gi, group) in row.chunks(8).enumerate() {
            // the group's USED bytes (a short tail group has every byte looked at)
            let mut used = match <[u8; 8]>::try_from(group) {
                Ok(a) => canny::state_bytes(u64::from_le_bytes(a), USED),
                Err(_) => 0x8080_8080_8080_8080,
            };
            while used != 0 {
                let k = (used.trailing_zeros() / 8) as usize;
                used &= used - 1;
                if let Some(&e) = group.get(k).filter(|&&e| e & 0xC0 == USED) {
                    g.unvote(acc, canny::direction(e), gi * 8 + k, y);
                }
            }
        }
    }
}

/// Step 1 of [`one_round`]: every voter of `edges` votes in `acc` (the untaken edge
/// pixels; with `WEAK` the weak pixels Canny refused, each becoming an edge pixel), and
/// the votes are counted in `c.votes` and `carry.live`.
#[inline(never)]
fn vote_pass<const WEAK: bool>(
    edges: &mut [u8],
    w: usize,
    h: usize,
    g: &Geom<'_>,
    acc: &mut [u32],
    carry: &mut Carry,
    c: &mut HoughCounters,
) {
    for y in 0..h {
        let Some(row) = edges.get_mut(y * w..y * w + w) else {
            continue;
        };
        // 8 pixels at a time: the group's voters as bit 7 of their bytes (EDGE: both
        // state bits; for the weak round WEAK_REFUSED: bit 6 alone), visited in order;
        // a short tail group has every byte looked at
        for (gi, group) in row.chunks_mut(8).enumerate() {
            let state = if WEAK { canny::WEAK_REFUSED } else { EDGE };
            let mut voters = match <[u8; 8]>::try_from(&*group) {
                Ok(a) => canny::state_bytes(u64::from_le_bytes(a), state),
                Err(_) => 0x8080_8080_8080_8080,
            };
            while voters != 0 {
                let k = (voters.trailing_zeros() / 8) as usize;
                voters &= voters - 1;
                let Some(e) = group.get_mut(k) else {
                    continue;
                };
                if WEAK {
                    if *e & 0xC0 != canny::WEAK_REFUSED {
                        continue;
                    }
                    *e |= EDGE;
                    c.weak_pixels = c.weak_pixels.saturating_add(1);
                } else if *e & 0xC0 != EDGE {
                    continue;
                }
                let x = gi * 8 + k;
                let (s, cnt) = g.window(canny::direction(*e));
                // the window wraps at 180°: θ bins s.. then 0..
                let first = cnt.min(g.n_theta - s);
                g.vote(acc, s, first, x, y);
                g.vote(acc, 0, cnt - first, x, y);
                c.votes = c.votes.saturating_add(cnt as u32);
                carry.live = carry.live.saturating_add(cnt as u32);
            }
        }
    }
}

/// One round of steps 1–3 (see the module doc): votes with the untaken edge pixels,
/// skips the bins of the round before (`peaks` holds them on entry, this round's on
/// return) and walks the new peaks' bands. With `WEAK` (step 5) only the weak pixels
/// Canny refused vote, each becoming an edge pixel as it does, so the walks take them
/// together with the untaken edge pixels. Without `carry.revote` the accumulator
/// already holds the untaken pixels' votes ([`unvote_used`]); the walks add the votes of
/// the pixels they take to `carry.taken`. Not inlined: the rounds share one frame.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn one_round<const WEAK: bool>(
    edges: &mut [u8],
    w: usize,
    h: usize,
    p: &HoughParams,
    g: &Geom<'_>,
    acc: &mut [u32],
    cand: &mut [u32],
    carry: &mut Carry,
    peaks: &mut heapless::Vec<(u16, u16), P_MAX>,
    out: &mut Segments,
    c: &mut HoughCounters,
) {
    // 1. vote (later rounds: only the pixels no segment has taken are still EDGE, and
    // their votes are what the round before left in `acc`: the same counts, integers)
    if carry.revote {
        carry.live = 0;
        acc.iter_mut().for_each(|v| *v = 0);
        vote_pass::<WEAK>(edges, w, h, g, acc, carry, c);
    } else {
        c.votes = c.votes.saturating_add(carry.live);
    }
    // a bin the previous round walked holds only pixels its runs refused: walking it
    // again finds nothing, so it is no peak (and no longer hides its neighbours)
    for &(t, r) in peaks.iter() {
        if let Some(v) = acc.get_mut(t as usize * g.n_rho + r as usize) {
            *v = 0;
        }
    }
    peaks.clear();
    // 2. peaks
    let mut n_cand = 0usize;
    let mut bar = p.min_votes.max(1);
    let at = |acc: &[u32], t: isize, r: isize| -> u32 {
        // θ wraps with ρ mirrored
        let (t, r) = if t < 0 {
            (t + g.n_theta as isize, g.n_rho as isize - 1 - r)
        } else if t >= g.n_theta as isize {
            (t - g.n_theta as isize, g.n_rho as isize - 1 - r)
        } else {
            (t, r)
        };
        if r < 0 || r >= g.n_rho as isize {
            return 0;
        }
        acc.get(t as usize * g.n_rho + r as usize)
            .copied()
            .unwrap_or(0)
    };
    for t in 0..g.n_theta {
        for r in 0..g.n_rho {
            let v = acc.get(t * g.n_rho + r).copied().unwrap_or(0);
            if v < bar {
                continue;
            }
            let (ti, ri) = (t as isize, r as isize);
            let mut is_max = true;
            'nb: for dt in -1..=1isize {
                for dr in -1..=1isize {
                    if (dt, dr) != (0, 0) && at(acc, ti + dt, ri + dr) > v {
                        is_max = false;
                        break 'nb;
                    }
                }
            }
            if !is_max {
                continue;
            }
            if n_cand >= cand.len() {
                // keep the stronger half, raise the bar
                let cand = cand.get_mut(..n_cand).unwrap_or(&mut []);
                cand.sort_unstable_by(|a, b| b.cmp(a));
                let keep = cand.len() / 2;
                c.candidates_dropped = c.candidates_dropped.saturating_add((n_cand - keep) as u32);
                n_cand = keep;
                let last = keep.checked_sub(1).and_then(|i| cand.get(i)).copied();
                bar = last.map_or(bar, |l| unpack(l).0.saturating_add(1)).max(bar);
                if v < bar {
                    c.candidates_dropped = c.candidates_dropped.saturating_add(1);
                    continue;
                }
            }
            if let Some(slot) = cand.get_mut(n_cand) {
                *slot = pack(v, t, r);
                n_cand += 1;
            }
        }
    }
    let cand = cand.get_mut(..n_cand).unwrap_or(&mut []);
    cand.sort_unstable_by(|a, b| b.cmp(a));
    let cap = p.max_peaks.min(P_MAX);
    let (st, sr) = (p.suppress_theta as isize, p.suppress_rho as isize);
    for &packed in cand.iter() {
        let (_, t, r) = unpack(packed);
        let (t, r) = (t as u16, r as u16);
        let suppressed = peaks.iter().any(|&(pt, pr)| {
            let mut dt = t as isize - pt as isize;
            let mut rr = r as isize;
            let nt = g.n_theta as isize;
            if dt > nt / 2 {
                dt -= nt;
                rr = g.n_rho as isize - 1 - rr;
            } else if dt < -nt / 2 {
                dt += nt;
                rr = g.n_rho as isize - 1 - rr;
            }
            dt.abs() <= st && (rr - pr as isize).abs() <= sr
        });
        if suppressed {
            continue;
        }
        if peaks.len() >= cap {
            c.peaks_dropped = c.peaks_dropped.saturating_add(1);
            continue;
        }
        let _ = peaks.push((t, r));
    }
    // 3. segments along each peak
    for &(t, r) in peaks.iter() {
        let t = t as usize;
        let (ct, st) = g.cos_sin(t);
        let band = Band::new(g, t, r as usize, ct, st, w, h);
        if band.along_x() {
            band.extract::<true>(edges, &mut carry.taken, p, out, c);
        } else {
            band.extract::<false>(edges, &mut carry.taken, p, out, c);
        }
    }
}

/// The pixels whose vote for θ bin `t` fell in ρ bin `r`.
#[derive(Clone, Copy)]
struct Band<'a> {
    g: &'a Geom<'a>,
    t: usize,
    r: usize,
    ct: f32,
    st: f32,
    w: usize,
    h: usize,
    /// Minor coordinate of the band's two edges at major coordinate s: a0 + s·da and
    /// b0 + s·da (from ρ = (x − cx) cos θ + (y − cy) sin θ at the bin's two ρ limits).
    a0: f32,
    b0: f32,
    da: f32,
    /// Largest minor coordinate.
    top: usize,
    /// Bit d set when θ bin `t` is in the window of direction bin d ([`Geom::in_window`]).
    dirs: u64,
    /// [`Band::cross_range`]'s integer form (not on the Cortex-M7, which keeps the
    /// float form).
    #[cfg(not(target_arch = "arm"))]
    fixed: FixedEdges,
}

/// A band's two edges less and plus [`SLACK`], and their step per major-axis pixel, in
/// fixed point of [`FIX`] fraction bits.
#[cfg(not(target_arch = "arm"))]
#[derive(Clone, Copy)]
struct FixedEdges {
    lo0: i64,
    hi0: i64,
    step: i64,
}

/// Fraction bits of [`FixedEdges`].
#[cfg(not(target_arch = "arm"))]
const FIX: u32 = 24;

#[cfg(not(target_arch = "arm"))]
impl FixedEdges {
    /// The fixed-point form of the float edges a0 + s·da and b0 + s·da: lo0 =
    /// ⌊(min(a0, b0) − SLACK − 2⁻¹⁰)·2²⁴⌋, hi0 likewise above, the step da·2²⁴
    /// rounded. Against the float edges at step s the fixed ones are off by at most
    /// 2⁻²⁴ + s·2⁻²⁵ px (below 10⁻⁴ px for s < 2¹⁵) in the widening direction less
    /// the 2⁻¹⁰ px added, so each step's range holds the float range's members: a
    /// member lies at least `SLACK` − 0.02 px inside the float edges (see
    /// [`Band::cross_range`]).
    fn of(a0: f32, b0: f32, da: f32) -> Self {
        let scale = (1u64 << FIX) as f64;
        let pad = 1.0 / 1024.0;
        let (a, b) = (a0 as f64, b0 as f64);
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        let fix = |v: f64| -> i64 {
            // NaN (a degenerate band) to 0; the edges are within ±2^17 px
            if v.is_finite() {
                math::floor_f64(v * scale) as i64
            } else {
                0
            }
        };
        let slack = SLACK as f64;
        FixedEdges {
            lo0: fix(lo - slack - pad),
            hi0: fix(hi + slack + pad) + 1,
            step: fix(da as f64 + 0.5 / scale),
        }
    }
}

/// Pixels of a band step tested as one word ([`Band::step_word`]): the
/// cross range of a 3 px ρ bin is at most ⌈3·√2 + 2·[`SLACK`]⌉ + 1 = 6 px wide.
const STEP_SPAN: usize = 6;

/// Slack of the band walk each side of the band's float edges (px).
const SLACK: f32 = 0.125;

impl<'a> Band<'a> {
    fn new(g: &'a Geom<'a>, t: usize, r: usize, ct: f32, st: f32, w: usize, h: usize) -> Self {
        let lo = r as f32 * g.rho_step - g.r_max;
        let hi = lo + g.rho_step;
        let along_x = math::abs(st) >= math::abs(ct);
        // minor = (ρ − (major − c_major)·cm) / denom + c_minor
        let (cm, denom, c_major, c_minor, extent) = if along_x {
            (ct, st, g.cx, g.cy, h)
        } else {
            (st, ct, g.cy, g.cx, w)
        };
        let da = -cm / denom;
        let a0 = (lo + c_major * cm) / denom + c_minor;
        let b0 = (hi + c_major * cm) / denom + c_minor;
        Self {
            g,
            t,
            r,
            ct,
            st,
            w,
            h,
            a0,
            b0,
            da,
            top: extent.saturating_sub(1),
            dirs: (0..canny::DIR_BINS as u8)
                .filter(|&d| g.in_window(d, t))
                .fold(0u64, |m, d| m | (1u64 << (d & 63))),
            #[cfg(not(target_arch = "arm"))]
            fixed: FixedEdges::of(a0, b0, da),
        }
    }
}

/// A run of member pixels being collected.
#[derive(Default)]
struct Run {
    n: u32,
    /// distinct major-axis coordinates holding a member
    steps: u32,
    /// first and last member pixel
    first: (f32, f32),
    last: (f32, f32),
    /// major-axis coordinate of the first and last member
    s0: usize,
    s1: usize,
    /// sums relative to `first`
    sx: f32,
    sy: f32,
    sxx: f32,
    sxy: f32,
    syy: f32,
}

impl Run {
    fn add(&mut self, x: f32, y: f32, s: usize) {
        if self.n == 0 {
            self.first = (x, y);
            self.s0 = s;
            self.steps = 1;
        } else if s != self.s1 {
            self.steps += 1;
        }
        self.last = (x, y);
        self.s1 = s;
        let (dx, dy) = (x - self.first.0, y - self.first.1);
        self.n += 1;
        self.sx += dx;
        self.sy += dy;
        self.sxx += dx * dx;
        self.sxy += dx * dy;
        self.syy += dy * dy;
    }

    /// Total-least-squares line through the members, between the projections of the
    /// first and last member.
    fn fit(&self) -> Option<Line> {
        if self.n < 2 {
            return None;
        }
        let n = self.n as f32;
        let (mx, my) = (self.sx / n, self.sy / n);
        let cxx = self.sxx / n - mx * mx;
        let cxy = self.sxy / n - mx * my;
        let cyy = self.syy / n - my * my;
        // principal direction: angle ½ atan2(2 cxy, cxx − cyy)
        let a = 0.5 * math::atan2(2.0 * cxy, cxx - cyy);
        let (s, c) = math::sin_cos(a);
        let (ox, oy) = (self.first.0 + mx, self.first.1 + my);
        let proj = |p: (f32, f32)| (p.0 - ox) * c + (p.1 - oy) * s;
        let (t0, t1) = (proj(self.first), proj(self.last));
        let l = Line::new(ox + t0 * c, oy + t0 * s, ox + t1 * c, oy + t1 * s);
        l.is_finite().then_some(l)
    }
}

impl Band<'_> {
    /// Whether (x, y) is an unused edge pixel whose vote for θ bin `t` fell in bin `r`.
    #[inline]
    fn member(&self, e: u8, x: usize, y: usize) -> bool {
        if e & 0xC0 != EDGE || (self.dirs >> (canny::direction(e) & 63)) & 1 == 0 {
            return false;
        }
        self.g.rho_bin(self.t, x, y) == self.r
    }

    /// Along-line major axis: x when the line is closer to horizontal.
    fn along_x(&self) -> bool {
        // line direction (−sin θ, cos θ)
        math::abs(self.st) >= math::abs(self.ct)
    }

    /// The minor-axis range (inclusive) holding the band's pixels at major-axis
    /// coordinate `s`, with [`SLACK`] px of slack each side (membership is decided
    /// exactly by `member`; the slack only has to cover the difference between the
    /// float band edges and the fixed-point ρ bins, under 0.02 px).
    #[inline(always)]
    fn cross_range(&self, s: usize) -> (usize, usize) {
        // the Cortex-M7 multiplies 64-bit integers in several instructions: it keeps
        // the float form (0.44 M instructions a frame less)
        #[cfg(target_arch = "arm")]
        {
            self.cross_range_f32(s)
        }
        #[cfg(not(target_arch = "arm"))]
        self.cross_range_fixed(s)
    }

    /// [`Band::cross_range`] in fixed point.
    #[cfg(not(target_arch = "arm"))]
    #[inline]
    fn cross_range_fixed(&self, s: usize) -> (usize, usize) {
        // in fixed point (`FixedEdges`): an integer multiply-add and a shift per edge
        // instead of float arithmetic and conversions; the range only filters the
        // pixels `member` then decides exactly, so a range holding the float one's
        // members gives the same members in the same order
        let (f, st) = (&self.fixed, s as i64);
        let top = self.top as i64;
        let from = ((f.lo0 + st * f.step) >> FIX).clamp(0, top) as usize;
        let to = ((f.hi0 + st * f.step) >> FIX).clamp(0, top) as usize;
        (from, to)
    }

    /// [`Band::cross_range`] in floats with [`SLACK`] (the Cortex-M7's form, and the
    /// reference of the test that the fixed-point ranges hold the same members).
    #[cfg_attr(not(any(target_arch = "arm", test)), allow(dead_code))]
    #[inline(always)]
    fn cross_range_f32(&self, s: usize) -> (usize, usize) {
        let s = s as f32;
        let a = self.a0 + s * self.da;
        let b = self.b0 + s * self.da;
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        // clamp(v, 0, top) floored: truncation and max(0) take negative values (and
        // NaN, which `trunc_i32` sends to i32::MIN) to 0 and floor the rest, then the
        // top is clamped in integers. |a|, |b| < 2^17 (|da| ≤ 1 along the major axis,
        // which has |denominator| ≥ ½√2, and s < 2^15), well inside `trunc_i32`'s range,
        // where it is the cast; one instruction instead of the cast's fix-ups
        let top = self.top;
        let from = (math::trunc_i32(a - SLACK).max(0) as usize).min(top);
        let to = (math::trunc_i32(b + SLACK).max(0) as usize).min(top);
        (from, to)
    }

    /// Walks the band in order along the line (`ALONG_X` = [`Band::along_x`]: one
    /// specialised walk per axis, so the pixel index steps by constants).
    #[inline(never)]
    fn extract<const ALONG_X: bool>(
        &self,
        edges: &mut [u8],
        taken: &mut u32,
        p: &HoughParams,
        out: &mut Segments,
        c: &mut HoughCounters,
    ) {
        let along_x = ALONG_X;
        let major = if along_x { self.w } else { self.h };
        // distance along the line per major-axis step (≤ √2)
        let per = 1.0 / math::abs(if along_x { self.st } else { self.ct }).max(0.5);
        let mut run = Run::default();
        // pixel index = s·ds + m·dm
        let (ds, dm) = if along_x { (1, self.w) } else { (self.w, 1) };
        for s in 0..major {
            let (from, to) = self.cross_range(s);
            // on the Cortex-M7 (no deep pipeline to flush, instructions are the cost)
            // the pixel walk is cheaper: `step_word` adds 0.5 M instructions a frame
            let word = if cfg!(target_arch = "arm") {
                None
            } else {
                Self::step_word(edges, s * ds, dm, from, to)
            };
            let Some((bytes, mut cand)) = word else {
                // pixel by pixel (a wide band, or the Cortex-M7)
                for m in from..to + 1 {
                    let e = edges.get(s * ds + m * dm).copied().unwrap_or(0);
                    let (x, y) = if along_x { (s, m) } else { (m, s) };
                    if self.member(e, x, y) {
                        self.take(&mut run, (x, y, s), per, edges, taken, p, out, c);
                    }
                }
                continue;
            };
            while cand != 0 {
                let j = cand.trailing_zeros() / 8;
                cand &= cand - 1;
                let e = (bytes >> (8 * j)) as u8;
                let m = from + j as usize;
                let (x, y) = if along_x { (s, m) } else { (m, s) };
                if self.member(e, x, y) {
                    self.take(&mut run, (x, y, s), per, edges, taken, p, out, c);
                }
            }
        }
        if run.n > 0 {
            self.close(&run, edges, taken, p, out, c);
        }
    }

    /// The step's pixels `base + m·dm`, m in `from..=to`, up to [`STEP_SPAN`] of them as
    /// bytes of a word (byte j = pixel from + j), and bit 7 set in the bytes of the
    /// unused edge pixels among them ([`canny::state_bytes`]): one word test per step
    /// instead of a branch per pixel and a loop of varying length, which were
    /// mispredicted about twice a step. Wider spans (a `rho_step` above about 4 px)
    /// return `None`.
    #[inline(always)]
    fn step_word(
        edges: &[u8],
        base: usize,
        dm: usize,
        from: usize,
        to: usize,
    ) -> Option<(u64, u64)> {
        let n = (to + 1).saturating_sub(from);
        if n == 0 {
            return Some((0, 0));
        }
        if n > STEP_SPAN {
            return None;
        }
        let start = base + from * dm;
        let bytes = if dm == 1 {
            match edges.get(start..start + 8) {
                Some(b) => u64::from_le_bytes(<[u8; 8]>::try_from(b).ok()?),
                None => (0..n).fold(0u64, |v, j| {
                    v | (u64::from(edges.get(start + j).copied().unwrap_or(0)) << (8 * j))
                }),
            }
        } else if let Some(col) = edges.get(start..start + (STEP_SPAN - 1) * dm + 1) {
            // all STEP_SPAN pixels are in the frame (the bytes past `to` are masked off
            // below)
            (0..STEP_SPAN).fold(0u64, |v, j| {
                v | (u64::from(col.get(j * dm).copied().unwrap_or(0)) << (8 * j))
            })
        } else {
            (0..n).fold(0u64, |v, j| {
                v | (u64::from(edges.get(start + j * dm).copied().unwrap_or(0)) << (8 * j))
            })
        };
        let lanes = u64::MAX >> (64 - 8 * n);
        Some((bytes, canny::state_bytes(bytes, EDGE) & lanes))
    }

    /// Adds member (x, y) at step `s` to `run`, first closing the run when the gap
    /// since its last member is longer than `fill_gap`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn take(
        &self,
        run: &mut Run,
        (x, y, s): (usize, usize, usize),
        per: f32,
        edges: &mut [u8],
        taken: &mut u32,
        p: &HoughParams,
        out: &mut Segments,
        c: &mut HoughCounters,
    ) {
        if run.n > 0 && s > run.s1 && (s - run.s1) as f32 * per > p.fill_gap {
            self.close(run, edges, taken, p, out, c);
            *run = Run::default();
        }
        run.add(x as f32, y as f32, s);
    }

    /// Whether an end of `l` lies within [`BORDER_REACH`] of the frame's border.
    fn reaches_border(&self, l: &Line) -> bool {
        let (w, h) = (self.w as f32 - 1.0, self.h as f32 - 1.0);
        let near = |x: f32, y: f32| {
            x <= BORDER_REACH || y <= BORDER_REACH || x >= w - BORDER_REACH || y >= h - BORDER_REACH
        };
        near(l.x1, l.y1) || near(l.x2, l.y2)
    }

    #[inline(never)]
    fn close(
        &self,
        run: &Run,
        edges: &mut [u8],
        taken: &mut u32,
        p: &HoughParams,
        out: &mut Segments,
        c: &mut HoughCounters,
    ) {
        let Some(l) = run.fit() else { return };
        let len = l.length();
        if len.is_nan() || len < p.min_length.min(p.border_length) {
            return;
        }
        if len < p.min_length && !self.reaches_border(&l) {
            return;
        }
        // a run bridged mostly across gaps is a chain of blobs, not an edge
        let span = (run.s1 - run.s0 + 1) as f32;
        if (run.steps as f32) < p.min_fill * span {
            return;
        }
        if out.push(l).is_err() {
            c.segments_dropped = c.segments_dropped.saturating_add(1);
            return;
        }
        // mark the run's members used
        let along_x = self.along_x();
        for s in run.s0..=run.s1 {
            let (from, to) = self.cross_range(s);
            for m in from..to + 1 {
                let (x, y) = if along_x { (s, m) } else { (m, s) };
                let i = y * self.w + x;
                let e = edges.get(i).copied().unwrap_or(0);
                if self.member(e, x, y) {
                    if let Some(b) = edges.get_mut(i) {
                        *b = USED | canny::direction(e);
                    }
                    *taken = taken.saturating_add(self.g.window(canny::direction(e)).1 as u32);
                }
            }
        }
    }
}

/// Step 6: merges segments of one edge, longest first.
#[inline(never)]
fn merge(segs: &mut Segments, p: &HoughParams, c: &mut HoughCounters) {
    // longest first (stable, no recursion: see `math::sort_by_key_desc`)
    math::sort_by_key_desc(segs, |l| l.length());
    let ca = math::cos(p.merge_angle * (core::f32::consts::PI / 180.0));
    let mut alive = [true; S_MAX];
    let n = segs.len();
    for i in 0..n {
        if !alive.get(i).copied().unwrap_or(false) {
            continue;
        }
        for j in i + 1..n {
            if !alive.get(j).copied().unwrap_or(false) {
                continue;
            }
            let (Some(&a), Some(&b)) = (segs.get(i), segs.get(j)) else {
                continue;
            };
            if let Some(m) = try_merge(&a, &b, ca, p) {
                if let Some(s) = segs.get_mut(i) {
                    *s = m;
                }
                if let Some(f) = alive.get_mut(j) {
                    *f = false;
                }
                c.merged = c.merged.saturating_add(1);
            }
        }
    }
    let mut k = 0;
    for i in 0..n {
        if alive.get(i).copied().unwrap_or(false) {
            if let Some(&s) = segs.get(i) {
                if let Some(d) = segs.get_mut(k) {
                    *d = s;
                }
                k += 1;
            }
        }
    }
    segs.truncate(k);
}

/// `a` (the longer) and `b` as one segment along `a`'s line, when they are one edge.
fn try_merge(a: &Line, b: &Line, cos_max: f32, p: &HoughParams) -> Option<Line> {
    let la = a.length();
    let lb = b.length();
    if la <= 0.0 || lb <= 0.0 {
        return None;
    }
    let (dx, dy) = ((a.x2 - a.x1) / la, (a.y2 - a.y1) / la);
    let (ex, ey) = ((b.x2 - b.x1) / lb, (b.y2 - b.y1) / lb);
    if math::abs(dx * ex + dy * ey) < cos_max {
        return None;
    }
    // distances of b's endpoints from a's line, and projections along it
    let off = |x: f32, y: f32| {
        let (rx, ry) = (x - a.x1, y - a.y1);
        (rx * dx + ry * dy, math::abs(-rx * dy + ry * dx))
    };
    let (t1, d1) = off(b.x1, b.y1);
    let (t2, d2) = off(b.x2, b.y2);
    if d1 > p.merge_distance || d2 > p.merge_distance {
        return None;
    }
    let (bl, bh) = if t1 <= t2 { (t1, t2) } else { (t2, t1) };
    // gap between [0, la] and [bl, bh]
    let gap = if bh < 0.0 {
        -bh
    } else if bl > la {
        bl - la
    } else {
        0.0
    };
    if gap > p.fill_gap {
        return None;
    }
    let lo = bl.min(0.0);
    let hi = bh.max(la);
    Some(Line::new(
        a.x1 + lo * dx,
        a.y1 + lo * dy,
        a.x1 + hi * dx,
        a.y1 + hi * dy,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canny::{canny, scratch_words, CannyParams};

    const W: usize = 120;
    const H: usize = 90;

    fn detect_lines(img: &[u8], p: &HoughParams) -> (Segments, HoughCounters) {
        let mut words = [0u32; scratch_words(W, H)];
        let mut edges = [0u8; W * H];
        let cp = CannyParams::absolute(1.5, 4.0, 10.0);
        canny(img, W, H, &cp, &mut words, &mut edges).unwrap();
        let mut out = Segments::new();
        let c = segments(&mut edges, W, H, p, &mut words, &mut out).unwrap();
        (out, c)
    }

    fn near(l: &Line, x1: f32, y1: f32, x2: f32, y2: f32, tol: f32) -> bool {
        let d = |a: f32, b: f32, c: f32, d: f32| math::hypot(a - c, b - d);
        (d(l.x1, l.y1, x1, y1) < tol && d(l.x2, l.y2, x2, y2) < tol)
            || (d(l.x1, l.y1, x2, y2) < tol && d(l.x2, l.y2, x1, y1) < tol)
    }

    #[test]
    fn one_long_horizontal_step_gives_one_segment_with_its_endpoints() {
        // bright below y = 40 between x = 20 and 100 (anti-aliased row 40 = mid value)
        let mut img = [30u8; W * H];
        for y in 40..H {
            for x in 20..100 {
                img[y * W + x] = if y == 40 { 55 } else { 80 };
            }
        }
        let (segs, c) = detect_lines(&img, &HoughParams::DEFAULT);
        assert!(c.peaks >= 1);
        let found = segs
            .iter()
            .filter(|l| near(l, 20.0, 40.0, 99.0, 40.0, 4.0))
            .count();
        assert_eq!(found, 1, "{segs:?}");
    }

    #[test]
    fn a_diagonal_line_is_found_with_subpixel_fit() {
        // a thin bright line from (10, 10) to (100, 70), drawn anti-aliased
        let mut img = [20u8; W * H];
        let (x1, y1, x2, y2) = (10.0f32, 10.0f32, 100.0f32, 70.0f32);
        let len = math::hypot(x2 - x1, y2 - y1);
        let (dx, dy) = ((x2 - x1) / len, (y2 - y1) / len);
        for y in 0..H {
            for x in 0..W {
                let (rx, ry) = (x as f32 - x1, y as f32 - y1);
                let t = rx * dx + ry * dy;
                let d = math::abs(-rx * dy + ry * dx);
                if (0.0..=len).contains(&t) && d < 3.0 {
                    img[y * W + x] = 90;
                }
            }
        }
        let (segs, _) = detect_lines(&img, &HoughParams::DEFAULT);
        // the two sides of the 6 px wide band, each parallel to it at distance ≈ 3
        let par = segs
            .iter()
            .filter(|l| {
                let c = (l.x2 - l.x1) * dx + (l.y2 - l.y1) * dy;
                math::abs(c) / l.length() > 0.995 && l.length() > 60.0
            })
            .count();
        assert!(par >= 2, "{segs:?}");
    }

    #[test]
    fn both_edges_of_a_thin_cable_are_found_by_the_second_round() {
        // a bright cable 3 px wide (rows 30..33, x 10..110): its two edges are 3 px
        // apart, in neighbouring ρ bins, so the first edge's peak suppresses the other's
        // (±1 bin); its pixels are still unused, and the second round votes with them
        let mut img = [30u8; W * H];
        for y in 30..33 {
            for x in 10..110 {
                img[y * W + x] = 90;
            }
        }
        // long segments parallel to the cable, by the side of it they lie on
        let sides = |segs: &Segments| {
            let mut n = (0, 0);
            for l in segs.iter().filter(|l| l.length() > 60.0) {
                let ym = 0.5 * (l.y1 + l.y2);
                if math::abs(l.y2 - l.y1) < 1.0 {
                    if ym < 31.0 {
                        n.0 += 1;
                    } else {
                        n.1 += 1;
                    }
                }
            }
            n
        };
        let one = HoughParams {
            rounds: 1,
            ..HoughParams::DEFAULT
        };
        let (segs1, c1) = detect_lines(&img, &one);
        let (segs2, c2) = detect_lines(&img, &HoughParams::DEFAULT);
        let (a, b) = sides(&segs1);
        assert_eq!(a + b, 1, "round one finds one edge: {segs1:?}");
        assert_eq!(sides(&segs2), (1, 1), "two rounds find both: {segs2:?}");
        assert!(c2.peaks > c1.peaks);
        // a third round finds nothing more
        let three = HoughParams {
            rounds: 3,
            ..HoughParams::DEFAULT
        };
        let (segs3, _) = detect_lines(&img, &three);
        assert_eq!(segs3.len(), segs2.len());
    }

    #[test]
    fn a_long_weak_edge_comes_out_of_the_line_hysteresis_round() {
        // a faint step of 4 gray levels (Sobel magnitude about 8.5 at σ = 1.5: above the
        // low threshold 4, below the high 10) along y = 59.5 for x 10..110, touching no
        // strong pixel, and a faint 3x3 spot (a ring of weak pixels, no line)
        let mut img = [30u8; W * H];
        for y in 60..H {
            for x in 10..110 {
                img[y * W + x] = 34;
            }
        }
        for y in 20..23 {
            for x in 50..53 {
                img[y * W + x] = 36;
            }
        }
        let on_step = |segs: &Segments| {
            segs.iter()
                .filter(|l| {
                    near(l, 10.0, 59.5, 110.0, 59.5, 5.0) || near(l, 110.0, 59.5, 10.0, 59.5, 5.0)
                })
                .count()
        };
        let off = HoughParams {
            weak_length: 0.0,
            ..HoughParams::DEFAULT
        };
        let (s0, c0) = detect_lines(&img, &off);
        assert_eq!(on_step(&s0), 0, "Canny alone refuses it: {s0:?}");
        assert_eq!((c0.weak_pixels, c0.weak_segments), (0, 0));
        let (s1, c1) = detect_lines(&img, &HoughParams::DEFAULT);
        assert_eq!(on_step(&s1), 1, "line hysteresis finds it: {s1:?}");
        assert!(c1.weak_pixels >= 90, "{c1:?}");
        assert!(c1.weak_segments >= 1);
        // nothing near the spot, in either
        let at_spot = |segs: &Segments| {
            segs.iter()
                .filter(|l| math::abs(0.5 * (l.y1 + l.y2) - 21.0) < 8.0)
                .count()
        };
        assert_eq!((at_spot(&s0), at_spot(&s1)), (0, 0), "{s1:?}");
        // longer than the edge: refused again
        let long = HoughParams {
            weak_length: 150.0,
            ..HoughParams::DEFAULT
        };
        let (s2, _) = detect_lines(&img, &long);
        assert_eq!(on_step(&s2), 0, "{s2:?}");
    }

    #[test]
    fn gap_below_fill_gap_is_bridged_and_above_is_not() {
        let mk = |gap: usize| {
            let mut img = [30u8; W * H];
            for y in 45..H {
                for x in 10..110 {
                    if !(60..60 + gap).contains(&x) {
                        img[y * W + x] = 90;
                    }
                }
            }
            img
        };
        let p = HoughParams {
            fill_gap: 8.0,
            ..HoughParams::DEFAULT
        };
        // the step's edge line has a hole where the bright region is interrupted; the
        // vertical edges of the hole are other lines
        let horiz = |segs: &Segments| {
            segs.iter()
                .filter(|l| math::abs(l.y2 - l.y1) < 2.0 && math::abs(l.y1 - 44.5) < 2.0)
                .map(|l| math::abs(l.x2 - l.x1))
                .fold(0.0f32, f32::max)
        };
        let (s_small, _) = detect_lines(&mk(3), &p);
        assert!(horiz(&s_small) > 90.0, "{s_small:?}");
        let (s_big, _) = detect_lines(&mk(20), &p);
        assert!(horiz(&s_big) < 60.0, "{s_big:?}");
    }

    #[test]
    fn a_short_piece_is_kept_only_where_it_reaches_the_frame_border() {
        // one step edge (bright below y = 45) cut by a 24 px interruption: a 15 px piece
        // from `x0`, then the long piece from x0 + 39 to x0 + 105 (its votes make the peak)
        let mk = |x0: usize| {
            let mut img = [30u8; W * H];
            for y in 45..H {
                for x in (x0..x0 + 15).chain(x0 + 39..(x0 + 105).min(W)) {
                    img[y * W + x] = 90;
                }
            }
            img
        };
        let short = |segs: &Segments, x0: f32| {
            segs.iter()
                .filter(|l| math::abs(l.y2 - l.y1) < 2.0 && math::abs(l.y1 - 44.5) < 2.0)
                .filter(|l| l.length() < 20.0 && math::abs(l.x1.min(l.x2) - x0) < 4.0)
                .count()
        };
        let (at_border, _) = detect_lines(&mk(0), &HoughParams::DEFAULT);
        assert_eq!(short(&at_border, 0.0), 1, "{at_border:?}");
        // the same edge with the floor at min_length: the piece goes
        let p = HoughParams {
            border_length: 20.0,
            ..HoughParams::DEFAULT
        };
        let (floor, _) = detect_lines(&mk(0), &p);
        assert_eq!(short(&floor, 0.0), 0, "{floor:?}");
        // the same piece away from the border is refused at the defaults
        let (inner, _) = detect_lines(&mk(12), &HoughParams::DEFAULT);
        assert_eq!(short(&inner, 12.0), 0, "{inner:?}");
        // and the long piece is there in all three
        for segs in [&at_border, &floor, &inner] {
            assert!(segs.iter().any(|l| l.length() > 55.0), "{segs:?}");
        }
    }

    #[test]
    fn a_row_of_blobs_is_not_a_line_but_a_dashed_edge_is() {
        // blobs of 4x4 px every 11 px along y = 40: all gaps below fill_gap, the run's
        // extent mostly empty
        let mut blobs = [30u8; W * H];
        for k in 0..10 {
            for y in 38..42 {
                for x in 8 + 11 * k..12 + 11 * k {
                    blobs[y * W + x] = 200;
                }
            }
        }
        // (few votes per blob reach the row's bin: a low vote bar lets them peak)
        let on = HoughParams {
            min_votes: 6,
            ..HoughParams::DEFAULT
        };
        let (s, _) = detect_lines(&blobs, &on);
        assert!(
            !s.iter().any(|l| l.length() >= 40.0),
            "blobs chained into {s:?}"
        );
        // with min_fill off the same blobs chain into a line: the test can fail
        let off = HoughParams {
            min_fill: 0.0,
            ..on
        };
        let (s_off, c_off) = detect_lines(&blobs, &off);
        assert!(c_off.peaks > 0, "{c_off:?}");
        assert!(s_off.iter().any(|l| l.length() >= 40.0), "{s_off:?}");
        // a step edge with two 6 px holes stays one segment
        let mut dashed = [30u8; W * H];
        for y in 45..H {
            for x in 10..110 {
                if !(40..46).contains(&x) && !(75..81).contains(&x) {
                    dashed[y * W + x] = 90;
                }
            }
        }
        let (s_d, _) = detect_lines(&dashed, &HoughParams::DEFAULT);
        let longest = s_d
            .iter()
            .filter(|l| math::abs(l.y2 - l.y1) < 2.0)
            .map(|l| math::abs(l.x2 - l.x1))
            .fold(0.0f32, f32::max);
        assert!(longest > 90.0, "{s_d:?}");
    }

    #[test]
    fn merge_joins_overlapping_collinear_segments() {
        let mut s = Segments::new();
        s.push(Line::new(0.0, 10.0, 50.0, 10.5)).unwrap();
        s.push(Line::new(40.0, 10.4, 90.0, 11.0)).unwrap();
        s.push(Line::new(0.0, 40.0, 50.0, 40.0)).unwrap(); // parallel, far
        s.push(Line::new(60.0, 0.0, 60.0, 80.0)).unwrap(); // perpendicular
        let mut c = HoughCounters::default();
        merge(&mut s, &HoughParams::DEFAULT, &mut c);
        assert_eq!(c.merged, 1);
        assert_eq!(s.len(), 3);
        assert!(s.iter().any(|l| l.length() > 85.0));
    }

    #[test]
    fn noise_and_checkerboard_are_bounded_and_counted() {
        let mut img = [0u8; W * H];
        let mut st = 5u32;
        for v in img.iter_mut() {
            st = st.wrapping_mul(1664525).wrapping_add(1013904223);
            *v = (st >> 24) as u8;
        }
        let p = HoughParams {
            min_votes: 20,
            min_length: 20.0,
            dir_window: 90.0,
            ..HoughParams::DEFAULT
        };
        let (segs, c) = detect_lines(&img, &p);
        assert!(segs.len() <= S_MAX);
        assert!(c.peaks as usize <= p.max_peaks * p.rounds);
        assert!(c.peaks_dropped > 0 || c.candidates_dropped > 0);
        let mut chk = [0u8; W * H];
        for y in 0..H {
            for x in 0..W {
                chk[y * W + x] = if (x / 4 + y / 4) % 2 == 0 { 255 } else { 0 };
            }
        }
        let (segs, c) = detect_lines(&chk, &p);
        assert!(segs.len() <= S_MAX);
        assert!(c.peaks as usize <= p.max_peaks * p.rounds);
    }

    #[test]
    fn a_round_started_from_the_last_accumulator_equals_a_fresh_vote() {
        // bars at two angles and a weak step, with and without snow-like specks and
        // noise: with snow most edge pixels stay untaken (the second round starts from
        // the first's accumulator), without it the bars' pixels are most (it votes again)
        let scene = |snow: bool| -> [u8; W * H] {
            let mut img = [40u8; W * H];
            let mut st = 11u32;
            for (i, v) in img.iter_mut().enumerate() {
                let (x, y) = ((i % W) as f32, (i / W) as f32);
                st = st.wrapping_mul(1664525).wrapping_add(1013904223);
                let mut g = 40.0 + if snow { ((st >> 24) % 9) as f32 } else { 0.0 };
                if (0.3 * x - y + 30.0).abs() < 2.0 || (x - 0.8 * y - 20.0).abs() < 1.5 {
                    g += 60.0;
                }
                if y > 60.0 || (x > 70.0 && y > 20.0) {
                    g += 25.0;
                }
                if snow && st >> 28 == 0 {
                    g = 200.0;
                }
                *v = g as u8;
            }
            img
        };
        let mut paths = [false; 2];
        for snow in [true, false] {
            let img = scene(snow);
            for rounds in 1..=ROUNDS_MAX {
                for (window, weak) in [(10.0, 20.0), (90.0, 0.0), (30.0, 20.0)] {
                    let p = HoughParams {
                        rounds,
                        dir_window: window,
                        weak_length: weak,
                        min_votes: 8,
                        ..HoughParams::DEFAULT
                    };
                    let run = |revote: bool| {
                        let mut words = [0u32; scratch_words(W, H)];
                        let mut edges = [0u8; W * H];
                        let cp = CannyParams::absolute(1.5, 4.0, 10.0);
                        canny(&img, W, H, &cp, &mut words, &mut edges).unwrap();
                        let mut out = Segments::new();
                        let (c, carried) =
                            segments_with(&mut edges, W, H, &p, &mut words, &mut out, revote)
                                .unwrap();
                        (out, c, edges, carried)
                    };
                    let (a, ca, ea, carried) = run(false);
                    let (b, cb, eb, fresh) = run(true);
                    assert!(!fresh && (rounds > 1 || !carried));
                    if rounds > 1 {
                        paths[usize::from(carried)] = true;
                    }
                    let at = (snow, rounds, window);
                    assert_eq!(ca, cb, "{at:?}");
                    assert_eq!(a.len(), b.len(), "{at:?}");
                    for (x, y) in a.iter().zip(b.iter()) {
                        assert_eq!(
                            [x.x1, x.y1, x.x2, x.y2].map(f32::to_bits),
                            [y.x1, y.y1, y.x2, y.y2].map(f32::to_bits),
                            "{at:?}"
                        );
                    }
                    assert!(ea == eb, "{at:?}: edge maps differ");
                    assert!(ca.peaks > 0 && !a.is_empty(), "{at:?}: {ca:?}");
                }
            }
        }
        assert_eq!(
            paths,
            [true, true],
            "both the fresh and the carried second round"
        );
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn sse2_votes_equal_the_scalar_votes() {
        // frames up to 1400 px (2x − (w − 1) spans ±1399) and bins from 1° to 6°
        for (w, h, theta_step, rho_step) in [
            (120, 90, 2.0, 3.0),
            (340, 185, 1.0, 1.5),
            (1400, 31, 6.0, 3.0),
            (64, 700, 2.0, 1.5),
        ] {
            let p = HoughParams {
                theta_step,
                rho_step,
                ..HoughParams::DEFAULT
            };
            let (nt, nr) = dims(w, h, &p).unwrap();
            let mut tab = [0u32; 4 * THETA_BINS_MAX];
            let g = Geom::new(w, h, &p, &mut tab);
            assert!(g.pairs16, "{w}x{h}");
            let mut a = [0u32; 70_000];
            let mut b = [0u32; 70_000];
            let mut st = 7u32;
            for k in 0..4000 {
                st = st.wrapping_mul(1664525).wrapping_add(1013904223);
                let (x, y) = (st as usize % w, (st >> 11) as usize % h);
                let from = (st >> 3) as usize % nt;
                let count = (k % 13 + 1).min(nt - from);
                g.vote(&mut a[..nt * nr], from, count, x, y);
                g.vote_by::<false>(&mut b[..nt * nr], from, count, x, y);
            }
            assert!(a == b, "{w}x{h}, {theta_step}° x {rho_step} px");
            assert!(a.iter().sum::<u32>() > 10_000);
        }
        // a ρ step of 1 px or less makes factors of 32768 or more: the scalar votes are used
        let p = HoughParams {
            rho_step: 0.5,
            ..HoughParams::DEFAULT
        };
        let mut tab = [0u32; 4 * THETA_BINS_MAX];
        assert!(!Geom::new(120, 90, &p, &mut tab).pairs16);
    }

    #[test]
    fn too_fine_bins_are_an_error_not_a_panic() {
        let mut edges = [0u8; W * H];
        let mut words = [0u32; 100];
        let mut out = Segments::new();
        let e = segments(
            &mut edges,
            W,
            H,
            &HoughParams::DEFAULT,
            &mut words,
            &mut out,
        );
        assert!(matches!(e, Err(HoughError::AccumulatorTooLarge { .. })));
        let p = HoughParams {
            theta_step: 0.0,
            ..HoughParams::DEFAULT
        };
        let mut words = [0u32; 40000];
        assert_eq!(
            segments(&mut edges, W, H, &p, &mut words, &mut out),
            Err(HoughError::BadBins)
        );
    }

    /// (count, index sum) of the band's members found by walking its cross ranges, or,
    /// with `every_pixel`, by testing every pixel of each step.
    fn walk(b: &Band, edges: &[u8], every_pixel: bool) -> (u32, u64) {
        let (mut n, mut sum) = (0u32, 0u64);
        let major = if b.along_x() { b.w } else { b.h };
        for s in 0..major {
            let (from, to) = if every_pixel {
                (0, b.top)
            } else {
                b.cross_range(s)
            };
            for m in from..=to {
                let (x, y) = if b.along_x() { (s, m) } else { (m, s) };
                let i = y * b.w + x;
                if b.member(edges[i], x, y) {
                    n += 1;
                    sum += i as u64;
                }
            }
        }
        (n, sum)
    }

    #[test]
    fn window_table_and_band_masks_match_the_computed_windows() {
        for (dir_window, theta_step) in [
            (10.0, 2.0),
            (6.0, 2.0),
            (10.0, 1.5),
            (0.0, 3.0),
            (90.0, 2.0),
        ] {
            let p = HoughParams {
                dir_window,
                theta_step,
                ..HoughParams::DEFAULT
            };
            let (n_theta, _) = dims(W, H, &p).unwrap();
            let mut tab = [0u32; 4 * THETA_BINS_MAX];
            let g = Geom::new(W, H, &p, &mut tab);
            for d in 0..canny::DIR_BINS as u8 {
                let (s, n) = g.window_of(d);
                assert_eq!(g.window(d), (s, n), "direction bin {d}");
                for t in 0..n_theta {
                    let (ct, st) = g.cos_sin(t);
                    let band = Band::new(&g, t, 0, ct, st, W, H);
                    let inside = (t + n_theta - s) % n_theta < n;
                    assert_eq!(
                        band.dirs >> d & 1 == 1,
                        inside,
                        "d {d}, t {t}, window ±{dir_window}"
                    );
                    assert_eq!(
                        band.member(EDGE | d, 0, 0),
                        inside && g.rho_bin(t, 0, 0) == 0
                    );
                }
            }
        }
    }

    #[test]
    fn a_step_word_holds_the_steps_pixels_and_marks_the_unused_edge_pixels() {
        // bytes in all four states, every direction
        let mut edges = [0u8; W * H];
        let mut rng = 11u32;
        for e in edges.iter_mut() {
            rng = rng.wrapping_mul(1664525).wrapping_add(1013904223);
            *e = (rng >> 24) as u8;
        }
        let mut checked = [0usize; 2];
        for dm in [1, W] {
            let major = if dm == 1 { H } else { W };
            let minor = if dm == 1 { W } else { H };
            for s in [0, 1, major / 2, major - 2, major - 1] {
                let base = if dm == 1 { s * W } else { s };
                for from in 0..minor {
                    for to in from..(from + 9).min(minor) {
                        let got = Band::step_word(&edges, base, dm, from, to);
                        let n = to + 1 - from;
                        let Some((bytes, cand)) = got else {
                            assert!(n > STEP_SPAN, "dm {dm}, s {s}, {from}..={to}");
                            continue;
                        };
                        assert!(n <= STEP_SPAN);
                        let mut want = 0u64;
                        for j in 0..n {
                            let e = edges[base + (from + j) * dm];
                            assert_eq!((bytes >> (8 * j)) as u8, e, "dm {dm}, s {s}, {from}+{j}");
                            if e & 0xC0 == EDGE {
                                want |= 0x80 << (8 * j);
                            }
                        }
                        assert_eq!(cand, want, "dm {dm}, s {s}, {from}..={to}");
                        checked[(want != 0) as usize] += 1;
                    }
                }
            }
        }
        // both kinds of step were seen, the frame's last pixels among them
        assert!(checked[0] > 100 && checked[1] > 1000, "{checked:?}");
    }

    #[test]
    fn band_walk_finds_the_same_members_as_a_scan_of_every_pixel() {
        // every pixel an edge with a random direction: every bin's band is full
        let mut edges = [0u8; W * H];
        let mut rng = 7u32;
        for e in edges.iter_mut() {
            rng = rng.wrapping_mul(1664525).wrapping_add(1013904223);
            *e = EDGE | ((rng >> 26) as u8 & 0x3F);
        }
        let p = HoughParams {
            dir_window: 90.0,
            ..HoughParams::DEFAULT
        };
        let (n_theta, n_rho) = dims(W, H, &p).unwrap();
        let mut tab = [0u32; 4 * THETA_BINS_MAX];
        let g = Geom::new(W, H, &p, &mut tab);
        let mut total = 0;
        for t in 0..n_theta {
            for r in (0..n_rho).step_by(3) {
                let (ct, st) = g.cos_sin(t);
                let band = Band::new(&g, t, r, ct, st, W, H);
                let tight = walk(&band, &edges, false);
                assert_eq!(tight, walk(&band, &edges, true), "θ bin {t}, ρ bin {r}");
                total += tight.0;
                // the fixed-point ranges are the float ones give or take a pixel at an
                // edge, and stay one step word wide
                let major = if band.along_x() { W } else { H };
                for s in 0..major {
                    let ((f, e), (ff, ef)) = (band.cross_range(s), band.cross_range_f32(s));
                    assert!(
                        f.abs_diff(ff) <= 1 && e.abs_diff(ef) <= 1,
                        "θ {t} ρ {r} s {s}"
                    );
                    assert!(e + 1 - f <= STEP_SPAN, "θ {t} ρ {r} s {s}: {f}..={e}");
                }
            }
        }
        assert!(total > 10_000, "{total}");
    }
}
