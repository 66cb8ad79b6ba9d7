//! The 6×6 normal equations: Gaussian elimination with partial pivoting (thesis
//! Algorithm 1 step 4) and a conditioning measure.
//!
//! **Conditioning.** The columns of the thesis's system have different units (pixels
//! for the translations, pixels × coordinate for the four linear terms), so the raw
//! eigenvalue spread says little. The matrix is first Jacobi-equilibrated,
//! Ñ = D·N·D with D = diag(N)^(−1/2) (unit diagonal: every column counts alike), and
//! its reciprocal condition number λmin/λmax is computed with cyclic Jacobi rotations
//! (a fixed 8 sweeps of 15 rotations: bounded work). It is 1 for perfectly independent
//! columns and 0 when some combination of the six parameters leaves the image
//! unchanged, e.g. sliding along a single straight edge (aperture problem).

use crate::math;

/// Solves `n·x = b` by Gaussian elimination with partial pivoting. `None` when a pivot
/// is zero or not finite (singular system).
pub fn solve6(mut n: [[f32; 6]; 6], mut b: [f32; 6]) -> Option<[f32; 6]> {
    for col in 0..6 {
        // the row with the largest entry in this column becomes the pivot row
        let mut piv = col;
        for r in col + 1..6 {
            if math::abs(n[r][col]) > math::abs(n[piv][col]) {
                piv = r;
            }
        }
        n.swap(col, piv);
        b.swap(col, piv);
        let p = n[col][col];
        if !p.is_finite() || p == 0.0 {
            return None;
        }
        for r in col + 1..6 {
            let f = n[r][col] / p;
            if f != 0.0 {
                for c in col..6 {
                    n[r][c] -= f * n[col][c];
                }
                b[r] -= f * b[col];
            }
        }
    }
    let mut x = [0f32; 6];
    for r in (0..6).rev() {
        let mut s = b[r];
        for c in r + 1..6 {
            s -= n[r][c] * x[c];
        }
        x[r] = s / n[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// √(max over the four corners of Jᵀ N⁻¹ J) for the displacement (vx, vy) of eq. 2.1 at
/// the corners (±a/2, ±b/2) of a frame `a`×`b` in the solve's scaled coordinates: the
/// standard deviation of a corner's displacement per unit residual standard deviation.
/// Infinite when N is singular.
pub fn corner_sigma(n: &[[f32; 6]; 6], a: f32, b: f32) -> f32 {
    let mut worst = 0f32;
    for (x, y) in [
        (0.5 * a, 0.5 * b),
        (-0.5 * a, 0.5 * b),
        (0.5 * a, -0.5 * b),
        (-0.5 * a, -0.5 * b),
    ] {
        // vx = f0 + (f2 + f4)x + (f5 − f3)y,  vy = f1 + (f5 + f3)x + (f2 − f4)y
        let jx = [1.0, 0.0, x, -y, x, y];
        let jy = [0.0, 1.0, y, x, -y, x];
        let mut var = 0.0;
        for j in [jx, jy] {
            match solve6(*n, j) {
                Some(z) => var += j.iter().zip(&z).map(|(a, b)| a * b).sum::<f32>(),
                None => return f32::INFINITY,
            }
        }
        worst = worst.max(var);
    }
    if worst.is_finite() && worst >= 0.0 {
        math::sqrt(worst)
    } else {
        f32::INFINITY
    }
}

/// Reciprocal condition number λmin/λmax of the Jacobi-equilibrated symmetric matrix
/// (0 when a diagonal entry is zero or anything is not finite).
pub fn rcond(n: &[[f32; 6]; 6]) -> f32 {
    let mut dinv = [0f32; 6];
    for i in 0..6 {
        let d = n[i][i];
        if !d.is_finite() || d <= 0.0 {
            return 0.0;
        }
        dinv[i] = 1.0 / math::sqrt(d);
    }
    let mut a = [[0f32; 6]; 6];
    for i in 0..6 {
        for j in 0..6 {
            a[i][j] = n[i][j] * dinv[i] * dinv[j];
        }
    }
    let ev = jacobi_eigenvalues(a);
    let (mut lo, mut hi) = (f32::INFINITY, 0f32);
    for &e in &ev {
        if !e.is_finite() {
            return 0.0;
        }
        lo = lo.min(e);
        hi = hi.max(e);
    }
    if hi > 0.0 {
        (lo / hi).max(0.0)
    } else {
        0.0
    }
}

/// Whether [`rcond`]`(n) >= min`, the solver's conditioning gate, without the
/// eigenvalues when a cheaper test proves it (about 1/30 of the work of `rcond`);
/// otherwise `rcond(n) >= min` itself. The two answers are the same, by this argument.
///
/// Let Ñ be the equilibrated matrix exactly as `rcond` forms it (unit diagonal, so
/// λmax(Ñ) ≥ 1) and G its largest absolute row sum, an upper bound of λmax(Ñ). The
/// test factors Ñ − μI, μ = (min + 10⁻⁴)·G·(1 + 10⁻³), as L·D·Lᵀ in f32 and passes only
/// if every pivot of D exceeds 10⁻⁵·G. A factorisation completed in floating point is
/// the exact one of Ñ − μI + E with ‖E‖₂ ≤ 6·γ₇·G < 3·10⁻⁶·G (Higham, *Accuracy and
/// Stability of Numerical Algorithms*, thm. 10.3, n = 6, u = 2⁻²⁴), and a positive
/// definite one of a perturbed matrix bounds λmin(Ñ) ≥ μ − ‖E‖₂ > min·G + 9.7·10⁻⁵·G.
/// Cyclic Jacobi's computed eigenvalues are within about 10⁻⁶·G of the exact ones
/// (Higham ch. 8; its 8 sweeps are more than f32 needs on a 6×6), so the λmin/λmax
/// that `rcond` returns is above min + 9·10⁻⁵ − 6·10⁻⁶·min: the gate passes in both.
/// Non-finite entries, a non-positive diagonal or an inconclusive factorisation fall
/// back to `rcond`. The test `rcond_gate_agrees_with_rcond` checks the two on matrices
/// at and around the threshold.
pub fn rcond_at_least(n: &[[f32; 6]; 6], min: f32) -> bool {
    proves_rcond_at_least(n, min) || rcond(n) >= min
}

/// The proof of [`rcond_at_least`]: `true` only when Ñ − μI factors with pivots above
/// the margin.
fn proves_rcond_at_least(n: &[[f32; 6]; 6], min: f32) -> bool {
    if !min.is_finite() {
        return false;
    }
    let mut dinv = [0f32; 6];
    for i in 0..6 {
        let d = n[i][i];
        if !d.is_finite() || d <= 0.0 {
            return false;
        }
        dinv[i] = 1.0 / math::sqrt(d);
    }
    // Ñ, the same products as `rcond`'s, and G
    let mut a = [[0f32; 6]; 6];
    let mut g = 0f32;
    for i in 0..6 {
        let mut row = 0f32;
        for j in 0..6 {
            a[i][j] = n[i][j] * dinv[i] * dinv[j];
            row += math::abs(a[i][j]);
        }
        if !row.is_finite() {
            return false;
        }
        g = g.max(row);
    }
    // G computed with rounding: 10⁻⁵ of slack makes it an upper bound still
    let g = g * (1.0 + 1e-5);
    let mu = (min.max(0.0) + 1e-4) * g * (1.0 + 1e-3);
    let tol = 1e-5 * g;
    // L·D·Lᵀ of Ñ − μI, L unit lower triangular (in `a`'s lower half), D in `d`
    let mut d = [0f32; 6];
    for k in 0..6 {
        let mut dk = a[k][k] - mu;
        for j in 0..k {
            dk -= a[k][j] * a[k][j] * d[j];
        }
        // NaN fails this too
        if dk.partial_cmp(&tol) != Some(core::cmp::Ordering::Greater) {
            return false;
        }
        d[k] = dk;
        for i in k + 1..6 {
            let mut v = a[i][k];
            for j in 0..k {
                v -= a[i][j] * a[k][j] * d[j];
            }
            a[i][k] = v / dk;
        }
    }
    true
}

/// Eigenvalues of a symmetric 6×6 matrix by cyclic Jacobi rotations (8 sweeps).
pub fn jacobi_eigenvalues(mut a: [[f32; 6]; 6]) -> [f32; 6] {
    for _ in 0..8 {
        let mut off = 0.0;
        for p in 0..6 {
            for q in p + 1..6 {
                off += a[p][q] * a[p][q];
            }
        }
        if off.is_nan() || off <= 1e-24 {
            break;
        }
        for p in 0..6 {
            for q in p + 1..6 {
                let apq = a[p][q];
                if math::abs(apq) < 1e-30 {
                    continue;
                }
                // rotation angle that zeroes a[p][q]
                let theta = (a[q][q] - a[p][p]) / (2.0 * apq);
                let t = if theta >= 0.0 {
                    1.0 / (theta + math::sqrt(1.0 + theta * theta))
                } else {
                    -1.0 / (-theta + math::sqrt(1.0 + theta * theta))
                };
                let c = 1.0 / math::sqrt(1.0 + t * t);
                let s = t * c;
                for k in 0..6 {
                    let akp = a[k][p];
                    let akq = a[k][q];
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..6 {
                    let apk = a[p][k];
                    let aqk = a[q][k];
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
            }
        }
    }
    [a[0][0], a[1][1], a[2][2], a[3][3], a[4][4], a[5][5]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partial_pivoting_solves_system_with_zero_leading_entry() {
        // a zero in n[0][0] defeats elimination without pivoting
        let mut n = [[0f32; 6]; 6];
        for i in 0..6 {
            for j in 0..6 {
                n[i][j] = if i == j {
                    4.0
                } else {
                    1.0 / (1.0 + (i + j) as f32)
                };
            }
        }
        n[0][0] = 0.0;
        let x_true = [1.0, -2.0, 0.5, 3.0, -1.0, 0.25];
        let mut b = [0f32; 6];
        for i in 0..6 {
            b[i] = (0..6).map(|j| n[i][j] * x_true[j]).sum();
        }
        let x = solve6(n, b).unwrap();
        for i in 0..6 {
            assert!(math::abs(x[i] - x_true[i]) < 1e-4, "{x:?}");
        }
    }

    #[test]
    fn singular_system_has_no_solution_and_zero_rcond() {
        let mut n = [[1f32; 6]; 6];
        n[0][0] = 2.0;
        assert!(solve6([[0.0; 6]; 6], [1.0; 6]).is_none());
        assert!(rcond(&n) < 1e-5);
        assert_eq!(rcond(&[[0.0; 6]; 6]), 0.0);
    }

    #[test]
    fn jacobi_finds_eigenvalues_of_known_matrix() {
        // diag(1..6) rotated by a Givens rotation in the (0,5) plane keeps its spectrum
        let mut a = [[0f32; 6]; 6];
        for i in 0..6 {
            a[i][i] = (i + 1) as f32;
        }
        let (c, s) = (0.8f32, 0.6f32);
        let (a00, a55) = (a[0][0], a[5][5]);
        a[0][0] = c * c * a00 + s * s * a55;
        a[5][5] = s * s * a00 + c * c * a55;
        a[0][5] = c * s * (a55 - a00);
        a[5][0] = a[0][5];
        let mut ev = jacobi_eigenvalues(a);
        ev.sort_by(|x, y| x.partial_cmp(y).unwrap());
        for (i, e) in ev.iter().enumerate() {
            assert!(math::abs(e - (i + 1) as f32) < 1e-4, "{ev:?}");
        }
    }

    #[test]
    fn rcond_gate_agrees_with_rcond() {
        // symmetric positive (semi)definite 6×6 matrices Q·diag(λ)·Qᵀ with column scales
        // over six decades, λmin/λmax from 0 to 1 and crowded near the gate's 10⁻³: the
        // gate and `rcond(n) >= min` agree on every one, and the proof decides most
        let mut s = 12345u32;
        let mut rnd = || {
            s = s.wrapping_mul(1103515245).wrapping_add(12345);
            (s >> 8) as f32 / (1u32 << 24) as f32
        };
        let (mut proved, mut total) = (0, 0);
        for case in 0..4000 {
            // a random orthogonal Q from Gram–Schmidt
            let mut q = [[0f32; 6]; 6];
            for i in 0..6 {
                for v in q[i].iter_mut() {
                    *v = rnd() - 0.5;
                }
                for j in 0..i {
                    let dot: f32 = (0..6).map(|k| q[i][k] * q[j][k]).sum();
                    for k in 0..6 {
                        q[i][k] -= dot * q[j][k];
                    }
                }
                let norm = math::sqrt((0..6).map(|k| q[i][k] * q[i][k]).sum::<f32>());
                for v in q[i].iter_mut() {
                    *v /= norm;
                }
            }
            let target = match case % 4 {
                0 => rnd(),
                1 => 1e-3 * (0.5 + rnd()),
                2 => 1e-3 * (0.99 + 0.02 * rnd()),
                _ => 1e-6 * rnd(),
            };
            let mut lam = [0f32; 6];
            for (i, l) in lam.iter_mut().enumerate() {
                *l = target
                    + (1.0 - target)
                        * if i == 0 {
                            0.0
                        } else if i == 5 {
                            1.0
                        } else {
                            rnd()
                        };
            }
            let scale: [f32; 6] = core::array::from_fn(|_| math::exp(6.0 * (rnd() - 0.5)));
            let mut n = [[0f32; 6]; 6];
            for i in 0..6 {
                for j in 0..6 {
                    let v: f32 = (0..6).map(|k| q[k][i] * lam[k] * q[k][j]).sum();
                    n[i][j] = v * scale[i] * scale[j];
                }
            }
            for min in [0.0, 1e-3, 0.01, 0.3] {
                let rc = rcond(&n);
                assert_eq!(rcond_at_least(&n, min), rc >= min, "case {case}, min {min}");
                // a comfortable margin (the bound uses G ≤ 6 for λmax): proved
                if rc >= 6.0 * (min + 1e-3) {
                    proved += proves_rcond_at_least(&n, min) as u32;
                    total += 1;
                }
            }
        }
        // the shortcut is taken for every comfortably conditioned system
        assert!(total > 1000 && proved == total, "{proved} of {total}");
        // and never for a failing one, nor for non-finite or singular input
        let mut bad = [[0f32; 6]; 6];
        assert!(!proves_rcond_at_least(&bad, 0.0));
        for (i, row) in bad.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        bad[2][3] = f32::NAN;
        assert!(!proves_rcond_at_least(&bad, 1e-3));
    }

    #[test]
    fn rcond_of_identity_is_one_and_ignores_column_scale() {
        let mut n = [[0f32; 6]; 6];
        for i in 0..6 {
            n[i][i] = [1.0, 10.0, 100.0, 1e3, 1e4, 1e5][i];
        }
        assert!(math::abs(rcond(&n) - 1.0) < 1e-6);
    }
}
