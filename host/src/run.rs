//! `snowline run`: frames in, tracks, detections, motion and a summary out (SPEC §4).
//!
//! ```text
//! snowline run INPUT... --out DIR [--background BG] [--config FILE] [--set k=v]...
//!              [--crop x,y,w,h] [--deinterlace] [--downscale N] [--seed S]
//!              [--overlay DIR|FILE.mp4 [--overlay-stretch]] [--frames N] [--stream-timeout S] [--jobs N] [--quiet]
//! ```
//!
//! One INPUT writes its results into DIR. Several INPUTs, or one directory holding clips
//! (sub-directories of images, `.y4m` or video files) rather than images, is a batch:
//! the clips run in parallel (rayon, `--jobs` at a time) and each writes into
//! `DIR/<clip name>/`, exactly what running it alone would write.
//!
//! The input is decoded on its own thread ([`crate::input::Decoder`]); the core runs on
//! this one; overlays are drawn on a third. The run stops at a frame boundary on
//! SIGINT/SIGTERM (exit code 130, `summary.json` says `"completed": false`), when a live
//! input sends nothing for `--stream-timeout` seconds (exit code 1), or on an input
//! error (exit code 1, the rows of every frame before it complete).

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

use rayon::prelude::*;
use snowline_core::ingest::{IngestError, IngestParams, Rect};
use snowline_core::{Params, PipelineError};

use crate::cli::{CliError, CliResult};
use crate::config::{self, Preset};
use crate::input::{Decoder, FrameHash, InputError, InputKind, InputSpec, Next};
use crate::output::{CountersJson, CsvOutputs, RowsJson, Summary, TimeJson};
use crate::overlay::{Levels, Marks, Overlay};

/// Exit code of a run stopped by SIGINT or SIGTERM.
pub const EXIT_INTERRUPTED: i32 = 130;

/// Default `--stream-timeout` for live inputs (stdin, stream URLs), seconds.
pub const DEFAULT_STREAM_TIMEOUT_S: f64 = 30.0;

/// Arguments of `snowline run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Clip(s): a directory of images (sorted by name), a .y4m file, `-` for Y4M on
    /// stdin, a video file or a stream URL (udp://127.0.0.1:5600) read through ffmpeg.
    /// Several INPUTs, or a directory of clips, run as a batch.
    #[arg(required = true, value_name = "INPUT")]
    pub inputs: Vec<String>,
    /// Background clip without targets (same kinds as INPUT); without it, background
    /// subtraction is off.
    #[arg(long, value_name = "BG")]
    pub background: Option<String>,
    /// Output directory (created if needed; existing result files are replaced).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Configuration file (see `snowline config --print-default`).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override one parameter, `section.field=value` (or `seed=N`); repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Crop rectangle in input pixels, applied first.
    #[arg(long, value_name = "X,Y,W,H", value_parser = parse_crop)]
    pub crop: Option<Rect>,
    /// Keep the even field and halve the width (720x480 becomes 360x240).
    #[arg(long)]
    pub deinterlace: bool,
    /// Integer box downscale after de-interlacing.
    #[arg(long, value_name = "N")]
    pub downscale: Option<u32>,
    /// Seed of every random stream.
    #[arg(long, value_name = "S")]
    pub seed: Option<u64>,
    /// Draw tracks and detections over the input: a directory for PNG frames, or a
    /// video file (FILE.mp4) encoded with ffmpeg.
    #[arg(long, value_name = "DIR|FILE.mp4")]
    pub overlay: Option<PathBuf>,
    /// Show each overlay frame contrast-stretched (1st percentile black, 99.5th white),
    /// for dark footage; the pipeline still sees the input unchanged.
    #[arg(long, requires = "overlay")]
    pub overlay_stretch: bool,
    /// Stop after N frames (the run counts as completed).
    #[arg(long, value_name = "N")]
    pub frames: Option<u64>,
    /// Give up when a live input sends no frame for this many seconds (0 = wait
    /// forever). Default: 30 for stdin and stream URLs, off for files.
    #[arg(long, value_name = "SECONDS")]
    pub stream_timeout: Option<f64>,
    /// Clips processed at once in a batch (default: one per core).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
}

fn parse_crop(s: &str) -> Result<Rect, String> {
    let v: Vec<&str> = s.split(',').map(str::trim).collect();
    let nums: Option<Vec<usize>> = v.iter().map(|x| x.parse().ok()).collect();
    match nums.as_deref() {
        Some(&[x, y, w, h]) if w > 0 && h > 0 => Ok(Rect { x, y, w, h }),
        _ => Err(format!(
            "`{s}` is not x,y,w,h: four whole numbers, width and height above 0 \
             (e.g. --crop 10,20,340,185)"
        )),
    }
}

/// Writes `s` to stdout; a closed pipe (`snowline … | head`) is not an error.
pub fn print_stdout(s: &str) -> Result<(), CliError> {
    let mut o = std::io::stdout().lock();
    match o.write_all(s.as_bytes()).and_then(|_| o.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(CliError(format!("cannot write to stdout: {e}"))),
    }
}

/// The process-wide stop flag, raised by SIGINT or SIGTERM (installed on first use).
/// A second signal ends the process at once with [`EXIT_INTERRUPTED`].
pub fn stop_flag() -> Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let f = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            // order matters: the conditional exit sees the flag as it was before this
            // signal, so only a second signal exits
            let _ =
                signal_hook::flag::register_conditional_shutdown(sig, EXIT_INTERRUPTED, f.clone());
            let _ = signal_hook::flag::register(sig, f.clone());
        }
        f
    })
    .clone()
}

/// How a run shows progress.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// An indicatif bar on stderr (a terminal).
    Bar,
    /// A plain line every 10 s and one at the end (stderr not a terminal).
    Lines,
    /// Nothing.
    Quiet,
}

impl Progress {
    /// `Bar` on a terminal, `Lines` otherwise, `Quiet` if asked.
    pub fn auto(quiet: bool) -> Progress {
        if quiet {
            Progress::Quiet
        } else if std::io::stderr().is_terminal() {
            Progress::Bar
        } else {
            Progress::Lines
        }
    }
}

/// One clip to process.
#[derive(Debug, Clone)]
pub struct Job {
    /// The clip.
    pub input: InputSpec,
    /// The background clip.
    pub background: Option<InputSpec>,
    /// Output directory.
    pub out: PathBuf,
    /// Parameters (validated).
    pub params: Params,
    /// Overlay output.
    pub overlay: Option<PathBuf>,
    /// How the overlay shows the input's gray levels.
    pub overlay_levels: Levels,
    /// Stop after this many frames.
    pub frame_limit: Option<u64>,
    /// Live-input timeout.
    pub stream_timeout: Option<Duration>,
    /// Progress display.
    pub progress: Progress,
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// The whole input was processed.
    Completed,
    /// `--frames` frames were processed.
    FrameLimit,
    /// SIGINT/SIGTERM.
    Interrupted,
    /// A live input sent nothing for `--stream-timeout`.
    Stalled,
    /// An error (see the message).
    Failed,
}

impl Status {
    /// The process exit code for this ending.
    pub fn exit_code(self) -> i32 {
        match self {
            Status::Completed | Status::FrameLimit => 0,
            Status::Interrupted => EXIT_INTERRUPTED,
            Status::Stalled | Status::Failed => 1,
        }
    }

    fn reason(self) -> &'static str {
        match self {
            Status::Completed => "end of input",
            Status::FrameLimit => "frame limit",
            Status::Interrupted => "interrupted",
            Status::Stalled => "stream stalled",
            Status::Failed => "error",
        }
    }
}

/// The result of one run.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// How it ended.
    pub status: Status,
    /// What went wrong, for `Stalled` and `Failed`.
    pub message: Option<String>,
    /// What was written to `summary.json`.
    pub summary: Summary,
}

/// Says how to make a frame of `w`×`h` fit the core's bound, given the current ingest.
pub fn fit_advice(w: usize, h: usize, ingest: &IngestParams) -> String {
    let (mw, mh) = (Preset::MAX_WIDTH, Preset::MAX_HEIGHT);
    let fits = |p: &IngestParams| p.output_size(w, h, mw, mh).ok();
    let mut tips: Vec<String> = Vec::new();
    if !ingest.deinterlace {
        let p = IngestParams {
            deinterlace: true,
            ..*ingest
        };
        if let Some((a, b)) = fits(&p) {
            tips.push(format!(
                "--deinterlace (-> {a}x{b}, for interlaced SD video)"
            ));
        }
    }
    let deint_alone = tips.len() == 1;
    let variants: &[bool] = if ingest.deinterlace {
        &[true]
    } else if deint_alone {
        &[false]
    } else {
        &[false, true]
    };
    for &deint in variants {
        let found = (ingest.downscale.max(1) + 1..=8).find_map(|n| {
            let p = IngestParams {
                downscale: n,
                deinterlace: deint,
                ..*ingest
            };
            fits(&p).map(|s| (n, s))
        });
        if let Some((n, (a, b))) = found {
            let d = if deint && !ingest.deinterlace {
                "--deinterlace "
            } else {
                ""
            };
            tips.push(format!("{d}--downscale {n} (-> {a}x{b})"));
        }
    }
    let n = ingest.downscale.max(1) as usize;
    let (sx, sy) = if ingest.deinterlace {
        (2 * n, 2 * n)
    } else {
        (n, n)
    };
    let (cw, ch) = (w.min(mw * sx), h.min(mh * sy));
    let crop = IngestParams {
        crop: Rect {
            x: (w - cw) / 2,
            y: (h - ch) / 2,
            w: cw,
            h: ch,
        },
        ..*ingest
    };
    if let Some((a, b)) = fits(&crop) {
        tips.push(format!(
            "--crop {},{},{cw},{ch} (the centre; -> {a}x{b})",
            crop.crop.x, crop.crop.y
        ));
    }
    let mut s = format!("the core is built for working frames of at most {mw}x{mh}");
    if !tips.is_empty() {
        s.push_str(": pass ");
        s.push_str(&tips.join(", or "));
    }
    s
}

fn ingest_message(
    what: &str,
    w: usize,
    h: usize,
    e: &IngestError,
    ingest: &IngestParams,
) -> String {
    match e {
        IngestError::FrameTooLarge { width, height, .. } => format!(
            "{what} is {w}x{h} (working frame {width}x{height}); {}",
            fit_advice(w, h, ingest)
        ),
        IngestError::CropOutside { .. } => format!(
            "{what} is {w}x{h}: the crop {},{},{},{} does not fit inside it",
            ingest.crop.x, ingest.crop.y, ingest.crop.w, ingest.crop.h
        ),
        other => format!("{what} is {w}x{h}: {other}"),
    }
}

fn pipeline_message(
    what: &str,
    w: usize,
    h: usize,
    e: &PipelineError,
    ingest: &IngestParams,
) -> String {
    match e {
        PipelineError::Ingest(i) => ingest_message(what, w, h, i, ingest),
        other => format!("{what}: {other}"),
    }
}

struct Background {
    size: (usize, usize),
    frames: u64,
    hash: FrameHash,
}

enum BgEnd {
    Ok(Background),
    Stop(Status, String),
}

fn learn_background(
    pipe: &mut Preset,
    bg: &InputSpec,
    timeout: Option<Duration>,
    stop: &AtomicBool,
) -> BgEnd {
    let ingest = pipe.params().ingest;
    let dec = match Decoder::start(bg) {
        Ok(d) => d,
        Err(e) => return BgEnd::Stop(Status::Failed, format!("background: {e}")),
    };
    let mut hash = FrameHash::new();
    let mut size = None;
    let mut frames = 0u64;
    loop {
        match dec.recv(timeout, stop) {
            Next::Frame(f) => {
                let s = (f.width, f.height);
                if size.is_some_and(|s0| s0 != s) {
                    return BgEnd::Stop(
                        Status::Failed,
                        format!(
                            "background {}: frame {frames} is {}x{} but frame 0 is {}x{}",
                            bg.text,
                            s.0,
                            s.1,
                            size.map_or(0, |s: (usize, usize)| s.0),
                            size.map_or(0, |s: (usize, usize)| s.1)
                        ),
                    );
                }
                size = Some(s);
                hash.update(&f);
                if let Err(e) = pipe.learn_background(&f.frame()) {
                    let what = format!("frame {frames} of the background {}", bg.text);
                    return BgEnd::Stop(
                        Status::Failed,
                        pipeline_message(&what, s.0, s.1, &e, &ingest),
                    );
                }
                frames += 1;
            }
            Next::End => break,
            Next::Failed(e) => return BgEnd::Stop(Status::Failed, format!("background: {e}")),
            Next::Stalled => {
                return BgEnd::Stop(
                    Status::Stalled,
                    format!("background {}: no frame for {:?}", bg.text, timeout),
                )
            }
            Next::Stopped => {
                return BgEnd::Stop(
                    Status::Interrupted,
                    "interrupted while learning the background".into(),
                )
            }
        }
    }
    match size {
        Some(size) => BgEnd::Ok(Background { size, frames, hash }),
        None => BgEnd::Stop(
            Status::Failed,
            format!("background {} has no frames", bg.text),
        ),
    }
}

fn ms_per(d: Duration, n: u64) -> f64 {
    if n == 0 {
        0.0
    } else {
        d.as_secs_f64() * 1e3 / n as f64
    }
}

fn make_bar(progress: Progress, len: Option<u64>) -> Option<indicatif::ProgressBar> {
    if progress != Progress::Bar {
        return None;
    }
    let bar = match len {
        Some(n) => indicatif::ProgressBar::new(n),
        None => indicatif::ProgressBar::new_spinner(),
    };
    let style = if len.is_some() {
        "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} frames {fps} ETA {eta}"
    } else {
        "{spinner} [{elapsed_precise}] {pos} frames {fps}"
    };
    if let Ok(s) = indicatif::ProgressStyle::with_template(style) {
        bar.set_style(s.with_key(
            "fps",
            |st: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                let _ = write!(w, "{:.1} frames/s", st.per_sec());
            },
        ));
    }
    Some(bar)
}

/// Runs one clip. `Err` only when the output directory cannot be written; every other
/// problem is an [`Outcome`] whose summary is on disk.
pub fn run_job(job: &Job, stop: &AtomicBool) -> Result<Outcome, CliError> {
    std::fs::create_dir_all(&job.out)
        .map_err(|e| CliError(format!("cannot create {}: {e}", job.out.display())))?;
    let write_err =
        |e: std::io::Error| CliError(format!("cannot write in {}: {e}", job.out.display()));
    let mut csv = CsvOutputs::create(&job.out).map_err(write_err)?;
    let p = job.params;
    let mut summary = Summary {
        snowline_version: env!("CARGO_PKG_VERSION").into(),
        completed: false,
        stop_reason: "running".into(),
        input: job.input.text.clone(),
        input_path: job.input.absolute_path().map(|p| p.display().to_string()),
        input_kind: job.input.kind.name().into(),
        frame_hash: FrameHash::new().text(),
        background: job.background.as_ref().map(|b| b.text.clone()),
        background_path: job
            .background
            .as_ref()
            .and_then(|b| b.absolute_path())
            .map(|p| p.display().to_string()),
        frame_limit: job.frame_limit,
        seed: p.seed,
        config: config::to_json(&p),
        core_max_size: [Preset::MAX_WIDTH, Preset::MAX_HEIGHT],
        overlay: job.overlay.as_ref().map(|o| o.display().to_string()),
        ..Summary::default()
    };
    summary.write(&job.out).map_err(write_err)?;

    let finish = |mut summary: Summary, status: Status, message: Option<String>| {
        summary.completed = matches!(status, Status::Completed | Status::FrameLimit);
        summary.stop_reason = status.reason().into();
        summary.error = message.clone();
        summary
            .write(&job.out)
            .map_err(|e| CliError(format!("cannot write in {}: {e}", job.out.display())))?;
        Ok(Outcome {
            status,
            message,
            summary,
        })
    };

    let mut pipe = crate::state::boxed(Preset::new);
    if let Err(e) = pipe.set_params(p) {
        return finish(
            summary,
            Status::Failed,
            Some(format!("invalid configuration: {e}")),
        );
    }

    // 1. background
    let t_bg = Instant::now();
    let mut bg = None;
    if let Some(b) = &job.background {
        match learn_background(&mut pipe, b, job.stream_timeout, stop) {
            BgEnd::Ok(info) => {
                summary.background_frames = info.frames;
                summary.background_hash = Some(info.hash.text());
                bg = Some(info);
            }
            BgEnd::Stop(s, m) => return finish(summary, s, Some(m)),
        }
    }
    summary.time.background_s = t_bg.elapsed().as_secs_f64();

    // 2. the clip
    let mut dec = match Decoder::start(&job.input) {
        Ok(d) => d,
        Err(e) => return finish(summary, Status::Failed, Some(e.to_string())),
    };
    let mut overlay = match &job.overlay {
        Some(o) => match Overlay::start(o, 30, job.overlay_levels) {
            Ok(ov) => Some(ov),
            Err(m) => return finish(summary, Status::Failed, Some(m)),
        },
        None => None,
    };
    let bar = make_bar(
        job.progress,
        job.frame_limit
            .or(job.input.frame_count_hint())
            .map(|n| job.frame_limit.map_or(n, |l| l.min(n))),
    );
    let mut hash = FrameHash::new();
    let mut first: Option<(usize, usize)> = None;
    let (mut t_core, mut t_out) = (Duration::ZERO, Duration::ZERO);
    let mut frames = 0u64;
    let t0 = Instant::now();
    let mut last_summary = Instant::now();
    let mut last_line = Instant::now();
    let what = |k: u64| format!("frame {k} of {}", job.input.text);
    let end: (Status, Option<String>) = loop {
        if stop.load(Ordering::Relaxed) {
            break (Status::Interrupted, None);
        }
        if job.frame_limit.is_some_and(|l| frames >= l) {
            break (Status::FrameLimit, None);
        }
        let f = match dec.recv(job.stream_timeout, stop) {
            Next::Frame(f) => f,
            Next::End => break (Status::Completed, None),
            Next::Failed(e) => break (Status::Failed, Some(e.to_string())),
            Next::Stopped => break (Status::Interrupted, None),
            Next::Stalled => {
                break (
                    Status::Stalled,
                    Some(format!(
                        "{}: no frame for {:.1} s, the stream stalled (--stream-timeout); \
                         stopped after {frames} frames, whose results are complete",
                        job.input.text,
                        job.stream_timeout.map_or(0.0, |t| t.as_secs_f64())
                    )),
                )
            }
        };
        let (w, h) = (f.width, f.height);
        match first {
            None => {
                match p
                    .ingest
                    .output_size(w, h, Preset::MAX_WIDTH, Preset::MAX_HEIGHT)
                {
                    Ok((a, b)) => summary.working_size = Some([a, b]),
                    Err(e) => {
                        break (
                            Status::Failed,
                            Some(ingest_message(&what(0), w, h, &e, &p.ingest)),
                        )
                    }
                }
                if let Some(b) = &bg {
                    if b.size != (w, h) {
                        break (
                            Status::Failed,
                            Some(format!(
                                "the background {} is {}x{} but the clip {} is {w}x{h}: \
                                 use a background recorded with the same camera settings",
                                job.background.as_ref().map_or("", |b| b.text.as_str()),
                                b.size.0,
                                b.size.1,
                                job.input.text
                            )),
                        );
                    }
                }
                first = Some((w, h));
                summary.input_size = Some([w, h]);
            }
            Some(s0) if s0 != (w, h) => {
                break (
                    Status::Failed,
                    Some(format!(
                        "{} is {w}x{h} but frame 0 was {}x{}: the frame size changed mid-clip",
                        what(frames),
                        s0.0,
                        s0.1
                    )),
                )
            }
            Some(_) => {}
        }
        hash.update(&f);
        let t = Instant::now();
        let out = match pipe.step(&f.frame()) {
            Ok(o) => o,
            Err(e) => {
                break (
                    Status::Failed,
                    Some(pipeline_message(&what(frames), w, h, &e, &p.ingest)),
                )
            }
        };
        t_core += t.elapsed();
        let t = Instant::now();
        if let Err(e) = csv.write_frame(out, &p.ingest) {
            break (
                Status::Failed,
                Some(format!("cannot write in {}: {e}", job.out.display())),
            );
        }
        t_out += t.elapsed();
        if let Some(ov) = &overlay {
            let marks = Marks {
                tracks: out
                    .tracks
                    .iter()
                    .map(|t| {
                        (
                            t.id,
                            snowline_core::report::line_to_input(&t.line, &p.ingest),
                        )
                    })
                    .collect(),
                detections: out
                    .detections
                    .iter()
                    .map(|d| snowline_core::report::line_to_input(&d.line, &p.ingest))
                    .collect(),
            };
            if !ov.push(frames, f, marks) {
                // the writer stopped: its error comes out of finish()
                if let Some(ov) = overlay.take() {
                    let m = ov
                        .finish()
                        .err()
                        .unwrap_or_else(|| "overlay writer stopped".into());
                    break (Status::Failed, Some(m));
                }
            }
        }
        frames += 1;
        if let Some(b) = &bar {
            b.inc(1);
        }
        let elapsed = t0.elapsed().as_secs_f64();
        if job.progress == Progress::Lines && last_line.elapsed() >= Duration::from_secs(10) {
            last_line = Instant::now();
            eprintln!(
                "snowline: {}: {frames} frames, {:.1} frames/s",
                job.input.text,
                frames as f64 / elapsed.max(1e-9)
            );
        }
        if last_summary.elapsed() >= Duration::from_secs(1) {
            last_summary = Instant::now();
            fill(
                &mut summary,
                frames,
                &hash,
                &pipe,
                &csv,
                t0.elapsed(),
                t_core,
                t_out,
                dec.busy(),
            );
            // best effort while running; the final write reports errors
            let _ = summary.write(&job.out);
        }
    };
    let wall = t0.elapsed();
    dec.stop();
    let (mut status, mut message) = end;
    if let Some(ov) = overlay.take() {
        if let Err(m) = ov.finish() {
            if message.is_none() {
                status = Status::Failed;
                message = Some(m);
            }
        }
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    fill(
        &mut summary,
        frames,
        &hash,
        &pipe,
        &csv,
        wall,
        t_core,
        t_out,
        dec.busy(),
    );
    // An input that ended because ffmpeg was hit by the same Ctrl-C is an interrupt.
    if status == Status::Completed && stop.load(Ordering::Relaxed) {
        status = Status::Interrupted;
    }
    if job.progress != Progress::Quiet && frames > 0 {
        eprintln!(
            "snowline: {}: {frames} frames in {:.2} s ({:.1} frames/s, core {:.2} ms/frame){}; results in {}",
            job.input.text,
            wall.as_secs_f64(),
            summary.time.frames_per_second,
            summary.time.core_ms_per_frame,
            match status {
                Status::Interrupted => " - interrupted",
                Status::Stalled => " - stream stalled",
                Status::Failed => " - stopped by an error",
                _ => "",
            },
            job.out.display()
        );
    }
    finish(summary, status, message)
}

#[allow(clippy::too_many_arguments)]
fn fill(
    s: &mut Summary,
    frames: u64,
    hash: &FrameHash,
    pipe: &Preset,
    csv: &CsvOutputs,
    wall: Duration,
    core: Duration,
    out: Duration,
    decode: Duration,
) {
    s.frames = frames;
    s.frame_hash = hash.text();
    s.counters = CountersJson::from(pipe.totals());
    s.rows = RowsJson {
        tracks: csv.rows.0,
        detections: csv.rows.1,
        motion: csv.rows.2,
    };
    let bg = s.time.background_s;
    s.time = TimeJson {
        wall_s: wall.as_secs_f64(),
        frames_per_second: if wall.is_zero() {
            0.0
        } else {
            frames as f64 / wall.as_secs_f64()
        },
        wall_ms_per_frame: ms_per(wall, frames),
        core_ms_per_frame: ms_per(core, frames),
        decode_ms_per_frame: ms_per(decode, frames),
        output_ms_per_frame: ms_per(out, frames),
        background_s: bg,
    };
}

/// Parameters from `--config`, `--set` and the dedicated flags, validated.
pub fn params_from(args: &RunArgs) -> Result<Params, CliError> {
    let mut p = config::build(args.config.as_deref(), &args.set)?;
    let flag = |p: &mut Params, section: &str, field: &str, v: f64, name: &str| {
        config::set_field(p, section, field, v).map_err(|e| CliError(format!("{name}: {e}")))
    };
    if let Some(c) = args.crop {
        for (f, v) in [
            ("crop_x", c.x),
            ("crop_y", c.y),
            ("crop_w", c.w),
            ("crop_h", c.h),
        ] {
            flag(&mut p, "ingest", f, v as f64, "--crop")?;
        }
    }
    if args.deinterlace {
        flag(&mut p, "ingest", "deinterlace", 1.0, "--deinterlace")?;
    }
    if let Some(n) = args.downscale {
        flag(&mut p, "ingest", "downscale", n as f64, "--downscale")?;
    }
    if let Some(s) = args.seed {
        p.seed = s;
    }
    config::validate(&p)?;
    Ok(p)
}

/// The clips named by INPUT arguments, and whether they form a batch.
pub fn expand_inputs(inputs: &[String]) -> Result<(Vec<InputSpec>, bool), CliError> {
    let mut specs = Vec::new();
    for i in inputs {
        specs.push(InputSpec::parse(i)?);
    }
    if let [one] = specs.as_slice() {
        if one.kind == InputKind::ImageDir {
            let dir = Path::new(&one.text);
            let images = crate::input::list_images(dir)?;
            if images.is_empty() {
                let clips = crate::input::list_clips(dir);
                if clips.is_empty() {
                    return Err(InputError::EmptyDir {
                        path: one.text.clone(),
                    }
                    .into());
                }
                let mut v = Vec::new();
                for c in clips {
                    v.push(InputSpec::parse(&c.display().to_string())?);
                }
                return Ok((v, true));
            }
        }
        return Ok((specs, false));
    }
    if specs.iter().any(|s| s.kind == InputKind::Stdin) {
        return Err(CliError(
            "`-` (stdin) cannot be part of a batch: run it on its own".into(),
        ));
    }
    Ok((specs, true))
}

/// A folder name for a clip in a batch: its file stem or directory name, made unique.
pub fn clip_names(specs: &[InputSpec]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for s in specs {
        let p = Path::new(&s.text);
        let base = match s.kind {
            InputKind::FfmpegStream => s.text.replace(|c: char| !c.is_ascii_alphanumeric(), "_"),
            InputKind::ImageDir => p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| "clip".into()),
            _ => p
                .file_stem()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| "clip".into()),
        };
        let mut name = base.clone();
        let mut k = 2;
        while names.contains(&name) {
            name = format!("{base}-{k}");
            k += 1;
        }
        names.push(name);
    }
    names
}

/// Stream timeout for `spec`: `--stream-timeout` if given (0 = none), else the default
/// for live inputs.
pub fn stream_timeout(arg: Option<f64>, spec: &InputSpec) -> Result<Option<Duration>, CliError> {
    match arg {
        Some(s) if !(s.is_finite() && s >= 0.0) => Err(CliError(format!(
            "--stream-timeout {s}: give a number of seconds >= 0"
        ))),
        Some(0.0) => Ok(None),
        Some(s) => Ok(Some(Duration::from_secs_f64(s))),
        None if spec.kind.is_stream() => {
            Ok(Some(Duration::from_secs_f64(DEFAULT_STREAM_TIMEOUT_S)))
        }
        None => Ok(None),
    }
}

/// Prints the message of an outcome that did not complete, and returns its exit code.
pub fn report(o: &Outcome) -> i32 {
    match (o.status, &o.message) {
        (Status::Interrupted, _) => eprintln!(
            "snowline: interrupted after {} frames; results up to that frame are complete \
             (summary.json says \"completed\": false)",
            o.summary.frames
        ),
        (_, Some(m)) => eprintln!("snowline: {m}"),
        _ => {}
    }
    o.status.exit_code()
}

/// Runs `snowline run`.
pub fn main(args: RunArgs) -> CliResult {
    let stop = stop_flag();
    let params = params_from(&args)?;
    let (specs, batch) = expand_inputs(&args.inputs)?;
    let background = match &args.background {
        Some(b) => Some(InputSpec::parse(b).map_err(|e| CliError(format!("background: {e}")))?),
        None => None,
    };
    if let Some(n) = args.frames.filter(|&n| n == 0) {
        return Err(CliError(format!("--frames {n}: give at least 1")));
    }
    let mut jobs = Vec::new();
    let names = clip_names(&specs);
    for (spec, name) in specs.into_iter().zip(&names) {
        let (out, overlay) = if batch {
            let out = args.out.join(name);
            let overlay = args.overlay.as_ref().map(|o| {
                if crate::overlay::is_video_path(o) {
                    let ext = o
                        .extension()
                        .map_or("mp4".into(), |e| e.to_string_lossy().into_owned());
                    out.join(format!("overlay.{ext}"))
                } else {
                    o.join(name)
                }
            });
            (out, overlay)
        } else {
            (args.out.clone(), args.overlay.clone())
        };
        jobs.push(Job {
            stream_timeout: stream_timeout(args.stream_timeout, &spec)?,
            input: spec,
            background: background.clone(),
            out,
            params,
            overlay,
            overlay_levels: if args.overlay_stretch {
                Levels::Stretch
            } else {
                Levels::AsIs
            },
            frame_limit: args.frames,
            progress: if batch {
                Progress::Quiet
            } else {
                Progress::auto(args.quiet)
            },
        });
    }
    if !batch {
        let o = run_job(&jobs[0], &stop)?;
        return Ok(report(&o));
    }
    let threads = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| CliError(format!("cannot start {threads} worker threads: {e}")))?;
    let quiet = args.quiet;
    let results: Vec<Result<Outcome, CliError>> = pool.install(|| {
        jobs.par_iter()
            .map(|j| {
                let r = run_job(j, &stop);
                if !quiet {
                    match &r {
                        Ok(o) => eprintln!(
                            "snowline: {} -> {}: {} frames, {}{}",
                            j.input.text,
                            j.out.display(),
                            o.summary.frames,
                            o.status.reason(),
                            o.message
                                .as_ref()
                                .map_or(String::new(), |m| format!(": {m}"))
                        ),
                        Err(e) => eprintln!("snowline: {}: {}", j.input.text, e.0),
                    }
                }
                r
            })
            .collect()
    });
    let mut code = 0;
    let mut failed = 0;
    for r in &results {
        let c = match r {
            Ok(o) => o.status.exit_code(),
            Err(_) => 1,
        };
        if c != 0 {
            failed += 1;
        }
        code = match (code, c) {
            (EXIT_INTERRUPTED, _) | (_, EXIT_INTERRUPTED) => EXIT_INTERRUPTED,
            (0, c) => c,
            (c, _) => c,
        };
    }
    if !quiet {
        eprintln!(
            "snowline: batch of {} clips, {} not completed; results in {}",
            results.len(),
            failed,
            args.out.display()
        );
    }
    Ok(code)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn advice_for_ntsc_frames_offers_deinterlace_downscale_and_crop() {
        let a = fit_advice(720, 480, &IngestParams::DEFAULT);
        assert!(a.contains("--deinterlace (-> 360x240"), "{a}");
        assert!(a.contains("--downscale 2 (-> 360x240)"), "{a}");
        assert!(a.contains("--crop 168,96,384,288"), "{a}");
        // every suggestion really fits
        let p = IngestParams {
            crop: Rect {
                x: 168,
                y: 96,
                w: 384,
                h: 288,
            },
            ..IngestParams::DEFAULT
        };
        assert!(p
            .output_size(720, 480, Preset::MAX_WIDTH, Preset::MAX_HEIGHT)
            .is_ok());
    }

    #[test]
    fn advice_for_hd_needs_more_downscale() {
        let a = fit_advice(1920, 1080, &IngestParams::DEFAULT);
        assert!(a.contains("--downscale 5 (-> 384x216)"), "{a}");
        assert!(a.contains("--deinterlace --downscale 3"), "{a}");
    }

    #[test]
    fn crop_parser_wants_four_numbers() {
        assert_eq!(
            parse_crop("1, 2,3,4"),
            Ok(Rect {
                x: 1,
                y: 2,
                w: 3,
                h: 4
            })
        );
        assert!(parse_crop("1,2,3").is_err());
        assert!(parse_crop("1,2,0,4").is_err());
        assert!(parse_crop("a,b,c,d").is_err());
    }

    #[test]
    fn batch_names_are_unique() {
        let specs = vec![
            InputSpec {
                text: "a/clip.mp4".into(),
                kind: InputKind::FfmpegFile,
            },
            InputSpec {
                text: "b/clip.y4m".into(),
                kind: InputKind::Y4mFile,
            },
            InputSpec {
                text: "frames".into(),
                kind: InputKind::ImageDir,
            },
        ];
        assert_eq!(clip_names(&specs), vec!["clip", "clip-2", "frames"]);
    }
}
