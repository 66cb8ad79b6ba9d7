//! Results out: `tracks.csv`, `detections.csv`, `motion.csv` and `summary.json` (SPEC §4).
//!
//! The CSV rows are formatted by [`snowline_core::report`] (the firmware uses the same
//! functions, so host and target give the same bytes). Each frame's rows are formatted
//! into memory and written to each file with one `write` call, straight to the file
//! (no user-space buffer): an interrupted or killed run leaves every row complete and
//! loses at most the frame in progress.
//!
//! `summary.json` is written when the run starts (`"completed": false`), refreshed about
//! once a second, and written last when the run ends; each write goes to a temporary
//! file renamed over the old one, so the file is always whole.

use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use snowline_core::ingest::IngestParams;
use snowline_core::pipeline::Counters;
use snowline_core::report::{
    write_detections, write_motion, write_tracks, DETECTIONS_HEADER, MOTION_HEADER, TRACKS_HEADER,
};
use snowline_core::Output;

/// File names inside the output directory.
pub const TRACKS_CSV: &str = "tracks.csv";
/// Detections file.
pub const DETECTIONS_CSV: &str = "detections.csv";
/// Motion file.
pub const MOTION_CSV: &str = "motion.csv";
/// Summary file.
pub const SUMMARY_JSON: &str = "summary.json";

/// The three CSV files of a run.
pub struct CsvOutputs {
    tracks: File,
    detections: File,
    motion: File,
    buf: String,
    /// Rows written so far: tracks, detections, motion.
    pub rows: (u64, u64, u64),
}

fn create(dir: &Path, name: &str, header: &str) -> io::Result<File> {
    let mut f = File::create(dir.join(name))?;
    f.write_all(format!("{header}\n").as_bytes())?;
    Ok(f)
}

impl CsvOutputs {
    /// Creates (truncating) the three files in `dir` and writes their headers.
    pub fn create(dir: &Path) -> io::Result<CsvOutputs> {
        Ok(CsvOutputs {
            tracks: create(dir, TRACKS_CSV, TRACKS_HEADER)?,
            detections: create(dir, DETECTIONS_CSV, DETECTIONS_HEADER)?,
            motion: create(dir, MOTION_CSV, MOTION_HEADER)?,
            buf: String::with_capacity(8192),
            rows: (0, 0, 0),
        })
    }

    /// Writes one frame's rows to the three files.
    pub fn write_frame(&mut self, out: &Output, ingest: &IngestParams) -> io::Result<()> {
        let fmt_err = |_| io::Error::other("formatting a CSV row failed");
        self.buf.clear();
        write_tracks(&mut self.buf, out, ingest).map_err(fmt_err)?;
        self.tracks.write_all(self.buf.as_bytes())?;
        self.rows.0 += out.tracks.len() as u64;
        self.buf.clear();
        write_detections(&mut self.buf, out, ingest).map_err(fmt_err)?;
        self.detections.write_all(self.buf.as_bytes())?;
        self.rows.1 += out.detections.len() as u64;
        self.buf.clear();
        write_motion(&mut self.buf, out, ingest).map_err(fmt_err)?;
        self.motion.write_all(self.buf.as_bytes())?;
        self.rows.2 += 1;
        Ok(())
    }
}

/// Cumulative counters, as written in `summary.json`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CountersJson {
    /// Frames processed.
    pub frames: u64,
    /// Frames without a motion estimate (frame 0 always).
    pub no_motion: u64,
    /// Candidate segments the detector evaluated.
    pub detect_candidates: u64,
    /// Detections dropped because the per-frame list was full.
    pub detect_dropped: u64,
    /// Trackers started.
    pub track_spawned: u64,
    /// Trackers removed for weak edges.
    pub track_removed: u64,
    /// Trackers merged into a similar one.
    pub track_merged: u64,
    /// Detections that found the tracker pool full.
    pub track_pool_full: u64,
    /// Trackers replaced by a stronger detection when the pool was full.
    #[serde(default)]
    pub track_replaced: u64,
}

impl From<&Counters> for CountersJson {
    fn from(c: &Counters) -> Self {
        Self {
            frames: c.frames as u64,
            no_motion: c.no_motion as u64,
            detect_candidates: c.detect.candidates as u64,
            detect_dropped: c.detect.dropped as u64,
            track_spawned: c.track.spawned as u64,
            track_removed: c.track.removed as u64,
            track_merged: c.track.merged as u64,
            track_pool_full: c.track.pool_full as u64,
            track_replaced: c.track.replaced as u64,
        }
    }
}

/// Where the time went (milliseconds per processed frame, except `wall_s`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TimeJson {
    /// Wall-clock seconds from the first frame requested to the last written.
    pub wall_s: f64,
    /// Frames per second over `wall_s`.
    pub frames_per_second: f64,
    /// Wall-clock time per frame.
    pub wall_ms_per_frame: f64,
    /// Time inside the core's `step` per frame.
    pub core_ms_per_frame: f64,
    /// Reading and decoding per frame (on the decoding thread, overlapped with the core).
    pub decode_ms_per_frame: f64,
    /// Writing the CSV rows per frame.
    pub output_ms_per_frame: f64,
    /// Seconds spent learning the background (not in `wall_s`).
    pub background_s: f64,
}

/// Row counts of the CSV files.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RowsJson {
    /// Rows of `tracks.csv`.
    pub tracks: u64,
    /// Rows of `detections.csv`.
    pub detections: u64,
    /// Rows of `motion.csv` (one per frame).
    pub motion: u64,
}

/// `summary.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Version of the `snowline` that wrote it.
    pub snowline_version: String,
    /// Whether the run processed its whole input (or its `--frames` limit).
    pub completed: bool,
    /// Why the run ended: `running`, `end of input`, `frame limit`, `interrupted`,
    /// `stream stalled`, `error`.
    pub stop_reason: String,
    /// The error that ended the run, if any.
    pub error: Option<String>,
    /// INPUT as given.
    pub input: String,
    /// INPUT as an absolute path (files and directories).
    pub input_path: Option<String>,
    /// What kind of input (`image-dir`, `y4m`, `stdin-y4m`, `ffmpeg-file`, `ffmpeg-stream`).
    pub input_kind: String,
    /// Hash of the decoded frames processed ([`crate::input::FrameHash`]).
    pub frame_hash: String,
    /// Input frame size.
    pub input_size: Option<[usize; 2]>,
    /// Working frame size (after crop, de-interlace, downscale).
    pub working_size: Option<[usize; 2]>,
    /// The background input as given.
    pub background: Option<String>,
    /// The background as an absolute path.
    pub background_path: Option<String>,
    /// Background frames learned.
    pub background_frames: u64,
    /// Hash of the background frames.
    pub background_hash: Option<String>,
    /// Frames processed.
    pub frames: u64,
    /// The `--frames` limit, if given.
    pub frame_limit: Option<u64>,
    /// The seed of every random stream.
    pub seed: u64,
    /// The full configuration ([`crate::config::to_json`]).
    pub config: serde_json::Value,
    /// The core preset's bound on the working frame.
    pub core_max_size: [usize; 2],
    /// Cumulative counters.
    pub counters: CountersJson,
    /// Timing.
    pub time: TimeJson,
    /// CSV row counts.
    pub rows: RowsJson,
    /// Overlay output, if any.
    pub overlay: Option<String>,
}

impl Summary {
    /// Reads `dir/summary.json`.
    pub fn read(dir: &Path) -> Result<Summary, String> {
        let p = dir.join(SUMMARY_JSON);
        let text = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))
    }

    /// Writes `dir/summary.json` through a temporary file and a rename.
    pub fn write(&self, dir: &Path) -> io::Result<()> {
        let tmp: PathBuf = dir.join(format!(".{SUMMARY_JSON}.tmp"));
        let mut text = serde_json::to_string_pretty(self).map_err(io::Error::other)?;
        text.push('\n');
        std::fs::write(&tmp, text)?;
        std::fs::rename(&tmp, dir.join(SUMMARY_JSON))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use snowline_core::geometry::Line;

    #[test]
    fn rows_are_whole_lines_with_the_shared_formatter() {
        let dir = tempfile::tempdir().unwrap();
        let mut o = CsvOutputs::create(dir.path()).unwrap();
        let mut out = Output {
            frame: 3,
            ..Output::EMPTY
        };
        out.detections
            .push(snowline_core::detect::Detection {
                line: Line::new(1.0, 2.0, 3.0, 4.0),
                strength: 0.25,
            })
            .unwrap();
        o.write_frame(&out, &IngestParams::DEFAULT).unwrap();
        drop(o);
        let d = std::fs::read_to_string(dir.path().join(DETECTIONS_CSV)).unwrap();
        assert_eq!(
            d,
            format!("{DETECTIONS_HEADER}\n3,1.00,2.00,3.00,4.00,0.2500\n")
        );
        let m = std::fs::read_to_string(dir.path().join(MOTION_CSV)).unwrap();
        assert_eq!(m.lines().count(), 2);
        assert!(m.ends_with(",0\n"));
    }

    #[test]
    fn summary_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let s = Summary {
            input: "x".into(),
            frames: 5,
            config: crate::config::to_json(&snowline_core::Params::DEFAULT),
            ..Summary::default()
        };
        s.write(dir.path()).unwrap();
        assert_eq!(Summary::read(dir.path()).unwrap(), s);
    }
}
