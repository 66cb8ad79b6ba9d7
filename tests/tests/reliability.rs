//! Hostile input: the rows of the bad-input table in `docs/reliability.md` that are
//! checked here (the host's command-line rows are checked by the host's own tests, named
//! in that table), and the regression tests of crashes the fuzzers found.
//!
//! Every test feeds one kind of bad input and checks what snowline says: a typed error
//! with a message a person can act on, or a documented harmless outcome — never a panic.

use std::path::Path;

use snowline::eval::{parse_lines, parse_truth, score, LinesKind};
use snowline_core::ingest::{Frame, IngestError};
use snowline_core::invariants::{self, Bounds};
use snowline_core::param::ParamError;
use snowline_core::{PipelineError, Tiny};

fn tiny() -> Box<Tiny> {
    Box::new(Tiny::new())
}

fn ingest_err(r: Result<&snowline_core::Output, PipelineError>) -> IngestError {
    match r {
        Err(PipelineError::Ingest(e)) => e,
        other => panic!("expected an ingest error, got {other:?}"),
    }
}

// ---------------------------------------------------------------------------------
// frames

#[test]
fn oversize_frame_is_refused_with_both_sizes_in_the_message() {
    let mut p = tiny();
    let px = vec![0u8; 720 * 480];
    let e = ingest_err(p.step(&Frame::gray(&px, 720, 480)));
    assert!(matches!(
        e,
        IngestError::FrameTooLarge {
            width: 720,
            height: 480,
            max_width: 64,
            max_height: 48
        }
    ));
    let msg = e.to_string();
    assert!(msg.contains("720x480") && msg.contains("64x48"), "{msg}");
    assert_eq!(p.totals().frames, 0, "a refused frame is not counted");
}

#[test]
fn frame_below_eight_by_eight_and_empty_frame_are_refused() {
    let mut p = tiny();
    let px = [0u8; 64];
    assert!(matches!(
        ingest_err(p.step(&Frame::gray(&px, 7, 9))),
        IngestError::FrameTooSmall {
            width: 7,
            height: 9
        }
    ));
    assert_eq!(
        ingest_err(p.step(&Frame::gray(&px, 0, 8))),
        IngestError::Empty
    );
}

#[test]
fn truncated_frame_buffer_is_a_short_buffer_error() {
    let mut p = tiny();
    let px = vec![0u8; 64 * 48 - 1];
    let e = ingest_err(p.step(&Frame::gray(&px, 64, 48)));
    assert_eq!(
        e,
        IngestError::ShortBuffer {
            needed: 64 * 48,
            given: 64 * 48 - 1
        }
    );
    let rgb = vec![0u8; 64 * 48 * 3 - 2];
    assert!(matches!(
        ingest_err(p.step(&Frame::rgb(&rgb, 64, 48))),
        IngestError::ShortBuffer { .. }
    ));
}

#[test]
fn dimensions_whose_byte_count_overflows_are_refused_not_wrapped() {
    let mut p = tiny();
    let px = [0u8; 16];
    for (w, h) in [(usize::MAX, 2), (usize::MAX / 3 + 1, 1), (1 << 40, 1 << 40)] {
        let r = p.step(&Frame::rgb(&px, w, h));
        assert!(r.is_err(), "{w}x{h} must be refused");
    }
}

#[test]
fn crop_outside_the_frame_is_refused_by_name() {
    let mut p = tiny();
    let mut params = *p.params();
    params.ingest.crop = snowline_core::ingest::Rect {
        x: 60,
        y: 0,
        w: 20,
        h: 20,
    };
    p.set_params(params).unwrap();
    let px = vec![0u8; 64 * 48];
    let e = ingest_err(p.step(&Frame::gray(&px, 64, 48)));
    assert!(matches!(
        e,
        IngestError::CropOutside {
            width: 64,
            height: 48
        }
    ));
    assert!(e.to_string().contains("crop"), "{e}");
}

#[test]
fn blank_saturated_and_alternating_frames_give_no_motion_and_no_nan() {
    let mut p = tiny();
    let b = Bounds::new(64, 48);
    let zero = vec![0u8; 64 * 48];
    let full = vec![255u8; 64 * 48];
    for k in 0..12 {
        let px = if (k / 3) % 2 == 0 { &zero } else { &full };
        let out = p.step(&Frame::gray(px, 64, 48)).unwrap();
        invariants::check(out, &b).unwrap();
        if k % 3 != 0 {
            // a constant frame after a constant frame: nothing to estimate
            assert!(!out.motion.valid, "frame {k}: {:?}", out.motion);
        }
        assert!(out.detections.is_empty(), "frame {k}: {:?}", out.detections);
    }
    assert_eq!(p.totals().invariant_violations, 0);
}

#[test]
fn checkerboards_and_single_bright_pixels_keep_every_invariant() {
    let mut p = tiny();
    let b = Bounds::new(64, 48);
    let mut px = vec![0u8; 64 * 48];
    for k in 0..24usize {
        let period = 1 + k % 6;
        for y in 0..48 {
            for x in 0..64 {
                px[y * 64 + x] = if (x / period + y / period) % 2 == 0 {
                    0
                } else {
                    255
                };
            }
        }
        if k % 4 == 3 {
            px.fill(0);
            px[(k * 37) % (64 * 48)] = 255;
        }
        let out = p.step(&Frame::gray(&px, 64, 48)).unwrap();
        invariants::check(out, &b).unwrap_or_else(|v| panic!("frame {k}: {v}"));
    }
}

#[test]
fn background_of_another_size_is_refused_on_learning() {
    let mut p = tiny();
    let a = vec![40u8; 64 * 48];
    let b = vec![40u8; 32 * 24];
    p.learn_background(&Frame::gray(&a, 64, 48)).unwrap();
    p.learn_background(&Frame::gray(&a, 64, 48)).unwrap();
    // a size change restarts learning rather than mixing two shapes
    p.learn_background(&Frame::gray(&b, 32, 24)).unwrap();
    assert_eq!(p.background().len(), 32 * 24);
    // and a clip frame of a third size runs without subtraction, not with garbage
    let c = vec![90u8; 40 * 40];
    let out = p.step(&Frame::gray(&c, 40, 40)).unwrap();
    invariants::check(out, &Bounds::new(64, 48)).unwrap();
    assert!(p.preprocessed().iter().all(|&v| v == 90));
}

// ---------------------------------------------------------------------------------
// parameters

#[test]
fn out_of_range_nan_fractional_and_unknown_parameters_are_refused_and_change_nothing() {
    let mut p = tiny();
    let before = *p.params();
    let cases: [(&str, &str, f64); 5] = [
        ("detect", "gamma_detect", 2.0),
        ("detect", "gamma_detect", f64::NAN),
        ("median", "t", 2.5),
        ("median", "t", 4.0), // above this preset's T_MAX = 3
        ("detect", "no_such_field", 1.0),
    ];
    for (s, f, v) in cases {
        let e = p.set(s, f, v).unwrap_err();
        let PipelineError::Param(pe) = e else {
            panic!("{s}.{f} = {v}: {e:?}")
        };
        match pe {
            ParamError::OutOfRange { field, .. } | ParamError::NotInteger { field, .. } => {
                assert_eq!(field, f, "the error names the field");
                assert!(e.to_string().contains(f), "{e}");
            }
            ParamError::Unknown => assert_eq!(f, "no_such_field"),
            other => panic!("{s}.{f} = {v}: {other:?}"),
        }
        assert_eq!(*p.params(), before, "{s}.{f} = {v} changed the parameters");
    }
    assert_eq!(
        p.set("no_such_section", "x", 1.0),
        Err(PipelineError::Param(ParamError::Unknown))
    );
}

#[test]
fn every_field_at_both_ends_of_its_range_runs_frames_without_a_violation() {
    let b = Bounds::new(64, 48);
    let mut px = vec![0u8; 64 * 48];
    snowline_tests::render_test_frame(&mut px, 64, 48, 5);
    for (section, fields) in snowline_core::Params::SECTIONS {
        for f in *fields {
            for v in [f.min, f.max] {
                let mut p = tiny();
                if p.set(section, f.name, v).is_err() {
                    continue; // refused by a rule between fields: fine
                }
                for k in 0..3 {
                    snowline_tests::render_test_frame(&mut px, 64, 48, k);
                    if let Ok(out) = p.step(&Frame::gray(&px, 64, 48)) {
                        invariants::check(out, &b)
                            .unwrap_or_else(|e| panic!("{section}.{} = {v}: {e}", f.name));
                    }
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------
// truth and tracks files

fn truth_err(text: &str) -> String {
    parse_truth(text, Path::new("truth.csv"))
        .expect_err(text)
        .to_string()
}

#[test]
fn truth_with_a_bad_number_names_the_file_line_and_field() {
    let m = truth_err("frame,x1,y1,x2,y2\n0,1,2,3,4\n10,1,two,3,4\n");
    assert!(
        m.contains("truth.csv") && m.contains("line 3") && m.contains("y1"),
        "{m}"
    );
    assert!(m.contains("two"), "{m}");
}

#[test]
fn truth_with_nan_or_infinite_coordinates_is_refused() {
    for bad in ["NaN", "inf", "-inf", "1e39"] {
        let m = truth_err(&format!("0,1,2,3,{bad}\n"));
        assert!(m.contains("not finite"), "{bad}: {m}");
    }
}

#[test]
fn truth_with_some_coordinates_empty_is_refused_but_all_empty_is_a_frame_without_lines() {
    let m = truth_err("frame,x1,y1,x2,y2\n0,1,,3,4\n");
    assert!(m.contains("empty"), "{m}");
    let t = parse_truth("frame,x1,y1,x2,y2\n120,,,,\n", Path::new("t.csv")).unwrap();
    assert!(t.frames[&120].is_empty());
}

#[test]
fn truth_header_without_a_needed_column_and_negative_frames_are_refused() {
    let m = truth_err("frame,x1,y1,x2\n0,1,2,3\n");
    assert!(m.contains("`y2`"), "{m}");
    let m = truth_err("-1,1,2,3,4\n");
    assert!(m.contains("frame") && m.contains("non-negative"), "{m}");
}

#[test]
fn tracks_file_with_an_unknown_shape_is_refused_and_an_empty_one_has_no_lines() {
    let e = parse_lines("1,2,3\n", Path::new("tracks.csv")).unwrap_err();
    assert!(e.to_string().contains("3 fields"), "{e}");
    let s = parse_lines("", Path::new("tracks.csv")).unwrap();
    assert!(s.frames.is_empty());
    let s = parse_lines(
        "frame,track_id,x1,y1,x2,y2,strength\n",
        Path::new("tracks.csv"),
    )
    .unwrap();
    assert_eq!(s.kind, LinesKind::Tracks);
    let e = parse_lines(
        "frame,track_id,x1,y1,x2,y2,strength\n0,x,1,2,3,4,0.5\n",
        Path::new("tracks.csv"),
    )
    .unwrap_err();
    assert!(e.to_string().contains("track_id"), "{e}");
}

#[test]
fn binary_garbage_as_a_truth_or_tracks_file_is_an_error_not_a_panic() {
    let garbage: String = (0u8..=255).map(|b| b as char).cycle().take(3000).collect();
    assert!(parse_truth(&garbage, Path::new("t.csv")).is_err());
    assert!(parse_lines(&garbage, Path::new("l.csv")).is_err());
}

#[test]
fn huge_but_finite_coordinates_score_without_nan() {
    let big = "3.0e38";
    let t = parse_truth(
        &format!("0,-{big},-{big},{big},{big}\n0,0,0,10,0\n"),
        Path::new("t.csv"),
    )
    .unwrap();
    let s = parse_lines(
        &format!("0,-{big},{big},{big},-{big},0.5\n0,0,0,10,0,0.5\n"),
        Path::new("d.csv"),
    )
    .unwrap();
    let sc = score(&s, &t, 3.0);
    assert_eq!(sc.truth, 2);
    assert_eq!(sc.tp + sc.fn_, 2);
    for r in [sc.fp_rate, sc.fn_rate, sc.precision, sc.recall, sc.f1]
        .into_iter()
        .flatten()
    {
        assert!(r.is_finite(), "{sc:?}");
    }
}

// ---------------------------------------------------------------------------------
// Y4M streams (the host's reader; its command-line messages are tested in
// host/tests/errors.rs)

fn y4m_frames(bytes: &[u8]) -> Result<usize, String> {
    use snowline::input::{FrameSource, Y4mReader};
    let mut r = Y4mReader::new(std::io::Cursor::new(bytes.to_vec()), "dive.y4m");
    let mut n = 0;
    while let Some(f) = r.next_frame().map_err(|e| e.to_string())? {
        assert_eq!(f.data.len(), f.width * f.height);
        n += 1;
    }
    Ok(n)
}

#[test]
fn y4m_header_announcing_a_huge_frame_with_no_data_is_a_truncation_error() {
    let e = y4m_frames(b"YUV4MPEG2 W16384 H16384 Cmono\nFRAME\nabc").unwrap_err();
    assert!(e.contains("dive.y4m") && e.contains("truncated"), "{e}");
    let e = y4m_frames(b"YUV4MPEG2 W16385 H8 Cmono\n").unwrap_err();
    assert!(e.contains("width") && e.contains("16384"), "{e}");
}

#[test]
fn y4m_with_garbage_between_frames_names_the_frame() {
    let mut v = b"YUV4MPEG2 W8 H8 Cmono\nFRAME\n".to_vec();
    v.extend_from_slice(&[7u8; 64]);
    v.extend_from_slice(b"JUNK\n");
    let e = y4m_frames(&v).unwrap_err();
    assert!(e.contains("FRAME") && e.contains("frame 1"), "{e}");
    assert_eq!(y4m_frames(b"YUV4MPEG2 W8 H8 Cmono\n"), Ok(0));
}

// ---------------------------------------------------------------------------------
// Configuration files (`snowline run --config FILE`; the command-line message with the
// file name is tested in host/tests/errors.rs)

#[test]
fn config_with_a_string_for_a_number_broken_toml_or_a_bad_seed_is_refused_by_name() {
    use snowline::config::apply_toml;
    use snowline_core::Params;
    let refused = |text: &str| {
        let mut p = Params::DEFAULT;
        apply_toml(&mut p, text).unwrap_err()
    };
    let e = refused("[detect]\ngamma_detect = \"high\"\n");
    assert!(
        e.contains("detect.gamma_detect") && e.contains("number"),
        "{e}"
    );
    let e = refused("[detect\ngamma_detect = 0.1\n");
    assert!(e.contains("line 1"), "{e}");
    let e = refused("seed = -1\n");
    assert!(e.contains("seed") && e.contains("whole number"), "{e}");
    let e = refused("gamma_detect = 0.1\n");
    assert!(e.contains("[section]"), "{e}");
    let e = refused("[detect]\ngamma_detect = nan\n");
    assert!(e.contains("gamma_detect"), "{e}");
    // the same text with a number is accepted and changes exactly that field
    let mut p = Params::DEFAULT;
    apply_toml(&mut p, "[detect]\ngamma_detect = 0.25\n").unwrap();
    assert_eq!(p.detect.gamma_detect, 0.25);
    assert_ne!(p, Params::DEFAULT);
}

// ---------------------------------------------------------------------------------
// Regression tests of faults found by fuzzing and soaking (docs/reliability.md)

/// The 1,000,000-frame soak at 64x48 (seed 1, on commit f550b9a, before the flow
/// estimator's trust region and misfit checks landed) flagged frame 192,076: a motion
/// estimate marked valid whose translation was more than `MAX_SHIFT_FRAMES` frame sizes.
/// That frame is episode 1 (snowstorm) of window 19, frame 826 of the episode; the soak
/// runs it with `t` = 1 and no background, so the flow sees only this episode's frames.
/// Replayed here from the episode's start on a fresh pipeline: every output valid.
#[test]
fn soak_frame_192076_snowstorm_motion_estimate_stays_within_bounds() {
    let mut p = tiny();
    p.set_params(snowline_core::Params {
        seed: 1,
        ..snowline_core::Params::DEFAULT
    })
    .unwrap();
    p.set("median", "t", 1.0).unwrap();
    p.set("detect", "gamma_detect", 0.02).unwrap();
    p.set("track", "gamma_track", 0.4).unwrap();
    let bounds = Bounds::new(64, 48);
    let mut bad = Vec::new();
    let mut valid = 0;
    snowline::soak::replay_episode((64, 48), 1, 19, 1, 826, &mut |k, px| {
        let out = p.step(&Frame::gray(px, 64, 48)).expect("a 64x48 frame");
        valid += out.motion.valid as usize;
        if let Err(v) = invariants::check(out, &bounds) {
            bad.push(format!("episode frame {k}: {v}: {:?}", out.motion));
        }
    });
    assert!(bad.is_empty(), "{bad:#?}");
    // the estimator still answers in the snowstorm (it does not pass by refusing)
    assert!(
        valid > 827 / 4,
        "the snowstorm still gives motion estimates ({valid} of 827)"
    );
}
