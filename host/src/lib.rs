//! The snowline host: replays recorded dives through `snowline-core`, scores results
//! against ground truth, and draws them. The modules mirror what a user does:
//! [`input`] (frames from image folders, Y4M, ffmpeg), [`cli`] (the `snowline` command).

pub mod cli;
pub mod state;
