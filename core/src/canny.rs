//! Canny edge detection (SPEC §3.5, thesis §3.2.3): Gaussian smoothing, Sobel gradient,
//! non-maximum suppression with interpolation, and exact hysteresis with an explicit,
//! bounded stack.
//!
//! Steps (each a fixed number of passes over the frame):
//!
//! 1. **Smooth** with a Gaussian of standard deviation σ (thesis: 3), truncated at
//!    r = ⌊4σ + ½⌋ pixels, separable (vertical pass from the u8 frame into f32, then
//!    horizontal in place). Outside the frame the image counts as missing: the kernel
//!    is renormalised over the pixels inside (scikit-image's `mode='constant'` with its
//!    bleed-over correction), so borders are neither darkened nor mirrored.
//! 2. **Gradient** by the 3x3 Sobel operator on the smoothed image (border pixels
//!    replicate their neighbour, as `scipy.ndimage.sobel`'s `reflect` mode does one pixel
//!    out). Magnitudes are in Sobel units of the 0..255 image (an ideal step of
//!    contrast c smoothed by σ peaks at 8c / (σ√(2π))) and are stored as a 16-bit float
//!    code (5-bit exponent, 11-bit mantissa: relative error < 0.05% over 2⁻⁸..2²²,
//!    order-preserving), two per word. A fixed-point u16 was tried first: its rounding
//!    made ties in the suppression step and cost 2–5% agreement with skimage on dim
//!    frames.
//! 3. **Thresholds.** Absolute (`low`, `high`, in those units, as skimage takes them for
//!    a u8 image), or automatic as MATLAB's `edge(I, 'canny')` chooses them, which is
//!    what the thesis ran: normalise the magnitude by its maximum, take a 64-bin
//!    histogram (bin = round(63·m/max)), high = (first bin whose cumulative count exceeds
//!    70% of the pixels + 1) / 64 · max, low = 0.4 · high.
//! 4. **Non-maximum suppression** (skimage's bilinear rule): a pixel inside the 1-pixel
//!    border with m ≥ low is kept when m is at least the magnitude interpolated between
//!    the two pixels the gradient points to, on both sides.
//! 5. **Hysteresis**: kept pixels with m ≥ high seed an explicit stack; every kept pixel
//!    8-connected to a seed becomes an edge. Each pixel is pushed at most once, so the
//!    stack (in the word scratch, capacity w·h) can never overflow: exact, no recursion,
//!    no truncation.
//!
//! **Output.** One byte per pixel: 0, or [`EDGE`] | d where d (6 bits) is the gradient
//! direction modulo 180° in 64 bins of 2.8125° (bin 0 = gradient along ±x, bin 32 =
//! along ±y). The Hough stage votes only near that direction.
//!
//! **Memory.** `words` holds the smoothed image (w·h f32), a row buffer and then the
//! magnitudes (w·h u16, two per word); afterwards the stack reuses the first w·h words.
//! See [`scratch_words`].
//!
//! **Cost.** For σ = 3 at 340x185: 2·13 multiply-adds per pixel for the blur, ~12
//! operations per pixel for the gradient, then NMS and hysteresis only on pixels above
//! `low`. Work is bounded by the frame size whatever it holds.
//!
//! **Accuracy.** Agrees with `skimage.feature.canny(sigma=3, low, high)` on real frames
//! (fixtures in `fixtures/canny/`, checked by `tests/tests/canny_fixture.rs`): ≥ 97% of
//! each map's edge pixels have one of the other's within 1 px.

use crate::math;

/// Edge flag in the output byte (the low 6 bits hold the direction).
pub const EDGE: u8 = 0xC0;
/// Largest Gaussian radius (σ up to 4.9).
pub const R_MAX: usize = 20;
/// Largest σ accepted.
pub const SIGMA_MAX: f32 = 4.9;
/// Direction bins over 180°.
pub const DIR_BINS: usize = 64;

const STATE_MASK: u8 = 0xC0;
const WEAK: u8 = 0x40;
const STRONG: u8 = 0x80;

/// True when the byte marks an edge pixel.
#[inline]
pub fn is_edge(b: u8) -> bool {
    b & STATE_MASK == EDGE
}

/// The direction bin (0..64) of an edge byte: the gradient angle modulo 180°.
#[inline]
pub fn direction(b: u8) -> u8 {
    b & 0x3F
}

/// Canny configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CannyParams {
    /// Gaussian standard deviation (px), at most [`SIGMA_MAX`].
    pub sigma: f32,
    /// Choose the thresholds from the frame (MATLAB's rule) instead of `low`/`high`.
    pub auto: bool,
    /// Auto: fraction of pixels below the high threshold (MATLAB: 0.7).
    pub not_edges: f32,
    /// Auto: low / high (MATLAB: 0.4).
    pub ratio: f32,
    /// Absolute low threshold (Sobel gray-level units, skimage's for a u8 image).
    pub low: f32,
    /// Absolute high threshold.
    pub high: f32,
}

impl CannyParams {
    /// σ = 3 and MATLAB's automatic thresholds (the thesis's settings).
    pub const DEFAULT: Self = Self {
        sigma: 3.0,
        auto: true,
        not_edges: 0.7,
        ratio: 0.4,
        low: 2.0,
        high: 5.0,
    };

    /// Fixed thresholds, as `skimage.feature.canny(sigma, low, high)` takes them.
    pub const fn absolute(sigma: f32, low: f32, high: f32) -> Self {
        Self {
            sigma,
            auto: false,
            not_edges: 0.7,
            ratio: 0.4,
            low,
            high,
        }
    }
}

impl Default for CannyParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Errors of [`canny`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum CannyError {
    /// A scratch buffer is too small for the frame.
    ScratchTooSmall {
        /// Words or bytes needed.
        needed: usize,
        /// Words or bytes given.
        given: usize,
    },
    /// σ is not in (0, [`SIGMA_MAX`]].
    BadSigma {
        /// The rejected σ.
        sigma: f32,
    },
}

impl core::fmt::Display for CannyError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CannyError::ScratchTooSmall { needed, given } => {
                write!(f, "Canny scratch has {given} elements, {needed} needed")
            }
            CannyError::BadSigma { sigma } => {
                write!(f, "Canny sigma {sigma} is outside (0, {SIGMA_MAX}]")
            }
        }
    }
}

impl core::error::Error for CannyError {}

/// What one run found.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CannyStats {
    /// Edge pixels in the output.
    pub edge_pixels: u32,
    /// Low threshold used (Sobel gray levels).
    pub low: f32,
    /// High threshold used.
    pub high: f32,
    /// Largest gradient magnitude.
    pub max_magnitude: f32,
}

/// `u32` scratch words [`canny`] needs for a `w`×`h` frame: the smoothed image, then
/// room for a padded row or the u16 magnitudes, whichever is larger (1.5·w·h for any
/// frame of at least 64x24).
pub const fn scratch_words(w: usize, h: usize) -> usize {
    let row = w + 2 * R_MAX;
    let mag = (w * h).div_ceil(2);
    w * h + if row > mag { row } else { mag }
}

/// The normalised Gaussian taps w[0..=r] for σ, and r.
fn kernel(sigma: f32) -> ([f32; R_MAX + 1], usize) {
    let r = ((4.0 * sigma + 0.5) as usize).min(R_MAX);
    let mut k = [0.0f32; R_MAX + 1];
    let mut sum = 0.0;
    for (i, v) in k.iter_mut().enumerate().take(r + 1) {
        let x = i as f32;
        *v = math::exp(-x * x / (2.0 * sigma * sigma));
        sum += if i == 0 { *v } else { 2.0 * *v };
    }
    for v in k.iter_mut() {
        *v /= sum;
    }
    (k, r)
}

/// Sum of the taps that land inside [0, n) for position i.
fn inside_weight(k: &[f32; R_MAX + 1], r: usize, i: usize, n: usize) -> f32 {
    let mut s = k[0];
    for d in 1..=r {
        if i >= d {
            s += k[d];
        }
        if i + d < n {
            s += k[d];
        }
    }
    s
}

/// Step 1: smoothed image as f32 bits in `out[..w*h]`, using `row` (w + 2r words).
fn smooth(img: &[u8], w: usize, h: usize, sigma: f32, out: &mut [u32], row: &mut [u32]) {
    let (k, r) = kernel(sigma);
    // vertical pass: u8 rows -> f32 rows
    const CH: usize = 64;
    let mut acc = [0.0f32; CH];
    for (y, orow) in out.chunks_exact_mut(w).take(h).enumerate() {
        let scale = 1.0 / inside_weight(&k, r, y, h);
        let mut x0 = 0;
        while x0 < w {
            let n = CH.min(w - x0);
            let acc = &mut acc[..n];
            if let Some(src) = img.get(y * w + x0..y * w + x0 + n) {
                for (a, &s) in acc.iter_mut().zip(src) {
                    *a = k[0] * s as f32;
                }
            }
            for (d, &kd) in k.iter().enumerate().take(r + 1).skip(1) {
                let up = y
                    .checked_sub(d)
                    .and_then(|yy| img.get(yy * w + x0..yy * w + x0 + n));
                let dn = if y + d < h {
                    img.get((y + d) * w + x0..(y + d) * w + x0 + n)
                } else {
                    None
                };
                match (up, dn) {
                    (Some(u), Some(v)) => {
                        for ((a, &p), &q) in acc.iter_mut().zip(u).zip(v) {
                            *a += kd * (p as f32 + q as f32);
                        }
                    }
                    (Some(u), None) | (None, Some(u)) => {
                        for (a, &p) in acc.iter_mut().zip(u) {
                            *a += kd * p as f32;
                        }
                    }
                    (None, None) => {}
                }
            }
            if let Some(o) = orow.get_mut(x0..x0 + n) {
                for (o, &a) in o.iter_mut().zip(acc.iter()) {
                    *o = (a * scale).to_bits();
                }
            }
            x0 += n;
        }
    }
    // horizontal pass in place through a zero-padded copy of each row
    let mut edge_scale = [1.0f32; 2 * R_MAX];
    let nb = r.min(w);
    for i in 0..nb {
        if let Some(s) = edge_scale.get_mut(i) {
            *s = 1.0 / inside_weight(&k, r, i, w);
        }
        if let Some(s) = edge_scale.get_mut(R_MAX + i) {
            *s = 1.0 / inside_weight(&k, r, w - 1 - i, w);
        }
    }
    let Some(pad) = row.get_mut(..w + 2 * r) else {
        return;
    };
    for orow in out.chunks_exact_mut(w).take(h) {
        pad.iter_mut().for_each(|p| *p = 0);
        if let Some(mid) = pad.get_mut(r..r + w) {
            mid.copy_from_slice(orow);
        }
        let pad: &[u32] = pad;
        for (x, o) in orow.iter_mut().enumerate() {
            let c = pad.get(x..x + 2 * r + 1).unwrap_or(&[]);
            let mut s = 0.0f32;
            // taps symmetric around c[r]
            for (d, &kd) in k.iter().enumerate().take(r + 1) {
                let a = c.get(r - d).map_or(0.0, |&v| f32::from_bits(v));
                let b = if d == 0 {
                    0.0
                } else {
                    c.get(r + d).map_or(0.0, |&v| f32::from_bits(v))
                };
                s += kd * (a + b);
            }
            if x < nb {
                s *= edge_scale.get(x).copied().unwrap_or(1.0);
            }
            if w - 1 - x < nb {
                s *= edge_scale.get(R_MAX + (w - 1 - x)).copied().unwrap_or(1.0);
            }
            *o = s.to_bits();
        }
    }
}

/// Sobel gradient (gx, gy) of the f32 image at (x, y), neighbours clamped into the frame.
#[inline]
fn sobel(b: &[u32], w: usize, h: usize, x: usize, y: usize) -> (f32, f32) {
    let xm = x.saturating_sub(1);
    let xp = if x + 1 < w { x + 1 } else { x };
    let ym = y.saturating_sub(1);
    let yp = if y + 1 < h { y + 1 } else { y };
    let p = |xx: usize, yy: usize| b.get(yy * w + xx).map_or(0.0, |&v| f32::from_bits(v));
    let (a, bb, c) = (p(xm, ym), p(x, ym), p(xp, ym));
    let (d, f) = (p(xm, y), p(xp, y));
    let (g, hh, i) = (p(xm, yp), p(x, yp), p(xp, yp));
    let gx = (c + 2.0 * f + i) - (a + 2.0 * d + g);
    let gy = (g + 2.0 * hh + i) - (a + 2.0 * bb + c);
    (gx, gy)
}

/// u16 magnitude `i` from the packed words.
#[inline]
fn mag_at(m: &[u32], i: usize) -> f32 {
    m.get(i / 2).map_or(0.0, |&v| {
        decode_mag(((v >> ((i & 1) * 16)) & 0xFFFF) as u16)
    })
}

/// Smallest non-zero magnitude the 16-bit code holds (2⁻⁸ Sobel gray levels); smaller
/// ones (float rounding on flat areas) count as 0.
const MAG_MIN: f32 = 1.0 / 256.0;
/// Exponent bias of the code: [`MAG_MIN`] has code exponent 1.
const MAG_EXP0: u32 = 127 - 9;

/// 16-bit float code of a magnitude: 5-bit exponent from 2⁻⁸, 11-bit mantissa,
/// truncated; 0 below 2⁻¹⁶, saturating at the top. Order-preserving.
#[inline]
fn encode_mag(m: f32) -> u16 {
    if m.is_nan() || m < MAG_MIN {
        return 0;
    }
    let bits = m.to_bits();
    let e = (bits >> 23).saturating_sub(MAG_EXP0);
    if e > 31 {
        return u16::MAX;
    }
    ((e << 11) | ((bits >> 12) & 0x7FF)) as u16
}

/// Inverse of [`encode_mag`] (to within its truncation).
#[inline]
fn decode_mag(c: u16) -> f32 {
    if c == 0 {
        return 0.0;
    }
    let c = c as u32;
    f32::from_bits((((c >> 11) + MAG_EXP0) << 23) | ((c & 0x7FF) << 12))
}

/// Gradient direction modulo π as a bin of [`DIR_BINS`], from a rational approximation
/// of atan (error < 0.3°, far below a bin).
#[inline]
fn dir_bin(gx: f32, gy: f32) -> u8 {
    // fold into angle in [0, π): (gx, gy) and (−gx, −gy) are the same direction
    let (gx, gy) = if gy < 0.0 || (gy == 0.0 && gx < 0.0) {
        (-gx, -gy)
    } else {
        (gx, gy)
    };
    let ax = math::abs(gx);
    let ay = gy; // ≥ 0
                 // angle of (ax, ay) in [0, π/2]
    let a = if ax >= ay {
        fast_atan_unit(if ax > 0.0 { ay / ax } else { 0.0 })
    } else {
        core::f32::consts::FRAC_PI_2 - fast_atan_unit(ax / ay)
    };
    let ang = if gx < 0.0 {
        core::f32::consts::PI - a
    } else {
        a
    };
    let b = (ang * (DIR_BINS as f32 / core::f32::consts::PI) + 0.5) as usize;
    (b % DIR_BINS) as u8
}

/// atan(t) for t in [0, 1], max error about 0.0015 rad (0.09°).
#[inline]
fn fast_atan_unit(t: f32) -> f32 {
    // atan(t) ≈ π/4·t − t(t − 1)(0.2447 + 0.0663 t)
    core::f32::consts::FRAC_PI_4 * t - t * (t - 1.0) * (0.2447 + 0.0663 * t)
}

/// Step 5: keeps the WEAK/STRONG pixels of `edges` 8-connected to a STRONG one (as
/// [`EDGE`] | direction) and clears the rest; returns the number kept. `stack` must hold
/// one word per pixel of `edges`, and no candidate may lie on the frame's border.
fn hysteresis(edges: &mut [u8], w: usize, stack: &mut [u32]) -> u32 {
    let n = edges.len();
    let mut stack_len = 0usize;
    for i in 0..n {
        if edges.get(i).is_none_or(|&e| e & STATE_MASK != STRONG) {
            continue;
        }
        if let (Some(e), Some(s)) = (edges.get_mut(i), stack.get_mut(stack_len)) {
            *e |= EDGE;
            *s = i as u32;
            stack_len += 1;
        }
        while stack_len > 0 {
            stack_len -= 1;
            let p = stack.get(stack_len).copied().unwrap_or(0) as usize;
            for q in [
                p.wrapping_sub(w + 1),
                p.wrapping_sub(w),
                p.wrapping_sub(w - 1),
                p.wrapping_sub(1),
                p + 1,
                p + w - 1,
                p + w,
                p + w + 1,
            ] {
                let Some(e) = edges.get_mut(q) else { continue };
                let st = *e & STATE_MASK;
                if st == WEAK || st == STRONG {
                    *e |= EDGE;
                    // every pixel is pushed at most once, so stack_len < n ≤ stack.len()
                    if let Some(s) = stack.get_mut(stack_len) {
                        *s = q as u32;
                        stack_len += 1;
                    }
                }
            }
        }
    }
    let mut count = 0u32;
    for e in edges.iter_mut() {
        if *e & STATE_MASK == EDGE {
            count += 1;
        } else {
            *e = 0;
        }
    }
    count
}

/// Runs Canny on `img` (`w`×`h`, row-major u8) into `edges` (one byte per pixel, see the
/// module doc), using `words` as scratch (at least [`scratch_words`]).
///
/// ```
/// use snowline_core::canny::{canny, is_edge, scratch_words, CannyParams};
/// let (w, h) = (40, 30);
/// let img: Vec<u8> = (0..w * h).map(|i| if i % w >= 20 { 90 } else { 30 }).collect();
/// let mut words = vec![0u32; scratch_words(w, h)];
/// let mut edges = vec![0u8; w * h];
/// let p = CannyParams::absolute(2.0, 5.0, 20.0);
/// let s = canny(&img, w, h, &p, &mut words, &mut edges).unwrap();
/// // the edge column sits at the step (x = 19 or 20), on every inner row
/// assert!(s.edge_pixels >= 28);
/// assert!((1..h - 1).all(|y| is_edge(edges[y * w + 19]) || is_edge(edges[y * w + 20])));
/// ```
pub fn canny(
    img: &[u8],
    w: usize,
    h: usize,
    params: &CannyParams,
    words: &mut [u32],
    edges: &mut [u8],
) -> Result<CannyStats, CannyError> {
    let n = w * h;
    if img.len() < n {
        return Err(CannyError::ScratchTooSmall {
            needed: n,
            given: img.len(),
        });
    }
    if edges.len() < n {
        return Err(CannyError::ScratchTooSmall {
            needed: n,
            given: edges.len(),
        });
    }
    let need = scratch_words(w, h);
    if words.len() < need {
        return Err(CannyError::ScratchTooSmall {
            needed: need,
            given: words.len(),
        });
    }
    let sigma = params.sigma;
    if !(sigma > 0.0 && sigma <= SIGMA_MAX) {
        return Err(CannyError::BadSigma { sigma });
    }
    let edges = &mut edges[..n];
    edges.iter_mut().for_each(|e| *e = 0);
    if w < 3 || h < 3 {
        return Ok(CannyStats::default());
    }
    let (blur, rest) = words.split_at_mut(n);
    // 1. smooth
    smooth(img, w, h, sigma, blur, rest);
    // 2. gradient magnitude, packed u16, and its maximum
    let mags = &mut rest[..n.div_ceil(2)];
    let mut maxm = 0.0f32;
    for y in 0..h {
        for x in 0..w {
            let (gx, gy) = sobel(blur, w, h, x, y);
            let q = encode_mag(math::sqrt(gx * gx + gy * gy));
            maxm = maxm.max(decode_mag(q));
            let q = q as u32;
            let i = y * w + x;
            if let Some(word) = mags.get_mut(i / 2) {
                let sh = (i & 1) * 16;
                *word = (*word & !(0xFFFF << sh)) | (q << sh);
            }
        }
    }
    let max_magnitude = maxm;
    // 3. thresholds
    let (low, high) = match (params.auto, params.not_edges, params.ratio) {
        (false, _, _) => (params.low, params.high),
        (true, not_edges, ratio) => {
            if maxm <= 0.0 {
                (f32::INFINITY, f32::INFINITY)
            } else {
                let mut hist = [0u32; 64];
                for i in 0..n {
                    let q = mag_at(mags, i);
                    let b = (q * 63.0 / maxm + 0.5) as usize;
                    if let Some(c) = hist.get_mut(b.min(63)) {
                        *c += 1;
                    }
                }
                let target = not_edges * n as f32;
                let mut cum = 0u32;
                let mut bin = 63;
                for (b, &c) in hist.iter().enumerate() {
                    cum += c;
                    if cum as f32 > target {
                        bin = b;
                        break;
                    }
                }
                let high = (bin + 1) as f32 / 64.0 * max_magnitude;
                (ratio * high, high)
            }
        }
    };
    // 4. non-maximum suppression into the edge map (WEAK / STRONG | direction)
    let (lowq, highq) = (low, high);
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let i = y * w + x;
            let m = mag_at(mags, i);
            if m.is_nan() || m < lowq || m <= 0.0 {
                continue;
            }
            let (gx, gy) = sobel(blur, w, h, x, y);
            // skimage's names: isobel = along rows (y), jsobel = along columns (x)
            let (is, js) = (gy, gx);
            let (ai, aj) = (math::abs(is), math::abs(js));
            let same = (is >= 0.0 && js >= 0.0) || (is <= 0.0 && js <= 0.0);
            // (di, dj) offsets of the two neighbours on the + side; − side mirrored
            let (wgt, p1, p2) = if same {
                if ai >= aj {
                    (aj / ai, (1isize, 0isize), (1isize, 1isize))
                } else {
                    (ai / aj, (0, 1), (1, 1))
                }
            } else if ai >= aj {
                (aj / ai, (1, 0), (1, -1))
            } else {
                (ai / aj, (0, 1), (-1, 1))
            };
            let at = |d: (isize, isize)| {
                let yy = (y as isize + d.0) as usize;
                let xx = (x as isize + d.1) as usize;
                mag_at(mags, yy * w + xx)
            };
            let c_plus = at(p2) * wgt + at(p1) * (1.0 - wgt);
            if c_plus > m {
                continue;
            }
            let c_minus = at((-p2.0, -p2.1)) * wgt + at((-p1.0, -p1.1)) * (1.0 - wgt);
            if c_minus > m {
                continue;
            }
            let d = dir_bin(gx, gy);
            if let Some(e) = edges.get_mut(i) {
                *e = if m >= highq { STRONG | d } else { WEAK | d };
            }
        }
    }
    // 5. hysteresis: the stack reuses the smoothed image's words (no longer needed)
    let count = hysteresis(edges, w, blur);
    Ok(CannyStats {
        edge_pixels: count,
        low,
        high,
        max_magnitude,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 64;
    const H: usize = 48;

    fn run(img: &[u8], p: &CannyParams) -> ([u8; W * H], CannyStats) {
        let mut words = [0u32; scratch_words(W, H)];
        let mut edges = [0u8; W * H];
        let s = canny(img, W, H, p, &mut words, &mut edges).unwrap();
        (edges, s)
    }

    fn abs_p(low: f32, high: f32) -> CannyParams {
        CannyParams::absolute(2.0, low, high)
    }

    #[test]
    fn kernel_is_normalised_and_radius_follows_skimage() {
        let (k, r) = kernel(3.0);
        assert_eq!(r, 12);
        let s: f32 = k[0] + 2.0 * k[1..=r].iter().sum::<f32>();
        assert!(math::abs(s - 1.0) < 1e-6);
        assert_eq!(kernel(1.0).1, 4);
    }

    #[test]
    fn smoothing_keeps_a_flat_image_flat_up_to_the_border() {
        let img = [77u8; W * H];
        let mut words = [0u32; scratch_words(W, H)];
        let (a, b) = words.split_at_mut(W * H);
        smooth(&img, W, H, 3.0, a, b);
        for &v in a.iter() {
            assert!(math::abs(f32::from_bits(v) - 77.0) < 1e-3);
        }
    }

    #[test]
    fn smoothing_matches_naive_normalised_convolution() {
        let mut img = [0u8; W * H];
        let mut s = 7u32;
        for v in img.iter_mut() {
            s = s.wrapping_mul(1103515245).wrapping_add(12345);
            *v = (s >> 23) as u8;
        }
        let mut words = [0u32; scratch_words(W, H)];
        let (a, b) = words.split_at_mut(W * H);
        smooth(&img, W, H, 2.5, a, b);
        let (k, r) = kernel(2.5);
        let r = r as isize;
        for &(x, y) in &[
            (0usize, 0usize),
            (5, 7),
            (63, 47),
            (30, 0),
            (2, 40),
            (40, 20),
        ] {
            let (mut num, mut den) = (0.0f64, 0.0f64);
            for dy in -r..=r {
                for dx in -r..=r {
                    let (xx, yy) = (x as isize + dx, y as isize + dy);
                    if xx < 0 || yy < 0 || xx >= W as isize || yy >= H as isize {
                        continue;
                    }
                    let wgt = (k[dx.unsigned_abs()] * k[dy.unsigned_abs()]) as f64;
                    num += wgt * img[yy as usize * W + xx as usize] as f64;
                    den += wgt;
                }
            }
            let got = f32::from_bits(a[y * W + x]) as f64;
            assert!(
                (got - num / den).abs() < 1e-3,
                "({x},{y}) {got} vs {}",
                num / den
            );
        }
    }

    #[test]
    fn vertical_step_gives_one_thin_edge_column_with_horizontal_direction() {
        // the step is centred on column 30 (which holds the mid value), so the
        // magnitude has a single maximum per row there
        let mut img = [20u8; W * H];
        for y in 0..H {
            img[y * W + 30] = 40;
            for x in 31..W {
                img[y * W + x] = 60;
            }
        }
        let (e, s) = run(&img, &abs_p(2.0, 8.0));
        for y in 1..H - 1 {
            let cols: usize = (0..W).filter(|&x| is_edge(e[y * W + x])).count();
            assert_eq!(cols, 1, "row {y}");
            assert!(is_edge(e[y * W + 30]));
            let d = direction(e[y * W + 30]);
            assert!(d == 0 || d == 63, "direction bin {d}");
        }
        assert_eq!(s.edge_pixels as usize, H - 2);
        // the peak magnitude is 8c / (σ√(2π)) for a step of contrast c (≈ 0.5 px discretisation)
        let want = 8.0 * 40.0 / (2.0 * math::sqrt(core::f32::consts::TAU));
        assert!(
            math::abs(s.max_magnitude - want) < 0.1 * want,
            "{}",
            s.max_magnitude
        );
    }

    #[test]
    fn hysteresis_keeps_weak_edge_touching_strong() {
        // 8x6 map: a weak chain touching a strong pixel diagonally, and a weak chain alone
        const WW: usize = 8;
        let mut e = [0u8; WW * 6];
        e[WW + 1] = STRONG | 3;
        for (x, y) in [(2, 2), (3, 2), (4, 3), (5, 4)] {
            e[y * WW + x] = WEAK | 5;
        }
        for (x, y) in [(6, 1), (6, 2)] {
            e[y * WW + x] = WEAK;
        }
        let mut stack = [0u32; WW * 6];
        let n = hysteresis(&mut e, WW, &mut stack);
        assert_eq!(n, 5);
        assert_eq!(e[WW + 1], EDGE | 3);
        assert!([(2, 2), (3, 2), (4, 3), (5, 4)]
            .iter()
            .all(|&(x, y)| e[y * WW + x] == EDGE | 5));
        assert_eq!(e[WW + 6], 0, "a weak chain alone is dropped");
        assert_eq!(e[2 * WW + 6], 0);
    }

    #[test]
    fn hysteresis_follows_a_long_serpentine_without_overflow() {
        // every inner pixel a candidate, one strong seed: the stack must hold them all
        const WW: usize = 20;
        const HH: usize = 12;
        let mut e = [WEAK; WW * HH];
        for y in 0..HH {
            for x in 0..WW {
                if x == 0 || y == 0 || x == WW - 1 || y == HH - 1 {
                    e[y * WW + x] = 0;
                }
            }
        }
        e[5 * WW + 7] = STRONG;
        let mut stack = [0u32; WW * HH];
        assert_eq!(
            hysteresis(&mut e, WW, &mut stack) as usize,
            (WW - 2) * (HH - 2)
        );
    }

    #[test]
    fn auto_thresholds_follow_matlab_rule() {
        let mut img = [0u8; W * H];
        let mut s = 99u32;
        for v in img.iter_mut() {
            s = s.wrapping_mul(1664525).wrapping_add(1013904223);
            *v = 100 + (s >> 28) as u8;
        }
        let (_, st) = run(&img, &CannyParams::DEFAULT);
        assert!(st.high > 0.0 && st.high <= st.max_magnitude);
        assert!(math::abs(st.low - 0.4 * st.high) < 1e-4);
        // high sits on a 1/64 grid of the maximum
        let k = st.high / st.max_magnitude * 64.0;
        assert!(math::abs(k - math::round(k)) < 1e-3);
        // blank frame: no edges, no NaN
        let (e, st) = run(&[50u8; W * H], &CannyParams::DEFAULT);
        assert_eq!(st.edge_pixels, 0);
        assert!(e.iter().all(|&b| b == 0));
    }

    #[test]
    fn checkerboard_and_noise_finish_with_bounded_edges() {
        let mut img = [0u8; W * H];
        for y in 0..H {
            for x in 0..W {
                img[y * W + x] = if (x + y) % 2 == 0 { 255 } else { 0 };
            }
        }
        for sigma in [0.5f32, 1.0, 3.0] {
            let p = CannyParams {
                sigma,
                ..CannyParams::DEFAULT
            };
            let (_, st) = run(&img, &p);
            assert!(st.edge_pixels as usize <= (W - 2) * (H - 2));
        }
    }

    #[test]
    fn bad_sigma_and_short_scratch_are_errors() {
        let img = [0u8; W * H];
        let mut words = [0u32; 10];
        let mut edges = [0u8; W * H];
        assert!(matches!(
            canny(&img, W, H, &CannyParams::DEFAULT, &mut words, &mut edges),
            Err(CannyError::ScratchTooSmall { .. })
        ));
        let mut words = [0u32; scratch_words(W, H)];
        let p = CannyParams {
            sigma: 9.0,
            ..CannyParams::DEFAULT
        };
        assert!(matches!(
            canny(&img, W, H, &p, &mut words, &mut edges),
            Err(CannyError::BadSigma { .. })
        ));
    }

    #[test]
    fn magnitude_code_is_monotone_and_accurate() {
        let mut prev = 0u16;
        let mut m = MAG_MIN;
        while m < 60000.0 {
            let c = encode_mag(m);
            assert!(c >= prev);
            let d = decode_mag(c);
            assert!(d <= m && m - d <= m / 2048.0, "{m} -> {d}");
            prev = c;
            m *= 1.0007;
        }
        assert_eq!(encode_mag(0.0), 0);
        assert_eq!(encode_mag(f32::NAN), 0);
        assert_eq!(encode_mag(1e9), u16::MAX);
        assert_eq!(decode_mag(0), 0.0);
    }

    #[test]
    fn direction_bins_cover_half_circle() {
        assert_eq!(dir_bin(1.0, 0.0), 0);
        assert_eq!(dir_bin(-1.0, 0.0), 0);
        assert_eq!(dir_bin(0.0, 1.0), 32);
        assert_eq!(dir_bin(0.0, -1.0), 32);
        assert_eq!(dir_bin(1.0, 1.0), 16);
        assert_eq!(dir_bin(-1.0, 1.0), 48);
        assert_eq!(dir_bin(1.0, -1.0), 48);
        for k in 0..720 {
            let a = k as f32 * core::f32::consts::PI / 360.0;
            let (s, c) = math::sin_cos(a);
            let want = math::rem_euclid(math::round(a * 64.0 / core::f32::consts::PI), 64.0);
            let got = dir_bin(c, s) as f32;
            let diff = math::abs(got - want);
            assert!(
                diff < 0.5 || math::abs(diff - 64.0) < 0.5 || diff <= 1.0,
                "{a}: {got} {want}"
            );
        }
        // fast atan error bound
        for k in 0..=1000 {
            let t = k as f32 / 1000.0;
            assert!(math::abs(fast_atan_unit(t) - math::atan2(t, 1.0)) < 0.0016);
        }
    }
}
