//! Benchmark placeholder for `flow` (filled by the issue that builds it).

fn main() {}
