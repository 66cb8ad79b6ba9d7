//! `snowline soak` (not built yet).

use crate::cli::{CliError, CliResult};

/// Arguments of `snowline soak`.
#[derive(Debug, clap::Args)]
pub struct SoakArgs {}

/// Runs `snowline soak`.
pub fn main(_args: SoakArgs) -> CliResult {
    Err(CliError("`snowline soak` is not built yet".into()))
}
