//! `snowline sweep` (not built yet).

use crate::cli::{CliError, CliResult};

/// Arguments of `snowline sweep`.
#[derive(Debug, clap::Args)]
pub struct SweepArgs {}

/// Runs `snowline sweep`.
pub fn main(_args: SweepArgs) -> CliResult {
    Err(CliError("`snowline sweep` is not built yet".into()))
}
