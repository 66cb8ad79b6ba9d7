//! The host's Y4M reader (`snowline::input::Y4mReader`) on arbitrary bytes: header,
//! `FRAME` lines and planes, as `snowline run` reads a `.y4m` file or stdin.
//!
//! Fails on a panic, on a frame whose buffer does not match the header's size, or on
//! an error message that does not name the source.
#![no_main]

use libfuzzer_sys::fuzz_target;
use snowline::input::{FrameSource, Y4mReader};

fuzz_target!(|data: &[u8]| {
    // The header may announce up to 16384x16384: each frame would be a 256 MiB buffer.
    // That is the reader's documented bound, not a bug; skip such inputs to keep the
    // fuzzer fast (smaller announced sizes are still read whatever the data says).
    if let Some(line) = data.split(|&b| b == b'\n').next() {
        let big = line
            .split(|&b| b == b' ')
            .filter(|t| matches!(t.first(), Some(b'W') | Some(b'H')))
            .filter_map(|t| std::str::from_utf8(&t[1..]).ok()?.parse::<u64>().ok())
            .any(|v| v > 2048);
        if big {
            return;
        }
    }
    let mut r = Y4mReader::new(std::io::Cursor::new(data), "fuzz.y4m");
    for _ in 0..64 {
        match r.next_frame() {
            Ok(Some(f)) => {
                let h = r.header().expect("a frame came, so the header parsed");
                assert_eq!((f.width, f.height), (h.width, h.height));
                assert_eq!(f.data.len(), h.width * h.height);
                let _ = f.frame();
            }
            Ok(None) => break,
            Err(e) => {
                let m = e.to_string();
                assert!(m.contains("fuzz.y4m"), "error without its source: {m}");
                break;
            }
        }
    }
});
