//! `snowline replay DIR`: re-runs a recorded run from its `summary.json` (input path,
//! background, full configuration, seed) and checks that `tracks.csv` comes out
//! byte-identical, so a dive processed onboard can be audited on a workstation.
//!
//! The replay first checks the input: the hash of its decoded frames must equal the
//! recorded one, else the verdict is that the input differs (the tracks are not
//! compared). A run that did not complete is replayed over the same number of frames.
//! Exit code 0 and `replay OK: …` when identical; 1 and `replay FAILED: …` otherwise;
//! 130 if interrupted.

use std::path::{Path, PathBuf};

use crate::cli::{CliError, CliResult};
use crate::input::{InputKind, InputSpec};
use crate::output::{Summary, DETECTIONS_CSV, MOTION_CSV, TRACKS_CSV};
use crate::run::{print_stdout, run_job, stop_flag, Job, Progress, Status};

/// Arguments of `snowline replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// Output directory of the run to check (holding summary.json and tracks.csv).
    pub dir: PathBuf,
    /// Read the frames from here instead of the recorded input (e.g. a copy of a
    /// stream that was recorded, or a clip moved to another machine).
    #[arg(long, value_name = "INPUT")]
    pub input: Option<String>,
    /// Read the background from here instead of the recorded one.
    #[arg(long, value_name = "BG")]
    pub background: Option<String>,
    /// Keep the replayed results in this directory (default: a temporary one, removed).
    #[arg(long, value_name = "DIR")]
    pub keep: Option<PathBuf>,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
}

/// The first line where `a` and `b` differ (1-based), with both lines.
pub fn first_difference(a: &[u8], b: &[u8]) -> Option<(usize, String, String)> {
    if a == b {
        return None;
    }
    let la: Vec<&[u8]> = a.split(|&c| c == b'\n').collect();
    let lb: Vec<&[u8]> = b.split(|&c| c == b'\n').collect();
    let n = la.len().max(lb.len());
    (0..n).find_map(|i| {
        let x = la.get(i).copied();
        let y = lb.get(i).copied();
        (x != y).then(|| {
            let show = |l: Option<&[u8]>| {
                l.map_or("(end of file)".to_string(), |l| {
                    String::from_utf8_lossy(l).into_owned()
                })
            };
            (i + 1, show(x), show(y))
        })
    })
}

fn recorded_input(given: Option<&str>, path: Option<&str>, text: Option<&str>) -> Option<String> {
    given.or(path).or(text).map(str::to_string)
}

fn read(p: &Path) -> Result<Vec<u8>, CliError> {
    std::fs::read(p).map_err(|e| CliError(format!("cannot read {}: {e}", p.display())))
}

/// Runs `snowline replay`.
pub fn main(args: ReplayArgs) -> CliResult {
    let stop = stop_flag();
    let rec = Summary::read(&args.dir).map_err(|e| {
        CliError(format!(
            "{e}: give the output directory of a `snowline run` (it holds summary.json)"
        ))
    })?;
    let input = recorded_input(
        args.input.as_deref(),
        rec.input_path.as_deref(),
        Some(rec.input.as_str()),
    )
    .unwrap_or_default();
    let spec = InputSpec::parse(&input).map_err(|e| {
        CliError(format!(
            "the recorded input cannot be read ({e}); pass --input with the same frames"
        ))
    })?;
    if spec.kind == InputKind::Stdin {
        return Err(CliError(
            "the run read its frames from stdin: pass --input FILE with the same frames".into(),
        ));
    }
    let background = match recorded_input(
        args.background.as_deref(),
        rec.background_path.as_deref(),
        rec.background.as_deref(),
    ) {
        Some(b) => Some(InputSpec::parse(&b).map_err(|e| {
            CliError(format!(
                "the recorded background cannot be read ({e}); pass --background"
            ))
        })?),
        None => None,
    };
    let params = crate::config::from_json(&rec.config)
        .map_err(|e| CliError(format!("summary.json's configuration: {e}")))?;
    if params.seed != rec.seed {
        return Err(CliError(format!(
            "summary.json is inconsistent: seed {} but the configuration says {}",
            rec.seed, params.seed
        )));
    }
    let frame_limit = if rec.completed && rec.frame_limit.is_none() {
        None
    } else {
        Some(rec.frames.max(1))
    };
    let (out, temp) = match &args.keep {
        Some(k) => (k.clone(), false),
        None => {
            let nanos = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.subsec_nanos());
            let t = std::env::temp_dir()
                .join(format!("snowline-replay-{}-{nanos}", std::process::id()));
            (t, true)
        }
    };
    let stream_timeout = crate::run::stream_timeout(None, &spec)?;
    let job = Job {
        input: spec,
        background,
        out: out.clone(),
        params,
        overlay: None,
        overlay_levels: crate::overlay::Levels::AsIs,
        frame_limit,
        stream_timeout,
        progress: Progress::auto(args.quiet),
    };
    let result = run_job(&job, &stop);
    let verdict = result.and_then(|o| judge(&args.dir, &out, &rec, &o));
    if temp {
        let _ = std::fs::remove_dir_all(&out);
    }
    let (code, line) = verdict?;
    print_stdout(&format!("{line}\n"))?;
    Ok(code)
}

fn judge(
    dir: &Path,
    out: &Path,
    rec: &Summary,
    o: &crate::run::Outcome,
) -> Result<(i32, String), CliError> {
    match o.status {
        Status::Interrupted => {
            return Ok((
                crate::run::EXIT_INTERRUPTED,
                "replay INTERRUPTED: no verdict".into(),
            ))
        }
        Status::Failed | Status::Stalled => {
            return Ok((
                1,
                format!(
                    "replay FAILED: the replay stopped: {}",
                    o.message.as_deref().unwrap_or("unknown error")
                ),
            ))
        }
        _ => {}
    }
    if o.summary.background_hash != rec.background_hash {
        return Ok((
            1,
            format!(
                "replay FAILED: the background's frames differ from the recorded run's \
                 ({} vs recorded {})",
                o.summary.background_hash.as_deref().unwrap_or("none"),
                rec.background_hash.as_deref().unwrap_or("none")
            ),
        ));
    }
    if o.summary.frame_hash != rec.frame_hash || o.summary.frames != rec.frames {
        return Ok((
            1,
            format!(
                "replay FAILED: the input's frames differ from the recorded run's \
                 ({} frames, {} vs recorded {} frames, {})",
                o.summary.frames, o.summary.frame_hash, rec.frames, rec.frame_hash
            ),
        ));
    }
    let a = read(&dir.join(TRACKS_CSV))?;
    let b = read(&out.join(TRACKS_CSV))?;
    if let Some((line, x, y)) = first_difference(&a, &b) {
        return Ok((
            1,
            format!(
                "replay FAILED: tracks.csv differs from line {line} on (recorded `{x}`, \
                 replayed `{y}`)"
            ),
        ));
    }
    let mut also = Vec::new();
    for name in [DETECTIONS_CSV, MOTION_CSV] {
        let same = read(&dir.join(name))? == read(&out.join(name))?;
        also.push(format!(
            "{name} {}",
            if same { "identical" } else { "DIFFERS" }
        ));
    }
    Ok((
        0,
        format!(
            "replay OK: tracks.csv byte-identical ({} rows over {} frames; {})",
            o.summary.rows.tracks,
            o.summary.frames,
            also.join(", ")
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_difference_names_the_line() {
        assert_eq!(first_difference(b"a\nb\n", b"a\nb\n"), None);
        let d = first_difference(b"h\n1,2\n3,4\n", b"h\n1,2\n3,5\n").unwrap();
        assert_eq!(d, (3, "3,4".into(), "3,5".into()));
        let d = first_difference(b"h\n1\n", b"h\n1\n2\n").unwrap();
        assert_eq!(d.0, 3);
    }
}
