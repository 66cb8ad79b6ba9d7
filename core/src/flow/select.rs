//! Which pixels the finest level solves: a fixed budget of gradient-selected blocks.
//!
//! The full-resolution solve sets the estimate's accuracy, and it is the most expensive
//! pass (every pixel resampled, every pixel's equations accumulated). Most of its
//! information comes from the pixels with strong gradients: flat water or a flattened
//! background adds equations of noise only. So the level-0 interior is cut into blocks
//! of [`BLOCK_ROWS`] rows × [`span`] columns, each block is scored by the gradient
//! energy Σ (ΔxC)² + (ΔyC)² of the *current* frame on level 1 (a quarter of the pixels,
//! already despeckled, so marine snow does not attract the budget), and only the
//! highest-scoring fraction of the blocks is solved (`fine_fraction`; blocks without
//! any gradient never are). The budget is a count, so the work is bounded whatever the
//! frames hold. `lk::pass_blocks` solves the selected blocks.
//!
//! Cost: one pass over level 1 (vectorised: `i16` differences, `i16 × i16 → i32`
//! squares, a taint mask instead of a branch) and the selection of the k-th largest
//! block score (132 blocks at 340x185; level 1's selection, scored on level 2, has 36):
//! 0.39 M instructions per estimate for both on x86-64 with a full sort of the scores
//! (0.74 M before the vectorisation), less since session 14's O(n) selection.

use super::lk::BLOCK_ROWS;
use super::pyramid::{TAINT, VALUE_MASK};

/// Columns per block for a frame `w` wide: 32, doubled until a band's spans fit the
/// 64 bits of its mask. A multiple of the resampling's eight-pixel step.
pub const fn span(w: usize) -> usize {
    let mut s = 32;
    while s * 64 < w {
        s *= 2;
    }
    s
}

/// (spans per band, bands) of the level-0 interior of a `w`×`h` frame.
pub const fn grid(w: usize, h: usize) -> (usize, usize) {
    (
        w.div_ceil(span(w)),
        h.saturating_sub(2).div_ceil(BLOCK_ROWS),
    )
}

/// Scratch words of the selection: two words per block (scores and their sorted copy)
/// and two mask words per band.
pub const fn words(w: usize, h: usize) -> usize {
    let (s, b) = grid(w, h);
    2 * s * b + 2 * b
}

/// Scores the level-0 blocks of a `w`×`h` frame from its level-1 plane `l1`
/// (`lw`×`lh`) and selects the best ⌈`fraction`·blocks⌉ of those with any gradient.
/// Returns the band masks (`2·bands` words: bit j of `masks[2b] | masks[2b + 1] << 32`
/// selects span j of band b) and the number of blocks selected; `None` when `region`
/// is too small or the frame too wide for the masks.
pub fn select<'a>(
    l1: &[u32],
    lw: usize,
    lh: usize,
    w: usize,
    h: usize,
    fraction: f32,
    region: &'a mut [u32],
) -> Option<(&'a [u32], usize)> {
    let sp = span(w);
    let (spans, bands) = grid(w, h);
    let nb = spans * bands;
    if nb == 0 || spans > 64 || region.len() < words(w, h) || l1.len() < lw * lh || lw < 3 || lh < 3
    {
        return None;
    }
    let (scores, rest) = region.split_at_mut(nb);
    let (sorted, rest) = rest.split_at_mut(nb);
    let masks = &mut rest[..2 * bands];
    scores.fill(0);
    masks.fill(0);
    // level-1 pixel (x, y) sits at level-0 (2x, 2y); the current frame's 15-bit value
    // as i16, so that the differences below are i16 too (|Δ| ≤ 32767) and their squares
    // i16 × i16 → i32 products, which vectorise (SSE2 has no 32-bit lane multiply)
    let cur = |q: u32| ((q >> 16) & VALUE_MASK) as i16;
    for y in 1..lh - 1 {
        let band = ((2 * y - 1) / BLOCK_ROWS).min(bands - 1);
        let (up, mid, dn) = (
            &l1[(y - 1) * lw..y * lw],
            &l1[y * lw..(y + 1) * lw],
            &l1[(y + 1) * lw..(y + 2) * lw],
        );
        for j in 0..spans {
            let xa = (j * sp / 2).max(1);
            let xb = ((j + 1) * sp / 2).min(lw - 1);
            if xa >= xb {
                continue;
            }
            let s = &mut scores[band * spans + j];
            // each pixel adds g < 2^23, so a run of at most 512 pixels sums in u32
            // without wrapping; the runs' sums saturate into the score, which is then
            // min(Σ g, u32::MAX) in any order (all terms are non-negative)
            for a in (xa..xb).step_by(512) {
                let b = (a + 512).min(xb);
                let mut e = 0u32;
                for ((((&l, &c), &r), &u), &d) in mid[a - 1..b - 1]
                    .iter()
                    .zip(&mid[a..b])
                    .zip(&mid[a + 1..b + 1])
                    .zip(&up[a..b])
                    .zip(&dn[a..b])
                {
                    let bad = (l | c | r | u | d) & (TAINT | TAINT << 16);
                    let gx = cur(r).wrapping_sub(cur(l)) as i32;
                    let gy = cur(d).wrapping_sub(cur(u)) as i32;
                    // ≤ 2·32767² < 2^31; scaled down so a block's sum fits too
                    let g = ((gx * gx + gy * gy) as u32) >> 8;
                    // branch-free: tainted pixels add nothing
                    e = e.wrapping_add(g & 0u32.wrapping_sub((bad == 0) as u32));
                }
                *s = s.saturating_add(e);
            }
        }
    }
    // the k-th largest score is the threshold; blocks above it are taken, then blocks
    // at it in scan order until the budget is spent
    let f = crate::math::clamp(fraction, 0.0, 1.0);
    let k = ((f * nb as f32) as usize + 1).clamp(1, nb);
    // the k-th largest value, the one a full sort puts at nb − k (an O(nb) selection)
    sorted.copy_from_slice(scores);
    let (_, &mut kth, _) = sorted.select_nth_unstable(nb - k);
    let thr = kth.max(1);
    let mut taken = 0;
    for pass in 0..2 {
        for (i, &s) in scores.iter().enumerate() {
            let pick = if pass == 0 { s > thr } else { s == thr };
            if pick && taken < k {
                let (b, j) = (i / spans, i % spans);
                masks[2 * b + j / 32] |= 1 << (j % 32);
                taken += 1;
            }
        }
    }
    Some((masks, taken))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_buf::TestBuf;

    /// A level-1 plane whose current half is flat except for a bright square.
    fn plane_with_square(lw: usize, lh: usize, x0: usize, y0: usize) -> TestBuf<u32> {
        let mut p = TestBuf::new(0u32, lw * lh);
        for y in 0..lh {
            for x in 0..lw {
                let v = if (x0..x0 + 6).contains(&x) && (y0..y0 + 6).contains(&y) {
                    20000u32
                } else {
                    4000
                };
                p[y * lw + x] = v << 16 | 4000;
            }
        }
        p
    }

    #[test]
    fn selects_the_textured_blocks_within_the_budget() {
        let (w, h) = (340, 185);
        let (lw, lh) = (170, 93);
        let p = plane_with_square(lw, lh, 60, 40);
        let mut region = TestBuf::new(0u32, words(w, h));
        let (masks, taken) = select(&p, lw, lh, w, h, 0.5, &mut region).unwrap();
        let (spans, bands) = grid(w, h);
        assert_eq!((spans, bands), (11, 183usize.div_ceil(BLOCK_ROWS)));
        // only the blocks around the square's edges have any gradient
        assert!(taken > 0 && taken < 10, "{taken}");
        let mut n = 0;
        for b in 0..bands {
            let mask = masks[2 * b] as u64 | (masks[2 * b + 1] as u64) << 32;
            for j in 0..spans {
                if mask >> j & 1 == 1 {
                    n += 1;
                    // level-0 block rows, columns 32j .. 32j + 32 overlap the
                    // square's level-0 extent (118..132 × 78..92) ± 2
                    let (ya, yb) = (1 + BLOCK_ROWS * b, 1 + BLOCK_ROWS * (b + 1));
                    let (xa, xb) = (32 * j, 32 * j + 32);
                    assert!(ya < 94 && yb > 76 && xa < 134 && xb > 116, "{b} {j}");
                }
            }
        }
        assert_eq!(n, taken);
        // a tiny budget takes exactly one block
        let (_, one) = select(&p, lw, lh, w, h, 0.0, &mut region).unwrap();
        assert_eq!(one, 1);
    }

    #[test]
    fn flat_and_tainted_planes_select_nothing() {
        let (w, h) = (340, 185);
        let (lw, lh) = (170, 93);
        let mut region = TestBuf::new(0u32, words(w, h));
        let flat = TestBuf::new(4000u32 << 16 | 4000, lw * lh);
        assert_eq!(select(&flat, lw, lh, w, h, 1.0, &mut region).unwrap().1, 0);
        let mut p = plane_with_square(lw, lh, 60, 40);
        for q in p.iter_mut() {
            *q |= TAINT << 16;
        }
        assert_eq!(select(&p, lw, lh, w, h, 1.0, &mut region).unwrap().1, 0);
    }

    #[test]
    fn budget_counts_blocks_of_a_textured_plane() {
        let (w, h) = (340, 185);
        let (lw, lh) = (170, 93);
        let mut p = TestBuf::new(0u32, lw * lh);
        for (i, q) in p.iter_mut().enumerate() {
            let v = (i * 7919 % 4001) as u32 + 8000;
            *q = v << 16 | v;
        }
        let mut region = TestBuf::new(0u32, words(w, h));
        let (spans, bands) = grid(w, h);
        let nb = spans * bands;
        for f in [0.1f32, 0.25, 0.5, 1.0] {
            let (_, taken) = select(&p, lw, lh, w, h, f, &mut region).unwrap();
            assert_eq!(taken, ((f * nb as f32) as usize + 1).min(nb), "{f}");
        }
    }

    /// The block scores directly: per pixel, saturating, as the module docs define them.
    fn naive_scores(l1: &[u32], lw: usize, lh: usize, w: usize, h: usize) -> TestBuf<u32> {
        let sp = span(w);
        let (spans, bands) = grid(w, h);
        let mut scores = TestBuf::new(0u32, spans * bands);
        let cur = |q: u32| ((q >> 16) & VALUE_MASK) as i64;
        for y in 1..lh - 1 {
            let band = ((2 * y - 1) / BLOCK_ROWS).min(bands - 1);
            for x in 1..lw - 1 {
                let j = 2 * x / sp;
                if j >= spans {
                    continue;
                }
                let at = |xx: usize, yy: usize| l1[yy * lw + xx];
                let taint = [
                    at(x - 1, y),
                    at(x, y),
                    at(x + 1, y),
                    at(x, y - 1),
                    at(x, y + 1),
                ]
                .iter()
                .any(|&q| q & (TAINT | TAINT << 16) != 0);
                let gx = cur(at(x + 1, y)) - cur(at(x - 1, y));
                let gy = cur(at(x, y + 1)) - cur(at(x, y - 1));
                let g = if taint {
                    0
                } else {
                    ((gx * gx + gy * gy) >> 8) as u32
                };
                let s = &mut scores[band * spans + j];
                *s = s.saturating_add(g);
            }
        }
        scores
    }

    #[test]
    fn block_scores_equal_the_naive_per_pixel_sums() {
        // random values over the whole 15-bit range (the largest squares), scattered
        // taint in both halves, widths whose spans end short of the level's edge
        for (w, h, seed) in [
            (340usize, 185usize, 1u32),
            (97, 41, 2),
            (64, 48, 3),
            (130, 35, 4),
        ] {
            let (lw, lh) = (w.div_ceil(2), h.div_ceil(2));
            let mut p = TestBuf::new(0u32, lw * lh);
            let mut st = seed.wrapping_mul(2_654_435_761) | 1;
            for q in p.iter_mut() {
                st ^= st << 13;
                st ^= st >> 17;
                st ^= st << 5;
                let (a, b) = (st & VALUE_MASK, (st >> 15) & VALUE_MASK);
                // every 64th word tainted in one half or the other
                let t = match st >> 30 {
                    0 if st & 0x3F00 == 0 => TAINT,
                    1 if st & 0x3F00 == 0 => TAINT << 16,
                    _ => 0,
                };
                *q = a | b << 16 | t;
            }
            let mut region = TestBuf::new(0u32, words(w, h));
            select(&p, lw, lh, w, h, 0.5, &mut region).unwrap();
            let want = naive_scores(&p, lw, lh, w, h);
            assert_eq!(&region[..want.len()], &want[..], "{w}x{h}");
            assert!(want.iter().any(|&s| s > 0));
        }
    }
}
