//! The host's configuration: `snowline::config::apply_toml` on arbitrary TOML text and
//! `apply_set` on each of its lines (`--set key=value`), as `snowline run --config
//! FILE --set ...` reads them.
//!
//! Fails on a panic; on accepted parameters that validate but do not survive the round trips
//! `to_toml` → `apply_toml` and `to_json` → `from_json` unchanged; or on a refused
//! `--set` that still changed them.
#![no_main]

use libfuzzer_sys::fuzz_target;
use snowline::config::{apply_set, apply_toml, from_json, to_json, to_toml, validate};
use snowline_core::Params;

fn round_trips(p: &Params) {
    for comments in [false, true] {
        let text = to_toml(p, comments);
        let mut q = Params::DEFAULT;
        apply_toml(&mut q, &text).unwrap_or_else(|e| panic!("own TOML refused: {e}\n{text}"));
        assert_eq!(*p, q, "TOML round trip changed the parameters\n{text}");
    }
    let j = to_json(p);
    let q = from_json(&j).unwrap_or_else(|e| panic!("own JSON refused: {e}\n{j}"));
    assert_eq!(*p, q, "JSON round trip changed the parameters");
}

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let mut p = Params::DEFAULT;
    // A file or a series of --set may leave a cross-field rule broken (crop_w without
    // crop_h): `snowline run` refuses that with `validate` after reading everything, and
    // `from_json` refuses it too, so only parameters that validate must round-trip.
    if apply_toml(&mut p, &text).is_ok() && validate(&p).is_ok() {
        round_trips(&p);
    }
    let mut p = Params::DEFAULT;
    for line in text.lines().take(32) {
        let before = p;
        if apply_set(&mut p, line).is_err() {
            assert_eq!(p, before, "a refused --set {line:?} changed the parameters");
        }
    }
    if validate(&p).is_ok() {
        round_trips(&p);
    }
});
