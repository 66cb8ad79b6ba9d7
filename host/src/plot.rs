//! Plots (not built yet).

use crate::eval::FrameScore;
use std::path::Path;

/// Plots false positives and false negatives per annotated frame for each named series.
pub fn errors_over_time(
    path: &Path,
    _title: &str,
    _series: &[(&str, &[FrameScore])],
) -> Result<(), String> {
    Err(format!("{}: plotting is not built yet", path.display()))
}
