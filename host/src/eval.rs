//! `snowline eval` (not built yet).

use crate::cli::{CliError, CliResult};

/// Arguments of `snowline eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {}

/// Runs `snowline eval`.
pub fn main(_args: EvalArgs) -> CliResult {
    Err(CliError("`snowline eval` is not built yet".into()))
}
