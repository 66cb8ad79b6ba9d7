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
//! **Cost.** Level 0: a vertical then a horizontal pass of `2r+1` taps (r = ⌈2σ⌉) over
//! both frames in integer arithmetic (≈ 1.7 M instructions at 340x185), plus the taint:
//! each raw row holding a saturated pixel is dilated once and ORed into the 16-column
//! spans of the plane rows it reaches (it used to be redone for every plane row near
//! one: 1.9 M instructions on `tex_snow_rot5`, now 0.6 M). Each coarser level costs a
//! quarter of the one before.

use super::bytes;

/// Most pyramid levels the scratch layout holds.
pub const LEVELS_MAX: usize = 5;
/// Largest Gaussian radius (σ ≤ 2 gives ⌈2σ⌉ ≤ 4; up to 6 allowed).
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
    /// Offset of the finest level's block selection (`select`).
    pub blocks: usize,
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
        let blocks = off + RING_ROWS * w;
        Self {
            dims,
            offset,
            ring: off,
            blocks,
            // level 0's blocks, then level 1's
            total: blocks + super::select::words(w, h) + super::select::words(dims[1].0, dims[1].1),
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
    /// A sampled Gaussian of standard deviation `sigma` px, radius ⌈2σ⌉ (at most
    /// [`RADIUS_MAX`]), rounded to integers that sum to exactly 256 (the centre tap takes
    /// the rounding remainder).
    pub fn gaussian(sigma: f32) -> Self {
        let sigma = crate::math::clamp(sigma, 0.5, RADIUS_MAX as f32 / 2.0);
        let radius = (crate::math::ceil(2.0 * sigma) as usize).clamp(1, RADIUS_MAX);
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

/// Columns per block of the level-0 smoothing (its row buffers live on the stack:
/// 2 × (256 + 2·6) u16, about 1 KiB).
const BLOCK: usize = 256;
/// SIMD chunk: the kernels work on `[_; CHUNK]` arrays so the compiler needs no bounds
/// checks and keeps the accumulators in registers.
const CHUNK: usize = 16;

/// Smooths `prev` and `cur` (`w`×`h`, row-major) with `kernel` into the level-0 plane.
///
/// `flags` needs `4·w + 2·h` bytes (`tmp` is unused). `saturation`: raw values at or
/// above it taint their neighbourhood (`None`: no taint).
///
/// Arithmetic: the vertical pass sums u8 × taps (Σ = 256) exactly in u16, folding the
/// symmetric taps ((a + b)·t); it is halved with rounding to 8.7 fixed point; the
/// horizontal pass sums the high halves of folded u16 × (tap · 256), i.e.
/// ⌊(v₋ₖ + vₖ)·t/256⌋ per symmetric tap pair (the sum of two halved values fits u16),
/// which truncates by less than r + 1 units of 1/128 gray level in all (a
/// uniform bias under 0.05 gray levels that the differences Gt and the derivatives do
/// not see). The tests' `naive_smooth` is the exact reference.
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
    halves: Halves,
) {
    let b = halves == Halves::Both;
    match kernel.radius {
        1 => smooth_r::<1>(prev, cur, w, h, kernel, saturation, plane, tmp, flags, b),
        2 => smooth_r::<2>(prev, cur, w, h, kernel, saturation, plane, tmp, flags, b),
        3 => smooth_r::<3>(prev, cur, w, h, kernel, saturation, plane, tmp, flags, b),
        4 => smooth_r::<4>(prev, cur, w, h, kernel, saturation, plane, tmp, flags, b),
        5 => smooth_r::<5>(prev, cur, w, h, kernel, saturation, plane, tmp, flags, b),
        _ => smooth_r::<6>(prev, cur, w, h, kernel, saturation, plane, tmp, flags, b),
    }
}

/// Which halves of the plane words a pyramid builder computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Halves {
    /// Both frames.
    Both,
    /// The current frame only: the previous frame's halves are already in the plane
    /// (copied from the pyramid cache) and are left as they are, taint included.
    CurrentOnly,
}

/// One image's vertical pass for output columns `lo..hi` of row `y` into `out[..]`
/// (value · 128, exact before the final halving).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn vertical<const R: usize>(
    img: &[u8],
    w: usize,
    h: usize,
    y: usize,
    lo: usize,
    span: usize,
    vt: &[u16; RADIUS_MAX + 1],
    out: &mut [u16],
) {
    // the Cortex-M7 has no vector unit: two pixels per 32-bit word instead
    #[cfg(target_arch = "arm")]
    {
        vertical_pairs::<R>(img, w, h, y, lo, span, vt, out);
    }
    #[cfg(not(target_arch = "arm"))]
    vertical_lanes::<R>(img, w, h, y, lo, span, vt, out);
}

/// The rows of [`vertical`]'s taps for output row `y`, columns `lo..lo + span`:
/// `ups[k]` and `dns[k]` are rows y − k and y + k (clamped), `ups[0]` = `dns[0]` row y.
#[inline(always)]
fn tap_rows<const R: usize>(
    img: &[u8],
    w: usize,
    h: usize,
    y: usize,
    lo: usize,
    span: usize,
) -> ([&[u8]; RADIUS_MAX + 1], [&[u8]; RADIUS_MAX + 1]) {
    let row = |k: isize| {
        let yy = clamp_index(y as isize + k, h);
        &img[yy * w + lo..yy * w + lo + span]
    };
    let centre = row(0);
    let mut ups: [&[u8]; RADIUS_MAX + 1] = [centre; RADIUS_MAX + 1];
    let mut dns: [&[u8]; RADIUS_MAX + 1] = [centre; RADIUS_MAX + 1];
    for k in 1..=R {
        ups[k] = row(-(k as isize));
        dns[k] = row(k as isize);
    }
    (ups, dns)
}

/// One output pixel `i` of [`vertical`] from its tap rows, in scalar u16 arithmetic.
#[inline(always)]
fn vertical_at<const R: usize>(
    ups: &[&[u8]; RADIUS_MAX + 1],
    dns: &[&[u8]; RADIUS_MAX + 1],
    vt: &[u16; RADIUS_MAX + 1],
    i: usize,
) -> u16 {
    let mut a = vt[0] * ups[0][i] as u16;
    for k in 1..=R {
        a += vt[k] * (ups[k][i] as u16 + dns[k][i] as u16);
    }
    (a + 1) >> 1
}

/// [`vertical`] in two u16 lanes of a u32 (pixels x and x + 2, then x + 1 and x + 3, from
/// one 4-byte load), for scalar cores. Exact: the taps sum to 256, so every lane's
/// partial sum is at most 255 · 256 = 65,280 and no product or sum carries into the
/// other lane; the halving with rounding adds 1 per lane and masks the bit the shift
/// moves across. The same values as [`vertical_lanes`] (tested).
#[cfg_attr(not(any(target_arch = "arm", test)), allow(dead_code))]
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn vertical_pairs<const R: usize>(
    img: &[u8],
    w: usize,
    h: usize,
    y: usize,
    lo: usize,
    span: usize,
    vt: &[u16; RADIUS_MAX + 1],
    out: &mut [u16],
) {
    let (ups, dns) = tap_rows::<R>(img, w, h, y, lo, span);
    let out = &mut out[..span];
    let quads = span / 4;
    let word = |r: &[u8], c: usize| bytes::word(r.get(c..c + 4).unwrap_or(&[]));
    const LANES: u32 = 0x00FF_00FF;
    for q in 0..quads {
        let c = 4 * q;
        let v = word(ups[0], c);
        let t0 = vt[0] as u32;
        let (mut even, mut odd) = (t0 * (v & LANES), t0 * ((v >> 8) & LANES));
        for k in 1..=R {
            let (u, d) = (word(ups[k], c), word(dns[k], c));
            let t = vt[k] as u32;
            even += t * ((u & LANES) + (d & LANES));
            odd += t * (((u >> 8) & LANES) + ((d >> 8) & LANES));
        }
        let half = |a: u32| ((a + 0x0001_0001) >> 1) & 0x7FFF_7FFF;
        let (e, o) = (half(even), half(odd));
        if let Some(dst) = out.get_mut(c..c + 4) {
            dst[0] = e as u16;
            dst[1] = o as u16;
            dst[2] = (e >> 16) as u16;
            dst[3] = (o >> 16) as u16;
        }
    }
    for i in 4 * quads..span {
        out[i] = vertical_at::<R>(&ups, &dns, vt, i);
    }
}

/// [`vertical`] in [`CHUNK`]-wide arrays, which vectorise.
#[cfg_attr(target_arch = "arm", allow(dead_code))]
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn vertical_lanes<const R: usize>(
    img: &[u8],
    w: usize,
    h: usize,
    y: usize,
    lo: usize,
    span: usize,
    vt: &[u16; RADIUS_MAX + 1],
    out: &mut [u16],
) {
    let (ups, dns) = tap_rows::<R>(img, w, h, y, lo, span);
    let centre = ups[0];
    let out = &mut out[..span];
    let mut c = 0;
    while c < span {
        // the last chunk overlaps the one before rather than running short
        let s = if c + CHUNK <= span {
            c
        } else {
            span.saturating_sub(CHUNK)
        };
        if span < CHUNK {
            for (i, o) in out.iter_mut().enumerate() {
                *o = vertical_at::<R>(&ups, &dns, vt, i);
            }
            return;
        }
        let mut acc = [0u16; CHUNK];
        let Some(cc) = arr(centre, s) else { return };
        for i in 0..CHUNK {
            acc[i] = vt[0] * cc[i] as u16;
        }
        for k in 1..=R {
            let (Some(u), Some(d)) = (arr(ups[k], s), arr(dns[k], s)) else {
                return;
            };
            for i in 0..CHUNK {
                acc[i] += vt[k] * (u[i] as u16 + d[i] as u16);
            }
        }
        let Some(o) = arr_mut(out, s) else { return };
        for i in 0..CHUNK {
            o[i] = (acc[i] + 1) >> 1;
        }
        c = s + CHUNK;
    }
}

/// `&v[s..s + CHUNK]` as an array (`None` past the end: callers keep in range, and
/// return early rather than panic if they ever did not).
#[inline(always)]
fn arr<T>(v: &[T], s: usize) -> Option<&[T; CHUNK]> {
    v.get(s..s + CHUNK).and_then(|c| c.try_into().ok())
}

/// Mutable [`arr`].
#[inline(always)]
fn arr_mut<T>(v: &mut [T], s: usize) -> Option<&mut [T; CHUNK]> {
    v.get_mut(s..s + CHUNK).and_then(|c| c.try_into().ok())
}

#[allow(clippy::too_many_arguments)]
fn smooth_r<const R: usize>(
    prev: &[u8],
    cur: &[u8],
    w: usize,
    h: usize,
    kernel: &Kernel,
    saturation: Option<u8>,
    plane: &mut [u32],
    tmp: &mut [u32],
    flags: &mut [u8],
    both: bool,
) {
    let r = R;
    let mut vt = [0u16; RADIUS_MAX + 1];
    let mut ht = [0u16; RADIUS_MAX + 1];
    for k in 0..=R {
        let t = kernel.taps[R + k];
        vt[k] = t as u16;
        // taps < 256 for σ ≥ 0.5 (centre ≈ 0.79·256 at σ = 0.5)
        ht[k] = (t.min(255) << 8) as u16;
    }
    let (row_sat, rest) = flags.split_at_mut(2 * h);
    let (fp, rest) = rest.split_at_mut(w);
    let (tp, hbuf) = rest.split_at_mut(w);
    let _ = tmp;
    // Which rows hold a saturated pixel (most hold none, and their taint pass is skipped;
    // the previous frame's never, when its halves come from the cache).
    if let Some(s) = saturation {
        for y in 0..h {
            let a = &prev[y * w..(y + 1) * w];
            let b = &cur[y * w..(y + 1) * w];
            row_sat[2 * y] = (both && bytes::max_of(a) >= s) as u8;
            row_sat[2 * y + 1] = (bytes::max_of(b) >= s) as u8;
        }
    }
    let reach = r as isize + 1;
    const L: usize = BLOCK + 2 * RADIUS_MAX + CHUNK;
    let mut vp = [0u16; L];
    let mut vc = [0u16; L];
    for y in 0..h {
        let out = &mut plane[y * w..(y + 1) * w];
        let mut x0 = 0;
        while x0 < w {
            let x1 = (x0 + BLOCK).min(w);
            let n = x1 - x0;
            // columns x0−r .. x1+r, clamped to the frame; local index = column − (x0 − r)
            let lo = x0.saturating_sub(r);
            let hi = (x1 + r).min(w);
            let off = r - (x0 - lo);
            let span = hi - lo;
            // 1. vertical pass
            if both {
                vertical::<R>(prev, w, h, y, lo, span, &vt, &mut vp[off..]);
            }
            vertical::<R>(cur, w, h, y, lo, span, &vt, &mut vc[off..]);
            // replicated border columns
            for i in 0..off {
                vp[i] = vp[off];
                vc[i] = vc[off];
            }
            for i in off + span..n + 2 * r {
                vp[i] = vp[off + span - 1];
                vc[i] = vc[off + span - 1];
            }
            // 2. horizontal pass, folded, high halves of u16 products; 3. pack
            if both {
                horizontal::<R, true>(&vp, &vc, n, &ht, &mut out[x0..x1]);
            } else {
                horizontal::<R, false>(&vp, &vc, n, &ht, &mut out[x0..x1]);
            }
            x0 = x1;
        }
    }
    // 4. taint: every saturated raw pixel taints the plane within `reach` rows and
    //    columns of its own frame's half. Saturation is sparse: only rows holding one
    //    are visited, and only 16-column spans holding one touch the plane.
    if let Some(s) = saturation {
        let reach = reach as usize;
        for y in 0..h {
            for k in 0..2 {
                if row_sat[2 * y + k] == 0 {
                    continue;
                }
                let img = if k == 0 { prev } else { cur };
                for (f, &p) in fp.iter_mut().zip(&img[y * w..(y + 1) * w]) {
                    *f = (p >= s) as u8;
                }
                mark_specks(fp, tp, w, h, y, reach, k, plane, hbuf);
            }
        }
    }
}

/// Horizontal pass over `n` outputs: out[i] = Σ taps · v[i .. i + 2R], packed; with
/// `BOTH` false only the current frame's (high) halves are written.
#[inline(always)]
fn horizontal<const R: usize, const BOTH: bool>(
    vp: &[u16],
    vc: &[u16],
    n: usize,
    ht: &[u16; RADIUS_MAX + 1],
    out: &mut [u32],
) {
    let mulhi = |a: u16, t: u16| ((a as u32 * t as u32) >> 16) as u16;
    let out = &mut out[..n];
    if n < CHUNK {
        for i in 0..n {
            let mut b = mulhi(vc[i + R], ht[0]);
            for k in 1..=R {
                b += mulhi(vc[i + R - k] + vc[i + R + k], ht[k]);
            }
            let low = if BOTH {
                let mut a = mulhi(vp[i + R], ht[0]);
                for k in 1..=R {
                    a += mulhi(vp[i + R - k] + vp[i + R + k], ht[k]);
                }
                a as u32
            } else {
                out[i] & 0xFFFF
            };
            out[i] = low | (b as u32) << 16;
        }
        return;
    }
    let mut c = 0;
    while c < n {
        let s = if c + CHUNK <= n { c } else { n - CHUNK };
        let mut a = [0u16; CHUNK];
        let mut b = [0u16; CHUNK];
        let (Some(p0), Some(c0)) = (arr(vp, s + R), arr(vc, s + R)) else {
            return;
        };
        for i in 0..CHUNK {
            if BOTH {
                a[i] = mulhi(p0[i], ht[0]);
            }
            b[i] = mulhi(c0[i], ht[0]);
        }
        for k in 1..=R {
            let (Some(pl), Some(pr), Some(cl), Some(cr)) = (
                arr(vp, s + R - k),
                arr(vp, s + R + k),
                arr(vc, s + R - k),
                arr(vc, s + R + k),
            ) else {
                return;
            };
            let t = ht[k];
            // folded: ⌊(l + r)·t/256⌋ (l + r ≤ 2·32640 fits u16), one product per pair
            if BOTH {
                for i in 0..CHUNK {
                    a[i] = a[i].wrapping_add(mulhi(pl[i] + pr[i], t));
                }
            }
            for i in 0..CHUNK {
                b[i] = b[i].wrapping_add(mulhi(cl[i] + cr[i], t));
            }
        }
        let Some(o) = arr_mut(out, s) else { return };
        for i in 0..CHUNK {
            let low = if BOTH { a[i] as u32 } else { o[i] & 0xFFFF };
            o[i] = low | (b[i] as u32) << 16;
        }
        c = s + CHUNK;
    }
}

/// Level k → level k+1: binomial [1 4 6 4 1]/16 both ways, even pixels kept, taint ORed
/// over the 5×5 support. `tmp` needs `2·(sw + 4)` words.
///
/// The vertical pass runs over whole rows (five row slices, vectorisable); the horizontal
/// pass is computed at every column of the row and the even ones kept, which costs twice
/// the arithmetic but stays contiguous.
///
/// With [`Halves::CurrentOnly`] the previous frame's halves of `dst` are left as they are
/// (copied from the pyramid cache).
pub fn reduce_halves(
    src: &[u32],
    sw: usize,
    sh: usize,
    dst: &mut [u32],
    tmp: &mut [u32],
    halves: Halves,
) {
    match halves {
        Halves::Both => reduce_with::<true>(src, sw, sh, dst, tmp),
        Halves::CurrentOnly => reduce_with::<false>(src, sw, sh, dst, tmp),
    }
}

fn reduce_with<const BOTH: bool>(
    src: &[u32],
    sw: usize,
    sh: usize,
    dst: &mut [u32],
    tmp: &mut [u32],
) {
    let dw = sw.div_ceil(2);
    let dh = sh.div_ceil(2);
    if sw == 0 || sh == 0 || tmp.len() < 2 * (sw + 4) || src.len() < sw * sh || dst.len() < dw * dh
    {
        return;
    }
    // padded rows: two replicated columns on each side
    let (vp, rest) = tmp.split_at_mut(sw + 4);
    let (vc, _) = rest.split_at_mut(sw + 4);
    let row = |yy: isize| {
        let y = clamp_index(yy, sh);
        &src[y * sw..(y + 1) * sw]
    };
    for j in 0..dh {
        let y = 2 * j as isize;
        let (r0, r1, r2, r3, r4) = (row(y - 2), row(y - 1), row(y), row(y + 1), row(y + 2));
        let half = |q: u32, sh: u32| (q >> sh) & VALUE_MASK;
        for (x, (p, c)) in vp[2..2 + sw]
            .iter_mut()
            .zip(vc[2..2 + sw].iter_mut())
            .enumerate()
        {
            let (a, b, m, d, e) = (r0[x], r1[x], r2[x], r3[x], r4[x]);
            // values ≤ 16·32767 < 2^20; the taint rides in bit 31
            let t = (a | b | m | d | e) & (TAINT | TAINT << 16);
            if BOTH {
                *p = (half(a, 0) + 4 * half(b, 0) + 6 * half(m, 0) + 4 * half(d, 0) + half(e, 0))
                    | (t & TAINT) << 16;
            }
            *c = (half(a, 16) + 4 * half(b, 16) + 6 * half(m, 16) + 4 * half(d, 16) + half(e, 16))
                | (t >> 16 & TAINT) << 16;
        }
        for v in [&mut *vp, &mut *vc] {
            let (first, last) = (v[2], v[sw + 1]);
            v[0] = first;
            v[1] = first;
            v[sw + 2] = last;
            v[sw + 3] = last;
        }
        let out = &mut dst[j * dw..(j + 1) * dw];
        for (i, o) in out.iter_mut().enumerate() {
            let x = 2 * i;
            let tap = |v: &[u32]| {
                let m = 0x7FFF_FFFF;
                let s = (v[x] & m)
                    + 4 * (v[x + 1] & m)
                    + 6 * (v[x + 2] & m)
                    + 4 * (v[x + 3] & m)
                    + (v[x + 4] & m);
                let t = (v[x] | v[x + 1] | v[x + 2] | v[x + 3] | v[x + 4]) >> 31;
                ((s + 128) >> 8) | t << 15
            };
            let low = if BOTH { tap(vp) } else { *o & 0xFFFF };
            *o = low | tap(vc) << 16;
        }
    }
}

/// Columns per block of [`opened_level1`]'s binomial (its four row buffers live on the
/// stack).
const RBLOCK: usize = 128;

/// Bytes [`opened_level1`] needs for a frame `w` wide and opening radius `r`.
pub const fn open_bytes(w: usize, r: usize) -> usize {
    (2 * (2 * r + 1) + 2 * 5 + 2) * w
}

/// Level 1 of the *despeckled* pyramid, straight from the raw frames: a grayscale
/// opening (erosion then dilation over a (2r+1)² square) removes bright structures
/// narrower than 2r+1 pixels, i.e. marine snow, while edges of larger structures stay
/// where they are; the opened frames are then filtered with the binomial [1 4 6 4 1]/16
/// both ways and sampled at even pixels, like [`reduce_halves`]. Taint: an opened pixel at or
/// above `saturation` anywhere in the 5×5 support (a saturated region too large to be
/// snow).
///
/// Streaming: erosion rows go into a ring of 2r+1 rows, opened rows into a ring of 5, so
/// the scratch is [`open_bytes`] (in `bytes`), never a frame. All arithmetic is u8/u16.
///
/// `specks`: the smoothed level-0 plane, a top-hat level τ and a reach R: every raw
/// pixel more than τ above its opening (a bright speck: snow) taints its frame's half of
/// the plane within R pixels, so the full-resolution solve ignores the snow too.
#[allow(clippy::too_many_arguments)]
pub fn opened_level1(
    prev: &[u8],
    cur: &[u8],
    w: usize,
    h: usize,
    r: usize,
    saturation: Option<u8>,
    dst: &mut [u32],
    bytes: &mut [u8],
    specks: Option<(&mut [u32], u8, usize)>,
    halves: Halves,
) -> bool {
    match halves {
        Halves::Both => opened_from::<0>(prev, cur, w, h, r, saturation, dst, bytes, specks),
        Halves::CurrentOnly => opened_from::<1>(prev, cur, w, h, r, saturation, dst, bytes, specks),
    }
}

/// [`opened_level1`] from frame `FIRST` on (0: both frames; 1: the current one only,
/// the previous frame's halves being in `dst` and the level-0 plane already).
#[allow(clippy::too_many_arguments)]
fn opened_from<const FIRST: usize>(
    prev: &[u8],
    cur: &[u8],
    w: usize,
    h: usize,
    r: usize,
    saturation: Option<u8>,
    dst: &mut [u32],
    bytes: &mut [u8],
    mut specks: Option<(&mut [u32], u8, usize)>,
) -> bool {
    let (dw, dh) = (w.div_ceil(2), h.div_ceil(2));
    let ne = 2 * r + 1;
    if w < 2 || h < 2 || bytes.len() < open_bytes(w, r) || dst.len() < dw * dh {
        return false;
    }
    if prev.len() < w * h || cur.len() < w * h {
        return false;
    }
    let (e_ring, rest) = bytes.split_at_mut(2 * ne * w);
    let (o_ring, rest) = rest.split_at_mut(2 * 5 * w);
    let (t, rest) = rest.split_at_mut(w);
    let (t2, hbuf) = rest.split_at_mut(w);
    let img = |k: usize| if k == 0 { prev } else { cur };
    let mut next_e = 0usize;
    let mut next_o = 0usize;
    // the binomial's rows: vertical taps (two frames) and horizontal taps (two frames),
    // 1 KiB on the stack in all
    let mut vp = [0u16; RBLOCK + 4];
    let mut vc = [0u16; RBLOCK + 4];
    let mut hp = [0u16; RBLOCK + 2];
    let mut hc = [0u16; RBLOCK + 2];
    for j in 0..dh {
        let need_o = (2 * j + 2).min(h - 1);
        while next_o <= need_o {
            let need_e = (next_o + r).min(h - 1);
            while next_e <= need_e {
                // erosion row: vertical then horizontal min
                for k in FIRST..2 {
                    let src = img(k);
                    let y0 = next_e.saturating_sub(r);
                    let y1 = (next_e + r).min(h - 1);
                    let row = |yy: usize| &src[yy * w..(yy + 1) * w];
                    vertical_pick::<false>(t, y0, y1, row);
                    let slot = (k * ne + next_e % ne) * w;
                    hfilter::<false>(t, r, &mut e_ring[slot..slot + w], hbuf);
                }
                next_e += 1;
            }
            // opened row: vertical then horizontal max over the erosion ring
            for k in FIRST..2 {
                let y0 = next_o.saturating_sub(r);
                let y1 = (next_o + r).min(h - 1);
                let slot = |yy: usize| (k * ne + yy % ne) * w;
                vertical_pick::<true>(t, y0, y1, |yy| &e_ring[slot(yy)..slot(yy) + w]);
                let o = (k * 5 + next_o % 5) * w;
                hfilter::<true>(t, r, &mut o_ring[o..o + w], hbuf);
                if let Some((plane, tau, reach)) = specks.as_mut() {
                    let raw = &img(k)[next_o * w..(next_o + 1) * w];
                    if bytes::tophat(t, raw, &o_ring[o..o + w], *tau) {
                        mark_specks(t, t2, w, h, next_o, *reach, k, plane, hbuf);
                    }
                }
            }
            next_o += 1;
        }
        // binomial reduce of opened rows 2j−2 ..= 2j+2 into level-1 row j
        let out = &mut dst[j * dw..(j + 1) * dw];
        let rows: [[&[u8]; 5]; 2] = core::array::from_fn(|k| {
            core::array::from_fn(|q| {
                let yy = clamp_index(2 * j as isize + q as isize - 2, h);
                let o = (k * 5 + yy % 5) * w;
                &o_ring[o..o + w]
            })
        });
        let mut x0 = 0;
        while x0 < w {
            // level-0 columns x0 .. x1 (even x0); local index = column − (x0 − 2)
            let x1 = (x0 + RBLOCK).min(w);
            let n = x1 - x0;
            for k in FIRST..2 {
                let rows = &rows[k];
                let (v, hs) = if k == 0 {
                    (&mut vp, &mut hp)
                } else {
                    (&mut vc, &mut hc)
                };
                let lo = x0.saturating_sub(2);
                let hi = (x1 + 2).min(w);
                let off = 2 - (x0 - lo);
                let span = hi - lo;
                for (q, ((((&a, &b), &c), &d), &e)) in v[off..off + span].iter_mut().zip(
                    rows[0][lo..hi]
                        .iter()
                        .zip(&rows[1][lo..hi])
                        .zip(&rows[2][lo..hi])
                        .zip(&rows[3][lo..hi])
                        .zip(&rows[4][lo..hi]),
                ) {
                    *q = a as u16 + 4 * b as u16 + 6 * c as u16 + 4 * d as u16 + e as u16;
                }
                for q in 0..off {
                    v[q] = v[off];
                }
                for q in off + span..n + 4 {
                    v[q] = v[off + span - 1];
                }
                // the horizontal taps at every column (contiguous, vectorises), the
                // even ones kept below; ≤ 16·4080 = 65280 (value·256) fits in u16, and
                // so does the rounding + 1 before the halving to 8.7 fixed point
                for (((((o, &a), &b), &c), &d), &e) in hs[..n]
                    .iter_mut()
                    .zip(&v[..n])
                    .zip(&v[1..n + 1])
                    .zip(&v[2..n + 2])
                    .zip(&v[3..n + 3])
                    .zip(&v[4..n + 4])
                {
                    let s = a
                        .wrapping_add(b.wrapping_mul(4))
                        .wrapping_add(c.wrapping_mul(6))
                        .wrapping_add(d.wrapping_mul(4))
                        .wrapping_add(e);
                    *o = s.wrapping_add(1) >> 1;
                }
            }
            let o = out.get_mut(x0 / 2..(x0 + n).div_ceil(2)).unwrap_or(&mut []);
            if FIRST == 0 {
                for ((o, p), c) in o.iter_mut().zip(hp.chunks_exact(2)).zip(hc.chunks_exact(2)) {
                    *o = p[0] as u32 | (c[0] as u32) << 16;
                }
            } else {
                for (o, c) in o.iter_mut().zip(hc.chunks_exact(2)) {
                    *o = (*o & 0xFFFF) | (c[0] as u32) << 16;
                }
            }
            x0 = x1;
        }
        if let Some(sat) = saturation {
            for k in FIRST..2 {
                // column maxima of the five rows, then the 5-wide window at even columns
                vertical_pick::<true>(t, 0, 4, |q| rows[k][q]);
                if bytes::max_of(t) >= sat {
                    hfilter::<true>(t, 2, t2, hbuf);
                    for (o, &m) in out.iter_mut().zip(t2.iter().step_by(2)) {
                        *o |= (TAINT << (16 * k)) & 0u32.wrapping_sub((m >= sat) as u32);
                    }
                }
            }
        }
    }
    true
}

/// ORs the taint of image `k` (0 previous, 1 current) into the plane rows `y ± reach`
/// wherever the 0/1 row `m`, dilated by `reach`, is set (`m` is dilated in place,
/// `tmp` is a w-byte scratch row).
#[allow(clippy::too_many_arguments)]
fn mark_specks(
    m: &mut [u8],
    tmp: &mut [u8],
    w: usize,
    h: usize,
    y: usize,
    reach: usize,
    k: usize,
    plane: &mut [u32],
    buf: &mut [u8],
) {
    let n = w.min(m.len()).min(tmp.len());
    if n == 0 {
        return;
    }
    tmp[..n].copy_from_slice(&m[..n]);
    hfilter::<true>(&tmp[..n], reach, &mut m[..n], buf);
    let bit = TAINT << (16 * k);
    let (y0, y1) = (y.saturating_sub(reach), (y + reach).min(h - 1));
    // snow is sparse: only 16-column spans holding a mark touch the plane's rows
    for (c, span) in m[..n].chunks(CHUNK).enumerate() {
        // an OR over the span (vectorises; `all` tests byte by byte)
        if span.iter().fold(0u8, |a, &f| a | f) == 0 {
            continue;
        }
        let x0 = c * CHUNK;
        for yy in y0..=y1 {
            let Some(row) = plane.get_mut(yy * w + x0..yy * w + x0 + span.len()) else {
                return;
            };
            // branch-free: the flag (0/1) becomes an all-zeros or all-ones mask
            for (p, &f) in row.iter_mut().zip(span) {
                *p |= bit & 0u32.wrapping_sub(f as u32);
            }
        }
    }
}

/// Largest radius [`hfilter`]'s doubling path takes (the despeckle radius and the
/// marks' reach, smoothing radius + 1, are at most 7).
pub const HFILTER_R: usize = 8;

/// Scratch bytes [`hfilter`] needs for its doubling path on rows `w` wide.
pub const fn hfilter_bytes(w: usize) -> usize {
    2 * (w + 2 * HFILTER_R)
}

/// Horizontal min (`MAX` = false) or max filter of radius `r`, borders replicated.
///
/// Min and max are idempotent, so a window of L = 2r + 1 is the pick over two
/// overlapping windows of the largest power of two P ≤ L, and those are built by
/// doubling (windows of 2, 4, …, P): ⌈log₂ L⌉ + 1 passes instead of 2r. The row is
/// padded with its replicated borders in `buf` (at least [`hfilter_bytes`]), so no
/// border case remains. Same result as [`hfilter_direct`], which runs when `buf` is
/// shorter or `r` exceeds [`HFILTER_R`].
fn hfilter<const MAX: bool>(src: &[u8], r: usize, dst: &mut [u8], buf: &mut [u8]) {
    let w = src.len().min(dst.len());
    if w == 0 {
        return;
    }
    let len = w + 2 * HFILTER_R;
    if r > HFILTER_R || buf.len() < 2 * len {
        hfilter_direct::<MAX>(src, r, dst);
        return;
    }
    let (a, b) = buf.split_at_mut(len);
    let b = &mut b[..len];
    // the row at HFILTER_R.., HFILTER_R replicated border bytes either side (fixed
    // lengths: plain stores, no memset calls)
    a[..HFILTER_R].copy_from_slice(&[src[0]; HFILTER_R]);
    a[HFILTER_R..HFILTER_R + w].copy_from_slice(&src[..w]);
    a[HFILTER_R + w..].copy_from_slice(&[src[w - 1]; HFILTER_R]);
    // padded columns −r .. w + r
    let m = w + 2 * r;
    let base = HFILTER_R - r;
    let win = 2 * r + 1;
    let mut p2 = 1;
    while 2 * p2 <= win {
        p2 *= 2;
    }
    // doubling: after the pass with step s, cur[i] = pick over padded[i .. i + 2s)
    let (mut cur, mut nxt): (&mut [u8], &mut [u8]) = (&mut a[base..base + m], &mut b[..m]);
    let mut s = 1;
    while s < p2 {
        bytes::pick::<MAX>(&mut nxt[..m - s], &cur[..m - s], &cur[s..m]);
        core::mem::swap(&mut cur, &mut nxt);
        s *= 2;
    }
    // window [i, i + win) = [i, i + p2) ∪ [i + win − p2, i + win)
    let q = win - p2;
    bytes::pick::<MAX>(&mut dst[..w], &cur[..w], &cur[q..q + w]);
}

/// `t` = the byte-wise max (`MAX`) or min of rows `y0..=y1` (`row(y)`, each at least
/// `t.len()` long).
#[inline(always)]
fn vertical_pick<'a, const MAX: bool>(
    t: &mut [u8],
    y0: usize,
    y1: usize,
    row: impl Fn(usize) -> &'a [u8],
) {
    if y1 <= y0 {
        t.copy_from_slice(&row(y0)[..t.len()]);
        return;
    }
    // the first two rows straight into `t` (no copy pass), then one pass per row
    bytes::pick::<MAX>(t, row(y0), row(y0 + 1));
    for yy in y0 + 2..=y1 {
        bytes::pick_assign::<MAX>(t, row(yy));
    }
}

/// [`hfilter`] directly: 2r + 1 shifted slices, borders one by one.
fn hfilter_direct<const MAX: bool>(src: &[u8], r: usize, dst: &mut [u8]) {
    let w = src.len().min(dst.len());
    let pick = |a: u8, b: u8| if MAX { a.max(b) } else { a.min(b) };
    if w <= 2 * r {
        for x in 0..w {
            let mut m = src[x];
            for d in 1..=r {
                m = pick(m, pick(src[x.saturating_sub(d)], src[(x + d).min(w - 1)]));
            }
            dst[x] = m;
        }
        return;
    }
    // interior: 2r + 1 shifted slices
    let n = w - 2 * r;
    dst[r..r + n].copy_from_slice(&src[..n]);
    for k in 1..=2 * r {
        for (o, &v) in dst[r..r + n].iter_mut().zip(&src[k..k + n]) {
            *o = pick(*o, v);
        }
    }
    for x in (0..r).chain(w - r..w) {
        let mut m = src[x];
        for d in 1..=r {
            m = pick(m, pick(src[x.saturating_sub(d)], src[(x + d).min(w - 1)]));
        }
        dst[x] = m;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_buf::TestBuf;

    /// The reference for [`smooth_level0`]'s values: the same integer taps in f64, borders
    /// replicated, in gray levels.
    fn naive_smooth(img: &[u8], w: usize, h: usize, kernel: &Kernel) -> TestBuf<f64> {
        let r = kernel.radius as isize;
        let mut t = TestBuf::new(0f64, w * h);
        let mut o = TestBuf::new(0f64, w * h);
        for y in 0..h {
            for x in 0..w {
                let mut s = 0.0;
                for k in -r..=r {
                    let yy = clamp_index(y as isize + k, h);
                    s += kernel.taps[(k + r) as usize] as f64 * img[yy * w + x] as f64;
                }
                t[y * w + x] = s / 256.0;
            }
        }
        for y in 0..h {
            for x in 0..w {
                let mut s = 0.0;
                for k in -r..=r {
                    let xx = clamp_index(x as isize + k, w);
                    s += kernel.taps[(k + r) as usize] as f64 * t[y * w + xx];
                }
                o[y * w + x] = s / 256.0;
            }
        }
        o
    }

    /// Deterministic pseudo-random bytes.
    fn noise(n: usize, seed: u32) -> TestBuf<u8> {
        let mut s = seed.wrapping_mul(2_654_435_761) | 1;
        let mut out = TestBuf::new(0u8, n);
        for v in out.iter_mut() {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            *v = (s >> 24) as u8;
        }
        out
    }

    #[test]
    fn vertical_pass_in_word_pairs_equals_the_lane_pass() {
        fn both<const R: usize>(img: &[u8], w: usize, h: usize, vt: &[u16; RADIUS_MAX + 1]) {
            for y in 0..h {
                for (lo, span) in [(0, w), (1, w - 1), (3, w - 5), (2, 3), (0, 17)] {
                    let (mut a, mut b) = ([0u16; 64], [0u16; 64]);
                    vertical_lanes::<R>(img, w, h, y, lo, span, vt, &mut a);
                    vertical_pairs::<R>(img, w, h, y, lo, span, vt, &mut b);
                    assert_eq!(a[..span], b[..span], "R {R} y {y} lo {lo} span {span}");
                }
            }
        }
        // the vertical taps as `smooth_r` takes them from the kernel
        let taps = |k: &Kernel| {
            let mut vt = [0u16; RADIUS_MAX + 1];
            for (d, t) in vt.iter_mut().enumerate().take(k.radius + 1) {
                *t = k.taps[k.radius + d] as u16;
            }
            vt
        };
        let (w, h) = (37, 15);
        let mut img = noise(w * h, 3);
        // saturated rows and columns: the largest lane sums
        for x in 0..w {
            img[6 * w + x] = 255;
            img[7 * w + x] = 255;
        }
        for y in 0..h {
            img[y * w + 10] = 255;
            img[y * w + 11] = 0;
        }
        for sigma in [0.5, 0.8, 1.2, 1.7, 2.4, 3.0] {
            let k = Kernel::gaussian(sigma);
            let vt = taps(&k);
            match k.radius {
                1 => both::<1>(&img, w, h, &vt),
                2 => both::<2>(&img, w, h, &vt),
                3 => both::<3>(&img, w, h, &vt),
                4 => both::<4>(&img, w, h, &vt),
                5 => both::<5>(&img, w, h, &vt),
                _ => both::<6>(&img, w, h, &vt),
            }
        }
        // an all-255 frame: every lane at its bound, 255 · 256
        let full = TestBuf::new(255u8, w * h);
        both::<3>(&full, w, h, &taps(&Kernel::gaussian(1.2)));
    }

    #[test]
    fn smoothing_matches_naive_reference_within_rounding() {
        // widths around the block size exercise the block seams and clamped borders
        for (w, h, sigma) in [(9, 8, 0.5), (131, 20, 1.0), (300, 13, 2.0), (256, 9, 1.3)] {
            let a = noise(w * h, 1);
            let b = noise(w * h, 2);
            let k = Kernel::gaussian(sigma);
            let mut plane = TestBuf::new(0u32, w * h);
            let mut tmp = TestBuf::new(0u32, 2 * w);
            let mut flags = TestBuf::new(0u8, 4 * w + 2 * h);
            smooth_level0(
                &a,
                &b,
                w,
                h,
                &k,
                None,
                &mut plane,
                &mut tmp,
                &mut flags,
                Halves::Both,
            );
            let (ra, rb) = (naive_smooth(&a, w, h, &k), naive_smooth(&b, w, h, &k));
            for i in 0..w * h {
                let pa = (plane[i] & VALUE_MASK) as f64 / 128.0;
                let pb = ((plane[i] >> 16) & VALUE_MASK) as f64 / 128.0;
                // truncation < 1/128 per tap plus the vertical pass's rounding
                let tol = (2 * k.radius + 2) as f64 / 128.0;
                assert!(
                    (pa - ra[i]).abs() <= tol,
                    "{w}x{h} σ{sigma} px {i}: {pa} vs {}",
                    ra[i]
                );
                assert!(
                    (pb - rb[i]).abs() <= tol,
                    "{w}x{h} σ{sigma} px {i}: {pb} vs {}",
                    rb[i]
                );
                assert_eq!(plane[i] & (TAINT | TAINT << 16), 0);
            }
        }
    }

    #[test]
    fn doubling_min_max_filter_equals_the_direct_filter() {
        for w in (1..40).chain([255, 340, 513, 700]) {
            let src = noise(w, w as u32);
            for r in 0..=HFILTER_R + 1 {
                let (mut a, mut b) = (TestBuf::new(0u8, w), TestBuf::new(0u8, w));
                let mut buf = TestBuf::new(0u8, hfilter_bytes(w));
                hfilter::<false>(&src, r, &mut a, &mut buf);
                hfilter_direct::<false>(&src, r, &mut b);
                assert_eq!(&a[..], &b[..], "min w {w} r {r}");
                hfilter::<true>(&src, r, &mut a, &mut buf);
                hfilter_direct::<true>(&src, r, &mut b);
                assert_eq!(&a[..], &b[..], "max w {w} r {r}");
            }
        }
    }

    #[test]
    fn kernel_taps_sum_to_256_and_are_symmetric() {
        for s in [0.5f32, 0.8, 1.0, 1.5, 2.0] {
            let k = Kernel::gaussian(s);
            let t = &k.taps[..2 * k.radius + 1];
            assert_eq!(t.iter().sum::<u32>(), 256, "σ {s}");
            assert!(t.iter().zip(t.iter().rev()).all(|(a, b)| a == b));
            assert!(t[k.radius] < 256);
        }
    }

    #[test]
    fn saturated_pixel_taints_its_reach_in_its_own_frame_only() {
        let (w, h) = (40, 30);
        let mut a = TestBuf::new(100u8, w * h);
        let b = TestBuf::new(100u8, w * h);
        a[15 * w + 20] = 255;
        let k = Kernel::gaussian(1.0);
        let reach = k.radius + 1;
        let mut plane = TestBuf::new(0u32, w * h);
        let mut tmp = TestBuf::new(0u32, 2 * w);
        let mut flags = TestBuf::new(0u8, 4 * w + 2 * h);
        smooth_level0(
            &a,
            &b,
            w,
            h,
            &k,
            Some(250),
            &mut plane,
            &mut tmp,
            &mut flags,
            Halves::Both,
        );
        for y in 0..h {
            for x in 0..w {
                let near = x.abs_diff(20) <= reach && y.abs_diff(15) <= reach;
                let p = plane[y * w + x];
                assert_eq!(p & TAINT != 0, near, "({x},{y})");
                assert_eq!(p & (TAINT << 16), 0);
            }
        }
    }

    #[test]
    fn taint_equals_brute_force_reach_of_saturated_pixels_at_borders_and_in_clusters() {
        // scattered and clustered saturated pixels, some on the frame's edges and
        // corners, different in the two frames; widths around the 16-column spans
        for (w, h, sigma) in [(40, 30, 1.0), (97, 23, 1.2), (33, 17, 2.0)] {
            let mut a = noise(w * h, 7);
            let mut b = noise(w * h, 8);
            for v in a.iter_mut().chain(b.iter_mut()) {
                // mostly below the level; xorshift bytes ≥ 250 are ~2 %
                *v = if *v >= 250 { 255 } else { *v / 2 };
            }
            a[0] = 255;
            b[w * h - 1] = 255;
            for x in 10..16 {
                a[(h / 2) * w + x] = 255;
            }
            let k = Kernel::gaussian(sigma);
            let reach = k.radius + 1;
            let mut plane = TestBuf::new(0u32, w * h);
            let mut tmp = TestBuf::new(0u32, 2 * w);
            let mut flags = TestBuf::new(0u8, 4 * w + 2 * h);
            smooth_level0(
                &a,
                &b,
                w,
                h,
                &k,
                Some(250),
                &mut plane,
                &mut tmp,
                &mut flags,
                Halves::Both,
            );
            for y in 0..h {
                for x in 0..w {
                    let near = |img: &[u8]| {
                        (y.saturating_sub(reach)..=(y + reach).min(h - 1)).any(|yy| {
                            (x.saturating_sub(reach)..=(x + reach).min(w - 1))
                                .any(|xx| img[yy * w + xx] >= 250)
                        })
                    };
                    let p = plane[y * w + x];
                    assert_eq!(p & TAINT != 0, near(&a), "prev ({x},{y}) {w}x{h}");
                    assert_eq!(p & (TAINT << 16) != 0, near(&b), "cur ({x},{y}) {w}x{h}");
                }
            }
        }
    }

    #[test]
    fn reduce_keeps_constant_and_propagates_taint() {
        let (w, h) = (21, 17);
        let mut src = TestBuf::new((77 * 128) | ((33 * 128) << 16), w * h);
        src[8 * w + 10] |= TAINT << 16;
        let (dw, dh) = (w.div_ceil(2), h.div_ceil(2));
        let mut dst = TestBuf::new(0u32, dw * dh);
        let mut tmp = TestBuf::new(0u32, 2 * (w + 4));
        reduce_halves(&src, w, h, &mut dst, &mut tmp, Halves::Both);
        for j in 0..dh {
            for i in 0..dw {
                let d = dst[j * dw + i];
                assert_eq!(d & VALUE_MASK, 77 * 128);
                assert_eq!((d >> 16) & VALUE_MASK, 33 * 128);
                // level-1 (i, j) covers level-0 columns 2i−2..2i+2
                let near = (2 * i).abs_diff(10) <= 2 && (2 * j).abs_diff(8) <= 2;
                assert_eq!(d & (TAINT << 16) != 0, near, "({i},{j})");
            }
        }
    }

    #[test]
    fn despeckle_removes_a_flake_and_marks_it_at_full_resolution() {
        let (w, h) = (48, 40);
        let mut a = TestBuf::new(40u8, w * h);
        let b = TestBuf::new(40u8, w * h);
        // a 3x3 flake in the previous frame, and a 12x12 bright block in both
        for y in 18..21 {
            for x in 10..13 {
                a[y * w + x] = 200;
            }
        }
        let mut plane0 = TestBuf::new(0u32, w * h);
        let (dw, dh) = (w.div_ceil(2), h.div_ceil(2));
        let mut l1 = TestBuf::new(0u32, dw * dh);
        let mut bytes = TestBuf::new(0u8, open_bytes(w, 2));
        assert!(opened_level1(
            &a,
            &b,
            w,
            h,
            2,
            None,
            &mut l1,
            &mut bytes,
            Some((&mut plane0, 20, 3)),
            Halves::Both,
        ));
        // level 1 no longer sees the flake
        for (i, &p) in l1.iter().enumerate() {
            assert_eq!(p & VALUE_MASK, 40 * 128, "level-1 pixel {i}");
        }
        // the full-resolution plane is tainted around it, in the previous frame's half only
        for y in 0..h {
            for x in 0..w {
                let near = (10..13).any(|fx: usize| fx.abs_diff(x) <= 3)
                    && (18..21).any(|fy: usize| fy.abs_diff(y) <= 3);
                assert_eq!(plane0[y * w + x] & TAINT != 0, near, "({x},{y})");
                assert_eq!(plane0[y * w + x] & (TAINT << 16), 0);
            }
        }
    }
}
