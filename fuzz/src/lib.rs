//! Shared pieces of the fuzz targets: turning fuzzer bytes into a session of frames,
//! parameter changes and background frames for the core.
//!
//! A session is a short script: each [`Op`] is drawn from the input with `arbitrary`.
//! Frames are mostly the `Tiny` preset's 64x48 (where the pipeline does its real work),
//! sometimes an arbitrary size (to hit `FrameTooSmall`, `FrameTooLarge`, `ShortBuffer`,
//! including sizes whose byte count overflows `usize`), with contents from a few
//! generators chosen to reach every stage: raw fuzzer bytes (tiled), constants (all 0,
//! all 255), checkerboards, a single bright pixel, half-planes and bars (real edges, so
//! detections and trackers appear), dense snow, the previous frame shifted (camera motion,
//! so the flow estimator converges) and the previous frame inverted (alternating frames).

use arbitrary::{Arbitrary, Result, Unstructured};
use snowline_core::param::FieldInfo;
use snowline_core::Params;

/// Width of the fuzzed preset.
pub const W: usize = 64;
/// Height of the fuzzed preset.
pub const H: usize = 48;

/// How a frame's pixels are made.
#[derive(Debug, Clone, Copy)]
pub enum Pattern {
    /// Fuzzer bytes, tiled to fill the frame.
    Raw,
    /// Every pixel the same value.
    Const(u8),
    /// Squares of side `1 + period % 8` alternating between two values.
    Checker { period: u8, a: u8, b: u8 },
    /// A dark frame with one bright pixel.
    Single { x: u8, y: u8, v: u8 },
    /// a·x + b·y > c is bright: one straight edge at any angle.
    HalfPlane { a: i8, b: i8, c: i16, lo: u8, hi: u8 },
    /// A bright bar between two parallel lines: two edges of opposite polarity.
    Bar { a: i8, b: i8, c: i16, width: u8, lo: u8, hi: u8 },
    /// Random bright blobs over a ramp (marine snow).
    Snow { seed: u32, count: u8 },
    /// The previous frame moved by (dx, dy) pixels (edges replicated).
    Shift { dx: i8, dy: i8 },
    /// 255 minus the previous frame.
    Invert,
}

impl<'a> Arbitrary<'a> for Pattern {
    fn arbitrary(u: &mut Unstructured<'a>) -> Result<Self> {
        Ok(match u.int_in_range(0u8..=9)? {
            0 => Pattern::Raw,
            1 => Pattern::Const(*u.choose(&[0u8, 255, 128, 1, 254])?),
            2 => Pattern::Const(u.arbitrary()?),
            3 => Pattern::Checker {
                period: u.arbitrary()?,
                a: u.arbitrary()?,
                b: u.arbitrary()?,
            },
            4 => Pattern::Single {
                x: u.arbitrary()?,
                y: u.arbitrary()?,
                v: u.arbitrary()?,
            },
            5 => Pattern::HalfPlane {
                a: u.arbitrary()?,
                b: u.arbitrary()?,
                c: u.arbitrary()?,
                lo: u.arbitrary()?,
                hi: u.arbitrary()?,
            },
            6 => Pattern::Bar {
                a: u.arbitrary()?,
                b: u.arbitrary()?,
                c: u.arbitrary()?,
                width: u.arbitrary()?,
                lo: u.arbitrary()?,
                hi: u.arbitrary()?,
            },
            7 => Pattern::Snow {
                seed: u.arbitrary()?,
                count: u.arbitrary()?,
            },
            8 => Pattern::Shift {
                dx: u.int_in_range(-6..=6)?,
                dy: u.int_in_range(-6..=6)?,
            },
            _ => Pattern::Invert,
        })
    }
}

/// A frame's size and layout.
#[derive(Debug, Clone, Copy)]
pub struct Shape {
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
    /// Three bytes per pixel.
    pub rgb: bool,
    /// Bytes missing from the end of the buffer (a short buffer is an error, not a
    /// panic).
    pub short: usize,
}

impl<'a> Arbitrary<'a> for Shape {
    fn arbitrary(u: &mut Unstructured<'a>) -> Result<Self> {
        let (width, height) = match u.int_in_range(0u8..=15)? {
            // 3 in 4: the preset's own size
            0..=11 => (W, H),
            12 => (u.int_in_range(0..=2 * W)?, u.int_in_range(0..=2 * H)?),
            // oversize, including what a camera sends (720x480) and huge dimensions
            13 => (*u.choose(&[720, 100, 65, 128])?, *u.choose(&[480, 100, 49, 96])?),
            14 => (u.arbitrary::<u32>()? as usize, u.arbitrary::<u16>()? as usize),
            _ => (usize::MAX / u.int_in_range(1..=4)?, u.int_in_range(1..=8)?),
        };
        Ok(Shape {
            width,
            height,
            rgb: u.ratio(1, 5)?,
            short: if u.ratio(1, 16)? {
                u.int_in_range(1..=64)?
            } else {
                0
            },
        })
    }
}

/// One step of a session.
#[derive(Debug, Clone, Copy)]
pub enum Op {
    /// Process a frame.
    Frame(Shape, Pattern),
    /// Learn a background frame.
    Background(Shape, Pattern),
    /// Set one parameter (section index, field index, value); errors are expected.
    Set(usize, usize, f64),
    /// Forget the background.
    ResetBackground,
    /// Forget every frame and track.
    Reset,
}

/// A value for a field: mostly inside its range, sometimes its ends, sometimes outside,
/// sometimes not a number at all.
pub fn value_for(f: &FieldInfo, u: &mut Unstructured<'_>) -> Result<f64> {
    let frac = u.arbitrary::<u16>()? as f64 / u16::MAX as f64;
    let span = f.max - f.min;
    let inside = f.min + frac * span;
    Ok(match u.int_in_range(0u8..=9)? {
        0..=3 => {
            if f.integer {
                inside.round().clamp(f.min, f.max)
            } else {
                inside
            }
        }
        4 => f.min,
        5 => f.max,
        6 => f.min - 1.0 - frac,
        7 => f.max + 1.0 + frac * span.abs().max(1.0),
        8 => *u.choose(&[f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -0.0, 1e300])?,
        _ => f64::from_bits(u.arbitrary()?),
    })
}

impl<'a> Arbitrary<'a> for Op {
    fn arbitrary(u: &mut Unstructured<'a>) -> Result<Self> {
        Ok(match u.int_in_range(0u8..=15)? {
            0..=9 => Op::Frame(u.arbitrary()?, u.arbitrary()?),
            10 => Op::Background(u.arbitrary()?, u.arbitrary()?),
            11..=13 => {
                let s = u.choose_index(Params::SECTIONS.len())?;
                let fields = Params::SECTIONS[s].1;
                if fields.is_empty() {
                    Op::Reset
                } else {
                    let f = u.choose_index(fields.len())?;
                    Op::Set(s, f, value_for(&fields[f], u)?)
                }
            }
            14 => Op::ResetBackground,
            _ => Op::Reset,
        })
    }
}

/// At most this many ops per input (bounds the time per input).
pub const MAX_OPS: usize = 24;

/// Draws a session: initial parameter settings, then ops.
pub fn session(u: &mut Unstructured<'_>) -> Vec<Op> {
    let mut ops = Vec::new();
    while ops.len() < MAX_OPS && !u.is_empty() {
        match u.arbitrary::<Op>() {
            Ok(op) => ops.push(op),
            Err(_) => break,
        }
    }
    if ops.is_empty() {
        ops.push(Op::Frame(
            Shape {
                width: W,
                height: H,
                rgb: false,
                short: 0,
            },
            Pattern::Raw,
        ));
    }
    ops
}

/// Renders `pattern` into `buf` (gray, `w`×`h`) given the previous gray frame `prev`
/// (same size, or empty) and the raw fuzzer bytes `raw`.
pub fn render(pattern: Pattern, buf: &mut [u8], w: usize, h: usize, prev: &[u8], raw: &[u8]) {
    let n = w * h;
    let buf = &mut buf[..n];
    let have_prev = prev.len() == n;
    match pattern {
        Pattern::Raw => {
            if raw.is_empty() {
                buf.fill(0);
            } else {
                for (b, r) in buf.iter_mut().zip(raw.iter().cycle()) {
                    *b = *r;
                }
            }
        }
        Pattern::Const(v) => buf.fill(v),
        Pattern::Checker { period, a, b } => {
            let p = 1 + (period % 8) as usize;
            for y in 0..h {
                for x in 0..w {
                    buf[y * w + x] = if (x / p + y / p) % 2 == 0 { a } else { b };
                }
            }
        }
        Pattern::Single { x, y, v } => {
            buf.fill(0);
            if w > 0 && h > 0 {
                buf[(y as usize % h) * w + x as usize % w] = v;
            }
        }
        Pattern::HalfPlane { a, b, c, lo, hi } => {
            for y in 0..h {
                for x in 0..w {
                    let s = a as i32 * x as i32 + b as i32 * y as i32 - c as i32 / 8;
                    buf[y * w + x] = if s > 0 { hi } else { lo };
                }
            }
        }
        Pattern::Bar {
            a,
            b,
            c,
            width,
            lo,
            hi,
        } => {
            let norm = ((a as f32).powi(2) + (b as f32).powi(2)).sqrt().max(1.0);
            for y in 0..h {
                for x in 0..w {
                    let s = (a as f32 * x as f32 + b as f32 * y as f32 - c as f32 / 8.0) / norm;
                    let inside = s > 0.0 && s < 1.0 + (width % 24) as f32;
                    buf[y * w + x] = if inside { hi } else { lo };
                }
            }
        }
        Pattern::Snow { seed, count } => {
            let mut s = seed as u64 | 1;
            let mut next = move || {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                s
            };
            for y in 0..h {
                for x in 0..w {
                    buf[y * w + x] = (20 + (x + y) % 40) as u8;
                }
            }
            if w > 0 && h > 0 {
                for _ in 0..count {
                    let r = next() as usize;
                    let (bx, by, sz) = (r % w, (r >> 16) % h, 1 + (r >> 32) % 4);
                    for j in by..(by + sz).min(h) {
                        for i in bx..(bx + sz).min(w) {
                            buf[j * w + i] = 200 + (r >> 40) as u8 % 56;
                        }
                    }
                }
            }
        }
        Pattern::Shift { dx, dy } => {
            if !have_prev {
                buf.fill(64);
            } else {
                for y in 0..h {
                    for x in 0..w {
                        let sx = (x as isize - dx as isize).clamp(0, w as isize - 1) as usize;
                        let sy = (y as isize - dy as isize).clamp(0, h as isize - 1) as usize;
                        buf[y * w + x] = prev[sy * w + sx];
                    }
                }
            }
        }
        Pattern::Invert => {
            if have_prev {
                for (b, p) in buf.iter_mut().zip(prev) {
                    *b = 255 - p;
                }
            } else {
                buf.fill(255);
            }
        }
    }
}

/// Largest frame the targets actually allocate (bigger shapes are offered with a
/// buffer of this size, so they exercise the size checks without the memory).
pub const MAX_ALLOC: usize = 720 * 480 * 3;

/// The bytes of a frame of `shape` made with `pattern`: (data, gray copy for the next
/// frame's `Shift`/`Invert`, width, height).
pub fn frame_bytes(shape: &Shape, pattern: Pattern, prev: &[u8], raw: &[u8]) -> (Vec<u8>, Vec<u8>) {
    let (w, h) = (shape.width, shape.height);
    let n = w.checked_mul(h).filter(|&n| n.saturating_mul(3) <= MAX_ALLOC);
    let Some(n) = n else {
        // a size too big to render: a small buffer, the core must refuse it
        return (raw.iter().copied().take(4096).collect(), Vec::new());
    };
    let mut gray = vec![0u8; n];
    render(pattern, &mut gray, w, h, prev, raw);
    let mut data = if shape.rgb {
        let mut v = Vec::with_capacity(3 * n);
        for (i, g) in gray.iter().enumerate() {
            // colour that still has the gray's luminance structure
            let r = raw.get(i % raw.len().max(1)).copied().unwrap_or(0);
            v.extend_from_slice(&[*g, g.wrapping_add(r & 7), g.saturating_sub(r >> 5)]);
        }
        v
    } else {
        gray.clone()
    };
    let keep = data.len().saturating_sub(shape.short);
    data.truncate(keep);
    (data, gray)
}
