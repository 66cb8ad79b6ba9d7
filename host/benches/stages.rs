//! Benchmark placeholder for `stages` (filled by the issue that builds it).

fn main() {}
