//! Gabor edge strength of a segment, and the modified Gabor (SPEC §3.6, thesis §3.2.4,
//! eq. 3.2, Algorithm 5).
//!
//! STUB: the interface is fixed by the foundation; the filters land with the
//! line-detector issue.

use crate::geometry::Line;
use crate::image::ImageView;

/// Gabor strength G of `line` in `img`: ≈ c for an ideal step edge of contrast c (0..1),
/// positive when the bright side is on the side of the bright-side normal.
pub fn strength(_img: ImageView<'_, u8>, _line: &Line) -> f32 {
    0.0
}

/// Modified Gabor strength (Algorithm 5): the 70th percentile of k small filters'
/// responses along the line divided by the full filter's response (≈ 1 for a long
/// uniform edge, low for a snow blob).
pub fn modified_strength(_img: ImageView<'_, u8>, _line: &Line) -> f32 {
    0.0
}
