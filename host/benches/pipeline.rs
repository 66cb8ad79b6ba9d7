//! Benchmark placeholder for `pipeline` (filled by the issue that builds it).

fn main() {}
