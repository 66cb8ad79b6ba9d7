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
