//! End-to-end: interrupted runs (SIGINT, SIGTERM, SIGKILL) leave complete rows and an
//! honest summary; a stalled stream times out; a closed stdout is not a panic.

mod common;

use std::io::Write;
use std::process::Stdio;
use std::time::{Duration, Instant};

use common::*;

/// Starts `snowline run - --out OUT` and feeds it the header and `k` frames of a clip on
/// stdin, then waits until those `k` frames' rows are on disk. The stdin pipe stays
/// open, so the run is mid-clip.
fn start_mid_clip(fx: &Fixture, k: usize, extra: &[&str]) -> (Guard, std::process::ChildStdin) {
    let out = fx.path("out");
    let mut args = vec!["run", "-", "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let mut g = Guard(Some(
        snowline()
            .args(&args)
            .stdin(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    ));
    let mut stdin = g.child().stdin.take().unwrap();
    let y4m = fx.clip.y4m(true);
    let header = y4m.iter().position(|&c| c == b'\n').unwrap() + 1;
    let frame = 6 + fx.clip.width * fx.clip.height;
    stdin.write_all(&y4m[..header + k * frame]).unwrap();
    stdin.flush().unwrap();
    assert!(
        wait_lines(&out.join("motion.csv"), 1 + k, Duration::from_secs(30)),
        "the first {k} frames were processed"
    );
    (g, stdin)
}

fn interrupted_cleanly(sig: &str) {
    let fx = Fixture::new(20);
    let (mut g, stdin) = start_mid_clip(&fx, 7, &["--stream-timeout", "0"]);
    signal(g.child().id(), sig);
    let t = Instant::now();
    let status = g.wait_for(Duration::from_secs(10)).expect("stops promptly");
    assert!(
        t.elapsed() < Duration::from_secs(5),
        "stopped within a frame or two"
    );
    let err = g.stderr();
    assert_eq!(status.code(), Some(130), "SIG{sig}: {err}");
    assert!(err.contains("interrupted"), "{err}");
    drop(stdin);
    let out = fx.path("out");
    let s = summary(&out);
    assert_eq!(s["completed"], false);
    assert_eq!(s["stop_reason"], "interrupted");
    assert_eq!(s["frames"], 7);
    check_outputs(&out, 7, 96.0, 72.0);
}

#[test]
fn sigint_mid_clip_stops_at_a_frame_boundary_with_exit_130() {
    interrupted_cleanly("INT");
}

#[test]
fn sigterm_mid_clip_stops_at_a_frame_boundary_with_exit_130() {
    interrupted_cleanly("TERM");
}

#[test]
fn sigkill_mid_frame_leaves_only_complete_rows() {
    let fx = Fixture::new(20);
    let (mut g, mut stdin) = start_mid_clip(&fx, 9, &["--stream-timeout", "0"]);
    // half of frame 9 is in the pipe when the process dies
    stdin.write_all(b"FRAME\n").unwrap();
    stdin.write_all(&fx.clip.frames[9][..2000]).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    g.child().kill().unwrap();
    g.wait_for(Duration::from_secs(10)).expect("killed");
    let out = fx.path("out");
    check_outputs(&out, 9, 96.0, 72.0);
    // the summary on disk is whole and says the run did not complete
    let s = summary(&out);
    assert_eq!(s["completed"], false);
}

#[test]
fn stalled_stream_times_out_with_a_clear_message() {
    let fx = Fixture::new(20);
    let (mut g, stdin) = start_mid_clip(&fx, 4, &["--stream-timeout", "1"]);
    let status = g
        .wait_for(Duration::from_secs(15))
        .expect("timed out by itself");
    let err = g.stderr();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("stalled") && err.contains("--stream-timeout"),
        "{err}"
    );
    drop(stdin);
    let out = fx.path("out");
    let s = summary(&out);
    assert_eq!(s["completed"], false);
    assert_eq!(s["stop_reason"], "stream stalled");
    assert_eq!(s["frames"], 4);
    check_outputs(&out, 4, 96.0, 72.0);
}

#[test]
fn closed_stdout_is_not_a_panic() {
    for args in [vec!["config", "--print-default"], vec!["--help"]] {
        let mut c = snowline()
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(c.stdout.take()); // the reader goes away before anything is written
        let o = c.wait_with_output().unwrap();
        let e = stderr(&o);
        assert!(!e.contains("panicked"), "{args:?}: {e}");
        assert_ne!(o.status.code(), Some(101), "{args:?}: {e}");
    }
}

/// Runs `snowline ARGS` with its stdout closed before it writes; it must not panic and
/// must exit 0 (its result went nowhere, but nothing failed).
fn closed_stdout_exits_zero(args: &[&str]) {
    let mut c = snowline()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(c.stdout.take());
    let o = c.wait_with_output().unwrap();
    let e = stderr(&o);
    assert!(!e.contains("panicked"), "{args:?}: {e}");
    assert_eq!(o.status.code(), Some(0), "{args:?}: {e}");
}

#[test]
fn closed_stdout_during_eval_and_sweep_is_not_a_panic() {
    let fx = Fixture::new(12);
    std::fs::write(
        fx.path("truth.csv"),
        "frame,x1,y1,x2,y2\n0,10,10,80,12\n10,10,10,80,12\n",
    )
    .unwrap();
    std::fs::write(
        fx.path("tracks.csv"),
        "frame,track_id,x1,y1,x2,y2,strength\n0,1,10,11,80,12,0.5\n",
    )
    .unwrap();
    closed_stdout_exits_zero(&[
        "eval",
        "--truth",
        &fx.s("truth.csv"),
        "--lines",
        &fx.s("tracks.csv"),
    ]);
    closed_stdout_exits_zero(&[
        "sweep",
        &fx.s("frames"),
        "--truth",
        &fx.s("truth.csv"),
        "--param",
        "detect.gamma_detect=0.3,0.5",
        "--seeds",
        "1",
        "--out",
        &fx.s("sweep"),
    ]);
}
