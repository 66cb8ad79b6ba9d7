//! Borrowed image views: a pixel slice plus its width and height, row-major, no padding.
//!
//! The core never owns a frame of unknown size: stages take `ImageView`s over the
//! fixed-capacity buffers of the state (or the caller's input) and write into `ImageMut`s.

/// Errors building an image view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ImageError {
    /// The slice is shorter than `width * height`.
    TooShort {
        /// Pixels needed.
        needed: usize,
        /// Pixels given.
        given: usize,
    },
    /// Width or height is zero.
    Empty,
}

impl core::fmt::Display for ImageError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ImageError::TooShort { needed, given } => {
                write!(f, "image buffer has {given} elements, {needed} needed")
            }
            ImageError::Empty => write!(f, "image has zero width or height"),
        }
    }
}

impl core::error::Error for ImageError {}

/// A read-only row-major image.
#[derive(Debug, Clone, Copy)]
pub struct ImageView<'a, T> {
    data: &'a [T],
    width: usize,
    height: usize,
}

impl<'a, T: Copy> ImageView<'a, T> {
    /// Wraps the first `width * height` elements of `data`.
    ///
    /// ```
    /// use snowline_core::image::ImageView;
    /// let px = [1u8, 2, 3, 4, 5, 6];
    /// let v = ImageView::new(&px, 3, 2).unwrap();
    /// assert_eq!(v.get(2, 1), 6);
    /// ```
    pub fn new(data: &'a [T], width: usize, height: usize) -> Result<Self, ImageError> {
        if width == 0 || height == 0 {
            return Err(ImageError::Empty);
        }
        let needed = width.checked_mul(height).ok_or(ImageError::TooShort {
            needed: usize::MAX,
            given: data.len(),
        })?;
        match data.get(..needed) {
            Some(d) => Ok(Self {
                data: d,
                width,
                height,
            }),
            None => Err(ImageError::TooShort {
                needed,
                given: data.len(),
            }),
        }
    }

    /// Width in pixels.
    #[inline]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    #[inline]
    pub fn height(&self) -> usize {
        self.height
    }

    /// The pixels, exactly `width * height` of them.
    #[inline]
    pub fn data(&self) -> &'a [T] {
        self.data
    }

    /// One row.
    #[inline]
    pub fn row(&self, y: usize) -> &'a [T] {
        let s = y * self.width;
        &self.data[s..s + self.width]
    }

    /// The pixel at (x, y). Panics out of range (callers index inside the frame).
    #[inline]
    pub fn get(&self, x: usize, y: usize) -> T {
        self.data[y * self.width + x]
    }

    /// The pixel at (x, y) with coordinates clamped into the frame (replicated border).
    #[inline]
    pub fn get_clamped(&self, x: isize, y: isize) -> T {
        let xc = x.clamp(0, self.width as isize - 1) as usize;
        let yc = y.clamp(0, self.height as isize - 1) as usize;
        self.data[yc * self.width + xc]
    }
}

/// A mutable row-major image.
#[derive(Debug)]
pub struct ImageMut<'a, T> {
    data: &'a mut [T],
    width: usize,
    height: usize,
}

impl<'a, T: Copy> ImageMut<'a, T> {
    /// Wraps the first `width * height` elements of `data`.
    pub fn new(data: &'a mut [T], width: usize, height: usize) -> Result<Self, ImageError> {
        if width == 0 || height == 0 {
            return Err(ImageError::Empty);
        }
        let needed = width.checked_mul(height).ok_or(ImageError::TooShort {
            needed: usize::MAX,
            given: data.len(),
        })?;
        let given = data.len();
        match data.get_mut(..needed) {
            Some(d) => Ok(Self {
                data: d,
                width,
                height,
            }),
            None => Err(ImageError::TooShort { needed, given }),
        }
    }

    /// Width in pixels.
    #[inline]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    #[inline]
    pub fn height(&self) -> usize {
        self.height
    }

    /// The pixels.
    #[inline]
    pub fn data(&mut self) -> &mut [T] {
        self.data
    }

    /// A read-only view of the same pixels.
    #[inline]
    pub fn view(&self) -> ImageView<'_, T> {
        ImageView {
            data: self.data,
            width: self.width,
            height: self.height,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn view_rejects_short_buffer_with_sizes() {
        let px = [0u8; 5];
        assert_eq!(
            ImageView::new(&px, 3, 2).unwrap_err(),
            ImageError::TooShort {
                needed: 6,
                given: 5
            }
        );
        assert_eq!(ImageView::new(&px, 0, 2).unwrap_err(), ImageError::Empty);
    }

    #[test]
    fn clamped_access_replicates_border() {
        let px = [1u8, 2, 3, 4];
        let v = ImageView::new(&px, 2, 2).unwrap();
        assert_eq!(v.get_clamped(-5, -5), 1);
        assert_eq!(v.get_clamped(9, 0), 2);
        assert_eq!(v.get_clamped(0, 9), 3);
    }
}
