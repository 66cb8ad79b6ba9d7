//! A short soak (the long one is `snowline soak`, figures in docs/reliability.md):
//! 20,000 frames of 64x48 through the whole pipeline, every episode of the scene cycle
//! five times, the tracker pool filling and emptying in each. Alone in its test binary
//! so the process's RSS is the soak's own.

use snowline::soak::{self, SoakConfig, RSS_SLACK_KIB};

#[test]
fn twenty_thousand_frames_keep_memory_flat_and_every_output_valid() {
    let cfg = SoakConfig {
        frames: 20_000,
        width: 64,
        height: 48,
        window: 4_000,
        seed: 9,
    };
    let r = soak::run(&cfg, &mut |_| {}).expect("soak runs");
    assert_eq!(r.frames, 20_000);
    assert_eq!(r.windows.len(), 5);
    assert_eq!(r.violations, 0, "first: {:?}", r.first_violation);
    assert_eq!(r.errors, 0);
    assert!(
        r.rss_growth_kib() <= RSS_SLACK_KIB as i64,
        "RSS grew from {} to {} KiB after warm-up",
        r.rss_warm_kib,
        r.rss_end_kib
    );
    // every window saw motion estimates and blank frames (the blackout episode)
    for w in &r.windows {
        assert!(
            w.motion_frames > 0,
            "window {} had no motion estimate",
            w.index
        );
        assert!(
            w.empty_frames > 0,
            "window {} never had an empty frame",
            w.index
        );
        // the lattice episode fills the pool sized for 64x48 by `soak_params`
        assert!(
            w.pool_full_frames > 0,
            "window {}: the pool never filled",
            w.index
        );
    }
    // ... and the empty episode empties it again, in every window
    assert_eq!(r.floors.pool_size, 10);
    assert!(
        r.fill_empty_cycles >= r.windows.len() as u64,
        "{} full→empty cycles in {} windows",
        r.fill_empty_cycles,
        r.windows.len()
    );
    // time is judged loosely here (a loaded test machine); the long soak uses ±25%
    assert!(
        r.drift().abs() < 0.5,
        "CPU time per frame drifted {:+.0}%",
        100.0 * r.drift()
    );
}
