//! One Lucas–Kanade pass over a pyramid level: resample the previous frame, form the
//! thesis's derivatives and accumulate the 6×6 normal equations (eqs. 2.2–2.4).
//!
//! Per pixel (x, y relative to the level's centre, divided by `norm` so that the six
//! columns have comparable size; the solution is rescaled afterwards):
//!
//! ```text
//! S = I1 + I2,  Gx = 0.25·(S(x+1) − S(x−1)),  Gy = 0.25·(S(y+1) − S(y−1)),  Gt = I1 − I2
//! m = [Gx, Gy, xGx + yGy, xGy − yGx, xGx − yGy, yGx + xGy]
//! N += w·m·mᵀ,   b −= w·m·Gt
//! ```
//!
//! `[0.25, 0, −0.25]` applied as a true convolution is `+0.25·(S(x+1) − S(x−1))`, i.e.
//! the derivative of the mean image (I1 + I2)/2. Rather than 27 multiply-adds per pixel
//! for N and b, the pass accumulates the 24 moments the entries are made of: with
//! m = Gx·a + Gy·b, where a = [1, 0, x, −y, x, y] and b = [0, 1, y, x, −y, x] are linear in
//! (x, y), every entry of N is a sum of Gx², GxGy, Gy² times {1, x, y, x², xy, y²}, and
//! every entry of b of GxGt, GyGt times {1, x, y}. Along a row y is fixed, so the inner
//! loop keeps 13 running sums (9 for N, 4 for b) plus 2 for diagnostics, in 8 lanes that
//! the compiler maps onto SIMD registers (one AVX2 register per sum, two SSE2 ones),
//! and the row's sums are spread over the y monomials once per row. [`naive_pass`] is the deliberately direct reference.

use super::pyramid::{TAINT, UNIT, VALUE_MASK};
use crate::geometry::Affine;

/// Lanes of the running sums. Eight since session 14: one AVX2 register per sum on the
/// x86-64-v3 host build (.cargo/config.toml); a lane count is part of the outputs' bits
/// (each lane sums every eighth pixel), so every target uses the same.
const LANES: usize = 8;
/// Running sums per row: q·{1, x, x²} for q ∈ {xx, xy, yy}, r·{1, x} for r ∈ {xt, yt},
/// Σw, Σw·Gt².
const NACC: usize = 15;

/// Moments of one pass (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Moments {
    /// Σ w·q·p for q ∈ {Gx², GxGy, Gy²}, p ∈ {1, x, y, x², xy, y²}.
    pub q: [[f32; 6]; 3],
    /// Σ w·r·p for r ∈ {GxGt, GyGt}, p ∈ {1, x, y}.
    pub r: [[f32; 3]; 2],
    /// Σ w (robust weights of the pixels used).
    pub weight: f32,
    /// Σ w·Gt² (weighted squared residual).
    pub residual: f32,
}

/// Where the level's pixel coordinates are measured from, and their scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Centre x (level pixels).
    pub cx: f32,
    /// Centre y (level pixels).
    pub cy: f32,
    /// Coordinates are divided by this.
    pub norm: f32,
}

impl Frame {
    /// Centre of a `w`×`h` grid, norm = half the larger side.
    pub fn of(w: usize, h: usize) -> Self {
        Self {
            cx: 0.5 * (w as f32 - 1.0),
            cy: 0.5 * (h as f32 - 1.0),
            norm: 0.5 * w.max(h) as f32,
        }
    }
}

/// The robust weight of a residual: `1 / (1 + Gt²/c²)²` (Geman–McClure's IRLS weight),
/// 1 when `inv_c2` (= 1/c²) is zero.
#[inline(always)]
pub fn robust_weight(gt: f32, inv_c2: f32) -> f32 {
    let u = 1.0 / (1.0 + gt * gt * inv_c2);
    u * u
}

/// The 15-bit value of a half-word as f32. Through `i32`: the same value as a `u32`
/// conversion, but one SIMD instruction (x86 and ARM have no vector u32 → f32 before
/// AVX-512; a `u32` conversion there goes through 64 bits lane by lane).
#[inline(always)]
fn fix(q: u32) -> f32 {
    (q & VALUE_MASK) as i32 as f32
}

/// A pixel index as f32 (frames are far below 2^24 pixels, where this is exact), via
/// `u32`: the same value as `as f32` on the `usize`, without the 64-bit conversion.
#[inline(always)]
fn fidx(i: usize) -> f32 {
    i as u32 as f32
}

/// Fills row `y` of S = P' + C and D = P' − C, P' the previous frame's plane resampled at
/// `warp` (level coordinates, current → previous), or the plane itself for `None`.
/// Tainted or out-of-frame pixels are NaN, which the accumulation treats as unusable.
pub fn fill_row(
    plane: &[u32],
    w: usize,
    h: usize,
    y: usize,
    warp: Option<&Affine>,
    s: &mut [u32],
    d: &mut [u32],
) {
    fill_range(plane, w, h, y, warp, 0, w, s, d);
}

/// [`fill_row`] for the columns `xa..xb` only (the rest of `s` and `d` is left alone).
#[allow(clippy::too_many_arguments)]
pub fn fill_range(
    plane: &[u32],
    w: usize,
    h: usize,
    y: usize,
    warp: Option<&Affine>,
    xa: usize,
    xb: usize,
    s: &mut [u32],
    d: &mut [u32],
) {
    let row = &plane[y * w..(y + 1) * w];
    let xb = xb.min(w).min(s.len()).min(d.len());
    if xa >= xb {
        return;
    }
    match warp {
        None => {
            for ((sv, dv), &p) in s[xa..xb]
                .iter_mut()
                .zip(d[xa..xb].iter_mut())
                .zip(&row[xa..xb])
            {
                let a = fix(p) * UNIT;
                let b = fix(p >> 16) * UNIT;
                // tainted: some NaN (see `warp_step`)
                let bad = p & (TAINT | TAINT << 16) != 0;
                let nan = f32::NAN.to_bits() & 0u32.wrapping_sub(bad as u32);
                *sv = (a + b).to_bits() | nan;
                *dv = (a - b).to_bits() | nan;
            }
        }
        Some(m) => warp_row(plane, w, h, y, m, row, xa, xb, s, d),
    }
}

/// Resamples one pixel (the general path: any position, frame edges, taint).
#[inline(always)]
fn warp_pixel(plane: &[u32], w: usize, h: usize, sx: f32, sy: f32, cur: u32) -> (u32, u32) {
    let b = fix(cur >> 16) * UNIT;
    let mut val = f32::NAN;
    let (xmax, ymax) = ((w - 1) as f32, (h - 1) as f32);
    // NaN coordinates fail these comparisons too
    if cur & (TAINT << 16) == 0 && sx >= 0.0 && sx <= xmax && sy >= 0.0 && sy <= ymax {
        // trunc = floor for non-negative; the last column/row interpolates from the one
        // before with fraction 1
        let ix = (sx as usize).min(w - 2);
        let iy = (sy as usize).min(h - 2);
        let fx = sx - ix as f32;
        let fy = sy - iy as f32;
        let i = iy * w + ix;
        if let (Some(r0), Some(r1)) = (plane.get(i..i + 2), plane.get(i + w..i + w + 2)) {
            if (r0[0] | r0[1] | r1[0] | r1[1]) & TAINT == 0 {
                let v = fix;
                let top = v(r0[0]) + fx * (v(r0[1]) - v(r0[0]));
                let bot = v(r1[0]) + fx * (v(r1[1]) - v(r1[0]));
                val = (top + fy * (bot - top)) * UNIT;
            }
        }
    }
    ((val + b).to_bits(), (val - b).to_bits())
}

/// Pixels per vector step of the resampling.
const WCHUNK: usize = 8;

/// Lane offsets 0, 1, …, 7 as floats.
const LANE_OFFSET: [f32; WCHUNK] = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];

/// Resamples columns `xa..xb` of row `y` through `m`, eight pixels at a time. Along a row the source point
/// moves linearly; for rotations under 7° and scale changes under 12 % the integer
/// parts ⌊sx⌋ − x and ⌊sy⌋ take at most two neighbouring values within eight pixels.
/// Each step loads the 3×(8 + 2) words around the step's taps as plain slices and
/// picks each lane's 2×2 taps with selects (no gathers), in one of four variants
/// depending on which integer part varies. Steps that leave the frame, or maps beyond
/// those bounds, take the general per-pixel path ([`warp_pixel`]).
#[allow(clippy::too_many_arguments)]
fn warp_row(
    plane: &[u32],
    w: usize,
    h: usize,
    y: usize,
    m: &Affine,
    row: &[u32],
    xa: usize,
    xb: usize,
    s: &mut [u32],
    d: &mut [u32],
) {
    let yf = y as f32;
    let (bx, by) = (m.a12 * yf + m.tx, m.a22 * yf + m.ty);
    let src = |x: usize| (m.a11 * fidx(x) + bx, m.a21 * fidx(x) + by);
    let n = xb.min(w).min(row.len()).min(s.len()).min(d.len());
    let mut x = xa;
    while x + WCHUNK <= n {
        // integer parts at both ends of the step (monotone in between)
        let (sx0, sy0) = src(x);
        let (sx1, sy1) = src(x + WCHUNK - 1);
        let ok = sx0 >= 0.0 && sx1 >= 0.0 && sy0 >= 0.0 && sy1 >= 0.0;
        let done = ok && {
            // non-negative here; u32 saturates like usize for the checks below, and
            // converts in one instruction
            let k0 = sx0 as u32 as isize - x as isize;
            let k1 = sx1 as u32 as isize - (x + WCHUNK - 1) as isize;
            let (i0, i1) = (sy0 as u32 as usize, sy1 as u32 as usize);
            let kx = k0.min(k1);
            let iy = i0.min(i1);
            let vx = k0 != k1;
            let vy = i0 != i1;
            // taps up to column x + kx + WCHUNK + 1 and row iy + 2 (iy + 1 if fixed)
            let fits = k0.abs_diff(k1) <= 1
                && i0.abs_diff(i1) <= 1
                && x as isize + kx >= 0
                && ((x as isize + kx) as usize) + WCHUNK + 1 < w
                && iy + 1 + (vy as usize) < h;
            fits && {
                let c0 = (x as isize + kx) as usize;
                let args = (plane, w, m, bx, by, x, c0, iy, row, &mut *s, &mut *d);
                match (vx, vy) {
                    (false, false) => warp_step::<false, false>(args),
                    (true, false) => warp_step::<true, false>(args),
                    (false, true) => warp_step::<false, true>(args),
                    (true, true) => warp_step::<true, true>(args),
                }
            }
        };
        #[cfg(test)]
        if done {
            tests::VECTOR_STEPS.fetch_add(1, core::sync::atomic::Ordering::Relaxed);
        }
        if !done {
            for xx in x..x + WCHUNK {
                let (sx, sy) = src(xx);
                let (a, b) = warp_pixel(plane, w, h, sx, sy, row[xx]);
                s[xx] = a;
                d[xx] = b;
            }
        }
        x += WCHUNK;
    }
    for xx in x..n {
        let (sx, sy) = src(xx);
        let (a, b) = warp_pixel(plane, w, h, sx, sy, row[xx]);
        s[xx] = a;
        d[xx] = b;
    }
}

/// Arguments of [`warp_step`]: plane, width, map, row offsets bx/by, first pixel x,
/// first tap column, first tap row, the current-frame row, S and D outputs.
type StepArgs<'a> = (
    &'a [u32],
    usize,
    &'a Affine,
    f32,
    f32,
    usize,
    usize,
    usize,
    &'a [u32],
    &'a mut [u32],
    &'a mut [u32],
);

/// One eight-pixel step of [`warp_row`]: pixels x..x+8, taps from column `c0` and row
/// `iy`; `VX`/`VY`: whether the column/row offset steps by one inside the step.
/// Returns false (nothing written) if a slice is short, which the caller's checks
/// rule out.
#[inline(always)]
fn warp_step<const VX: bool, const VY: bool>(a: StepArgs<'_>) -> bool {
    let (plane, w, m, bx, by, x, c0, iy, row, s, d) = a;
    let r = |k: usize, o: usize| arr8(plane, (iy + k) * w + c0 + o);
    let (Some(a00), Some(a01), Some(a10), Some(a11), Some(cc)) =
        (r(0, 0), r(0, 1), r(1, 0), r(1, 1), arr8(row, x))
    else {
        return false;
    };
    // the extra column and row only when they are used
    let (Some(a02), Some(a12)) = (if VX {
        (r(0, 2), r(1, 2))
    } else {
        (Some(a01), Some(a11))
    }) else {
        return false;
    };
    let (Some(a20), Some(a21), Some(a22)) = (if VY {
        (r(2, 0), r(2, 1), if VX { r(2, 2) } else { r(2, 1) })
    } else {
        (Some(a10), Some(a11), Some(a12))
    }) else {
        return false;
    };
    let (kx, iyf) = (fidx(c0) - fidx(x), fidx(iy));
    let x0f = fidx(x);
    let mut sv = [0u32; WCHUNK];
    let mut dv = [0u32; WCHUNK];
    for l in 0..WCHUNK {
        // = (x + l) as f32 (exact below 2^24), without a per-lane u64 conversion
        let xf = x0f + LANE_OFFSET[l];
        let fx = m.a11 * xf + bx - (xf + kx);
        let fy = m.a21 * xf + by - iyf;
        // step to the next column / row where the lane's integer part is one more;
        // branch-free (masks), so every variant vectorises alike
        let cx = (VX && fx >= 1.0) as u32;
        let cy = (VY && fy >= 1.0) as u32;
        let fx = clamp01(fx - cx as i32 as f32);
        let fy = clamp01(fy - cy as i32 as f32);
        let (mx, my) = (0u32.wrapping_sub(cx), 0u32.wrapping_sub(cy));
        let selx = |p: u32, q: u32| p ^ ((p ^ q) & mx);
        let sely = |p: u32, q: u32| p ^ ((p ^ q) & my);
        let t0 = selx(a00[l], a01[l]);
        let t1 = selx(a01[l], a02[l]);
        let m0 = selx(a10[l], a11[l]);
        let m1 = selx(a11[l], a12[l]);
        let b0 = selx(a20[l], a21[l]);
        let b1 = selx(a21[l], a22[l]);
        let (p00, p01) = (sely(t0, m0), sely(t1, m1));
        let (p10, p11) = (sely(m0, b0), sely(m1, b1));
        let v = fix;
        let top = v(p00) + fx * (v(p01) - v(p00));
        let bot = v(p10) + fx * (v(p11) - v(p10));
        let val = (top + fy * (bot - top)) * UNIT;
        let b = fix(cc[l] >> 16) * UNIT;
        // a tainted tap makes the pixel NaN: its bits ORed with a quiet NaN's (some NaN,
        // which is all the accumulation tests for; one OR instead of a blend)
        let bad = (p00 | p01 | p10 | p11 | cc[l] >> 16) & TAINT != 0;
        let nan = f32::NAN.to_bits() & 0u32.wrapping_sub(bad as u32);
        sv[l] = (val + b).to_bits() | nan;
        dv[l] = (val - b).to_bits() | nan;
    }
    match (s.get_mut(x..x + WCHUNK), d.get_mut(x..x + WCHUNK)) {
        (Some(so), Some(dout)) => {
            so.copy_from_slice(&sv);
            dout.copy_from_slice(&dv);
            true
        }
        _ => false,
    }
}

/// `math::clamp(x, 0.0, 1.0)` for the non-NaN fractions of [`warp_step`] (its callers'
/// checks keep the source points finite), written as two compare-and-picks that map to
/// one SIMD max and one min each (`math::clamp` sends NaN to 0, which costs blends).
#[inline(always)]
fn clamp01(x: f32) -> f32 {
    let x = if x < 0.0 { 0.0 } else { x };
    if x > 1.0 {
        1.0
    } else {
        x
    }
}

#[inline(always)]
fn arr8(v: &[u32], s: usize) -> Option<&[u32; WCHUNK]> {
    v.get(s..s + WCHUNK).and_then(|c| c.try_into().ok())
}

/// Accumulates the interior of one row (x = 1..w−1) into `m`.
///
/// `up`, `mid`, `dn`: S on rows y−1, y, y+1; `d`: D on row y; `ys`: the row's scaled
/// y coordinate; `f`: the level frame; `inv_c2`: robust weight parameter (0 = off).
/// `check`: rows may hold NaN (unusable pixels); without it they must not.
#[allow(clippy::too_many_arguments)]
pub fn accumulate_row(
    up: &[u32],
    mid: &[u32],
    dn: &[u32],
    d: &[u32],
    ys: f32,
    f: &Frame,
    inv_c2: f32,
    check: bool,
    m: &mut Moments,
) {
    // one specialised loop per case: the plain thesis pass has neither the division of
    // the robust weight nor the NaN tests
    match (inv_c2 > 0.0, check) {
        (true, _) => accumulate::<true, true>(up, mid, dn, d, ys, f, inv_c2, m),
        (false, true) => accumulate::<false, true>(up, mid, dn, d, ys, f, inv_c2, m),
        (false, false) => accumulate::<false, false>(up, mid, dn, d, ys, f, inv_c2, m),
    }
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn accumulate<const ROBUST: bool, const CHECK: bool>(
    up: &[u32],
    mid: &[u32],
    dn: &[u32],
    d: &[u32],
    ys: f32,
    f: &Frame,
    inv_c2: f32,
    m: &mut Moments,
) {
    let w = mid.len();
    if w < 3 || up.len() < w || dn.len() < w || d.len() < w {
        return;
    }
    let n = w - 2;
    let right = &mid[2..];
    let left = &mid[..n];
    let up = &up[1..1 + n];
    let dn = &dn[1..1 + n];
    let d = &d[1..1 + n];
    let dx = 1.0 / f.norm;
    let x0 = (1.0 - f.cx) * dx;
    let mut acc = [[0f32; LANES]; NACC];
    let mut lane_x = [0f32; LANES];
    for (l, v) in lane_x.iter_mut().enumerate() {
        *v = x0 + l as f32 * dx;
    }
    let step = LANES as f32 * dx;
    let chunks = n / LANES;
    #[cfg(not(target_arch = "arm"))]
    {
        for c in 0..chunks {
            let o = c * LANES;
            let (r8, l8) = (&right[o..o + LANES], &left[o..o + LANES]);
            let (u8, d8, t8) = (&up[o..o + LANES], &dn[o..o + LANES], &d[o..o + LANES]);
            let base = fidx(c) * step;
            for l in 0..LANES {
                let xs = lane_x[l] + base;
                let gx = 0.25 * (f32::from_bits(r8[l]) - f32::from_bits(l8[l]));
                let gy = 0.25 * (f32::from_bits(d8[l]) - f32::from_bits(u8[l]));
                let gt = f32::from_bits(t8[l]);
                pixel::<ROBUST, CHECK>(&mut acc, l, xs, gx, gy, gt, inv_c2);
            }
        }
        for i in chunks * LANES..n {
            let xs = x0 + fidx(i) * dx;
            let gx = 0.25 * (f32::from_bits(right[i]) - f32::from_bits(left[i]));
            let gy = 0.25 * (f32::from_bits(dn[i]) - f32::from_bits(up[i]));
            pixel::<ROBUST, CHECK>(&mut acc, 0, xs, gx, gy, f32::from_bits(d[i]), inv_c2);
        }
    }
    // on the Cortex-M (no SIMD) the 8 x 15 running sums cannot stay in registers across
    // the lanes: one lane at a time keeps its 15 in registers. Each lane's sums receive
    // the same pixels in the same order (and lane 0 the tail after them), so the sums
    // are the same bits.
    #[cfg(target_arch = "arm")]
    {
        let rows = (right, left, up, dn, d);
        lane_sums::<ROBUST, CHECK, 0>(rows, (lane_x[0], step), inv_c2, &mut acc);
        lane_sums::<ROBUST, CHECK, 1>(rows, (lane_x[1], step), inv_c2, &mut acc);
        lane_sums::<ROBUST, CHECK, 2>(rows, (lane_x[2], step), inv_c2, &mut acc);
        lane_sums::<ROBUST, CHECK, 3>(rows, (lane_x[3], step), inv_c2, &mut acc);
        lane_sums::<ROBUST, CHECK, 4>(rows, (lane_x[4], step), inv_c2, &mut acc);
        lane_sums::<ROBUST, CHECK, 5>(rows, (lane_x[5], step), inv_c2, &mut acc);
        lane_sums::<ROBUST, CHECK, 6>(rows, (lane_x[6], step), inv_c2, &mut acc);
        lane_sums::<ROBUST, CHECK, 7>(rows, (lane_x[7], step), inv_c2, &mut acc);
        let mut a = [0f32; NACC];
        for (k, s) in a.iter_mut().enumerate() {
            *s = acc.get(k).map_or(0.0, |r| r[0]);
        }
        for i in chunks * LANES..n {
            let xs = x0 + fidx(i) * dx;
            let at = |r: &[u32]| r.get(i).map_or(0.0, |&v| f32::from_bits(v));
            let gx = 0.25 * (at(right) - at(left));
            let gy = 0.25 * (at(dn) - at(up));
            add_terms::<ROBUST, CHECK>(&mut a, terms::<ROBUST, CHECK>(xs, gx, gy, at(d), inv_c2));
        }
        for (r, &v) in acc.iter_mut().zip(a.iter()) {
            r[0] = v;
        }
    }
    let mut s = [0f32; NACC];
    for (t, a) in s.iter_mut().zip(acc.iter()) {
        *t = a.iter().sum();
    }
    let y2 = ys * ys;
    for q in 0..3 {
        let (s0, s1, s2) = (s[3 * q], s[3 * q + 1], s[3 * q + 2]);
        let mq = &mut m.q[q];
        mq[0] += s0;
        mq[1] += s1;
        mq[2] += ys * s0;
        mq[3] += s2;
        mq[4] += ys * s1;
        mq[5] += y2 * s0;
    }
    for r in 0..2 {
        let (t0, t1) = (s[9 + 2 * r], s[10 + 2 * r]);
        let mr = &mut m.r[r];
        mr[0] += t0;
        mr[1] += t1;
        mr[2] += ys * t0;
    }
    m.weight += if ROBUST || CHECK { s[13] } else { fidx(n) };
    m.residual += s[14];
}

#[inline(always)]
#[cfg_attr(target_arch = "arm", allow(dead_code))]
fn pixel<const ROBUST: bool, const CHECK: bool>(
    acc: &mut [[f32; LANES]; NACC],
    l: usize,
    xs: f32,
    gx: f32,
    gy: f32,
    gt: f32,
    inv_c2: f32,
) {
    // NaN anywhere (tainted or outside) makes the pixel unusable
    let ok = !CHECK || !(gx.is_nan() || gy.is_nan() || gt.is_nan());
    let gx = if ok { gx } else { 0.0 };
    let gy = if ok { gy } else { 0.0 };
    let gt = if ok { gt } else { 0.0 };
    let w = match (ok, ROBUST) {
        (false, _) => 0.0,
        (true, true) => robust_weight(gt, inv_c2),
        (true, false) => 1.0,
    };
    let wgx = w * gx;
    let wgy = w * gy;
    let qxx = wgx * gx;
    let qxy = wgx * gy;
    let qyy = wgy * gy;
    let rx = wgx * gt;
    let ry = wgy * gt;
    let x2 = xs * xs;
    acc[0][l] += qxx;
    acc[1][l] += xs * qxx;
    acc[2][l] += x2 * qxx;
    acc[3][l] += qxy;
    acc[4][l] += xs * qxy;
    acc[5][l] += x2 * qxy;
    acc[6][l] += qyy;
    acc[7][l] += xs * qyy;
    acc[8][l] += x2 * qyy;
    acc[9][l] += rx;
    acc[10][l] += xs * rx;
    acc[11][l] += ry;
    acc[12][l] += xs * ry;
    // Σw counts the pixels when every weight is 1 (the sums are exact integers, so the
    // count is added per row instead)
    if ROBUST || CHECK {
        acc[13][l] += w;
    }
    acc[14][l] += w * gt * gt;
}

/// One pixel's increments of the row's running sums, in the order of [`NACC`]: the
/// Cortex-M path's copy of [`pixel`]'s expressions (x86 keeps `pixel`'s direct form,
/// which it vectorises better; the test `terms_are_pixels_increments` holds the two to
/// the same bits).
#[cfg_attr(not(any(target_arch = "arm", test)), allow(dead_code))]
#[inline(always)]
fn terms<const ROBUST: bool, const CHECK: bool>(
    xs: f32,
    gx: f32,
    gy: f32,
    gt: f32,
    inv_c2: f32,
) -> [f32; NACC] {
    // NaN anywhere (tainted or outside) makes the pixel unusable
    let ok = !CHECK || !(gx.is_nan() || gy.is_nan() || gt.is_nan());
    let gx = if ok { gx } else { 0.0 };
    let gy = if ok { gy } else { 0.0 };
    let gt = if ok { gt } else { 0.0 };
    let w = match (ok, ROBUST) {
        (false, _) => 0.0,
        (true, true) => robust_weight(gt, inv_c2),
        (true, false) => 1.0,
    };
    let wgx = w * gx;
    let wgy = w * gy;
    let qxx = wgx * gx;
    let qxy = wgx * gy;
    let qyy = wgy * gy;
    let rx = wgx * gt;
    let ry = wgy * gt;
    let x2 = xs * xs;
    [
        qxx,
        xs * qxx,
        x2 * qxx,
        qxy,
        xs * qxy,
        x2 * qxy,
        qyy,
        xs * qyy,
        x2 * qyy,
        rx,
        xs * rx,
        ry,
        xs * ry,
        w,
        w * gt * gt,
    ]
}

/// Five rows of one pass: S(x+1), S(x−1), S(y−1), S(y+1), D, from the row's first inner
/// pixel.
type Rows5<'a> = (&'a [u32], &'a [u32], &'a [u32], &'a [u32], &'a [u32]);

/// Adds one pixel's [`terms`] to a lane's running sums (Σw only when it is kept).
#[cfg_attr(not(any(target_arch = "arm", test)), allow(dead_code))]
#[inline(always)]
fn add_terms<const ROBUST: bool, const CHECK: bool>(a: &mut [f32; NACC], t: [f32; NACC]) {
    for (k, (s, v)) in a.iter_mut().zip(t).enumerate() {
        if k != 13 || ROBUST || CHECK {
            *s += v;
        }
    }
}

/// Lane `L`'s running sums over the row's whole chunks (the Cortex-M path of
/// [`accumulate`]): pixel `c·LANES + L` of each chunk c, in order.
#[cfg_attr(not(target_arch = "arm"), allow(dead_code))]
#[inline(always)]
fn lane_sums<const ROBUST: bool, const CHECK: bool, const L: usize>(
    (right, left, up, dn, d): Rows5<'_>,
    (lx, step): (f32, f32),
    inv_c2: f32,
    acc: &mut [[f32; LANES]; NACC],
) {
    let mut a = [0f32; NACC];
    let rows = (right.chunks_exact(LANES).zip(left.chunks_exact(LANES)))
        .zip(up.chunks_exact(LANES).zip(dn.chunks_exact(LANES)))
        .zip(d.chunks_exact(LANES));
    for (c, (((r, l), (u, dv)), t)) in rows.enumerate() {
        let (Ok(r), Ok(l), Ok(u), Ok(dv), Ok(t)) = (
            <&[u32; LANES]>::try_from(r),
            <&[u32; LANES]>::try_from(l),
            <&[u32; LANES]>::try_from(u),
            <&[u32; LANES]>::try_from(dv),
            <&[u32; LANES]>::try_from(t),
        ) else {
            continue;
        };
        let xs = lx + fidx(c) * step;
        let gx = 0.25 * (f32::from_bits(r[L]) - f32::from_bits(l[L]));
        let gy = 0.25 * (f32::from_bits(dv[L]) - f32::from_bits(u[L]));
        add_terms::<ROBUST, CHECK>(
            &mut a,
            terms::<ROBUST, CHECK>(xs, gx, gy, f32::from_bits(t[L]), inv_c2),
        );
    }
    for (r, &v) in acc.iter_mut().zip(a.iter()) {
        r[L] = v;
    }
}

/// Linear polynomial c1 + cx·x + cy·y as (c1, cx, cy).
type Lin = (f32, f32, f32);

/// The x- and y-gradient coefficient vectors a and b of the row m = Gx·a + Gy·b.
const A: [Lin; 6] = [
    (1.0, 0.0, 0.0),
    (0.0, 0.0, 0.0),
    (0.0, 1.0, 0.0),
    (0.0, 0.0, -1.0),
    (0.0, 1.0, 0.0),
    (0.0, 0.0, 1.0),
];
const B: [Lin; 6] = [
    (0.0, 0.0, 0.0),
    (1.0, 0.0, 0.0),
    (0.0, 0.0, 1.0),
    (0.0, 1.0, 0.0),
    (0.0, 0.0, -1.0),
    (0.0, 1.0, 0.0),
];

/// Σ_p coef(u·v)[p]·mom[p] over the monomials {1, x, y, x², xy, y²}.
fn dot_product_poly(u: Lin, v: Lin, mom: &[f32; 6]) -> f32 {
    let c = [
        u.0 * v.0,
        u.0 * v.1 + u.1 * v.0,
        u.0 * v.2 + u.2 * v.0,
        u.1 * v.1,
        u.1 * v.2 + u.2 * v.1,
        u.2 * v.2,
    ];
    c.iter().zip(mom).map(|(a, b)| a * b).sum()
}

impl Moments {
    /// The normal equations N f = rhs (thesis eq. 2.4 premultiplied by mᵀ).
    pub fn normal_equations(&self) -> ([[f32; 6]; 6], [f32; 6]) {
        let mut n = [[0f32; 6]; 6];
        for i in 0..6 {
            for j in i..6 {
                let v = dot_product_poly(A[i], A[j], &self.q[0])
                    + dot_product_poly(A[i], B[j], &self.q[1])
                    + dot_product_poly(B[i], A[j], &self.q[1])
                    + dot_product_poly(B[i], B[j], &self.q[2]);
                n[i][j] = v;
                n[j][i] = v;
            }
        }
        let mut rhs = [0f32; 6];
        for (i, r) in rhs.iter_mut().enumerate() {
            let lin = |u: Lin, mom: &[f32; 3]| u.0 * mom[0] + u.1 * mom[1] + u.2 * mom[2];
            *r = -(lin(A[i], &self.r[0]) + lin(B[i], &self.r[1]));
        }
        (n, rhs)
    }

    /// Mean gradient energy (Gx² + Gy²) of the weighted pixels, in (gray levels/px)².
    pub fn energy(&self) -> f32 {
        if self.weight > 0.0 {
            (self.q[0][0] + self.q[2][0]) / self.weight
        } else {
            0.0
        }
    }
}

/// Runs a whole pass over a level: row `y` of S/D is filled one row ahead into a
/// three-row ring (`ring`: `6·w` floats' worth of words), then accumulated.
#[allow(clippy::too_many_arguments)]
pub fn pass(
    plane: &[u32],
    w: usize,
    h: usize,
    warp: Option<&Affine>,
    f: &Frame,
    inv_c2: f32,
    tainted: bool,
    ring: &mut [u32],
) -> Moments {
    // NaN can only come from taint or from resampling outside the frame
    let check = tainted || warp.is_some();
    let mut m = Moments::default();
    if w < 3 || h < 3 || ring.len() < 6 * w || plane.len() < w * h {
        return m;
    }
    let ring = &mut ring[..6 * w];
    fill_slot(ring, w, 0, plane, h, warp);
    fill_slot(ring, w, 1, plane, h, warp);
    for y in 1..h - 1 {
        fill_slot(ring, w, y + 1, plane, h, warp);
        let ys = (y as f32 - f.cy) / f.norm;
        let row = |k: usize| &ring[(k % 3) * w..(k % 3 + 1) * w];
        let d = &ring[(3 + y % 3) * w..(4 + y % 3) * w];
        accumulate_row(
            row(y - 1),
            row(y),
            row(y + 1),
            d,
            ys,
            f,
            inv_c2,
            check,
            &mut m,
        );
    }
    m
}

/// Rows per block of [`pass_blocks`] (the interior rows 1 + 8b .. 9 + 8b form band b).
pub const BLOCK_ROWS: usize = 16;

/// Most runs of selected spans in one band (64 spans, every other one selected).
const MAX_RUNS: usize = 32;

/// [`pass`] over selected blocks only: band b (interior rows 1 + 8b .. 9 + 8b) covers
/// the `span`-column spans j whose bit j is set in `masks[2b] | masks[2b + 1] << 32`.
/// Per band, the rows above and below are resampled too (S is needed there for Gy), on
/// the selected columns plus one on each side (for Gx): a band costs
/// (8 + 2) / 8 of its pixels. The sums are those of [`pass`] over the selected
/// pixels, in a different order.
#[allow(clippy::too_many_arguments)]
pub fn pass_blocks(
    plane: &[u32],
    w: usize,
    h: usize,
    warp: Option<&Affine>,
    f: &Frame,
    inv_c2: f32,
    tainted: bool,
    ring: &mut [u32],
    masks: &[u32],
    span: usize,
) -> Moments {
    let check = tainted || warp.is_some();
    let mut m = Moments::default();
    if w < 3 || h < 3 || span == 0 || ring.len() < 6 * w || plane.len() < w * h {
        return m;
    }
    let ring = &mut ring[..6 * w];
    for (b, pair) in masks.chunks_exact(2).enumerate() {
        let mask = pair[0] as u64 | (pair[1] as u64) << 32;
        let y0 = 1 + b * BLOCK_ROWS;
        if y0 >= h - 1 {
            break;
        }
        if mask == 0 {
            continue;
        }
        let y1 = (y0 + BLOCK_ROWS).min(h - 1);
        // runs of consecutive selected spans, as interior column ranges
        let mut runs = [(0usize, 0usize); MAX_RUNS];
        let mut nr = 0;
        let mut j = 0;
        while j < 64 && nr < MAX_RUNS {
            if (mask >> j) & 1 == 0 {
                j += 1;
                continue;
            }
            let first = j;
            while j < 64 && (mask >> j) & 1 == 1 {
                j += 1;
            }
            let (xa, xb) = ((first * span).max(1), (j * span).min(w - 1));
            if xa < xb {
                runs[nr] = (xa, xb);
                nr += 1;
            }
        }
        let runs = &runs[..nr];
        let fill = |ring: &mut [u32], y: usize| {
            let k = y % 3;
            let (s_rows, d_rows) = ring.split_at_mut(3 * w);
            for &(xa, xb) in runs {
                fill_range(
                    plane,
                    w,
                    h,
                    y,
                    warp,
                    xa - 1,
                    xb + 1,
                    &mut s_rows[k * w..(k + 1) * w],
                    &mut d_rows[k * w..(k + 1) * w],
                );
            }
        };
        fill(ring, y0 - 1);
        fill(ring, y0);
        for y in y0..y1 {
            fill(ring, y + 1);
            let ys = (y as f32 - f.cy) / f.norm;
            for &(xa, xb) in runs {
                // columns xa − 1 ..= xb: the accumulation's interior is xa..xb
                let row = |k: usize| &ring[(k % 3) * w + xa - 1..(k % 3) * w + xb + 1];
                let d = &ring[(3 + y % 3) * w + xa - 1..(3 + y % 3) * w + xb + 1];
                let fr = Frame {
                    cx: f.cx - fidx(xa - 1),
                    ..*f
                };
                accumulate_row(
                    row(y - 1),
                    row(y),
                    row(y + 1),
                    d,
                    ys,
                    &fr,
                    inv_c2,
                    check,
                    &mut m,
                );
            }
        }
    }
    m
}

/// Fills ring slot `y % 3` (S in the first three rows, D in the last three).
fn fill_slot(ring: &mut [u32], w: usize, y: usize, plane: &[u32], h: usize, warp: Option<&Affine>) {
    let k = y % 3;
    let (s_rows, d_rows) = ring.split_at_mut(3 * w);
    fill_row(
        plane,
        w,
        h,
        y,
        warp,
        &mut s_rows[k * w..(k + 1) * w],
        &mut d_rows[k * w..(k + 1) * w],
    );
}

/// The reference: builds each row m explicitly and accumulates N and b in f64, over the
/// same resampled rows as [`pass`].
#[cfg(test)]
pub fn naive_pass(
    plane: &[u32],
    w: usize,
    h: usize,
    warp: Option<&Affine>,
    f: &Frame,
    inv_c2: f32,
) -> ([[f64; 6]; 6], [f64; 6]) {
    naive_pass_where(plane, w, h, warp, f, inv_c2, |_, _| true)
}

/// [`naive_pass`] over the pixels (x, y) where `keep(x, y)`.
#[cfg(test)]
pub fn naive_pass_where(
    plane: &[u32],
    w: usize,
    h: usize,
    warp: Option<&Affine>,
    f: &Frame,
    inv_c2: f32,
    keep: impl Fn(usize, usize) -> bool,
) -> ([[f64; 6]; 6], [f64; 6]) {
    use crate::test_buf::TestBuf;
    let mut s = TestBuf::new(0f32, w * h);
    let mut d = TestBuf::new(0f32, w * h);
    let (mut sb, mut db) = (TestBuf::new(0u32, w), TestBuf::new(0u32, w));
    for y in 0..h {
        fill_row(plane, w, h, y, warp, &mut sb, &mut db);
        for x in 0..w {
            s[y * w + x] = f32::from_bits(sb[x]);
            d[y * w + x] = f32::from_bits(db[x]);
        }
    }
    let mut n = [[0f64; 6]; 6];
    let mut b = [0f64; 6];
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let gx = 0.25 * (s[y * w + x + 1] - s[y * w + x - 1]);
            let gy = 0.25 * (s[(y + 1) * w + x] - s[(y - 1) * w + x]);
            let gt = d[y * w + x];
            if gx.is_nan() || gy.is_nan() || gt.is_nan() || !keep(x, y) {
                continue;
            }
            let wt = robust_weight(gt, inv_c2) as f64;
            let xs = ((x as f32 - f.cx) / f.norm) as f64;
            let ys = ((y as f32 - f.cy) / f.norm) as f64;
            let (gx, gy, gt) = (gx as f64, gy as f64, gt as f64);
            let row = [
                gx,
                gy,
                xs * gx + ys * gy,
                xs * gy - ys * gx,
                xs * gx - ys * gy,
                ys * gx + xs * gy,
            ];
            for i in 0..6 {
                for j in 0..6 {
                    n[i][j] += wt * row[i] * row[j];
                }
                b[i] -= wt * row[i] * gt;
            }
        }
    }
    (n, b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_buf::TestBuf;
    use core::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn terms_are_pixels_increments() {
        // random pixels (NaN, zero and robust weights included), through `pixel` into a
        // lane and through `terms` + `add_terms`: the same running sums, bit for bit
        fn run<const R: bool, const C: bool>() {
            let mut s = 99u32;
            let mut rnd = || {
                s = s.wrapping_mul(1103515245).wrapping_add(12345);
                ((s >> 8) % 2001) as f32 / 100.0 - 10.0
            };
            let mut acc = [[0f32; LANES]; NACC];
            let mut a = [0f32; NACC];
            for i in 0..2000 {
                let (xs, gx, gy) = (rnd() / 10.0, rnd(), rnd());
                let gt = if C && i % 37 == 0 { f32::NAN } else { rnd() };
                pixel::<R, C>(&mut acc, 2, xs, gx, gy, gt, 0.02);
                add_terms::<R, C>(&mut a, terms::<R, C>(xs, gx, gy, gt, 0.02));
            }
            for (k, row) in acc.iter().enumerate() {
                assert_eq!(row[2].to_bits(), a[k].to_bits(), "sum {k} ({R}, {C})");
            }
        }
        run::<true, true>();
        run::<false, true>();
        run::<false, false>();
    }

    /// Eight-pixel steps resampled on the vector path (counted in tests only).
    pub static VECTOR_STEPS: AtomicUsize = AtomicUsize::new(0);

    #[test]
    fn vector_resampling_equals_per_pixel_resampling() {
        let (w, h) = (97, 41);
        // a smooth plane with a few tainted words in both halves
        let mut plane = TestBuf::new(0u32, w * h);
        for (i, p) in plane.iter_mut().enumerate() {
            let (x, y) = ((i % w) as f32, (i / w) as f32);
            let a = (16000.0 + 9000.0 * crate::math::sin(0.3 * x + 0.2 * y)) as u32;
            let b = (16000.0 + 9000.0 * crate::math::cos(0.25 * x - 0.1 * y)) as u32;
            *p = a | b << 16;
            if i % 331 == 7 {
                *p |= TAINT;
            }
            if i % 509 == 11 {
                *p |= TAINT << 16;
            }
        }
        let maps = [
            Affine::translation(3.25, -1.5),
            Affine::translation(-20.7, 8.1),
            Affine {
                a11: 1.05,
                a12: -0.087,
                a21: 0.087,
                a22: 1.05,
                tx: -4.0,
                ty: 2.0,
            },
            Affine {
                a11: 0.95,
                a12: 0.03,
                a21: -0.06,
                a22: 0.97,
                tx: 6.0,
                ty: -3.0,
            },
            Affine {
                a11: 1.0,
                a12: 0.0,
                a21: 0.0,
                a22: 1.0,
                tx: 0.0,
                ty: 0.5,
            },
        ];
        let (mut s, mut d) = (TestBuf::new(0u32, w), TestBuf::new(0u32, w));
        for m in &maps {
            let before = VECTOR_STEPS.load(Ordering::Relaxed);
            for y in 0..h {
                fill_row(&plane, w, h, y, Some(m), &mut s, &mut d);
                let row = &plane[y * w..(y + 1) * w];
                for x in 0..w {
                    let (sx, sy) = (
                        m.a11 * x as f32 + (m.a12 * y as f32 + m.tx),
                        m.a21 * x as f32 + (m.a22 * y as f32 + m.ty),
                    );
                    let (es, ed) = warp_pixel(&plane, w, h, sx, sy, row[x]);
                    let (gs, gd) = (f32::from_bits(s[x]), f32::from_bits(d[x]));
                    let (es, ed) = (f32::from_bits(es), f32::from_bits(ed));
                    assert_eq!(gs.is_nan(), es.is_nan(), "{m:?} ({x},{y})");
                    if !es.is_nan() {
                        // the same operations on the same values: equal to the bit
                        assert!(
                            gs.to_bits() == es.to_bits() && gd.to_bits() == ed.to_bits(),
                            "{m:?} ({x},{y}): {gs} vs {es}"
                        );
                    }
                }
            }
            // most steps of every map (5° rotation with 5 % zoom included) are vectorised
            let steps = VECTOR_STEPS.load(Ordering::Relaxed) - before;
            assert!(steps * 8 > w * h / 2, "{m:?}: {steps} vector steps");
        }
    }
}
