//! End-to-end: `snowline replay` reproduces a run byte for byte and says so; it notices
//! changed results and changed input.

mod common;

use common::*;

fn replay(dir: &std::path::Path, extra: &[&str]) -> (Option<i32>, String, String) {
    let mut args = vec!["replay", dir.to_str().unwrap(), "-q"];
    args.extend_from_slice(extra);
    let o = run(&args);
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        stderr(&o),
    )
}

#[test]
fn replay_of_a_run_is_byte_identical() {
    let fx = Fixture::new(16);
    let out = fx.path("out");
    let o = run(&[
        "run",
        &fx.s("frames"),
        "--background",
        &fx.s("background"),
        "--out",
        out.to_str().unwrap(),
        "--seed",
        "9",
        "--set",
        "detect.gamma_detect=0.03",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (code, verdict, err) = replay(&out, &[]);
    assert_eq!(code, Some(0), "{verdict} {err}");
    assert_eq!(verdict.lines().count(), 1, "one-line verdict: {verdict}");
    assert!(
        verdict.starts_with("replay OK: tracks.csv byte-identical"),
        "{verdict}"
    );
    assert!(verdict.contains("16 frames"), "{verdict}");
}

#[test]
fn replay_fails_when_tracks_were_altered() {
    let fx = Fixture::new(8);
    let out = fx.path("out");
    assert!(
        run(&["run", &fx.s("mono.y4m"), "--out", out.to_str().unwrap()])
            .status
            .success()
    );
    let mut t = text(&out.join("tracks.csv"));
    t.push_str("3,0,1.00,1.00,5.00,5.00,0.5000\n");
    std::fs::write(out.join("tracks.csv"), t).unwrap();
    let (code, verdict, _) = replay(&out, &[]);
    assert_eq!(code, Some(1));
    assert!(
        verdict.starts_with("replay FAILED: tracks.csv differs"),
        "{verdict}"
    );
}

#[test]
fn replay_notices_different_input_frames() {
    let fx = Fixture::new(8);
    let out = fx.path("out");
    assert!(
        run(&["run", &fx.s("frames"), "--out", out.to_str().unwrap()])
            .status
            .success()
    );
    // one pixel of one frame changes
    let p = fx.path("frames/005.png");
    let mut img = image::open(&p).unwrap().to_luma8();
    img.get_pixel_mut(3, 3).0[0] ^= 1;
    img.save(&p).unwrap();
    let (code, verdict, _) = replay(&out, &[]);
    assert_eq!(code, Some(1));
    assert!(verdict.contains("input's frames differ"), "{verdict}");
}

#[test]
fn replay_of_an_interrupted_or_limited_run_covers_the_same_frames() {
    let fx = Fixture::new(12);
    let out = fx.path("out");
    assert!(run(&[
        "run",
        &fx.s("clip.y4m"),
        "--out",
        out.to_str().unwrap(),
        "--frames",
        "5"
    ])
    .status
    .success());
    let (code, verdict, err) = replay(&out, &[]);
    assert_eq!(code, Some(0), "{verdict} {err}");
    assert!(verdict.contains("5 frames"), "{verdict}");
}

#[test]
fn replay_of_stdin_run_needs_input_and_accepts_a_copy() {
    let fx = Fixture::new(6);
    let out = fx.path("out");
    let o = snowline()
        .args(["run", "-", "--out", out.to_str().unwrap()])
        .stdin(std::fs::File::open(fx.path("clip.y4m")).unwrap())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let (code, _, err) = replay(&out, &[]);
    assert_eq!(code, Some(1));
    assert!(err.contains("--input"), "{err}");
    let (code, verdict, err) = replay(&out, &["--input", &fx.s("clip.y4m")]);
    assert_eq!(code, Some(0), "{verdict} {err}");
    // the PNG frames are the same pixels, so they pass too
    let (code, verdict, _) = replay(&out, &["--input", &fx.s("frames")]);
    assert_eq!(code, Some(0), "{verdict}");
}

#[test]
fn replay_of_a_directory_without_summary_says_what_it_needs() {
    let d = tempfile::tempdir().unwrap();
    let (code, _, err) = replay(d.path(), &[]);
    assert_eq!(code, Some(1));
    assert!(err.contains("summary.json"), "{err}");
}
