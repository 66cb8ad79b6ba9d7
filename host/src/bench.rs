//! `snowline bench`: time per frame of each pipeline stage, optionally beside an
//! OpenCV + numpy pipeline doing the same job on the same frames in the same command.
//!
//! The core reads no clock: the host times it through `Pipeline::step_probed`, which
//! calls back after each stage. Figures are medians over the frames after a warm-up, on
//! one core. With `--opencv`, `fixtures/bench/opencv_pipeline.py` (a baseline, never a
//! dependency of snowline) runs on the same PNG frames and the ratio is printed — the
//! ratio, not the absolute time, is what is comparable across noisy machines.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use snowline_core::ingest::Frame;
use snowline_core::pipeline::Stage;

use crate::cli::{CliError, CliResult};

/// Arguments of `snowline bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// A directory of PNG frames (default: the bundled demo clip, else a synthetic one).
    #[arg(long)]
    pub input: Option<PathBuf>,
    /// Background frames (PNG directory); without it subtraction is off.
    #[arg(long)]
    pub background: Option<PathBuf>,
    /// Frames to time (the clip is looped if shorter).
    #[arg(long, default_value_t = 200)]
    pub frames: usize,
    /// Temporal median window.
    #[arg(long, default_value_t = 1)]
    pub t: usize,
    /// Also run the OpenCV + numpy baseline (needs python3 with opencv-python-headless).
    #[arg(long)]
    pub opencv: bool,
    /// Write the figures as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// A parameter, `section.field=value` (as `snowline run --set`), e.g.
    /// `detect.decimate=2`.
    #[arg(long = "set")]
    pub set: Vec<String>,
}

const STAGES: [&str; 5] = ["preprocess", "motion", "detect", "track", "frame"];

/// Prints to stdout; a closed pipe (`snowline bench | head -1`) is not an error.
fn say(s: String) -> Result<(), CliError> {
    crate::run::print_stdout(&s)
}

/// (time on a CPU, time waiting for one), nanoseconds, from the text of
/// `/proc/thread-self/schedstat` (Linux: "on-CPU wait timeslices").
fn parse_schedstat(s: &str) -> Option<(u64, u64)> {
    let mut it = s.split_whitespace().map(|v| v.parse::<u64>().ok());
    Some((it.next()??, it.next()??))
}

/// (steal, all) clock ticks of the machine's CPUs, from the text of `/proc/stat`: its
/// first line's user, nice, system, idle, iowait, irq, softirq and steal columns (the
/// guest columns are already counted in user and nice).
fn parse_stat_cpu(s: &str) -> Option<(u64, u64)> {
    let line = s.lines().next()?;
    let mut it = line.split_whitespace();
    if it.next()? != "cpu" {
        return None;
    }
    let v: Vec<u64> = it.take(8).map(|x| x.parse().ok()).collect::<Option<_>>()?;
    Some((*v.get(7)?, v.iter().sum()))
}

/// This thread's (time on a CPU, time waiting for one) so far, nanoseconds, from
/// `/proc/thread-self/schedstat`; `None` off Linux. The flow benchmark's CPU-time
/// measurement reads it too.
pub fn thread_sched() -> Option<(u64, u64)> {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| parse_schedstat(&s))
}

/// What the timing was worth: how much of the timed wall clock the thread spent on a
/// CPU, waiting for one, and how much of the machine's CPU time its host stole (a
/// virtual machine's neighbours), read from `/proc` before and after the timed frames.
struct Clocks {
    sched: Option<(u64, u64)>,
    stat: Option<(u64, u64)>,
    at: Instant,
}

impl Clocks {
    fn now() -> Self {
        Self {
            sched: thread_sched(),
            stat: std::fs::read_to_string("/proc/stat")
                .ok()
                .and_then(|s| parse_stat_cpu(&s)),
            at: Instant::now(),
        }
    }

    /// (on-CPU, runqueue wait, steal) fractions since `self`, where /proc has them.
    fn since(&self, later: &Clocks) -> (Option<f64>, Option<f64>, Option<f64>) {
        let wall = (later.at - self.at).as_nanos() as f64;
        let sched = match (self.sched, later.sched) {
            (Some((r0, w0)), Some((r1, w1))) if wall > 0.0 => Some((
                r1.saturating_sub(r0) as f64 / wall,
                w1.saturating_sub(w0) as f64 / wall,
            )),
            _ => None,
        };
        let steal = match (self.stat, later.stat) {
            (Some((s0, t0)), Some((s1, t1))) if t1 > t0 => {
                Some(s1.saturating_sub(s0) as f64 / (t1 - t0) as f64)
            }
            _ => None,
        };
        (sched.map(|s| s.0), sched.map(|s| s.1), steal)
    }
}

/// Milliseconds of a fixed integer loop (4 million xorshift steps; the same work on every
/// machine and in every run), the faster of three. The frames' wall clock scales with it
/// when the core itself runs slower (a busy SMT sibling, a lower clock), which the
/// /proc figures of [`Clocks`] do not show.
fn reference_ms() -> f64 {
    (0..3)
        .map(|_| {
            let t = Instant::now();
            let (mut x, mut sum) = (0x9E37_79B9_7F4A_7C15u64, 0u64);
            for _ in 0..4_000_000 {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                sum = sum.wrapping_add(x);
            }
            std::hint::black_box(sum);
            t.elapsed().as_secs_f64() * 1e3
        })
        .fold(f64::INFINITY, f64::min)
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn load_pngs(dir: &Path) -> Result<Vec<(Vec<u8>, usize, usize)>, CliError> {
    let mut names: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| CliError(format!("cannot read {}: {e}", dir.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
        .collect();
    names.sort();
    if names.is_empty() {
        return Err(CliError(format!("no PNG frames in {}", dir.display())));
    }
    names
        .iter()
        .map(|p| {
            let img = image::open(p)
                .map_err(|e| CliError(format!("cannot decode {}: {e}", p.display())))?
                .to_luma8();
            let (w, h) = img.dimensions();
            Ok((img.into_raw(), w as usize, h as usize))
        })
        .collect()
}

/// A deterministic synthetic clip for when no input is given: two bright bars drifting
/// over a vignetted, noisy background with snow specks.
fn synthetic(n: usize, w: usize, h: usize) -> Vec<(Vec<u8>, usize, usize)> {
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    (0..n)
        .map(|k| {
            let mut px = vec![0u8; w * h];
            let shift = k as f32 * 0.4;
            for y in 0..h {
                for x in 0..w {
                    let dx = x as f32 / w as f32 - 0.5;
                    let dy = y as f32 / h as f32 - 0.5;
                    let mut v = 25.0 + 40.0 * (1.0 - 2.0 * (dx * dx + dy * dy));
                    let bx = x as f32 + 0.2 * y as f32 - shift;
                    if (80.0..92.0).contains(&bx) || (200.0..206.0).contains(&bx) {
                        v += 30.0;
                    }
                    v += (rnd() % 9) as f32 - 4.0;
                    px[y * w + x] = v.clamp(0.0, 255.0) as u8;
                }
            }
            for _ in 0..(w * h / 500) {
                let r = rnd() as usize;
                let (x, y) = (r % w, (r >> 24) % h);
                px[y * w + x] = 220;
            }
            (px, w, h)
        })
        .collect()
}

/// Runs `snowline bench`.
pub fn main(args: BenchArgs) -> CliResult {
    let demo = Path::new("fixtures/demo/frames");
    let (frames, source) = match &args.input {
        Some(d) => (load_pngs(d)?, d.display().to_string()),
        None if demo.is_dir() => (load_pngs(demo)?, demo.display().to_string()),
        None => (synthetic(120, 340, 185), "synthetic 340x185".to_string()),
    };
    let bg = match &args.background {
        Some(d) => load_pngs(d)?,
        None => Vec::new(),
    };
    let mut p = crate::state::boxed(snowline_core::Sd::new);
    p.set("median", "t", args.t as f64)?;
    for kv in &args.set {
        let bad = || CliError(format!("--set {kv}: expected section.field=value"));
        let (key, v) = kv.split_once('=').ok_or_else(bad)?;
        let (section, field) = key.split_once('.').ok_or_else(bad)?;
        let v: f64 = v.trim().parse().map_err(|_| bad())?;
        p.set(section.trim(), field.trim(), v)?;
    }
    for (px, w, h) in &bg {
        p.learn_background(&Frame::gray(px, *w, *h))?;
    }
    let warm = 10.min(frames.len());
    let mut times: [Vec<f64>; 5] = Default::default();
    let mut tracks = 0usize;
    let mut dets = 0usize;
    // timed estimates, and those that took the previous frame's pyramid from the cache
    let (mut estimates, mut cached) = (0usize, 0usize);
    let ref_before = reference_ms();
    let mut clocks = None;
    for k in 0..args.frames + warm {
        if k == warm {
            clocks = Some(Clocks::now());
        }
        let (px, w, h) = &frames[k % frames.len()];
        let mut marks = [Instant::now(); 5];
        let t0 = Instant::now();
        let out = p.step_probed(&Frame::gray(px, *w, *h), |s| {
            let i = match s {
                Stage::Preprocess => 0,
                Stage::Motion => 1,
                Stage::Detect => 2,
                _ => 3,
            };
            marks[i] = Instant::now();
        })?;
        let end = Instant::now();
        tracks += out.tracks.len();
        dets += out.detections.len();
        if k < warm {
            continue;
        }
        if out.motion.reason != snowline_core::flow::NoMotion::NoPrevious {
            estimates += 1;
            cached += p.flow_report().cached_previous as usize;
        }
        let mut prev = t0;
        for i in 0..4 {
            times[i].push((marks[i] - prev).as_secs_f64() * 1e3);
            prev = marks[i];
        }
        times[4].push((end - t0).as_secs_f64() * 1e3);
    }
    let (on_cpu, waiting, steal) = match &clocks {
        Some(c) => c.since(&Clocks::now()),
        None => (None, None, None),
    };
    let reference = ref_before.min(reference_ms());
    let ours: Vec<f64> = times.iter_mut().map(|v| median(v)).collect();
    let (w, h) = (frames[0].1, frames[0].2);
    say(format!(
        "snowline bench: {} frames of {w}x{h} from {source}, t = {}, {} background frames\n",
        args.frames,
        args.t,
        bg.len()
    ))?;
    say(format!(
        "  mean per frame: {:.1} tracks, {:.1} detections\n",
        tracks as f64 / (args.frames + warm) as f64,
        dets as f64 / (args.frames + warm) as f64
    ))?;
    let theirs = if args.opencv {
        Some(run_opencv(&args, &frames)?)
    } else {
        None
    };
    say(format!(
        "  {:<11} {:>12} {:>14} {:>8}\n",
        "stage", "core ms", "opencv ms", "ratio"
    ))?;
    let mut json = serde_json::Map::new();
    for (i, name) in STAGES.iter().enumerate() {
        let mut o = serde_json::Map::new();
        o.insert("core_ms".into(), ours[i].into());
        match theirs
            .as_ref()
            .and_then(|t| t.get(*name))
            .and_then(|v| v.as_f64())
        {
            Some(cv) => {
                say(format!(
                    "  {name:<11} {:>12.4} {:>14.3} {:>7.1}x\n",
                    ours[i],
                    cv,
                    cv / ours[i]
                ))?;
                o.insert("opencv_ms".into(), cv.into());
                o.insert("speedup".into(), (cv / ours[i]).into());
            }
            None => say(format!("  {name:<11} {:>12.4}\n", ours[i]))?,
        }
        json.insert((*name).into(), o.into());
    }
    // whether the wall clock above measured the core or the machine's neighbours
    let pct = |f: Option<f64>| f.map_or("n/a".to_string(), |f| format!("{:.0}%", 100.0 * f));
    let trusted = on_cpu.is_some_and(|f| f >= 0.9) && steal.is_none_or(|s| s < 0.05);
    say(format!(
        "  timing: the thread was on a CPU for {} of the timed wall clock (waiting for one {}); \
         the host stole {} of the machine's CPU time: {}\n",
        pct(on_cpu),
        pct(waiting),
        pct(steal),
        if on_cpu.is_none() {
            "no /proc here, the wall clock is all there is"
        } else if trusted {
            "no preemption to speak of"
        } else {
            "the wall clock is inflated by other work; compare ratios within one command"
        }
    ))?;
    say(format!(
        "  motion: {cached} of {estimates} timed estimates took the previous frame's pyramid \
         from the cache\n"
    ))?;
    json.insert("flow_cache_hits".into(), cached.into());
    json.insert("flow_estimates".into(), estimates.into());
    say(format!(
        "  reference: a fixed integer loop took {reference:.2} ms (the same work in every run: \
         when it is slower, the core ran slower, and every figure above with it)\n"
    ))?;
    let mut t = serde_json::Map::new();
    for (k, v) in [
        ("on_cpu", on_cpu),
        ("runqueue_wait", waiting),
        ("steal", steal),
    ] {
        t.insert(k.into(), v.map_or(serde_json::Value::Null, Into::into));
    }
    t.insert("reference_ms".into(), reference.into());
    json.insert("timing".into(), t.into());
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&json)?)
            .map_err(|e| CliError(format!("cannot write {}: {e}", path.display())))?;
    }
    Ok(0)
}

fn run_opencv(
    args: &BenchArgs,
    frames: &[(Vec<u8>, usize, usize)],
) -> Result<serde_json::Map<String, serde_json::Value>, CliError> {
    let script = Path::new("fixtures/bench/opencv_pipeline.py");
    if !script.is_file() {
        return Err(CliError(
            "--opencv needs fixtures/bench/opencv_pipeline.py: run from the repository root".into(),
        ));
    }
    // The baseline reads PNGs: hand it the input directory, or write the synthetic clip.
    let tmp;
    let dir = match &args.input {
        Some(d) => d.clone(),
        None if Path::new("fixtures/demo/frames").is_dir() => PathBuf::from("fixtures/demo/frames"),
        None => {
            tmp = std::env::temp_dir().join(format!("snowline-bench-{}", std::process::id()));
            std::fs::create_dir_all(&tmp)?;
            for (k, (px, w, h)) in frames.iter().enumerate() {
                image::GrayImage::from_raw(*w as u32, *h as u32, px.clone())
                    .ok_or_else(|| CliError("frame buffer size".into()))?
                    .save(tmp.join(format!("f{k:05}.png")))?;
            }
            tmp.clone()
        }
    };
    let mut cmd = Command::new("python3");
    cmd.arg(script)
        .arg(&dir)
        .args(["--t", &args.t.to_string()])
        .args(["--frames-max", &args.frames.to_string()]);
    if let Some(bg) = &args.background {
        cmd.arg("--background").arg(bg);
    }
    let out = cmd
        .output()
        .map_err(|e| CliError(format!("cannot run python3 for the OpenCV baseline: {e}")))?;
    if !out.status.success() {
        return Err(CliError(format!(
            "the OpenCV baseline failed (pip install opencv-python-headless numpy): {}",
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    v.as_object()
        .cloned()
        .ok_or_else(|| CliError("the OpenCV baseline printed no JSON object".into()))
}

#[cfg(test)]
mod tests {
    use super::{parse_schedstat, parse_stat_cpu};

    #[test]
    fn proc_texts_parse_and_bad_ones_are_refused() {
        assert_eq!(parse_schedstat("123456 789 42\n"), Some((123_456, 789)));
        assert_eq!(parse_schedstat("12 x 3"), None);
        assert_eq!(parse_schedstat(""), None);
        let stat = "cpu  3877519 1882442 445799 2300017 17859 0 6405 280306 0 0\n\
                    cpu0 1 2 3 4 5 6 7 8 0 0\n";
        let all = 3877519 + 1882442 + 445799 + 2300017 + 17859 + 6405 + 280306;
        assert_eq!(parse_stat_cpu(stat), Some((280_306, all)));
        assert_eq!(parse_stat_cpu("cpu0 1 2 3 4 5 6 7 8\n"), None);
        assert_eq!(parse_stat_cpu("cpu 1 2 3"), None);
    }
}
