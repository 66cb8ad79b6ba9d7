//! `snowline replay` (not built yet).

use crate::cli::{CliError, CliResult};

/// Arguments of `snowline replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {}

/// Runs `snowline replay`.
pub fn main(_args: ReplayArgs) -> CliResult {
    Err(CliError("`snowline replay` is not built yet".into()))
}
