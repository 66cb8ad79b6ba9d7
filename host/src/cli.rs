//! The `snowline` command line.

use clap::{Parser, Subcommand};

/// snowline: find and track the straight edges of man-made objects in underwater video.
#[derive(Debug, Parser)]
#[command(name = "snowline", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the main job on the bundled fixture clip and say where the results went.
    Demo,
}

/// Runs the command line; returns the process exit code.
pub fn main_with(cli: Cli) -> i32 {
    match cli.command {
        Command::Demo => {
            eprintln!("snowline demo: not built yet");
            1
        }
    }
}
