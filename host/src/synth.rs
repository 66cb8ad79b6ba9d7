//! `snowline synth` (not built yet).

use crate::cli::{CliError, CliResult};

/// Arguments of `snowline synth`.
#[derive(Debug, clap::Args)]
pub struct SynthArgs {}

/// Runs `snowline synth`.
pub fn main(_args: SynthArgs) -> CliResult {
    Err(CliError("`snowline synth` is not built yet".into()))
}
