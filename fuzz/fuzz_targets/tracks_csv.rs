//! `snowline::eval::parse_lines` (tracks.csv and detections.csv) on arbitrary text, then
//! scoring what it accepted against a small fixed truth.
//!
//! Fails on a panic, on an accepted non-finite line or strength, or on a score whose
//! counts do not add up.
#![no_main]

use libfuzzer_sys::fuzz_target;
use snowline::eval::{parse_lines, parse_truth, score};
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let Ok(sys) = parse_lines(&text, Path::new("tracks.csv")) else {
        return;
    };
    let mut n = 0u64;
    for lines in sys.frames.values() {
        for l in lines {
            assert!(l.line.is_finite() && l.strength.is_finite(), "accepted {l:?}");
        }
        n += lines.len() as u64;
    }
    let truth = parse_truth(
        "frame,x1,y1,x2,y2\n0,10,10,100,10\n0,10,50,10,150\n10,,,,\n20,0,0,300,180\n",
        Path::new("truth.csv"),
    )
    .expect("fixed truth parses");
    let s = score(&sys, &truth, 3.0);
    assert_eq!(s.tp + s.fn_, s.truth);
    assert!(s.tp + s.fp <= n);
    let _ = serde_json::to_string(&s).expect("the score serialises");
});
