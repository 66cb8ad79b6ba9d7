//! `snowline::eval::parse_truth` on arbitrary text, then scoring what it accepted.
//!
//! Fails on a panic, on an accepted line that is not finite (the reader promises finite
//! coordinates), or on a score whose counts do not add up (TP + FN = truth lines).
#![no_main]

use libfuzzer_sys::fuzz_target;
use snowline::eval::{parse_truth, score, LinesKind, SystemLine, SystemLines};
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let Ok(truth) = parse_truth(&text, Path::new("truth.csv")) else {
        return;
    };
    let mut sys = SystemLines::empty(LinesKind::Detections);
    for (f, lines) in &truth.frames {
        for t in lines {
            assert!(t.line.is_finite(), "accepted a non-finite truth line {t:?}");
            sys.frames.entry(*f).or_default().push(SystemLine {
                line: t.line.reversed(),
                track_id: None,
                strength: 0.5,
            });
        }
    }
    let s = score(&sys, &truth, 3.0);
    assert_eq!(s.truth as usize, truth.lines());
    assert_eq!(s.tp + s.fn_, s.truth);
    assert_eq!(s.tp + s.fp, truth.lines() as u64);
    let _ = snowline::eval::per_frame_csv(&s);
    let _ = serde_json::to_string(&s).expect("the score serialises");
});
