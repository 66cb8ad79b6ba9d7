//! The `snowline` binary.

use clap::Parser;

fn main() {
    // the workspace builds for x86-64-v3 (.cargo/config.toml): say so on an older CPU
    // instead of dying of an illegal instruction somewhere in the pipeline
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    if !(std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
        && std::arch::is_x86_feature_detected!("bmi2"))
    {
        eprintln!(
            "snowline: this build needs an x86-64-v3 CPU (AVX2, FMA, BMI2); rebuild with \
             RUSTFLAGS=\"-C target-cpu=x86-64\" cargo build --release -p snowline"
        );
        std::process::exit(2);
    }
    let cli = snowline::cli::Cli::parse();
    std::process::exit(snowline::cli::main_with(cli));
}
