//! Gabor edge strength G of a segment, and the modified Gabor (SPEC §3.6, thesis §3.2.4,
//! eq. 3.2, Algorithm 5).
//!
//! **The filter.** An odd-symmetric Gabor filter (eq. 3.2 with phase ψ = −π/2) centred on
//! the segment and oriented along it, evaluated only at the segment: a dot product over
//! its support, never a full-image convolution. In the segment's frame (u along
//! d = (cos θ, sin θ) from the centre, v along the bright-side normal
//! n = (−sin θ, cos θ), see [`crate::geometry`]) the kernel is separable,
//! k(u, v) = a(u) · h(v):
//!
//! - along: a Gaussian envelope a(u) = exp(−u² / 2σu²) with σu = L/4 (the segment's ends
//!   at ±2σu), sampled at [`N_ALONG`] points evenly spread over the segment — the
//!   filter's length is proportional to the segment's;
//! - across: h(v) = exp(−v² / 2σv²) · sin(2π v / λ), odd, sampled at v = ±j·s
//!   (j = 1..=[`N_ACROSS`]) with σv = 1.5 s and λ = 12 s (monotone over the support, so a
//!   thin bar of the opposite polarity beyond the support does not leak in). The step
//!   s = clamp(`width_per_length` · L, `min_step`, `max_step`): the width is proportional
//!   to the length as in the thesis, bounded so short segments keep ±3 px and long ones
//!   at most ±6 px (a 340x185 frame's bars are often thinner than 12 px).
//!
//! Because the taps come in ± pairs, the response is Σ a_i h_j (I(p_i + v_j n) −
//! I(p_i − v_j n)): a constant offset (background subtraction adds 128) cancels exactly.
//! It is divided by Σ a_i h_j, the response to an ideal unit step, so **an ideal step edge
//! of contrast c (image / 255) gives G = c**, positive when the bright side is on n's side.
//! The thesis's `gamma_detect` = 0.02 is on that scale.
//!
//! **Modified Gabor** (Algorithm 5): k smaller filters of the same shape, each covering
//! 1/k of the segment ([`M_PER_FILTER`] taps along each, the same across profile as the
//! full filter, so together they rebuild its shape as in the thesis's figure 3.5), give
//! r(i); g(i) = r(i) / R with R the full filter's response, and the result is the
//! `percentile`-th percentile of g (MATLAB `prctile` convention, as the thesis ran):
//! ≈ 1 for a long uniform edge, low for a snow blob that lights one small filter.
//! Beyond the thesis: when R < `min_strength` (default 0.01, half the thesis's
//! γdetect) the ratio is noise over noise, so the modified strength is 0.
//!
//! **Sampling and accuracy.** Taps are bilinear samples of the u8 image with coordinates
//! clamped into the frame (replicated border). On an area-sampled (anti-aliased) ideal
//! step, bilinear interpolation blurs the edge by at most ±1.5 px; with the innermost
//! taps at ±s ≥ 1 px this costs at most ≈4% of c (tested: |G − c| ≤ 0.06 c over
//! lengths 12–200 px, angles 0–360°, sub-pixel offsets, and an offset of 128).
//!
//! **Cost.** [`strength`] reads 2·[`N_ALONG`]·[`N_ACROSS`] = 96 pixels (×4 for bilinear)
//! whatever the segment's length: O(support), no transcendental function per call (the
//! taps are constant tables, checked against their formulas in the tests).
//! [`modified_strength`] reads 2·k·[`M_PER_FILTER`]·[`N_ACROSS`] more (216 for k = 9).

use crate::geometry::Line;
use crate::image::ImageView;
use crate::math;
use crate::param::{field, FieldInfo, ParamError, Tunable};

/// Taps along the full filter.
pub const N_ALONG: usize = 16;
/// Tap pairs across the edge (v = ±s, ±2s, ±3s).
pub const N_ACROSS: usize = 3;
/// Taps along each small filter of the modified Gabor.
pub const M_PER_FILTER: usize = 4;
/// Largest number of small filters `k`.
pub const K_MAX: usize = 16;

/// a(u) = exp(−8 t²), t = (i + ½)/N_ALONG − ½: the Gaussian σu = L/4 at the taps.
const ALONG: [f32; N_ALONG] = [
    0.1724216, 0.2670518, 0.3885581, 0.531096, 0.6819408, 0.8225776, 0.9321025, 0.9922179,
    0.9922179, 0.9321025, 0.8225776, 0.6819408, 0.531096, 0.3885581, 0.2670518, 0.1724216,
];
/// Σ ALONG.
const ALONG_SUM: f32 = 9.575_933;
/// Taps along the coarse filter of [`strength_coarse`] (the trackers' likelihood).
pub const N_ALONG_COARSE: usize = 8;
/// a(u) = exp(−8 t²), t = (i + ½)/N_ALONG_COARSE − ½: the same envelope at 8 taps.
const ALONG_COARSE: [f32; N_ALONG_COARSE] = [
    0.2162652, 0.4578334, 0.7548396, 0.9692332, 0.9692332, 0.7548396, 0.4578334, 0.2162652,
];
/// Σ ALONG_COARSE.
const ALONG_COARSE_SUM: f32 = 4.796_343;
/// The same envelope over one small filter's M_PER_FILTER taps.
const ALONG_SMALL: [f32; M_PER_FILTER] = [0.3246525, 0.8824969, 0.8824969, 0.3246525];
/// h(j s) = exp(−j² / 4.5) · sin(2π j / 12), j = 1..=N_ACROSS.
const ACROSS: [f32; N_ACROSS] = [0.4003687, 0.3560337, 0.1353353];

/// Shape of the filters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaborParams {
    /// Tap spacing across the edge per unit of segment length (width ∝ length).
    pub width_per_length: f32,
    /// Smallest tap spacing across the edge (px).
    pub min_step: f32,
    /// Largest tap spacing across the edge (px).
    pub max_step: f32,
    /// Number k of small filters of the modified Gabor.
    pub k: usize,
    /// Percentile of g(i) returned by the modified Gabor (thesis: 70).
    pub percentile: f32,
    /// Full-filter response below which the modified Gabor returns 0.
    pub min_strength: f32,
}

impl GaborParams {
    /// Defaults (thesis: k = 9 filters in its figure 3.5, 70th percentile).
    pub const DEFAULT: Self = Self {
        width_per_length: 0.02,
        min_step: 1.0,
        max_step: 2.0,
        k: 9,
        percentile: 70.0,
        min_strength: 0.01,
    };
}

impl Default for GaborParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl Tunable for GaborParams {
    const SECTION: &'static str = "gabor";
    const FIELDS: &'static [FieldInfo] = &[
        field(
            "width_per_length",
            "Gabor tap spacing across the edge per px of segment length",
            0.0,
            1.0,
            false,
        ),
        field(
            "min_step",
            "smallest Gabor tap spacing across the edge (px)",
            0.5,
            8.0,
            false,
        ),
        field(
            "max_step",
            "largest Gabor tap spacing across the edge (px)",
            0.5,
            8.0,
            false,
        ),
        field(
            "k",
            "number of small filters of the modified Gabor",
            2.0,
            K_MAX as f64,
            true,
        ),
        field(
            "percentile",
            "percentile of the small filters' ratios returned by the modified Gabor",
            0.0,
            100.0,
            false,
        ),
        field(
            "min_strength",
            "full-filter response below which the modified Gabor is 0 (contrast)",
            0.0,
            1.0,
            false,
        ),
    ];
    fn get(&self, name: &str) -> Option<f64> {
        Some(match name {
            "width_per_length" => self.width_per_length as f64,
            "min_step" => self.min_step as f64,
            "max_step" => self.max_step as f64,
            "k" => self.k as f64,
            "percentile" => self.percentile as f64,
            "min_strength" => self.min_strength as f64,
            _ => return None,
        })
    }
    fn set_unchecked(&mut self, name: &str, value: f64) {
        match name {
            "width_per_length" => self.width_per_length = value as f32,
            "min_step" => self.min_step = value as f32,
            "max_step" => self.max_step = value as f32,
            "k" => self.k = value as usize,
            "percentile" => self.percentile = value as f32,
            "min_strength" => self.min_strength = value as f32,
            _ => {}
        }
    }
    fn validate_rules(&self) -> Result<(), ParamError> {
        if self.min_step > self.max_step {
            return Err(ParamError::Inconsistent {
                field: "min_step",
                rule: "min_step must not exceed max_step",
            });
        }
        Ok(())
    }
}

/// Bilinear sample at (x, y), coordinates clamped into the frame.
#[inline]
fn sample(data: &[u8], w: usize, h: usize, x: f32, y: f32) -> f32 {
    let xm = (w - 1) as f32;
    let ym = (h - 1) as f32;
    let x = math::clamp(x, 0.0, xm);
    let y = math::clamp(y, 0.0, ym);
    // x, y ≥ 0, so truncation is floor
    let xi = x as usize;
    let yi = y as usize;
    let fx = x - xi as f32;
    let fy = y - yi as f32;
    let x1 = if xi + 1 < w { xi + 1 } else { xi };
    let y1 = if yi + 1 < h { yi + 1 } else { yi };
    let r0 = yi * w;
    let r1 = y1 * w;
    let px = |i: usize| data.get(i).copied().unwrap_or(0) as f32;
    let a = px(r0 + xi);
    let b = px(r0 + x1);
    let c = px(r1 + xi);
    let d = px(r1 + x1);
    let top = a + fx * (b - a);
    let bot = c + fx * (d - c);
    top + fy * (bot - top)
}

/// The segment's geometry as the filters need it.
struct Frame {
    /// p1
    x1: f32,
    y1: f32,
    /// p2 − p1
    dx: f32,
    dy: f32,
    /// Across-edge tap offsets n·j·s, j = 1..=N_ACROSS.
    off: [(f32, f32); N_ACROSS],
    /// Every tap and its bilinear neighbours lie inside the frame.
    inside: bool,
}

/// Fractional bits of the fixed-point tap coordinates (1/1024 px).
const FB: u32 = 10;
const ONE: f32 = (1u32 << FB) as f32;

impl Frame {
    fn new(line: &Line, p: &GaborParams, w: usize, h: usize) -> Option<Self> {
        if !line.is_finite() {
            return None;
        }
        let len = line.length();
        if !len.is_finite() || len <= 1e-3 {
            return None;
        }
        let dx = line.x2 - line.x1;
        let dy = line.y2 - line.y1;
        let s = math::clamp(p.width_per_length * len, p.min_step, p.max_step);
        let (nx, ny) = (-dy / len * s, dx / len * s);
        let mut off = [(0.0, 0.0); N_ACROSS];
        for (j, o) in off.iter_mut().enumerate() {
            let m = (j + 1) as f32;
            *o = (m * nx, m * ny);
        }
        let (ex, ey) = (
            N_ACROSS as f32 * math::abs(nx),
            N_ACROSS as f32 * math::abs(ny),
        );
        let (xlo, xhi) = (line.x1.min(line.x2) - ex, line.x1.max(line.x2) + ex);
        let (ylo, yhi) = (line.y1.min(line.y2) - ey, line.y1.max(line.y2) + ey);
        // strict margins keep x + 1 and y + 1 inside, and the fixed point small; the
        // 1/64 px slack absorbs the rounding of the fixed-point walk (≤ 16 steps of
        // ½/1024 px), which could otherwise step just outside the frame
        let inside = xlo >= 1.0 / 64.0
            && ylo >= 1.0 / 64.0
            && xhi < w as f32 - 1.0 - 1.0 / 64.0
            && yhi < h as f32 - 1.0 - 1.0 / 64.0
            && w < 1 << 15
            && h < 1 << 15;
        Some(Self {
            x1: line.x1,
            y1: line.y1,
            dx,
            dy,
            off,
            inside,
        })
    }

    /// Σ_i a_i Σ_j h_j (I(p_i + v_j n) − I(p_i − v_j n)) with p_i = p1 + (t0 + i·dt)(p2 − p1)
    /// and a_i = `along[i]`, in gray levels.
    fn response(&self, data: &[u8], w: usize, h: usize, t0: f32, dt: f32, along: &[f32]) -> f32 {
        if self.inside {
            // `None` only if a fixed-point tap left the data, which `inside` rules out
            if let Some(r) = self.response_fixed(data, w, t0, dt, along) {
                return r;
            }
        }
        let mut acc = 0.0;
        for (i, &a) in along.iter().enumerate() {
            let t = t0 + i as f32 * dt;
            let px = self.x1 + t * self.dx;
            let py = self.y1 + t * self.dy;
            let mut prof = 0.0;
            for (&(ox, oy), &hj) in self.off.iter().zip(ACROSS.iter()) {
                let b = sample(data, w, h, px + ox, py + oy);
                let d = sample(data, w, h, px - ox, py - oy);
                prof += hj * (b - d);
            }
            acc += a * prof;
        }
        acc
    }

    /// [`Frame::response`] when every tap is inside: fixed-point coordinates stepped
    /// along each of the 2·N_ACROSS rails, integer bilinear interpolation.
    fn response_fixed(
        &self,
        data: &[u8],
        w: usize,
        t0: f32,
        dt: f32,
        along: &[f32],
    ) -> Option<f32> {
        let sx = to_fixed(dt * self.dx);
        let sy = to_fixed(dt * self.dy);
        let bx = self.x1 + t0 * self.dx;
        let by = self.y1 + t0 * self.dy;
        let mut total = 0.0;
        for (&(ox, oy), &hj) in self.off.iter().zip(ACROSS.iter()) {
            let mut rail = 0.0;
            for sign in [1.0f32, -1.0] {
                let mut x = to_fixed(bx + sign * ox);
                let mut y = to_fixed(by + sign * oy);
                let mut acc = 0.0f32;
                for &a in along {
                    acc += a * bilinear_fixed(data, w, x, y)? as f32;
                    x += sx;
                    y += sy;
                }
                rail += sign * acc;
            }
            total += hj * rail;
        }
        Some(total * (1.0 / (ONE * ONE)))
    }
}

/// `v` (pixels) in fixed point, rounded to the nearest 2^−FB px with halves away from
/// zero like `math::round(v · 2^FB)`, without the libm call (ties of the sum v·2^FB ± ½
/// may round the other way: a 1/1024 px difference; the same IEEE operations on every
/// target). Used on the in-frame path only, where |v·2^FB| < 2^25.
#[inline]
fn to_fixed(v: f32) -> i32 {
    let s = v * ONE;
    if s >= 0.0 {
        (s + 0.5) as i32
    } else {
        -((0.5 - s) as i32)
    }
}

/// Bilinear sample at fixed-point (x, y) (`FB` fractional bits, both ≥ 0 with x + 1, y + 1
/// inside, and `w` < 2^15 as [`Frame::new`] checks), times 2^(2·FB). `None` when the 2x2
/// neighbourhood leaves the data (never a panic; the caller then uses the clamped path).
#[inline]
fn bilinear_fixed(data: &[u8], w: usize, x: i32, y: i32) -> Option<i32> {
    let (xi, yi) = ((x >> FB) as u32, (y >> FB) as u32);
    let fx = x & ((1 << FB) - 1);
    let fy = y & ((1 << FB) - 1);
    // u32 index arithmetic widened to usize: the 2x2 window i..i + w + 2 cannot wrap, so
    // one bounds check covers all four pixels (the window's length is then known)
    let w = w as u32 as usize;
    let i = yi.wrapping_mul(w as u32).wrapping_add(xi) as usize;
    let win = data.get(i..i + w + 2)?;
    let px = |k: usize| win.get(k).map_or(0, |&v| v as i32);
    let (a, b, c, d) = (px(0), px(1), px(w), px(w + 1));
    let top = (a << FB) + (b - a) * fx;
    let bot = (c << FB) + (d - c) * fx;
    Some((top << FB) + (bot - top) * fy)
}

/// Σ_j h_j: the across profile's response to a unit step.
fn across_norm() -> f32 {
    ACROSS.iter().sum()
}

/// Gabor strength G of `line` in `img`: ≈ c for an ideal step edge of contrast c (0..1),
/// positive when the bright side is on the side of the bright-side normal, negative when
/// it is on the other side; 0 for a degenerate or non-finite line.
///
/// ```
/// use snowline_core::gabor::{strength, GaborParams};
/// use snowline_core::geometry::Line;
/// use snowline_core::image::ImageView;
/// // 40x20, dark (10) above y = 9.5, bright (60) below
/// let px: Vec<u8> = (0..40 * 20).map(|i| if i / 40 >= 10 { 60 } else { 10 }).collect();
/// let img = ImageView::new(&px, 40, 20).unwrap();
/// let p = GaborParams::DEFAULT;
/// let g = strength(img, &Line::new(5.0, 9.5, 35.0, 9.5), &p); // left to right: n points down
/// assert!((g - 50.0 / 255.0).abs() < 0.005);
/// assert!((strength(img, &Line::new(35.0, 9.5, 5.0, 9.5), &p) + g).abs() < 1e-4);
/// ```
pub fn strength(img: ImageView<'_, u8>, line: &Line, params: &GaborParams) -> f32 {
    filter_strength(img, line, params, &ALONG, ALONG_SUM)
}

/// The Gabor strength G of [`strength`] with the filter sampled at
/// [`N_ALONG_COARSE`] = 8 points along the segment instead of 16 (the same envelope and
/// across profile, normalised by the sum of its own taps): half the pixels read. An
/// ideal step edge of contrast c still gives G ≈ c within the same tolerance (tested);
/// on a textured or noisy patch it averages over fewer points, so it is a noisier
/// estimate of the same quantity. The trackers weight their particles with it
/// ([`crate::tracks::GaborScorer`]); detections, the tracks' reported strength and the
/// modified Gabor use the full filter.
pub fn strength_coarse(img: ImageView<'_, u8>, line: &Line, params: &GaborParams) -> f32 {
    filter_strength(img, line, params, &ALONG_COARSE, ALONG_COARSE_SUM)
}

/// The coarse strength of [`strength_coarse`] with its taps slid along the segment onto
/// whole pixel columns (rows for a segment steeper than 45°), so that each tap is a
/// linear interpolation between two pixels of one column instead of a bilinear sample
/// of four: half the pixel reads and a quarter of the interpolation work.
///
/// Station i of the 8 sits where the segment crosses the column nearest to its
/// point p1 + tᵢ(p2 − p1) (moved along the segment by at most 0.5/cos θ ≤ 0.71 px); the
/// tap at normal distance v from it is the point of that column at normal distance v
/// (vertical offset v / n_y). Sliding a tap along the segment does not change its
/// distance from the segment's line, so on a straight edge each tap sees the same
/// intensity as [`strength_coarse`]'s (an ideal step still gives G ≈ c, tested to the
/// same 6%); the interpolation is 1-D across the column instead of bilinear, so on
/// texture the two differ by interpolation noise. The envelope weights, the across
/// profile and the normalisation are [`strength_coarse`]'s. Taps outside the frame read
/// the replicated border, as [`strength_coarse`]'s do (a station's column is clamped
/// into the frame, a tap's position along the column to its ends); a degenerate segment,
/// or one more than 65,536 px away, gets [`strength_coarse`] itself. The trackers'
/// likelihood (eq. 3.6) uses it ([`crate::tracks::GaborScorer`]).
pub fn strength_coarse_axis(img: ImageView<'_, u8>, line: &Line, params: &GaborParams) -> f32 {
    let r = AxisFrame::new(line, params, img.width(), img.height()).and_then(|f| {
        let dt = 1.0 / N_ALONG_COARSE as f32;
        f.response(img.data(), 0.5 * dt, dt, &ALONG_COARSE)
    });
    match r {
        Some(acc) => finite_or_zero(acc / (ALONG_COARSE_SUM * ACROSS_Q_SUM * 255.0)),
        None => strength_coarse(img, line, params),
    }
}

/// The full filter's strength G ([`strength`]: 16 stations) sampled on whole pixel
/// columns (rows) as [`strength_coarse_axis`] does (the border replicated for taps
/// outside the frame). The trackers' reported strength uses it.
pub fn strength_axis(img: ImageView<'_, u8>, line: &Line, params: &GaborParams) -> f32 {
    let r = AxisFrame::new(line, params, img.width(), img.height()).and_then(|f| {
        let dt = 1.0 / N_ALONG as f32;
        f.response(img.data(), 0.5 * dt, dt, &ALONG)
    });
    match r {
        Some(acc) => finite_or_zero(acc / (ALONG_SUM * ACROSS_Q_SUM * 255.0)),
        None => strength(img, line, params),
    }
}

/// The modified Gabor strength of [`modified_strength_given`] with every small filter
/// sampled on whole pixel columns (rows) as [`strength_coarse_axis`] does, given
/// `big` = [`strength_axis`]`(img, line, params)` (the border replicated for taps outside
/// the frame). The trackers' survival test uses it.
pub fn modified_strength_axis_given(
    img: ImageView<'_, u8>,
    line: &Line,
    params: &GaborParams,
    big: f32,
) -> f32 {
    if big.is_nan() || big < params.min_strength || big <= 0.0 {
        return 0.0;
    }
    let Some(f) = AxisFrame::new(line, params, img.width(), img.height()) else {
        return modified_strength_given(img, line, params, big);
    };
    let k = params.k.clamp(1, K_MAX);
    let small_norm: f32 = ALONG_SMALL.iter().sum::<f32>() * ACROSS_Q_SUM * 255.0;
    let dt = 1.0 / (k * M_PER_FILTER) as f32;
    let mut g = [0.0f32; K_MAX];
    for (i, gi) in g.iter_mut().take(k).enumerate() {
        let t0 = ((i * M_PER_FILTER) as f32 + 0.5) * dt;
        let Some(acc) = f.response(img.data(), t0, dt, &ALONG_SMALL) else {
            return modified_strength_given(img, line, params, big);
        };
        *gi = acc / small_norm / big;
    }
    finite_or_zero(percentile(
        g.get_mut(..k).unwrap_or(&mut []),
        params.percentile,
    ))
}

#[inline]
fn finite_or_zero(g: f32) -> f32 {
    if g.is_finite() {
        g
    } else {
        0.0
    }
}

/// A segment's geometry for the column (row) sampled filters. "Major" is the
/// coordinate the stations are rounded in (x unless the segment is steep), "minor" the
/// one interpolated; a normal distance v is a minor offset of v·`per_v`.
struct AxisFrame {
    /// p1's major and minor coordinates and the segment's extents in them.
    a1: f32,
    b1: f32,
    da: f32,
    db: f32,
    /// d(minor)/d(major) in fixed point (|slope| ≤ 1).
    slope: i32,
    /// Pixel index of (major, minor) = major·ms + minor·ns.
    ms: usize,
    ns: usize,
    /// Minor offsets of the across taps j·s (fixed point, signed).
    off: [i32; N_ACROSS],
    /// Every station's column and every tap's pixel pair lie inside the frame; when
    /// false, [`AxisFrame::response`] clamps them (the frame's border replicated).
    inside: bool,
    /// Largest major index and largest minor coordinate (fixed point) of the frame.
    amax: i32,
    bmax: i32,
}

/// The across profile h_j in 1/4096 ([`ACROSS`] rounded): with a tap difference below
/// 2^18 (255 gray levels at 2^FB) the profile's sum stays below 2^30, exact in i32.
const ACROSS_Q: [i32; N_ACROSS] = [1640, 1458, 554];
/// Σ ACROSS_Q / 4096: the quantised profile's response to a unit step.
const ACROSS_Q_SUM: f32 = (1640 + 1458 + 554) as f32 / 4096.0;

impl AxisFrame {
    /// `None` for a degenerate segment, a frame smaller than 2x2, or a segment more than
    /// [`AXIS_REACH`] px from the frame (its fixed-point walk could overflow).
    fn new(line: &Line, p: &GaborParams, w: usize, h: usize) -> Option<Self> {
        if !line.is_finite() || w < 2 || h < 2 || w >= 1 << 15 || h >= 1 << 15 {
            return None;
        }
        let (dx, dy) = (line.x2 - line.x1, line.y2 - line.y1);
        let len = math::sqrt(dx * dx + dy * dy);
        if !(len > 1e-3 && len.is_finite()) {
            return None;
        }
        let s = math::clamp(p.width_per_length * len, p.min_step, p.max_step);
        let steep = math::abs(dy) > math::abs(dx);
        let (a1, b1, da, db, na, nb) = if steep {
            (line.y1, line.x1, dy, dx, h, w)
        } else {
            (line.x1, line.y1, dx, dy, w, h)
        };
        let per_v = if steep { -len / dy } else { len / dx };
        let slope = db / da;
        // stations sit within 0.5 of the segment in major, so within 0.5·|slope| of it
        // in minor; the taps reach N_ACROSS·s·|per_v| further (1/64 px slack for the
        // fixed-point walk's rounding, ≤ 16 steps of ½/1024 px and the slope's)
        let ext = N_ACROSS as f32 * s * math::abs(per_v) + 0.5 * math::abs(slope) + 1.0 / 32.0;
        let (amin, amax) = (a1.min(a1 + da), a1.max(a1 + da));
        let (bmin, bmax) = (b1.min(b1 + db) - ext, b1.max(b1 + db) + ext);
        let inside =
            amin >= 0.0 && amax <= (na - 1) as f32 && bmin >= 0.0 && bmax < (nb - 1) as f32;
        let reach = AXIS_REACH as f32;
        if !(amin >= -reach && amax <= reach && bmin >= -reach && bmax <= reach) {
            return None;
        }
        let mut off = [0i32; N_ACROSS];
        for (j, o) in off.iter_mut().enumerate() {
            *o = to_fixed((j + 1) as f32 * s * per_v);
        }
        let (ms, ns) = if steep { (w, 1) } else { (1, w) };
        Some(Self {
            a1,
            b1,
            da,
            db,
            slope: to_fixed(slope),
            ms,
            ns,
            off,
            inside,
            amax: na as i32 - 1,
            bmax: (nb as i32 - 1) << FB,
        })
    }

    /// Σ_i a_i Σ_j h_j (I(+) − I(−)) over the stations at t0 + i·dt of the segment, in
    /// gray levels, with h_j = [`ACROSS_Q`] / 4096; `None` if a tap's pixel pair is not in
    /// `data`. The stations are walked in fixed point: station i's exact point (a, b) is
    /// moved along the segment to the nearest whole major coordinate. A segment not
    /// `inside` the frame is sampled with the border replicated, as
    /// [`sample`] does: a station's column is clamped into the frame after its minor
    /// coordinate is found, and a tap's minor coordinate is clamped to [0, n − 1].
    fn response(&self, data: &[u8], t0: f32, dt: f32, along: &[f32]) -> Option<f32> {
        if self.inside {
            self.response_with::<false>(data, t0, dt, along)
        } else {
            self.response_with::<true>(data, t0, dt, along)
        }
    }

    fn response_with<const CLAMP: bool>(
        &self,
        data: &[u8],
        t0: f32,
        dt: f32,
        along: &[f32],
    ) -> Option<f32> {
        let (ms, ns) = (self.ms, self.ns);
        let bmax = self.bmax;
        // a tap at fixed-point minor coordinate b on major index `col`, times 2^FB; when
        // clamping, b ∈ [0, bmax] and the pair (bi, bi + 1) stays in the frame with
        // bi ≤ n − 2 (fr = 2^FB then reads pixel n − 1 exactly)
        let tap = |col: usize, b: i32| -> Option<i32> {
            let (bi, fr) = if CLAMP {
                let b = b.clamp(0, bmax);
                let bi = (b >> FB).min((bmax >> FB) - 1);
                (bi as u32 as usize, b - (bi << FB))
            } else {
                ((b >> FB) as u32 as usize, b & ((1 << FB) - 1))
            };
            let i = bi.wrapping_mul(ns).wrapping_add(col);
            let p0 = *data.get(i)? as i32;
            let p1 = *data.get(i.wrapping_add(ns))? as i32;
            Some((p0 << FB) + (p1 - p0) * fr)
        };
        let a0 = to_fixed(self.a1 + t0 * self.da);
        let b0 = to_fixed(self.b1 + t0 * self.db);
        let (sa, sb) = (to_fixed(dt * self.da), to_fixed(dt * self.db));
        let mut acc = 0.0f32;
        for (i, &w) in along.iter().enumerate() {
            let k = i as i32;
            let a = a0 + k * sa;
            let col = (a + (1 << (FB - 1))) >> FB;
            // minor coordinate where the segment's line meets major = col
            let b = b0 + k * sb + ((((col << FB) - a) * self.slope) >> FB);
            let col = if CLAMP { col.clamp(0, self.amax) } else { col };
            let col = (col as u32 as usize).wrapping_mul(ms);
            let mut prof = 0i32;
            for (&o, &hq) in self.off.iter().zip(ACROSS_Q.iter()) {
                prof += hq * (tap(col, b + o)? - tap(col, b - o)?);
            }
            acc += w * prof as f32;
        }
        Some(acc * (1.0 / (ONE * 4096.0)))
    }
}

/// How far outside the frame (px, in either coordinate) the column-sampled filters
/// still take a segment: the fixed-point walk (2^FB per px, i32) has room for 2^20 px,
/// and frames are below 2^15 px.
const AXIS_REACH: i32 = 1 << 16;

fn filter_strength(
    img: ImageView<'_, u8>,
    line: &Line,
    params: &GaborParams,
    along: &[f32],
    along_sum: f32,
) -> f32 {
    let (data, w, h) = (img.data(), img.width(), img.height());
    let Some(f) = Frame::new(line, params, w, h) else {
        return 0.0;
    };
    let dt = 1.0 / along.len() as f32;
    let acc = f.response(data, w, h, 0.5 * dt, dt, along);
    let g = acc / (along_sum * across_norm() * 255.0);
    if g.is_finite() {
        g
    } else {
        0.0
    }
}

/// Modified Gabor strength (Algorithm 5): the `percentile`-th percentile of the k small
/// filters' responses along the line, each divided by the full filter's response R
/// (≈ 1 for a long uniform edge, low for a snow blob). 0 when R < `min_strength`
/// (which includes a line whose bright side is the wrong way round).
///
/// ```
/// use snowline_core::gabor::{modified_strength, GaborParams};
/// use snowline_core::geometry::Line;
/// use snowline_core::image::ImageView;
/// let px: Vec<u8> = (0..60 * 20).map(|i| if i / 60 >= 10 { 40 } else { 10 }).collect();
/// let img = ImageView::new(&px, 60, 20).unwrap();
/// let m = modified_strength(img, &Line::new(5.0, 9.5, 55.0, 9.5), &GaborParams::DEFAULT);
/// assert!((m - 1.0).abs() < 0.01);
/// ```
pub fn modified_strength(img: ImageView<'_, u8>, line: &Line, params: &GaborParams) -> f32 {
    modified_strength_given(img, line, params, strength(img, line, params))
}

/// [`modified_strength`] when the caller already has `big` = [`strength`]`(img, line,
/// params)` (the same result, one full filter fewer).
pub fn modified_strength_given(
    img: ImageView<'_, u8>,
    line: &Line,
    params: &GaborParams,
    big: f32,
) -> f32 {
    if big.is_nan() || big < params.min_strength || big <= 0.0 {
        return 0.0;
    }
    let (data, w, h) = (img.data(), img.width(), img.height());
    let Some(f) = Frame::new(line, params, w, h) else {
        return 0.0;
    };
    let k = params.k.clamp(1, K_MAX);
    let small_norm: f32 = ALONG_SMALL.iter().sum::<f32>() * across_norm() * 255.0;
    let dt = 1.0 / (k * M_PER_FILTER) as f32;
    let mut g = [0.0f32; K_MAX];
    for (i, gi) in g.iter_mut().take(k).enumerate() {
        let t0 = ((i * M_PER_FILTER) as f32 + 0.5) * dt;
        let acc = f.response(data, w, h, t0, dt, &ALONG_SMALL);
        *gi = acc / small_norm / big;
    }
    let out = percentile(g.get_mut(..k).unwrap_or(&mut []), params.percentile);
    if out.is_finite() {
        out
    } else {
        0.0
    }
}

/// The `p`-th percentile of `v` (sorted in place) by MATLAB's `prctile` rule: the sorted
/// values sit at percentiles 100 (i − ½) / n and are joined linearly, clamped at the ends.
fn percentile(v: &mut [f32], p: f32) -> f32 {
    // insertion sort: n ≤ K_MAX
    for i in 1..v.len() {
        let mut j = i;
        while j > 0 && v.get(j - 1) > v.get(j) {
            v.swap(j - 1, j);
            j -= 1;
        }
    }
    let n = v.len();
    if n == 0 {
        return 0.0;
    }
    let pos = math::clamp(p / 100.0 * n as f32 - 0.5, 0.0, (n - 1) as f32);
    let lo = pos as usize;
    let fr = pos - lo as f32;
    let a = v.get(lo).copied().unwrap_or(0.0);
    let b = v.get(lo + 1).copied().unwrap_or(a);
    a + fr * (b - a)
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 220;
    const H: usize = 220;

    /// White noise from a linear congruential generator seeded with `seed`.
    fn noise_image(seed: u32) -> [u8; W * H] {
        let mut rng = seed;
        core::array::from_fn(|_| {
            rng = rng.wrapping_mul(1664525).wrapping_add(1013904223);
            (rng >> 24) as u8
        })
    }

    /// Area-sampled ideal step: `base` on the dark side, `base + contrast` on the side of
    /// the bright-side normal of `line` (infinite), 8x8 supersampling per pixel.
    fn step_image(line: &Line, base: f32, contrast: f32) -> [u8; W * H] {
        let th = line.theta();
        let (s, c) = math::sin_cos(th);
        let (nx, ny) = (-s, c);
        let mut px = [0u8; W * H];
        let mut k = 0;
        let mut push = |v: u8| {
            px[k] = v;
            k += 1;
        };
        for y in 0..H {
            for x in 0..W {
                let vc = (x as f32 - line.x1) * nx + (y as f32 - line.y1) * ny;
                if math::abs(vc) > 0.75 {
                    let val = if vc > 0.0 { base + contrast } else { base };
                    push(math::round(math::clamp(val, 0.0, 255.0)) as u8);
                    continue;
                }
                let mut cover = 0.0;
                for sy in 0..8 {
                    for sx in 0..8 {
                        let xs = x as f32 + (sx as f32 + 0.5) / 8.0 - 0.5;
                        let ys = y as f32 + (sy as f32 + 0.5) / 8.0 - 0.5;
                        let v = (xs - line.x1) * nx + (ys - line.y1) * ny;
                        if v > 0.0 {
                            cover += 1.0;
                        }
                    }
                }
                let val = base + contrast * cover / 64.0;
                push(math::round(math::clamp(val, 0.0, 255.0)) as u8);
            }
        }
        px
    }

    fn seg(cx: f32, cy: f32, theta: f32, len: f32) -> Line {
        crate::geometry::LineParams {
            cx,
            cy,
            theta,
            half_len: 0.5 * len,
        }
        .line()
    }

    #[test]
    fn tap_tables_match_their_formulas() {
        assert!(math::abs(ALONG.iter().sum::<f32>() - ALONG_SUM) < 1e-5);
        for (i, &a) in ALONG.iter().enumerate() {
            let t = (i as f32 + 0.5) / N_ALONG as f32 - 0.5;
            assert!(math::abs(a - math::exp(-8.0 * t * t)) < 1e-6);
        }
        assert!(math::abs(ALONG_COARSE.iter().sum::<f32>() - ALONG_COARSE_SUM) < 1e-5);
        for (i, &a) in ALONG_COARSE.iter().enumerate() {
            let t = (i as f32 + 0.5) / N_ALONG_COARSE as f32 - 0.5;
            assert!(math::abs(a - math::exp(-8.0 * t * t)) < 1e-6);
        }
        for (i, &a) in ALONG_SMALL.iter().enumerate() {
            let t = (i as f32 + 0.5) / M_PER_FILTER as f32 - 0.5;
            assert!(math::abs(a - math::exp(-8.0 * t * t)) < 1e-6);
        }
        for (j, &hj) in ACROSS.iter().enumerate() {
            let m = (j + 1) as f32;
            let want = math::exp(-m * m / 4.5) * math::sin(core::f32::consts::TAU * m / 12.0);
            assert!(math::abs(hj - want) < 1e-6);
            assert!(math::abs(ACROSS_Q[j] as f32 / 4096.0 - hj) <= 0.5 / 4096.0);
        }
        assert_eq!(ACROSS_Q_SUM, ACROSS_Q.iter().sum::<i32>() as f32 / 4096.0);
        // the largest profile sum of tap differences fits an i32
        assert!(ACROSS_Q.iter().sum::<i32>() as i64 * (255 << FB) < i32::MAX as i64);
    }

    /// The full filter, and the trackers' coarse one.
    type Filter = fn(ImageView<'_, u8>, &Line, &GaborParams) -> f32;
    const FILTERS: [(usize, Filter); 2] = [(N_ALONG, strength), (N_ALONG_COARSE, strength_coarse)];

    #[test]
    fn ideal_step_gives_its_contrast_at_lengths_angles_and_subpixel_offsets() {
        let p = GaborParams::DEFAULT;
        for &(n_along, filter) in &FILTERS {
            for &len in &[12.0f32, 30.0, 60.0, 120.0, 200.0] {
                for deg in (0..360).step_by(17) {
                    for &off in &[0.0f32, 0.25, 0.5, 0.8] {
                        let th = (deg as f32).to_radians();
                        let l = seg(110.0 + off, 110.0 + 0.37 * off, th, len);
                        for &(base, c) in &[(10.0f32, 25.0f32), (128.0, 51.0)] {
                            let img = step_image(&l, base, c);
                            let v = ImageView::new(&img, W, H).unwrap();
                            let g = filter(v, &l, &p);
                            let want = c / 255.0;
                            assert!(
                                math::abs(g - want) <= 0.06 * want,
                                "{n_along} taps, len {len} deg {deg} off {off}: G {g} want {want}"
                            );
                            // reversed line: same magnitude, opposite sign
                            let gr = filter(v, &l.reversed(), &p);
                            assert!(math::abs(gr + g) < 2e-4);
                            // and the coarse filter agrees with the full one on the step
                            let full = strength(v, &l, &p);
                            assert!(math::abs(g - full) <= 0.03 * want, "{g} vs {full}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn axis_filter_gives_the_contrast_of_an_ideal_step_and_follows_the_coarse_filter() {
        let p = GaborParams::DEFAULT;
        let mut worst = 0.0f32;
        for &len in &[12.0f32, 30.0, 60.0, 120.0, 200.0] {
            for deg in (0..360).step_by(13) {
                for &off in &[0.0f32, 0.25, 0.5, 0.8] {
                    let th = (deg as f32).to_radians();
                    let l = seg(110.0 + off, 110.0 + 0.37 * off, th, len);
                    for &(base, c) in &[(10.0f32, 25.0f32), (128.0, 51.0)] {
                        let img = step_image(&l, base, c);
                        let v = ImageView::new(&img, W, H).unwrap();
                        assert!(AxisFrame::new(&l, &p, W, H).is_some(), "in-frame path");
                        let g = strength_coarse_axis(v, &l, &p);
                        let want = c / 255.0;
                        assert!(
                            math::abs(g - want) <= 0.06 * want,
                            "len {len} deg {deg} off {off}: G {g} want {want}"
                        );
                        let gr = strength_coarse_axis(v, &l.reversed(), &p);
                        assert!(math::abs(gr + g) < 2e-4, "{gr} vs {g}");
                        let coarse = strength_coarse(v, &l, &p);
                        assert!(math::abs(g - coarse) <= 0.03 * want, "{g} vs {coarse}");
                        worst = worst.max(math::abs(g - coarse) / want);
                    }
                }
            }
        }
        assert!(worst > 0.0, "the two filters are different samplings");
    }

    #[test]
    fn axis_filter_moves_smoothly_with_a_line_crossing_a_step() {
        // G as the line slides across an edge by 1/20 px steps: no jumps (a nearest-pixel
        // sampling would jump by a large fraction of c at half-pixel crossings)
        let p = GaborParams::DEFAULT;
        let mut res = [(0f32, 0f32, 0f32); 7];
        for (n, &deg) in [0.0f32, 7.0, 30.0, 45.0, 63.0, 90.0, 151.0]
            .iter()
            .enumerate()
        {
            let th = deg.to_radians();
            let edge = seg(110.0, 110.0, th, 80.0);
            let img = step_image(&edge, 20.0, 40.0);
            let v = ImageView::new(&img, W, H).unwrap();
            let (s, c) = math::sin_cos(th);
            let mut prev = None;
            let mut mx = [0f32; 2];
            for k in -40..=40 {
                let d = k as f32 * 0.05;
                let l = seg(110.0 - d * s, 110.0 + d * c, th, 80.0);
                let g = strength_coarse_axis(v, &l, &p);
                let gb = strength_coarse(v, &l, &p);
                if let Some((q, qb)) = prev {
                    let (ja, jb): (f32, f32) = (g - q, gb - qb);
                    mx[0] = mx[0].max(ja.abs());
                    mx[1] = mx[1].max(jb.abs());
                }
                prev = Some((g, gb));
            }
            res[n] = (deg, mx[0] / (40.0 / 255.0), mx[1] / (40.0 / 255.0));
        }
        // the bilinear coarse filter's largest change per 1/20 px is 1.1–1.9% of c (the
        // edge's own slope); the column sampling adds at most ≈ 1.4% at some angles, where
        // a nearest-pixel sampling would jump by tens of percent
        for &(deg, axis, bilinear) in &res {
            assert!(
                axis < 0.045 && axis < bilinear + 0.02,
                "{deg}°: {axis} vs {bilinear}"
            );
        }
    }

    /// The column (row) sampled coarse filter evaluated by its formulas in f64: stations
    /// at the nearest whole major coordinate, taps at the line's minor coordinate there
    /// plus the normal offset, linear interpolation along the column, the border
    /// replicated (major index and minor coordinate clamped into the frame).
    fn naive_axis(px: &[u8], w: usize, h: usize, l: &Line, p: &GaborParams) -> f32 {
        let at = |x: usize, y: usize| px[y * w + x] as f64;
        let (dx, dy) = ((l.x2 - l.x1) as f64, (l.y2 - l.y1) as f64);
        let len = libm::sqrt(dx * dx + dy * dy);
        let step = math::clamp(p.width_per_length * len as f32, p.min_step, p.max_step) as f64;
        let steep = dy.abs() > dx.abs();
        // (major, minor) coordinates and the frame's extents in them
        let (a1, b1, da, db, na, nb) = if steep {
            (l.y1 as f64, l.x1 as f64, dy, dx, h, w)
        } else {
            (l.x1 as f64, l.y1 as f64, dx, dy, w, h)
        };
        let per_v = if steep { -len / dy } else { len / dx };
        let (mut acc, mut norm) = (0.0f64, 0.0f64);
        for (i, &a) in ALONG_COARSE.iter().enumerate() {
            let tt = (i as f64 + 0.5) / N_ALONG_COARSE as f64;
            let major = libm::floor(a1 + tt * da + 0.5);
            let minor = b1 + (major - a1) * db / da;
            let m = major.clamp(0.0, (na - 1) as f64) as usize;
            for (j, &hq) in ACROSS_Q.iter().enumerate() {
                let hj = hq as f64 / 4096.0;
                let v = (j + 1) as f64 * step;
                let mut pair = [0.0f64; 2];
                for (k, sign) in [1.0f64, -1.0].into_iter().enumerate() {
                    let b = (minor + sign * v * per_v).clamp(0.0, (nb - 1) as f64);
                    let bi = (libm::floor(b) as usize).min(nb - 2);
                    let f = b - bi as f64;
                    let (p0, p1) = if steep {
                        (at(bi, m), at(bi + 1, m))
                    } else {
                        (at(m, bi), at(m, bi + 1))
                    };
                    pair[k] = p0 + f * (p1 - p0);
                }
                acc += a as f64 * hj * (pair[0] - pair[1]);
                norm += a as f64 * hj;
            }
        }
        (acc / norm / 255.0) as f32
    }

    /// True when a station of `l` lies within rounding of a half-integer major
    /// coordinate (the fixed-point walk may then pick the other column).
    fn near_half(l: &Line) -> bool {
        let (a1, da) = if libm::fabsf(l.y2 - l.y1) > libm::fabsf(l.x2 - l.x1) {
            (l.y1 as f64, (l.y2 - l.y1) as f64)
        } else {
            (l.x1 as f64, (l.x2 - l.x1) as f64)
        };
        (0..N_ALONG_COARSE).any(|i| {
            let am = a1 + (i as f64 + 0.5) / N_ALONG_COARSE as f64 * da;
            libm::fabs(am - libm::floor(am) - 0.5) < 0.02
        })
    }

    #[test]
    fn axis_filter_matches_a_naive_evaluation_on_a_random_image() {
        let p = GaborParams::DEFAULT;
        let px = noise_image(987);
        let img = ImageView::new(&px, W, H).unwrap();
        let mut checked = 0;
        for t in 0..90 {
            let l = seg(
                60.0 + (t * 37 % 100) as f32 + 0.13 * t as f32,
                60.0 + (t * 53 % 100) as f32 + 0.29 * t as f32,
                0.17 * t as f32,
                10.0 + (t * 7 % 80) as f32,
            );
            if !AxisFrame::new(&l, &p, W, H).is_some_and(|f| f.inside) || near_half(&l) {
                continue;
            }
            checked += 1;
            let want = naive_axis(&px, W, H, &l, &p);
            let g = strength_coarse_axis(img, &l, &p);
            // 1/1024 px fixed point on white noise: well under 1e-3 of G
            assert!(math::abs(g - want) < 1e-3, "{t}: {g} vs {want}");
        }
        assert!(checked >= 50, "{checked}");
    }

    #[test]
    fn axis_filter_replicates_the_border_for_taps_outside_the_frame() {
        let p = GaborParams::DEFAULT;
        let (w, h) = (64usize, 48usize);
        let px: [u8; 64 * 48] = core::array::from_fn(|i| (i * 37 % 251) as u8);
        let img = ImageView::new(&px, w, h).unwrap();
        let (mut inside, mut clamped) = (0, 0);
        for k in 0..3000 {
            let th = k as f32 * 0.0137;
            let (cx, cy) = ((k * 7 % 80) as f32 - 8.0, (k * 11 % 60) as f32 - 6.0);
            let l = seg(cx, cy, th, 10.0 + (k % 31) as f32);
            let g = strength_coarse_axis(img, &l, &p);
            assert!(g.is_finite());
            let f = AxisFrame::new(&l, &p, w, h).unwrap();
            if f.inside {
                inside += 1;
                // the clamping walk changes nothing inside the frame
                let dt = 1.0 / N_ALONG_COARSE as f32;
                let a = f.response_with::<true>(&px, 0.5 * dt, dt, &ALONG_COARSE);
                let b = f.response_with::<false>(&px, 0.5 * dt, dt, &ALONG_COARSE);
                assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits), "{k}");
            } else {
                clamped += 1;
            }
            if !near_half(&l) {
                let want = naive_axis(&px, w, h, &l, &p);
                assert!(math::abs(g - want) < 1e-3, "{k}: {g} vs {want}");
            }
        }
        assert!(inside > 100 && clamped > 100, "{inside} {clamped}");
        assert_eq!(
            strength_coarse_axis(img, &Line::new(3.0, 3.0, 3.0, 3.0), &p),
            0.0
        );
        assert_eq!(
            strength_coarse_axis(img, &Line::new(f32::NAN, 3.0, 3.0, 3.0), &p),
            0.0
        );
        // far away: the bilinear filter's clamped path
        let far = Line::new(1e6, 3.0, 1e6 + 20.0, 5.0);
        assert!(AxisFrame::new(&far, &p, w, h).is_none());
        assert_eq!(
            strength_coarse_axis(img, &far, &p).to_bits(),
            strength_coarse(img, &far, &p).to_bits()
        );
    }

    #[test]
    fn axis_filter_at_the_border_follows_the_bilinear_filter_on_a_step() {
        // an edge crossing the whole frame: lines reaching past the frame's ends (as
        // particles do) read the replicated step, as the bilinear filter's clamped taps do
        let p = GaborParams::DEFAULT;
        for &deg in &[0.0f32, 12.0, 33.0, 58.0, 90.0, 125.0, 170.0, 200.0, 300.0] {
            let th = deg.to_radians();
            let edge = seg(110.0, 110.0, th, 400.0);
            let img = step_image(&edge, 20.0, 40.0);
            let v = ImageView::new(&img, W, H).unwrap();
            for &(len, shift) in &[(300.0f32, 0.0f32), (260.0, 60.0), (240.0, -75.0)] {
                let (s, c) = math::sin_cos(th);
                let l = seg(110.0 + shift * c, 110.0 + shift * s, th, len);
                let f = AxisFrame::new(&l, &p, W, H).unwrap();
                assert!(!f.inside, "{deg} {len} {shift}");
                let g = strength_coarse_axis(v, &l, &p);
                let gb = strength_coarse(v, &l, &p);
                // stations past a side of the frame read a clamped row, where both taps of
                // a pair may land on one pixel: both filters lose that station alike
                let want = 40.0 / 255.0;
                assert!(g > 0.5 * want, "{deg}: {g}");
                assert!(math::abs(g - gb) <= 0.03 * want, "{deg} {len}: {g} vs {gb}");
            }
        }
    }

    #[test]
    fn modified_strength_given_the_strength_equals_modified_strength() {
        let p = GaborParams::DEFAULT;
        let l = seg(110.0, 110.0, 0.4, 120.0);
        let img = step_image(&l, 20.0, 20.0);
        let v = ImageView::new(&img, W, H).unwrap();
        for &t in &[0.0f32, 0.3, 2.0, 4.0] {
            let m = seg(110.0, 110.0 + t, 0.4 + 0.1 * t, 120.0 - 10.0 * t);
            let a = modified_strength(v, &m, &p);
            let b = modified_strength_given(v, &m, &p, strength(v, &m, &p));
            assert_eq!(a.to_bits(), b.to_bits());
        }
    }

    #[test]
    fn constant_offset_does_not_change_strength() {
        let p = GaborParams::DEFAULT;
        let l = seg(100.0, 90.0, 0.7, 80.0);
        let a = step_image(&l, 0.0, 40.0);
        let mut b = a;
        b.iter_mut().for_each(|x| *x += 128);
        let ga = strength(ImageView::new(&a, W, H).unwrap(), &l, &p);
        let gb = strength(ImageView::new(&b, W, H).unwrap(), &l, &p);
        assert!(math::abs(ga - gb) < 1e-6, "{ga} {gb}");
        let flat = [128u8; W * H];
        let g0 = strength(ImageView::new(&flat, W, H).unwrap(), &l, &p);
        assert_eq!(g0, 0.0);
    }

    #[test]
    fn strength_matches_naive_filter_on_random_image() {
        // naive: evaluate the separable kernel tap by tap with the formulas, nearest
        // to nothing: the same bilinear sampling, weights recomputed with exp/sin.
        let p = GaborParams::DEFAULT;
        let px = noise_image(12345);
        let img = ImageView::new(&px, W, H).unwrap();
        for &(n_along, filter) in &FILTERS {
            for t in 0..20 {
                let l = seg(
                    20.0 + 9.0 * t as f32,
                    30.0 + 7.0 * t as f32,
                    0.3 * t as f32,
                    10.0 + 8.0 * t as f32,
                );
                let len = l.length();
                let (s, c) = math::sin_cos(l.theta());
                let step = math::clamp(p.width_per_length * len, p.min_step, p.max_step);
                let (mut acc, mut norm) = (0.0f64, 0.0f64);
                for i in 0..n_along {
                    let u = ((i as f32 + 0.5) / n_along as f32 - 0.5) * len;
                    let su = len / 4.0;
                    let a = math::exp(-u * u / (2.0 * su * su));
                    let (cx, cy) = l.centre();
                    for j in 1..=N_ACROSS {
                        let v = j as f32 * step;
                        let sv = 1.5 * step;
                        let hv = math::exp(-v * v / (2.0 * sv * sv))
                            * math::sin(core::f32::consts::TAU * v / (12.0 * step));
                        let (x, y) = (cx + u * c, cy + u * s);
                        let b = sample(&px, W, H, x - v * s, y + v * c);
                        let d = sample(&px, W, H, x + v * s, y - v * c);
                        acc += (a * hv) as f64 * (b - d) as f64;
                        norm += (a * hv) as f64;
                    }
                }
                let want = (acc / norm / 255.0) as f32;
                let g = filter(img, &l, &p);
                // the in-frame fast path samples at 1/1024 px: on white noise (neighbours
                // differ by up to 255) that moves G by well under 1e-3
                assert!(math::abs(g - want) < 1e-3, "{t}: {g} vs {want}");
            }
        }
    }

    #[test]
    fn supports_touching_the_border_never_overflow() {
        // lines whose support's bounding box starts exactly at the frame's edge: the
        // fixed-point walk's rounding must not step outside (a panic in debug builds)
        let p = GaborParams::DEFAULT;
        let (w, h) = (64usize, 48usize);
        let px: [u8; 64 * 48] = core::array::from_fn(|i| (i * 37 % 251) as u8);
        let img = ImageView::new(&px, w, h).unwrap();
        for k in 0..2000 {
            let th = k as f32 * 0.0137;
            let (s, c) = math::sin_cos(th);
            let len = 10.0 + (k % 23) as f32;
            let step = math::clamp(p.width_per_length * len, p.min_step, p.max_step);
            let (ex, ey) = (3.0 * step * math::abs(s), 3.0 * step * math::abs(c));
            // x1 = min x − ex = 0 and y1 likewise (then the other corners)
            let (dx, dy) = (len * c, len * s);
            let x0 = ex + if dx < 0.0 { -dx } else { 0.0 };
            let y0 = ey + if dy < 0.0 { -dy } else { 0.0 };
            let corners = [
                (x0, y0),
                (w as f32 - 1.0 - ex - x0 - dx + 2.0 * ex, y0),
                (x0, h as f32 - 1.0 - ey - y0 - dy + 2.0 * ey),
            ];
            for (j, &(x, y)) in corners.iter().enumerate() {
                let nudge = (k % 7) as f32 * 1e-4 * if j == 0 { 1.0 } else { -1.0 };
                let l = Line::new(x + nudge, y + nudge, x + nudge + dx, y + nudge + dy);
                let g = strength(img, &l, &p);
                assert!(g.is_finite());
                let _ = modified_strength(img, &l, &p);
            }
        }
    }

    #[test]
    fn degenerate_and_outside_lines_are_harmless() {
        let p = GaborParams::DEFAULT;
        let px = [50u8; 16 * 8];
        let img = ImageView::new(&px, 16, 8).unwrap();
        assert_eq!(strength(img, &Line::new(3.0, 3.0, 3.0, 3.0), &p), 0.0);
        assert_eq!(strength(img, &Line::new(f32::NAN, 3.0, 3.0, 3.0), &p), 0.0);
        assert_eq!(strength(img, &Line::new(-1e30, 3.0, 1e30, 3.0), &p), 0.0);
        assert_eq!(
            strength(img, &Line::new(-500.0, -90.0, 900.0, 400.0), &p),
            0.0
        );
        assert_eq!(
            modified_strength(img, &Line::new(f32::INFINITY, 0.0, 1.0, 1.0), &p),
            0.0
        );
        let one = [7u8; 1];
        let img1 = ImageView::new(&one, 1, 1).unwrap();
        assert_eq!(strength(img1, &Line::new(0.0, 0.0, 5.0, 5.0), &p), 0.0);
    }

    #[test]
    fn modified_strength_is_one_on_long_uniform_edge_and_low_on_a_blob() {
        let p = GaborParams::DEFAULT;
        let l = seg(110.0, 110.0, 0.4, 120.0);
        let img = step_image(&l, 20.0, 20.0);
        let m = modified_strength(ImageView::new(&img, W, H).unwrap(), &l, &p);
        assert!(math::abs(m - 1.0) < 0.05, "edge: {m}");
        // a bright 8x4 blob just on the bright side of the line, on a flat background
        let mut blob = [20u8; W * H];
        let (cx, cy) = (110usize, 112usize);
        for y in cy - 2..cy + 2 {
            for x in cx - 4..cx + 4 {
                blob[y * W + x] = 200;
            }
        }
        let l = Line::new(60.0, 110.0, 160.0, 110.0);
        let v = ImageView::new(&blob, W, H).unwrap();
        let g = strength(v, &l, &p);
        assert!(g > 0.02, "the plain Gabor is fooled by the blob: {g}");
        let m = modified_strength(v, &l, &p);
        assert!(m < 0.2, "blob: {m}");
        // the wrong orientation has no modified strength
        let img = step_image(&seg(110.0, 110.0, 0.4, 120.0), 20.0, 20.0);
        let m = modified_strength(
            ImageView::new(&img, W, H).unwrap(),
            &seg(110.0, 110.0, 0.4, 120.0).reversed(),
            &p,
        );
        assert_eq!(m, 0.0);
    }

    #[test]
    fn modified_strength_tolerates_a_short_gap() {
        // a long edge occluded over 1/9 of its length keeps a modified strength near 1
        let p = GaborParams::DEFAULT;
        let l = Line::new(20.0, 100.5, 200.0, 100.5);
        let mut img = step_image(&l, 20.0, 30.0);
        for y in 90..112 {
            for x in 100..120 {
                img[y * W + x] = 20;
            }
        }
        let m = modified_strength(ImageView::new(&img, W, H).unwrap(), &l, &p);
        assert!(m > 0.9, "{m}");
    }

    #[test]
    fn percentile_follows_matlab_prctile() {
        // prctile([1..9], 70) = 6.8 ; prctile([3 1 2], 50) = 2 ; prctile(x, 100) = max
        let mut v = [9.0, 1.0, 8.0, 2.0, 7.0, 3.0, 6.0, 4.0, 5.0];
        assert!(math::abs(percentile(&mut v, 70.0) - 6.8) < 1e-5);
        let mut v = [3.0, 1.0, 2.0];
        assert_eq!(percentile(&mut v, 50.0), 2.0);
        assert_eq!(percentile(&mut v, 100.0), 3.0);
        assert_eq!(percentile(&mut v, 0.0), 1.0);
        assert_eq!(percentile(&mut [], 70.0), 0.0);
    }

    #[test]
    fn params_reject_inverted_step_bounds() {
        let mut p = GaborParams::DEFAULT;
        assert!(p.validate().is_ok());
        p.min_step = 3.0;
        assert!(matches!(
            p.validate(),
            Err(ParamError::Inconsistent {
                field: "min_step",
                ..
            })
        ));
    }
}
