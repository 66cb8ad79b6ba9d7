//! The frame pair as a Gaussian pyramid, two 16-bit pixels per scratch word.
//!
//! Level 0 is the working frame smoothed with the thesis's Gaussian (Algorithm 1 step 1);
//! level k+1 is level k filtered with the 5-tap binomial [1 4 6 4 1]/16 in both
//! directions and sampled at even pixels, so level-k pixel (i, j) sits at level-0
//! coordinate 2^k·(i, j).
//!
//! **Word layout.** Bits 0–15 hold the previous frame, bits 16–31 the current one. In
//! each half, bits 0–14 are the smoothed value in 8.7 fixed point (0..=32640, i.e. gray
//! levels times 128) and bit 15 is the *taint* flag: some pixel within the filter's
//! reach (plus one for the derivative kernel) was at or above the saturation level, so
//! the smoothed value and its derivatives are not trustworthy. Taint propagates up the
//! pyramid as the OR over the binomial's support.
//!
//! **Cost.** Level 0: a vertical then a horizontal pass of `2r+1` taps (r = ⌈3σ⌉) over
//! both frames in integer arithmetic, plus, only on rows near a saturated pixel, an OR
//! pass for the taint. Each coarser level costs a quarter of the one before.

/// Most pyramid levels the scratch layout holds.
pub const LEVELS_MAX: usize = 5;
/// Largest Gaussian radius (σ ≤ 2 gives ⌈3σ⌉ ≤ 6).
pub const RADIUS_MAX: usize = 6;
/// Rows of frame width reserved after the planes for per-pass row buffers.
pub const RING_ROWS: usize = 6;

/// Mask of a 15-bit value in one half-word.
pub const VALUE_MASK: u32 = 0x7FFF;
/// The taint flag of one half-word.
pub const TAINT: u32 = 0x8000;
/// Gray levels per fixed-point unit.
pub const UNIT: f32 = 1.0 / 128.0;

/// Where each level lives in the scratch words.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Width and height of each level (level 0 = the frame).
    pub dims: [(usize, usize); LEVELS_MAX],
    /// Offset of each level's plane in words.
    pub offset: [usize; LEVELS_MAX],
    /// Offset of the row buffers.
    pub ring: usize,
    /// Words in total.
    pub total: usize,
}

impl Layout {
    /// The layout for a `w`×`h` frame.
    pub const fn new(w: usize, h: usize) -> Self {
        let mut dims = [(0usize, 0usize); LEVELS_MAX];
        let mut offset = [0usize; LEVELS_MAX];
        let (mut lw, mut lh) = (w, h);
        let mut off = 0;
        let mut k = 0;
        while k < LEVELS_MAX {
            dims[k] = (lw, lh);
            offset[k] = off;
            off += lw * lh;
            lw = lw.div_ceil(2);
            lh = lh.div_ceil(2);
            k += 1;
        }
        Self {
            dims,
            offset,
            ring: off,
            total: off + RING_ROWS * w,
        }
    }
}

/// Integer Gaussian taps summing to 256, `2·radius + 1` of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kernel {
    /// Taps, index `radius` is the centre; unused entries are zero.
    pub taps: [u32; 2 * RADIUS_MAX + 1],
    /// Radius r (taps −r..=r).
    pub radius: usize,
}

impl Kernel {
    /// A sampled Gaussian of standard deviation `sigma` px, radius ⌈3σ⌉ (at most
    /// [`RADIUS_MAX`]), rounded to integers that sum to exactly 256 (the centre tap takes
    /// the rounding remainder).
    pub fn gaussian(sigma: f32) -> Self {
        let sigma = crate::math::clamp(sigma, 0.1, RADIUS_MAX as f32 / 3.0);
        let radius = (crate::math::ceil(3.0 * sigma) as usize).clamp(1, RADIUS_MAX);
        let mut g = [0f32; RADIUS_MAX + 1];
        let mut total = 0.0;
        for (i, v) in g.iter_mut().enumerate().take(radius + 1) {
            let x = i as f32;
            *v = crate::math::exp(-0.5 * x * x / (sigma * sigma));
            total += if i == 0 { *v } else { 2.0 * *v };
        }
        let mut taps = [0u32; 2 * RADIUS_MAX + 1];
        let mut side = 0u32;
        for i in 1..=radius {
            let t = crate::math::round(256.0 * g[i] / total) as u32;
            taps[radius + i] = t;
            taps[radius - i] = t;
            side += 2 * t;
        }
        taps[radius] = 256u32.saturating_sub(side);
        Self { taps, radius }
    }
}

#[inline]
fn clamp_index(i: isize, n: usize) -> usize {
    i.clamp(0, n as isize - 1) as usize
}

/// Smooths `prev` and `cur` (`w`×`h`, row-major) with `kernel` into the level-0 plane.
///
/// `tmp` needs `4·w` words, `flags` `2·w + 2·h` bytes. `saturation`: raw values at or
/// above it taint their neighbourhood (`None`: no taint).
#[allow(clippy::too_many_arguments)]
pub fn smooth_level0(
    prev: &[u8],
    cur: &[u8],
    w: usize,
    h: usize,
    kernel: &Kernel,
    saturation: Option<u8>,
    plane: &mut [u32],
    tmp: &mut [u32],
    flags: &mut [u8],
) {
    let r = kernel.radius;
    let taps = &kernel.taps[..2 * r + 1];
    let (vp, rest) = tmp.split_at_mut(w);
    let (vc, rest) = rest.split_at_mut(w);
    let (hp, rest) = rest.split_at_mut(w);
    let hc = &mut rest[..w];
    let (row_sat, rest) = flags.split_at_mut(2 * h);
    let (fp, rest) = rest.split_at_mut(w);
    let fc = &mut rest[..w];
    // Which rows hold a saturated pixel (most hold none, and their taint pass is skipped).
    if let Some(s) = saturation {
        for y in 0..h {
            let a = &prev[y * w..(y + 1) * w];
            let b = &cur[y * w..(y + 1) * w];
            row_sat[2 * y] = (a.iter().fold(0u8, |m, &v| m.max(v)) >= s) as u8;
            row_sat[2 * y + 1] = (b.iter().fold(0u8, |m, &v| m.max(v)) >= s) as u8;
        }
    }
    let reach = r as isize + 1;
    for y in 0..h {
        // 1. vertical pass: u8 × taps summing to 256 fits u16 exactly
        vp.fill(0);
        vc.fill(0);
        for (k, &t) in taps.iter().enumerate() {
            let yy = clamp_index(y as isize + k as isize - r as isize, h);
            let a = &prev[yy * w..(yy + 1) * w];
            let b = &cur[yy * w..(yy + 1) * w];
            for ((o, &p), (q, &c)) in vp.iter_mut().zip(a).zip(vc.iter_mut().zip(b)) {
                *o += t * p as u32;
                *q += t * c as u32;
            }
        }
        // 2. horizontal pass, interior without clamping, borders clamped
        hp.fill(0);
        hc.fill(0);
        if w > 2 * r {
            let n = w - 2 * r;
            for (k, &t) in taps.iter().enumerate() {
                for ((o, &p), (q, &c)) in hp[r..r + n]
                    .iter_mut()
                    .zip(&vp[k..k + n])
                    .zip(hc[r..r + n].iter_mut().zip(&vc[k..k + n]))
                {
                    *o += t * p;
                    *q += t * c;
                }
            }
        }
        for x in (0..w).filter(|&x| x < r || x + r >= w) {
            let (mut a, mut b) = (0, 0);
            for (k, &t) in taps.iter().enumerate() {
                let xx = clamp_index(x as isize + k as isize - r as isize, w);
                a += t * vp[xx];
                b += t * vc[xx];
            }
            hp[x] = a;
            hc[x] = b;
        }
        // 3. taint: OR of saturated raw pixels within `reach` rows and columns
        let mut any = false;
        if let Some(s) = saturation {
            let y0 = (y as isize - reach).max(0) as usize;
            let y1 = (y + reach as usize).min(h - 1);
            let (mut sp, mut sc) = (false, false);
            for yy in y0..=y1 {
                sp |= row_sat[2 * yy] != 0;
                sc |= row_sat[2 * yy + 1] != 0;
            }
            if sp || sc {
                any = true;
                fp.fill(0);
                fc.fill(0);
                for yy in y0..=y1 {
                    let a = &prev[yy * w..(yy + 1) * w];
                    let b = &cur[yy * w..(yy + 1) * w];
                    for ((f, &p), (g, &c)) in fp.iter_mut().zip(a).zip(fc.iter_mut().zip(b)) {
                        *f |= (p >= s) as u8;
                        *g |= (c >= s) as u8;
                    }
                }
                dilate_row(fp, reach as usize, vp);
                dilate_row(fc, reach as usize, vc);
            }
        }
        // 4. pack: 16 fractional bits → 7, round half up
        let out = &mut plane[y * w..(y + 1) * w];
        for ((o, &a), &b) in out.iter_mut().zip(hp.iter()).zip(hc.iter()) {
            *o = ((a + 256) >> 9) | (((b + 256) >> 9) << 16);
        }
        if any {
            for ((o, &f), &g) in out.iter_mut().zip(fp.iter()).zip(fc.iter()) {
                *o |= (f as u32) << 15 | (g as u32) << 31;
            }
        }
    }
}

/// Horizontal OR-dilation of a 0/1 row by `reach` pixels, in place (`tmp`: w words).
fn dilate_row(row: &mut [u8], reach: usize, tmp: &mut [u32]) {
    let w = row.len();
    // prefix count of set pixels: a window holds a set pixel when its count grows
    let mut c = 0u32;
    for (t, &v) in tmp.iter_mut().zip(row.iter()) {
        c += v as u32;
        *t = c;
    }
    for x in 0..w {
        let hi = tmp[(x + reach).min(w - 1)];
        let lo = if x > reach { tmp[x - reach - 1] } else { 0 };
        row[x] = (hi > lo) as u8;
    }
}

/// Level k → level k+1: binomial [1 4 6 4 1]/16 both ways, even pixels kept, taint ORed
/// over the 5×5 support. `tmp` needs `2·sw` words.
pub fn reduce(src: &[u32], sw: usize, sh: usize, dst: &mut [u32], tmp: &mut [u32]) {
    const B: [u32; 5] = [1, 4, 6, 4, 1];
    let dw = sw.div_ceil(2);
    let dh = sh.div_ceil(2);
    let (vp, rest) = tmp.split_at_mut(sw);
    let vc = &mut rest[..sw];
    for j in 0..dh {
        vp.fill(0);
        vc.fill(0);
        for (k, &t) in B.iter().enumerate() {
            let yy = clamp_index(2 * j as isize + k as isize - 2, sh);
            let row = &src[yy * sw..(yy + 1) * sw];
            for ((p, c), &s) in vp.iter_mut().zip(vc.iter_mut()).zip(row) {
                // values ≤ 16·32767 < 2^20; the taint rides in bit 31
                *p = (*p + t * (s & VALUE_MASK)) | (s & TAINT) << 16;
                *c = (*c + t * ((s >> 16) & VALUE_MASK)) | ((s >> 16) & TAINT) << 16;
            }
        }
        let out = &mut dst[j * dw..(j + 1) * dw];
        for (i, o) in out.iter_mut().enumerate() {
            let (mut a, mut b, mut ta, mut tb) = (0u32, 0u32, 0u32, 0u32);
            for (k, &t) in B.iter().enumerate() {
                let xx = clamp_index(2 * i as isize + k as isize - 2, sw);
                let (p, c) = (vp[xx], vc[xx]);
                a += t * (p & 0x7FFF_FFFF);
                b += t * (c & 0x7FFF_FFFF);
                ta |= p >> 31;
                tb |= c >> 31;
            }
            *o = ((a + 128) >> 8) | ta << 15 | ((b + 128) >> 8) << 16 | tb << 31;
        }
    }
}
