//! One particle-filter tracker of a straight edge (SPEC §3.8, thesis §3.2.6, Algorithm 6,
//! eqs. 3.3–3.8).
//!
//! A [`Filter`] carries up to [`N_MAX`] particles, each a candidate edge
//! (x, y, θ, l): centre, orientation of p1→p2 in [0, 2π) (the bright-side convention of
//! [`crate::geometry`]) and half-length. One frame of tracking is:
//!
//! 1. **Move** ([`Filter::apply_motion`]): every particle's two endpoints are mapped by
//!    the frame's affine motion (previous → current) and converted back to
//!    (x, y, θ, l). A pure translation shifts the centres only (the same result without
//!    the trigonometry).
//! 2. **Propose** (eq. 3.5): each particle is redrawn from the mixture
//!    q = α·qe(·|detection) + (1 − α)·p(·|parent), where p is the random walk of
//!    eq. 3.3 around the moved parent and qe the Gaussian of eq. 3.4 around the matched
//!    detection. Which component is used is a Bernoulli(α) draw per particle; α = 0 when
//!    no detection matched.
//! 3. **Weight** (eqs. 3.6–3.7): w ∝ p(y|x)·p(x|parent)/q(x|parent, y), with
//!    p(y|x) = exp(−(1 − G)²/2σ²) and G the edge strength of the particle's line (the
//!    caller's scoring function, in the pipeline the Gabor filter). p and qe are the
//!    *same normalised* diagonal Gaussians ([`Gauss`]) in the prior and in the proposal,
//!    so the ratio is exactly 1 when α = 0 and the mixture is a true density otherwise.
//!    Everything is done with log-weights, normalised by their maximum (no underflow).
//! 4. **Estimate** (eq. 3.8): the weighted mean particle; θ is averaged on the circle
//!    (atan2 of the mean sine and cosine), so particles at 359° and 1° average to 0°.
//! 5. **Resample**: residual resampling (de Freitas 1998, as in the thesis):
//!    ⌊N·wᵢ⌋ deterministic copies of each particle, the remaining R = N − Σ⌊N·wᵢ⌋ drawn
//!    multinomially from the residuals N·wᵢ − ⌊N·wᵢ⌋. Unbiased: the expected count of particle i is N·wᵢ (tested).
//!
//! Randomness comes from the filter's own `rand_xoshiro` stream ([`Rng`]), seeded once at
//! birth (the pool derives the seed from the configuration seed and the tracker id), so
//! one filter's results never depend on what other filters do. Gaussian draws use the
//! ziggurat ([`normal`], ≈ 4x cheaper than the Box–Muller [`normal_pair`] it replaced,
//! which remains its bounded fallback), through [`crate::math`] (libm): bit-identical
//! on every target. The eq. 3.7 ratio is applied as a linear factor (one `exp`, no `ln`,
//! [`log_prior_over_proposal`] is its log form).
//!
//! **Cost per frame** for N particles: N scoring calls (dominant), at most N `sin_cos`,
//! 4N ziggurat draws, at most 2N `exp` (weights and the eq. 3.7 ratio), and under a non-translation motion N
//! `sin_cos` + `atan2` + `hypot`; resampling is O(N²) comparisons in the worst case
//! (N = 30: under 900). No allocation, no recursion, never panics; every output is
//! finite whatever the scoring function returns (NaN and infinities score as −1).

use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro128PlusPlus;

use crate::geometry::{Affine, Line, LineParams};
use crate::math;

/// Particle capacity of one filter (`N`; the thesis uses 30).
pub const N_MAX: usize = 30;

/// The random stream of one filter.
pub type Rng = Xoshiro128PlusPlus;

/// A particle: one candidate edge as centre, orientation and half-length.
pub type Particle = LineParams;

const TAU: f32 = core::f32::consts::TAU;

/// Largest log-penalty a detection's length can put on a particle (a factor e⁻² ≈ 0.14).
pub const LEN_OBS_CAP: f32 = 2.0;

/// SplitMix64 finaliser: a bijective mixing of 64 bits.
#[inline]
const fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The stream seed of tracker `id` under configuration seed `seed`: two rounds of
/// SplitMix64, so neighbouring ids and seeds give unrelated streams.
pub const fn stream_seed(seed: u64, id: u32) -> u64 {
    splitmix64(splitmix64(seed) ^ splitmix64(0x7472_6163_6b00_0000 | id as u64))
}

/// The random stream of tracker `id` under configuration seed `seed`.
pub fn stream(seed: u64, id: u32) -> Rng {
    Rng::seed_from_u64(stream_seed(seed, id))
}

/// A uniform draw in [0, 1) with 24 random bits (exact in f32).
#[inline]
pub fn uniform(rng: &mut Rng) -> f32 {
    (rng.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// A uniform draw in (0, 1] (never 0, so its logarithm is finite).
#[inline]
fn uniform_open0(rng: &mut Rng) -> f32 {
    ((rng.next_u32() >> 8) + 1) as f32 * (1.0 / 16_777_216.0)
}

/// Two independent standard normal draws (Box–Muller). Always finite: |z| ≤ 5.8.
#[inline]
pub fn normal_pair(rng: &mut Rng) -> (f32, f32) {
    let r = math::sqrt(-2.0 * math::ln(uniform_open0(rng)));
    let (s, c) = math::sin_cos(TAU * uniform(rng));
    (r * c, r * s)
}

/// Ziggurat layers (Marsaglia & Tsang 2000): 128 strips of equal area
/// v = 9.91256303526217e-3 under f(x) = exp(−x²/2). `ZIG_X[0]` = v / f(r) is the base
/// strip's width, `ZIG_X[1]` = r = 3.442619855899 where the tail starts,
/// `ZIG_X[i + 1]` = f⁻¹(f(`ZIG_X[i]`) + v / `ZIG_X[i]`), `ZIG_X[128]` = 0 (rounded to f32;
/// the tests rebuild them from the recurrence in f64).
const ZIG_X: [f32; 129] = [
    3.7130861, 3.4426198, 3.223085, 3.0832288, 2.9786963, 2.894344, 2.8231254, 2.7611694,
    2.7061136, 2.6564064, 2.6109722, 2.5690336, 2.5300097, 2.4934545, 2.4590182, 2.4264207,
    2.3954344, 2.3658714, 2.3375752, 2.3104136, 2.284274, 2.2590597, 2.2346864, 2.2110815,
    2.1881804, 2.1659267, 2.1442702, 2.1231656, 2.1025732, 2.0824564, 2.0627823, 2.0435216,
    2.024647, 2.0061338, 1.9879596, 1.9701033, 1.9525458, 1.9352692, 1.9182574, 1.9014946,
    1.8849671, 1.8686612, 1.8525645, 1.8366655, 1.820953, 1.8054168, 1.7900469, 1.7748344,
    1.7597703, 1.7448461, 1.7300541, 1.7153867, 1.7008367, 1.6863968, 1.6720607, 1.6578219,
    1.6436741, 1.6296115, 1.6156281, 1.6017184, 1.5878769, 1.5740982, 1.5603772, 1.5467088,
    1.5330878, 1.5195096, 1.505969, 1.4924614, 1.478982, 1.465526, 1.4520886, 1.4386653, 1.4252512,
    1.4118418, 1.3984319, 1.385017, 1.3715922, 1.3581525, 1.3446927, 1.331208, 1.3176928,
    1.3041419, 1.2905496, 1.2769103, 1.2632179, 1.2494665, 1.2356495, 1.2217603, 1.2077918,
    1.1937367, 1.1795874, 1.1653357, 1.1509728, 1.1364899, 1.121877, 1.1071236, 1.0922189,
    1.0771506, 1.061906, 1.0464709, 1.0308303, 1.0149674, 0.99886423, 0.9825008, 0.96585506,
    0.9489026, 0.9316162, 0.9139652, 0.8959153, 0.87742746, 0.85845685, 0.83895224, 0.8188539,
    0.79809207, 0.77658397, 0.7542307, 0.7309119, 0.7064796, 0.6807479, 0.6534786, 0.6243586,
    0.5929629, 0.55869216, 0.52065605, 0.47743782, 0.42654797, 0.36287144, 0.27232087, 0.0,
];

/// f(`ZIG_X[i]`) = exp(−`ZIG_X[i]`²/2) (`ZIG_F[128]` = f(0) = 1).
const ZIG_F: [f32; 129] = [
    0.0010143525,
    0.0026696292,
    0.005548995,
    0.008624485,
    0.011839478,
    0.015167298,
    0.018592102,
    0.022103304,
    0.025693292,
    0.029356318,
    0.033087887,
    0.03688439,
    0.040742867,
    0.044660863,
    0.048636295,
    0.0526674,
    0.056752663,
    0.06089077,
    0.06508058,
    0.06932112,
    0.073611505,
    0.077950984,
    0.0823389,
    0.08677467,
    0.0912578,
    0.095787846,
    0.10036444,
    0.104987256,
    0.10965602,
    0.11437051,
    0.119130544,
    0.12393598,
    0.12878671,
    0.13368265,
    0.13862377,
    0.14361008,
    0.14864157,
    0.15371831,
    0.15884037,
    0.16400786,
    0.1692209,
    0.17447963,
    0.17978427,
    0.18513499,
    0.19053204,
    0.19597565,
    0.20146611,
    0.20700371,
    0.21258877,
    0.21822165,
    0.2239027,
    0.22963232,
    0.23541094,
    0.241239,
    0.24711695,
    0.2530453,
    0.25902456,
    0.2650553,
    0.27113807,
    0.2772735,
    0.2834622,
    0.28970486,
    0.29600215,
    0.30235484,
    0.30876362,
    0.3152294,
    0.3217529,
    0.3283351,
    0.33497685,
    0.34167916,
    0.34844297,
    0.35526937,
    0.3621595,
    0.36911446,
    0.37613547,
    0.3832238,
    0.3903808,
    0.39760786,
    0.40490642,
    0.41227803,
    0.41972435,
    0.427247,
    0.43484783,
    0.44252872,
    0.45029163,
    0.4581387,
    0.46607214,
    0.4740943,
    0.48220766,
    0.49041483,
    0.49871865,
    0.50712204,
    0.5156282,
    0.52424055,
    0.5329627,
    0.54179835,
    0.5507518,
    0.5598274,
    0.56903,
    0.5783647,
    0.58783704,
    0.5974532,
    0.6072195,
    0.6171434,
    0.6272325,
    0.63749546,
    0.6479418,
    0.658582,
    0.6694277,
    0.68049186,
    0.69178915,
    0.7033361,
    0.7151515,
    0.7272569,
    0.73967725,
    0.7524416,
    0.7655842,
    0.7791461,
    0.793177,
    0.8077383,
    0.8229072,
    0.8387836,
    0.8555006,
    0.87324303,
    0.89228165,
    0.9130436,
    0.9362827,
    0.9635997,
    1.0,
];

/// Ziggurat attempts before falling back to a Box–Muller draw (reached with probability
/// below 1e-30 per draw; it only bounds the work).
const ZIG_TRIES: u32 = 16;

/// One standard normal draw: the ziggurat method (Marsaglia & Tsang 2000, with the
/// layer, sign and abscissa taken from disjoint bits of one 32-bit word, so they are
/// independent — Doornik 2005). 98.8% of draws cost one `next_u32`, one table read, one
/// multiply and one comparison; the rest take the wedge test (one `exp`) or the tail
/// (Marsaglia's exact tail method, two `ln`). Exact N(0, 1) up to f32 rounding and
/// the 24-bit abscissa (tested: moments, a Kolmogorov–Smirnov and a χ² statistic against
/// the exact CDF). Always finite: |z| < 8.3.
#[inline]
pub fn normal(rng: &mut Rng) -> f32 {
    let u = rng.next_u32();
    if let (Some(&xi), Some(&xn)) = (
        ZIG_X.get((u & 127) as usize),
        ZIG_X.get((u & 127) as usize + 1),
    ) {
        let x = (u >> 8) as f32 * xi * (1.0 / 16_777_216.0);
        if x < xn {
            // the sign bit from bit 7 of u: the same bits as `-x`, without the branch
            // (taken half the time at random, it was mispredicted half the time)
            return f32::from_bits(x.to_bits() ^ ((u & 128) << 24));
        }
    }
    normal_slow(rng, u)
}

/// [`normal`] after its first word `u` missed the rectangles: the wedge or tail test of
/// `u`, then new attempts (the full algorithm) until one is accepted.
#[inline(never)]
fn normal_slow(rng: &mut Rng, first: u32) -> f32 {
    let mut u = first;
    for _ in 0..ZIG_TRIES {
        let layer = (u & 127) as usize;
        let neg = u & 128 != 0;
        // 24-bit abscissa in [0, 1), exact in f32
        let j = (u >> 8) as f32;
        let (Some(&xi), Some(&xn)) = (ZIG_X.get(layer), ZIG_X.get(layer + 1)) else {
            break;
        };
        let x = j * xi * (1.0 / 16_777_216.0);
        let z = if x < xn {
            // inside the layer's rectangle under the curve
            x
        } else if layer == 0 {
            // the tail beyond r: x = r + e₁/r with e₁, e₂ exponential, kept if 2e₂ > (e₁/r)²
            match normal_tail(rng) {
                Some(t) => t,
                None => break,
            }
        } else {
            // the wedge between the rectangle and the curve
            let (Some(&fi), Some(&fnext)) = (ZIG_F.get(layer), ZIG_F.get(layer + 1)) else {
                break;
            };
            if fi + uniform(rng) * (fnext - fi) < math::exp(-0.5 * x * x) {
                x
            } else {
                u = rng.next_u32();
                continue;
            }
        };
        return if neg { -z } else { z };
    }
    normal_pair(rng).0
}

/// A draw from the standard normal tail beyond r = `ZIG_X[1]` (Marsaglia 1964); `None`
/// after `ZIG_TRIES` rejections (probability below 1e-17).
#[inline(never)]
fn normal_tail(rng: &mut Rng) -> Option<f32> {
    let r = ZIG_X[1];
    for _ in 0..ZIG_TRIES {
        let e1 = -math::ln(uniform_open0(rng)) / r;
        let e2 = -math::ln(uniform_open0(rng));
        if e2 + e2 > e1 * e1 {
            return Some(r + e1);
        }
    }
    None
}

/// log(eᵃ + eᵇ) without overflow; −∞ inputs are fine.
#[inline]
fn log_add_exp(a: f32, b: f32) -> f32 {
    let (hi, lo) = if a >= b { (a, b) } else { (b, a) };
    if hi == f32::NEG_INFINITY {
        return f32::NEG_INFINITY;
    }
    hi + math::ln(1.0 + math::exp(lo - hi))
}

/// Standard deviations of a diagonal Gaussian over (x, y, θ, l).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    /// Centre, each of x and y (pixels).
    pub pos: f32,
    /// Orientation (radians).
    pub theta: f32,
    /// Half-length (pixels).
    pub len: f32,
}

/// A normalised diagonal Gaussian density over (x, y, θ, l) with the angle difference
/// wrapped into [−π, π): the density of both eq. 3.3 (random walk) and eq. 3.4
/// (around a detection). Normalised so that mixing two of them (eq. 3.5) is a density.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gauss {
    inv2_pos: f32,
    inv2_theta: f32,
    inv2_len: f32,
    log_norm: f32,
}

impl Gauss {
    /// The density with standard deviations `s` (each floored at 1e-6).
    pub fn new(s: &Spread) -> Self {
        let p = floor_sigma(s.pos);
        let t = floor_sigma(s.theta);
        let l = floor_sigma(s.len);
        Self {
            inv2_pos: 0.5 / (p * p),
            inv2_theta: 0.5 / (t * t),
            inv2_len: 0.5 / (l * l),
            // ln of 1 / ((2π)² σp² σθ σl)
            log_norm: -2.0 * math::ln(TAU) - 2.0 * math::ln(p) - math::ln(t) - math::ln(l),
        }
    }

    /// ln of the density of `x` for a Gaussian centred on `mu`.
    #[inline]
    pub fn log_density(&self, x: &Particle, mu: &Particle) -> f32 {
        let dx = x.cx - mu.cx;
        let dy = x.cy - mu.cy;
        let dt = math::wrap_pi(x.theta - mu.theta);
        let dl = x.half_len - mu.half_len;
        self.log_norm
            - (dx * dx + dy * dy) * self.inv2_pos
            - dt * dt * self.inv2_theta
            - dl * dl * self.inv2_len
    }
}

#[inline]
fn floor_sigma(s: f32) -> f32 {
    if s >= 1e-6 {
        s
    } else {
        1e-6
    }
}

/// ln of the prior/proposal ratio of eq. 3.7, p(x|parent) / (α·qe(x|det) + (1−α)·p(x|parent)),
/// for α in (0, 1]. Exactly 0 when the two Gaussians coincide.
#[inline]
pub fn log_prior_over_proposal(
    x: &Particle,
    parent: &Particle,
    det: &Particle,
    walk: &Gauss,
    around_det: &Gauss,
    alpha: f32,
) -> f32 {
    let mix = (math::ln(alpha), math::ln(1.0 - alpha));
    log_ratio(x, parent, det, walk, around_det, mix)
}

/// [`log_prior_over_proposal`] with `mix` = (ln α, ln(1 − α)) computed once per frame.
#[inline]
fn log_ratio(
    x: &Particle,
    parent: &Particle,
    det: &Particle,
    walk: &Gauss,
    around_det: &Gauss,
    mix: (f32, f32),
) -> f32 {
    let lp = walk.log_density(x, parent);
    let le = around_det.log_density(x, det);
    let lq = log_add_exp(mix.0 + le, mix.1 + lp);
    let r = lp - lq;
    if r.is_finite() {
        r
    } else {
        // Both densities underflowed to −∞ (far outliers): treat as the random-walk case.
        0.0
    }
}

/// The eq. 3.7 ratio p(x|parent) / (α·qe(x|det) + (1−α)·p(x|parent)) as a factor:
/// 1 / (α·exp(ln qe − ln p) + 1 − α), in (0, 1/(1 − α)], one `exp` and no `ln` (the
/// exponent is capped at 80, so the factor stays above 1e-35 and a weight never
/// underflows on it alone). 1 when the log-densities are not finite. The same value as
/// exp([`log_prior_over_proposal`]) up to rounding (tested).
#[inline]
fn prior_over_proposal(
    x: &Particle,
    parent: &Particle,
    det: &Particle,
    walk: &Gauss,
    around_det: &Gauss,
    alpha: f32,
) -> f32 {
    let d = around_det.log_density(x, det) - walk.log_density(x, parent);
    if d.is_nan() {
        return 1.0;
    }
    let e = math::exp(if d < 80.0 { d } else { 80.0 });
    1.0 / (alpha * e + (1.0 - alpha))
}

/// Settings of one filter's frame (the pool fills them from [`crate::tracks::TrackParams`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterConfig {
    /// Particles to carry after this frame's resampling (clamped to 1..=`N_MAX`).
    pub particles: usize,
    /// Fraction of proposals drawn around the matched detection (eq. 3.5).
    pub alpha: f32,
    /// Random-walk standard deviations (eq. 3.3).
    pub walk: Spread,
    /// Standard deviations around a detection (eqs. 3.4 and 3.5).
    pub detection: Spread,
    /// σ of the observation likelihood (eq. 3.6), in edge-strength units.
    pub sigma_obs: f32,
    /// σ of a matched detection's half-length as a measurement of the particle's,
    /// relative to the detection's half-length (0: detections do not measure length).
    pub det_len_obs: f32,
    /// Smallest half-length a particle may take (pixels).
    pub min_half_len: f32,
    /// Largest half-length a particle may take (pixels).
    pub max_half_len: f32,
}

impl FilterConfig {
    #[inline]
    pub(crate) fn clamp_len(&self, l: f32) -> f32 {
        let lo = floor_sigma(self.min_half_len);
        let hi = if self.max_half_len > lo {
            self.max_half_len
        } else {
            lo
        };
        math::clamp(l, lo, hi)
    }
}

/// What one frame of a filter produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The weighted mean particle (θ averaged on the circle).
    pub mean: Particle,
    /// Effective sample size 1/Σw² of the weights before resampling (1..=N).
    pub ess: f32,
}

/// Draws a particle around `mu` with spreads `s`; θ wrapped, l clamped.
#[inline]
fn sample_around(mu: &Particle, s: &Spread, cfg: &FilterConfig, rng: &mut Rng) -> Particle {
    let z1 = normal(rng);
    let z2 = normal(rng);
    let z3 = normal(rng);
    let z4 = normal(rng);
    Particle {
        cx: mu.cx + s.pos * z1,
        cy: mu.cy + s.pos * z2,
        theta: math::wrap_two_pi(mu.theta + s.theta * z3),
        half_len: cfg.clamp_len(mu.half_len + s.len * z4),
    }
}

/// The line of a particle whose sine and cosine of θ are already known.
#[inline]
fn line_of(p: &Particle, s: f32, c: f32) -> Line {
    let dx = p.half_len * c;
    let dy = p.half_len * s;
    Line::new(p.cx - dx, p.cy - dy, p.cx + dx, p.cy + dy)
}

/// The deterministic part of residual resampling: `counts[i] = ⌊n_out·w[i]⌋` (0 for
/// negative or NaN weights). Returns their sum, at most `n_out` (should rounding of
/// unnormalised weights exceed it, counts are trimmed from the last particle back).
pub fn floor_counts(w: &[f32], n_out: usize, counts: &mut [u32]) -> usize {
    let nf = n_out as f32;
    let mut total = 0usize;
    for (c, &wi) in counts.iter_mut().zip(w) {
        let x = nf * wi;
        // the cast truncates, which is ⌊x⌋ for x ≥ 0, and takes negative values and NaN
        // to 0 (no branch on x ≥ 1, which the weights decide at random)
        *c = x as u32;
        total += *c as usize;
    }
    for c in counts.iter_mut().rev() {
        if total <= n_out {
            break;
        }
        let cut = (*c as usize).min(total - n_out);
        *c -= cut as u32;
        total -= cut;
    }
    total
}

/// Residual resampling: how many copies of each of `w.len()` particles (weights summing
/// to 1) make up `n_out` new ones. `counts[i] = ⌊n_out·wᵢ⌋ + Rᵢ`, with the remaining
/// R = n_out − Σ⌊n_out·wᵢ⌋ copies drawn multinomially from the residuals
/// n_out·wᵢ − ⌊n_out·wᵢ⌋. The counts always sum to `n_out` (for `w` non-empty and
/// `counts` as long as `w`), whatever the weights.
pub fn residual_counts(w: &[f32], n_out: usize, rng: &mut Rng, counts: &mut [u32]) {
    let m = w.len().min(counts.len());
    let (w, counts) = (&w[..m], &mut counts[..m]);
    if m == 0 {
        return;
    }
    let det = floor_counts(w, n_out, counts);
    let mut cum = [0f32; N_MAX];
    let nf = n_out as f32;
    let mut acc = 0.0f32;
    let mut last_positive = None;
    let mut best = 0usize;
    for (i, (&wi, &c)) in w.iter().zip(counts.iter()).enumerate() {
        let r = nf * wi - c as f32;
        if r > 0.0 {
            acc += r;
            last_positive = Some(i);
        }
        if let Some(slot) = cum.get_mut(i) {
            *slot = acc;
        }
        if w.get(best).is_some_and(|&b| wi > b) {
            best = i;
        }
    }
    for _ in det..n_out {
        let pick = match last_positive {
            Some(last) if acc > 0.0 => {
                let u = uniform(rng) * acc;
                cum.iter()
                    .take(m)
                    .position(|&c| c > u)
                    .unwrap_or(last)
                    .min(last)
            }
            // No residual mass (weights summed below 1 by rounding, or all invalid).
            _ => best,
        };
        if let Some(c) = counts.get_mut(pick) {
            *c += 1;
        }
    }
}

/// One particle filter: its particles and its random stream.
#[derive(Debug, Clone)]
pub struct Filter {
    particles: [Particle; N_MAX],
    /// Particles in use (u32, not usize: the same layout on 32- and 64-bit targets).
    n: u32,
    rng: Rng,
}

impl Filter {
    /// A filter with particles drawn around `det` (eq. 3.4) using `cfg.detection`,
    /// `cfg.particles` of them, and the random stream `rng`.
    pub fn new(det: &Particle, cfg: &FilterConfig, mut rng: Rng) -> Self {
        let n = cfg.particles.clamp(1, N_MAX);
        let mut particles = [Particle::default(); N_MAX];
        for p in particles.iter_mut().take(n) {
            *p = sample_around(det, &cfg.detection, cfg, &mut rng);
        }
        Self {
            particles,
            n: n as u32,
            rng,
        }
    }

    /// The current (unweighted, resampled) particles.
    pub fn particles(&self) -> &[Particle] {
        self.particles.get(..self.n as usize).unwrap_or(&[])
    }

    /// Moves every particle by `map` (previous → current frame): both endpoints mapped,
    /// then converted back to (x, y, θ, l). A non-finite map is ignored.
    pub fn apply_motion(&mut self, map: &Affine, cfg: &FilterConfig) {
        if !map.is_finite() {
            return;
        }
        let n = self.n as usize;
        let translation = map.a11 == 1.0 && map.a12 == 0.0 && map.a21 == 0.0 && map.a22 == 1.0;
        for p in self.particles.iter_mut().take(n) {
            if translation {
                p.cx += map.tx;
                p.cy += map.ty;
            } else {
                let moved = map.apply_line(&p.line()).params();
                if moved.cx.is_finite()
                    && moved.cy.is_finite()
                    && moved.theta.is_finite()
                    && moved.half_len.is_finite()
                {
                    *p = Particle {
                        half_len: cfg.clamp_len(moved.half_len),
                        ..moved
                    };
                }
            }
        }
    }

    /// Cuts `lo` px off the p1 end and `hi` px off the p2 end of every particle, measured
    /// along the unit direction `dir` of the mean (the pool trims a track to the stretch
    /// the image supports): each centre moves by (lo − hi)/2 along `dir`, each half-length
    /// shrinks by (lo + hi)/2 (clamped as everywhere). Non-finite inputs change nothing.
    pub fn trim(&mut self, lo: f32, hi: f32, dir: (f32, f32), cfg: &FilterConfig) {
        if !(lo.is_finite() && hi.is_finite() && dir.0.is_finite() && dir.1.is_finite()) {
            return;
        }
        let shift = 0.5 * (lo - hi);
        let shrink = 0.5 * (lo + hi);
        let n = self.n as usize;
        for p in self.particles.iter_mut().take(n) {
            p.cx += shift * dir.0;
            p.cy += shift * dir.1;
            p.half_len = cfg.clamp_len(p.half_len - shrink);
        }
    }

    /// One frame after [`apply_motion`](Self::apply_motion): propose (eq. 3.5) with the
    /// matched detection `det` (α = 0 when `None`), weight by `score` (eqs. 3.6–3.7),
    /// estimate the mean (eq. 3.8), resample. `score` gets each proposed particle's line
    /// and returns its edge strength G (≈ contrast, 0..1).
    pub fn step<F: FnMut(&Line) -> f32>(
        &mut self,
        det: Option<&Particle>,
        cfg: &FilterConfig,
        mut score: F,
    ) -> Estimate {
        let n_old = (self.n as usize).clamp(1, N_MAX);
        let n_new = cfg.particles.clamp(1, N_MAX);
        let alpha = match det {
            Some(_) => math::clamp(cfg.alpha, 0.0, 1.0),
            None => 0.0,
        };
        let walk = Gauss::new(&cfg.walk);
        let around = Gauss::new(&cfg.detection);
        let sig = floor_sigma(cfg.sigma_obs);
        let inv2obs = 0.5 / (sig * sig);
        // The Gabor likelihood cannot see a particle that is too short (a shorter segment
        // on the edge scores the same), so a matched detection measures the length — one
        // way only: it shows the edge is at least that long (detectors find parts of edges
        // more often than they overshoot; overlong particles are the Gabor's to punish),
        // and the penalty is capped so a wrong match cannot outweigh the image.
        let len_obs = match det {
            Some(d) if cfg.det_len_obs > 0.0 => {
                let s = floor_sigma(cfg.det_len_obs * d.half_len);
                let s = if s > 1.0 { s } else { 1.0 };
                Some((d.half_len, 0.5 / (s * s)))
            }
            _ => None,
        };
        let mut prop = [Particle::default(); N_MAX];
        let mut sincos = [(0f32, 1f32); N_MAX];
        // log-likelihoods, and the eq. 3.7 ratios as linear factors (1 without a detection)
        let mut logw = [f32::NEG_INFINITY; N_MAX];
        let mut ratio = [1f32; N_MAX];
        let rng = &mut self.rng;
        for ((((parent, x), sc), lw), rt) in self
            .particles
            .iter()
            .zip(prop.iter_mut())
            .zip(sincos.iter_mut())
            .zip(logw.iter_mut())
            .zip(ratio.iter_mut())
            .take(n_old)
        {
            // 2. propose from the mixture of eq. 3.5
            let sample = match det {
                Some(d) if alpha > 0.0 => {
                    let s = if uniform(rng) < alpha {
                        sample_around(d, &cfg.detection, cfg, rng)
                    } else {
                        sample_around(parent, &cfg.walk, cfg, rng)
                    };
                    *rt = prior_over_proposal(&s, parent, d, &walk, &around, alpha);
                    s
                }
                _ => sample_around(parent, &cfg.walk, cfg, rng),
            };
            *x = sample;
            // 3. weight: eq. 3.6 likelihood times the eq. 3.7 ratio
            let (s, c) = math::sin_cos(sample.theta);
            *sc = (s, c);
            let g = math::clamp(score(&line_of(&sample, s, c)), -1.0, 1.0);
            let miss = 1.0 - g;
            let len_term = match len_obs {
                Some((l, inv2)) if sample.half_len < l => {
                    let dl = l - sample.half_len;
                    let t = dl * dl * inv2;
                    if t < LEN_OBS_CAP {
                        t
                    } else {
                        LEN_OBS_CAP
                    }
                }
                _ => 0.0,
            };
            *lw = -miss * miss * inv2obs - len_term;
        }

        // normalise by the largest log-weight
        let mut w = [0f32; N_MAX];
        let max = logw
            .iter()
            .take(n_old)
            .fold(f32::NEG_INFINITY, |m, &v| if v > m { v } else { m });
        let mut sum = 0.0f32;
        if max.is_finite() {
            for ((wi, &lw), &r) in w.iter_mut().zip(logw.iter()).zip(ratio.iter()).take(n_old) {
                *wi = if lw.is_finite() {
                    math::exp(lw - max) * r
                } else {
                    0.0
                };
                sum += *wi;
            }
        }
        if sum > 0.0 && sum.is_finite() {
            let inv = 1.0 / sum;
            for wi in w.iter_mut().take(n_old) {
                *wi *= inv;
            }
        } else {
            let u = 1.0 / n_old as f32;
            for wi in w.iter_mut().take(n_old) {
                *wi = u;
            }
        }

        // 4. the weighted mean, θ on the circle
        let (mut mx, mut my, mut ml, mut ms, mut mc, mut sq) = (0f32, 0f32, 0f32, 0f32, 0f32, 0f32);
        let mut best = 0usize;
        for (i, ((x, &(s, c)), &wi)) in prop
            .iter()
            .zip(sincos.iter())
            .zip(w.iter())
            .enumerate()
            .take(n_old)
        {
            mx += wi * x.cx;
            my += wi * x.cy;
            ml += wi * x.half_len;
            ms += wi * s;
            mc += wi * c;
            sq += wi * wi;
            if w.get(best).is_some_and(|&b| wi > b) {
                best = i;
            }
        }
        let theta = if math::hypot(ms, mc) > 1e-4 {
            math::wrap_two_pi(math::atan2(ms, mc))
        } else {
            // Opposite directions cancel: no meaningful circular mean; take the best.
            prop.get(best).map_or(0.0, |p| p.theta)
        };
        let mean = Particle {
            cx: mx,
            cy: my,
            theta,
            half_len: cfg.clamp_len(ml),
        };
        let ess = if sq > 0.0 { 1.0 / sq } else { n_old as f32 };

        // 5. residual resampling into n_new particles
        let mut counts = [0u32; N_MAX];
        residual_counts(
            w.get(..n_old).unwrap_or(&[]),
            n_new,
            &mut self.rng,
            &mut counts,
        );
        let mut k = 0usize;
        for (x, &c) in prop.iter().zip(counts.iter()).take(n_old) {
            for _ in 0..c {
                if let Some(slot) = self.particles.get_mut(k) {
                    *slot = *x;
                }
                k += 1;
            }
        }
        self.n = k.clamp(1, n_new) as u32;
        Estimate { mean, ess }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::PI;

    fn cfg() -> FilterConfig {
        FilterConfig {
            particles: 30,
            alpha: 0.25,
            walk: Spread {
                pos: 1.0,
                theta: 0.03,
                len: 1.5,
            },
            detection: Spread {
                pos: 1.0,
                theta: 0.035,
                len: 3.0,
            },
            sigma_obs: 0.05,
            det_len_obs: 0.1,
            min_half_len: 4.0,
            max_half_len: 200.0,
        }
    }

    /// Random normalised weights, some of them zero, from `rng`.
    fn random_weights(rng: &mut Rng, n: usize) -> [f32; N_MAX] {
        let mut w = [0f32; N_MAX];
        let mut sum = 0.0;
        let sparse = uniform(rng) < 0.3;
        for wi in w.iter_mut().take(n) {
            let u = uniform(rng);
            *wi = if sparse && u < 0.5 { 0.0 } else { u * u * u };
            sum += *wi;
        }
        if sum == 0.0 {
            w[0] = 1.0;
            sum = 1.0;
        }
        for wi in w.iter_mut().take(n) {
            *wi /= sum;
        }
        w
    }

    #[test]
    fn floor_part_of_residual_resampling_is_exactly_floor_of_n_w() {
        let mut rng = stream(1, 0);
        let mut checked = 0;
        for _ in 0..2000 {
            let n = 1 + (rng.next_u32() % N_MAX as u32) as usize;
            let n_out = 1 + (rng.next_u32() % N_MAX as u32) as usize;
            let w = random_weights(&mut rng, n);
            let mut c = [0u32; N_MAX];
            floor_counts(&w[..n], n_out, &mut c[..n]);
            for i in 0..n {
                let exact = n_out as f64 * w[i] as f64;
                // skip products within rounding of an integer, where f32 may legitimately differ
                if libm::fabs(exact - libm::round(exact)) < 1e-5 {
                    continue;
                }
                assert_eq!(c[i] as f64, libm::floor(exact), "w={} n_out={n_out}", w[i]);
                checked += 1;
            }
        }
        assert!(checked > 10_000);
    }

    #[test]
    fn residual_resampling_is_unbiased_over_many_draws() {
        let mut rng = stream(2, 0);
        for case in 0..40 {
            let n = 2 + (rng.next_u32() % (N_MAX as u32 - 1)) as usize;
            let n_out = if case % 2 == 0 { n } else { N_MAX };
            let w = random_weights(&mut rng, n);
            let draws = 4000;
            let mut sum = [0f64; N_MAX];
            let mut floors = [0u32; N_MAX];
            let r_total = n_out - floor_counts(&w[..n], n_out, &mut floors[..n]);
            for _ in 0..draws {
                let mut c = [0u32; N_MAX];
                residual_counts(&w[..n], n_out, &mut rng, &mut c[..n]);
                assert_eq!(c.iter().sum::<u32>() as usize, n_out);
                for i in 0..n {
                    assert!(c[i] >= floors[i], "deterministic copies are always kept");
                    sum[i] += c[i] as f64;
                }
            }
            for i in 0..n {
                let expect = n_out as f64 * w[i] as f64;
                let mean = sum[i] / draws as f64;
                // residual share of particle i among the R multinomial draws
                let res = expect - floors[i] as f64;
                let p = if r_total > 0 {
                    res / r_total as f64
                } else {
                    0.0
                };
                let sd = libm::sqrt(r_total as f64 * p * (1.0 - p) / draws as f64);
                assert!(
                    libm::fabs(mean - expect) <= 5.0 * sd + 1e-4,
                    "case {case} particle {i}: mean {mean} vs N·w {expect} (sd {sd})"
                );
            }
        }
    }

    #[test]
    fn residual_resampling_of_degenerate_weights_still_gives_n() {
        let mut rng = stream(3, 0);
        let mut c = [0u32; 5];
        residual_counts(
            &[f32::NAN, -1.0, 0.0, f32::INFINITY, 0.0],
            7,
            &mut rng,
            &mut c,
        );
        assert_eq!(c.iter().sum::<u32>(), 7);
        let mut c = [0u32; 3];
        residual_counts(&[0.0, 0.0, 0.0], 3, &mut rng, &mut c);
        assert_eq!(c.iter().sum::<u32>(), 3);
        let mut c = [0u32; 3];
        residual_counts(&[3.0, 3.0, 3.0], 3, &mut rng, &mut c);
        assert_eq!(c.iter().sum::<u32>(), 3, "unnormalised weights are trimmed");
        let mut c = [0u32; 4];
        residual_counts(&[0.0, 1.0, 0.0, 0.0], 4, &mut rng, &mut c);
        assert_eq!(c, [0, 4, 0, 0]);
    }

    #[test]
    fn box_muller_draws_have_unit_variance_and_are_finite() {
        let mut rng = stream(4, 9);
        let (mut s, mut s2, k) = (0f64, 0f64, 50_000);
        for _ in 0..k {
            let (a, b) = normal_pair(&mut rng);
            assert!(a.is_finite() && b.is_finite());
            s += (a + b) as f64;
            s2 += (a * a + b * b) as f64;
        }
        let mean = s / (2 * k) as f64;
        let var = s2 / (2 * k) as f64 - mean * mean;
        assert!(
            libm::fabs(mean) < 0.02 && libm::fabs(var - 1.0) < 0.03,
            "{mean} {var}"
        );
    }

    #[test]
    fn ziggurat_tables_follow_their_recurrence() {
        let (r, v) = (3.442619855899f64, 9.91256303526217e-3f64);
        let f = |x: f64| libm::exp(-0.5 * x * x);
        let mut x = [0f64; 129];
        x[0] = v / f(r);
        x[1] = r;
        for i in 1..127 {
            x[i + 1] = libm::sqrt(-2.0 * libm::log(f(x[i]) + v / x[i]));
        }
        // the top strip closes at x = 0 (the recurrence lands within 1e-10 of f = 1)
        assert!(libm::fabs(f(x[127]) + v / x[127] - 1.0) < 1e-9);
        for i in 0..129 {
            assert!(
                libm::fabs(ZIG_X[i] as f64 - x[i]) <= 1e-7 * x[i].max(1.0),
                "X[{i}]"
            );
            assert!(libm::fabs(ZIG_F[i] as f64 - f(x[i])) <= 1e-7, "F[{i}]");
        }
        // every strip (rectangle of width X[i] between heights F[i] and F[i+1]) has area v
        for i in 1..128 {
            let area = ZIG_X[i] as f64 * (ZIG_F[i + 1] - ZIG_F[i]) as f64;
            assert!(libm::fabs(area / v - 1.0) < 1e-4, "strip {i}: {area}");
        }
    }

    /// Φ, the standard normal CDF, in f64.
    fn phi(x: f64) -> f64 {
        0.5 * (1.0 + libm::erf(x / core::f64::consts::SQRT_2))
    }

    #[test]
    fn ziggurat_draws_are_standard_normal_by_moments_ks_and_chi_square() {
        const K: usize = 1_000_000;
        // fine grid for the Kolmogorov–Smirnov statistic (sup over the grid's edges, a
        // lower bound of the exact D that is tight at this spacing)
        const G: usize = 4000;
        const LO: f64 = -8.0;
        const STEP: f64 = 16.0 / G as f64;
        let mut grid = [0u32; G + 2];
        let mut m = [0f64; 5];
        let mut tail = 0u32;
        let mut rng = stream(21, 3);
        for _ in 0..K {
            let z = normal(&mut rng);
            assert!(z.is_finite() && libm::fabsf(z) < 8.3, "{z}");
            let zf = z as f64;
            let mut p = 1.0;
            for mk in m.iter_mut() {
                *mk += p;
                p *= zf;
            }
            if libm::fabsf(z) > ZIG_X[1] {
                tail += 1;
            }
            let b = libm::floor((zf - LO) / STEP);
            let b = if b < 0.0 {
                0
            } else {
                (b as usize + 1).min(G + 1)
            };
            grid[b] += 1;
        }
        let n = K as f64;
        let mean = m[1] / n;
        let var = m[2] / n - mean * mean;
        let skew = m[3] / n;
        let kurt = m[4] / n;
        // standard errors at n = 1e6: 0.001, 0.0014, 0.0024, 0.0049 (excess kurtosis)
        assert!(libm::fabs(mean) < 0.005, "mean {mean}");
        assert!(libm::fabs(var - 1.0) < 0.007, "variance {var}");
        assert!(libm::fabs(skew) < 0.012, "skewness {skew}");
        assert!(libm::fabs(kurt - 3.0) < 0.025, "kurtosis {kurt}");
        // the tail beyond r on both sides: expected 2·(1 − Φ(r))·n ≈ 576 (sd ≈ 24)
        let pt = 2.0 * (1.0 - phi(ZIG_X[1] as f64));
        let sd = libm::sqrt(n * pt * (1.0 - pt));
        assert!(
            libm::fabs(tail as f64 - n * pt) < 5.0 * sd,
            "tail {tail} vs {}",
            n * pt
        );
        // Kolmogorov–Smirnov: D < 1.63/√n is the 1% critical value
        let (mut cum, mut d) = (0u64, 0f64);
        for (b, &c) in grid.iter().enumerate().take(G + 1) {
            cum += c as u64;
            let edge = LO + b as f64 * STEP;
            d = d.max(libm::fabs(cum as f64 / n - phi(edge)));
        }
        assert!(d < 1.63 / libm::sqrt(n), "KS D = {d}");
        // χ² over 100 bins of width 0.08 on [−4, 4] and the two tails (101 degrees of
        // freedom; 0.1% critical value 149.4)
        let mut chi2 = 0.0;
        let per = 20; // grid cells per χ² bin: 20 · 0.004 = 0.08
        let first = (((-4.0 - LO) / STEP) as usize) + 1; // grid index of the bin at −4
        let mut below = 0u64;
        for &c in grid.iter().take(first) {
            below += c as u64;
        }
        let mut cells = [(0u64, 0f64); 102];
        cells[0] = (below, phi(-4.0));
        for (k, cell) in cells.iter_mut().enumerate().skip(1).take(100) {
            let start = first + (k - 1) * per;
            let obs: u64 = grid[start..start + per].iter().map(|&c| c as u64).sum();
            let a = -4.0 + (k - 1) as f64 * 0.08;
            *cell = (obs, phi(a + 0.08) - phi(a));
        }
        let above: u64 = grid[first + 100 * per..].iter().map(|&c| c as u64).sum();
        cells[101] = (above, 1.0 - phi(4.0));
        for &(obs, p) in cells.iter() {
            let e = n * p;
            chi2 += (obs as f64 - e) * (obs as f64 - e) / e;
        }
        assert!(chi2 < 149.4, "χ² = {chi2}");
    }

    #[test]
    fn streams_differ_by_id_and_seed_and_repeat_exactly() {
        let mut s1 = stream(7, 1);
        let mut s2 = stream(7, 1);
        let mut s3 = stream(7, 2);
        let mut s4 = stream(8, 1);
        let x1 = s1.next_u32();
        assert_eq!(x1, s2.next_u32());
        assert_ne!(x1, s3.next_u32());
        assert_ne!(x1, s4.next_u32());
    }

    #[test]
    fn prior_proposal_ratio_is_one_when_proposal_is_the_prior() {
        let walk = Gauss::new(&cfg().walk);
        let parent = Particle {
            cx: 10.0,
            cy: 5.0,
            theta: 0.1,
            half_len: 20.0,
        };
        let x = Particle {
            cx: 11.0,
            cy: 4.5,
            theta: 0.12,
            half_len: 21.0,
        };
        for alpha in [0.1, 0.5, 0.9] {
            // detection Gaussian identical to the walk and centred on the parent
            let r = log_prior_over_proposal(&x, &parent, &parent, &walk, &walk, alpha);
            assert!(r.abs() < 1e-5, "alpha {alpha}: {r}");
        }
    }

    #[test]
    fn linear_prior_proposal_factor_is_exp_of_the_log_ratio() {
        let c = cfg();
        let (walk, around) = (Gauss::new(&c.walk), Gauss::new(&c.detection));
        let mut rng = stream(21, 0);
        let parent = Particle {
            cx: 40.0,
            cy: 30.0,
            theta: 6.25,
            half_len: 25.0,
        };
        for k in 0..2000 {
            let det = Particle {
                cx: parent.cx + 3.0 * normal(&mut rng),
                cy: parent.cy + 3.0 * normal(&mut rng),
                theta: math::wrap_two_pi(parent.theta + 0.1 * normal(&mut rng)),
                half_len: parent.half_len + 5.0 * normal(&mut rng),
            };
            let x = sample_around(
                if k % 2 == 0 { &parent } else { &det },
                &c.walk,
                &c,
                &mut rng,
            );
            let alpha = 0.05 + 0.9 * uniform(&mut rng);
            let lin = prior_over_proposal(&x, &parent, &det, &walk, &around, alpha);
            let log = log_prior_over_proposal(&x, &parent, &det, &walk, &around, alpha);
            assert!(lin > 0.0 && lin <= 1.0 / (1.0 - alpha) * (1.0 + 1e-6));
            assert!(
                math::abs(lin - math::exp(log)) <= 1e-4 * math::exp(log) + 1e-30,
                "{lin} vs exp({log})"
            );
        }
        // far outliers: both densities underflow, the factor is 1 as the log form's 0
        let far = Particle { cx: 1e30, ..parent };
        assert_eq!(
            prior_over_proposal(&far, &parent, &parent, &walk, &around, 0.3),
            1.0
        );
        // on the detection, infinitely far from the parent: tiny but positive
        let r = prior_over_proposal(&far, &parent, &far, &walk, &around, 0.3);
        assert!(r > 0.0 && r < 1e-30, "{r}");
    }

    #[test]
    fn prior_proposal_ratio_matches_normalised_densities_in_f64() {
        let c = cfg();
        let (walk, around) = (Gauss::new(&c.walk), Gauss::new(&c.detection));
        let parent = Particle {
            cx: 10.0,
            cy: 5.0,
            theta: 6.2,
            half_len: 20.0,
        };
        let det = Particle {
            cx: 11.5,
            cy: 5.5,
            theta: 0.05,
            half_len: 24.0,
        };
        let x = Particle {
            cx: 11.0,
            cy: 5.2,
            theta: 0.01,
            half_len: 22.0,
        };
        let dens = |x: &Particle, mu: &Particle, s: &Spread| -> f64 {
            let two_pi = 2.0 * core::f64::consts::PI;
            let g = |d: f64, s: f64| libm::exp(-(d * d) / (2.0 * s * s)) / (s * libm::sqrt(two_pi));
            let mut dt = (x.theta - mu.theta) as f64;
            while dt >= core::f64::consts::PI {
                dt -= two_pi;
            }
            while dt < -core::f64::consts::PI {
                dt += two_pi;
            }
            g((x.cx - mu.cx) as f64, s.pos as f64)
                * g((x.cy - mu.cy) as f64, s.pos as f64)
                * g(dt, s.theta as f64)
                * g((x.half_len - mu.half_len) as f64, s.len as f64)
        };
        let alpha = 0.3;
        let p = dens(&x, &parent, &c.walk);
        let q = alpha * dens(&x, &det, &c.detection) + (1.0 - alpha) * p;
        let want = libm::log(p / q);
        let got = log_prior_over_proposal(&x, &parent, &det, &walk, &around, alpha as f32);
        assert!(libm::fabs(got as f64 - want) < 1e-3, "{got} vs {want}");
    }

    #[test]
    fn circular_mean_across_zero_points_the_right_way() {
        let c = cfg();
        let det = Particle {
            cx: 50.0,
            cy: 50.0,
            theta: 0.0,
            half_len: 20.0,
        };
        let mut f = Filter::new(&det, &c, stream(5, 0));
        // half the particles just below 2π, half just above 0
        for (i, p) in f.particles.iter_mut().enumerate() {
            p.theta = if i % 2 == 0 { TAU - 0.02 } else { 0.02 };
        }
        let flat = FilterConfig {
            walk: Spread {
                pos: 1e-3,
                theta: 1e-4,
                len: 1e-3,
            },
            ..c
        };
        let e = f.step(None, &flat, |_| 0.5);
        let d = math::wrap_pi(e.mean.theta);
        assert!(
            d.abs() < 0.01,
            "mean θ {} should be ≈ 0, not ≈ π",
            e.mean.theta
        );
        assert!((0.0..TAU).contains(&e.mean.theta));
    }

    #[test]
    fn translation_shortcut_equals_mapping_both_endpoints() {
        let c = cfg();
        let det = Particle {
            cx: 40.0,
            cy: 30.0,
            theta: 2.0,
            half_len: 15.0,
        };
        let mut a = Filter::new(&det, &c, stream(6, 0));
        let before: [Particle; N_MAX] = a.particles;
        let t = Affine::translation(1.25, -0.5);
        a.apply_motion(&t, &c);
        for (p, q) in a.particles().iter().zip(before.iter()) {
            let want = t.apply_line(&q.line());
            let got = p.line();
            assert!((got.x1 - want.x1).abs() < 1e-3 && (got.y2 - want.y2).abs() < 1e-3);
        }
    }

    #[test]
    fn affine_motion_maps_both_endpoints_and_converts_back() {
        let c = cfg();
        let det = Particle {
            cx: 40.0,
            cy: 30.0,
            theta: 6.1,
            half_len: 15.0,
        };
        let mut a = Filter::new(&det, &c, stream(6, 1));
        let before: [Particle; N_MAX] = a.particles;
        let m = Affine {
            a11: 0.99,
            a12: -0.05,
            a21: 0.05,
            a22: 0.99,
            tx: 2.0,
            ty: -1.0,
        };
        a.apply_motion(&m, &c);
        for (p, q) in a.particles().iter().zip(before.iter()) {
            let want = m.apply_line(&q.line());
            let got = p.line();
            for (g, w) in [
                (got.x1, want.x1),
                (got.y1, want.y1),
                (got.x2, want.x2),
                (got.y2, want.y2),
            ] {
                assert!((g - w).abs() < 1e-3, "{got:?} vs {want:?}");
            }
        }
    }

    /// A soft score peaked on the horizontal line y = 20 running left to right.
    fn score_near_truth(l: &Line) -> f32 {
        let p = l.params();
        let dy = p.cy - 20.0;
        let dt = math::wrap_pi(p.theta);
        0.3 * math::exp(-0.5 * dy * dy) * math::exp(-0.5 * (dt / 0.1) * (dt / 0.1))
    }

    #[test]
    fn filter_converges_onto_the_scored_edge_from_an_offset_start() {
        let c = cfg();
        let start = Particle {
            cx: 50.0,
            cy: 22.5,
            theta: 0.08,
            half_len: 20.0,
        };
        let mut f = Filter::new(&start, &c, stream(11, 3));
        let mut e = f.step(None, &c, score_near_truth);
        for _ in 0..30 {
            e = f.step(None, &c, score_near_truth);
        }
        assert!((e.mean.cy - 20.0).abs() < 0.5, "{:?}", e.mean);
        assert!(math::wrap_pi(e.mean.theta).abs() < 0.05, "{:?}", e.mean);
        assert!(e.ess >= 1.0 && e.ess <= 30.0);
    }

    #[test]
    fn detection_proposals_pull_a_flat_likelihood_filter_towards_the_detection() {
        let c = cfg();
        let start = Particle {
            cx: 50.0,
            cy: 20.0,
            theta: 0.0,
            half_len: 20.0,
        };
        let det = Particle { cy: 21.0, ..start };
        let mut f = Filter::new(&start, &c, stream(12, 0));
        let mut e = f.step(None, &c, |_| 0.1);
        for _ in 0..40 {
            e = f.step(Some(&det), &c, |_| 0.1);
        }
        // with a flat likelihood the posterior is the prior: it must not collapse or run
        // away; it stays finite and in the neighbourhood of both
        assert!(e.mean.cy.is_finite() && (e.mean.cy - 20.5).abs() < 6.0);
    }

    #[test]
    fn non_finite_scores_give_finite_estimates() {
        let c = cfg();
        let start = Particle {
            cx: 5.0,
            cy: 5.0,
            theta: 1.0,
            half_len: 10.0,
        };
        let mut f = Filter::new(&start, &c, stream(13, 0));
        let mut k = 0u32;
        for _ in 0..10 {
            let e = f.step(Some(&start), &c, |_| {
                k += 1;
                [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1e30][(k % 4) as usize]
            });
            assert!(e.mean.cx.is_finite() && e.mean.theta.is_finite() && e.ess.is_finite());
            assert_eq!(f.particles().len(), 30);
        }
    }

    #[test]
    fn particle_count_follows_the_configuration_on_resampling() {
        let c = cfg();
        let start = Particle {
            cx: 5.0,
            cy: 5.0,
            theta: PI,
            half_len: 10.0,
        };
        let mut f = Filter::new(&start, &c, stream(1, 1));
        assert_eq!(f.particles().len(), 30);
        f.step(None, &FilterConfig { particles: 12, ..c }, |_| 0.2);
        assert_eq!(f.particles().len(), 12);
        f.step(None, &c, |_| 0.2);
        assert_eq!(f.particles().len(), 30);
    }

    #[test]
    fn same_stream_gives_bit_identical_particles() {
        let c = cfg();
        let start = Particle {
            cx: 50.0,
            cy: 22.5,
            theta: 0.08,
            half_len: 20.0,
        };
        let run = |seed| {
            let mut f = Filter::new(&start, &c, stream(seed, 4));
            for _ in 0..20 {
                f.apply_motion(&Affine::translation(0.3, 0.1), &c);
                f.step(Some(&start), &c, score_near_truth);
            }
            f.particles
        };
        let (a, b, d) = (run(1), run(1), run(2));
        assert!(a.iter().zip(b.iter()).all(
            |(p, q)| p.cx.to_bits() == q.cx.to_bits() && p.theta.to_bits() == q.theta.to_bits()
        ));
        assert!(a.iter().zip(d.iter()).any(|(p, q)| p.cx != q.cx));
    }
}
