//! The snowline host: replays recorded dives through `snowline-core`, scores results
//! against ground truth, and draws them. The modules mirror what a user does: `input`
//! (frames from image folders, Y4M, ffmpeg), `output` (CSV, JSON, overlays), `eval`,
//! `sweep`, `synth`, `plot`, and [`cli`] (the `snowline` command).

pub mod bench;
pub mod cli;
pub mod config;
pub mod demo;
pub mod eval;
pub mod input;
pub mod output;
pub mod overlay;
pub mod plot;
pub mod replay;
pub mod run;
pub mod soak;
pub mod state;
pub mod sweep;
pub mod synth;
