//! `snowline demo` (not built yet).

use crate::cli::{CliError, CliResult};

/// Arguments of `snowline demo`.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {}

/// Runs `snowline demo`.
pub fn main(_args: DemoArgs) -> CliResult {
    Err(CliError("`snowline demo` is not built yet".into()))
}
