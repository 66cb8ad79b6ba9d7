//! Byte-wise min and max over rows: the opening's erosion and dilation, the min/max
//! filters, the saturation windows and the top-hat marks of `pyramid`.
//!
//! Every function is exact (min, max, a saturating difference and a compare), so any
//! implementation gives the same bytes. Elsewhere the plain byte loops below are what
//! the compiler vectorises (SSE2 takes 16 bytes per instruction). A Cortex-M7 has no
//! vector unit, and there each byte of those loops costs two loads, a compare, a
//! conditional move and a store; on 32-bit Arm with the DSP extension (ARMv7E-M, e.g.
//! `thumbv7em-none-eabihf`) the functions take four bytes per word instead, with the
//! extension's `usub8` (per-byte compare, into the APSR.GE flags), `sel` (per-byte
//! pick by those flags) and `uqsub8` (per-byte saturating difference).
//!
//! Cost: on the Cortex-M7 this took the motion stage from 44.5 M to 30.4 M instructions
//! per 340x185 frame, outputs unchanged; on x86 the loops are the same as before
//! (`docs/motion.md`, session 7).

/// `u[i] max v[i]` (`MAX`) or `min` per byte of four packed bytes.
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[allow(unsafe_code)]
#[inline(always)]
fn pick4<const MAX: bool>(u: u32, v: u32) -> u32 {
    let r: u32;
    // `sel` takes its first operand where GE is set (u[i] >= v[i]): u for the max, v for
    // the min, so the pair (a, b) is ordered in Rust and one block serves both.
    let (a, b) = if MAX { (u, v) } else { (v, u) };
    // SAFETY: `usub8` and `sel` read and write core registers only: `usub8` writes `r`
    // (declared `out`, not `lateout`, so it is not allocated over any input, `a` and `b`
    // being those `sel` still reads) and the APSR.GE flags (GE[i] = u[i] >= v[i]; the
    // block does not claim `preserves_flags`, so the compiler assumes the flags
    // clobbered); `sel` overwrites `r` byte by byte from `a` or `b` by GE. No memory is
    // read or written (`nomem`), no stack is used (`nostack`), and the result depends
    // only on the inputs (`pure`). ARMv7E-M has both instructions (the DSP extension).
    // Stable Rust cannot `cfg` on Arm's target features, so the gate is the architecture
    // and ABI; an `eabihf` core without DSP should make the assembler reject the block
    // at build time (not tried: only `thumbv7em-none-eabihf` is built).
    unsafe {
        core::arch::asm!(
            "usub8 {r}, {u}, {v}",
            "sel {r}, {a}, {b}",
            u = in(reg) u,
            v = in(reg) v,
            a = in(reg) a,
            b = in(reg) b,
            r = out(reg) r,
            options(pure, nomem, nostack)
        );
    }
    r
}

/// Per byte of four packed bytes: 1 where `a[i] − b[i] > tau` (saturating at 0), else 0;
/// `tau1` is `tau + 1` in every byte (`tau` < 255).
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[allow(unsafe_code)]
#[inline(always)]
fn tophat4(a: u32, b: u32, tau1: u32) -> u32 {
    let r: u32;
    // SAFETY: as in `pick4`: `uqsub8` (per-byte saturating difference), `usub8` (sets
    // GE[i] = d[i] >= tau + 1) and `sel` (1 or 0 per byte by GE) use core registers and
    // the APSR.GE flags only; `d` and `r` are `out` operands, so neither is allocated
    // over an input the later instructions still read, and `r` is written last. No
    // memory, no stack, result a function of the inputs.
    unsafe {
        core::arch::asm!(
            "uqsub8 {d}, {a}, {b}",
            "usub8 {r}, {d}, {t}",
            "sel {r}, {one}, {zero}",
            a = in(reg) a,
            b = in(reg) b,
            t = in(reg) tau1,
            one = in(reg) 0x0101_0101u32,
            zero = in(reg) 0u32,
            d = out(reg) _,
            r = out(reg) r,
            options(pure, nomem, nostack)
        );
    }
    r
}

/// Little-endian word of 4 bytes (one unaligned load on ARMv7-M); 0 unless `b` holds
/// exactly 4 (the pyramid's two-pixel vertical pass reads its rows with it too).
#[cfg_attr(not(any(target_arch = "arm", test)), allow(dead_code))]
#[inline(always)]
pub(super) fn word(b: &[u8]) -> u32 {
    match b.try_into() {
        Ok(a) => u32::from_le_bytes(a),
        Err(_) => 0,
    }
}

/// The word-wise parts: each handles the first `len / 4 * 4` bytes and returns that
/// count (0 where there is no DSP path; the byte loops then do everything).
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
mod words {
    use super::{pick4, tophat4, word};

    #[inline(always)]
    pub fn pick<const MAX: bool>(out: &mut [u8], u: &[u8], v: &[u8]) -> usize {
        for ((o, a), b) in out
            .chunks_exact_mut(4)
            .zip(u.chunks_exact(4))
            .zip(v.chunks_exact(4))
        {
            o.copy_from_slice(&pick4::<MAX>(word(a), word(b)).to_le_bytes());
        }
        out.len() / 4 * 4
    }

    #[inline(always)]
    pub fn pick_assign<const MAX: bool>(a: &mut [u8], b: &[u8]) -> usize {
        for (x, y) in a.chunks_exact_mut(4).zip(b.chunks_exact(4)) {
            let r = pick4::<MAX>(word(x), word(y));
            x.copy_from_slice(&r.to_le_bytes());
        }
        a.len() / 4 * 4
    }

    #[inline(always)]
    pub fn max_of(a: &[u8]) -> (usize, u8) {
        let mut acc = 0u32;
        for x in a.chunks_exact(4) {
            acc = pick4::<true>(acc, word(x));
        }
        (
            a.len() / 4 * 4,
            acc.to_le_bytes().into_iter().fold(0, u8::max),
        )
    }

    #[inline(always)]
    pub fn tophat(m: &mut [u8], raw: &[u8], opened: &[u8], tau: u8) -> (usize, bool) {
        if tau == u8::MAX {
            return (0, false);
        }
        let t1 = u32::from(tau + 1) * 0x0101_0101;
        let mut acc = 0u32;
        for ((o, a), b) in m
            .chunks_exact_mut(4)
            .zip(raw.chunks_exact(4))
            .zip(opened.chunks_exact(4))
        {
            let r = tophat4(word(a), word(b), t1);
            acc |= r;
            o.copy_from_slice(&r.to_le_bytes());
        }
        (m.len() / 4 * 4, acc != 0)
    }
}

#[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
mod words {
    #[inline(always)]
    pub fn pick<const MAX: bool>(_: &mut [u8], _: &[u8], _: &[u8]) -> usize {
        0
    }

    #[inline(always)]
    pub fn pick_assign<const MAX: bool>(_: &mut [u8], _: &[u8]) -> usize {
        0
    }

    #[inline(always)]
    pub fn max_of(_: &[u8]) -> (usize, u8) {
        (0, 0)
    }

    #[inline(always)]
    pub fn tophat(_: &mut [u8], _: &[u8], _: &[u8], _: u8) -> (usize, bool) {
        (0, false)
    }
}

/// `out[i] = u[i] max v[i]` (`MAX`) or `min`, over the shortest of the three.
#[inline]
pub fn pick<const MAX: bool>(out: &mut [u8], u: &[u8], v: &[u8]) {
    let n = out.len().min(u.len()).min(v.len());
    let (out, u, v) = (&mut out[..n], &u[..n], &v[..n]);
    let done = words::pick::<MAX>(out, u, v);
    for ((o, &a), &b) in out[done..].iter_mut().zip(&u[done..]).zip(&v[done..]) {
        *o = if MAX { a.max(b) } else { a.min(b) };
    }
}

/// `a[i] = a[i] max b[i]` (`MAX`) or `min`, over the shorter of the two.
#[inline]
pub fn pick_assign<const MAX: bool>(a: &mut [u8], b: &[u8]) {
    let n = a.len().min(b.len());
    let (a, b) = (&mut a[..n], &b[..n]);
    let done = words::pick_assign::<MAX>(a, b);
    for (x, &y) in a[done..].iter_mut().zip(&b[done..]) {
        *x = if MAX { (*x).max(y) } else { (*x).min(y) };
    }
}

/// The largest byte of `a` (0 for none).
#[inline]
pub fn max_of(a: &[u8]) -> u8 {
    let (done, m) = words::max_of(a);
    a[done..].iter().fold(m, |m, &v| m.max(v))
}

/// `m[i] = (raw[i] − opened[i] > tau) as u8` (the difference saturating at 0); whether
/// any is set.
#[inline]
pub fn tophat(m: &mut [u8], raw: &[u8], opened: &[u8], tau: u8) -> bool {
    let n = m.len().min(raw.len()).min(opened.len());
    let (m, raw, opened) = (&mut m[..n], &raw[..n], &opened[..n]);
    let (done, mut any) = words::tophat(m, raw, opened, tau);
    for ((o, &a), &b) in m[done..].iter_mut().zip(&raw[done..]).zip(&opened[done..]) {
        *o = (a.saturating_sub(b) > tau) as u8;
        any |= *o != 0;
    }
    any
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_buf::TestBuf;

    fn noise(n: usize, seed: u32) -> TestBuf<u8> {
        let mut s = seed.wrapping_mul(2_654_435_761) | 1;
        let mut v = TestBuf::new(0u8, n);
        for x in v.iter_mut() {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            // bias towards the extremes and equal values, where compares go wrong
            *x = match s % 7 {
                0 => 0,
                1 => 255,
                2 => 128,
                _ => (s >> 24) as u8,
            };
        }
        v
    }

    #[test]
    fn byte_functions_equal_their_definitions() {
        for n in [0, 1, 3, 4, 5, 15, 16, 17, 340, 343] {
            let (a, b) = (noise(n, 1 + n as u32), noise(n, 99 + n as u32));
            let mut o = TestBuf::new(0u8, n);
            pick::<true>(&mut o, &a, &b);
            assert!((0..n).all(|i| o[i] == a[i].max(b[i])), "max n {n}");
            pick::<false>(&mut o, &a, &b);
            assert!((0..n).all(|i| o[i] == a[i].min(b[i])), "min n {n}");
            let mut x = TestBuf::new(0u8, n);
            x.copy_from_slice(&a);
            pick_assign::<true>(&mut x, &b);
            assert!((0..n).all(|i| x[i] == a[i].max(b[i])), "max= n {n}");
            x.copy_from_slice(&a);
            pick_assign::<false>(&mut x, &b);
            assert!((0..n).all(|i| x[i] == a[i].min(b[i])), "min= n {n}");
            assert_eq!(max_of(&a), a.iter().copied().max().unwrap_or(0), "n {n}");
            for tau in [0u8, 1, 60, 127, 128, 254, 255] {
                let any = tophat(&mut o, &a, &b, tau);
                let want = |i: usize| (a[i].saturating_sub(b[i]) > tau) as u8;
                assert!((0..n).all(|i| o[i] == want(i)), "tophat n {n} tau {tau}");
                assert_eq!(any, (0..n).any(|i| want(i) != 0), "n {n} tau {tau}");
            }
        }
    }
}
