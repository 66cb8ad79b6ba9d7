//! `snowline sweep`: runs the pipeline over a parameter's values × seeds and draws the
//! performance curve (thesis §4.4.3, figures 1.6, 4.6, 4.8, 4.10).
//!
//! Each (value, seed) job replays the whole clip through its own pipeline state
//! (after learning the background clip, if given) and scores both the detector's lines
//! and the tracker's with [`crate::eval`]. Jobs run in parallel across cores (rayon).
//! Per value and system the rates are averaged over seeds with a 95% interval
//! (Student t, half-width t₀.₉₇₅,ₖ₋₁ · s / √k). The equal-error point is interpolated
//! linearly between the two consecutive values whose FP − FN changes sign
//! ([`equal_error`]).
//!
//! Outputs in `--out DIR`: `curve.csv` (`param,value,system,seeds,fp_rate,fp_ci95,
//! fn_rate,fn_ci95,precision,recall,f1,mota`), `runs.csv` (one row per job and system),
//! `summary.json` (the curve and the equal-error points), `curve.png`/`.svg` and
//! `over_time.png`/`.svg` (mean FP and FN per annotated frame for chosen values).

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::Serialize;
use snowline_core::ingest::Frame;
use snowline_core::Params;

use crate::cli::{CliError, CliResult};
use crate::eval::{self, FrameScore, LinesKind, Score, SystemLine, SystemLines, Truth};
use crate::plot::{self, Curve, CurvePoint};

/// The pipeline used for in-process replays.
pub type Pipe = snowline_core::Sd;

/// Builds a boxed pipeline state.
pub fn new_pipe() -> Box<Pipe> {
    crate::state::boxed(Pipe::new)
}

/// A clip in memory: gray frames of one size.
#[derive(Debug, Clone, Default)]
pub struct Frames {
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
    /// Row-major gray frames.
    pub frames: Vec<Vec<u8>>,
}

/// What one replay produced: the detector's and the tracker's lines per frame.
#[derive(Debug, Clone)]
pub struct Replay {
    /// Detections.
    pub detections: SystemLines,
    /// Tracks.
    pub tracks: SystemLines,
}

/// Replays `clip` through `pipe` with `params` (background learned from `background`
/// first when given). Lines are in the working frame's pixels (no crop or scaling is
/// applied by the default ingest).
pub fn replay(
    pipe: &mut Pipe,
    params: &Params,
    clip: &Frames,
    background: Option<&Frames>,
) -> Result<Replay, String> {
    pipe.set_params(*params).map_err(|e| e.to_string())?;
    pipe.reset();
    pipe.reset_background();
    if let Some(bg) = background {
        for (k, f) in bg.frames.iter().enumerate() {
            pipe.learn_background(&Frame::gray(f, bg.width, bg.height))
                .map_err(|e| format!("background frame {k}: {e}"))?;
        }
    }
    let mut detections = SystemLines::empty(LinesKind::Detections);
    let mut tracks = SystemLines::empty(LinesKind::Tracks);
    for (k, f) in clip.frames.iter().enumerate() {
        let out = pipe
            .step(&Frame::gray(f, clip.width, clip.height))
            .map_err(|e| format!("frame {k}: {e}"))?;
        let k = k as u64;
        let d: Vec<SystemLine> = out
            .detections
            .iter()
            .map(|d| SystemLine {
                line: d.line,
                track_id: None,
                strength: d.strength,
            })
            .collect();
        let t: Vec<SystemLine> = out
            .tracks
            .iter()
            .map(|t| SystemLine {
                line: t.line,
                track_id: Some(t.id as u64),
                strength: t.strength,
            })
            .collect();
        detections.frames.insert(k, d);
        tracks.frames.insert(k, t);
    }
    Ok(Replay { detections, tracks })
}

/// The two systems scored.
pub const SYSTEMS: [&str; 2] = ["detector", "tracker"];

/// A crossing of the FP and FN curves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EqualError {
    /// The parameter value at the crossing (interpolated).
    pub value: f64,
    /// The error rate there (FP = FN).
    pub rate: f64,
}

/// Interpolates the equal-error point of a curve given as `(value, fp, fn)` in sweep
/// order: the first pair of consecutive points where FP − FN changes sign (or is
/// zero), linearly in between. `None` when FP − FN keeps one sign.
///
/// ```
/// use snowline::sweep::equal_error;
/// // FP falls 0.4 → 0.0, FN rises 0.0 → 0.4: they cross at value 0.5, rate 0.2
/// let e = equal_error(&[(0.0, 0.4, 0.0), (1.0, 0.0, 0.4)]).unwrap();
/// assert!((e.value - 0.5).abs() < 1e-12 && (e.rate - 0.2).abs() < 1e-12);
/// ```
pub fn equal_error(curve: &[(f64, f64, f64)]) -> Option<EqualError> {
    for w in curve.windows(2) {
        let (v0, fp0, fn0) = w[0];
        let (v1, fp1, fn1) = w[1];
        let (d0, d1) = (fp0 - fn0, fp1 - fn1);
        if d0 == 0.0 {
            return Some(EqualError {
                value: v0,
                rate: fp0,
            });
        }
        if d0.signum() != d1.signum() {
            let t = d0 / (d0 - d1);
            return Some(EqualError {
                value: v0 + t * (v1 - v0),
                rate: fp0 + t * (fp1 - fp0),
            });
        }
    }
    curve.last().filter(|l| l.1 == l.2).map(|l| EqualError {
        value: l.0,
        rate: l.1,
    })
}

/// Two-sided 97.5% quantile of Student's t with `df` degrees of freedom.
fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        d => T.get(d - 1).copied().unwrap_or(1.96),
    }
}

/// Mean and 95% interval half-width of `xs` (half-width 0 for one sample).
pub fn mean_ci(xs: &[f64]) -> (f64, f64) {
    let n = xs.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    if xs.iter().all(|x| *x == xs[0]) {
        // exactly: no rounding noise in the mean or the interval
        return (xs[0], 0.0);
    }
    let m = xs.iter().sum::<f64>() / n as f64;
    let var = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
    (m, t975(n - 1) * var.sqrt() / (n as f64).sqrt())
}

/// One row of `curve.csv`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CurveRow {
    /// Swept value.
    pub value: f64,
    /// `detector` or `tracker`.
    pub system: &'static str,
    /// Seeds averaged.
    pub seeds: usize,
    /// Mean FP / truth.
    pub fp_rate: f64,
    /// 95% half-width.
    pub fp_ci95: f64,
    /// Mean FN / truth.
    pub fn_rate: f64,
    /// 95% half-width.
    pub fn_ci95: f64,
    /// Mean precision.
    pub precision: f64,
    /// Mean recall.
    pub recall: f64,
    /// Mean F1.
    pub f1: f64,
    /// Mean MOTA-like score.
    pub mota: f64,
}

/// One (value, seed) job's scores.
#[derive(Debug, Clone)]
pub struct JobResult {
    /// Value.
    pub value: f64,
    /// Seed.
    pub seed: u64,
    /// Detector score.
    pub detector: Score,
    /// Tracker score.
    pub tracker: Score,
}

/// A whole sweep's results.
#[derive(Debug, Clone)]
pub struct SweepResult {
    /// `section.field` swept.
    pub param: String,
    /// Values in order.
    pub values: Vec<f64>,
    /// Every job.
    pub jobs: Vec<JobResult>,
    /// Aggregated rows, per value detector then tracker.
    pub curve: Vec<CurveRow>,
    /// Equal-error points per system (`None` where the curve does not cross).
    pub equal_error: [(&'static str, Option<EqualError>); 2],
}

fn nz(x: Option<f64>) -> f64 {
    x.unwrap_or(f64::NAN)
}

/// Everything a sweep needs.
pub struct SweepInput<'a> {
    /// The clip.
    pub clip: &'a Frames,
    /// The background clip.
    pub background: Option<&'a Frames>,
    /// The truth.
    pub truth: &'a Truth,
    /// Base parameters.
    pub base: Params,
    /// Matching threshold.
    pub tau: f32,
}

/// Runs `param` (`section.field`) over `values` × `seeds`, in parallel.
pub fn sweep(
    input: &SweepInput<'_>,
    param: &str,
    values: &[f64],
    seeds: &[u64],
) -> Result<SweepResult, String> {
    let (section, field) = param
        .split_once('.')
        .ok_or_else(|| format!("--param `{param}`: expected section.field=v1,v2,..."))?;
    let mut jobs = Vec::new();
    for &v in values {
        let mut p = input.base;
        p.set(section, field, v)
            .map_err(|e| format!("{param} = {v}: {e}"))?;
        for &s in seeds {
            jobs.push((v, s, Params { seed: s, ..p }));
        }
    }
    let results: Vec<Result<JobResult, String>> = jobs
        .par_iter()
        .map_init(new_pipe, |pipe, (v, s, p)| {
            let r = replay(pipe, p, input.clip, input.background)?;
            Ok(JobResult {
                value: *v,
                seed: *s,
                detector: eval::score(&r.detections, input.truth, input.tau),
                tracker: eval::score(&r.tracks, input.truth, input.tau),
            })
        })
        .collect();
    let jobs: Vec<JobResult> = results.into_iter().collect::<Result<_, _>>()?;
    let mut curve = Vec::new();
    for &v in values {
        for sys in SYSTEMS {
            let sc: Vec<&Score> = jobs
                .iter()
                .filter(|j| j.value == v)
                .map(|j| {
                    if sys == "detector" {
                        &j.detector
                    } else {
                        &j.tracker
                    }
                })
                .collect();
            let col = |f: fn(&Score) -> Option<f64>| -> Vec<f64> {
                sc.iter().map(|s| nz(f(s))).collect()
            };
            let (fp, fpc) = mean_ci(&col(|s| s.fp_rate));
            let (fnr, fnc) = mean_ci(&col(|s| s.fn_rate));
            curve.push(CurveRow {
                value: v,
                system: sys,
                seeds: sc.len(),
                fp_rate: fp,
                fp_ci95: fpc,
                fn_rate: fnr,
                fn_ci95: fnc,
                precision: mean_ci(&col(|s| s.precision)).0,
                recall: mean_ci(&col(|s| s.recall)).0,
                f1: mean_ci(&col(|s| s.f1)).0,
                mota: mean_ci(&col(|s| s.track.mota)).0,
            });
        }
    }
    let ee = |sys: &str| {
        let pts: Vec<(f64, f64, f64)> = curve
            .iter()
            .filter(|r| r.system == sys)
            .map(|r| (r.value, r.fp_rate, r.fn_rate))
            .collect();
        equal_error(&pts)
    };
    Ok(SweepResult {
        param: param.to_string(),
        values: values.to_vec(),
        jobs,
        equal_error: [("detector", ee("detector")), ("tracker", ee("tracker"))],
        curve,
    })
}

/// `curve.csv` text.
pub fn curve_csv(r: &SweepResult) -> String {
    let mut s = String::from(
        "param,value,system,seeds,fp_rate,fp_ci95,fn_rate,fn_ci95,precision,recall,f1,mota\n",
    );
    for c in &r.curve {
        s.push_str(&format!(
            "{},{},{},{},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5}\n",
            r.param,
            c.value,
            c.system,
            c.seeds,
            c.fp_rate,
            c.fp_ci95,
            c.fn_rate,
            c.fn_ci95,
            c.precision,
            c.recall,
            c.f1,
            c.mota
        ));
    }
    s
}

/// `runs.csv` text: one row per job and system.
pub fn runs_csv(r: &SweepResult) -> String {
    let mut s = String::from("param,value,seed,system,truth,tp,fp,fn,fp_rate,fn_rate,mota\n");
    for j in &r.jobs {
        for (sys, sc) in [("detector", &j.detector), ("tracker", &j.tracker)] {
            s.push_str(&format!(
                "{},{},{},{},{},{},{},{},{:.5},{:.5},{:.5}\n",
                r.param,
                j.value,
                j.seed,
                sys,
                sc.truth,
                sc.tp,
                sc.fp,
                sc.fn_,
                nz(sc.fp_rate),
                nz(sc.fn_rate),
                nz(sc.track.mota)
            ));
        }
    }
    s
}

/// Formats a swept value for a label.
pub fn fmt_value(v: f64) -> String {
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// The plot curves of a sweep (detector, tracker).
pub fn plot_curves(r: &SweepResult) -> Vec<Curve> {
    SYSTEMS
        .iter()
        .zip(&r.equal_error)
        .map(|(sys, (_, ee))| Curve {
            name: sys.to_string(),
            points: r
                .curve
                .iter()
                .filter(|c| c.system == *sys)
                .map(|c| CurvePoint {
                    label: fmt_value(c.value),
                    fp: c.fp_rate,
                    fn_: c.fn_rate,
                    fp_ci: c.fp_ci95,
                    fn_ci: c.fn_ci95,
                })
                .collect(),
            equal_error: ee.map(|e| e.rate),
        })
        .collect()
}

/// Mean per-frame counts over the seeds of `value` for `system`.
pub fn mean_per_frame(r: &SweepResult, value: f64, system: &str) -> Vec<FrameScore> {
    let runs: Vec<&Score> = r
        .jobs
        .iter()
        .filter(|j| j.value == value)
        .map(|j| {
            if system == "detector" {
                &j.detector
            } else {
                &j.tracker
            }
        })
        .collect();
    let Some(first) = runs.first() else {
        return Vec::new();
    };
    let n = runs.len() as f64;
    (0..first.per_frame.len())
        .map(|k| {
            let avg = |f: fn(&FrameScore) -> u64| {
                (runs
                    .iter()
                    .filter_map(|s| s.per_frame.get(k))
                    .map(|x| f(x) as f64)
                    .sum::<f64>()
                    / n)
                    .round() as u64
            };
            FrameScore {
                frame: first.per_frame[k].frame,
                truth: first.per_frame[k].truth,
                system: avg(|x| x.system),
                tp: avg(|x| x.tp),
                fp: avg(|x| x.fp),
                fn_: avg(|x| x.fn_),
            }
        })
        .collect()
}

/// Writes every output of a sweep into `dir`; `time_values` picks the values of the
/// over-time plot (default: first, middle, last).
pub fn write_outputs(r: &SweepResult, dir: &Path, time_values: &[f64]) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("creating {}: {e}", dir.display()))?;
    let put = |name: &str, text: String| {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| format!("writing {}: {e}", p.display()))
    };
    put("curve.csv", curve_csv(r))?;
    put("runs.csv", runs_csv(r))?;
    let summary = serde_json::json!({
        "param": r.param,
        "values": r.values,
        "seeds": r.jobs.iter().filter(|j| Some(&j.value) == r.values.first()).count(),
        "curve": r.curve,
        "equal_error": {
            "detector": r.equal_error[0].1,
            "tracker": r.equal_error[1].1,
        },
    });
    put(
        "summary.json",
        serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())? + "\n",
    )?;
    let curves = plot_curves(r);
    let picks: Vec<f64> = if time_values.is_empty() {
        let v = &r.values;
        let mut p = vec![v[0], v[v.len() / 2], v[v.len() - 1]];
        p.dedup();
        p
    } else {
        time_values.to_vec()
    };
    let series: Vec<(String, Vec<FrameScore>)> = picks
        .iter()
        .map(|&v| {
            (
                format!("tracker {} = {}", r.param, fmt_value(v)),
                mean_per_frame(r, v, "tracker"),
            )
        })
        .collect();
    let refs: Vec<(&str, &[FrameScore])> = series
        .iter()
        .map(|(n, s)| (n.as_str(), s.as_slice()))
        .collect();
    for ext in ["png", "svg"] {
        plot::performance_curve(&dir.join(format!("curve.{ext}")), &r.param, &curves)?;
        plot::errors_over_time(
            &dir.join(format!("over_time.{ext}")),
            &format!("mean errors over seeds, {}", r.param),
            &refs,
        )?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------
// Reading clips

/// Reads a clip: a directory of images (sorted by name) or a `.y4m` file (mono or
/// the Y plane of 4:2:0).
pub fn read_frames(path: &Path) -> Result<Frames, String> {
    if path.is_dir() {
        let mut names: Vec<PathBuf> = std::fs::read_dir(path)
            .map_err(|e| format!("{}: {e}", path.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().and_then(|x| x.to_str()).is_some_and(|x| {
                    matches!(
                        x.to_ascii_lowercase().as_str(),
                        "png" | "jpg" | "jpeg" | "pgm" | "tif" | "tiff" | "bmp"
                    )
                })
            })
            .collect();
        names.sort();
        let mut out = Frames::default();
        for p in &names {
            let img = image::open(p)
                .map_err(|e| format!("{}: {e}", p.display()))?
                .to_luma8();
            let (w, h) = (img.width() as usize, img.height() as usize);
            if out.frames.is_empty() {
                (out.width, out.height) = (w, h);
            } else if (w, h) != (out.width, out.height) {
                return Err(format!(
                    "{} is {w}x{h}, the clip is {}x{}",
                    p.display(),
                    out.width,
                    out.height
                ));
            }
            out.frames.push(img.into_raw());
        }
        if out.frames.is_empty() {
            return Err(format!("{}: no image files", path.display()));
        }
        return Ok(out);
    }
    let data = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    parse_y4m(&data).map_err(|e| format!("{}: {e}", path.display()))
}

/// Parses a Y4M stream (mono, or keeps the Y plane of 4:2:0 / 4:4:4).
pub fn parse_y4m(data: &[u8]) -> Result<Frames, String> {
    let nl = data
        .iter()
        .position(|&b| b == b'\n')
        .ok_or("no Y4M header line")?;
    let header = std::str::from_utf8(&data[..nl]).map_err(|_| "Y4M header is not text")?;
    let mut it = header.split(' ');
    if it.next() != Some("YUV4MPEG2") {
        return Err("not a YUV4MPEG2 stream".into());
    }
    let (mut w, mut h, mut chroma) = (0usize, 0usize, "420");
    for tok in it {
        match tok.split_at_checked(1) {
            Some(("W", v)) => w = v.parse().map_err(|_| format!("bad width `{v}`"))?,
            Some(("H", v)) => h = v.parse().map_err(|_| format!("bad height `{v}`"))?,
            Some(("C", v)) => chroma = v,
            _ => {}
        }
    }
    if w == 0 || h == 0 {
        return Err("Y4M header lacks W or H".into());
    }
    let luma = w * h;
    let frame_len = if chroma.starts_with("mono") {
        luma
    } else if chroma.starts_with("444") {
        3 * luma
    } else if chroma.starts_with("422") {
        luma + 2 * (w.div_ceil(2) * h)
    } else {
        luma + 2 * (w.div_ceil(2) * h.div_ceil(2))
    };
    let mut out = Frames {
        width: w,
        height: h,
        frames: Vec::new(),
    };
    let mut pos = nl + 1;
    while pos < data.len() {
        let l = data[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .ok_or("truncated FRAME header")?;
        if !data[pos..].starts_with(b"FRAME") {
            return Err(format!("expected FRAME at byte {pos}"));
        }
        pos += l + 1;
        let f = data
            .get(pos..pos + frame_len)
            .ok_or_else(|| format!("frame {} is truncated", out.frames.len()))?;
        out.frames.push(f[..luma].to_vec());
        pos += frame_len;
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------
// Command line

/// Arguments of `snowline sweep`.
#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// The clip: a directory of images or a .y4m file.
    pub input: PathBuf,
    /// Background clip (directory or .y4m); without it subtraction is off.
    #[arg(long)]
    pub background: Option<PathBuf>,
    /// Ground truth CSV.
    #[arg(long)]
    pub truth: PathBuf,
    /// The parameter and its values: `section.field=v1,v2,...`
    /// (e.g. `detect.gamma_detect=0.01,0.02,0.03`).
    #[arg(long)]
    pub param: String,
    /// Seeds per value (seeds 0..K).
    #[arg(long, default_value_t = 5)]
    pub seeds: u64,
    /// Other parameters held fixed: `section.field=value`, repeatable.
    #[arg(long = "set")]
    pub set: Vec<String>,
    /// Matching threshold τ (default 3.0 px scaled with the clip's width from 340).
    #[arg(long)]
    pub tau: Option<f32>,
    /// Values to show in the over-time plot (default first, middle, last).
    #[arg(long, value_delimiter = ',')]
    pub time_values: Vec<f64>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
}

/// Parses `section.field=value` settings onto `p`.
pub fn apply_sets(p: &mut Params, sets: &[String]) -> Result<(), String> {
    for s in sets {
        let (k, v) = s
            .split_once('=')
            .ok_or_else(|| format!("--set `{s}`: expected section.field=value"))?;
        let (sec, field) = k
            .split_once('.')
            .ok_or_else(|| format!("--set `{s}`: expected section.field=value"))?;
        let v: f64 = v
            .trim()
            .parse()
            .map_err(|_| format!("--set `{s}`: `{v}` is not a number"))?;
        p.set(sec.trim(), field.trim(), v)
            .map_err(|e| format!("--set `{s}`: {e}"))?;
    }
    Ok(())
}

/// Runs `snowline sweep`.
pub fn main(args: SweepArgs) -> CliResult {
    let (name, vals) = args.param.split_once('=').ok_or_else(|| {
        CliError(format!(
            "--param `{}`: expected section.field=v1,v2,...",
            args.param
        ))
    })?;
    let values: Vec<f64> = vals
        .split(',')
        .map(|v| v.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| CliError(format!("--param `{}`: values must be numbers", args.param)))?;
    if values.is_empty() || args.seeds == 0 {
        return Err(CliError("need at least one value and one seed".into()));
    }
    let clip = read_frames(&args.input).map_err(CliError)?;
    let background = match &args.background {
        Some(b) => Some(read_frames(b).map_err(CliError)?),
        None => None,
    };
    let truth = eval::read_truth(&args.truth)?;
    let mut base = Params::DEFAULT;
    apply_sets(&mut base, &args.set).map_err(CliError)?;
    let tau = args
        .tau
        .unwrap_or_else(|| eval::tau_for_width(clip.width as u32));
    let seeds: Vec<u64> = (0..args.seeds).collect();
    let input = SweepInput {
        clip: &clip,
        background: background.as_ref(),
        truth: &truth,
        base,
        tau,
    };
    eprintln!(
        "snowline sweep: {} = {:?} × {} seeds on {} frames ({} jobs, {} threads)",
        name,
        values,
        args.seeds,
        clip.frames.len(),
        values.len() * seeds.len(),
        rayon::current_num_threads()
    );
    let r = sweep(&input, name, &values, &seeds).map_err(CliError)?;
    write_outputs(&r, &args.out, &args.time_values).map_err(CliError)?;
    for (sys, e) in &r.equal_error {
        match e {
            Some(e) => eprintln!(
                "  {sys}: equal error rate {:.3} at {name} = {:.4}",
                e.rate, e.value
            ),
            None => eprintln!("  {sys}: FP and FN do not cross over these values"),
        }
    }
    // a closed stdout (`snowline sweep … | head`) is not an error
    crate::run::print_stdout(&curve_csv(&r))?;
    Ok(0)
}

// ---------------------------------------------------------------------------------
// The results report

/// Arguments of `snowline report`.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// The Markdown report to write; plots and CSVs go to a folder beside it named
    /// after it (`docs/results.md` → `docs/results/`).
    #[arg(long, default_value = "docs/results.md")]
    pub out: PathBuf,
    /// Seeds per setting (the thesis ran 15).
    #[arg(long, default_value_t = 15)]
    pub seeds: u64,
    /// Frames per synthetic clip.
    #[arg(long, default_value_t = 300)]
    pub frames: usize,
    /// Seed of the synthetic clips.
    #[arg(long, default_value_t = 1)]
    pub clip_seed: u64,
}

/// The sweeps of thesis Table 4.1.
pub const TABLE_4_1: [(&str, &str, &[f64]); 3] = [
    ("time", "median.t", &[1.0, 3.0, 5.0]),
    (
        "detection",
        "detect.gamma_detect",
        &[0.01, 0.015, 0.02, 0.025, 0.03, 0.06],
    ),
    (
        "tracking",
        "track.gamma_track",
        &[0.25, 0.325, 0.4, 0.475, 0.55, 0.7],
    ),
];

/// A sweep beyond the thesis's: the detector's shortest segment, the setting that
/// trades false negatives (short truth pieces missed) against false positives (snow
/// and texture fragments) most directly, so the curves can cross and give an equal
/// error rate where Table 4.1's thresholds barely move them.
pub const LENGTH_SWEEP: (&str, &str, &[f64]) = (
    "length",
    "detect.min_length",
    &[2.0, 3.0, 4.0, 6.0, 10.0, 14.0, 20.0, 30.0, 40.0],
);

/// A sweep beyond the thesis's: Canny's smoothing σ (the thesis's 3 is the default).
/// At 340x185 a thin cable's two edges and a bar's far end blur together at σ = 3;
/// the sweep shows what a smaller σ buys in misses and costs in snow.
pub const SMOOTHING_SWEEP: (&str, &str, &[f64]) =
    ("smoothing", "detect.sigma", &[1.5, 2.0, 2.5, 3.0, 4.0]);

struct Synthesised {
    clip: Frames,
    background: Frames,
    truth: Truth,
}

impl Synthesised {
    /// The clip with its background and truth at the default parameters.
    fn input(&self) -> SweepInput<'_> {
        SweepInput {
            clip: &self.clip,
            background: Some(&self.background),
            truth: &self.truth,
            base: Params::DEFAULT,
            tau: eval::tau_for_width(self.clip.width as u32),
        }
    }
}

fn synthesise(
    name: crate::synth::ScenarioName,
    frames: usize,
    seed: u64,
) -> Result<Synthesised, String> {
    let p = crate::synth::SynthParams {
        frames,
        seed,
        ..crate::synth::SynthParams::scenario(name)
    };
    let c = crate::synth::generate(&p)?;
    let truth = eval::parse_truth(&crate::synth::truth_csv(&c), Path::new("truth.csv"))
        .map_err(|e| e.to_string())?;
    Ok(Synthesised {
        clip: Frames {
            width: c.width,
            height: c.height,
            frames: c.frames,
        },
        background: Frames {
            width: c.width,
            height: c.height,
            frames: c.background,
        },
        truth,
    })
}

fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:.1}%", 100.0 * x)
    } else {
        "–".into()
    }
}

fn pct_ci(m: f64, h: f64) -> String {
    if h > 0.0 {
        format!("{} ± {:.1}", pct(m), 100.0 * h)
    } else {
        pct(m)
    }
}

/// Runs `snowline report`: every scenario at default settings (detector alone and full
/// system) and the three sweeps of thesis Table 4.1 on `inspection`, written as a
/// Markdown report with plots.
pub fn report_main(args: ReportArgs) -> CliResult {
    let dir = args.out.with_extension("");
    std::fs::create_dir_all(&dir).map_err(|e| CliError(format!("{}: {e}", dir.display())))?;
    let rel = dir
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let seeds: Vec<u64> = (0..args.seeds.max(1)).collect();
    let t0 = std::time::Instant::now();
    let mut md = String::new();
    md.push_str("# snowline results on synthetic scenarios\n\n");
    md.push_str(&format!(
        "Generated by `snowline report --out {} --seeds {} --frames {} --clip-seed {}` \
         on the code of the commit that added this file; rerun it after a change to refresh every number and plot here.\n\n",
        args.out.display(),
        args.seeds,
        args.frames,
        args.clip_seed
    ));
    md.push_str(
        "Each scenario is a clip from `snowline synth --scenario NAME --frames N --seed S` \
         (340x185, 90 background frames, truth every 10th frame) run through the whole \
         pipeline with default parameters and its background. Scoring follows SPEC §5 \
         (τ = 3 px, unsigned similarity, one-to-one greedy); rates are fractions of the \
         number of truth edges. The detector is deterministic; the tracker's figures are \
         means over the seeds with 95% intervals (Student t).\n\n",
    );
    // 1. scenarios at defaults
    md.push_str("## Every scenario at default settings\n\n");
    md.push_str("| scenario | truth edges | detector FN | detector FP | tracker FN | tracker FP | detector FP/frame | tracker FP/frame | tracker F1 | tracker MOTA-like | tracker id switches |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    let mut inspection_default: Option<SweepResult> = None;
    let mut inspection_clip: Option<Synthesised> = None;
    for name in crate::synth::ScenarioName::ALL {
        let s = synthesise(name, args.frames, args.clip_seed).map_err(CliError)?;
        let input = s.input();
        let r = sweep(
            &input,
            "track.gamma_track",
            &[Params::DEFAULT.track.gamma_track as f64],
            &seeds,
        )
        .map_err(CliError)?;
        let (d, t) = (&r.curve[0], &r.curve[1]);
        let idsw: Vec<f64> = r
            .jobs
            .iter()
            .map(|j| j.tracker.track.identity_switches.unwrap_or(0) as f64)
            .collect();
        let fpf = |f: fn(&JobResult) -> &Score| {
            let v: Vec<f64> = r.jobs.iter().map(|j| nz(f(j).fp_per_frame)).collect();
            mean_ci(&v).0
        };
        md.push_str(&format!(
            "| `{}` | {} | {} | {} | {} | {} | {:.2} | {:.2} | {:.3} | {:.3} | {:.1} |\n",
            name.as_str(),
            s.truth.lines(),
            pct(d.fn_rate),
            pct(d.fp_rate),
            pct_ci(t.fn_rate, t.fn_ci95),
            pct_ci(t.fp_rate, t.fp_ci95),
            fpf(|j| &j.detector),
            fpf(|j| &j.tracker),
            t.f1,
            t.mota,
            mean_ci(&idsw).0
        ));
        let sub = dir.join(format!("scenario_{}", name.as_str()));
        std::fs::create_dir_all(&sub).map_err(|e| CliError(e.to_string()))?;
        std::fs::write(sub.join("curve.csv"), curve_csv(&r))
            .map_err(|e| CliError(e.to_string()))?;
        let det = mean_per_frame(&r, r.values[0], "detector");
        let trk = mean_per_frame(&r, r.values[0], "tracker");
        for ext in ["png", "svg"] {
            plot::errors_over_time(
                &sub.join(format!("over_time.{ext}")),
                &format!("{}: errors per annotated frame", name.as_str()),
                &[("detector", &det), ("tracker (mean over seeds)", &trk)],
            )
            .map_err(CliError)?;
        }
        eprintln!(
            "report: scenario {} done ({:.0?})",
            name.as_str(),
            t0.elapsed()
        );
        if name == crate::synth::ScenarioName::Inspection {
            inspection_default = Some(r);
            inspection_clip = Some(s);
        }
    }
    md.push_str("\n`empty` has no truth edges: every line there is a false positive, the rates are undefined (–) and the false positives per annotated frame are what counts. The MOTA-like score is 1 − (FN + FP + identity switches) / truth edges; identity switches are summed over the clip.\n\n");
    for name in crate::synth::ScenarioName::ALL {
        md.push_str(&format!(
            "- `{0}` over time: ![{0}]({1}/scenario_{0}/over_time.png)\n",
            name.as_str(),
            rel
        ));
    }
    md.push('\n');
    if let Some(r) = &inspection_default {
        md.push_str(&misses_by_length(r));
        md.push_str(&errors_by_kind(r));
    }
    // 2. the sweeps of Table 4.1 on inspection (the clip of step 1, not made again)
    let s = match inspection_clip {
        Some(s) => s,
        None => synthesise(
            crate::synth::ScenarioName::Inspection,
            args.frames,
            args.clip_seed,
        )
        .map_err(CliError)?,
    };
    let input = s.input();
    md.push_str(
        "## The sweeps of thesis Table 4.1 on `inspection`, the length floor and the smoothing\n\n",
    );
    md.push_str(&format!(
        "{} seeds per value; other parameters at their defaults. The fourth sweep, \
         `detect.min_length`, is not the thesis's: it is the setting that trades false \
         negatives against false positives most directly. Nor is the fifth, `detect.sigma` \
         (Canny's smoothing): it shows what the thesis's σ = 3 costs at this resolution. \
         The last repeats the length sweep with σ = 2, a setting that is not the \
         default.\n\n",
        seeds.len()
    ));
    let mut sharp_base = input.base;
    crate::config::apply_set(&mut sharp_base, "detect.sigma=2").map_err(CliError)?;
    let sharp = SweepInput {
        base: sharp_base,
        ..input
    };
    let mut tracker_eers = Vec::new();
    let sweeps = TABLE_4_1
        .into_iter()
        .chain([LENGTH_SWEEP, SMOOTHING_SWEEP])
        .map(|(t, p, v)| (t, p, v, &input, ""))
        .chain([(
            "length_sigma2",
            LENGTH_SWEEP.1,
            LENGTH_SWEEP.2,
            &sharp,
            " with `detect.sigma` = 2",
        )]);
    for (title, param, values, input, with) in sweeps {
        let r = sweep(input, param, values, &seeds).map_err(CliError)?;
        let sub = dir.join(format!("sweep_{title}"));
        write_outputs(&r, &sub, &[]).map_err(CliError)?;
        md.push_str(&format!("### {title}: `{param}`{with}\n\n"));
        md.push_str("| value | detector FN | detector FP | tracker FN | tracker FP | tracker F1 |\n|---|---|---|---|---|---|\n");
        for v in &r.values {
            let d = r
                .curve
                .iter()
                .find(|c| c.value == *v && c.system == "detector");
            let t = r
                .curve
                .iter()
                .find(|c| c.value == *v && c.system == "tracker");
            if let (Some(d), Some(t)) = (d, t) {
                md.push_str(&format!(
                    "| {} | {} | {} | {} | {} | {:.3} |\n",
                    fmt_value(*v),
                    pct_ci(d.fn_rate, d.fn_ci95),
                    pct_ci(d.fp_rate, d.fp_ci95),
                    pct_ci(t.fn_rate, t.fn_ci95),
                    pct_ci(t.fp_rate, t.fp_ci95),
                    t.f1
                ));
            }
        }
        md.push('\n');
        for (sys, e) in &r.equal_error {
            match e {
                Some(e) => md.push_str(&format!(
                    "- {sys}: equal error rate **{}** at `{param}` ≈ {}\n",
                    pct(e.rate),
                    fmt_value(e.value)
                )),
                None => md.push_str(&format!(
                    "- {sys}: FP and FN do not cross over these values\n"
                )),
            }
            if *sys == "tracker" {
                tracker_eers.push((param, with, *e));
            }
        }
        md.push_str(&format!(
            "\n![{title} curve]({rel}/sweep_{title}/curve.png) ![{title} over time]({rel}/sweep_{title}/over_time.png)\n\n\
             (SVG versions and `curve.csv`, `runs.csv`, `summary.json` in `{rel}/sweep_{title}/`.)\n\n"
        ));
        eprintln!("report: sweep {title} done ({:.0?})", t0.elapsed());
    }
    // 3. the goals
    md.push_str("## Against the goals\n\n");
    if let Some(r) = &inspection_default {
        let (d, t) = (&r.curve[0], &r.curve[1]);
        md.push_str(&format!(
            "- Tracker lowers false negatives against the detector alone on `inspection` at defaults: \
             detector FN {} → tracker FN {} ({}).\n",
            pct(d.fn_rate),
            pct_ci(t.fn_rate, t.fn_ci95),
            if t.fn_rate < d.fn_rate { "yes" } else { "**no**" }
        ));
    }
    for (param, with, e) in tracker_eers {
        let verdict = |rate: f64| match (rate <= 0.10, with.is_empty()) {
            (true, true) => "— met",
            (false, true) => "— **not met**",
            // a setting that is not the default does not meet the goal; it shows how far
            (true, false) => "— below 10%, at a setting that is not the default",
            (false, false) => "— above 10% even at a setting that is not the default",
        };
        md.push_str(&format!(
            "- Tracker equal error rate on `inspection` over `{param}`{with}: {} (goal ≤ 10% at the defaults; the thesis reached 16% on its real video).\n",
            match e {
                Some(e) => format!("{} {}", pct(e.rate), verdict(e.rate)),
                None => "no crossing over the values swept".into(),
            }
        ));
    }
    md.push_str(&format!(
        "\nWall time of this report: {:.0} s on {} threads.\n",
        t0.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    ));
    std::fs::write(&args.out, md)
        .map_err(|e| CliError(format!("writing {}: {e}", args.out.display())))?;
    eprintln!("report: wrote {} and {}", args.out.display(), dir.display());
    Ok(0)
}

/// The "where the misses are" table: recall of the detector and of the tracker (mean
/// over the seeds) by truth-line length, from the jobs of one setting.
fn misses_by_length(r: &SweepResult) -> String {
    let Some(first) = r.jobs.first() else {
        return String::new();
    };
    let mut md = String::from(
        "### Where the misses are (`inspection`, defaults)\n\n\
         Recall by length of the truth line: short pieces (an edge leaving the frame, \
         the stub of a member between two crossings) and the faint cable on the seabed \
         are most of the false negatives.\n\n\
         | truth length | truth lines | detector recall | tracker recall |\n|---|---|---|---|\n",
    );
    let bounds = eval::LENGTH_BUCKETS;
    for (k, b) in first.detector.by_length.iter().enumerate() {
        let label = match bounds.get(k + 1) {
            Some(hi) => format!("{:.0}–{:.0} px", b.from_px, hi),
            None => format!("≥ {:.0} px", b.from_px),
        };
        let rec = |s: &Score| {
            s.by_length
                .get(k)
                .filter(|x| x.truth > 0)
                .map(|x| x.matched as f64 / x.truth as f64)
        };
        let trk: Vec<f64> = r.jobs.iter().filter_map(|j| rec(&j.tracker)).collect();
        md.push_str(&format!(
            "| {label} | {} | {} | {} |\n",
            b.truth,
            pct(rec(&first.detector).unwrap_or(f64::NAN)),
            if trk.is_empty() {
                "–".to_string()
            } else {
                pct(mean_ci(&trk).0)
            }
        ));
    }
    md.push('\n');
    md
}

/// The "what the errors are" table: FP and FN of the detector and of the tracker
/// (mean over the seeds) by kind ([`eval::ErrorKinds`]), from the jobs of one setting,
/// as percentages of the truth lines.
fn errors_by_kind(r: &SweepResult) -> String {
    let Some(first) = r.jobs.first() else {
        return String::new();
    };
    let mut md = String::from(
        "### What the errors are (`inspection`, defaults)\n\n\
         Each unmatched line classed by its nearest line of the other set on the same \
         frame (`snowline eval` prints these as `errors`): a *duplicate* false positive \
         lies within τ of a truth line that another system line took (an edge split \
         into fragments where the truth has one piece, or two tracks on one edge); a \
         *taken* miss lies within τ of a system line matched to another truth line (one \
         line over two truth pieces, or the two edges of a thin bar); *misplaced* is \
         within 3τ and 10° of orientation; the rest is spurious (FP) or absent (FN). Percent of truth lines.\n\n\
         | kind | detector | tracker |\n|---|---|---|\n",
    );
    type Get = fn(&eval::ErrorKinds) -> u64;
    let kinds: [(&str, Get); 6] = [
        ("FP duplicate", |e| e.fp_duplicate),
        ("FP misplaced", |e| e.fp_misplaced),
        ("FP spurious", |e| e.fp_spurious),
        ("FN taken", |e| e.fn_taken),
        ("FN misplaced", |e| e.fn_misplaced),
        ("FN absent", |e| e.fn_absent),
    ];
    let rate = |s: &Score, g: Get| {
        if s.truth == 0 {
            f64::NAN
        } else {
            g(&s.errors) as f64 / s.truth as f64
        }
    };
    for (name, g) in kinds {
        let trk: Vec<f64> = r.jobs.iter().map(|j| rate(&j.tracker, g)).collect();
        md.push_str(&format!(
            "| {name} | {} | {} |\n",
            pct(rate(&first.detector, g)),
            pct(mean_ci(&trk).0)
        ));
    }
    md.push('\n');
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_error_is_found_on_a_curve_with_a_known_crossing() {
        // FP = 0.5 − v, FN = 0.1 + v: cross at v = 0.2, rate 0.3 (sampled off the
        // crossing, with a bend that linear interpolation must bracket)
        let vs = [0.0, 0.1, 0.15, 0.3, 0.4];
        let pts: Vec<(f64, f64, f64)> = vs.iter().map(|&v| (v, 0.5 - v, 0.1 + v)).collect();
        let e = equal_error(&pts).unwrap();
        assert!((e.value - 0.2).abs() < 1e-12, "{e:?}");
        assert!((e.rate - 0.3).abs() < 1e-12, "{e:?}");
        // the opposite direction (FP rising) too
        let rev: Vec<(f64, f64, f64)> = pts.iter().map(|&(v, a, b)| (v, b, a)).collect();
        let e = equal_error(&rev).unwrap();
        assert!((e.value - 0.2).abs() < 1e-12 && (e.rate - 0.3).abs() < 1e-12);
    }

    #[test]
    fn equal_error_interpolates_between_unequal_slopes() {
        // d goes +0.3 → −0.1: crossing at t = 0.75
        let e = equal_error(&[(1.0, 0.5, 0.2), (3.0, 0.3, 0.4)]).unwrap();
        assert!((e.value - 2.5).abs() < 1e-12);
        assert!((e.rate - 0.35).abs() < 1e-12);
    }

    #[test]
    fn no_crossing_gives_none_and_exact_hit_gives_the_point() {
        assert_eq!(equal_error(&[(0.0, 0.5, 0.1), (1.0, 0.4, 0.2)]), None);
        assert_eq!(equal_error(&[]), None);
        let e = equal_error(&[(0.0, 0.5, 0.1), (1.0, 0.3, 0.3)]).unwrap();
        assert_eq!((e.value, e.rate), (1.0, 0.3));
    }

    #[test]
    fn mean_ci_uses_student_t() {
        let (m, h) = mean_ci(&[1.0, 2.0, 3.0]);
        assert!((m - 2.0).abs() < 1e-12);
        // s = 1, t(2) = 4.303: 4.303 / sqrt 3
        assert!((h - 4.303 / 3f64.sqrt()).abs() < 1e-9);
        assert_eq!(mean_ci(&[5.0]), (5.0, 0.0));
        assert_eq!(mean_ci(&[0.1, 0.1, 0.1]), (0.1, 0.0));
    }

    #[test]
    fn y4m_mono_and_420_are_read() {
        let mut d = b"YUV4MPEG2 W4 H2 F30:1 Cmono\n".to_vec();
        for k in 0..3u8 {
            d.extend_from_slice(b"FRAME\n");
            d.extend_from_slice(&[k; 8]);
        }
        let f = parse_y4m(&d).unwrap();
        assert_eq!((f.width, f.height, f.frames.len()), (4, 2, 3));
        assert_eq!(f.frames[2], vec![2; 8]);
        let mut d = b"YUV4MPEG2 W4 H2 F30:1 C420jpeg\nFRAME\n".to_vec();
        d.extend_from_slice(&[7; 8 + 4]);
        let f = parse_y4m(&d).unwrap();
        assert_eq!(f.frames, vec![vec![7; 8]]);
        assert!(parse_y4m(b"YUV4MPEG2 W4 H2 Cmono\nFRAME\n\x01").is_err());
        assert!(parse_y4m(b"P5\n").is_err());
    }

    #[test]
    fn sweep_of_a_tiny_clip_runs_every_value_and_seed() {
        let p = crate::synth::SynthParams {
            frames: 12,
            background_frames: 6,
            seed: 3,
            truth_every: 5,
            ..crate::synth::SynthParams::scenario(crate::synth::ScenarioName::Inspection)
        };
        let c = crate::synth::generate(&p).unwrap();
        let truth =
            eval::parse_truth(&crate::synth::truth_csv(&c), Path::new("truth.csv")).unwrap();
        let clip = Frames {
            width: c.width,
            height: c.height,
            frames: c.frames,
        };
        let bg = Frames {
            width: c.width,
            height: c.height,
            frames: c.background,
        };
        let input = SweepInput {
            clip: &clip,
            background: Some(&bg),
            truth: &truth,
            base: Params::DEFAULT,
            tau: 3.0,
        };
        let r = sweep(&input, "detect.gamma_detect", &[0.02, 0.06], &[0, 1]).unwrap();
        assert_eq!(r.jobs.len(), 4);
        assert_eq!(r.curve.len(), 4);
        assert!(r.curve.iter().all(|c| c.seeds == 2));
        // the detector is deterministic: both seeds score the same
        let d: Vec<u64> = r
            .jobs
            .iter()
            .filter(|j| j.value == 0.02)
            .map(|j| j.detector.tp)
            .collect();
        assert_eq!(d[0], d[1]);
        assert!(curve_csv(&r).lines().count() == 5);
        assert!(sweep(&input, "nosuch", &[1.0], &[0]).is_err());
    }
}
