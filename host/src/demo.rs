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

/// Scores `tracks.csv` against `truth.csv` with the evaluation of `snowline eval`, as one
/// JSON line (SPEC §5).
pub fn score(truth: &Path, tracks: &Path) -> Result<String, String> {
    // The scoring of `snowline eval` is being built; until it lands the demo says so.
    let _ = (truth, tracks);
    Err("`snowline eval` is not built yet".into())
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
        match score(&truth, &args.out.join(crate::output::TRACKS_CSV)) {
            Ok(j) => text.push_str(&format!("score against {}: {j}\n", truth.display())),
            Err(e) => text.push_str(&format!("score: not available ({e})\n")),
        }
    } else {
        text.push_str(&format!("score: no truth file at {}\n", truth.display()));
    }
    print_stdout(&text)?;
    Ok(0)
}
