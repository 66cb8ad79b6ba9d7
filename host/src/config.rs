//! `snowline config` (not built yet).

use crate::cli::{CliError, CliResult};

/// Arguments of `snowline config`.
#[derive(Debug, clap::Args)]
pub struct ConfigArgs {}

/// Runs `snowline config`.
pub fn main(_args: ConfigArgs) -> CliResult {
    Err(CliError("`snowline config` is not built yet".into()))
}
