#![no_std]
#![doc = include_str!("../README.md")]
#![warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod background;
pub mod canny;
pub mod detect;
pub mod flow;
pub mod gabor;
pub mod geometry;
pub mod hough;
pub mod image;
pub mod ingest;
pub mod invariants;
pub mod math;
pub mod median;
pub mod param;
pub mod particle;
pub mod pipeline;
pub mod preset;
pub mod report;
pub mod similarity;
pub mod tracks;

pub use pipeline::{Output, Params, Pipeline, PipelineError, Stage};
pub use preset::{Compact, Sd, Tiny};

/// Fixed-capacity buffers for the core's own unit tests, which must not link `std` or
/// `alloc` either: `TestBuf::new(v, n)` is `n` copies of `v` (n ≤ 16,384) behind a slice.
#[cfg(test)]
pub(crate) mod test_buf {
    /// Capacity in elements.
    pub const CAP: usize = 16_384;

    /// `len` elements of a fixed array, used as a slice.
    #[derive(Clone)]
    pub struct TestBuf<T> {
        data: [T; CAP],
        len: usize,
    }

    impl<T: Copy> TestBuf<T> {
        /// `n` copies of `v`; panics (in tests) above [`CAP`].
        pub fn new(v: T, n: usize) -> Self {
            assert!(n <= CAP, "test buffer of {n} > {CAP} elements");
            Self {
                data: [v; CAP],
                len: n,
            }
        }
    }

    impl<T> core::ops::Deref for TestBuf<T> {
        type Target = [T];
        fn deref(&self) -> &[T] {
            &self.data[..self.len]
        }
    }

    impl<T> core::ops::DerefMut for TestBuf<T> {
        fn deref_mut(&mut self) -> &mut [T] {
            &mut self.data[..self.len]
        }
    }
}
