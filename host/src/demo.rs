//! `snowline demo`: runs the bundled fixture clip with no arguments and says where the
//! results and the overlay went, and how the tracks score against the clip's truth.
//!
//! The clip is `fixtures/demo/` (`frames/*.png`, `background/*.png`, `truth.csv`),
//! looked for under the current directory, then beside the source tree the binary was
//! built from. Results go to `./snowline-demo/`: the files of `snowline run`, plus the
//! overlay (`overlay.mp4` when ffmpeg is installed, else `overlay/` PNG frames).

use std::path::{Path, PathBuf};

use crate::cli::{CliError, CliResult};
use crate::input::InputSpec;
use crate::run::{print_stdout, report, run_job, stop_flag, Job, Progress, Status};

/// Arguments of `snowline demo` (all optional).
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// The demo clip directory (default: fixtures/demo).
    #[arg(long, value_name = "DIR")]
    pub clip: Option<PathBuf>,
    /// Where to write the results.
    #[arg(long, value_name = "DIR", default_value = "snowline-demo")]
    pub out: PathBuf,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Where the demo clip is looked for, in order.
pub fn candidates() -> Vec<PathBuf> {
    vec![
        PathBuf::from("fixtures/demo"),
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/demo"),
    ]
}

fn find_clip(given: Option<&Path>) -> Result<PathBuf, CliError> {
    let list = match given {
        Some(g) => vec![g.to_path_buf()],
        None => candidates(),
    };
    list.iter()
        .find(|c| c.join("frames").is_dir())
        .cloned()
        .ok_or_else(|| {
            CliError(format!(
                "the demo clip is missing: looked for {} (each should hold frames/*.png, \
                 background/*.png and truth.csv). Run snowline demo from the repository \
                 root, or pass --clip DIR",
                list.iter()
                    .map(|p| format!("{}/frames", p.display()))
                    .collect::<Vec<_>>()
                    .join(" and ")
            ))
        })
}

/// Scores a `tracks.csv` or `detections.csv` against `truth.csv` with the protocol of
/// `snowline eval` (SPEC §5; τ scaled to the frame width): a one-line human summary and
/// the JSON object `snowline eval` prints.
pub fn score(truth: &Path, lines: &Path, width: u32) -> Result<(String, String), String> {
    let t = crate::eval::read_truth(truth).map_err(|e| e.to_string())?;
    let s = crate::eval::read_lines(lines).map_err(|e| e.to_string())?;
    let sc = crate::eval::score(&s, &t, crate::eval::tau_for_width(width));
    let pct = |x: Option<f64>| x.map_or("n/a".to_string(), |v| format!("{:.1}%", 100.0 * v));
    let f = |x: Option<f64>| x.map_or("n/a".to_string(), |v| format!("{v:.3}"));
    let human = format!(
        "FN {} FP {} of {} truth lines (F1 {}, precision {}, recall {}; tau {:.2} px)",
        pct(sc.fn_rate),
        pct(sc.fp_rate),
        sc.truth,
        f(sc.f1),
        f(sc.precision),
        f(sc.recall),
        sc.tau
    );
    let json = serde_json::to_string(&sc).map_err(|e| e.to_string())?;
    Ok((human, json))
}

/// Runs `snowline demo`.
pub fn main(args: DemoArgs) -> CliResult {
    let stop = stop_flag();
    let clip = find_clip(args.clip.as_deref())?;
    let frames = clip.join("frames");
    let bg = clip.join("background");
    let truth = clip.join("truth.csv");
    let input = InputSpec::parse(&frames.display().to_string())?;
    let background = if bg.is_dir() {
        Some(InputSpec::parse(&bg.display().to_string())?)
    } else {
        None
    };
    let overlay = if crate::input::ffmpeg_available() {
        args.out.join("overlay.mp4")
    } else {
        args.out.join("overlay")
    };
    let job = Job {
        input,
        background,
        out: args.out.clone(),
        params: snowline_core::Params::DEFAULT,
        overlay: Some(overlay.clone()),
        overlay_levels: crate::overlay::Levels::AsIs,
        frame_limit: None,
        stream_timeout: None,
        progress: Progress::auto(args.quiet),
    };
    let o = run_job(&job, &stop)?;
    if o.status != Status::Completed {
        return Ok(report(&o));
    }
    let s = &o.summary;
    let mut text = format!(
        "snowline demo: {} frames of {} ({}), background: {} frames\n\
         results: {}/ (tracks.csv {} rows, detections.csv {} rows, motion.csv, summary.json)\n\
         overlay: {}\n",
        s.frames,
        frames.display(),
        s.input_size.map_or("?".into(), |[w, h]| format!("{w}x{h}")),
        s.background_frames,
        args.out.display(),
        s.rows.tracks,
        s.rows.detections,
        overlay.display()
    );
    if truth.is_file() {
        let width = s.input_size.map_or(340, |[w, _]| w as u32);
        for (what, file) in [
            ("tracks", crate::output::TRACKS_CSV),
            ("detections", crate::output::DETECTIONS_CSV),
        ] {
            match score(&truth, &args.out.join(file), width) {
                Ok((human, json)) => text.push_str(&format!(
                    "score of the {what} against {}: {human}\n  {json}\n",
                    truth.display()
                )),
                Err(e) => text.push_str(&format!("score of the {what}: not available ({e})\n")),
            }
        }
    } else {
        text.push_str(&format!("score: no truth file at {}\n", truth.display()));
    }
    print_stdout(&text)?;
    Ok(0)
}
