//! Benchmark placeholder for `track` (filled by the issue that builds it).

fn main() {}
