//! Ingest: camera frame in, gray working frame out (SPEC §3.1, thesis §3.2.1, eq. 3.1).
//!
//! Steps, in this order:
//! 1. crop to a rectangle given in the *input's* pixel coordinates (the thesis drops a
//!    video overlay this way);
//! 2. optional de-interlacing: keep the even field (rows 0, 2, 4, …) and average pixel
//!    pairs horizontally, so 720x480 becomes 360x240;
//! 3. optional integer downscale by N (box average of N×N working pixels);
//! 4. gray = 0.2989 R + 0.5870 G + 0.1140 B for RGB input, computed exactly in integers
//!    as ⌊(2989 R + 5870 G + 1140 B + 5000) / 10000⌋ — the float formula rounded half up,
//!    bit-exact for all 2^24 colours (tested exhaustively below); gray input passes
//!    through.
//!
//! [`IngestParams::to_input`] maps working coordinates back to the input's pixels.
//!
//! Cost: one pass over the cropped input; gray input with no de-interlace or downscale
//! is a row-by-row copy.

use crate::param::{field, FieldInfo, ParamError, Tunable};

/// Layout of the caller's pixel bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum PixelFormat {
    /// One byte per pixel.
    Gray8,
    /// Three bytes per pixel, R, G, B.
    Rgb888,
}

impl PixelFormat {
    /// Bytes per pixel.
    pub const fn bytes_per_pixel(self) -> usize {
        match self {
            PixelFormat::Gray8 => 1,
            PixelFormat::Rgb888 => 3,
        }
    }
}

/// One input frame, borrowed from the caller.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// Pixel bytes, row-major, no padding.
    pub data: &'a [u8],
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Byte layout.
    pub format: PixelFormat,
}

impl<'a> Frame<'a> {
    /// A gray frame.
    pub const fn gray(data: &'a [u8], width: usize, height: usize) -> Self {
        Self {
            data,
            width,
            height,
            format: PixelFormat::Gray8,
        }
    }

    /// An RGB frame.
    pub const fn rgb(data: &'a [u8], width: usize, height: usize) -> Self {
        Self {
            data,
            width,
            height,
            format: PixelFormat::Rgb888,
        }
    }
}

/// Errors of the ingest stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum IngestError {
    /// The frame has zero width or height.
    Empty,
    /// `data` is shorter than width × height × bytes per pixel.
    ShortBuffer {
        /// Bytes needed.
        needed: usize,
        /// Bytes given.
        given: usize,
    },
    /// The crop rectangle is empty or reaches outside the frame.
    CropOutside {
        /// Input width.
        width: usize,
        /// Input height.
        height: usize,
    },
    /// After crop, de-interlace and downscale the frame is still above the core's bound.
    FrameTooLarge {
        /// Working width.
        width: usize,
        /// Working height.
        height: usize,
        /// The core's maximum width.
        max_width: usize,
        /// The core's maximum height.
        max_height: usize,
    },
    /// De-interlace and downscale leave fewer than 8×8 pixels.
    FrameTooSmall {
        /// Working width.
        width: usize,
        /// Working height.
        height: usize,
    },
}

impl core::fmt::Display for IngestError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            IngestError::Empty => write!(f, "frame has zero width or height"),
            IngestError::ShortBuffer { needed, given } => {
                write!(f, "frame buffer has {given} bytes, {needed} needed")
            }
            IngestError::CropOutside { width, height } => {
                write!(f, "crop rectangle is empty or outside the {width}x{height} frame")
            }
            IngestError::FrameTooLarge {
                width,
                height,
                max_width,
                max_height,
            } => write!(
                f,
                "working frame is {width}x{height}; the core is built for at most {max_width}x{max_height}"
            ),
            IngestError::FrameTooSmall { width, height } => {
                write!(f, "working frame is {width}x{height}; at least 8x8 is needed")
            }
        }
    }
}

impl core::error::Error for IngestError {}

/// A crop rectangle in input pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Rect {
    /// Left column.
    pub x: usize,
    /// Top row.
    pub y: usize,
    /// Width (0 = no crop).
    pub w: usize,
    /// Height (0 = no crop).
    pub h: usize,
}

/// Ingest configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IngestParams {
    /// Crop rectangle in input pixels; `w == 0 || h == 0` means no crop.
    pub crop: Rect,
    /// Keep the even field and halve the width.
    pub deinterlace: bool,
    /// Integer box downscale factor (1 = off).
    pub downscale: u32,
}

impl Default for IngestParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl IngestParams {
    /// No crop, no de-interlace, no downscale.
    pub const DEFAULT: Self = Self {
        crop: Rect {
            x: 0,
            y: 0,
            w: 0,
            h: 0,
        },
        deinterlace: false,
        downscale: 1,
    };

    fn crop_for(&self, width: usize, height: usize) -> Result<Rect, IngestError> {
        if self.crop.w == 0 || self.crop.h == 0 {
            return Ok(Rect {
                x: 0,
                y: 0,
                w: width,
                h: height,
            });
        }
        let c = self.crop;
        let inside = c.x.checked_add(c.w).is_some_and(|r| r <= width)
            && c.y.checked_add(c.h).is_some_and(|b| b <= height);
        if inside {
            Ok(c)
        } else {
            Err(IngestError::CropOutside { width, height })
        }
    }

    /// Horizontal and vertical input-pixel steps per working pixel.
    fn steps(&self) -> (usize, usize) {
        let n = self.downscale.max(1) as usize;
        let sx = if self.deinterlace { 2 * n } else { n };
        let sy = if self.deinterlace { 2 * n } else { n };
        (sx, sy)
    }

    /// Working-frame size for an input of `width` × `height`, checked against the bound.
    pub fn output_size(
        &self,
        width: usize,
        height: usize,
        max_width: usize,
        max_height: usize,
    ) -> Result<(usize, usize), IngestError> {
        if width == 0 || height == 0 {
            return Err(IngestError::Empty);
        }
        let c = self.crop_for(width, height)?;
        let n = self.downscale.max(1) as usize;
        let (w, h) = if self.deinterlace {
            (c.w / 2 / n, c.h.div_ceil(2) / n)
        } else {
            (c.w / n, c.h / n)
        };
        if w > max_width || h > max_height {
            return Err(IngestError::FrameTooLarge {
                width: w,
                height: h,
                max_width,
                max_height,
            });
        }
        if w < 8 || h < 8 {
            return Err(IngestError::FrameTooSmall {
                width: w,
                height: h,
            });
        }
        Ok((w, h))
    }

    /// Maps a working-frame coordinate (pixel centres at integers) back to the input's
    /// pixel coordinates. For an input of `width` × `height` (needed to resolve "no crop").
    pub fn to_input(&self, x: f32, y: f32) -> (f32, f32) {
        let (sx, _) = self.steps();
        let n = self.downscale.max(1) as f32;
        let (ox, oy) = if self.crop.w == 0 || self.crop.h == 0 {
            (0.0, 0.0)
        } else {
            (self.crop.x as f32, self.crop.y as f32)
        };
        let xi = ox + sx as f32 * x + (sx as f32 - 1.0) * 0.5;
        let yi = if self.deinterlace {
            // field rows 2(jN + k), k < N: centre at 2Nj + (N − 1)
            oy + 2.0 * n * y + (n - 1.0)
        } else {
            oy + n * y + (n - 1.0) * 0.5
        };
        (xi, yi)
    }
}

impl Tunable for IngestParams {
    const SECTION: &'static str = "ingest";
    const FIELDS: &'static [FieldInfo] = &[
        field(
            "crop_x",
            "crop rectangle left column, input pixels",
            0.0,
            65535.0,
            true,
        ),
        field(
            "crop_y",
            "crop rectangle top row, input pixels",
            0.0,
            65535.0,
            true,
        ),
        field(
            "crop_w",
            "crop rectangle width, input pixels (0 = no crop)",
            0.0,
            65535.0,
            true,
        ),
        field(
            "crop_h",
            "crop rectangle height, input pixels (0 = no crop)",
            0.0,
            65535.0,
            true,
        ),
        field(
            "deinterlace",
            "1 = keep the even field and halve the width (720x480 -> 360x240)",
            0.0,
            1.0,
            true,
        ),
        field(
            "downscale",
            "integer box downscale factor after de-interlacing (1 = off)",
            1.0,
            8.0,
            true,
        ),
    ];

    fn get(&self, name: &str) -> Option<f64> {
        Some(match name {
            "crop_x" => self.crop.x as f64,
            "crop_y" => self.crop.y as f64,
            "crop_w" => self.crop.w as f64,
            "crop_h" => self.crop.h as f64,
            "deinterlace" => self.deinterlace as u8 as f64,
            "downscale" => self.downscale as f64,
            _ => return None,
        })
    }

    fn set_unchecked(&mut self, name: &str, value: f64) {
        let v = value as usize;
        match name {
            "crop_x" => self.crop.x = v,
            "crop_y" => self.crop.y = v,
            "crop_w" => self.crop.w = v,
            "crop_h" => self.crop.h = v,
            "deinterlace" => self.deinterlace = v != 0,
            "downscale" => self.downscale = v as u32,
            _ => {}
        }
    }

    fn validate_rules(&self) -> Result<(), ParamError> {
        if (self.crop.w == 0) != (self.crop.h == 0) {
            return Err(ParamError::Inconsistent {
                field: "crop_w",
                rule: "crop_w and crop_h must both be 0 (no crop) or both positive",
            });
        }
        Ok(())
    }
}

/// Gray level of one RGB pixel by eq. 3.1, exactly rounded (half up).
///
/// ```
/// assert_eq!(snowline_core::ingest::gray_of(255, 255, 255), 255);
/// assert_eq!(snowline_core::ingest::gray_of(100, 0, 0), 30); // 29.89
/// ```
#[inline]
pub const fn gray_of(r: u8, g: u8, b: u8) -> u8 {
    // max numerator 9999·255 + 5000 < 2^22: no overflow in u32; the quotient is ≤ 255.
    ((2989 * r as u32 + 5870 * g as u32 + 1140 * b as u32 + 5000) / 10000) as u8
}

/// Converts `frame` into the working gray frame `out` and returns its size.
///
/// `out` must hold at least `max_width * max_height` bytes.
pub fn ingest(
    frame: &Frame<'_>,
    params: &IngestParams,
    out: &mut [u8],
    max_width: usize,
    max_height: usize,
) -> Result<(usize, usize), IngestError> {
    let bpp = frame.format.bytes_per_pixel();
    let needed = frame
        .width
        .checked_mul(frame.height)
        .and_then(|p| p.checked_mul(bpp))
        .ok_or(IngestError::Empty)?;
    if frame.data.len() < needed {
        return Err(IngestError::ShortBuffer {
            needed,
            given: frame.data.len(),
        });
    }
    let (w, h) = params.output_size(frame.width, frame.height, max_width, max_height)?;
    let out_len = w * h;
    if out.len() < out_len {
        return Err(IngestError::ShortBuffer {
            needed: out_len,
            given: out.len(),
        });
    }
    let c = params.crop_for(frame.width, frame.height)?;
    let (sx, sy) = params.steps();
    let n = params.downscale.max(1) as usize;
    let stride = frame.width * bpp;
    let gray_at = |x: usize, y: usize| -> u32 {
        let i = y * stride + x * bpp;
        match frame.format {
            PixelFormat::Gray8 => frame.data[i] as u32,
            PixelFormat::Rgb888 => {
                gray_of(frame.data[i], frame.data[i + 1], frame.data[i + 2]) as u32
            }
        }
    };
    if sx == 1 && sy == 1 {
        for (j, orow) in out[..out_len].chunks_exact_mut(w).enumerate() {
            let y = c.y + j;
            let start = y * stride + c.x * bpp;
            let irow = &frame.data[start..start + w * bpp];
            match frame.format {
                PixelFormat::Gray8 => orow.copy_from_slice(irow),
                PixelFormat::Rgb888 => {
                    for (o, p) in orow.iter_mut().zip(irow.chunks_exact(3)) {
                        *o = gray_of(p[0], p[1], p[2]);
                    }
                }
            }
        }
        return Ok((w, h));
    }
    // Box average over the sx × (rows) footprint of each working pixel. With
    // de-interlacing the footprint's rows are the even-field rows 2(jN + k), k < N.
    let row_step = if params.deinterlace { 2 } else { 1 };
    let count = (sx * n) as u32;
    for j in 0..h {
        for i in 0..w {
            let mut sum = 0u32;
            for k in 0..n {
                let y = c.y + (j * n + k) * row_step;
                for m in 0..sx {
                    sum += gray_at(c.x + i * sx + m, y);
                }
            }
            out[j * w + i] = ((sum + count / 2) / count) as u8;
        }
    }
    let _ = sy;
    Ok((w, h))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gray_matches_rounded_float_formula_for_every_colour() {
        // Reference: eq. 3.1 in f64, rounded half up. Exact decimal ties (the sum ends in
        // exactly .5) are where binary floats may land either side, so the reference
        // there is the exact rational value, rounded up.
        for r in 0..=255u32 {
            for g in 0..=255u32 {
                for b in 0..=255u32 {
                    let num = 2989 * r + 5870 * g + 1140 * b;
                    let f = 0.2989 * r as f64 + 0.5870 * g as f64 + 0.1140 * b as f64;
                    let want = if num % 10000 == 5000 {
                        (num / 10000 + 1) as u8
                    } else {
                        libm::floor(f + 0.5) as u8
                    };
                    assert_eq!(gray_of(r as u8, g as u8, b as u8), want, "{r},{g},{b}");
                }
            }
        }
    }

    #[test]
    fn deinterlace_keeps_even_field_and_halves_width() {
        // 4x4 input, rows alternate 10/200 (odd rows are the other field).
        let mut px = [0u8; 16 * 16];
        for y in 0..16 {
            for x in 0..16 {
                px[y * 16 + x] = if y % 2 == 0 { 10 + x as u8 } else { 200 };
            }
        }
        let p = IngestParams {
            deinterlace: true,
            ..IngestParams::DEFAULT
        };
        let mut out = [0u8; 64];
        let (w, h) = ingest(&Frame::gray(&px, 16, 16), &p, &mut out, 64, 64).unwrap();
        assert_eq!((w, h), (8, 8));
        // pixel i averages columns 2i, 2i+1: (10+2i + 11+2i)/2 rounded half up
        for i in 0..8 {
            assert_eq!(out[i], (21 + 4 * i as u32).div_ceil(2) as u8);
        }
        assert!(out.iter().all(|&v| v < 100));
        assert_eq!(p.to_input(3.0, 2.0), (6.5, 4.0));
    }

    #[test]
    fn crop_selects_rectangle_and_maps_back() {
        let mut px = [0u8; 20 * 12];
        for (i, v) in px.iter_mut().enumerate() {
            *v = (i % 251) as u8;
        }
        let p = IngestParams {
            crop: Rect {
                x: 3,
                y: 2,
                w: 10,
                h: 9,
            },
            ..IngestParams::DEFAULT
        };
        let mut out = [0u8; 90];
        let (w, h) = ingest(&Frame::gray(&px, 20, 12), &p, &mut out, 64, 64).unwrap();
        assert_eq!((w, h), (10, 9));
        assert_eq!(out[0], px[2 * 20 + 3]);
        assert_eq!(out[9 * 10 - 1], px[10 * 20 + 12]);
        assert_eq!(p.to_input(0.0, 0.0), (3.0, 2.0));
    }

    #[test]
    fn oversize_frame_is_refused_with_both_sizes() {
        let px = [0u8; 100 * 50];
        let mut out = [0u8; 100 * 50];
        let e = ingest(
            &Frame::gray(&px, 100, 50),
            &IngestParams::DEFAULT,
            &mut out,
            64,
            64,
        );
        assert_eq!(
            e,
            Err(IngestError::FrameTooLarge {
                width: 100,
                height: 50,
                max_width: 64,
                max_height: 64
            })
        );
    }

    #[test]
    fn short_buffer_and_bad_crop_are_errors_not_panics() {
        let px = [0u8; 10];
        let mut out = [0u8; 4096];
        assert!(matches!(
            ingest(
                &Frame::rgb(&px, 10, 10),
                &IngestParams::DEFAULT,
                &mut out,
                64,
                64
            ),
            Err(IngestError::ShortBuffer { .. })
        ));
        let big = [0u8; 400];
        let p = IngestParams {
            crop: Rect {
                x: 15,
                y: 0,
                w: 10,
                h: 10,
            },
            ..IngestParams::DEFAULT
        };
        assert_eq!(
            ingest(&Frame::gray(&big, 20, 20), &p, &mut out, 64, 64),
            Err(IngestError::CropOutside {
                width: 20,
                height: 20
            })
        );
        let p = IngestParams {
            crop: Rect {
                x: usize::MAX,
                y: 0,
                w: 10,
                h: 10,
            },
            ..IngestParams::DEFAULT
        };
        assert!(ingest(&Frame::gray(&big, 20, 20), &p, &mut out, 64, 64).is_err());
    }

    #[test]
    fn downscale_averages_blocks() {
        let mut px = [0u8; 16 * 16];
        for y in 0..16 {
            for x in 0..16 {
                px[y * 16 + x] = ((x / 2) * 10 + (y / 2)) as u8;
            }
        }
        let p = IngestParams {
            downscale: 2,
            ..IngestParams::DEFAULT
        };
        let mut out = [0u8; 64];
        let (w, h) = ingest(&Frame::gray(&px, 16, 16), &p, &mut out, 64, 64).unwrap();
        assert_eq!((w, h), (8, 8));
        assert_eq!(out[3 * 8 + 5], 53);
        assert_eq!(p.to_input(1.0, 1.0), (2.5, 2.5));
    }
}
