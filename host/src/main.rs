//! The `snowline` binary.

use clap::Parser;

fn main() {
    let cli = snowline::cli::Cli::parse();
    std::process::exit(snowline::cli::main_with(cli));
}
