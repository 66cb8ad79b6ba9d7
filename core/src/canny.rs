//! Canny edge detection (SPEC §3.5, thesis §3.2.3): Gaussian smoothing, Sobel gradient,
//! non-maximum suppression with interpolation, and exact hysteresis with an explicit,
//! bounded stack.
//!
//! Steps (each a fixed number of passes over the frame):
//!
//! 1. **Smooth** with a Gaussian of standard deviation σ (thesis: 3), truncated at
//!    r = ⌊4σ + ½⌋ pixels, separable: the vertical pass from the u8 frame in integers
//!    (taps of 15–17 fraction bits, symmetric pairs folded, i16 × i16 products summed
//!    exactly in i32, one conversion to f32), then the horizontal pass in f32 (see
//!    [`smooth`]). Outside the frame the image counts as missing: the kernel is
//!    renormalised over the pixels inside (scikit-image's `mode='constant'` with its
//!    bleed-over correction), so borders are neither darkened nor mirrored; the
//!    vertical taps inside sum to exactly 2ˢ, so a flat frame stays flat. Integer sums
//!    are exact in any order, so the host's SSE2 path (two taps per `pmaddwd`) and
//!    the Cortex-M7's portable one give the same bits.
//! 2. **Gradient** by the 3x3 Sobel operator on the smoothed image (border pixels
//!    replicate their neighbour, as `scipy.ndimage.sobel`'s `reflect` mode does one pixel
//!    out). Magnitudes are in Sobel units of the 0..255 image (an ideal step of
//!    contrast c smoothed by σ peaks at 8c / (σ√(2π))) and are stored as f32 whose low
//!    12 mantissa bits are replaced by the interpolation weight of step 4 (relative
//!    error < 0.05%, order-preserving). A fixed-point u16 was tried first: its rounding
//!    made ties in the suppression step and cost 2–5% agreement with skimage on dim
//!    frames.
//! 3. **Thresholds.** Absolute (`low`, `high`, in those units, as skimage takes them for
//!    a u8 image), or automatic as MATLAB's `edge(I, 'canny')` chooses them, which is
//!    what the thesis ran: normalise the magnitude by its maximum, take a 64-bin
//!    histogram (bin = round(63·m/max)), high = (first bin whose cumulative count exceeds
//!    70% of the pixels + 1) / 64 · max, low = 0.4 · high.
//! 4. **Non-maximum suppression** (skimage's bilinear rule): a pixel inside the 1-pixel
//!    border with m ≥ low is kept when m is at least the magnitude interpolated between
//!    the two pixels the gradient points to, on both sides. The interpolation test does
//!    not depend on the thresholds, so it runs inside the gradient pass, one row behind
//!    it (branch-free, the neighbours chosen by masks, so it vectorises); the
//!    thresholds then only sort the local maxima into weak and strong.
//! 5. **Hysteresis**: kept pixels with m ≥ high seed an explicit stack; every kept pixel
//!    8-connected to a seed becomes an edge. Each pixel is pushed at most once, so the
//!    stack (in the word scratch, capacity w·h) can never overflow: exact, no recursion,
//!    no truncation.
//!
//! **Half-resolution grid** (`decimate` = 2, not the default). A σ = 3 Gaussian passes
//! about 10⁻⁵ at 0.25 cycles/px, so the smoothed image is sampled at every second pixel
//! with nothing lost: the horizontal pass computes only the even columns, the vertical
//! pass only the even rows (in f32: the values of the float full pass the integer one
//! replaced, one sample past an even-sized frame), 3/8 of the multiply-adds. The gradient (a 7-tap derivative from
//! quintic interpolation, in the Sobel's units: see [`gradient_half`]), the suppression,
//! the thresholds and the hysteresis then run on a quarter of the pixels; the
//! suppression also fits a parabola across each maximum and rounds its vertex to a
//! full-resolution pixel, and the hysteresis follows only steps along both pixels' edges
//! (two half-grid samples are 2 px apart). [`upsample`] writes the full-resolution map
//! with the pixels between chain neighbours filled, so the Hough stage sees chains as
//! dense as before. Frames smaller than [`HALF_MIN_SIDE`] run at full resolution.
//! Agreement with scikit-image and the detector's quality on clips are lower than at
//! full resolution (`docs/detector.md`, "Speed"), which is why it is an option.
//!
//! **Output.** One byte per pixel: 0, or [`EDGE`] | d where d (6 bits) is the gradient
//! direction modulo 180° in 64 bins of 2.8125° (bin 0 = gradient along ±x, bin 32 =
//! along ±y). The Hough stage votes only near that direction. At full resolution a
//! pixel that passed the suppression and the low threshold but that no chain from a
//! strong pixel reached keeps the state [`WEAK_REFUSED`] | d: not an edge
//! ([`is_edge`] is false), but the Hough stage's line hysteresis may still use it
//! (`hough`, step 5). The half grid reports edges only.
//!
//! **Memory.** `words` holds the smoothed image (w·h f32), replaced row by row by the
//! magnitudes (f32 with the weight bits), then reused by the stack; row buffers and two
//! small histograms follow. See [`scratch_words`].
//!
//! **Cost.** For σ = 3 at 340x185 (x86-64, SSE2, `valgrind --tool=callgrind`, see
//! `docs/detector.md`): smoothing 46 instructions per pixel (was 71 with both passes in
//! f32): the integer vertical pass 17 (13 tap pairs, two per `pmaddwd` on 8 columns),
//! the f32 horizontal pass 29 (four taps per pass over a 64-column chunk); the
//! gradient with the suppression and the threshold histogram 78, the threshold select
//! 8, the hysteresis 17. On the half grid the whole Canny costs about half as many
//! instructions (`docs/detector.md`). Work is bounded by the frame size whatever it
//! holds.
//!
//! **Accuracy.** Agrees with `skimage.feature.canny(sigma=3, low, high)` on real frames
//! (fixtures in `fixtures/canny/`, checked by `tests/tests/canny_fixture.rs`): ≥ 97% of
//! each map's edge pixels have one of the other's within 1 px (100% both ways on all
//! four fixtures, with the integer vertical pass as with the float one). The smoothed
//! image is within [`smooth_error_bound`] of the exact float smoothing (0.0094 gray
//! levels for σ = 3 at 185 rows: the 17-bit taps' rounding; the unit test sees 0.003).
//! Both passes in integers (the vertical sums rounded to 6 fraction bits for the i16
//! horizontal pass, 2.7 M instructions instead of 2.9 M) was tried: its rounding
//! noise flipped weak chains on the dim fixture (ours covered 94.0%, bar 97%).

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
/// State bits of a weak pixel Canny's hysteresis refused (see the module doc).
pub const WEAK_REFUSED: u8 = WEAK;
const STRONG: u8 = 0x80;

/// Bit 7 of each byte of `bits` (eight edge-map bytes, little-endian) whose state bits
/// (`b & 0xC0`) are `state` (0, [`WEAK_REFUSED`], `0x80` or [`EDGE`]), 0 elsewhere: the
/// word test by which the hysteresis and the Hough passes skip eight pixels at a time
/// and visit only the bytes in that state. Bit 6 of a byte, shifted up by one, lands on
/// its own bit 7. Always inlined: with `state` a constant it is two or three word
/// operations.
#[inline(always)]
pub fn state_bytes(bits: u64, state: u8) -> u64 {
    let hi = if state & 0x80 != 0 { bits } else { !bits };
    let lo = if state & 0x40 != 0 {
        bits << 1
    } else {
        !(bits << 1)
    };
    hi & lo & 0x8080_8080_8080_8080
}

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
    /// 1: every step at full resolution; 2: the smoothed image is sampled at every
    /// second pixel and the gradient, suppression, thresholds and hysteresis run on that
    /// half-resolution grid (see the module doc).
    pub decimate: u8,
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
        decimate: 1,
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
            decimate: Self::DEFAULT.decimate,
        }
    }

    /// The same settings at decimation `d` (1 or 2).
    pub const fn with_decimate(self, d: u8) -> Self {
        Self {
            decimate: d,
            ..self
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

/// `u32` scratch words [`canny`] needs for a `w`×`h` frame: w·h for the smoothed image
/// (later the magnitudes, then the hysteresis stack) plus room for the row buffers and
/// two small histograms, at least half a frame: exactly 1.5·w·h for every preset. The
/// half-resolution grid needs about w·h (four quarter frames and rows), less than that
/// for the three presets, so their scratch is unchanged.
pub const fn scratch_words(w: usize, h: usize) -> usize {
    let n = w * h;
    let half = n.div_ceil(2);
    let ring = (R_MAX + 1) * w;
    let row = w + 2 * R_MAX;
    // the gradient's rows, then its HIST_COPIES exponent histograms (later the
    // threshold's two, which fit in them)
    let grad = 5 * w + HIST_COPIES * 256;
    let b = if ring > row { ring } else { row };
    let b = if grad > b { grad } else { b };
    let sm = smooth_words(w, h);
    let b = if sm > b { sm } else { b };
    let full = n + if b > half { b } else { half };
    let dec = half_scratch_words(w, h);
    if dec > full {
        dec
    } else {
        full
    }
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

/// Chunk of a row processed with its accumulator on the stack (vectorisable loops).
const CH: usize = 64;

#[inline]
fn f(v: u32) -> f32 {
    f32::from_bits(v)
}

/// The float smoothing the integer [`smooth`] replaced (the reference of its tests, and
/// what [`smooth_half`] equals at its samples): the smoothed image as f32 bits in
/// `a[..w*h]`; `b` holds the padded row, then the ring of the last r + 1 rows of the
/// in-place vertical pass.
#[cfg(test)]
fn smooth_f32(img: &[u8], w: usize, h: usize, sigma: f32, a: &mut [u32], b: &mut [u32]) {
    let (k, r) = kernel(sigma);
    let n = w * h;
    let (Some(a), Some(img)) = (a.get_mut(..n), img.get(..n)) else {
        return;
    };
    // horizontal pass, u8 → f32 (the values as f32 bits, then the f32 pass in place)
    for (o, &v) in a.iter_mut().zip(img) {
        *o = (v as f32).to_bits();
    }
    horizontal_f32(a, w, &k, r, b);
    // vertical pass in place; the ring keeps the original rows y − r ..= y
    let mut acc = [0.0f32; CH];
    let slots = r + 1;
    let Some(ring) = b.get_mut(..slots * w) else {
        return;
    };
    for y in 0..h {
        let (done, rest) = a.split_at_mut(y * w);
        let _ = done;
        let (row, below) = rest.split_at_mut(w.min(rest.len()));
        if let Some(slot) = ring.get_mut((y % slots) * w..(y % slots) * w + w) {
            slot.copy_from_slice(row);
        }
        let scale = 1.0 / weight_inside(&k, r, y, h);
        let ring: &[u32] = ring;
        // ring offset of original row y − d, for d = 0..=r
        let mut up_at = [usize::MAX; R_MAX + 1];
        for (d, u) in up_at.iter_mut().enumerate().take(r + 1) {
            if y >= d {
                *u = ((y - d) % slots) * w;
            }
        }
        for (ci, out) in row.chunks_mut(CH).enumerate() {
            let x0 = ci * CH;
            let m = out.len();
            let acc = &mut acc[..m];
            let centre = ring.get(up_at[0] + x0..up_at[0] + x0 + m).unwrap_or(&[]);
            for (a, &c) in acc.iter_mut().zip(centre) {
                *a = k[0] * f(c);
            }
            // rows with every tap inside the frame: taps 4 at a time
            let mut d0 = 1;
            if y >= r && y + r < h {
                while d0 + 3 <= r {
                    let up = |j: usize| {
                        let u = up_at.get(d0 + j).copied().unwrap_or(usize::MAX);
                        win(ring, u.wrapping_add(x0), m)
                    };
                    let dn = |j: usize| win(below, (d0 + j - 1) * w + x0, m);
                    let kd = k.get(d0..d0 + 4).unwrap_or(&[0.0; 4]);
                    taps4(
                        acc,
                        kd,
                        [up(0), up(1), up(2), up(3)],
                        [dn(0), dn(1), dn(2), dn(3)],
                    );
                    d0 += 4;
                }
            }
            for (d, &kd) in k.iter().enumerate().take(r + 1).skip(d0) {
                let up = up_at
                    .get(d)
                    .filter(|&&u| u != usize::MAX)
                    .and_then(|&u| ring.get(u + x0..u + x0 + m));
                let dn = if y + d < h {
                    let s = (d - 1) * w + x0;
                    below.get(s..s + m)
                } else {
                    None
                };
                tap1(acc, kd, up, dn);
            }
            for (o, &v) in out.iter_mut().zip(acc.iter()) {
                *o = (v * scale).to_bits();
            }
        }
    }
}

/// Most fraction bits of the integer taps (at the border rows the i16 taps allow no
/// more for any σ ≤ 4.9); sums of 255·2¹⁷ fit an i32 many times over.
const QBITS_MAX: u32 = 17;
/// Fewest fraction bits of the integer taps.
const QBITS_MIN: u32 = 8;

/// The integer taps of the vertical pass at row x of n, with s fraction bits:
/// q[d] = round(k[d]·2ˢ / inside) for d = 1..=r, where inside is the weight of k's taps
/// that land in [0, n) (see [`weight_inside`]), and the centre q[0] = 2ˢ minus the other
/// taps inside, so the taps inside sum to 2ˢ exactly (a flat image stays flat).
fn qtaps(k: &[f32; R_MAX + 1], r: usize, s: u32, x: usize, n: usize) -> [i32; R_MAX + 1] {
    let scale = (1u32 << s) as f32 / weight_inside(k, r, x, n);
    let mut q = [0i32; R_MAX + 1];
    let mut side = 0i32;
    for (d, (v, &kd)) in q.iter_mut().zip(k.iter()).enumerate().take(r + 1).skip(1) {
        // kd·scale ≤ 2ˢ, so the cast cannot saturate
        *v = (kd * scale + 0.5) as i32;
        side += *v * ((x >= d) as i32 + (x + d < n) as i32);
    }
    q[0] = (1i32 << s) - side;
    q
}

/// `q` as i16 (every tap must fit, see [`qbits`]).
fn q16(q: &[i32; R_MAX + 1]) -> [i16; R_MAX + 1] {
    let mut o = [0i16; R_MAX + 1];
    for (o, &v) in o.iter_mut().zip(q.iter()) {
        *o = v.clamp(0, i16::MAX as i32) as i16;
    }
    o
}

/// The most fraction bits (at most [`QBITS_MAX`], at least [`QBITS_MIN`]) for which
/// every tap of [`qtaps`] fits an i16 at every sample of an n-sample pass: the
/// renormalised taps are largest where the least weight is inside, within r of the
/// ends (the others equal the taps at x = r of a 2r + 1 pass, also checked).
fn qbits(k: &[f32; R_MAX + 1], r: usize, n: usize) -> u32 {
    let fits = |q: [i32; R_MAX + 1]| q.iter().all(|&v| (0..=i16::MAX as i32).contains(&v));
    let mut s = QBITS_MAX;
    while s > QBITS_MIN
        && !((0..(r + 1).min(n)).all(|x| fits(qtaps(k, r, s, x, n)))
            && fits(qtaps(k, r, s, r, 2 * r + 1)))
    {
        s -= 1;
    }
    s
}

/// The words `v` as twice as many i16 (native byte order).
#[allow(unsafe_code)]
fn as_i16(v: &mut [u32]) -> &mut [i16] {
    let n = v.len() * 2;
    // SAFETY: the pointer comes from a live `&mut [u32]`, so it is non-null and aligned
    // to 4, a multiple of i16's alignment 2; the n = 2·len i16 cover exactly the
    // len·4 bytes of that slice, inside one allocation (and at most isize::MAX bytes,
    // as the slice is); every u32 is initialised and every bit pattern is a valid i16,
    // so all n elements are initialised, valid values; the result borrows `v`
    // mutably for its whole lifetime (the signature ties them), so nothing else can
    // read or write those bytes meanwhile.
    unsafe { core::slice::from_raw_parts_mut(v.as_mut_ptr().cast::<i16>(), n) }
}

/// Lanes of the integer vertical pass's blocks: one register of i16, SSE2's 8 or, on
/// an AVX2 build (the x86-64-v3 host build, .cargo/config.toml), AVX2's 16; the
/// accumulators stay in registers through all the taps. Integer sums: the same values
/// for every lane count.
const LANES: usize = if cfg!(all(target_arch = "x86_64", target_feature = "avx2")) {
    16
} else {
    8
};
/// The vertical pass's block of [`LANES`] columns for this build.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
use block_avx2 as block;
#[cfg(all(target_arch = "x86_64", not(target_feature = "avx2")))]
use block_sse2 as block;
/// i16 of a vertical block's window: 2·[`R_MAX`] + 1 rows of [`LANES`] columns.
#[cfg(target_arch = "x86_64")]
const VWIN: usize = (2 * R_MAX + 1) * LANES;

/// The start of each block of [`LANES`] samples covering 0..n (n ≥ LANES): the last
/// block overlaps the one before rather than running short (its samples get the same
/// values twice).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn blocks(n: usize) -> impl Iterator<Item = usize> {
    let last = n.saturating_sub(LANES);
    (0..n.div_ceil(LANES)).map(move |b| (b * LANES).min(last))
}

/// One block of the vertical pass with SSE2 (part of every x86-64 target):
/// Σ_d q[d]·(lo_d[i] + hi_d[i]) + q[0]·c[i] for the [`LANES`] columns, two taps per
/// `pmaddwd` (the folded rows of taps d and d + 1 interleaved against the pair
/// (q[d], q[d + 1])), summed in i32: exact (sums ≤ 255·2ˢ), so the same integers as
/// [`vertical_rows`]. `win[c0 ± d·st ..][..LANES]` are tap d's samples; R (a
/// compile-time radius ≥ r, the taps beyond r being 0) fixes every offset.
#[cfg(all(target_arch = "x86_64", not(target_feature = "avx2")))]
#[allow(unsafe_code)]
#[inline(always)]
fn block_sse2<const R: usize, const N: usize>(
    q: &[i16; R_MAX + 1],
    win: &[i16; N],
    c0: usize,
    st: usize,
) -> [i32; LANES] {
    use core::arch::x86_64::{
        __m128i, _mm_add_epi16, _mm_add_epi32, _mm_loadu_si128, _mm_madd_epi16, _mm_set1_epi32,
        _mm_setzero_si128, _mm_storeu_si128, _mm_unpackhi_epi16, _mm_unpacklo_epi16,
    };
    // SAFETY (every block below): the SSE2 intrinsics' one precondition is a CPU with
    // SSE2, which every x86-64 target has (it is in the x86-64 baseline, and this
    // function only exists for x86-64); the loads and stores are unaligned ones on
    // slices of exactly their 16 bytes, as each says.
    let ld = |o: usize| -> __m128i {
        match win.get(o..o + LANES) {
            // `s` holds LANES = 8 i16, the 16 bytes `_mm_loadu_si128` reads
            Some(s) => unsafe { _mm_loadu_si128(s.as_ptr().cast()) },
            None => unsafe { _mm_setzero_si128() },
        }
    };
    // tap d's samples, folded (d ≤ R ≤ R_MAX and c0 = R_MAX·st, so c0 − d·st ≥ 0)
    let fold = |d: usize| -> __m128i {
        if d == 0 {
            ld(c0)
        } else if d <= R {
            unsafe { _mm_add_epi16(ld(c0 - d * st), ld(c0 + d * st)) }
        } else {
            unsafe { _mm_setzero_si128() }
        }
    };
    let tap = |d: usize| q.get(d).copied().unwrap_or(0) as u16 as u32;
    let (mut lo, mut hi) = unsafe { (_mm_setzero_si128(), _mm_setzero_si128()) };
    let mut d = 0;
    while d <= R {
        let (a, b) = (fold(d), fold(d + 1));
        let qp = (tap(d) | (tap(d + 1) << 16)) as i32;
        unsafe {
            let qp = _mm_set1_epi32(qp);
            lo = _mm_add_epi32(lo, _mm_madd_epi16(_mm_unpacklo_epi16(a, b), qp));
            hi = _mm_add_epi32(hi, _mm_madd_epi16(_mm_unpackhi_epi16(a, b), qp));
        }
        d += 2;
    }
    let mut out = [0i32; LANES];
    let (o0, o1) = out.split_at_mut(LANES / 2);
    // `o0` and `o1` hold 4 i32 each, the 16 bytes each store writes
    unsafe {
        _mm_storeu_si128(o0.as_mut_ptr().cast(), lo);
        _mm_storeu_si128(o1.as_mut_ptr().cast(), hi);
    }
    out
}

/// [`block_sse2`] on AVX2: sixteen columns per `vpmaddwd`, the same exact i32 sums
/// and the same steps, intrinsic for intrinsic, but for the last: AVX2's unpacks
/// interleave within each 128-bit half, so the products come out as columns 0–3 and
/// 8–11 (`lo`) and 4–7 and 12–15 (`hi`), and two cross-half permutes put them back in
/// column order.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
#[allow(unsafe_code)]
#[inline(always)]
fn block_avx2<const R: usize, const N: usize>(
    q: &[i16; R_MAX + 1],
    win: &[i16; N],
    c0: usize,
    st: usize,
) -> [i32; LANES] {
    use core::arch::x86_64::{
        __m256i, _mm256_add_epi16, _mm256_add_epi32, _mm256_loadu_si256, _mm256_madd_epi16,
        _mm256_permute2x128_si256, _mm256_set1_epi32, _mm256_setzero_si256, _mm256_storeu_si256,
        _mm256_unpackhi_epi16, _mm256_unpacklo_epi16,
    };
    // SAFETY (every block below): this function is compiled only when the build
    // enables AVX2 (`target_feature = "avx2"`, which `snowline` checks at start-up
    // with `is_x86_feature_detected!`), the AVX2 intrinsics' one precondition; the
    // loads and stores are unaligned ones on slices of exactly their 32 bytes, as
    // each says.
    let ld = |o: usize| -> __m256i {
        match win.get(o..o + LANES) {
            // `s` holds LANES = 16 i16, the 32 bytes `_mm256_loadu_si256` reads
            Some(s) => unsafe { _mm256_loadu_si256(s.as_ptr().cast()) },
            None => unsafe { _mm256_setzero_si256() },
        }
    };
    // tap d's samples, folded (d ≤ R ≤ R_MAX and c0 = R_MAX·st, so c0 − d·st ≥ 0)
    let fold = |d: usize| -> __m256i {
        if d == 0 {
            ld(c0)
        } else if d <= R {
            unsafe { _mm256_add_epi16(ld(c0 - d * st), ld(c0 + d * st)) }
        } else {
            unsafe { _mm256_setzero_si256() }
        }
    };
    let tap = |d: usize| q.get(d).copied().unwrap_or(0) as u16 as u32;
    let (mut lo, mut hi) = unsafe { (_mm256_setzero_si256(), _mm256_setzero_si256()) };
    let mut d = 0;
    while d <= R {
        let (a, b) = (fold(d), fold(d + 1));
        let qp = (tap(d) | (tap(d + 1) << 16)) as i32;
        unsafe {
            let qp = _mm256_set1_epi32(qp);
            lo = _mm256_add_epi32(lo, _mm256_madd_epi16(_mm256_unpacklo_epi16(a, b), qp));
            hi = _mm256_add_epi32(hi, _mm256_madd_epi16(_mm256_unpackhi_epi16(a, b), qp));
        }
        d += 2;
    }
    let mut out = [0i32; LANES];
    let (o0, o1) = out.split_at_mut(LANES / 2);
    // `o0` and `o1` hold 8 i32 each, the 32 bytes each store writes: columns 0–7
    // (the low halves of `lo` and `hi`) and 8–15 (their high halves)
    unsafe {
        _mm256_storeu_si256(
            o0.as_mut_ptr().cast(),
            _mm256_permute2x128_si256(lo, hi, 0x20),
        );
        _mm256_storeu_si256(
            o1.as_mut_ptr().cast(),
            _mm256_permute2x128_si256(lo, hi, 0x31),
        );
    }
    out
}

/// Step 1: the smoothed image as f32 bits in `a[..w*h]`; `b` holds a padded f32 row,
/// the vertical pass's column strip and the border rows' taps ([`smooth_words`]).
///
/// The vertical pass is in integers: taps of s_v fraction bits (15–17 for σ ≤ 4.9; the
/// border rows' taps renormalised, [`qtaps`]) on the u8 rows, symmetric pairs folded,
/// i16 × i16 products summed exactly in i32 (on x86-64 two taps per `pmaddwd` over
/// strips of [`LANES`] columns, [`block_sse2`] or on AVX2 `block_avx2`; elsewhere
/// [`vertical_rows`], the same
/// sums), each sum times 2^−s_v into f32. The horizontal pass is the f32 one of
/// before ([`horizontal_f32`]). Against the exact smoothing with the float kernel the
/// error is at most [`smooth_error_bound`].
#[inline(never)]
fn smooth(img: &[u8], w: usize, h: usize, sigma: f32, a: &mut [u32], b: &mut [u32]) {
    let (k, r) = kernel(sigma);
    let n = w * h;
    let (Some(a), Some(img)) = (a.get_mut(..n), img.get(..n)) else {
        return;
    };
    let Some(b) = b.get_mut(..smooth_words(w, h)) else {
        return;
    };
    let (pad, b) = b.split_at_mut(w + 2 * R_MAX);
    let b = as_i16(b);
    let (ktab, strip) = b.split_at_mut((R_MAX + 1) * (R_MAX + 1));
    let sv = qbits(&k, r, h);
    // taps of rows e < r from either end (row h − 1 − e has row e's), then the interior
    for (e, t) in ktab.chunks_exact_mut(R_MAX + 1).enumerate().take(r + 1) {
        let q = if e < r {
            qtaps(&k, r, sv, e, h)
        } else {
            qtaps(&k, r, sv, r, 2 * r + 1)
        };
        t.copy_from_slice(&q16(&q));
    }
    let ktab: &[i16] = ktab;
    let vscale = 1.0 / (1u32 << sv) as f32;
    #[cfg(target_arch = "x86_64")]
    if w >= LANES {
        // the radius rounded up to a multiple of 4 (σ = 3: r = 12 exactly)
        match r.div_ceil(4) {
            0 | 1 => vertical_sse2::<4>(img, w, h, r, ktab, vscale, a, strip),
            2 => vertical_sse2::<8>(img, w, h, r, ktab, vscale, a, strip),
            3 => vertical_sse2::<12>(img, w, h, r, ktab, vscale, a, strip),
            4 => vertical_sse2::<16>(img, w, h, r, ktab, vscale, a, strip),
            _ => vertical_sse2::<20>(img, w, h, r, ktab, vscale, a, strip),
        }
        horizontal_f32(a, w, &k, r, pad);
        return;
    }
    let _ = strip;
    vertical_rows(img, w, h, r, ktab, vscale, a);
    horizontal_f32(a, w, &k, r, pad);
}

/// u32 words of [`smooth`]'s scratch: a padded f32 row, then as i16 the border rows'
/// taps and the column strip of [`vertical_sse2`].
const fn smooth_words(w: usize, h: usize) -> usize {
    w + 2 * R_MAX + ((R_MAX + 1) * (R_MAX + 1) + (h + 2 * R_MAX) * LANES).div_ceil(2)
}

/// The taps of row y of h: `ktab`'s row min(y, h − 1 − y, r).
#[inline(always)]
fn row_taps(ktab: &[i16], y: usize, h: usize, r: usize) -> Option<&[i16; R_MAX + 1]> {
    let e = y.min(h - 1 - y).min(r);
    ktab.get(e * (R_MAX + 1)..(e + 1) * (R_MAX + 1))
        .and_then(|t| <&[i16; R_MAX + 1]>::try_from(t).ok())
}

/// The integer vertical pass with SSE2 (w ≥ [`LANES`]): each strip of [`LANES`] columns
/// is copied as i16 with [`R_MAX`] zero rows above and below (rows outside the frame
/// add nothing; their weight is in the border rows' taps), and every output row's
/// block is a fixed window of it.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn vertical_sse2<const R: usize>(
    img: &[u8],
    w: usize,
    h: usize,
    r: usize,
    ktab: &[i16],
    vscale: f32,
    a: &mut [u32],
    strip: &mut [i16],
) {
    let Some(strip) = strip.get_mut(..(h + 2 * R_MAX) * LANES) else {
        return;
    };
    strip.iter_mut().for_each(|p| *p = 0);
    for x0 in blocks(w) {
        for (dst, src) in strip
            .chunks_exact_mut(LANES)
            .skip(R_MAX)
            .zip(img.chunks_exact(w))
        {
            if let Some(s) = src.get(x0..x0 + LANES) {
                for (d, &s) in dst.iter_mut().zip(s) {
                    *d = s as i16;
                }
            }
        }
        let strip: &[i16] = strip;
        for (y, row) in a.chunks_exact_mut(w).enumerate() {
            let (Some(q), Some(win)) = (
                row_taps(ktab, y, h, r),
                strip
                    .get(y * LANES..y * LANES + VWIN)
                    .and_then(|s| <&[i16; VWIN]>::try_from(s).ok()),
            ) else {
                return;
            };
            let acc = block::<R, VWIN>(q, win, R_MAX * LANES, LANES);
            if let Some(o) = row.get_mut(x0..x0 + LANES) {
                for (o, &v) in o.iter_mut().zip(acc.iter()) {
                    *o = (v as f32 * vscale).to_bits();
                }
            }
        }
    }
}

/// The integer vertical pass row by row, four taps per pass over a chunk of [`CH`]
/// columns, four columns per step: a little-endian word of each row holds four
/// pixels, whose even and odd bytes are folded as two 16-bit halves (at most 510 each),
/// and each half times the tap goes to its column's i32 sum (16 × 16-bit products:
/// `smlabb`/`smlatb` on the Cortex-M7). The same sums as [`vertical_sse2`] (integer
/// sums are exact in any order).
#[cfg_attr(target_arch = "x86_64", allow(dead_code))]
#[inline(never)]
fn vertical_rows(
    img: &[u8],
    w: usize,
    h: usize,
    r: usize,
    ktab: &[i16],
    vscale: f32,
    a: &mut [u32],
) {
    let mut acc = [0i32; CH];
    let row = |yy: usize, x0: usize, m: usize| img.get(yy * w + x0..yy * w + x0 + m);
    for (y, dst) in a.chunks_exact_mut(w).enumerate() {
        let Some(q) = row_taps(ktab, y, h, r) else {
            return;
        };
        for (ci, out) in dst.chunks_mut(CH).enumerate() {
            let x0 = ci * CH;
            let m = out.len();
            let acc = &mut acc[..m];
            for (a, &c) in acc.iter_mut().zip(row(y, x0, m).unwrap_or(&[])) {
                *a = q[0] as i32 * c as i32;
            }
            let mut d = 1;
            if y >= r && y + r < h {
                while d + 3 <= r {
                    let up = |j: usize| row(y - d - j, x0, m).unwrap_or(&[]);
                    let dn = |j: usize| row(y + d + j, x0, m).unwrap_or(&[]);
                    let qd = |j: usize| q.get(d + j).copied().unwrap_or(0);
                    taps4_words(
                        acc,
                        [qd(0), qd(1), qd(2), qd(3)],
                        [up(0), up(1), up(2), up(3)],
                        [dn(0), dn(1), dn(2), dn(3)],
                    );
                    d += 4;
                }
            }
            for (d, &qd) in q.iter().enumerate().take(r + 1).skip(d) {
                let qd = qd as i32;
                let up = if y >= d { row(y - d, x0, m) } else { None };
                let dn = if y + d < h { row(y + d, x0, m) } else { None };
                match (up, dn) {
                    (Some(u), Some(v)) => {
                        for ((a, &p), &s) in acc.iter_mut().zip(u).zip(v) {
                            *a += qd * (p as i32 + s as i32);
                        }
                    }
                    (Some(u), None) | (None, Some(u)) => {
                        for (a, &p) in acc.iter_mut().zip(u) {
                            *a += qd * p as i32;
                        }
                    }
                    (None, None) => {}
                }
            }
            for (o, &v) in out.iter_mut().zip(acc.iter()) {
                *o = (v as f32 * vscale).to_bits();
            }
        }
    }
}

/// Four taps of [`vertical_rows`]: `acc[i] += Σ_j q[j]·(up[j][i] + dn[j][i])`, four
/// columns per word (see there), the last `acc.len() % 4` one at a time. All rows must
/// hold `acc.len()` pixels (a shorter one leaves `acc` unchanged).
#[cfg_attr(target_arch = "x86_64", allow(dead_code))]
#[inline(always)]
fn taps4_words(acc: &mut [i32], q: [i16; 4], up: [&[u8]; 4], dn: [&[u8]; 4]) {
    let m = acc.len();
    if !up.iter().chain(dn.iter()).all(|s| s.len() >= m) {
        return;
    }
    const EVEN: u32 = 0x00FF_00FF;
    let word = |s: &[u8]| match <[u8; 4]>::try_from(s) {
        Ok(b) => u32::from_le_bytes(b),
        Err(_) => 0,
    };
    // the folded pixels of one tap: columns 0 and 2 (e), 1 and 3 (o), one per half
    let fold = |u: u32, v: u32| {
        (
            (u & EVEN) + (v & EVEN),
            ((u >> 8) & EVEN) + ((v >> 8) & EVEN),
        )
    };
    // a 16-bit half (< 2¹⁵) times a tap: the signed 16 × 16 forms
    let lo = |e: u32, q: i16| (e as i16) as i32 * q as i32;
    let hi = |e: u32, q: i16| ((e >> 16) as i16) as i32 * q as i32;
    let [u0, u1, u2, u3] = up;
    let [d0, d1, d2, d3] = dn;
    fn c(s: &[u8], n: usize) -> core::slice::ChunksExact<'_, u8> {
        s.get(..n).unwrap_or(&[]).chunks_exact(4)
    }
    let n4 = m - m % 4;
    let rows = c(u0, n4).zip(c(d0, n4)).zip(c(u1, n4).zip(c(d1, n4)));
    let rows = rows.zip(c(u2, n4).zip(c(d2, n4)).zip(c(u3, n4).zip(c(d3, n4))));
    let mut accs = acc.chunks_exact_mut(4);
    for (a, (((a0, b0), (a1, b1)), ((a2, b2), (a3, b3)))) in (&mut accs).zip(rows) {
        let (e0, o0) = fold(word(a0), word(b0));
        let (e1, o1) = fold(word(a1), word(b1));
        let (e2, o2) = fold(word(a2), word(b2));
        let (e3, o3) = fold(word(a3), word(b3));
        let [q0, q1, q2, q3] = q;
        if let [s0, s1, s2, s3] = a {
            *s0 += lo(e0, q0) + lo(e1, q1) + lo(e2, q2) + lo(e3, q3);
            *s1 += lo(o0, q0) + lo(o1, q1) + lo(o2, q2) + lo(o3, q3);
            *s2 += hi(e0, q0) + hi(e1, q1) + hi(e2, q2) + hi(e3, q3);
            *s3 += hi(o0, q0) + hi(o1, q1) + hi(o2, q2) + hi(o3, q3);
        }
    }
    // the last columns one at a time
    fn tail(s: &[u8], t: usize, m: usize) -> core::slice::Iter<'_, u8> {
        s.get(t..m).unwrap_or(&[]).iter()
    }
    let t = |s| tail(s, n4, m);
    let rows = t(u0).zip(t(d0)).zip(t(u1).zip(t(d1)));
    let rows = rows.zip(t(u2).zip(t(d2)).zip(t(u3).zip(t(d3))));
    let [q0, q1, q2, q3] = q.map(|v| v as i32);
    for (a, (((&a0, &b0), (&a1, &b1)), ((&a2, &b2), (&a3, &b3)))) in
        accs.into_remainder().iter_mut().zip(rows)
    {
        *a += q0 * (a0 as i32 + b0 as i32)
            + q1 * (a1 as i32 + b1 as i32)
            + q2 * (a2 as i32 + b2 as i32)
            + q3 * (a3 as i32 + b3 as i32);
    }
}

/// The f32 horizontal pass of [`smooth`], in place on the rows of `a` through the
/// zero-padded row `pad` (w + 2r words), with the border columns renormalised.
fn horizontal_f32(a: &mut [u32], w: usize, k: &[f32; R_MAX + 1], r: usize, pad: &mut [u32]) {
    let Some(pad) = pad.get_mut(..w + 2 * r) else {
        return;
    };
    // 1 / (weight inside) for the first r columns (the last r mirror them)
    let mut colscale = [1.0f32; R_MAX];
    for (x, c) in colscale.iter_mut().enumerate().take(r.min(w)) {
        *c = 1.0 / weight_inside(k, r, x, w);
    }
    pad.iter_mut().for_each(|p| *p = 0);
    let mut acc = [0.0f32; CH];
    for dst in a.chunks_exact_mut(w) {
        if let Some(mid) = pad.get_mut(r..r + w) {
            mid.copy_from_slice(dst);
        }
        let pad: &[u32] = pad;
        for (ci, out) in dst.chunks_mut(CH).enumerate() {
            let x0 = ci * CH;
            let m = out.len();
            let acc = &mut acc[..m];
            let centre = pad.get(r + x0..r + x0 + m).unwrap_or(&[]);
            for (a, &c) in acc.iter_mut().zip(centre) {
                *a = k[0] * f(c);
            }
            // taps 4 at a time (the same additions in the same order as one at a time)
            let mut d = 1;
            while d + 3 <= r {
                let lo = |j: usize| win(pad, r + x0 - d - j, m);
                let hi = |j: usize| win(pad, r + x0 + d + j, m);
                let kd = k.get(d..d + 4).unwrap_or(&[0.0; 4]);
                taps4(
                    acc,
                    kd,
                    [lo(0), lo(1), lo(2), lo(3)],
                    [hi(0), hi(1), hi(2), hi(3)],
                );
                d += 4;
            }
            for (d, &kd) in k.iter().enumerate().take(r + 1).skip(d) {
                let lo = pad.get(r + x0 - d..r + x0 - d + m).unwrap_or(&[]);
                let hi = pad.get(r + x0 + d..r + x0 + d + m).unwrap_or(&[]);
                for ((a, &l), &h) in acc.iter_mut().zip(lo).zip(hi) {
                    *a += kd * (f(l) + f(h));
                }
            }
            for (o, &v) in out.iter_mut().zip(acc.iter()) {
                *o = v.to_bits();
            }
        }
        // renormalise the border columns; column x and column w − 1 − x share a scale,
        // and each is scaled once even when the frame is narrower than 2r
        for x in (0..r.min(w)).chain(r.max(w.saturating_sub(r))..w) {
            let sc = colscale.get(x.min(w - 1 - x)).copied().unwrap_or(1.0);
            if let Some(o) = dst.get_mut(x) {
                *o = (f(*o) * sc).to_bits();
            }
        }
    }
}

/// A bound on |[`smooth`] − the exact normalised smoothing with the float kernel| at
/// every pixel (gray levels), for σ and an n_y-row frame. With e the vertical integer
/// taps' deviations from the renormalised float taps (qᵢ/2ˢ − kᵢ/inside, summing to 0
/// over the taps inside), the vertical pass is off by Σ eᵢ·vᵢ = Σ eᵢ·(vᵢ − 127.5) ≤
/// 127.5·Σ|eᵢ| for values in [0, 255], exactly computed otherwise (integers), then
/// rounded once to f32 (relative 2⁻²⁴); the horizontal f32 pass (weights summing to 1)
/// passes that on and adds its own rounding: 2r + 1 products and as many sums of values
/// ≤ 255 (the taps themselves f32-rounded), each off by at most 2⁻²⁴ of 255 per
/// operation, and the border scale once more: (4r + 6)·255·2⁻²⁴ in all.
#[cfg(test)]
fn smooth_error_bound(sigma: f32, ny: usize) -> f64 {
    let (k, r) = kernel(sigma);
    let s = qbits(&k, r, ny);
    let ev = (0..ny)
        .map(|y| {
            let q = qtaps(&k, r, s, y, ny);
            let wi = weight_inside(&k, r, y, ny) as f64;
            (0..=r)
                .map(|d| {
                    let sides = if d == 0 {
                        1
                    } else {
                        (y >= d) as i32 + (y + d < ny) as i32
                    };
                    let de = (q[d] as f64 / (1u64 << s) as f64 - k[d] as f64 / wi).abs();
                    sides as f64 * de
                })
                .sum::<f64>()
        })
        .fold(0.0, f64::max);
    127.5 * ev + (4 * r + 7) as f64 * 255.0 / 16_777_216.0
}

/// One tap of a symmetric pass: `acc[i] += kd·(up[i] + dn[i])`, or `kd·up[i]` /
/// `kd·dn[i]` when the other row lies outside the frame (the border's renormalisation
/// accounts for the missing weight).
#[inline(always)]
fn tap1(acc: &mut [f32], kd: f32, up: Option<&[u32]>, dn: Option<&[u32]>) {
    match (up, dn) {
        (Some(u), Some(v)) => {
            for ((a, &p), &q) in acc.iter_mut().zip(u).zip(v) {
                *a += kd * (f(p) + f(q));
            }
        }
        (Some(u), None) | (None, Some(u)) => {
            for (a, &p) in acc.iter_mut().zip(u) {
                *a += kd * f(p);
            }
        }
        (None, None) => {}
    }
}

/// Four taps of a symmetric pass: `acc[i] += k[j]·(lo[j][i] + hi[j][i])` for j = 0..4 in
/// that order (so the sums are the same as four passes of one tap). All slices must
/// hold `acc.len()` values (a shorter one leaves `acc` unchanged).
#[inline(always)]
fn taps4(acc: &mut [f32], k: &[f32], lo: [&[u32]; 4], hi: [&[u32]; 4]) {
    let m = acc.len();
    let ok = lo.iter().chain(hi.iter()).all(|s| s.len() >= m);
    let [k0, k1, k2, k3] = <[f32; 4]>::try_from(k).unwrap_or([0.0; 4]);
    if !ok {
        return;
    }
    let [l0, l1, l2, l3] = lo;
    let [h0, h1, h2, h3] = hi;
    let p0 = l0.iter().zip(h0);
    let p1 = l1.iter().zip(h1);
    let p2 = l2.iter().zip(h2);
    let p3 = l3.iter().zip(h3);
    for (a, ((((&l0, &h0), (&l1, &h1)), (&l2, &h2)), (&l3, &h3))) in
        acc.iter_mut().zip(p0.zip(p1).zip(p2).zip(p3))
    {
        *a = *a
            + k0 * (f(l0) + f(h0))
            + k1 * (f(l1) + f(h1))
            + k2 * (f(l2) + f(h2))
            + k3 * (f(l3) + f(h3));
    }
}

/// `r[s..s + n]`, or empty.
#[inline]
fn win(r: &[u32], s: usize, n: usize) -> &[u32] {
    r.get(s..s + n).unwrap_or(&[])
}

/// Smallest magnitude kept (2⁻⁸ Sobel gray levels); smaller ones are float rounding on
/// flat areas and count as 0.
const MAG_MIN: f32 = 1.0 / 256.0;

/// Low mantissa bits of a stored magnitude that hold the interpolation weight instead.
const WBITS: u32 = 12;
const WMASK: u32 = (1 << WBITS) - 1;
const WMAX: f32 = WMASK as f32;

/// The gradient's sector and interpolation weight: (byte, weight). Byte bit 7 = gx and
/// gy have the same sign (skimage's rule, zeros count as both), bit 6 = |gy| ≥ |gx|;
/// the weight is round(4095·min/max) (it travels in the magnitude's low bits).
#[inline]
fn sector(gx: f32, gy: f32) -> (u8, u32) {
    // same sign: the sign bits agree, or either is zero
    let same = ((gx.to_bits() ^ gy.to_bits()) >> 31 == 0) | (gx == 0.0) | (gy == 0.0);
    let (ax, ay) = (math::abs(gx), math::abs(gy));
    let major_y = ay >= ax;
    let lo = ax.min(ay);
    let hi = ax.max(ay).max(f32::MIN_POSITIVE);
    // lo ≤ hi, so the ratio is in [0, 1] and the cast cannot saturate
    // round to nearest by the 2²³ trick (the ratio is in [0, 1]): no saturating cast
    let q = (lo / hi * WMAX + 8_388_608.0).to_bits() & 0x7F_FFFF;
    (((same as u8) << 7) | ((major_y as u8) << 6), q.min(WMASK))
}

/// The magnitude of a stored word (weight bits cleared).
#[inline]
fn mag_of(v: u32) -> f32 {
    f(v & !WMASK)
}

/// Gradient direction modulo π (bin of [`DIR_BINS`]) of every sector byte with the top
/// 6 bits of the weight in its low bits.
fn direction_table() -> [u8; 256] {
    let mut t = [0u8; 256];
    let half_pi = core::f32::consts::FRAC_PI_2;
    for (s, v) in t.iter_mut().enumerate() {
        let a = fast_atan_unit(((s & 63) as f32 + 0.5) / 64.0);
        let same = s & 0x80 != 0;
        let major_y = s & 0x40 != 0;
        let ang = match (same, major_y) {
            (true, false) => a,
            (true, true) => half_pi - a,
            (false, true) => half_pi + a,
            (false, false) => core::f32::consts::PI - a,
        };
        let b = (ang * (DIR_BINS as f32 / core::f32::consts::PI) + 0.5) as usize;
        *v = (b % DIR_BINS) as u8;
    }
    t
}

/// Steps 2 and 4: Sobel magnitudes (f32 bits, the interpolation weight in the low 12
/// bits) replace the smoothed image in `a`, row by row, and each inner row is
/// suppressed (see [`nms_row`]) as soon as the row below has its magnitudes; `b` keeps
/// the two original rows the next row needs, the row's gx, gy and the suppression's
/// row (5·w words). `sec` ends with [`WEAK`] | direction on the local maxima, 0
/// elsewhere. Fills the
/// histogram of f32 exponents when `hist` is given; returns the largest magnitude.
#[inline(never)]
fn gradient(
    a: &mut [u32],
    b: &mut [u32],
    sec: &mut [u8],
    w: usize,
    h: usize,
    mut hist: Option<&mut [u32]>,
) -> f32 {
    let mut max_bits = 0u32;
    let dirs = direction_table();
    let (ring, rest) = b.split_at_mut((2 * w).min(b.len()));
    let (gxb, rest) = rest.split_at_mut(w.min(rest.len()));
    let (gyb, rest) = rest.split_at_mut(w.min(rest.len()));
    let keep = rest.get_mut(..w).unwrap_or(&mut []);
    for y in 0..h {
        // non-maximum suppression of row y − 2 (rows y − 3 ..= y − 1 hold magnitudes)
        if y >= 3 {
            let m: &[u32] = a;
            let (u, c, d) = (
                win(m, (y - 3) * w, w),
                win(m, (y - 2) * w, w),
                win(m, (y - 1) * w, w),
            );
            if let Some(s) = sec.get_mut((y - 2) * w..(y - 1) * w) {
                suppress(u, c, d, s, keep, &dirs);
            }
        }
        let (_, tail) = a.split_at_mut(y * w);
        let (row, below) = tail.split_at_mut(w.min(tail.len()));
        // the original row y into slot y % 2 (row y − 1 is in the other slot)
        let cur = (y % 2) * w;
        let prv = ((y + 1) % 2) * w;
        if let Some(slot) = ring.get_mut(cur..cur + w) {
            slot.copy_from_slice(row);
        }
        let ring: &[u32] = ring;
        let mid = win(ring, cur, w);
        let above = if y > 0 { win(ring, prv, w) } else { mid };
        let below = if y + 1 < h { win(below, 0, w) } else { mid };
        let Some(srow) = sec.get_mut(y * w..y * w + w) else {
            continue;
        };
        let rows = (above, mid, below);
        #[cfg(target_arch = "arm")]
        {
            let _ = (&gxb, &gyb);
            gradient_row_scalar(rows, row, srow, &mut max_bits, hist.as_deref_mut());
        }
        #[cfg(not(target_arch = "arm"))]
        gradient_row(
            rows,
            gxb,
            gyb,
            row,
            srow,
            &mut max_bits,
            hist.as_deref_mut(),
        );
    }
    // the last inner row, then the border rows (never edges)
    if h >= 3 {
        let m: &[u32] = a;
        let (u, c, d) = (
            win(m, (h - 3) * w, w),
            win(m, (h - 2) * w, w),
            win(m, (h - 1) * w, w),
        );
        if let Some(s) = sec.get_mut((h - 2) * w..(h - 1) * w) {
            suppress(u, c, d, s, keep, &dirs);
        }
    }
    for y in [0, h - 1] {
        if let Some(s) = sec.get_mut(y * w..y * w + w) {
            s.iter_mut().for_each(|e| *e = 0);
        }
    }
    f(max_bits)
}

/// One row of step 2's output from its gx, gy (f32 bits): `row` gets the magnitudes
/// (below [`MAG_MIN`] as 0) with the interpolation weight in the low bits, `srow` the
/// sector bytes with the weight's top 6 bits; `max_bits` the running maximum and `hist`
/// the f32 exponents' counts.
#[inline(always)]
fn magnitudes(
    row: &mut [u32],
    srow: &mut [u8],
    gxb: &[u32],
    gyb: &[u32],
    max_bits: &mut u32,
    hist: Option<&mut [u32]>,
) {
    for ((o, &gx), &gy) in row.iter_mut().zip(gxb.iter()).zip(gyb.iter()) {
        let (gx, gy) = (f(gx), f(gy));
        *o = math::sqrt(gx * gx + gy * gy).to_bits();
    }
    for (((o, s), &gx), &gy) in row
        .iter_mut()
        .zip(srow.iter_mut())
        .zip(gxb.iter())
        .zip(gyb.iter())
    {
        let (gx, gy) = (f(gx), f(gy));
        let mag = f(*o);
        let mag = if mag >= MAG_MIN { mag } else { 0.0 };
        let (sb, wq) = sector(gx, gy);
        *o = (mag.to_bits() & !WMASK) | wq;
        *s = sb | (wq >> (WBITS - 6)) as u8;
    }
    // positive f32 order like their bits
    *max_bits = row.iter().fold(*max_bits, |m, &o| m.max(o & !WMASK));
    if let Some(hist) = hist {
        count_exponents(row, hist);
    }
}

/// Copies of the exponent histogram the full-resolution gradient counts into (see
/// [`canny`]).
const HIST_COPIES: usize = 4;

/// Adds each word's f32 exponent byte to `hist`: 256 bins, or [`HIST_COPIES`] copies of
/// 256 when `hist` holds them, word i of each group of [`HIST_COPIES`] counted in copy i
/// (the tail in copy 0).
#[inline(always)]
fn count_exponents(row: &[u32], hist: &mut [u32]) {
    let bin = |o: u32| (o >> 23) as usize & 0xFF;
    if let Some(h) = hist
        .get_mut(..HIST_COPIES * 256)
        .and_then(|h| <&mut [u32; HIST_COPIES * 256]>::try_from(h).ok())
    {
        let mut groups = row.chunks_exact(HIST_COPIES);
        for g in groups.by_ref() {
            for (j, &o) in g.iter().enumerate() {
                if let Some(c) = h.get_mut(j * 256 + bin(o)) {
                    *c += 1;
                }
            }
        }
        for &o in groups.remainder() {
            h[bin(o)] += 1;
        }
    } else {
        for &o in row {
            if let Some(c) = hist.get_mut(bin(o)) {
                *c += 1;
            }
        }
    }
}

/// 2 bits of a rounded offset in [−1, 1]: 1 = +1, 2 = −1, 0 = 0.
#[inline(always)]
fn sub_code(v: f32) -> u32 {
    (v >= 0.5) as u32 | (((v <= -0.5) as u32) << 1)
}

/// One row of [`gradient`]: Sobel gx, gy of row `mid` (from `above` and `below`; the
/// border columns replicate their neighbour) into `gxb`, `gyb`, then [`magnitudes`]
/// into `row` and `srow`. Written as straight slices so that it vectorises.
#[cfg_attr(target_arch = "arm", allow(dead_code))]
#[inline(always)]
fn gradient_row(
    (above, mid, below): (&[u32], &[u32], &[u32]),
    gxb: &mut [u32],
    gyb: &mut [u32],
    row: &mut [u32],
    srow: &mut [u8],
    max_bits: &mut u32,
    hist: Option<&mut [u32]>,
) {
    let w = row.len();
    if w < 3 {
        return;
    }
    // gx, gy of the inner columns: straight slices, vectorisable
    let n = w - 2;
    let (al, ac, ar) = (win(above, 0, n), win(above, 1, n), win(above, 2, n));
    let (ml, mr) = (win(mid, 0, n), win(mid, 2, n));
    let (bl, bc, br) = (win(below, 0, n), win(below, 1, n), win(below, 2, n));
    let gxs = gxb.get_mut(1..w - 1).unwrap_or(&mut []);
    let left = al.iter().zip(ml).zip(bl);
    let right = ar.iter().zip(mr).zip(br);
    for (g, (((&a0, &m0), &b0), ((&a2, &m2), &b2))) in gxs.iter_mut().zip(left.zip(right)) {
        *g = ((f(a2) + 2.0 * f(m2) + f(b2)) - (f(a0) + 2.0 * f(m0) + f(b0))).to_bits();
    }
    let gys = gyb.get_mut(1..w - 1).unwrap_or(&mut []);
    let top = al.iter().zip(ac).zip(ar);
    let bot = bl.iter().zip(bc).zip(br);
    for (g, (((&a0, &a1), &a2), ((&b0, &b1), &b2))) in gys.iter_mut().zip(top.zip(bot)) {
        *g = ((f(b0) + 2.0 * f(b1) + f(b2)) - (f(a0) + 2.0 * f(a1) + f(a2))).to_bits();
    }
    // the two border columns replicate their neighbour
    let at = |r: &[u32], x: usize| r.get(x).map_or(0.0, |&v| f(v));
    for x in [0, w - 1] {
        let xl = x.saturating_sub(1);
        let xr = if x + 1 < w { x + 1 } else { x };
        let (a0, a1, a2) = (at(above, xl), at(above, x), at(above, xr));
        let (m0, m2) = (at(mid, xl), at(mid, xr));
        let (b0, b1, b2) = (at(below, xl), at(below, x), at(below, xr));
        if let (Some(gx), Some(gy)) = (gxb.get_mut(x), gyb.get_mut(x)) {
            *gx = ((a2 + 2.0 * m2 + b2) - (a0 + 2.0 * m0 + b0)).to_bits();
            *gy = ((b0 + 2.0 * b1 + b2) - (a0 + 2.0 * a1 + a2)).to_bits();
        }
    }
    magnitudes(row, srow, gxb, gyb, max_bits, hist);
}

/// [`gradient_row`] and [`magnitudes`] fused pixel by pixel, for targets without SIMD
/// (the Cortex-M7): each pixel's eight neighbours are read once and its gradient,
/// magnitude, sector, maximum and histogram count are done in one pass, with the same
/// expressions in the same order, so the same bits (tested against [`gradient_row`]).
#[cfg_attr(not(any(target_arch = "arm", test)), allow(dead_code))]
fn gradient_row_scalar(
    rows: (&[u32], &[u32], &[u32]),
    row: &mut [u32],
    srow: &mut [u8],
    max_bits: &mut u32,
    hist: Option<&mut [u32]>,
) {
    match hist {
        Some(h) => fused_row::<true>(rows, row, srow, max_bits, h),
        None => fused_row::<false>(rows, row, srow, max_bits, &mut []),
    }
}

/// One pixel of [`gradient_row_scalar`] from its eight neighbours' values.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn fused_pixel<const H: bool>(
    (a0, a1, a2): (f32, f32, f32),
    (m0, m2): (f32, f32),
    (b0, b1, b2): (f32, f32, f32),
    o: &mut u32,
    e: &mut u8,
    max_bits: &mut u32,
    hist: &mut [u32],
) {
    let gx = (a2 + 2.0 * m2 + b2) - (a0 + 2.0 * m0 + b0);
    let gy = (b0 + 2.0 * b1 + b2) - (a0 + 2.0 * a1 + a2);
    let mag = math::sqrt(gx * gx + gy * gy);
    let mag = if mag >= MAG_MIN { mag } else { 0.0 };
    let (sb, wq) = sector(gx, gy);
    let v = (mag.to_bits() & !WMASK) | wq;
    *o = v;
    *e = sb | (wq >> (WBITS - 6)) as u8;
    *max_bits = (*max_bits).max(v & !WMASK);
    if H {
        if let Some(c) = hist.get_mut((v >> 23) as usize & 0xFF) {
            *c += 1;
        }
    }
}

fn fused_row<const H: bool>(
    (above, mid, below): (&[u32], &[u32], &[u32]),
    row: &mut [u32],
    srow: &mut [u8],
    max_bits: &mut u32,
    hist: &mut [u32],
) {
    let w = row.len();
    if w < 3 || above.len() < w || mid.len() < w || below.len() < w || srow.len() < w {
        return;
    }
    let at = |r: &[u32], x: usize| r.get(x).map_or(0.0, |&v| f(v));
    // the two border columns replicate their neighbour
    for (x, xl, xr) in [(0, 0, 1), (w - 1, w - 2, w - 1)] {
        let t = (at(above, xl), at(above, x), at(above, xr));
        let m = (at(mid, xl), at(mid, xr));
        let b = (at(below, xl), at(below, x), at(below, xr));
        if let (Some(o), Some(e)) = (row.get_mut(x), srow.get_mut(x)) {
            fused_pixel::<H>(t, m, b, o, e, max_bits, hist);
        }
    }
    let outs = row
        .get_mut(1..w - 1)
        .unwrap_or(&mut [])
        .iter_mut()
        .zip(srow.get_mut(1..w - 1).unwrap_or(&mut []).iter_mut());
    let ins = above.windows(3).zip(mid.windows(3)).zip(below.windows(3));
    for ((o, e), ((ta, tm), tb)) in outs.zip(ins) {
        let (&[a0, a1, a2], &[m0, _, m2], &[b0, b1, b2]) = (ta, tm, tb) else {
            continue;
        };
        fused_pixel::<H>(
            (f(a0), f(a1), f(a2)),
            (f(m0), f(m2)),
            (f(b0), f(b1), f(b2)),
            o,
            e,
            max_bits,
            hist,
        );
    }
}

/// Non-maximum suppression of one inner row (skimage's bilinear rule), before the
/// thresholds are known: `u`, `c`, `d` are the stored words (magnitude | weight) of rows
/// y − 1, y, y + 1 and `sec` row y's sector bytes, replaced by [`WEAK`] | direction
/// where the magnitude is positive and at least the magnitude interpolated between the
/// two pixels the gradient points to, on both sides, and 0 elsewhere (the border
/// columns too). Branch-free over the row (the neighbours are chosen by masks, so it
/// vectorises); `keep` is a row of scratch words.
///
/// With `SUB`, `off` (row y's bytes) also receives the sub-pixel position of each kept
/// maximum, for the half-resolution grid (see [`canny_half`]): the vertex of the parabola
/// through the magnitudes on the − side, the pixel and the + side, 2t (in [−1, 1] at a
/// maximum, in full-resolution pixels) along the interpolation direction, rounded to
/// a full-resolution pixel: bit 0 = x + 1, bit 1 = x − 1, bit 2 = y + 1, bit 3 = y − 1.
#[inline]
fn nms_row<const SUB: bool>(
    u: &[u32],
    c: &[u32],
    d: &[u32],
    sec: &mut [u8],
    keep: &mut [u32],
    dirs: &[u8; 256],
    off: &mut [u8],
) {
    let w = sec.len();
    if w < 3 || u.len() < w || c.len() < w || d.len() < w || keep.len() < w {
        sec.iter_mut().for_each(|e| *e = 0);
        return;
    }
    let n = w - 2;
    let (ul, uc, ur) = (win(u, 0, n), win(u, 1, n), win(u, 2, n));
    let (cl, cc, cr) = (win(c, 0, n), win(c, 1, n), win(c, 2, n));
    let (dl, dc, dr) = (win(d, 0, n), win(d, 1, n), win(d, 2, n));
    let s_in = sec.get(1..w - 1).unwrap_or(&[]);
    let k_out = keep.get_mut(1..w - 1).unwrap_or(&mut []);
    let sel = |m: bool, a: u32, b: u32| -> u32 {
        let mask = (m as u32).wrapping_neg();
        (a & mask) | (b & !mask)
    };
    let up = ul.iter().zip(uc).zip(ur);
    let mid = cl.iter().zip(cc).zip(cr);
    let down = dl.iter().zip(dc).zip(dr);
    for ((k, &s), ((((&ul, &uc), &ur), ((&cl, &cc), &cr)), ((&dl, &dc), &dr))) in
        k_out.iter_mut().zip(s_in).zip(up.zip(mid).zip(down))
    {
        let same = s & 0x80 != 0;
        let major_y = s & 0x40 != 0;
        // neighbours on the + and − side (the offsets o1, o2 of the sector, see `canny`)
        let n1p = sel(major_y, dc, cr);
        let n1m = sel(major_y, uc, cl);
        let n2p = sel(same, dr, sel(major_y, dl, ur));
        let n2m = sel(same, ul, sel(major_y, ur, dl));
        let m = mag_of(cc);
        let wgt = (cc & WMASK) as f32 * (1.0 / WMAX);
        let c_plus = mag_of(n2p) * wgt + mag_of(n1p) * (1.0 - wgt);
        let c_minus = mag_of(n2m) * wgt + mag_of(n1m) * (1.0 - wgt);
        // the per-pixel rule's tests exactly ("skip when c > m"), NaN included
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        let kept = (m > 0.0) & !(c_plus > m) & !(c_minus > m);
        *k = kept as u32;
        if SUB {
            // parabola vertex: 2t = (c− − c+) / (c+ + c− − 2m), |2t| ≤ 1 at a maximum
            let den = (c_plus + c_minus - 2.0 * m).min(-1e-30);
            let t2 = ((c_minus - c_plus) / den).clamp(-1.0, 1.0);
            let minor = if same { t2 * wgt } else { -(t2 * wgt) };
            let (ma, mi) = (sub_code(t2), sub_code(minor));
            let code = if major_y {
                mi | (ma << 2)
            } else {
                ma | (mi << 2)
            };
            *k |= (code << 8) & (kept as u32).wrapping_neg();
        }
    }
    let first = sec.first_mut();
    if let Some(e) = first {
        *e = 0;
    }
    if let Some(e) = sec.last_mut() {
        *e = 0;
    }
    if SUB {
        off.iter_mut().for_each(|o| *o = 0);
        if let Some(inner) = off.get_mut(1..w - 1) {
            for (o, &k) in inner.iter_mut().zip(keep.get(1..w - 1).unwrap_or(&[])) {
                *o = (k >> 8) as u8;
            }
        }
    }
    if let Some(inner) = sec.get_mut(1..w - 1) {
        // without a branch: about one pixel in eight is kept, at no pattern a branch
        // predictor can learn
        for (e, &k) in inner.iter_mut().zip(keep.get(1..w - 1).unwrap_or(&[])) {
            *e = (WEAK | dirs[*e as usize]) & (k as u8 & 1).wrapping_neg();
        }
    }
}

/// The full-resolution suppression of one row: the branch-free [`nms_row`] where it
/// vectorises, [`nms_row_scalar`] (the same bits) on the Cortex-M.
#[inline(always)]
fn suppress(u: &[u32], c: &[u32], d: &[u32], sec: &mut [u8], keep: &mut [u32], dirs: &[u8; 256]) {
    #[cfg(target_arch = "arm")]
    {
        let _ = keep;
        nms_row_scalar(u, c, d, sec, dirs);
    }
    #[cfg(not(target_arch = "arm"))]
    nms_row::<false>(u, c, d, sec, keep, dirs, &mut []);
}

/// [`nms_row`]`::<false>` pixel by pixel with branches, for targets without SIMD (the
/// Cortex-M7): the same keep decision, bit for bit. Most pixels are settled without the
/// interpolation: a zero magnitude is never kept, and when both neighbours on one side
/// exceed m·(1 + 2⁻²⁰) the interpolated magnitude there exceeds m whatever the weight.
/// Proof: with L the smaller neighbour, the rounded c = fl(fl(a·w) + fl(b·fl(1 − w)))
/// is at least L·(1 − u)³ (u = 2⁻²⁴, every term non-negative), and L > fl(m·k) ≥
/// m·k·(1 − u) with k = 1 + 2⁻²⁰, so c ≥ m·k·(1 − u)⁴ > m. Otherwise the full rule is
/// evaluated with [`nms_row`]'s expressions, in its order.
#[cfg_attr(not(any(target_arch = "arm", test)), allow(dead_code))]
fn nms_row_scalar(u: &[u32], c: &[u32], d: &[u32], sec: &mut [u8], dirs: &[u8; 256]) {
    let w = sec.len();
    if w < 3 || u.len() < w || c.len() < w || d.len() < w {
        sec.iter_mut().for_each(|e| *e = 0);
        return;
    }
    const K: f32 = 1.0 + 1.0 / 1_048_576.0;
    for x in 1..w - 1 {
        let (Some(&s), Some(&cc)) = (sec.get(x), c.get(x)) else {
            continue;
        };
        let at = |r: &[u32], i: usize| r.get(i).copied().unwrap_or(0);
        let m = mag_of(cc);
        let kept = if m > 0.0 {
            let same = s & 0x80 != 0;
            let major_y = s & 0x40 != 0;
            let (n1p, n1m, n2p, n2m) = match (major_y, same) {
                (true, true) => (at(d, x), at(u, x), at(d, x + 1), at(u, x - 1)),
                (true, false) => (at(d, x), at(u, x), at(d, x - 1), at(u, x + 1)),
                (false, true) => (at(c, x + 1), at(c, x - 1), at(d, x + 1), at(u, x - 1)),
                (false, false) => (at(c, x + 1), at(c, x - 1), at(u, x + 1), at(d, x - 1)),
            };
            let bar = m * K;
            let (p1, p2, m1, m2) = (mag_of(n1p), mag_of(n2p), mag_of(n1m), mag_of(n2m));
            if p1.min(p2) > bar || m1.min(m2) > bar {
                false
            } else {
                let wgt = (cc & WMASK) as f32 * (1.0 / WMAX);
                let c_plus = p2 * wgt + p1 * (1.0 - wgt);
                let c_minus = m2 * wgt + m1 * (1.0 - wgt);
                #[allow(clippy::neg_cmp_op_on_partial_ord)]
                let k = !(c_plus > m) & !(c_minus > m);
                k
            }
        } else {
            false
        };
        if let Some(e) = sec.get_mut(x) {
            *e = if kept {
                WEAK | dirs.get(s as usize).copied().unwrap_or(0)
            } else {
                0
            };
        }
    }
    if let Some(e) = sec.first_mut() {
        *e = 0;
    }
    if let Some(e) = sec.last_mut() {
        *e = 0;
    }
}

/// MATLAB's automatic thresholds from the magnitudes in `mags`: the 64-bin histogram
/// of m / max (bin = round(63·m/max)), high = (first bin whose cumulative count exceeds
/// `not_edges`·n, + 1) / 64 · max. That bin is the bin of the r-th smallest magnitude,
/// r = ⌊not_edges·n⌋ + 1, found exactly by a radix select on the f32 bits (`hist` holds
/// the exponents' counts) with at most two more passes.
#[inline(never)]
fn auto_high(mags: &[u32], hist: &[u32], h2: &mut [u32], max: f32, not_edges: f32) -> f32 {
    let n = mags.len();
    if n == 0 || max.is_nan() || max <= 0.0 {
        return f32::INFINITY;
    }
    let rank = ((not_edges * n as f32) as usize + 1).min(n); // 1-based
    let bin_of = |m: f32| -> usize { ((m * 63.0 / max + 0.5) as usize).min(63) };
    // level 1: exponent bucket holding the rank
    let mut cum = 0usize;
    let mut e = 255usize;
    for (i, &c) in hist.iter().enumerate() {
        if cum + c as usize >= rank {
            e = i;
            break;
        }
        cum += c as usize;
    }
    let r1 = rank - cum;
    // level 2: the next 8 bits inside that bucket
    h2.iter_mut().for_each(|c| *c = 0);
    if h2.len() >= 256 + SINKS && !cfg!(target_arch = "arm") {
        // without a branch (a good part of the pixels is in bucket e, in no pattern a
        // predictor learns): the other pixels count in SINKS slots past the 256 bins,
        // in turn, so that no one slot's count is a chain of dependent increments (the
        // Cortex-M7, which pays instructions rather than mispredictions, branches)
        for (i, &v) in mags.iter().enumerate() {
            let hit = (v >> 23) as usize == e;
            let bin = if hit {
                ((v >> 15) & 0xFF) as usize
            } else {
                256 + (i % SINKS)
            };
            if let Some(c) = h2.get_mut(bin) {
                *c += 1;
            }
        }
    } else {
        for &v in mags {
            if (v >> 23) as usize == e {
                if let Some(c) = h2.get_mut(((v >> 15) & 0xFF) as usize) {
                    *c += 1;
                }
            }
        }
    }
    let h2 = h2.get(..256).unwrap_or(h2);
    let mut cum2 = 0usize;
    let mut m8 = 255u32;
    for (i, &c) in h2.iter().enumerate() {
        if cum2 + c as usize >= r1 {
            m8 = i as u32;
            break;
        }
        cum2 += c as usize;
    }
    let lo_bits = ((e as u32) << 23) | (m8 << 15);
    let lo = f(lo_bits);
    let hi = f(lo_bits + (1 << 15));
    let (bl, bh) = (bin_of(lo), bin_of(hi));
    let b = if bl == bh {
        bl
    } else {
        // a bin edge inside [lo, hi): count exactly below it
        let edge = (bl as f32 + 0.5) / 63.0 * max;
        let below = mags.iter().filter(|&&v| mag_of(v) < edge).count();
        if below >= rank {
            bl
        } else {
            bl + 1
        }
    };
    (b + 1) as f32 / 64.0 * max
}

/// Slots past [`auto_high`]'s 256 second-level bins that count the pixels outside the
/// bucket, in turn.
const SINKS: usize = 8;

/// atan(t) for t in [0, 1], max error about 0.0015 rad (0.09°).
#[inline]
fn fast_atan_unit(t: f32) -> f32 {
    // atan(t) ≈ π/4·t − t(t − 1)(0.2447 + 0.0663 t)
    core::f32::consts::FRAC_PI_4 * t - t * (t - 1.0) * (0.2447 + 0.0663 * t)
}

/// Step 5 at full resolution: 8-connected hysteresis (see [`hysteresis_with`]).
#[inline(never)]
fn hysteresis(edges: &mut [u8], w: usize, stack: &mut [u32]) -> u32 {
    hysteresis_with::<false>(edges, w, stack)
}

/// True when a step in direction bin `step` (0 = along x, 32 = along y, of
/// [`DIR_BINS`] over 180°) runs along an edge whose gradient is in bin `dir`: within
/// 60° of the edge's tangent. On the half grid two samples are 2 px apart, so an
/// 8-neighbour across an edge (a weak chain ending beside a strong one, 2 px off in the
/// full frame) would join chains the full-resolution hysteresis keeps apart; the half
/// grid's hysteresis follows only steps along both pixels' edges.
#[inline]
fn along(step: u8, dir: u8) -> bool {
    let tangent = (dir + 32) % 64;
    let d = step.wrapping_sub(tangent) % 64;
    d.min(64 - d) <= 21
}

/// Step 5 (with `ALONG`, the half grid's rule: see [`along`]): keeps the WEAK/STRONG pixels of `edges` 8-connected to a STRONG one (as
/// [`EDGE`] | direction) and clears the rest; returns the number kept. `stack` must hold
/// one word per pixel of `edges`, and no candidate may lie on the frame's border.
#[inline(always)]
fn hysteresis_with<const ALONG: bool>(edges: &mut [u8], w: usize, stack: &mut [u32]) -> u32 {
    let n = edges.len();
    let mut stack_len = 0usize;
    // 8 pixels at a time: only a STRONG byte (bit 7 without bit 6) seeds a chain, so a
    // group without one is skipped and within a group only those bytes are visited, in
    // order (each is tested again when visited: a chain grown from an earlier seed may
    // have taken it); a short tail group has all its bytes visited
    for base in (0..n).step_by(8) {
        let seeds = match edges
            .get(base..base + 8)
            .and_then(|c| <[u8; 8]>::try_from(c).ok())
        {
            Some(b) => state_bytes(u64::from_le_bytes(b), STRONG),
            None => 0x8080_8080_8080_8080,
        };
        let mut bits = seeds;
        while bits != 0 {
            let i = base + (bits.trailing_zeros() / 8) as usize;
            bits &= bits - 1;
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
                let dp = edges.get(p).map_or(0, |&e| direction(e));
                // the step to each neighbour as a direction bin (0 = along x, 32 = y)
                for (q, step) in [
                    (p.wrapping_sub(w + 1), 16u8),
                    (p.wrapping_sub(w), 32),
                    (p.wrapping_sub(w - 1), 48),
                    (p.wrapping_sub(1), 0),
                    (p + 1, 0),
                    (p + w - 1, 48),
                    (p + w, 32),
                    (p + w + 1, 16),
                ] {
                    let Some(e) = edges.get_mut(q) else { continue };
                    let st = *e & STATE_MASK;
                    if ALONG && !(along(step, dp) && along(step, direction(*e))) {
                        continue;
                    }
                    // every pixel is pushed at most once, so a joining pixel finds
                    // stack_len < n ≤ stack.len()
                    let join = st == WEAK || st == STRONG;
                    if cfg!(target_arch = "arm") {
                        // the Cortex-M7 pays instructions, not mispredictions
                        if join {
                            *e |= EDGE;
                            if let Some(s) = stack.get_mut(stack_len) {
                                *s = q as u32;
                                stack_len += 1;
                            }
                        }
                    } else {
                        // without a branch (about a quarter of the neighbours join, in
                        // no pattern a predictor learns): the slot is written always
                        // and kept only by a joining pixel
                        *e |= EDGE & (join as u8).wrapping_neg();
                        if let Some(s) = stack.get_mut(stack_len) {
                            *s = q as u32;
                        }
                        stack_len += join as usize;
                    }
                }
            }
        }
    }
    // branch-free, so it vectorises: edges stay, and so do the weak pixels no chain
    // reached (state WEAK, for the Hough stage's line hysteresis); the rest is 0
    // (no STRONG-only byte is left: every strong pixel seeded a chain, so the states
    // are 0, WEAK or EDGE, and bit 6 tells the kept ones; EDGE is the top state)
    let mut count = 0u32;
    let mut finish = |g: &mut [u8]| {
        for e in g.iter_mut() {
            count += (*e >= EDGE) as u32;
            *e = if *e & WEAK != 0 { *e } else { 0 };
        }
    };
    // on the Cortex-M (no SIMD) a word of four 0 bytes is skipped with one test
    #[cfg(target_arch = "arm")]
    for g in edges.chunks_mut(4) {
        if zero_word(g) {
            continue;
        }
        finish(g);
    }
    #[cfg(not(target_arch = "arm"))]
    finish(edges);
    count
}

/// Samples of the half-resolution grid along a side of n pixels: every even coordinate
/// up to n (one past the frame when n is even, so that the last inner pixel n − 2 is
/// an inner sample of the half grid too).
pub const fn half_len(n: usize) -> usize {
    n / 2 + 1
}

/// Sum of the taps centred at x (possibly outside the frame) that land in [0, n).
fn weight_inside(k: &[f32; R_MAX + 1], r: usize, x: usize, n: usize) -> f32 {
    let mut s = if x < n { k[0] } else { 0.0 };
    for (d, &kd) in k.iter().enumerate().take(r + 1).skip(1) {
        if x >= d && x - d < n {
            s += kd;
        }
        if x + d < n {
            s += kd;
        }
    }
    s
}

/// Smallest frame side run at half resolution; smaller frames run at full resolution
/// whatever `decimate` says.
pub const HALF_MIN_SIDE: usize = 16;

/// Words of one scratch row region of the half-resolution path.
const fn half_rows(w: usize) -> usize {
    let a = w + 2 * R_MAX + 6;
    let b = 4 * half_len(w) + 4;
    if a > b {
        a
    } else {
        b
    }
}

/// `u32` words the half-resolution path needs: the horizontal pass (≤ 2 half frames),
/// the smoothed half frame, its magnitudes, row buffers and two histograms.
const fn half_scratch_words(w: usize, h: usize) -> usize {
    4 * half_len(w) * half_len(h) + half_rows(w) + 512
}

/// `e[j0 + (p ± d) / 2 ..]` (d even) or `o[j0 + (p ± d − 1) / 2 ..]` (d odd): the padded
/// row's samples 2j + p ± d for the outputs j0.. of the half-resolution pass, m long.
#[inline(always)]
fn taps_at<'a>(
    e: &'a [u32],
    o: &'a [u32],
    p: usize,
    d: usize,
    j0: usize,
    m: usize,
) -> (&'a [u32], &'a [u32]) {
    if d % 2 == 0 {
        (win(e, j0 + (p - d) / 2, m), win(e, j0 + (p + d) / 2, m))
    } else {
        (
            win(o, j0 + (p - d - 1) / 2, m),
            win(o, j0 + (p + d - 1) / 2, m),
        )
    }
}

/// Step 1 at half resolution: `s[..w2·h2]` gets the smoothed image at the even columns
/// of the even rows, the values [`smooth`] gives there (the same taps and border
/// renormalisation, summed in another order). The horizontal pass computes only the
/// even columns of every row into `tmp` (h·w2 words) from the even and odd samples of
/// the zero-padded row (`eo`), so every tap reads a contiguous slice; the vertical pass
/// computes only the even rows. 3/8 of the full pass's multiply-adds.
#[inline(never)]
fn smooth_half(
    img: &[u8],
    w: usize,
    h: usize,
    sigma: f32,
    s: &mut [u32],
    tmp: &mut [u32],
    eo: &mut [u32],
) {
    let (k, r) = kernel(sigma);
    let (w2, h2) = (half_len(w), half_len(h));
    let p = r + (r & 1); // even left padding: output j is padded sample 2j + p
    let len = (w + 2 * p).div_ceil(2) + 1;
    let (Some(img), Some(tmp), Some(s)) = (
        img.get(..w * h),
        tmp.get_mut(..w2 * h),
        s.get_mut(..w2 * h2),
    ) else {
        return;
    };
    let Some(eo) = eo.get_mut(..2 * len) else {
        return;
    };
    // 1 / (weight inside) of the border columns x < r (by x) and x > w − 1 − r (by w − x)
    let mut lscale = [1.0f32; R_MAX + 2];
    let mut rscale = [1.0f32; R_MAX + 2];
    for (x, c) in lscale.iter_mut().enumerate().take(r) {
        *c = 1.0 / weight_inside(&k, r, x, w);
    }
    for (d, c) in rscale.iter_mut().enumerate().take(r + 2) {
        *c = 1.0 / weight_inside(&k, r, w.saturating_sub(d), w);
    }
    let mut acc = [0.0f32; CH];
    // the padding stays zero: every row rewrites the same samples
    eo.iter_mut().for_each(|v| *v = 0);
    // border columns to renormalise: j < jl (x < r) and j ≥ jr (x + r ≥ w)
    let jl = r.div_ceil(2).min(w2);
    let jr = w.saturating_sub(r).div_ceil(2).clamp(jl, w2);
    for (src, dst) in img.chunks_exact(w).zip(tmp.chunks_exact_mut(w2)) {
        let (e, o) = eo.split_at_mut(len);
        // padded sample q = x + p: even q into e[q / 2], odd into o[q / 2] (p is even)
        let (pe, po) = (
            e.get_mut(p / 2..).unwrap_or(&mut []),
            o.get_mut(p / 2..).unwrap_or(&mut []),
        );
        let pairs = src.chunks_exact(2);
        let last = pairs.remainder().first().copied();
        let n_pairs = pairs.len();
        for ((pair, ve), vo) in pairs.zip(pe.iter_mut()).zip(po.iter_mut()) {
            if let [a, b] = *pair {
                *ve = (a as f32).to_bits();
                *vo = (b as f32).to_bits();
            }
        }
        if let (Some(a), Some(ve)) = (last, pe.get_mut(n_pairs)) {
            *ve = (a as f32).to_bits();
        }
        let (e, o): (&[u32], &[u32]) = (e, o);
        for (ci, out) in dst.chunks_mut(CH).enumerate() {
            let j0 = ci * CH;
            let m = out.len();
            let acc = &mut acc[..m];
            for (a, &c) in acc.iter_mut().zip(win(e, j0 + p / 2, m)) {
                *a = k[0] * f(c);
            }
            let mut d = 1;
            while d + 3 <= r {
                let t = |j: usize| taps_at(e, o, p, d + j, j0, m);
                let (t0, t1, t2, t3) = (t(0), t(1), t(2), t(3));
                let kd = k.get(d..d + 4).unwrap_or(&[0.0; 4]);
                taps4(acc, kd, [t0.0, t1.0, t2.0, t3.0], [t0.1, t1.1, t2.1, t3.1]);
                d += 4;
            }
            for (d, &kd) in k.iter().enumerate().take(r + 1).skip(d) {
                let (lo, hi) = taps_at(e, o, p, d, j0, m);
                for ((a, &l), &h) in acc.iter_mut().zip(lo).zip(hi) {
                    *a += kd * (f(l) + f(h));
                }
            }
            for (o, &v) in out.iter_mut().zip(acc.iter()) {
                *o = v.to_bits();
            }
        }
        // border columns renormalised as in `smooth` (even columns only, up to x = w)
        for (j, o) in dst.iter_mut().enumerate().take(jl) {
            *o = (f(*o) * lscale.get(2 * j).copied().unwrap_or(1.0)).to_bits();
        }
        for (j, o) in dst.iter_mut().enumerate().skip(jr) {
            let sc = rscale.get(w.saturating_sub(2 * j)).copied().unwrap_or(1.0);
            *o = (f(*o) * sc).to_bits();
        }
    }
    // vertical pass: even rows only, from the whole horizontal pass
    let tmp: &[u32] = tmp;
    for (i, out_row) in s.chunks_exact_mut(w2).enumerate() {
        let y = 2 * i;
        let scale = 1.0 / weight_inside(&k, r, y, h);
        for (ci, out) in out_row.chunks_mut(CH).enumerate() {
            let x0 = ci * CH;
            let m = out.len();
            let acc = &mut acc[..m];
            // the last sample of an even-sized frame lies one row outside it
            acc.iter_mut().for_each(|a| *a = 0.0);
            if y < h {
                for (a, &c) in acc.iter_mut().zip(win(tmp, y * w2 + x0, m)) {
                    *a = k[0] * f(c);
                }
            }
            let mut d0 = 1;
            if y >= r && y + r < h {
                while d0 + 3 <= r {
                    let up = |j: usize| win(tmp, (y - d0 - j) * w2 + x0, m);
                    let dn = |j: usize| win(tmp, (y + d0 + j) * w2 + x0, m);
                    let kd = k.get(d0..d0 + 4).unwrap_or(&[0.0; 4]);
                    taps4(
                        acc,
                        kd,
                        [up(0), up(1), up(2), up(3)],
                        [dn(0), dn(1), dn(2), dn(3)],
                    );
                    d0 += 4;
                }
            }
            for (d, &kd) in k.iter().enumerate().take(r + 1).skip(d0) {
                let up = (y >= d && y - d < h).then(|| win(tmp, (y - d) * w2 + x0, m));
                let dn = (y + d < h).then(|| win(tmp, (y + d) * w2 + x0, m));
                tap1(acc, kd, up, dn);
            }
            for (o, &v) in out.iter_mut().zip(acc.iter()) {
                *o = (v * scale).to_bits();
            }
        }
    }
}

/// The half grid's derivative of the cross-smoothed samples j − 3 .. j + 3 (f32 bits;
/// see [`gradient_half`]), in Sobel units: (175·(b1 − a1) − 28·(b2 − a2) + 3·(b3 − a3))
/// / 256, with the cross smoothing's 1/4.
#[inline(always)]
fn diff7(a3: u32, a2: u32, a1: u32, b1: u32, b2: u32, b3: u32) -> f32 {
    (175.0 * (f(b1) - f(a1)) - 28.0 * (f(b2) - f(a2)) + 3.0 * (f(b3) - f(a3))) * (1.0 / 1024.0)
}

/// Step 2 at half resolution: gradient magnitudes (as [`gradient`] stores them) of the
/// half frame `s` (w2·h2) into `mags`, sector bytes into `sec`, in the full-resolution
/// Sobel's units. The half frame holds the smoothed image at every second pixel; the
/// Sobel at an even pixel needs its odd neighbours, which quintic interpolation gives
/// (S(2j ± 1) from six half-resolution samples, exact for quintics), so
///
/// - the difference S(x + 1) − S(x − 1) is (175·(s[j+1] − s[j−1]) − 28·(s[j+2] − s[j−2])
///   + 3·(s[j+3] − s[j−3])) / 256,
/// - the cross smoothing [1, 2, 1] (variance ½ px²) is [1, 14, 1] / 4 over half-resolution
///   neighbours (the same variance, the same sum 4).
///
/// Against the Sobel at the same pixels, on steps at 0–45° and sub-pixel offsets
/// smoothed by σ = 3: within 0.5% wherever the magnitude is above half its peak (σ = 2:
/// 2.7%); the cubic (5-tap) difference gave 1.1% (σ = 2: 3.9%). Outside the half frame
/// samples replicate the border. `cx` (w2·h2) holds the cross-smoothed rows, `rows`
/// gx, gy and the cross-smoothed column row (3·w2); the half frame is w2 x h2.
#[inline(never)]
fn gradient_half(
    s: &[u32],
    cx: &mut [u32],
    mags: &mut [u32],
    sec: &mut [u8],
    rows: &mut [u32],
    (w2, h2): (usize, usize),
    mut hist: Option<&mut [u32]>,
) -> f32 {
    let n2 = w2 * h2;
    let (Some(s), Some(cx), Some(mags), Some(sec)) = (
        s.get(..n2),
        cx.get_mut(..n2),
        mags.get_mut(..n2),
        sec.get_mut(..n2),
    ) else {
        return 0.0;
    };
    let (gxb, rest) = rows.split_at_mut(w2.min(rows.len()));
    let (gyb, rest) = rest.split_at_mut(w2.min(rest.len()));
    let cy = rest.get_mut(..w2).unwrap_or(&mut []);
    let n = w2 - 6;
    // cross smoothing along x of every row
    for (src, dst) in s.chunks_exact(w2).zip(cx.chunks_exact_mut(w2)) {
        for ((o, &l), (&c, &r)) in dst
            .iter_mut()
            .skip(1)
            .zip(src)
            .zip(src.iter().skip(1).zip(src.iter().skip(2)))
        {
            *o = (f(l) + 14.0 * f(c) + f(r)).to_bits();
        }
        for x in [0, w2 - 1] {
            let at = |x: usize| src.get(x).map_or(0.0, |&v| f(v));
            let (l, r) = (at(x.saturating_sub(1)), at((x + 1).min(w2 - 1)));
            if let Some(o) = dst.get_mut(x) {
                *o = (l + 14.0 * at(x) + r).to_bits();
            }
        }
    }
    let cx: &[u32] = cx;
    let mut max_bits = 0u32;
    let clamp = |i: isize| i.clamp(0, h2 as isize - 1) as usize;
    for (i, (mrow, srow)) in mags
        .chunks_exact_mut(w2)
        .zip(sec.chunks_exact_mut(w2))
        .enumerate()
    {
        let ii = i as isize;
        let srow_at = |d: isize| win(s, clamp(ii + d) * w2, w2);
        let cx_at = |d: isize| win(cx, clamp(ii + d) * w2, w2);
        // cross smoothing along y of this row
        let (up, mid, dn) = (srow_at(-1), srow_at(0), srow_at(1));
        for (o, ((&u, &c), &d)) in cy.iter_mut().zip(up.iter().zip(mid).zip(dn)) {
            *o = (f(u) + 14.0 * f(c) + f(d)).to_bits();
        }
        // gy from the cross-smoothed rows i ± 1, i ± 2, i ± 3
        let (u3, u2, u1) = (cx_at(-3), cx_at(-2), cx_at(-1));
        let (d1, d2, d3) = (cx_at(1), cx_at(2), cx_at(3));
        let ups = u3.iter().zip(u2).zip(u1);
        let dns = d1.iter().zip(d2).zip(d3);
        for (g, (((&a3, &a2), &a1), ((&b1, &b2), &b3))) in gyb.iter_mut().zip(ups.zip(dns)) {
            *g = diff7(a3, a2, a1, b1, b2, b3).to_bits();
        }
        // gx from the cross-smoothed columns j ± 1, j ± 2, j ± 3
        let cyr: &[u32] = cy;
        let at = |j: usize| win(cyr, j, n);
        let lefts = at(0).iter().zip(at(1)).zip(at(2));
        let rights = at(4).iter().zip(at(5)).zip(at(6));
        for (g, (((&a3, &a2), &a1), ((&b1, &b2), &b3))) in
            gxb.iter_mut().skip(3).zip(lefts.zip(rights))
        {
            *g = diff7(a3, a2, a1, b1, b2, b3).to_bits();
        }
        for x in [0, 1, 2, w2 - 3, w2 - 2, w2 - 1] {
            let at = |d: isize| {
                let j = (x as isize + d).clamp(0, w2 as isize - 1) as usize;
                cyr.get(j).copied().unwrap_or(0)
            };
            if let Some(g) = gxb.get_mut(x) {
                *g = diff7(at(-3), at(-2), at(-1), at(1), at(2), at(3)).to_bits();
            }
        }
        magnitudes(mrow, srow, gxb, gyb, &mut max_bits, hist.as_deref_mut());
    }
    f(max_bits)
}

/// Steps 3–5 share this: the local maxima of `sec` (WEAK | direction after the
/// suppression) whose magnitude is below `low` are dropped, those from `high` become
/// STRONG; branch-free, so it vectorises.
#[inline]
fn classify(sec: &mut [u8], mags: &[u32], low: f32, high: f32) {
    // on the Cortex-M (no SIMD) four bytes that are all 0 (no local maximum: most of a
    // frame) are skipped with one word test; the bytes themselves follow the same rule
    #[cfg(target_arch = "arm")]
    for (g, mg) in sec.chunks_mut(4).zip(mags.chunks(4)) {
        if zero_word(g) {
            continue;
        }
        classify_bytes(g, mg, low, high);
    }
    #[cfg(not(target_arch = "arm"))]
    classify_bytes(sec, mags, low, high);
}

/// True when `g` is four bytes that are all 0 (one word test on the Cortex-M).
#[cfg(target_arch = "arm")]
#[inline(always)]
fn zero_word(g: &[u8]) -> bool {
    <[u8; 4]>::try_from(g).is_ok_and(|b| u32::from_ne_bytes(b) == 0)
}

#[inline(always)]
fn classify_bytes(sec: &mut [u8], mags: &[u32], low: f32, high: f32) {
    for (e, &v) in sec.iter_mut().zip(mags.iter()) {
        let m = mag_of(v);
        // "skip when m < low", as the per-pixel rule: a NaN `low` keeps every maximum
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        let keep = (*e != 0) & !(m < low);
        let state = if m >= high { STRONG } else { WEAK };
        *e = if keep { (*e & 0x3F) | state } else { 0 };
    }
}

/// The full-resolution edge map from the half-resolution one: `packed` holds, per half
/// pixel, its edge byte and (bits 8..12) its sub-pixel code from [`nms_row`]. Each edge
/// pixel (j, i) goes to (2j + dx, 2i + dy), and the pixels between it and each edge
/// neighbour E, S (and SE, SW when neither of the two pixels beside that diagonal is an
/// edge) are filled, so a chain stays 8-connected and about as dense as the
/// full-resolution Canny's (the Hough votes and band walks count pixels); filled pixels
/// take the direction of the pixel they start from. Returns the edge pixels written.
#[inline(never)]
fn upsample(packed: &[u32], w2: usize, h2: usize, edges: &mut [u8], w: usize, h: usize) -> u32 {
    edges.iter_mut().for_each(|e| *e = 0);
    let at = |k: usize| packed.get(k).copied().unwrap_or(0);
    let pos = |j: usize, i: usize, v: u32| -> (isize, isize) {
        let c = v >> 8;
        let dx = (c & 1) as isize - ((c >> 1) & 1) as isize;
        let dy = ((c >> 2) & 1) as isize - ((c >> 3) & 1) as isize;
        (2 * j as isize + dx, 2 * i as isize + dy)
    };
    // the half grid reaches one pixel past an even-sized frame: positions are kept
    // inside the full frame's border
    let (xmax, ymax) = (w as isize - 2, h as isize - 2);
    let mut set = |x: isize, y: isize, b: u8, over: bool| {
        let (x, y) = (x.clamp(1, xmax), y.clamp(1, ymax));
        if let Some(e) = edges.get_mut(y as usize * w + x as usize) {
            if over || *e == 0 {
                *e = b;
            }
        }
    };
    for i in 1..h2.saturating_sub(1) {
        let row = packed.get(i * w2..(i + 1) * w2).unwrap_or(&[]);
        for (j, &v) in row.iter().enumerate().take(w2 - 1).skip(1) {
            if v == 0 {
                continue;
            }
            let k = i * w2 + j;
            let b = (v & 0xFF) as u8;
            let (px, py) = pos(j, i, v);
            set(px, py, b, true);
            let (e, s, sw, wv) = (at(k + 1), at(k + w2), at(k + w2 - 1), at(k - 1));
            let se = at(k + w2 + 1);
            for (qj, qi, q, link) in [
                (j + 1, i, e, e != 0),
                (j, i + 1, s, s != 0),
                (j + 1, i + 1, se, se != 0 && e == 0 && s == 0),
                (j - 1, i + 1, sw, sw != 0 && wv == 0 && s == 0),
            ] {
                if !link {
                    continue;
                }
                let (qx, qy) = pos(qj, qi, q);
                let (dx, dy) = (qx - px, qy - py);
                // P + round(t·(Q − P) / steps) for t in 1..steps (steps ≤ 4)
                match dx.abs().max(dy.abs()) {
                    2 => set(px + ((dx + 1) >> 1), py + ((dy + 1) >> 1), b, false),
                    4 => {
                        for t in 1..4 {
                            set(
                                px + ((2 * t * dx + 4) >> 3),
                                py + ((2 * t * dy + 4) >> 3),
                                b,
                                false,
                            );
                        }
                    }
                    3 => {
                        for t in 1..3 {
                            let x = px + (2 * t * dx + 3).div_euclid(6);
                            set(x, py + (2 * t * dy + 3).div_euclid(6), b, false);
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    edges.iter().map(|&e| is_edge(e) as u32).sum()
}

/// [`canny`] at decimation 2 (frames of at least [`HALF_MIN_SIDE`] a side): steps 1–5
/// on the half-resolution grid, then [`upsample`].
fn canny_half(
    img: &[u8],
    w: usize,
    h: usize,
    params: &CannyParams,
    words: &mut [u32],
    edges: &mut [u8],
) -> CannyStats {
    let (w2, h2) = (half_len(w), half_len(h));
    let n2 = w2 * h2;
    let (a, rest) = words.split_at_mut((2 * n2).min(words.len()));
    let (s, rest) = rest.split_at_mut(n2.min(rest.len()));
    let (mags, rest) = rest.split_at_mut(n2.min(rest.len()));
    let (rows, hists) = rest.split_at_mut(half_rows(w).min(rest.len()));
    let (hist, hh) = hists.split_at_mut(256.min(hists.len()));
    let hh = hh.get_mut(..256).unwrap_or(&mut []);
    hist.iter_mut().for_each(|c| *c = 0);
    // 1. smooth (the horizontal pass in `a`)
    smooth_half(img, w, h, params.sigma, s, a, rows);
    // 2. gradient (the cross-smoothed rows in `a`)
    let (sec, off) = edges.split_at_mut(n2.min(edges.len()));
    let max_magnitude = gradient_half(
        s,
        a,
        mags,
        sec,
        rows,
        (w2, h2),
        params.auto.then_some(&mut *hist),
    );
    // 4. non-maximum suppression with the sub-pixel codes
    let dirs = direction_table();
    let keep = rows.get_mut(..w2).unwrap_or(&mut []);
    for i in 1..h2 - 1 {
        let m: &[u32] = mags;
        let (u, c, d) = (
            win(m, (i - 1) * w2, w2),
            win(m, i * w2, w2),
            win(m, (i + 1) * w2, w2),
        );
        let o = off.get_mut(i * w2..(i + 1) * w2).unwrap_or(&mut []);
        if let Some(sr) = sec.get_mut(i * w2..(i + 1) * w2) {
            nms_row::<true>(u, c, d, sr, keep, &dirs, o);
        }
    }
    for i in [0, h2 - 1] {
        if let Some(sr) = sec.get_mut(i * w2..(i + 1) * w2) {
            sr.iter_mut().for_each(|e| *e = 0);
        }
    }
    // 3. thresholds
    let (low, high) = if params.auto {
        let high = auto_high(mags, hist, hh, max_magnitude, params.not_edges);
        (params.ratio * high, high)
    } else {
        (params.low, params.high)
    };
    classify(sec, mags, low, high);
    // 5. hysteresis on the half grid (the stack in the smoothed frame's words)
    hysteresis_with::<true>(sec, w2, s);
    // the edge bytes and sub-pixel codes into words, then the full-resolution map
    let packed = a.get_mut(..n2).unwrap_or(&mut []);
    for ((p, &e), &o) in packed.iter_mut().zip(sec.iter()).zip(off.iter()) {
        *p = if is_edge(e) {
            e as u32 | ((o as u32) << 8)
        } else {
            0
        };
    }
    let count = upsample(packed, w2, h2, edges, w, h);
    CannyStats {
        edge_pixels: count,
        low,
        high,
        max_magnitude,
    }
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
    canny_probed(img, w, h, params, words, edges, |_| {})
}

/// The phases of a full-resolution [`canny`] run, in order, as [`canny_probed`] reports
/// them (the half grid reports none).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CannyPhase {
    /// The Gaussian smoothing is done.
    Smoothed,
    /// The gradient, its magnitudes and histogram and the non-maximum suppression.
    Gradient,
    /// The thresholds are chosen.
    Thresholds,
    /// The local maxima are classed weak or strong.
    Classified,
    /// The hysteresis is done (the map is final).
    Hysteresis,
}

/// [`canny`] with `probe` called after each phase: a profiler's hook (the Cortex-M7
/// firmware reads its instruction clock there). `canny` is this with an empty closure.
pub fn canny_probed<F: FnMut(CannyPhase)>(
    img: &[u8],
    w: usize,
    h: usize,
    params: &CannyParams,
    words: &mut [u32],
    edges: &mut [u8],
    mut probe: F,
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
    let Some(edges) = edges.get_mut(..n) else {
        return Ok(CannyStats::default());
    };
    edges.iter_mut().for_each(|e| *e = 0);
    if w < 3 || h < 3 {
        return Ok(CannyStats::default());
    }
    if params.decimate >= 2 && w >= HALF_MIN_SIDE && h >= HALF_MIN_SIDE {
        return Ok(canny_half(img, w, h, params, words, edges));
    }
    let (a, b) = words.split_at_mut(n);
    // 1. smooth
    smooth(img, w, h, sigma, a, b);
    probe(CannyPhase::Smoothed);
    // 2. gradient magnitudes (f32, in place of the smoothed image) and sector bytes
    // region b: ring, gx, gy and NMS rows (5·w words), then the gradient's
    // HIST_COPIES exponent histograms, later the thresholds' two 256-bin ones
    let (b, hists) = b.split_at_mut((5 * w).min(b.len()));
    // the exponent counts in HIST_COPIES interleaved copies where the scratch has room
    // (scratch_words allows for it), added into the first after the gradient: the same
    // counts, without each pixel's increment waiting for the one before when
    // neighbours share a bin (most do: a dark frame's zero magnitudes)
    let copies = if hists.len() >= HIST_COPIES * 256 && !cfg!(target_arch = "arm") {
        HIST_COPIES
    } else {
        1
    };
    let counts = hists.get_mut(..copies * 256).unwrap_or(&mut []);
    counts.iter_mut().for_each(|c| *c = 0);
    let max_magnitude = gradient(a, b, edges, w, h, params.auto.then_some(&mut *counts));
    let (first, more) = counts.split_at_mut(256.min(counts.len()));
    for copy in more.chunks_exact(256) {
        for (c, &v) in first.iter_mut().zip(copy) {
            *c += v;
        }
    }
    probe(CannyPhase::Gradient);
    let (hist, h2) = hists.split_at_mut(256.min(hists.len()));
    // 256 bins and, where the scratch has room (it has at any size scratch_words
    // allows for), the sinks
    let h2 = match h2.len() {
        l if l >= 256 => h2.get_mut(..l.min(256 + SINKS)).unwrap_or(&mut []),
        _ => &mut [],
    };
    let mags: &[u32] = a;
    // 3. thresholds
    let (low, high) = if params.auto {
        let high = auto_high(mags, hist, h2, max_magnitude, params.not_edges);
        (params.ratio * high, high)
    } else {
        (params.low, params.high)
    };
    probe(CannyPhase::Thresholds);
    // 4. the local maxima (non-maximum suppression ran with the gradient, row by row)
    // above `low` are kept, STRONG from `high`
    classify(edges, mags, low, high);
    probe(CannyPhase::Classified);
    // 5. hysteresis: the stack reuses the magnitudes' words (no longer needed)
    let count = hysteresis(edges, w, a);
    probe(CannyPhase::Hysteresis);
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
    fn state_bytes_marks_exactly_the_bytes_in_a_state() {
        // random words against the rule written byte by byte, for all four states
        let mut s = 12345u64;
        for _ in 0..20_000 {
            s = s
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            for state in [0u8, WEAK_REFUSED, STRONG, EDGE] {
                let mut want = 0u64;
                for (i, b) in s.to_le_bytes().iter().enumerate() {
                    if b & STATE_MASK == state {
                        want |= 0x80 << (8 * i);
                    }
                }
                assert_eq!(state_bytes(s, state), want, "{s:#018x}, state {state:#04x}");
            }
        }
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
        smooth_f32(&img, W, H, 2.5, a, b);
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

    /// The exact normalised smoothing of `img` (w×h) with the float kernel, in f64,
    /// separably (the 2-D normalised convolution factorises), into `out`.
    fn smooth_exact(img: &[u8], w: usize, h: usize, sigma: f32, out: &mut [f64]) {
        let (k, r) = kernel(sigma);
        let mut tmp = [0.0f64; W * H];
        let pass = |get: &dyn Fn(usize) -> f64, i: usize, n: usize| -> f64 {
            let (mut num, mut den) = (0.0f64, 0.0f64);
            for (d, &kd) in k.iter().enumerate().take(r + 1) {
                for j in [i.checked_sub(d), (d > 0).then_some(i + d)]
                    .into_iter()
                    .flatten()
                {
                    if j < n {
                        num += kd as f64 * get(j);
                        den += kd as f64;
                    }
                }
            }
            num / den
        };
        for y in 0..h {
            for x in 0..w {
                tmp[y * w + x] = pass(&|j| img[j * w + x] as f64, y, h);
            }
        }
        for y in 0..h {
            for x in 0..w {
                out[y * w + x] = pass(&|j| tmp[y * w + j], x, w);
            }
        }
    }

    #[test]
    fn integer_smoothing_is_within_its_proven_bound_of_the_float_reference() {
        // the bound at the default σ and frame, from the taps alone
        let b3 = smooth_error_bound(3.0, 185);
        assert!(b3 < 0.01, "σ 3 at 340x185: bound {b3}");
        let mut s = 5u32;
        let mut img = [0u8; W * H];
        for (i, v) in img.iter_mut().enumerate() {
            s = s.wrapping_mul(1103515245).wrapping_add(12345);
            // noise, and large regions at 0 and 255 (the extremes the bound assumes)
            *v = match (i % W) / 16 {
                0 => (s >> 24) as u8,
                1 => 255,
                2 => 0,
                _ => (s >> 31) as u8 * 255,
            };
        }
        for (w, h, sigma) in [
            (W, H, 3.0f32),
            (W - 1, H - 3, 2.5),
            (W, H, 4.9),
            (W, H, 1.0),
            (W, H, 0.3),
            (10, 30, 3.0),
            (30, 10, 3.0),
            (5, 30, 3.0),
            (W, 4, 2.0),
        ] {
            let img = &img[..w * h];
            let mut words = [0u32; scratch_words(W, H)];
            let (a, b) = words.split_at_mut(w * h);
            smooth(img, w, h, sigma, a, b);
            let mut want = [0.0f64; W * H];
            smooth_exact(img, w, h, sigma, &mut want);
            let bound = smooth_error_bound(sigma, h);
            let mut worst = 0.0f64;
            for (&g, &e) in a.iter().zip(want.iter()) {
                worst = worst.max((f32::from_bits(g) as f64 - e).abs());
            }
            assert!(
                worst <= bound,
                "{w}x{h} σ {sigma}: error {worst} above the bound {bound}"
            );
            // and the bound is not vacuous
            assert!(bound < 0.02, "{w}x{h} σ {sigma}: bound {bound}");
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn sse2_vertical_pass_equals_the_portable_one() {
        // the Cortex-M7 runs `vertical_rows`, the host `vertical_sse2`: the same sums
        let mut s = 9u32;
        let mut img = [0u8; W * H];
        for (i, v) in img.iter_mut().enumerate() {
            s = s.wrapping_mul(1103515245).wrapping_add(12345);
            *v = if i % 7 == 0 { 255 } else { (s >> 24) as u8 };
        }
        for (w, h, sigma) in [
            (W, H, 3.0f32),
            (W - 3, H - 5, 2.5),
            (9, H, 4.9),
            (17, H, 4.9),
            (W, 7, 1.0),
        ] {
            // `smooth` takes the vector pass from one block's width on
            if w < LANES {
                continue;
            }
            let img = &img[..w * h];
            let (k, r) = kernel(sigma);
            let sv = qbits(&k, r, h);
            let mut ktab = [0i16; (R_MAX + 1) * (R_MAX + 1)];
            for (e, t) in ktab.chunks_exact_mut(R_MAX + 1).enumerate().take(r + 1) {
                let q = if e < r {
                    qtaps(&k, r, sv, e, h)
                } else {
                    qtaps(&k, r, sv, r, 2 * r + 1)
                };
                t.copy_from_slice(&q16(&q));
            }
            let vs = 1.0 / (1u32 << sv) as f32;
            let mut want = [0u32; W * H];
            vertical_rows(img, w, h, r, &ktab, vs, &mut want[..w * h]);
            let mut got = [0u32; W * H];
            let g = &mut got[..w * h];
            let mut strip = [0i16; (H + 2 * R_MAX) * LANES];
            match r.div_ceil(4) {
                0 | 1 => vertical_sse2::<4>(img, w, h, r, &ktab, vs, g, &mut strip),
                2 => vertical_sse2::<8>(img, w, h, r, &ktab, vs, g, &mut strip),
                3 => vertical_sse2::<12>(img, w, h, r, &ktab, vs, g, &mut strip),
                4 => vertical_sse2::<16>(img, w, h, r, &ktab, vs, g, &mut strip),
                _ => vertical_sse2::<20>(img, w, h, r, &ktab, vs, g, &mut strip),
            }
            let diff = got[..w * h]
                .iter()
                .zip(&want[..w * h])
                .position(|(a, b)| a != b);
            assert_eq!(diff, None, "{w}x{h} σ {sigma}: first difference");
            assert!(want[..w * h].iter().all(|&v| f32::from_bits(v) > 0.0));
        }
    }

    #[test]
    fn smoothing_keeps_a_flat_frame_narrower_than_the_kernel_flat() {
        // 10 px wide, r = 12: every column is a border column on both sides and must
        // be renormalised once, not twice
        const WW: usize = 10;
        let img = [90u8; WW * 30];
        let mut words = [0u32; scratch_words(WW, 30)];
        let (a, b) = words.split_at_mut(WW * 30);
        smooth(&img, WW, 30, 3.0, a, b);
        for &v in a.iter() {
            assert!(
                math::abs(f32::from_bits(v) - 90.0) < 1e-3,
                "{}",
                f32::from_bits(v)
            );
        }
    }

    #[test]
    fn smoothing_a_smooth_ramp_is_within_a_hundredth_of_exact() {
        // a symmetric, normalised kernel reproduces a linear ramp away from the borders
        let mut img = [0u8; W * H];
        for y in 0..H {
            for x in 0..W {
                img[y * W + x] = (40 + 2 * x + y) as u8;
            }
        }
        let mut words = [0u32; scratch_words(W, H)];
        let (a, b) = words.split_at_mut(W * H);
        smooth(&img, W, H, 3.0, a, b);
        for y in 12..H - 12 {
            for x in 12..W - 12 {
                let got = f32::from_bits(a[y * W + x]);
                let want = img[y * W + x] as f32;
                assert!(math::abs(got - want) < 0.01, "({x},{y}) {got} vs {want}");
            }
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
        let mut peaks = [0.0f32; 2];
        for (dec, peak) in [1u8, 2].into_iter().zip(peaks.iter_mut()) {
            let (e, s) = run(&img, &abs_p(2.0, 8.0).with_decimate(dec));
            // full resolution: every inner row; half: the inner rows of the half grid
            // (full rows 2 ..= 2·(half_len(H) − 2), at most H − 2) and the rows filled
            // between them
            let last = (2 * (half_len(H) - 2)).min(H - 2);
            let rows = if dec == 1 { 1..H - 1 } else { 2..last + 1 };
            for y in 0..H {
                let cols: usize = (0..W).filter(|&x| is_edge(e[y * W + x])).count();
                assert_eq!(cols, rows.contains(&y) as usize, "decimate {dec} row {y}");
            }
            for y in rows.clone() {
                assert!(is_edge(e[y * W + 30]));
                let d = direction(e[y * W + 30]);
                assert!(d == 0 || d == 63, "direction bin {d}");
            }
            assert_eq!(s.edge_pixels as usize, rows.len());
            // the peak magnitude is 8c / (σ√(2π)) for a step of contrast c (≈ 0.5 px
            // discretisation)
            let want = 8.0 * 40.0 / (2.0 * math::sqrt(core::f32::consts::TAU));
            assert!(
                math::abs(s.max_magnitude - want) < 0.1 * want,
                "{}",
                s.max_magnitude
            );
            *peak = s.max_magnitude;
        }
        // the half grid's derivative is in the Sobel's units: within 3% at σ = 2,
        // 1% at σ = 3
        assert!(
            math::abs(peaks[1] / peaks[0] - 1.0) < 0.03,
            "full {} half {}",
            peaks[0],
            peaks[1]
        );
        let p3 = CannyParams::absolute(3.0, 2.0, 8.0);
        let full = run(&img, &p3.with_decimate(1)).1.max_magnitude;
        let half = run(&img, &p3.with_decimate(2)).1.max_magnitude;
        assert!(math::abs(half / full - 1.0) < 0.01, "σ 3: {full} {half}");
    }

    #[test]
    fn half_grid_smoothing_equals_the_full_smoothing_at_its_samples() {
        // even and odd sides: the half grid's last sample is one past an even side,
        // where the renormalised kernel extends the frame
        let mut s = 3u32;
        let mut img = [0u8; W * H];
        for v in img.iter_mut() {
            s = s.wrapping_mul(1103515245).wrapping_add(12345);
            *v = (s >> 23) as u8;
        }
        for (w, h, sigma) in [(W, H, 3.0f32), (W - 1, H - 1, 3.0), (W, H - 3, 2.5)] {
            let img = &img[..w * h];
            let mut full = [0u32; scratch_words(W, H)];
            let (a, b) = full.split_at_mut(w * h);
            smooth_f32(img, w, h, sigma, a, b);
            let (w2, h2) = (half_len(w), half_len(h));
            let mut words = [0u32; scratch_words(W, H)];
            let (tmp, rest) = words.split_at_mut(2 * w2 * h2);
            let (sm, eo) = rest.split_at_mut(w2 * h2);
            smooth_half(img, w, h, sigma, sm, tmp, eo);
            for i in 0..h2 {
                for j in 0..w2 {
                    let got = f32::from_bits(sm[i * w2 + j]);
                    let (x, y) = (2 * j, 2 * i);
                    if x < w && y < h {
                        let want = f32::from_bits(a[y * w + x]);
                        assert!(
                            math::abs(got - want) < 1e-3,
                            "{w}x{h} ({x},{y}) {got} vs {want}"
                        );
                    } else {
                        // outside: between the values of the frame
                        assert!((0.0..=255.0).contains(&got), "{w}x{h} ({x},{y}) {got}");
                    }
                }
            }
        }
    }

    #[test]
    fn half_grid_edges_follow_the_full_resolution_ones_within_a_pixel() {
        // oblique steps and a disc on a noisy background, σ = 3, fixed thresholds
        let mut img = [0u8; W * H];
        let mut s = 11u32;
        for y in 0..H {
            for x in 0..W {
                s = s.wrapping_mul(1103515245).wrapping_add(12345);
                let (xf, yf) = (x as f32, y as f32);
                let mut v = 40.0 + (s >> 28) as f32;
                if xf * 0.8 - yf * 0.5 > 12.0 {
                    v += 30.0;
                }
                if (xf - 18.0) * (xf - 18.0) + (yf - 30.0) * (yf - 30.0) < 100.0 {
                    v += 25.0;
                }
                img[y * W + x] = v as u8;
            }
        }
        let p = CannyParams::absolute(3.0, 2.0, 6.0);
        let (full, _) = run(&img, &p.with_decimate(1));
        let (half, st) = run(&img, &p.with_decimate(2));
        let near = |m: &[u8; W * H], x: usize, y: usize| {
            (y.saturating_sub(1)..=(y + 1).min(H - 1)).any(|yy| {
                (x.saturating_sub(1)..=(x + 1).min(W - 1)).any(|xx| is_edge(m[yy * W + xx]))
            })
        };
        let mut count = [(0usize, 0usize); 2];
        for y in 0..H {
            for x in 0..W {
                for (k, (a, b)) in [(&full, &half), (&half, &full)].into_iter().enumerate() {
                    if is_edge(a[y * W + x]) {
                        count[k].1 += 1;
                        count[k].0 += near(b, x, y) as usize;
                    }
                }
                let e = half[y * W + x];
                // every byte is 0 or an edge with its direction; none on the border
                assert!(e == 0 || is_edge(e), "({x},{y}) {e:#x}");
                if x == 0 || y == 0 || x == W - 1 || y == H - 1 {
                    assert_eq!(e, 0, "border ({x},{y})");
                }
            }
        }
        assert_eq!(st.edge_pixels as usize, count[1].1);
        for (hit, total) in count {
            assert!(total > 60, "{count:?}");
            assert!(hit as f32 >= 0.95 * total as f32, "{count:?}");
        }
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
        assert_eq!(e[WW + 6], WEAK_REFUSED, "a weak chain alone is no edge");
        assert_eq!(e[2 * WW + 6], WEAK_REFUSED);
        assert!(!is_edge(e[WW + 6]));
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
    fn scalar_gradient_row_matches_the_vector_row() {
        // random smoothed rows (flat stretches included, so zero and tiny gradients
        // occur), with and without the histogram: the same words, bytes, maximum and
        // counts
        const WW: usize = 41;
        let mut s = 4242u32;
        let mut rnd = || {
            s = s.wrapping_mul(1103515245).wrapping_add(12345);
            s >> 8
        };
        for i in 0..400 {
            let mut r = [[0u32; WW]; 3];
            for row in r.iter_mut() {
                let mut v = (rnd() % 200) as f32;
                for x in row.iter_mut() {
                    if rnd() % 3 != 0 {
                        v += (rnd() % 64) as f32 / 8.0 - 4.0 + (rnd() % 7) as f32 * 1e-4;
                    }
                    *x = v.to_bits();
                }
            }
            let rows = (&r[0][..], &r[1][..], &r[2][..]);
            let (mut gx, mut gy) = ([0u32; WW], [0u32; WW]);
            let (mut o1, mut o2) = ([0u32; WW], [0u32; WW]);
            let (mut s1, mut s2) = ([0u8; WW], [0u8; WW]);
            let (mut m1, mut m2) = (i as u32, i as u32);
            let (mut h1, mut h2) = ([0u32; 256], [0u32; 256]);
            let with = i % 2 == 0;
            gradient_row(
                rows,
                &mut gx,
                &mut gy,
                &mut o1,
                &mut s1,
                &mut m1,
                with.then_some(&mut h1[..]),
            );
            gradient_row_scalar(rows, &mut o2, &mut s2, &mut m2, with.then_some(&mut h2[..]));
            assert_eq!((o1, s1, m1), (o2, s2, m2));
            assert_eq!(h1, h2);
        }
    }

    #[test]
    fn scalar_suppression_matches_the_vector_row_at_near_ties() {
        // magnitudes within a few ulps of each other (and of m·(1 + 2⁻²⁰), the scalar
        // row's early-reject bar): the interpolation's rounding decides, and both rows
        // must decide alike
        const WW: usize = 29;
        let dirs = direction_table();
        let mut s = 777u32;
        let mut rnd = || {
            s = s.wrapping_mul(1103515245).wrapping_add(12345);
            s >> 8
        };
        for _ in 0..3000 {
            let base = 1.0 + (rnd() % 1000) as f32 * 0.37;
            let mut m = [0u32; 3 * WW];
            for v in m.iter_mut() {
                let k = (rnd() % 48) as i32 - 24;
                // steps of 2^WBITS in the bits: the weight bits stay free
                let bits = (base.to_bits() as i32 + k * 2 * (WMASK as i32 + 1)) as u32;
                let mag = if rnd() % 16 == 0 { 0 } else { bits };
                *v = (mag & !WMASK) | (rnd() & WMASK);
            }
            let mut sec = [0u8; WW];
            for b in sec.iter_mut() {
                *b = rnd() as u8;
            }
            let (mut a, mut b) = (sec, sec);
            let mut keep = [0u32; WW];
            nms_row::<false>(
                &m[..WW],
                &m[WW..2 * WW],
                &m[2 * WW..],
                &mut a,
                &mut keep,
                &dirs,
                &mut [],
            );
            nms_row_scalar(&m[..WW], &m[WW..2 * WW], &m[2 * WW..], &mut b, &dirs);
            assert_eq!(a, b);
        }
    }

    #[test]
    fn row_suppression_matches_the_per_pixel_rule() {
        // random magnitudes (with weights) and sectors, ties included: the branch-free
        // row kernel against skimage's rule written per pixel with index offsets
        const WW: usize = 37;
        let dirs = direction_table();
        let mut s = 12345u32;
        let mut rnd = || {
            s = s.wrapping_mul(1103515245).wrapping_add(12345);
            s >> 8
        };
        for _ in 0..200 {
            let mut m = [0u32; 3 * WW];
            for v in m.iter_mut() {
                // few distinct magnitudes so ties occur; zero sometimes
                let mag = (rnd() % 6) as f32 * 0.75;
                *v = (mag.to_bits() & !WMASK) | (rnd() & WMASK);
            }
            let mut sec = [0u8; WW];
            for b in sec.iter_mut() {
                *b = rnd() as u8;
            }
            let mut got = sec;
            let mut keep = [0u32; WW];
            nms_row::<false>(
                &m[..WW],
                &m[WW..2 * WW],
                &m[2 * WW..],
                &mut got,
                &mut keep,
                &dirs,
                &mut [],
            );
            // the sub-pixel variant keeps the same pixels, with codes only on them
            let mut got_sub = sec;
            let mut off = [0xFFu8; WW];
            nms_row::<true>(
                &m[..WW],
                &m[WW..2 * WW],
                &m[2 * WW..],
                &mut got_sub,
                &mut keep,
                &dirs,
                &mut off,
            );
            assert_eq!(got, got_sub);
            let mut got_scalar = sec;
            nms_row_scalar(
                &m[..WW],
                &m[WW..2 * WW],
                &m[2 * WW..],
                &mut got_scalar,
                &dirs,
            );
            assert_eq!(got, got_scalar, "the Cortex-M row against the vector row");
            for (&g, &o) in got.iter().zip(&off) {
                assert!(o & 0xF0 == 0 && (g != 0 || o == 0), "code {o:#x} on {g:#x}");
                assert!(o & 3 != 3 && o & 12 != 12, "both signs in {o:#x}");
            }
            let offs: [(usize, usize); 4] = [
                (1, 1usize.wrapping_sub(WW)),
                (WW, WW - 1),
                (1, WW + 1),
                (WW, WW + 1),
            ];
            let at = |i: usize| mag_of(m[i]);
            for x in 0..WW {
                let want = if x == 0 || x == WW - 1 {
                    0
                } else {
                    let i = WW + x;
                    let v = m[i];
                    let mm = mag_of(v);
                    let wgt = (v & WMASK) as f32 * (1.0 / WMAX);
                    let (o1, o2) = offs[(sec[x] >> 6) as usize];
                    let cp = at(i.wrapping_add(o2)) * wgt + at(i + o1) * (1.0 - wgt);
                    let cm = at(i.wrapping_sub(o2)) * wgt + at(i - o1) * (1.0 - wgt);
                    if mm > 0.0 && cp <= mm && cm <= mm {
                        WEAK | dirs[sec[x] as usize]
                    } else {
                        0
                    }
                };
                assert_eq!(got[x], want, "x {x} sector {:#x}", sec[x]);
            }
        }
    }

    #[test]
    fn direction_bins_cover_half_circle() {
        let t = direction_table();
        let dir = |gx: f32, gy: f32| {
            let (b, q) = sector(gx, gy);
            t[(b | (q >> (WBITS - 6)) as u8) as usize]
        };
        assert_eq!(dir(1.0, 0.0), 0);
        assert_eq!(dir(-1.0, 0.0), 0);
        assert_eq!(dir(0.0, 1.0), 32);
        assert_eq!(dir(0.0, -1.0), 32);
        assert_eq!(dir(1.0, 1.0), 16);
        assert_eq!(dir(-1.0, 1.0), 48);
        assert_eq!(dir(1.0, -1.0), 48);
        for k in 0..720 {
            let a = k as f32 * core::f32::consts::PI / 360.0;
            let (s, c) = math::sin_cos(a);
            let want = math::rem_euclid(math::round(a * 64.0 / core::f32::consts::PI), 64.0);
            let got = dir(c, s) as f32;
            let diff = math::abs(got - want);
            assert!(
                diff <= 1.0 || math::abs(diff - 64.0) <= 1.0,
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
