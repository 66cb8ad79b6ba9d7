//! Quick wall-clock medians for the benches' one-line modes (`DETECT_TIME`, `FLOW_TIME`),
//! run alternately with another build's binary: on this shared machine two builds'
//! figures compare only within a pair of adjacent runs.

use std::time::Instant;

/// Median wall time of `f` over `n` runs (after 20 warm-up runs), in µs.
pub fn median_us(n: usize, mut f: impl FnMut()) -> f64 {
    for _ in 0..20 {
        f();
    }
    let mut t: Vec<f64> = (0..n.max(1))
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}
