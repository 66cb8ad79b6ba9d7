//! `snowline bench` (not built yet).

use crate::cli::{CliError, CliResult};

/// Arguments of `snowline bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {}

/// Runs `snowline bench`.
pub fn main(_args: BenchArgs) -> CliResult {
    Err(CliError("`snowline bench` is not built yet".into()))
}
