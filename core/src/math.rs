//! The one door to floating-point functions.
//!
//! Every transcendental or rounding function the core uses goes through here, backed by
//! `libm` (the square root by the FPU on 32-bit Arm, correctly rounded like libm's), so the core computes bit-identical results on the host (where `std` would
//! otherwise supply platform implementations) and on bare-metal targets. `clippy.toml`
//! forbids the inherent `f32` methods to keep it that way.
//!
//! Fast approximations (from `micromath`) live behind names starting with `fast_`, each
//! with its error bound stated and tested at the end of this file.

/// Square root, correctly rounded (IEEE 754 round to nearest) on every target, so all
/// give the same bits for every non-negative input: SSE's `sqrtss` on x86_64 (through
/// the intrinsics, so that AVX builds encode it as `vsqrtss`, docs/detector.md), on
/// 32-bit Arm with a hardware FPU (`eabihf`, e.g. the Cortex-M7) the FPU's
/// `vsqrt.f32`, elsewhere libm's `sqrtf`. `libm` has no Arm implementation and its
/// software square root costs tens of instructions per call; the Cortex-M7 firmware
/// checks the FPU's against it over 3 million inputs at start (tests/cortex-m7).
#[inline]
pub fn sqrt(x: f32) -> f32 {
    #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
    {
        vsqrt(x)
    }
    #[cfg(target_arch = "x86_64")]
    {
        // SSE's `sqrtss` through the intrinsic (not libm's, which is the same instruction
        // in an `asm!` block): the compiler encodes it as VEX `vsqrtss` when the build
        // enables AVX (`-C target-cpu=x86-64-v3` or `native`). libm's legacy-encoded
        // `sqrtss` inside AVX code stalls on every call (SSE/AVX transitions):
        // docs/detector.md measured the detector 9–11x slower that way.
        use core::arch::x86_64::{_mm_cvtss_f32, _mm_set_ss, _mm_sqrt_ss};
        #[allow(unsafe_code)]
        // SAFETY: the three intrinsics need only SSE, which every x86_64 target has
        // (it is part of the x86_64 baseline, so the feature is always enabled), and
        // they operate on values in registers: no memory is read or written.
        unsafe {
            _mm_cvtss_f32(_mm_sqrt_ss(_mm_set_ss(x)))
        }
    }
    #[cfg(not(any(
        all(target_arch = "arm", target_abi = "eabihf"),
        target_arch = "x86_64"
    )))]
    {
        libm::sqrtf(x)
    }
}

/// `x` truncated toward zero, for |x| < 2³¹: `x as i32` there. On x86_64 one `cvttss2si`
/// without the saturating cast's fix-ups (outside that range, and for NaN, it gives
/// `i32::MIN` where `as` saturates); elsewhere `x as i32` (the Cortex-M7's `vcvt`
/// saturates in hardware, one instruction). For callers that have checked the range,
/// e.g. pixel coordinates inside the frame.
#[inline]
pub fn trunc_i32(x: f32) -> i32 {
    #[cfg(target_arch = "x86_64")]
    {
        use core::arch::x86_64::{_mm_cvttss_si32, _mm_set_ss};
        #[allow(unsafe_code)]
        // SAFETY: both intrinsics need only SSE, which every x86_64 target has (it is
        // part of the x86_64 baseline), and they operate on values in registers: no
        // memory is read or written.
        unsafe {
            _mm_cvttss_si32(_mm_set_ss(x))
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        x as i32
    }
}

/// `vsqrt.f32` of the Arm FPU.
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[allow(unsafe_code)]
#[inline]
fn vsqrt(x: f32) -> f32 {
    let mut bits = x.to_bits();
    // SAFETY: the block uses only core registers as operands (Rust's `sreg` class needs
    // the `vfp2` feature, which the single-precision `thumbv7em-none-eabihf` FPU does
    // not claim) and borrows FPU register s0, which it restores: it saves s0 in `save`,
    // moves `bits` into s0, takes `vsqrt.f32` in place, moves the result back into
    // `bits` and reloads s0 from `save`, so every register but the two declared
    // operands holds what it held before. It reads and writes no memory (`nomem`) and no
    // stack (`nostack`) and leaves the APSR condition flags alone (`preserves_flags`);
    // the result depends only on the input and the FPSCR rounding mode, which Rust code
    // never changes (`pure`). Its only other effect is FPSCR's cumulative exception
    // bits, which no Rust code reads. Every `eabihf` target has a VFP unit with
    // `vsqrt.f32` and s0 (the firmware's build checks that it assembles and its start-up
    // check that it agrees with libm).
    unsafe {
        core::arch::asm!(
            "vmov {save}, s0",
            "vmov s0, {bits}",
            "vsqrt.f32 s0, s0",
            "vmov {bits}, s0",
            "vmov s0, {save}",
            bits = inout(reg) bits,
            save = out(reg) _,
            options(pure, nomem, nostack, preserves_flags)
        );
    }
    f32::from_bits(bits)
}

/// e^x.
#[inline]
pub fn exp(x: f32) -> f32 {
    libm::expf(x)
}

/// Natural logarithm.
#[inline]
pub fn ln(x: f32) -> f32 {
    libm::logf(x)
}

/// x^y.
#[inline]
pub fn powf(x: f32, y: f32) -> f32 {
    libm::powf(x, y)
}

/// Sine (radians).
#[inline]
pub fn sin(x: f32) -> f32 {
    libm::sinf(x)
}

/// Cosine (radians).
#[inline]
pub fn cos(x: f32) -> f32 {
    libm::cosf(x)
}

/// Sine and cosine (radians) at once.
#[inline]
pub fn sin_cos(x: f32) -> (f32, f32) {
    libm::sincosf(x)
}

/// Four-quadrant arctangent of y/x, in (−π, π].
#[inline]
pub fn atan2(y: f32, x: f32) -> f32 {
    libm::atan2f(y, x)
}

/// sqrt(x² + y²) without undue overflow.
#[inline]
pub fn hypot(x: f32, y: f32) -> f32 {
    libm::hypotf(x, y)
}

/// Largest integer ≤ x.
#[inline]
pub fn floor(x: f32) -> f32 {
    libm::floorf(x)
}

/// Largest integer ≤ x, in f64.
#[inline]
pub fn floor_f64(x: f64) -> f64 {
    libm::floor(x)
}

/// Smallest integer ≥ x.
#[inline]
pub fn ceil(x: f32) -> f32 {
    libm::ceilf(x)
}

/// Nearest integer, halves away from zero.
#[inline]
pub fn round(x: f32) -> f32 {
    libm::roundf(x)
}

/// |x|.
#[inline]
pub fn abs(x: f32) -> f32 {
    libm::fabsf(x)
}

/// Euclidean remainder: the r in [0, m) with x = q·m + r (for m > 0, finite x).
#[inline]
pub fn rem_euclid(x: f32, m: f32) -> f32 {
    // Fast paths with fmodf's exact result: x in (−m, m) is its own fmodf remainder, and
    // for x in [m, 2m) it is x − m, computed exactly (Sterbenz). Bit-identical, no call.
    let r = if m > 0.0 && x > -m && x < m + m {
        if x >= m {
            x - m
        } else {
            x
        }
    } else {
        libm::fmodf(x, m)
    };
    if r < 0.0 {
        // r + m can round up to exactly m for tiny negative r.
        let s = r + m;
        if s >= m {
            0.0
        } else {
            s
        }
    } else {
        r
    }
}

/// Wraps an angle (radians) into [0, 2π).
#[inline]
pub fn wrap_two_pi(a: f32) -> f32 {
    rem_euclid(a, core::f32::consts::TAU)
}

/// Wraps an angle (radians) into [−π, π).
#[inline]
pub fn wrap_pi(a: f32) -> f32 {
    rem_euclid(a + core::f32::consts::PI, core::f32::consts::TAU) - core::f32::consts::PI
}

/// Fast e^x from `micromath`. Relative error below 4e-3 over [−20, 0] (tested), which is
/// harmless where it only ranks particle weights; not for anything that is reported.
#[inline]
pub fn fast_exp(x: f32) -> f32 {
    micromath::F32(x).exp().0
}

/// Clamps `x` into `[lo, hi]`; NaN maps to `lo`.
#[inline]
pub fn clamp(x: f32, lo: f32, hi: f32) -> f32 {
    if x >= lo {
        if x <= hi {
            x
        } else {
            hi
        }
    } else {
        lo
    }
}

/// Stable insertion sort, largest key first: no recursion and no scratch, so its stack
/// is one small frame whatever the input (the library's quicksort recursed ~800 bytes
/// deeper on the Cortex-M7). For the short lists of the core (n ≤ 128: at most ~8,000
/// comparisons). Keys compare by `PartialOrd`; NaN keys sort last.
pub(crate) fn sort_by_key_desc<T: Copy, K: PartialOrd, F: Fn(&T) -> K>(v: &mut [T], key: F) {
    for i in 1..v.len() {
        let mut j = i;
        while j > 0 {
            let (Some(a), Some(b)) = (v.get(j - 1), v.get(j)) else {
                break;
            };
            let (ka, kb) = (key(a), key(b));
            // move b before a only when b's key is strictly larger (stability), or a's is NaN
            let a_nan = ka.partial_cmp(&ka).is_none();
            let b_nan = kb.partial_cmp(&kb).is_none();
            if kb > ka || (a_nan && !b_nan) {
                v.swap(j - 1, j);
                j -= 1;
            } else {
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sqrt_equals_libm_bit_for_bit_from_zero_to_infinity() {
        // every exponent, subnormals and +inf included, as the firmware's start-up check
        let mut bits = 0u32;
        let mut n = 0;
        while bits <= 0x7f80_0000 {
            for b in [bits, bits | 1, bits.saturating_sub(1)] {
                if b > 0x7f80_0000 {
                    continue;
                }
                let x = f32::from_bits(b);
                assert_eq!(sqrt(x).to_bits(), libm::sqrtf(x).to_bits(), "sqrt({x:e})");
                n += 1;
            }
            bits += 0x7f80_0000 >> 16;
        }
        assert!(n > 190_000, "{n}");
        assert_eq!(sqrt(-0.0).to_bits(), (-0.0f32).to_bits());
        assert!(sqrt(-1.0).is_nan());
        assert_eq!(sqrt(f32::MAX), libm::sqrtf(f32::MAX));
    }

    #[test]
    fn fast_exp_relative_error_is_within_bound_on_weight_range() {
        let mut x = -20.0f32;
        while x <= 0.0 {
            let e = exp(x);
            let f = fast_exp(x);
            assert!(abs(f - e) <= 4e-3 * e, "x={x} exp={e} fast={f}");
            x += 0.01;
        }
    }

    #[test]
    fn rem_euclid_fast_paths_equal_fmodf_bit_for_bit() {
        let slow = |x: f32, m: f32| {
            let r = libm::fmodf(x, m);
            if r < 0.0 {
                let s = r + m;
                if s >= m {
                    0.0
                } else {
                    s
                }
            } else {
                r
            }
        };
        let tau = core::f32::consts::TAU;
        let mut k = 0x1234_5678u32;
        for i in 0..200_000 {
            k ^= k << 13;
            k ^= k >> 17;
            k ^= k << 5;
            let u = (k >> 8) as f32 / 16_777_216.0;
            let x = match i % 4 {
                0 => (u - 0.5) * 6.0 * tau,
                1 => tau * (1.0 - u * 1e-6),
                2 => -u * 1e-6,
                _ => f32::from_bits(k),
            };
            for m in [tau, 3.0, 1e-3] {
                let (a, b) = (rem_euclid(x, m), slow(x, m));
                assert!(
                    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                    "{x} {m}"
                );
            }
        }
        for x in [-tau, tau, 2.0 * tau, -0.0, 0.0, f32::INFINITY, f32::NAN] {
            let (a, b) = (rem_euclid(x, tau), slow(x, tau));
            assert!(
                a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                "{x}"
            );
        }
    }

    #[test]
    fn rem_euclid_stays_in_range_for_tiny_negative() {
        let r = rem_euclid(-1e-9, core::f32::consts::TAU);
        assert!((0.0..core::f32::consts::TAU).contains(&r));
        assert_eq!(rem_euclid(7.0, 3.0), 1.0);
        assert_eq!(rem_euclid(-1.0, 3.0), 2.0);
    }

    #[test]
    fn wrap_pi_maps_three_pi_halves_to_minus_half_pi() {
        let w = wrap_pi(1.5 * core::f32::consts::PI);
        assert!(abs(w + 0.5 * core::f32::consts::PI) < 1e-5);
    }

    #[test]
    fn trunc_i32_is_the_cast_inside_its_range() {
        let mut st = 3u32;
        for k in 0..100_000 {
            st = st.wrapping_mul(1664525).wrapping_add(1013904223);
            // pixel-sized values with fractions, and magnitudes up to 2^31
            let x = if k % 2 == 0 {
                (st >> 8) as f32 / 256.0 - 16_000.0
            } else {
                f32::from_bits(st & 0x4EFF_FFFF) * if st & 1 == 0 { 1.0 } else { -1.0 }
            };
            if x.abs() < 2_147_483_648.0 {
                assert_eq!(trunc_i32(x), x as i32, "{x}");
            }
        }
        for x in [
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            0.999_999_9,
            1.0,
            -1.0,
            340.49,
            2_147_483_520.0,
        ] {
            assert_eq!(trunc_i32(x), x as i32, "{x}");
        }
    }

    #[test]
    fn clamp_sends_nan_to_low_bound() {
        assert_eq!(clamp(f32::NAN, 0.0, 1.0), 0.0);
        assert_eq!(clamp(2.0, 0.0, 1.0), 1.0);
    }
}
