//! The core's `Pipeline::step` (and `learn_background`, `set`, `reset`) on arbitrary
//! sessions of frames and parameter changes (see `snowline_fuzz` for the generators).
//!
//! Fails on: any panic in the core; an output that breaks `invariants::check`; a
//! parameter change that fails but still changes the parameters, or succeeds with
//! parameters that do not validate; and, for one input in four, two runs of the same
//! session that differ (the core must be deterministic).
#![no_main]

use arbitrary::Unstructured;
use libfuzzer_sys::fuzz_target;
use snowline_core::ingest::Frame;
use snowline_core::invariants::{self, Bounds};
use snowline_core::{Params, Tiny};
use snowline_fuzz::{frame_bytes, session, Op, Shape, H, W};

fn frame_of<'a>(shape: &Shape, data: &'a [u8]) -> Frame<'a> {
    if shape.rgb {
        Frame::rgb(data, shape.width, shape.height)
    } else {
        Frame::gray(data, shape.width, shape.height)
    }
}

/// Runs a session on a fresh pipeline; returns a transcript of every result.
fn run(ops: &[Op], raw: &[u8]) -> Vec<String> {
    let mut p = Box::new(Tiny::new());
    let bounds = Bounds::new(W, H);
    let mut prev: Vec<u8> = Vec::new();
    let mut log = Vec::new();
    for op in ops {
        match *op {
            Op::Frame(shape, pattern) => {
                let (data, gray) = frame_bytes(&shape, pattern, &prev, raw);
                match p.step(&frame_of(&shape, &data)) {
                    Ok(out) => {
                        if let Err(v) = invariants::check(out, &bounds) {
                            panic!("invariant violated on frame {}: {v}\n{out:?}", out.frame);
                        }
                        log.push(format!("{out:?}"));
                    }
                    Err(e) => log.push(format!("error {e}")),
                }
                if !gray.is_empty() {
                    prev = gray;
                }
            }
            Op::Background(shape, pattern) => {
                let (data, _) = frame_bytes(&shape, pattern, &prev, raw);
                match p.learn_background(&frame_of(&shape, &data)) {
                    Ok(()) => log.push(format!("bg {}", p.background().frames_learned())),
                    Err(e) => log.push(format!("bg error {e}")),
                }
            }
            Op::Set(s, f, value) => {
                let (section, fields) = Params::SECTIONS[s];
                let name = fields[f].name;
                let before = *p.params();
                match p.set(section, name, value) {
                    Ok(()) => {
                        assert!(
                            p.params().validate(Tiny::T_MAX).is_ok(),
                            "{section}.{name} = {value} accepted but the parameters do not validate"
                        );
                        log.push(format!("set {section}.{name} = {value}"));
                    }
                    Err(e) => {
                        assert_eq!(
                            *p.params(),
                            before,
                            "{section}.{name} = {value} refused ({e}) but the parameters changed"
                        );
                        log.push(format!("set error {e}"));
                    }
                }
            }
            Op::ResetBackground => p.reset_background(),
            Op::Reset => p.reset(),
        }
    }
    assert_eq!(p.totals().invariant_violations, 0);
    log
}

fuzz_target!(|data: &[u8]| {
    let mut u = Unstructured::new(data);
    let twice = u.ratio(1, 4).unwrap_or(false);
    let raw_len = u.int_in_range(0..=W * H).unwrap_or(0).min(u.len());
    let raw = u.bytes(raw_len).unwrap_or(&[]);
    let ops = session(&mut u);
    let a = run(&ops, raw);
    if twice {
        let b = run(&ops, raw);
        assert_eq!(a, b, "the same session gave different results");
    }
});
