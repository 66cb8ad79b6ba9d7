//! Line similarity S(A, B) (SPEC §3.7, thesis §3.2.5): area per unit length between two
//! segments; 0 for collinear, infinite for dissimilar.
//!
//! STUB: the interface is fixed by the foundation; the measure lands with the
//! line-detector issue.

use crate::geometry::Line;

/// Signed similarity (orientations compared over 0–360°).
pub fn similarity(_a: &Line, _b: &Line) -> f32 {
    f32::INFINITY
}

/// Unsigned similarity (orientations compared modulo 180°), used by scoring.
pub fn similarity_unsigned(_a: &Line, _b: &Line) -> f32 {
    f32::INFINITY
}
