//! End-to-end: every input kind through the `snowline` binary, the same tracks from
//! every lossless input, batch mode equal to one-by-one, coordinates mapped back.

mod common;

use std::io::Write;
use std::process::Stdio;
use std::time::Duration;

use common::*;

const N: usize = 24;

fn run_ok(args: &[&str]) -> std::process::Output {
    let o = run(args);
    assert!(o.status.success(), "snowline {args:?}: {}", stderr(&o));
    o
}

#[test]
fn png_directory_with_background_gives_complete_outputs_and_summary() {
    let fx = Fixture::new(N);
    let out = fx.path("out");
    run_ok(&[
        "run",
        &fx.s("frames"),
        "--background",
        &fx.s("background"),
        "--out",
        out.to_str().unwrap(),
    ]);
    check_outputs(&out, N as u64, 96.0, 72.0);
    let s = summary(&out);
    assert_eq!(s["completed"], true);
    assert_eq!(s["frames"], N as u64);
    assert_eq!(s["input_kind"], "image-dir");
    assert_eq!(s["background_frames"], 6);
    assert_eq!(s["input_size"], serde_json::json!([96, 72]));
    assert_eq!(s["counters"]["frames"], N as u64);
    assert!(s["frame_hash"].as_str().unwrap().starts_with("fnv1a64:"));
    assert_eq!(s["config"]["detect"]["gamma_detect"], 0.02);
    assert!(s["time"]["wall_ms_per_frame"].as_f64().unwrap() > 0.0);
}

#[test]
fn lossless_inputs_give_identical_results_png_y4m_mono_420_and_stdin() {
    let fx = Fixture::new(N);
    let bg = fx.s("background");
    let mut results = Vec::new();
    for input in ["frames", "clip.y4m", "mono.y4m"] {
        let out = fx.path(&format!("out-{input}"));
        run_ok(&[
            "run",
            &fx.s(input),
            "--background",
            &bg,
            "--out",
            out.to_str().unwrap(),
        ]);
        check_outputs(&out, N as u64, 96.0, 72.0);
        results.push((
            input.to_string(),
            csv_bytes(&out),
            summary(&out)["frame_hash"].clone(),
        ));
    }
    // Y4M on stdin
    let out = fx.path("out-stdin");
    let mut c = snowline()
        .args([
            "run",
            "-",
            "--background",
            &bg,
            "--out",
            out.to_str().unwrap(),
        ])
        .stdin(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    c.stdin
        .take()
        .unwrap()
        .write_all(&fx.clip.y4m(false))
        .unwrap();
    let o = c.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(summary(&out)["input_kind"], "stdin-y4m");
    results.push((
        "stdin".into(),
        csv_bytes(&out),
        summary(&out)["frame_hash"].clone(),
    ));
    let (name0, bytes0, hash0) = &results[0];
    for (name, bytes, hash) in &results[1..] {
        assert_eq!(hash, hash0, "{name} decoded other frames than {name0}");
        assert!(bytes == bytes0, "{name} results differ from {name0}");
    }
}

#[test]
fn ffmpeg_lossless_mkv_matches_png_directory() {
    if !have_ffmpeg("ffmpeg_lossless_mkv_matches_png_directory") {
        return;
    }
    let fx = Fixture::new(N);
    let mkv = fx.path("clip.mkv");
    let st = std::process::Command::new("ffmpeg")
        .args(["-loglevel", "error", "-y", "-framerate", "30", "-i"])
        .arg(fx.path("frames/%03d.png"))
        .args(["-c:v", "ffv1", "-pix_fmt", "gray"])
        .arg(&mkv)
        .status()
        .unwrap();
    assert!(st.success());
    let a = fx.path("out-png");
    let b = fx.path("out-mkv");
    run_ok(&["run", &fx.s("frames"), "--out", a.to_str().unwrap()]);
    run_ok(&["run", mkv.to_str().unwrap(), "--out", b.to_str().unwrap()]);
    assert_eq!(summary(&b)["input_kind"], "ffmpeg-file");
    assert_eq!(summary(&a)["frame_hash"], summary(&b)["frame_hash"]);
    assert!(csv_bytes(&a) == csv_bytes(&b));
}

#[test]
fn mp4_made_with_ffmpeg_runs_every_frame() {
    if !have_ffmpeg("mp4_made_with_ffmpeg_runs_every_frame") {
        return;
    }
    let fx = Fixture::new(N);
    let mp4 = fx.path("clip.mp4");
    let st = std::process::Command::new("ffmpeg")
        .args(["-loglevel", "error", "-y", "-framerate", "30", "-i"])
        .arg(fx.path("frames/%03d.png"))
        .args(["-pix_fmt", "yuv420p"])
        .arg(&mp4)
        .status()
        .unwrap();
    assert!(st.success());
    let out = fx.path("out");
    let ov = fx.path("ov.mp4");
    run_ok(&[
        "run",
        mp4.to_str().unwrap(),
        "--background",
        &fx.s("background"),
        "--out",
        out.to_str().unwrap(),
        "--overlay",
        ov.to_str().unwrap(),
    ]);
    // lossy: the rows are complete and every frame is there
    check_outputs(&out, N as u64, 96.0, 72.0);
    assert_eq!(summary(&out)["frames"], N as u64);
    assert!(
        std::fs::metadata(&ov).unwrap().len() > 0,
        "overlay video written"
    );
}

#[test]
fn live_udp_stream_on_loopback() {
    if !have_ffmpeg("live_udp_stream_on_loopback") {
        return;
    }
    let fx = Fixture::new(N);
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let url = format!("udp://127.0.0.1:{port}");
    let out = fx.path("out");
    let mut rx = Guard(Some(
        snowline()
            .args([
                "run",
                &url,
                "--out",
                out.to_str().unwrap(),
                "--stream-timeout",
                "4",
            ])
            .stdin(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    ));
    std::thread::sleep(Duration::from_millis(700));
    // 3 loops of the clip at 30 frames/s, as an ROV would send it (H.264 in MPEG-TS)
    let mut tx = Guard(Some(
        std::process::Command::new("ffmpeg")
            .args(["-loglevel", "error", "-nostdin", "-re", "-stream_loop", "2"])
            .args(["-framerate", "30", "-i"])
            .arg(fx.path("frames/%03d.png"))
            .args([
                "-c:v",
                "libx264",
                "-preset",
                "ultrafast",
                "-tune",
                "zerolatency",
            ])
            .args(["-g", "10", "-pix_fmt", "yuv420p", "-f", "mpegts"])
            .arg(format!("{url}?pkt_size=1316"))
            .stdin(Stdio::null())
            .spawn()
            .unwrap(),
    ));
    let sent = tx.wait_for(Duration::from_secs(20));
    assert!(sent.is_some_and(|s| s.success()), "sender finished");
    // the stream ends by going quiet: snowline stops after --stream-timeout
    let status = rx
        .wait_for(Duration::from_secs(20))
        .expect("snowline stopped");
    let err = rx.stderr();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("stalled"), "{err}");
    let s = summary(&out);
    assert_eq!(s["input_kind"], "ffmpeg-stream");
    assert_eq!(s["completed"], false);
    assert_eq!(s["stop_reason"], "stream stalled");
    let frames = s["frames"].as_u64().unwrap();
    assert!(frames >= N as u64, "received {frames} of {} frames", 3 * N);
    check_outputs(&out, frames, 96.0, 72.0);
}

#[test]
fn batch_of_clips_equals_running_each_alone() {
    let fx = Fixture::new(N);
    let clips = fx.path("clips");
    std::fs::create_dir_all(&clips).unwrap();
    make_clip(96, 72, 12, 21).write_pngs(&clips.join("dive-a"));
    std::fs::write(
        clips.join("dive-b.y4m"),
        make_clip(80, 64, 10, 22).y4m(false),
    )
    .unwrap();
    std::fs::write(clips.join("dive-c.y4m"), fx.clip.y4m(true)).unwrap();
    let batch = fx.path("batch");
    run_ok(&[
        "run",
        clips.to_str().unwrap(),
        "--out",
        batch.to_str().unwrap(),
        "--jobs",
        "3",
    ]);
    for (name, frames) in [("dive-a", 12), ("dive-b", 10), ("dive-c", N)] {
        let dir = batch.join(name);
        check_outputs(&dir, frames as u64, 96.0, 72.0);
        let input = if name == "dive-a" {
            clips.join(name)
        } else {
            clips.join(format!("{name}.y4m"))
        };
        let alone = fx.path(&format!("alone-{name}"));
        run_ok(&[
            "run",
            input.to_str().unwrap(),
            "--out",
            alone.to_str().unwrap(),
        ]);
        assert!(
            csv_bytes(&dir) == csv_bytes(&alone),
            "{name}: batch differs from alone"
        );
        assert_eq!(summary(&dir)["frame_hash"], summary(&alone)["frame_hash"]);
    }
    // several INPUT arguments are a batch too
    let two = fx.path("two");
    run_ok(&[
        "run",
        &fx.s("frames"),
        &fx.s("mono.y4m"),
        "--out",
        two.to_str().unwrap(),
    ]);
    assert!(csv_bytes(&two.join("frames")) == csv_bytes(&two.join("mono")));
}

#[test]
fn crop_deinterlace_and_downscale_report_input_pixels() {
    let dir = tempfile::tempdir().unwrap();
    // 200x150 with a 20-pixel "video overlay" band at the top, cropped away
    let clip = make_clip(200, 150, 8, 5);
    clip.write_pngs(&dir.path().join("f"));
    let f = dir.path().join("f");
    for (extra, ws) in [
        (vec!["--crop", "10,20,180,120"], [180, 120]),
        (vec!["--deinterlace"], [100, 75]),
        (
            vec!["--downscale", "2", "--crop", "0,20,200,130"],
            [100, 65],
        ),
    ] {
        let out = dir.path().join("o");
        let mut args = vec!["run", f.to_str().unwrap(), "--out", out.to_str().unwrap()];
        args.extend(extra.iter().copied());
        run_ok(&args);
        let s = summary(&out);
        assert_eq!(s["working_size"], serde_json::json!(ws), "{extra:?}");
        assert_eq!(s["input_size"], serde_json::json!([200, 150]));
        // every reported coordinate is in the input's pixel frame
        check_outputs(&out, 8, 200.0, 150.0);
        let t = text(&out.join("detections.csv"));
        for line in t.lines().skip(1) {
            let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            if let Some(c) = extra.iter().position(|&a| a == "--crop") {
                let r: Vec<f64> = extra[c + 1]
                    .split(',')
                    .map(|x| x.parse().unwrap())
                    .collect();
                for (x, y) in [(v[1], v[2]), (v[3], v[4])] {
                    assert!(
                        x >= r[0] - 1.0 && x <= r[0] + r[2] && y >= r[1] - 1.0 && y <= r[1] + r[3]
                    );
                }
            }
        }
    }
}

#[test]
fn overlay_directory_gets_one_png_per_frame_at_input_size() {
    let fx = Fixture::new(6);
    let out = fx.path("out");
    let ov = fx.path("ov");
    run_ok(&[
        "run",
        &fx.s("frames"),
        "--out",
        out.to_str().unwrap(),
        "--overlay",
        ov.to_str().unwrap(),
    ]);
    let mut names: Vec<String> = std::fs::read_dir(&ov)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names.len(), 6);
    assert_eq!(names[0], "000000.png");
    let img = image::open(ov.join("000005.png")).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (96, 72));
    // undrawn pixels keep the input's gray level
    let g = fx.clip.frames[5][0];
    assert_eq!(img.get_pixel(0, 0).0, [g, g, g]);
}

#[test]
fn frame_limit_stops_early_and_counts_as_completed() {
    let fx = Fixture::new(N);
    let out = fx.path("out");
    run_ok(&[
        "run",
        &fx.s("clip.y4m"),
        "--out",
        out.to_str().unwrap(),
        "--frames",
        "5",
    ]);
    let s = summary(&out);
    assert_eq!(s["frames"], 5);
    assert_eq!(s["completed"], true);
    assert_eq!(s["stop_reason"], "frame limit");
    check_outputs(&out, 5, 96.0, 72.0);
}

#[test]
fn seed_and_set_are_recorded_in_the_summary() {
    let fx = Fixture::new(4);
    let out = fx.path("out");
    run_ok(&[
        "run",
        &fx.s("frames"),
        "--out",
        out.to_str().unwrap(),
        "--seed",
        "42",
        "--set",
        "track.gamma_track=0.5",
    ]);
    let s = summary(&out);
    assert_eq!(s["seed"], 42);
    assert_eq!(s["config"]["seed"], 42);
    assert_eq!(s["config"]["track"]["gamma_track"], 0.5);
}
