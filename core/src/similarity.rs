//! Line similarity S(A, B) (SPEC §3.7, thesis §3.2.5): "area per unit length" between two
//! segments; 0 for collinear segments, larger for less similar ones, and infinite for
//! segments that are plainly different.
//!
//! 1. **Filter.** S = ∞ when the orientations differ by more than 45°, or when the centres
//!    are farther apart than half the sum of the lengths (the segments cannot overlap).
//! 2. **Area.** Otherwise S is the area of the quadrilateral A.p1, A.p2, B.p2, B.p1
//!    divided by the mean length (|A| + |B|) / 2. When the quadrilateral is a "bow tie"
//!    (the two segments cross, or the two connecting sides cross) its area is the sum
//!    of the two triangles' areas, not the signed shoelace area (which would cancel).
//!
//! Two variants:
//! - [`similarity`]: orientations compared over 0–360°, so the top and bottom edges of a
//!   bar (opposite bright sides, see [`crate::geometry`]) are dissimilar. The tracker
//!   uses this one.
//! - [`similarity_unsigned`]: orientations compared modulo 180° (gradient direction
//!   ignored); B is reversed first when it points the other way, so the quadrilateral
//!   pairs the right endpoints. The scoring protocol (SPEC §5) uses this one.
//!
//! Examples (hand-worked, and tested below): two parallel segments of equal length L
//! side by side at distance d form an L×d rectangle: S = L·d / L = d.
//!
//! ```
//! use snowline_core::geometry::Line;
//! use snowline_core::similarity::{similarity, similarity_unsigned};
//! let a = Line::new(0.0, 0.0, 10.0, 0.0);
//! let b = Line::new(0.0, 2.0, 10.0, 2.0);
//! assert!((similarity(&a, &b) - 2.0).abs() < 1e-5);
//! // the same line with the other bright side: dissimilar signed, similar unsigned
//! assert_eq!(similarity(&a, &b.reversed()), f32::INFINITY);
//! assert!((similarity_unsigned(&a, &b.reversed()) - 2.0).abs() < 1e-5);
//! ```
//!
//! Cost: a few dozen flops and one `atan2` per segment, no allocation. Degenerate input
//! (non-finite coordinates, zero mean length) gives ∞, never NaN.

use crate::geometry::Line;
use crate::math;

/// Largest orientation difference (radians) of similar segments: 45°.
pub const MAX_ANGLE: f32 = core::f32::consts::FRAC_PI_4;

/// Signed similarity (orientations compared over 0–360°); [`f32::INFINITY`] when
/// dissimilar.
pub fn similarity(a: &Line, b: &Line) -> f32 {
    if !a.is_finite() || !b.is_finite() {
        return f32::INFINITY;
    }
    let d = math::abs(math::wrap_pi(a.theta() - b.theta()));
    if d > MAX_ANGLE {
        return f32::INFINITY;
    }
    area_per_length(a, b)
}

/// Unsigned similarity (orientations compared modulo 180°), used by scoring;
/// [`f32::INFINITY`] when dissimilar.
pub fn similarity_unsigned(a: &Line, b: &Line) -> f32 {
    if !a.is_finite() || !b.is_finite() {
        return f32::INFINITY;
    }
    let d = math::abs(math::wrap_pi(a.theta() - b.theta()));
    if d <= MAX_ANGLE {
        area_per_length(a, b)
    } else if core::f32::consts::PI - d <= MAX_ANGLE {
        area_per_length(a, &b.reversed())
    } else {
        f32::INFINITY
    }
}

/// Step 1's distance filter and step 2, for segments already known to point roughly the
/// same way.
fn area_per_length(a: &Line, b: &Line) -> f32 {
    let (la, lb) = (a.length(), b.length());
    let mean = 0.5 * (la + lb);
    if mean.is_nan() || mean <= 1e-6 {
        return f32::INFINITY;
    }
    let (ax, ay) = a.centre();
    let (bx, by) = b.centre();
    if math::hypot(ax - bx, ay - by) > mean {
        return f32::INFINITY;
    }
    let s = quad_area((a.x1, a.y1), (a.x2, a.y2), (b.x2, b.y2), (b.x1, b.y1)) / mean;
    if s.is_finite() {
        s
    } else {
        f32::INFINITY
    }
}

type P = (f32, f32);

/// Twice the signed area of triangle p q r.
#[inline]
fn cross(p: P, q: P, r: P) -> f32 {
    (q.0 - p.0) * (r.1 - p.1) - (q.1 - p.1) * (r.0 - p.0)
}

/// Area of triangle p q r.
#[inline]
fn tri(p: P, q: P, r: P) -> f32 {
    0.5 * math::abs(cross(p, q, r))
}

/// The sides of p1 and p2 from the line q1q2 (d1, d2) when segments p1p2 and q1q2
/// properly cross (each pair of ends strictly on opposite sides of the other's line).
#[inline]
fn cross_sides(p1: P, p2: P, q1: P, q2: P) -> Option<(f32, f32)> {
    let d1 = cross(q1, q2, p1);
    let d2 = cross(q1, q2, p2);
    let d3 = cross(p1, p2, q1);
    let d4 = cross(p1, p2, q2);
    let opposite = |a: f32, b: f32| a > 0.0 && b < 0.0 || a < 0.0 && b > 0.0;
    (opposite(d1, d2) && opposite(d3, d4)).then_some((d1, d2))
}

/// True when segments p1p2 and q1q2 properly cross (the test of [`similarity`]'s
/// crossing case; touching or collinear segments do not).
pub(crate) fn segments_cross(p1: P, p2: P, q1: P, q2: P) -> bool {
    cross_sides(p1, p2, q1, q2).is_some()
}

/// The crossing point of segments p1p2 and q1q2 when they properly cross.
fn crossing(p1: P, p2: P, q1: P, q2: P) -> Option<P> {
    let (d1, d2) = cross_sides(p1, p2, q1, q2)?;
    // p1 + t (p2 − p1) with t = d1 / (d1 − d2) in (0, 1)
    let t = d1 / (d1 - d2);
    Some((p1.0 + t * (p2.0 - p1.0), p1.1 + t * (p2.1 - p1.1)))
}

/// Area enclosed by the closed polygon p0 p1 p2 p3, counting both lobes of a bow tie.
fn quad_area(p0: P, p1: P, p2: P, p3: P) -> f32 {
    // sides p0p1 and p2p3 (the two segments) cross: lobes p0 X p3 and X p1 p2
    if let Some(x) = crossing(p0, p1, p2, p3) {
        return tri(p0, x, p3) + tri(x, p1, p2);
    }
    // sides p1p2 and p3p0 (the connecting sides) cross: lobes p0 p1 X and X p2 p3
    if let Some(x) = crossing(p1, p2, p3, p0) {
        return tri(p0, p1, x) + tri(x, p2, p3);
    }
    // simple polygon: shoelace
    0.5 * math::abs(cross(p0, p1, p2) + cross(p0, p2, p3))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f32, b: f32) -> bool {
        math::abs(a - b) < 1e-4
    }

    #[test]
    fn collinear_segments_have_zero_similarity() {
        let a = Line::new(0.0, 0.0, 10.0, 0.0);
        let b = Line::new(4.0, 0.0, 12.0, 0.0);
        assert!(close(similarity(&a, &b), 0.0));
        assert!(close(similarity(&a, &a), 0.0));
        // diagonal, overlapping
        let c = Line::new(1.0, 1.0, 9.0, 9.0);
        let d = Line::new(3.0, 3.0, 11.0, 11.0);
        assert!(close(similarity(&c, &d), 0.0));
        assert!(close(similarity_unsigned(&c, &d.reversed()), 0.0));
    }

    #[test]
    fn parallel_offset_equal_length_gives_offset() {
        for d in [0.5f32, 1.0, 2.0, 3.0, 4.5] {
            let a = Line::new(10.0, 20.0, 30.0, 20.0);
            let b = Line::new(10.0, 20.0 + d, 30.0, 20.0 + d);
            assert!(
                close(similarity(&a, &b), d),
                "d={d}: {}",
                similarity(&a, &b)
            );
            assert!(close(similarity(&b, &a), d));
            // rotated by 30°: same answer
            let (s, c) = math::sin_cos(core::f32::consts::FRAC_PI_6);
            let rot = |x: f32, y: f32| (c * x - s * y, s * x + c * y);
            let (p, q) = (rot(10.0, 20.0), rot(30.0, 20.0));
            let (r, t) = (rot(10.0, 20.0 + d), rot(30.0, 20.0 + d));
            let ar = Line::new(p.0, p.1, q.0, q.1);
            let br = Line::new(r.0, r.1, t.0, t.1);
            assert!(close(similarity(&ar, &br), d));
        }
    }

    #[test]
    fn shifted_parallel_segment_uses_parallelogram_area() {
        // equal length 10, offset 2, shifted 4 along: parallelogram of area 20 -> 2
        let a = Line::new(0.0, 0.0, 10.0, 0.0);
        let b = Line::new(4.0, 2.0, 14.0, 2.0);
        assert!(close(similarity(&a, &b), 2.0));
        // unequal lengths 10 and 6 at offset 2: trapezoid area 16, mean 8 -> 2
        let c = Line::new(2.0, 2.0, 8.0, 2.0);
        assert!(close(similarity(&a, &c), 2.0));
    }

    #[test]
    fn perpendicular_segments_are_dissimilar() {
        let a = Line::new(0.0, 0.0, 10.0, 0.0);
        let b = Line::new(5.0, -5.0, 5.0, 5.0);
        assert_eq!(similarity(&a, &b), f32::INFINITY);
        assert_eq!(similarity_unsigned(&a, &b), f32::INFINITY);
    }

    #[test]
    fn angle_filter_cuts_at_forty_five_degrees() {
        let a = Line::new(0.0, 0.0, 10.0, 0.0);
        let (s, c) = math::sin_cos(44.0f32.to_radians());
        let b = Line::new(0.0, 0.0, 10.0 * c, 10.0 * s);
        assert!(similarity(&a, &b).is_finite());
        let (s, c) = math::sin_cos(46.0f32.to_radians());
        let b = Line::new(0.0, 0.0, 10.0 * c, 10.0 * s);
        assert_eq!(similarity(&a, &b), f32::INFINITY);
    }

    #[test]
    fn far_apart_segments_are_dissimilar() {
        let a = Line::new(0.0, 0.0, 10.0, 0.0);
        // collinear but centres 20 apart > (10 + 10) / 2
        let b = Line::new(20.0, 0.0, 30.0, 0.0);
        assert_eq!(similarity(&a, &b), f32::INFINITY);
        // just overlapping: centres 9 apart
        let b = Line::new(9.0, 0.0, 19.0, 0.0);
        assert!(close(similarity(&a, &b), 0.0));
        // parallel, far off to the side
        let b = Line::new(0.0, 50.0, 10.0, 50.0);
        assert_eq!(similarity(&a, &b), f32::INFINITY);
    }

    #[test]
    fn crossing_segments_add_the_two_triangles() {
        // A along x, B from (0, 1) to (10, -1): they cross at (5, 0).
        // Triangles (0,0),(5,0),(0,1) and (5,0),(10,0),(10,-1): 2.5 each; mean length
        // (10 + sqrt(104)) / 2.
        let a = Line::new(0.0, 0.0, 10.0, 0.0);
        let b = Line::new(0.0, 1.0, 10.0, -1.0);
        let mean = 0.5 * (10.0 + math::sqrt(104.0));
        let want = 5.0 / mean;
        assert!(close(similarity(&a, &b), want), "{}", similarity(&a, &b));
        assert!(close(similarity(&b, &a), want));
        // the plain shoelace would have cancelled to 0
        assert!(similarity(&a, &b) > 0.4);
    }

    #[test]
    fn opposite_bright_sides_differ_signed_but_match_unsigned() {
        let top = Line::new(0.0, 10.0, 50.0, 10.0);
        let bottom = Line::new(50.0, 13.0, 0.0, 13.0);
        assert_eq!(similarity(&top, &bottom), f32::INFINITY);
        assert!(close(similarity_unsigned(&top, &bottom), 3.0));
        assert!(close(similarity_unsigned(&bottom, &top), 3.0));
    }

    #[test]
    fn similarity_is_symmetric_and_never_nan() {
        let lines = [
            Line::new(0.0, 0.0, 10.0, 1.0),
            Line::new(2.0, 1.0, 12.0, 0.0),
            Line::new(5.0, 5.0, 5.0, 5.0),
            Line::new(f32::NAN, 0.0, 1.0, 1.0),
            Line::new(3.0, -2.0, 8.0, 3.0),
            Line::new(9.0, 0.5, -1.0, 0.5),
        ];
        for a in &lines {
            for b in &lines {
                for s in [similarity(a, b), similarity_unsigned(a, b)] {
                    assert!(!s.is_nan());
                    assert!(s >= 0.0);
                }
                let (s1, s2) = (similarity(a, b), similarity(b, a));
                assert!(s1 == s2 || math::abs(s1 - s2) < 1e-4, "{a:?} {b:?}");
            }
        }
        // zero-length segments are dissimilar to everything
        assert_eq!(similarity(&lines[2], &lines[2]), f32::INFINITY);
    }
}
