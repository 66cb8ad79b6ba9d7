//! `snowline run` (not built yet).

use crate::cli::{CliError, CliResult};

/// Arguments of `snowline run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {}

/// Runs `snowline run`.
pub fn main(_args: RunArgs) -> CliResult {
    Err(CliError("`snowline run` is not built yet".into()))
}
