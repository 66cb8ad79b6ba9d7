//! `snowline eval`: scores system lines against ground truth (SPEC §5, thesis §4.3).
//!
//! # Protocol
//!
//! 1. Only *annotated* frames are scored: the frames that appear in the truth file. A
//!    truth row whose coordinates are empty (`120,,,,`) marks an annotated frame with no
//!    truth line; every system line there is a false positive. System lines on frames
//!    that are not annotated are ignored.
//! 2. Per annotated frame, every (system, truth) pair gets the *unsigned* line
//!    similarity S ([`snowline_core::similarity::similarity_unsigned`]: the gradient
//!    direction is ignored, so the top and bottom edges of a thin bar both match either
//!    truth edge, as in the thesis). Pairs with S ≤ τ are candidates.
//! 3. Candidates are accepted greedily in ascending S (ties: lower system index, then
//!    lower truth index), each line used at most once: a one-to-one matching.
//! 4. TP = matched system lines, FP = unmatched system lines, FN = unmatched truth lines.
//!    Rates are fractions of the number of truth lines (as the thesis reports them):
//!    `fp_rate` = FP / truth, `fn_rate` = FN / truth; also precision TP / (TP + FP),
//!    recall TP / truth, F1, and `fp_per_frame` = FP / frames scored. A ratio whose
//!    denominator is zero is `null` in the JSON.
//! 5. τ = 3.0 px at 340 px width (the thesis's frames), scaled linearly with the width:
//!    `--width 720` gives τ = 6.35 px. `--tau` sets it directly.
//!
//! # Track-level figures (beyond the thesis)
//!
//! Line-tracking papers report only per-frame detection errors. Here each truth edge
//! also keeps an *identity* across annotated frames, and the per-frame matching above
//! says which system track (if any) covers it in each:
//!
//! - a truth edge's identity is its `edge_id` column when the truth file has one on
//!   every line row; otherwise truth lines are associated across consecutive annotated
//!   frames with the same greedy unsigned-similarity matching, accepting S ≤ `assoc_tau`
//!   (default 10 τ, since the camera moves between annotated frames ten frames apart);
//!   an unassociated line starts a new identity.
//! - **identity switches**: the number of times a truth edge is matched to a system
//!   track id different from the one it was last matched to (CLEAR-MOT IDSW; gaps do
//!   not reset the last id). Only defined when the system lines carry track ids
//!   (`tracks.csv`); `null` for `detections.csv`.
//! - **fragmentations**: the number of times a truth edge's coverage is interrupted —
//!   matched, then unmatched for one or more annotated frames, then matched again.
//! - **mostly tracked / partially tracked / mostly lost**: truth edges matched in at
//!   least 80% / between 20% and 80% / at most 20% of the annotated frames they appear in.
//! - A truth edge split into several visible pieces on one frame (same `edge_id`) counts
//!   once on that frame: covered if any piece is matched, by the first matched piece's
//!   track.
//! - **MOTA-like** = 1 − (FN + FP + IDSW) / truth (with IDSW = 0 for detections).
//!
//! # What the errors are (`errors` in the JSON)
//!
//! Each unmatched line is put in one class by its smallest unsigned similarity S to a
//! line of the other set on the same frame (τ as above):
//!
//! - false positive **duplicate**: S ≤ τ to a truth line (which is then matched to
//!   another system line, or greedy matching would have paired them): a second line on
//!   one edge — an edge the system splits into fragments where the truth has one piece,
//!   or two tracks on one edge;
//! - false positive **misplaced**: τ < S ≤ 3τ to a truth line within 10° of its
//!   orientation (mod 180°): a line near a truth edge but off it (lagging, shifted,
//!   tilted); a line that only crosses a truth edge at a larger angle is not a
//!   misplaced copy of it;
//! - false positive **spurious**: nothing within 3τ (snow, lighting, background);
//! - false negative **taken**: S ≤ τ to a system line matched to another truth line —
//!   one system line spanning two truth pieces, or the two edges of a thin bar under
//!   the unsigned similarity;
//! - false negative **misplaced**: τ < S ≤ 3τ to a system line within 10°;
//! - false negative **absent**: no system line within 3τ.
//!
//! The classes sum to FP and FN; they say whether the errors are detection failures or
//! disagreements about where an edge starts, ends or breaks.
//!
//! # Cost
//!
//! Per frame O(s·t) similarity evaluations and a sort of the candidates, for s system
//! and t truth lines: negligible next to producing the lines.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::Serialize;
use snowline_core::geometry::Line;
use snowline_core::similarity::similarity_unsigned;

use crate::cli::{CliError, CliResult};

/// τ at the thesis's 340 px frame width.
pub const TAU_AT_340: f32 = 3.0;

/// Default ratio of the truth-association threshold to τ (see the module docs).
pub const ASSOC_TAU_FACTOR: f32 = 10.0;

/// τ for frames `width` pixels wide: 3.0 px at 340 px, scaled linearly.
///
/// ```
/// assert_eq!(snowline::eval::tau_for_width(340), 3.0);
/// assert!((snowline::eval::tau_for_width(680) - 6.0).abs() < 1e-6);
/// ```
pub fn tau_for_width(width: u32) -> f32 {
    TAU_AT_340 * width as f32 / 340.0
}

/// Errors reading truth or system-line files.
#[derive(Debug)]
#[non_exhaustive]
pub enum EvalError {
    /// The file could not be read.
    Io {
        /// File name.
        file: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// A field could not be parsed.
    Parse {
        /// File name.
        file: PathBuf,
        /// Line number (1-based).
        line: usize,
        /// Column name.
        field: String,
        /// Why.
        reason: String,
    },
    /// The header or the shape of the file is not one of the known formats.
    Format {
        /// File name.
        file: PathBuf,
        /// Why.
        reason: String,
    },
}

impl fmt::Display for EvalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EvalError::Io { file, source } => write!(f, "{}: {source}", file.display()),
            EvalError::Parse {
                file,
                line,
                field,
                reason,
            } => write!(
                f,
                "{} line {line}, field `{field}`: {reason}",
                file.display()
            ),
            EvalError::Format { file, reason } => write!(f, "{}: {reason}", file.display()),
        }
    }
}

impl std::error::Error for EvalError {}

/// One truth line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthLine {
    /// The segment.
    pub line: Line,
    /// Its `edge_id`, when the file has that column.
    pub edge_id: Option<u64>,
}

/// Ground truth: the annotated frames and their lines (possibly none).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Truth {
    /// Annotated frame → its truth lines.
    pub frames: BTreeMap<u64, Vec<TruthLine>>,
}

impl Truth {
    /// Total number of truth lines.
    pub fn lines(&self) -> usize {
        self.frames.values().map(Vec::len).sum()
    }
}

/// One system line (a track or a detection).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SystemLine {
    /// The segment.
    pub line: Line,
    /// Track id (`tracks.csv`), `None` for detections.
    pub track_id: Option<u64>,
    /// Edge strength column.
    pub strength: f32,
}

/// Which of the two system-line formats a file is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LinesKind {
    /// `frame,track_id,x1,y1,x2,y2,strength`.
    Tracks,
    /// `frame,x1,y1,x2,y2,strength`.
    Detections,
}

/// System lines per frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SystemLines {
    /// The format they came in.
    pub kind: LinesKind,
    /// Frame → lines.
    pub frames: BTreeMap<u64, Vec<SystemLine>>,
}

impl SystemLines {
    /// No lines at all (of the given kind).
    pub fn empty(kind: LinesKind) -> Self {
        Self {
            kind,
            frames: BTreeMap::new(),
        }
    }
}

// ---------------------------------------------------------------------------------
// CSV reading

struct Csv<'a> {
    file: &'a Path,
}

impl Csv<'_> {
    fn err(&self, line: usize, field: &str, reason: impl Into<String>) -> EvalError {
        EvalError::Parse {
            file: self.file.to_path_buf(),
            line,
            field: field.to_string(),
            reason: reason.into(),
        }
    }

    fn u64(&self, line: usize, field: &str, s: &str) -> Result<u64, EvalError> {
        s.trim().parse::<u64>().map_err(|_| {
            self.err(
                line,
                field,
                format!("`{}` is not a non-negative integer", s.trim()),
            )
        })
    }

    fn f32(&self, line: usize, field: &str, s: &str) -> Result<f32, EvalError> {
        match s.trim().parse::<f32>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(self.err(line, field, format!("`{}` is not finite", s.trim()))),
            Err(_) => Err(self.err(line, field, format!("`{}` is not a number", s.trim()))),
        }
    }
}

/// Splits text into (1-based line number, fields), skipping blank lines and `#`
/// comments.
fn records(text: &str) -> impl Iterator<Item = (usize, Vec<&str>)> {
    text.lines().enumerate().filter_map(|(i, l)| {
        let l = l.trim_end_matches('\r');
        let t = l.trim();
        if t.is_empty() || t.starts_with('#') {
            None
        } else {
            Some((i + 1, l.split(',').map(str::trim).collect()))
        }
    })
}

fn is_header(fields: &[&str]) -> bool {
    fields
        .first()
        .is_some_and(|f| f.eq_ignore_ascii_case("frame"))
}

/// Column positions by name, from a header row.
fn column(header: &[&str], name: &str) -> Option<usize> {
    header.iter().position(|h| h.eq_ignore_ascii_case(name))
}

/// Reads a truth file (see [`parse_truth`]).
pub fn read_truth(path: &Path) -> Result<Truth, EvalError> {
    let text = std::fs::read_to_string(path).map_err(|source| EvalError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    parse_truth(&text, path)
}

/// Parses `frame,x1,y1,x2,y2[,edge_id,...]`: a header (optional, first field `frame`)
/// names the columns; without one the first five columns are positional and a sixth is
/// the edge id. A row with all four coordinates empty marks an annotated frame without
/// lines. `file` names the source in errors.
///
/// ```
/// let t = snowline::eval::parse_truth("frame,x1,y1,x2,y2\n0,1,2,30,2\n10,,,,\n",
///     std::path::Path::new("t.csv")).unwrap();
/// assert_eq!(t.frames.len(), 2);
/// assert!(t.frames[&10].is_empty());
/// ```
pub fn parse_truth(text: &str, file: &Path) -> Result<Truth, EvalError> {
    let csv = Csv { file };
    let mut recs = records(text).peekable();
    let mut cols = [0usize, 1, 2, 3, 4];
    let mut id_col = Some(5);
    if let Some((ln, first)) = recs.peek() {
        if is_header(first) {
            for (k, name) in ["frame", "x1", "y1", "x2", "y2"].iter().enumerate() {
                cols[k] = column(first, name).ok_or_else(|| EvalError::Format {
                    file: file.to_path_buf(),
                    reason: format!(
                        "header on line {ln} has no `{name}` column (expected frame,x1,y1,x2,y2[,edge_id])"
                    ),
                })?;
            }
            id_col = column(first, "edge_id");
            recs.next();
        }
    }
    let mut truth = Truth::default();
    let names = ["frame", "x1", "y1", "x2", "y2"];
    for (ln, f) in recs {
        let get = |k: usize| f.get(k).copied().unwrap_or("");
        let frame = csv.u64(ln, "frame", get(cols[0]))?;
        let coords: Vec<&str> = (1..5).map(|k| get(cols[k])).collect();
        let entry = truth.frames.entry(frame).or_default();
        if coords.iter().all(|c| c.is_empty()) {
            continue;
        }
        let mut v = [0.0f32; 4];
        for k in 0..4 {
            if coords[k].is_empty() {
                return Err(csv.err(
                    ln,
                    names[k + 1],
                    "empty while other coordinates are given (leave all four empty for a frame without lines)",
                ));
            }
            v[k] = csv.f32(ln, names[k + 1], coords[k])?;
        }
        let edge_id = match id_col.map(get) {
            Some(s) if !s.is_empty() => Some(csv.u64(ln, "edge_id", s)?),
            _ => None,
        };
        entry.push(TruthLine {
            line: Line::new(v[0], v[1], v[2], v[3]),
            edge_id,
        });
    }
    Ok(truth)
}

/// Reads a `tracks.csv` or `detections.csv` (see [`parse_lines`]).
pub fn read_lines(path: &Path) -> Result<SystemLines, EvalError> {
    let text = std::fs::read_to_string(path).map_err(|source| EvalError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    parse_lines(&text, path)
}

/// Parses system lines: `frame,track_id,x1,y1,x2,y2,strength` (tracks) or
/// `frame,x1,y1,x2,y2,strength` (detections). The format is told by the header (a
/// `track_id` column means tracks); without a header, by the number of fields of the
/// first row (7 tracks, 6 detections). An empty file (or header only) has no lines.
///
/// ```
/// use snowline::eval::{parse_lines, LinesKind};
/// let s = parse_lines("frame,track_id,x1,y1,x2,y2,strength\n3,7,0,0,20,0,0.5\n",
///     std::path::Path::new("tracks.csv")).unwrap();
/// assert_eq!(s.kind, LinesKind::Tracks);
/// assert_eq!(s.frames[&3][0].track_id, Some(7));
/// ```
pub fn parse_lines(text: &str, file: &Path) -> Result<SystemLines, EvalError> {
    let csv = Csv { file };
    let mut recs = records(text).peekable();
    // column indices: frame, track_id (optional), x1, y1, x2, y2, strength (optional)
    let (kind, cols, id_col, strength_col) = match recs.peek() {
        None => return Ok(SystemLines::empty(LinesKind::Tracks)),
        Some((ln, first)) if is_header(first) => {
            let ln = *ln;
            let need = |name: &str| {
                column(first, name).ok_or_else(|| EvalError::Format {
                    file: file.to_path_buf(),
                    reason: format!(
                        "header on line {ln} has no `{name}` column (expected frame,track_id,x1,y1,x2,y2,strength or frame,x1,y1,x2,y2,strength)"
                    ),
                })
            };
            let cols = [need("frame")?, need("x1")?, need("y1")?, need("x2")?, need("y2")?];
            let id = column(first, "track_id");
            let st = column(first, "strength");
            recs.next();
            let kind = if id.is_some() {
                LinesKind::Tracks
            } else {
                LinesKind::Detections
            };
            (kind, cols, id, st)
        }
        Some((ln, first)) => match first.len() {
            7 => (LinesKind::Tracks, [0, 2, 3, 4, 5], Some(1), Some(6)),
            6 => (LinesKind::Detections, [0, 1, 2, 3, 4], None, Some(5)),
            n => {
                return Err(EvalError::Format {
                    file: file.to_path_buf(),
                    reason: format!(
                        "line {ln} has {n} fields and there is no header: expected 7 (frame,track_id,x1,y1,x2,y2,strength) or 6 (frame,x1,y1,x2,y2,strength)"
                    ),
                })
            }
        },
    };
    let mut out = SystemLines::empty(kind);
    let names = ["frame", "x1", "y1", "x2", "y2"];
    for (ln, f) in recs {
        let get = |k: usize| f.get(k).copied().unwrap_or("");
        let frame = csv.u64(ln, "frame", get(cols[0]))?;
        let mut v = [0.0f32; 4];
        for k in 0..4 {
            v[k] = csv.f32(ln, names[k + 1], get(cols[k + 1]))?;
        }
        let track_id = match id_col {
            Some(c) => Some(csv.u64(ln, "track_id", get(c))?),
            None => None,
        };
        let strength = match strength_col.map(get) {
            Some(s) if !s.is_empty() => csv.f32(ln, "strength", s)?,
            _ => 0.0,
        };
        out.frames.entry(frame).or_default().push(SystemLine {
            line: Line::new(v[0], v[1], v[2], v[3]),
            track_id,
            strength,
        });
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------
// Matching and scoring

/// The one-to-one greedy matching of SPEC §5: `(system index, truth index)` pairs with
/// unsigned similarity ≤ `tau`, accepted in ascending similarity.
///
/// ```
/// use snowline_core::geometry::Line;
/// let a = [Line::new(0.0, 0.0, 40.0, 0.0)];
/// // the same edge with the opposite gradient direction still matches
/// let pairs = snowline::eval::match_lines(&a, &[a[0].reversed()], 3.0);
/// assert_eq!(pairs, vec![(0, 0)]);
/// ```
pub fn match_lines(system: &[Line], truth: &[Line], tau: f32) -> Vec<(usize, usize)> {
    let mut cand: Vec<(f32, usize, usize)> = Vec::new();
    for (i, s) in system.iter().enumerate() {
        for (j, t) in truth.iter().enumerate() {
            let d = similarity_unsigned(s, t);
            if d.is_finite() && d <= tau {
                cand.push((d, i, j));
            }
        }
    }
    cand.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut used_s = vec![false; system.len()];
    let mut used_t = vec![false; truth.len()];
    let mut pairs = Vec::new();
    for (_, i, j) in cand {
        if !used_s[i] && !used_t[j] {
            used_s[i] = true;
            used_t[j] = true;
            pairs.push((i, j));
        }
    }
    pairs
}

/// Counts on one annotated frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct FrameScore {
    /// Frame number.
    pub frame: u64,
    /// Truth lines.
    pub truth: u64,
    /// System lines.
    pub system: u64,
    /// Matched system lines.
    pub tp: u64,
    /// Unmatched system lines.
    pub fp: u64,
    /// Unmatched truth lines.
    #[serde(rename = "fn")]
    pub fn_: u64,
}

/// Scores one frame (frame number 0 in the result).
///
/// ```
/// use snowline_core::geometry::Line;
/// let t = [Line::new(0.0, 0.0, 40.0, 0.0)];
/// let s = snowline::eval::score_frame(&[], &t, 3.0);
/// assert_eq!((s.tp, s.fp, s.fn_), (0, 0, 1));
/// ```
pub fn score_frame(system: &[Line], truth: &[Line], tau: f32) -> FrameScore {
    let tp = match_lines(system, truth, tau).len() as u64;
    FrameScore {
        frame: 0,
        truth: truth.len() as u64,
        system: system.len() as u64,
        tp,
        fp: system.len() as u64 - tp,
        fn_: truth.len() as u64 - tp,
    }
}

/// Track-level figures (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct TrackScore {
    /// Distinct truth edges (identities).
    pub truth_edges: u64,
    /// Where identities came from: `"edge_id"` or `"association"`.
    pub identity_source: &'static str,
    /// Identity switches (`None` for detections, which have no ids).
    pub identity_switches: Option<u64>,
    /// Coverage interruptions.
    pub fragmentations: u64,
    /// Truth edges matched in ≥ 80% of their annotated frames.
    pub mostly_tracked: u64,
    /// Truth edges matched in between 20% and 80%.
    pub partially_tracked: u64,
    /// Truth edges matched in ≤ 20%.
    pub mostly_lost: u64,
    /// 1 − (FN + FP + IDSW) / truth.
    pub mota: Option<f64>,
}

/// The whole evaluation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Score {
    /// Truth lines over the scored frames.
    pub truth: u64,
    /// True positives.
    pub tp: u64,
    /// False positives.
    pub fp: u64,
    /// False negatives.
    #[serde(rename = "fn")]
    pub fn_: u64,
    /// FP / truth.
    pub fp_rate: Option<f64>,
    /// FN / truth.
    pub fn_rate: Option<f64>,
    /// TP / (TP + FP).
    pub precision: Option<f64>,
    /// TP / truth.
    pub recall: Option<f64>,
    /// Harmonic mean of precision and recall.
    pub f1: Option<f64>,
    /// Annotated frames scored.
    pub frames_scored: u64,
    /// FP / frames scored.
    pub fp_per_frame: Option<f64>,
    /// The matching threshold used.
    pub tau: f32,
    /// The kind of system lines scored.
    pub lines: LinesKind,
    /// Track-level figures.
    pub track: TrackScore,
    /// Truth lines and matched truth lines by truth length ([`LENGTH_BUCKETS`]): where
    /// the misses are.
    pub by_length: Vec<LengthBucket>,
    /// The false positives and false negatives by kind (see the module docs).
    pub errors: ErrorKinds,
    /// Per-frame counts (not in the JSON; see `--per-frame`).
    #[serde(skip)]
    pub per_frame: Vec<FrameScore>,
}

/// Factor of τ within which an unmatched line counts as *misplaced* rather than
/// spurious (FP) or absent (FN).
pub const NEAR_FACTOR: f32 = 3.0;

/// Largest unsigned orientation difference (degrees) for an unmatched line to count
/// as a misplaced copy of a line of the other set.
pub const NEAR_ANGLE_DEG: f32 = 10.0;

/// Unsigned orientation difference of two lines, degrees in [0, 90].
fn angle_between(a: &Line, b: &Line) -> f32 {
    let d = (a.theta() - b.theta()).to_degrees().rem_euclid(180.0);
    d.min(180.0 - d)
}

/// Unmatched lines by kind (see the module docs): FP and FN split into classes that
/// sum to them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct ErrorKinds {
    /// FP within τ of a truth line matched to another system line.
    pub fp_duplicate: u64,
    /// FP within 3τ of a truth line, not within τ.
    pub fp_misplaced: u64,
    /// FP with no truth line within 3τ.
    pub fp_spurious: u64,
    /// FN within τ of a system line matched to another truth line.
    pub fn_taken: u64,
    /// FN within 3τ of a system line, not within τ.
    pub fn_misplaced: u64,
    /// FN with no system line within 3τ.
    pub fn_absent: u64,
}

impl ErrorKinds {
    /// Classifies the unmatched lines of one frame, given its one-to-one `pairs`
    /// (system index, truth index) at threshold `tau`.
    pub fn of_frame(system: &[Line], truth: &[Line], pairs: &[(usize, usize)], tau: f32) -> Self {
        // smallest S to any line, and smallest S to a line of nearly the same
        // orientation
        let nearest = |l: &Line, others: &[Line]| {
            others
                .iter()
                .fold((f32::INFINITY, f32::INFINITY), |(any, par), o| {
                    let d = similarity_unsigned(l, o);
                    let par = if angle_between(l, o) <= NEAR_ANGLE_DEG {
                        par.min(d)
                    } else {
                        par
                    };
                    (any.min(d), par)
                })
        };
        // [within τ, misplaced, neither] for the unmatched lines of `lines`
        let near = NEAR_FACTOR * tau;
        let classes = |lines: &[Line], others: &[Line], matched: &dyn Fn(usize) -> bool| {
            let mut c = [0u64; 3];
            for (_, l) in lines.iter().enumerate().filter(|(i, _)| !matched(*i)) {
                let (any, par) = nearest(l, others);
                c[if any <= tau {
                    0
                } else if par <= near {
                    1
                } else {
                    2
                }] += 1;
            }
            c
        };
        let fp = classes(system, truth, &|i| pairs.iter().any(|p| p.0 == i));
        let fn_ = classes(truth, system, &|j| pairs.iter().any(|p| p.1 == j));
        ErrorKinds {
            fp_duplicate: fp[0],
            fp_misplaced: fp[1],
            fp_spurious: fp[2],
            fn_taken: fn_[0],
            fn_misplaced: fn_[1],
            fn_absent: fn_[2],
        }
    }

    fn add(&mut self, o: &ErrorKinds) {
        self.fp_duplicate += o.fp_duplicate;
        self.fp_misplaced += o.fp_misplaced;
        self.fp_spurious += o.fp_spurious;
        self.fn_taken += o.fn_taken;
        self.fn_misplaced += o.fn_misplaced;
        self.fn_absent += o.fn_absent;
    }
}

/// Lower bounds (px) of the truth-length classes of [`Score::by_length`].
pub const LENGTH_BUCKETS: [f32; 4] = [0.0, 20.0, 40.0, 100.0];

/// Truth lines of one length class and how many were matched.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LengthBucket {
    /// Shortest truth length in the class (px); the class ends at the next bound.
    pub from_px: f32,
    /// Truth lines in the class.
    pub truth: u64,
    /// Of them, matched.
    pub matched: u64,
}

fn length_class(l: &Line) -> usize {
    let len = l.length();
    LENGTH_BUCKETS.iter().rposition(|&b| len >= b).unwrap_or(0)
}

fn ratio(a: u64, b: u64) -> Option<f64> {
    (b > 0).then(|| a as f64 / b as f64)
}

/// Identity of each truth line, per annotated frame (same shape as `truth.frames`).
fn truth_identities(truth: &Truth, assoc_tau: f32) -> (Vec<Vec<u64>>, &'static str) {
    let all_ids = truth.frames.values().flatten().all(|t| t.edge_id.is_some());
    if all_ids {
        let ids = truth
            .frames
            .values()
            .map(|v| v.iter().map(|t| t.edge_id.unwrap_or(0)).collect())
            .collect();
        return (ids, "edge_id");
    }
    let mut next = 0u64;
    let mut out: Vec<Vec<u64>> = Vec::new();
    let mut prev: Vec<(Line, u64)> = Vec::new();
    for lines in truth.frames.values() {
        let cur: Vec<Line> = lines.iter().map(|t| t.line).collect();
        let prev_lines: Vec<Line> = prev.iter().map(|p| p.0).collect();
        let mut ids = vec![u64::MAX; cur.len()];
        for (i, j) in match_lines(&cur, &prev_lines, assoc_tau) {
            ids[i] = prev[j].1;
        }
        for id in ids.iter_mut().filter(|id| **id == u64::MAX) {
            *id = next;
            next += 1;
        }
        prev = cur.iter().copied().zip(ids.iter().copied()).collect();
        out.push(ids);
    }
    (out, "association")
}

/// Scores `system` against `truth` with matching threshold `tau` and truth-association
/// threshold `assoc_tau` (used only when the truth has no edge ids).
pub fn score_with(system: &SystemLines, truth: &Truth, tau: f32, assoc_tau: f32) -> Score {
    let (identities, identity_source) = truth_identities(truth, assoc_tau);
    let empty: Vec<SystemLine> = Vec::new();
    let mut per_frame = Vec::with_capacity(truth.frames.len());
    // per truth identity: (frames present, frames matched, last track id, was matched
    // on its previous annotated frame, runs of matches, switches)
    #[derive(Default)]
    struct Edge {
        present: u64,
        matched: u64,
        last_id: Option<u64>,
        prev_matched: bool,
        runs: u64,
        switches: u64,
    }
    let mut edges: BTreeMap<u64, Edge> = BTreeMap::new();
    let mut by_length: Vec<LengthBucket> = LENGTH_BUCKETS
        .iter()
        .map(|&from_px| LengthBucket {
            from_px,
            truth: 0,
            matched: 0,
        })
        .collect();
    let mut errors = ErrorKinds::default();
    for ((&frame, tl), ids) in truth.frames.iter().zip(&identities) {
        let sl = system.frames.get(&frame).unwrap_or(&empty);
        let s: Vec<Line> = sl.iter().map(|x| x.line).collect();
        let t: Vec<Line> = tl.iter().map(|x| x.line).collect();
        let pairs = match_lines(&s, &t, tau);
        let tp = pairs.len() as u64;
        errors.add(&ErrorKinds::of_frame(&s, &t, &pairs, tau));
        per_frame.push(FrameScore {
            frame,
            truth: t.len() as u64,
            system: s.len() as u64,
            tp,
            fp: s.len() as u64 - tp,
            fn_: t.len() as u64 - tp,
        });
        let mut match_of = vec![None; t.len()];
        for &(i, j) in &pairs {
            match_of[j] = Some(i);
        }
        for (l, m) in t.iter().zip(&match_of) {
            let b = &mut by_length[length_class(l)];
            b.truth += 1;
            b.matched += u64::from(m.is_some());
        }
        // one status per identity and frame (a truth edge may be split into pieces
        // that share its id): matched if any piece is, to its first matched track
        let mut status: BTreeMap<u64, Option<Option<u64>>> = BTreeMap::new();
        for (j, &id) in ids.iter().enumerate() {
            let m = match_of[j].map(|i| sl[i].track_id);
            let st = status.entry(id).or_insert(None);
            if st.is_none() {
                *st = m;
            }
        }
        for (id, m) in status {
            let e = edges.entry(id).or_default();
            e.present += 1;
            match m {
                Some(track_id) => {
                    e.matched += 1;
                    if !e.prev_matched {
                        e.runs += 1;
                    }
                    e.prev_matched = true;
                    if let Some(tid) = track_id {
                        if e.last_id.is_some_and(|l| l != tid) {
                            e.switches += 1;
                        }
                        e.last_id = Some(tid);
                    }
                }
                None => e.prev_matched = false,
            }
        }
    }
    let sum = |f: fn(&FrameScore) -> u64| per_frame.iter().map(f).sum::<u64>();
    let (truth_n, tp, fp, fn_) = (
        sum(|f| f.truth),
        sum(|f| f.tp),
        sum(|f| f.fp),
        sum(|f| f.fn_),
    );
    let frames_scored = per_frame.len() as u64;
    let precision = ratio(tp, tp + fp);
    let recall = ratio(tp, truth_n);
    let f1 = match (precision, recall) {
        (Some(p), Some(r)) if p + r > 0.0 => Some(2.0 * p * r / (p + r)),
        (Some(_), Some(_)) => Some(0.0),
        _ => None,
    };
    let mut track = TrackScore {
        truth_edges: edges.len() as u64,
        identity_source,
        ..TrackScore::default()
    };
    for e in edges.values() {
        track.fragmentations += e.runs.saturating_sub(1);
        let frac = e.matched as f64 / e.present.max(1) as f64;
        if frac >= 0.8 {
            track.mostly_tracked += 1;
        } else if frac <= 0.2 {
            track.mostly_lost += 1;
        } else {
            track.partially_tracked += 1;
        }
    }
    let idsw: u64 = edges.values().map(|e| e.switches).sum();
    if system.kind == LinesKind::Tracks {
        track.identity_switches = Some(idsw);
    }
    track.mota = (truth_n > 0)
        .then(|| 1.0 - (fn_ + fp + track.identity_switches.unwrap_or(0)) as f64 / truth_n as f64);
    Score {
        truth: truth_n,
        tp,
        fp,
        fn_,
        fp_rate: ratio(fp, truth_n),
        fn_rate: ratio(fn_, truth_n),
        precision,
        recall,
        f1,
        frames_scored,
        fp_per_frame: ratio(fp, frames_scored),
        tau,
        lines: system.kind,
        track,
        by_length,
        errors,
        per_frame,
    }
}

/// Scores `system` against `truth` with threshold `tau` (association threshold
/// [`ASSOC_TAU_FACTOR`]·τ).
pub fn score(system: &SystemLines, truth: &Truth, tau: f32) -> Score {
    score_with(system, truth, tau, ASSOC_TAU_FACTOR * tau)
}

/// The per-frame CSV: `frame,truth,system,tp,fp,fn`.
pub fn per_frame_csv(score: &Score) -> String {
    let mut s = String::from("frame,truth,system,tp,fp,fn\n");
    for f in &score.per_frame {
        s.push_str(&format!(
            "{},{},{},{},{},{}\n",
            f.frame, f.truth, f.system, f.tp, f.fp, f.fn_
        ));
    }
    s
}

// ---------------------------------------------------------------------------------
// Command line

/// Arguments of `snowline eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// Ground truth: `frame,x1,y1,x2,y2[,edge_id]`, empty coordinates for an annotated
    /// frame without lines.
    #[arg(long)]
    pub truth: PathBuf,
    /// System lines: `tracks.csv` or `detections.csv` (told apart by the header).
    #[arg(long)]
    pub lines: PathBuf,
    /// Matching threshold τ in pixels (default 3.0, the thesis's value at 340 px).
    #[arg(long, conflicts_with = "width")]
    pub tau: Option<f32>,
    /// Frame width in pixels: τ = 3.0 · W / 340.
    #[arg(long)]
    pub width: Option<u32>,
    /// Truth-association threshold in pixels when the truth has no edge ids
    /// (default 10 τ).
    #[arg(long)]
    pub assoc_tau: Option<f32>,
    /// Write per-frame counts here (`frame,truth,system,tp,fp,fn`).
    #[arg(long)]
    pub per_frame: Option<PathBuf>,
    /// Plot false positives and false negatives over time here (.png or .svg).
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

/// Runs `snowline eval`.
pub fn main(args: EvalArgs) -> CliResult {
    let tau = match (args.tau, args.width) {
        (Some(t), _) => t,
        (None, Some(w)) => tau_for_width(w),
        (None, None) => TAU_AT_340,
    };
    if !(tau.is_finite() && tau >= 0.0) {
        return Err(CliError(format!(
            "--tau must be a finite number ≥ 0, not {tau}"
        )));
    }
    let assoc_tau = args.assoc_tau.unwrap_or(ASSOC_TAU_FACTOR * tau);
    let truth = read_truth(&args.truth)?;
    let system = read_lines(&args.lines)?;
    if truth.frames.is_empty() {
        eprintln!(
            "snowline eval: note: {} has no annotated frames; nothing is scored",
            args.truth.display()
        );
    } else if !system.frames.is_empty()
        && !system.frames.keys().any(|f| truth.frames.contains_key(f))
    {
        eprintln!(
            "snowline eval: note: no frame of {} is annotated in {} (frame numbers start at 0 in both?)",
            args.lines.display(),
            args.truth.display()
        );
    }
    let score = score_with(&system, &truth, tau, assoc_tau);
    if let Some(p) = &args.per_frame {
        std::fs::write(p, per_frame_csv(&score))
            .map_err(|e| CliError(format!("writing {}: {e}", p.display())))?;
    }
    if let Some(p) = &args.plot {
        crate::plot::errors_over_time(
            p,
            "errors per annotated frame",
            &[("system", &score.per_frame)],
        )
        .map_err(|e| CliError(format!("writing {}: {e}", p.display())))?;
    }
    // a closed stdout (`snowline eval … | head -c0`) is not an error
    crate::run::print_stdout(&format!("{}\n", serde_json::to_string(&score)?))?;
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn h(y: f32, x1: f32, x2: f32) -> Line {
        Line::new(x1, y, x2, y)
    }

    fn sys(kind: LinesKind, rows: &[(u64, Option<u64>, Line)]) -> SystemLines {
        let mut s = SystemLines::empty(kind);
        for &(f, id, line) in rows {
            s.frames.entry(f).or_default().push(SystemLine {
                line,
                track_id: id,
                strength: 1.0,
            });
        }
        s
    }

    fn truth(rows: &[(u64, Option<Line>, Option<u64>)]) -> Truth {
        let mut t = Truth::default();
        for &(f, l, id) in rows {
            let e = t.frames.entry(f).or_default();
            if let Some(line) = l {
                e.push(TruthLine { line, edge_id: id });
            }
        }
        t
    }

    #[test]
    fn misses_are_counted_by_truth_length() {
        // truth of 15, 30, 60 and 150 px on one frame; the system finds the 150 px one
        // and a 30 px line far from everything
        let t = truth(&[
            (0, Some(h(10.0, 0.0, 15.0)), None),
            (0, Some(h(30.0, 0.0, 30.0)), None),
            (0, Some(h(50.0, 0.0, 60.0)), None),
            (0, Some(h(70.0, 0.0, 150.0)), None),
        ]);
        let s = sys(
            LinesKind::Detections,
            &[
                (0, None, h(70.5, 2.0, 149.0)),
                (0, None, h(120.0, 0.0, 30.0)),
            ],
        );
        let sc = score(&s, &t, 3.0);
        let got: Vec<(f32, u64, u64)> = sc
            .by_length
            .iter()
            .map(|b| (b.from_px, b.truth, b.matched))
            .collect();
        assert_eq!(
            got,
            vec![(0.0, 1, 0), (20.0, 1, 0), (40.0, 1, 0), (100.0, 1, 1)]
        );
        assert_eq!(sc.by_length.iter().map(|b| b.truth).sum::<u64>(), sc.truth);
        assert_eq!(sc.by_length.iter().map(|b| b.matched).sum::<u64>(), sc.tp);
    }

    #[test]
    fn identical_line_matches_and_parallel_line_beyond_tau_does_not() {
        let t = [h(10.0, 0.0, 100.0)];
        assert_eq!(score_frame(&t, &t, 3.0).tp, 1);
        // a parallel line 2.9 px away: area per unit length 2.9 ≤ 3
        let near = score_frame(&[h(12.9, 0.0, 100.0)], &t, 3.0);
        assert_eq!((near.tp, near.fp, near.fn_), (1, 0, 0));
        // 3.1 px away: beyond τ
        let far = score_frame(&[h(13.1, 0.0, 100.0)], &t, 3.0);
        assert_eq!((far.tp, far.fp, far.fn_), (0, 1, 1));
    }

    #[test]
    fn tau_boundary_is_inclusive_and_scales_with_width() {
        let t = [h(10.0, 0.0, 100.0)];
        let s = [h(13.0, 0.0, 100.0)];
        let d = similarity_unsigned(&s[0], &t[0]);
        assert!((d - 3.0).abs() < 1e-4, "similarity {d}");
        assert_eq!(score_frame(&s, &t, d).tp, 1);
        assert_eq!(score_frame(&s, &t, d - 1e-3).tp, 0);
        // at 680 px τ doubles: a 5 px offset matches
        let s5 = [h(15.0, 0.0, 100.0)];
        assert_eq!(score_frame(&s5, &t, tau_for_width(340)).tp, 0);
        assert_eq!(score_frame(&s5, &t, tau_for_width(680)).tp, 1);
    }

    #[test]
    fn duplicate_system_lines_give_one_tp_and_one_fp() {
        let t = [h(10.0, 0.0, 100.0)];
        let s = [h(10.5, 0.0, 100.0), h(10.0, 0.0, 100.0)];
        let f = score_frame(&s, &t, 3.0);
        assert_eq!((f.tp, f.fp, f.fn_), (1, 1, 0));
        // the closer one wins
        assert_eq!(match_lines(&s, &t, 3.0), vec![(1, 0)]);
    }

    #[test]
    fn unmatched_lines_are_classed_duplicate_misplaced_spurious_taken_absent() {
        // truth: T0 y=10, T1 y=50, T2 a copy of T0, T3 y=100, T4 y=300 (all 0..100)
        let t = [
            h(10.0, 0.0, 100.0),
            h(50.0, 0.0, 100.0),
            h(10.0, 0.0, 100.0),
            h(100.0, 0.0, 100.0),
            h(300.0, 0.0, 100.0),
        ];
        // system: S0 on T0, S1 7 px off T1, S2 far from all, S3 on T3, S4 1 px off T3
        let s = [
            h(10.0, 0.0, 100.0),
            h(57.0, 0.0, 100.0),
            h(150.0, 0.0, 100.0),
            h(100.0, 0.0, 100.0),
            h(101.0, 0.0, 100.0),
        ];
        let pairs = match_lines(&s, &t, 3.0);
        assert_eq!(pairs, vec![(0, 0), (3, 3)]);
        let k = ErrorKinds::of_frame(&s, &t, &pairs, 3.0);
        let want = ErrorKinds {
            fp_duplicate: 1, // S4: within τ of T3, which S3 took
            fp_misplaced: 1, // S1: 7 px from T1, 3 < 7 ≤ 9
            fp_spurious: 1,  // S2
            fn_taken: 1,     // T2: S0 is on it but matched T0
            fn_misplaced: 1, // T1
            fn_absent: 1,    // T4
        };
        assert_eq!(k, want);
        // the boundary of "misplaced" is inclusive at 3τ
        let k = ErrorKinds::of_frame(&[h(19.0, 0.0, 100.0)], &[h(10.0, 0.0, 100.0)], &[], 3.0);
        assert_eq!((k.fp_misplaced, k.fn_misplaced), (1, 1));
        let k = ErrorKinds::of_frame(&[h(19.5, 0.0, 100.0)], &[h(10.0, 0.0, 100.0)], &[], 3.0);
        assert_eq!((k.fp_spurious, k.fn_absent), (1, 1));
        // a line crossing the truth at 20° in its middle is within 3τ (S ≈ 8.8 by the
        // two triangles) but is not a misplaced copy of it; one at 8° crossing near its
        // end (S ≈ 5.3) is
        let t20 = Line::new(0.0, -18.2, 100.0, 18.2);
        assert!((20.0 - angle_between(&t20, &h(0.0, 0.0, 100.0))).abs() < 0.1);
        let d = similarity_unsigned(&t20, &h(0.0, 0.0, 100.0));
        assert!(d > 3.0 && d <= 9.0, "{d}");
        let k = ErrorKinds::of_frame(&[t20], &[h(0.0, 0.0, 100.0)], &[], 3.0);
        assert_eq!((k.fp_spurious, k.fn_absent), (1, 1));
        let t8 = Line::new(0.0, 5.0 - 7.0, 100.0, 5.0 + 7.0);
        let d = similarity_unsigned(&t8, &h(0.0, 0.0, 100.0));
        assert!(d > 3.0 && d <= 9.0, "{d}");
        let k = ErrorKinds::of_frame(&[t8], &[h(0.0, 0.0, 100.0)], &[], 3.0);
        assert_eq!((k.fp_misplaced, k.fn_misplaced), (1, 1));
        // over a clip the classes sum to FP and FN
        let sc = score(
            &sys(
                LinesKind::Detections,
                &s.iter().map(|l| (0, None, *l)).collect::<Vec<_>>(),
            ),
            &truth(&t.iter().map(|l| (0, Some(*l), None)).collect::<Vec<_>>()),
            3.0,
        );
        let e = sc.errors;
        assert_eq!(e.fp_duplicate + e.fp_misplaced + e.fp_spurious, sc.fp);
        assert_eq!(e.fn_taken + e.fn_misplaced + e.fn_absent, sc.fn_);
        assert_eq!(e, want);
    }

    #[test]
    fn duplicate_truth_lines_give_one_tp_and_one_fn() {
        let t = [h(10.0, 0.0, 100.0), h(10.0, 0.0, 100.0)];
        let f = score_frame(&[h(10.0, 0.0, 100.0)], &t, 3.0);
        assert_eq!((f.tp, f.fp, f.fn_), (1, 0, 1));
    }

    #[test]
    fn greedy_takes_closest_pair_first() {
        // system line a is near both truths, b only near truth 0: ascending order
        // pairs a with truth 0 (closest) and leaves b unmatched.
        let t = [h(10.0, 0.0, 100.0), h(12.5, 0.0, 100.0)];
        let s = [h(10.2, 0.0, 100.0), h(12.0, 0.0, 100.0)];
        let pairs = match_lines(&s, &t, 3.0);
        assert_eq!(pairs, vec![(0, 0), (1, 1)]);
    }

    #[test]
    fn crossing_lines_do_not_match_each_other() {
        // an X: orientations 90° apart are dissimilar (infinite S)
        let t = [Line::new(0.0, 0.0, 50.0, 50.0)];
        let s = [Line::new(0.0, 50.0, 50.0, 0.0)];
        let f = score_frame(&s, &t, 3.0);
        assert_eq!((f.tp, f.fp, f.fn_), (0, 1, 1));
        // each crossing line matches its own copy
        let both = [t[0], s[0]];
        let f = score_frame(&[s[0], t[0]], &both, 3.0);
        assert_eq!((f.tp, f.fp, f.fn_), (2, 0, 0));
    }

    #[test]
    fn slightly_crossing_lines_match_by_triangle_area() {
        // two long lines crossing at their centres at a small angle: small area
        let t = [Line::new(0.0, 10.0, 100.0, 10.0)];
        let s = [Line::new(0.0, 9.0, 100.0, 11.0)];
        assert_eq!(score_frame(&s, &t, 3.0).tp, 1);
    }

    #[test]
    fn empty_frames_count_fp_and_fn() {
        let t = truth(&[(0, None, None), (10, Some(h(5.0, 0.0, 50.0)), None)]);
        let s = sys(
            LinesKind::Detections,
            &[(0, None, h(20.0, 0.0, 50.0)), (0, None, h(40.0, 0.0, 50.0))],
        );
        let sc = score(&s, &t, 3.0);
        assert_eq!((sc.truth, sc.tp, sc.fp, sc.fn_), (1, 0, 2, 1));
        assert_eq!(sc.frames_scored, 2);
        assert_eq!(sc.fp_rate, Some(2.0));
        assert_eq!(sc.fp_per_frame, Some(1.0));
        assert_eq!(sc.precision, Some(0.0));
    }

    #[test]
    fn unannotated_frames_are_ignored() {
        let t = truth(&[(10, Some(h(5.0, 0.0, 50.0)), None)]);
        let s = sys(LinesKind::Detections, &[(9, None, h(30.0, 0.0, 50.0))]);
        let sc = score(&s, &t, 3.0);
        assert_eq!((sc.tp, sc.fp, sc.fn_), (0, 0, 1));
    }

    #[test]
    fn truth_against_itself_is_all_true_positives() {
        let text = "frame,x1,y1,x2,y2,edge_id\n0,0,10,100,10,1\n0,0,40,100,40,2\n\
                    0,20,0,20,100,3\n10,0,12,100,12,1\n20,,,,\n";
        let t = parse_truth(text, Path::new("t.csv")).unwrap();
        let mut s = SystemLines::empty(LinesKind::Tracks);
        for (&f, lines) in &t.frames {
            for l in lines {
                s.frames.entry(f).or_default().push(SystemLine {
                    line: l.line,
                    track_id: l.edge_id,
                    strength: 1.0,
                });
            }
        }
        let sc = score(&s, &t, 3.0);
        assert_eq!((sc.truth, sc.tp, sc.fp, sc.fn_), (4, 4, 0, 0));
        assert_eq!(
            (sc.precision, sc.recall, sc.f1),
            (Some(1.0), Some(1.0), Some(1.0))
        );
        assert_eq!(sc.track.identity_switches, Some(0));
        assert_eq!(sc.track.mostly_tracked, 3);
        assert_eq!(sc.track.mota, Some(1.0));
        assert_eq!(sc.frames_scored, 3);
    }

    #[test]
    fn truth_against_nothing_is_all_false_negatives() {
        let t = truth(&[
            (0, Some(h(10.0, 0.0, 100.0)), Some(1)),
            (10, Some(h(10.0, 0.0, 100.0)), Some(1)),
            (10, Some(h(50.0, 0.0, 100.0)), Some(2)),
        ]);
        let sc = score(&SystemLines::empty(LinesKind::Tracks), &t, 3.0);
        assert_eq!((sc.truth, sc.tp, sc.fp, sc.fn_), (3, 0, 0, 3));
        assert_eq!(sc.fn_rate, Some(1.0));
        assert_eq!(sc.precision, None);
        assert_eq!(sc.track.mostly_lost, 2);
        assert_eq!(sc.track.mota, Some(0.0));
    }

    #[test]
    fn identity_switch_and_fragmentation_are_counted() {
        let e = h(10.0, 0.0, 100.0);
        let t = truth(&[
            (0, Some(e), Some(5)),
            (10, Some(e), Some(5)),
            (20, Some(e), Some(5)),
            (30, Some(e), Some(5)),
            (40, Some(e), Some(5)),
        ]);
        // track 1 on 0 and 10, nothing on 20, track 2 on 30 and 40
        let s = sys(
            LinesKind::Tracks,
            &[
                (0, Some(1), e),
                (10, Some(1), e),
                (30, Some(2), e),
                (40, Some(2), e),
            ],
        );
        let sc = score(&s, &t, 3.0);
        assert_eq!(sc.track.identity_switches, Some(1));
        assert_eq!(sc.track.fragmentations, 1);
        assert_eq!(sc.track.partially_tracked, 0);
        assert_eq!(sc.track.mostly_tracked, 1); // 4 of 5 = 80%
        assert_eq!(sc.track.mota, Some(1.0 - (1.0 + 0.0 + 1.0) / 5.0));
    }

    #[test]
    fn pieces_of_one_edge_count_once_per_frame() {
        let t = truth(&[
            (0, Some(h(10.0, 0.0, 40.0)), Some(3)),
            (0, Some(h(10.0, 60.0, 100.0)), Some(3)),
            (10, Some(h(10.0, 0.0, 40.0)), Some(3)),
            (10, Some(h(10.0, 60.0, 100.0)), Some(3)),
        ]);
        // only the left piece is covered, by the same track on both frames
        let s = sys(
            LinesKind::Tracks,
            &[
                (0, Some(1), h(10.0, 0.0, 40.0)),
                (10, Some(1), h(10.0, 0.0, 40.0)),
            ],
        );
        let sc = score(&s, &t, 3.0);
        assert_eq!(sc.track.truth_edges, 1);
        assert_eq!(sc.track.fragmentations, 0);
        assert_eq!(sc.track.mostly_tracked, 1);
        assert_eq!((sc.tp, sc.fn_), (2, 2));
    }

    #[test]
    fn truth_without_ids_is_associated_across_frames() {
        // the edge drifts 4 px between annotated frames: associated (10 τ), so one edge
        let t = truth(&[
            (0, Some(h(10.0, 0.0, 100.0)), None),
            (10, Some(h(14.0, 0.0, 100.0)), None),
            (20, Some(h(18.0, 0.0, 100.0)), None),
            (20, Some(Line::new(50.0, 0.0, 50.0, 100.0)), None),
        ]);
        let sc = score(&SystemLines::empty(LinesKind::Detections), &t, 3.0);
        assert_eq!(sc.track.identity_source, "association");
        assert_eq!(sc.track.truth_edges, 2);
        assert_eq!(sc.track.identity_switches, None);
    }

    #[test]
    fn readers_report_file_line_and_field() {
        let p = Path::new("x.csv");
        let e = parse_truth("frame,x1,y1,x2,y2\n0,1,2,3,4\n5,1,abc,3,4\n", p).unwrap_err();
        let m = e.to_string();
        assert!(
            m.contains("x.csv") && m.contains("line 3") && m.contains("y1"),
            "{m}"
        );
        let e = parse_truth("frame,x1,y1,x2,y2\n0,1,,3,4\n", p).unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
        let e =
            parse_lines("frame,track_id,x1,y1,x2,y2,strength\n1,-2,0,0,1,1,0\n", p).unwrap_err();
        assert!(e.to_string().contains("track_id"), "{e}");
        let e = parse_lines("1,2,3\n", p).unwrap_err();
        assert!(e.to_string().contains("3 fields"), "{e}");
        let e = parse_lines("frame,x1,y1,x2,y2\n1,NaN,0,1,1\n", p).unwrap_err();
        assert!(e.to_string().contains("not finite"), "{e}");
        let e = parse_truth("frame,a,b\n", p).unwrap_err();
        assert!(e.to_string().contains("x1"), "{e}");
    }

    #[test]
    fn readers_do_not_panic_on_garbage() {
        let p = Path::new("g.csv");
        let samples = [
            "",
            "\n\n",
            "frame",
            "frame,x1,y1,x2,y2,strength\n,,,,,\n",
            ",,,,\n",
            "\u{feff}x",
            "frame,track_id,x1,y1,x2,y2,strength\n1,2,3\n",
            "1,2,3,4,5,6,7,8\n",
            "frame,x1,y1,x2,y2\n99999999999999999999999,1,1,1,1\n",
            "\r\n\r\n0,1,2,3,4\r\n",
        ];
        for s in samples {
            let _ = parse_truth(s, p);
            let _ = parse_lines(s, p);
        }
        // headerless detections and truth rows
        let d = parse_lines("4,1,2,3,4,0.5\n", p).unwrap();
        assert_eq!(d.kind, LinesKind::Detections);
        let t = parse_truth("4,1,2,30,4,9\n", p).unwrap();
        assert_eq!(t.frames[&4][0].edge_id, Some(9));
    }

    #[test]
    fn per_frame_csv_lists_every_annotated_frame() {
        let t = truth(&[(0, None, None), (10, Some(h(5.0, 0.0, 50.0)), None)]);
        let sc = score(&SystemLines::empty(LinesKind::Tracks), &t, 3.0);
        assert_eq!(
            per_frame_csv(&sc),
            "frame,truth,system,tp,fp,fn\n0,0,0,0,0,0\n10,1,0,0,0,1\n"
        );
    }

    #[test]
    fn json_has_the_spec_fields() {
        let t = truth(&[(0, Some(h(5.0, 0.0, 50.0)), None)]);
        let sc = score(&SystemLines::empty(LinesKind::Tracks), &t, 3.0);
        let v: serde_json::Value = serde_json::to_value(&sc).unwrap();
        for k in [
            "truth",
            "tp",
            "fp",
            "fn",
            "fp_rate",
            "fn_rate",
            "precision",
            "recall",
            "f1",
            "frames_scored",
            "fp_per_frame",
        ] {
            assert!(v.get(k).is_some(), "missing {k}");
        }
        assert_eq!(v["fn"], 1);
    }
}
