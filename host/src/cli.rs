//! The `snowline` command line: one subcommand per user task, each implemented in the
//! module of the same name. Exit codes: 0 success, 1 a failure the message explains
//! (bad input, bad configuration, a check that did not pass), 2 command-line usage
//! error (from clap), 130 interrupted (SIGINT/SIGTERM) with outputs complete up to the
//! last whole frame.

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
    /// Run the pipeline on a clip: tracks, detections, motion and a summary out.
    Run(crate::run::RunArgs),
    /// Run the main job on the bundled fixture clip and say where the results went.
    Demo(crate::demo::DemoArgs),
    /// Score lines against ground truth (SPEC §5).
    Eval(crate::eval::EvalArgs),
    /// Sweep a parameter over values and seeds: performance curves and plots.
    Sweep(crate::sweep::SweepArgs),
    /// Write a synthetic clip with exact ground truth.
    Synth(crate::synth::SynthArgs),
    /// Score every synthetic scenario and the thesis's sweeps into a Markdown report.
    Report(crate::sweep::ReportArgs),
    /// Print or check configuration files.
    Config(crate::config::ConfigArgs),
    /// Re-run a recorded run and check its tracks come out byte-identical.
    Replay(crate::replay::ReplayArgs),
    /// Measure each stage's time per frame.
    Bench(crate::bench::BenchArgs),
    /// Stream a very long synthetic dive through the pipeline and watch memory and time.
    Soak(crate::soak::SoakArgs),
}

/// A failure to report to the user: the message says what to do. Any `Display` error
/// converts into one with `?` (so it deliberately implements neither `Display` nor
/// `Error` itself); add context with `map_err` where the bare message would not say
/// which file or frame.
#[derive(Debug)]
pub struct CliError(pub String);

impl<E: std::fmt::Display> From<E> for CliError {
    fn from(e: E) -> Self {
        CliError(e.to_string())
    }
}

/// Result of a subcommand: the exit code, or an error to print.
pub type CliResult = Result<i32, CliError>;

/// Runs the command line; returns the process exit code.
pub fn main_with(cli: Cli) -> i32 {
    let r = match cli.command {
        Command::Run(a) => crate::run::main(a),
        Command::Demo(a) => crate::demo::main(a),
        Command::Eval(a) => crate::eval::main(a),
        Command::Sweep(a) => crate::sweep::main(a),
        Command::Synth(a) => crate::synth::main(a),
        Command::Report(a) => crate::sweep::report_main(a),
        Command::Config(a) => crate::config::main(a),
        Command::Replay(a) => crate::replay::main(a),
        Command::Bench(a) => crate::bench::main(a),
        Command::Soak(a) => crate::soak::main(a),
    };
    match r {
        Ok(code) => code,
        Err(e) => {
            eprintln!("snowline: {}", e.0);
            1
        }
    }
}
