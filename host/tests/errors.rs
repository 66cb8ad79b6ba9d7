//! End-to-end: every input or configuration a person can get wrong gives exit code 1
//! (2 for command-line usage) and a message that says what is wrong and where.

mod common;

use common::*;

/// Runs and expects failure with exit code `code` and every `needle` in stderr.
fn fails(args: &[&str], code: i32, needles: &[&str]) -> String {
    let o = run(args);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(code), "snowline {args:?}: {e}");
    for n in needles {
        assert!(e.contains(n), "snowline {args:?}: expected {n:?} in: {e}");
    }
    assert!(!e.contains("panicked"), "{e}");
    e
}

#[test]
fn missing_path_is_named() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("no-such-dive");
    fails(
        &[
            "run",
            p.to_str().unwrap(),
            "--out",
            d.path().join("o").to_str().unwrap(),
        ],
        1,
        &["no-such-dive", "no such file or directory"],
    );
    // a missing background too
    let fx = Fixture::new(3);
    fails(
        &[
            "run",
            &fx.s("frames"),
            "--background",
            "/nope/bg",
            "--out",
            &fx.s("o"),
        ],
        1,
        &["background", "/nope/bg"],
    );
}

#[test]
fn empty_directory_says_what_was_looked_for() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("notes.txt"), "not a frame").unwrap();
    fails(
        &[
            "run",
            d.path().to_str().unwrap(),
            "--out",
            d.path().join("o").to_str().unwrap(),
        ],
        1,
        &["no image files", ".png"],
    );
}

#[test]
fn corrupt_image_names_the_file() {
    let fx = Fixture::new(6);
    std::fs::write(fx.path("frames/003.png"), b"\x89PNG but not really").unwrap();
    fails(
        &["run", &fx.s("frames"), "--out", &fx.s("o")],
        1,
        &["003.png"],
    );
    // truncated mid-file: found when decoding; earlier frames' rows are complete
    let fx = Fixture::new(6);
    let p = fx.path("frames/004.png");
    let b = std::fs::read(&p).unwrap();
    std::fs::write(&p, &b[..b.len() / 2]).unwrap();
    fails(
        &["run", &fx.s("frames"), "--out", &fx.s("o")],
        1,
        &["004.png"],
    );
    let s = summary(&fx.path("o"));
    assert_eq!(s["completed"], false);
    assert_eq!(s["stop_reason"], "error");
    assert!(s["error"].as_str().unwrap().contains("004.png"));
    check_outputs(&fx.path("o"), s["frames"].as_u64().unwrap(), 96.0, 72.0);
}

#[test]
fn mixed_frame_sizes_name_both_files_and_sizes() {
    let fx = Fixture::new(4);
    make_clip(64, 48, 1, 1).write_pngs(&fx.path("odd"));
    std::fs::rename(fx.path("odd/000.png"), fx.path("frames/002b.png")).unwrap();
    fails(
        &["run", &fx.s("frames"), "--out", &fx.s("o")],
        1,
        &["002b.png", "64x48", "96x72", "same size"],
    );
}

#[test]
fn frames_above_the_core_bound_say_how_to_fit_them() {
    let d = tempfile::tempdir().unwrap();
    make_clip(720, 480, 2, 1).write_pngs(&d.path().join("ntsc"));
    let e = fails(
        &[
            "run",
            d.path().join("ntsc").to_str().unwrap(),
            "--out",
            d.path().join("o").to_str().unwrap(),
        ],
        1,
        &["720x480", "--deinterlace", "--downscale 2", "--crop"],
    );
    assert!(e.contains("384x288"), "names the bound: {e}");
    // and the advice works
    let o = run(&[
        "run",
        d.path().join("ntsc").to_str().unwrap(),
        "--out",
        d.path().join("o").to_str().unwrap(),
        "--deinterlace",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn truncated_and_malformed_y4m_name_the_byte() {
    let fx = Fixture::new(5);
    let mut b = fx.clip.y4m(true);
    let header = b.iter().position(|&c| c == b'\n').unwrap() + 1;
    let frame = 6 + 96 * 72;
    b.truncate(header + 3 * frame + 100);
    std::fs::write(fx.path("t.y4m"), &b).unwrap();
    let e = fails(
        &["run", &fx.s("t.y4m"), "--out", &fx.s("o")],
        1,
        &["t.y4m", "truncated"],
    );
    let at = header + 3 * frame + 100;
    assert!(e.contains(&format!("byte {at}")), "{e}");
    // the three whole frames before it were processed, rows complete
    assert_eq!(summary(&fx.path("o"))["frames"], 3);
    check_outputs(&fx.path("o"), 3, 96.0, 72.0);

    std::fs::write(fx.path("m.y4m"), b"YUV4MPEG2 W96 Hxx C420\nFRAME\n").unwrap();
    fails(
        &["run", &fx.s("m.y4m"), "--out", &fx.s("o")],
        1,
        &["byte 14", "height"],
    );
    std::fs::write(fx.path("n.y4m"), b"MPEG-TS?\n").unwrap();
    fails(
        &["run", &fx.s("n.y4m"), "--out", &fx.s("o")],
        1,
        &["byte 0", "YUV4MPEG2"],
    );
}

#[test]
fn background_of_another_size_is_refused() {
    let fx = Fixture::new(4);
    make_background(80, 60, 3, 1).write_pngs(&fx.path("bg-small"));
    fails(
        &[
            "run",
            &fx.s("frames"),
            "--background",
            &fx.s("bg-small"),
            "--out",
            &fx.s("o"),
        ],
        1,
        &["background", "80x60", "96x72"],
    );
}

#[test]
fn ffmpeg_missing_says_to_install_it() {
    let fx = Fixture::new(2);
    std::fs::write(fx.path("clip.mp4"), b"whatever").unwrap();
    let o = snowline()
        .env("SNOWLINE_FFMPEG", "/nonexistent/ffmpeg")
        .args(["run", &fx.s("clip.mp4"), "--out", &fx.s("o")])
        .output()
        .unwrap();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains("/nonexistent/ffmpeg") && e.contains("install ffmpeg"),
        "{e}"
    );
}

#[test]
fn ffmpeg_failing_passes_on_its_message() {
    if !have_ffmpeg("ffmpeg_failing_passes_on_its_message") {
        return;
    }
    let fx = Fixture::new(2);
    std::fs::write(fx.path("junk.mp4"), vec![0x5au8; 4096]).unwrap();
    fails(
        &["run", &fx.s("junk.mp4"), "--out", &fx.s("o")],
        1,
        &["ffmpeg could not read", "junk.mp4", "Invalid data"],
    );
}

#[test]
fn bad_config_values_name_the_field_and_range() {
    let fx = Fixture::new(2);
    let f = fx.s("frames");
    let o = fx.s("o");
    fails(
        &["run", &f, "--out", &o, "--set", "detect.gamma_detect=2"],
        1,
        &["detect.gamma_detect", "0..=1"],
    );
    fails(
        &["run", &f, "--out", &o, "--set", "detect.gamma=0.1"],
        1,
        &["unknown field", "gamma_detect"],
    );
    fails(
        &["run", &f, "--out", &o, "--set", "bogus.x=1"],
        1,
        &["unknown section"],
    );
    fails(
        &["run", &f, "--out", &o, "--set", "median.t=50"],
        1,
        &["median.t", "50"],
    );
    fails(
        &["run", &f, "--out", &o, "--downscale", "20"],
        1,
        &["--downscale", "downscale", "1..=8"],
    );
    std::fs::write(fx.path("c.toml"), "[track]\ngamma_track = -3\n").unwrap();
    fails(
        &["run", &f, "--out", &o, "--config", &fx.s("c.toml")],
        1,
        &["c.toml", "track.gamma_track", "-3"],
    );
    std::fs::write(fx.path("broken.toml"), "[track\n").unwrap();
    fails(
        &["run", &f, "--out", &o, "--config", &fx.s("broken.toml")],
        1,
        &["broken.toml"],
    );
    fails(
        &["run", &f, "--out", &o, "--crop", "1,2,3"],
        2,
        &["x,y,w,h"],
    );
    fails(&["run", &f], 2, &["--out"]);
    // a crop outside the frame is named with the frame size
    fails(
        &["run", &f, "--out", &o, "--crop", "50,50,80,80"],
        1,
        &["96x72", "crop"],
    );
}

#[test]
fn exit_code_zero_on_success_for_reference() {
    let fx = Fixture::new(2);
    let o = run(&["run", &fx.s("frames"), "--out", &fx.s("o"), "-q"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        o.stderr.is_empty(),
        "--quiet prints nothing: {}",
        stderr(&o)
    );
}
