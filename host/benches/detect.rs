//! Benchmark placeholder for `detect` (filled by the issue that builds it).

fn main() {}
