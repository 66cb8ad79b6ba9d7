//! Lines, their (centre, angle, half-length) form, and affine maps of the image plane.
//!
//! Coordinates are in pixels of the processed frame, x to the right, y down, a pixel's
//! centre at its integer index.
//!
//! **Orientation convention.** A line runs from p1 to p2 with direction
//! d = (cos θ, sin θ), θ = atan2(y2 − y1, x2 − x1) in [0, 2π). Its *bright-side normal* is
//! n = (−sin θ, cos θ): the image is brighter on the side n points to. On screen (y down),
//! walking from p1 to p2, the brighter side is on your right. The top and bottom edges of
//! a bright horizontal bar are therefore opposite lines: the top edge (bar below it) runs
//! left to right, θ = 0, n = (0, 1) pointing down into the bar; the bottom edge runs right
//! to left, θ = π, n = (0, −1) pointing up into the bar.

use crate::math;

/// A line segment from p1 to p2.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Line {
    /// p1.x
    pub x1: f32,
    /// p1.y
    pub y1: f32,
    /// p2.x
    pub x2: f32,
    /// p2.y
    pub y2: f32,
}

/// A line as centre, orientation θ in [0, 2π) and half-length l (thesis §3.2.6 state).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LineParams {
    /// Centre x.
    pub cx: f32,
    /// Centre y.
    pub cy: f32,
    /// Orientation of p1→p2, radians in [0, 2π).
    pub theta: f32,
    /// Half the length.
    pub half_len: f32,
}

impl Line {
    /// A line from its endpoints.
    pub const fn new(x1: f32, y1: f32, x2: f32, y2: f32) -> Self {
        Self { x1, y1, x2, y2 }
    }

    /// Length |p2 − p1|.
    pub fn length(&self) -> f32 {
        math::hypot(self.x2 - self.x1, self.y2 - self.y1)
    }

    /// Midpoint.
    pub fn centre(&self) -> (f32, f32) {
        (0.5 * (self.x1 + self.x2), 0.5 * (self.y1 + self.y2))
    }

    /// Orientation θ of p1→p2 in [0, 2π).
    pub fn theta(&self) -> f32 {
        math::wrap_two_pi(math::atan2(self.y2 - self.y1, self.x2 - self.x1))
    }

    /// The same segment with p1 and p2 swapped (bright side flipped).
    pub fn reversed(&self) -> Self {
        Self::new(self.x2, self.y2, self.x1, self.y1)
    }

    /// Centre / angle / half-length form.
    pub fn params(&self) -> LineParams {
        let (cx, cy) = self.centre();
        LineParams {
            cx,
            cy,
            theta: self.theta(),
            half_len: 0.5 * self.length(),
        }
    }

    /// True when all four coordinates are finite.
    pub fn is_finite(&self) -> bool {
        self.x1.is_finite() && self.y1.is_finite() && self.x2.is_finite() && self.y2.is_finite()
    }
}

/// The gap between the stretch [0, `len`] of a line and a stretch [`lo`, `hi`] along the
/// same line (both measured from one origin), when they are disjoint: (`len`, `lo`) when
/// the stretch lies beyond, (`hi`, 0) when it lies before; `None` when they overlap or a
/// bound is NaN. The joins of collinear pieces (detections, tracks) bridge it.
pub fn facing_gap(lo: f32, hi: f32, len: f32) -> Option<(f32, f32)> {
    if lo >= len {
        Some((len, lo))
    } else if hi <= 0.0 {
        Some((hi, 0.0))
    } else {
        None
    }
}

impl LineParams {
    /// Endpoints: p1 = c − l·d, p2 = c + l·d.
    pub fn line(&self) -> Line {
        let (s, c) = math::sin_cos(self.theta);
        Line::new(
            self.cx - self.half_len * c,
            self.cy - self.half_len * s,
            self.cx + self.half_len * c,
            self.cy + self.half_len * s,
        )
    }
}

/// An affine map x' = a11 x + a12 y + tx, y' = a21 x + a22 y + ty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Affine {
    /// Row 1, column 1.
    pub a11: f32,
    /// Row 1, column 2.
    pub a12: f32,
    /// Row 2, column 1.
    pub a21: f32,
    /// Row 2, column 2.
    pub a22: f32,
    /// Translation x.
    pub tx: f32,
    /// Translation y.
    pub ty: f32,
}

impl Default for Affine {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Affine {
    /// The identity map.
    pub const IDENTITY: Self = Self {
        a11: 1.0,
        a12: 0.0,
        a21: 0.0,
        a22: 1.0,
        tx: 0.0,
        ty: 0.0,
    };

    /// A pure translation.
    pub const fn translation(tx: f32, ty: f32) -> Self {
        Self {
            a11: 1.0,
            a12: 0.0,
            a21: 0.0,
            a22: 1.0,
            tx,
            ty,
        }
    }

    /// Applies the map to a point.
    #[inline]
    pub fn apply(&self, x: f32, y: f32) -> (f32, f32) {
        (
            self.a11 * x + self.a12 * y + self.tx,
            self.a21 * x + self.a22 * y + self.ty,
        )
    }

    /// Maps both endpoints of a line (the thesis moves particles this way).
    pub fn apply_line(&self, l: &Line) -> Line {
        let (x1, y1) = self.apply(l.x1, l.y1);
        let (x2, y2) = self.apply(l.x2, l.y2);
        Line::new(x1, y1, x2, y2)
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Affine) -> Affine {
        Affine {
            a11: self.a11 * other.a11 + self.a12 * other.a21,
            a12: self.a11 * other.a12 + self.a12 * other.a22,
            a21: self.a21 * other.a11 + self.a22 * other.a21,
            a22: self.a21 * other.a12 + self.a22 * other.a22,
            tx: self.a11 * other.tx + self.a12 * other.ty + self.tx,
            ty: self.a21 * other.tx + self.a22 * other.ty + self.ty,
        }
    }

    /// Determinant of the linear part.
    pub fn det(&self) -> f32 {
        self.a11 * self.a22 - self.a12 * self.a21
    }

    /// The inverse map, or `None` when the linear part is singular or the result is not
    /// finite.
    pub fn inverse(&self) -> Option<Affine> {
        let d = self.det();
        if !d.is_finite() || math::abs(d) < 1e-12 {
            return None;
        }
        let i = 1.0 / d;
        let a11 = self.a22 * i;
        let a12 = -self.a12 * i;
        let a21 = -self.a21 * i;
        let a22 = self.a11 * i;
        let inv = Affine {
            a11,
            a12,
            a21,
            a22,
            tx: -(a11 * self.tx + a12 * self.ty),
            ty: -(a21 * self.tx + a22 * self.ty),
        };
        inv.is_finite().then_some(inv)
    }

    /// True when all six entries are finite.
    pub fn is_finite(&self) -> bool {
        self.a11.is_finite()
            && self.a12.is_finite()
            && self.a21.is_finite()
            && self.a22.is_finite()
            && self.tx.is_finite()
            && self.ty.is_finite()
    }

    /// Mean distance between where `self` and `other` send the pixels of a w×h frame
    /// (sampled on an 8×8 grid): the endpoint error used to score motion estimates.
    pub fn mean_endpoint_error(&self, other: &Affine, w: f32, h: f32) -> f32 {
        let mut sum = 0.0;
        for j in 0..8 {
            for i in 0..8 {
                let x = (i as f32 + 0.5) * w / 8.0;
                let y = (j as f32 + 0.5) * h / 8.0;
                let (ax, ay) = self.apply(x, y);
                let (bx, by) = other.apply(x, y);
                sum += math::hypot(ax - bx, ay - by);
            }
        }
        sum / 64.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn facing_gap_is_between_disjoint_stretches_only() {
        assert_eq!(facing_gap(12.0, 20.0, 10.0), Some((10.0, 12.0)));
        assert_eq!(facing_gap(-9.0, -3.0, 10.0), Some((-3.0, 0.0)));
        // touching ends: an empty gap, for the callers to refuse
        assert_eq!(facing_gap(10.0, 20.0, 10.0), Some((10.0, 10.0)));
        assert_eq!(facing_gap(5.0, 20.0, 10.0), None);
        assert_eq!(facing_gap(-5.0, 2.0, 10.0), None);
        assert_eq!(facing_gap(f32::NAN, f32::NAN, 10.0), None);
    }

    #[test]
    fn params_round_trip_keeps_direction() {
        let l = Line::new(10.0, 20.0, 4.0, 12.0);
        let back = l.params().line();
        assert!(math::abs(back.x1 - l.x1) < 1e-4 && math::abs(back.y2 - l.y2) < 1e-4);
        assert!((0.0..core::f32::consts::TAU).contains(&l.params().theta));
    }

    #[test]
    fn inverse_composes_to_identity() {
        let a = Affine {
            a11: 1.02,
            a12: -0.05,
            a21: 0.04,
            a22: 0.99,
            tx: 3.0,
            ty: -7.0,
        };
        let id = a.compose(&a.inverse().unwrap());
        assert!(id.mean_endpoint_error(&Affine::IDENTITY, 340.0, 185.0) < 1e-3);
    }

    #[test]
    fn singular_map_has_no_inverse() {
        let a = Affine {
            a11: 1.0,
            a12: 2.0,
            a21: 2.0,
            a22: 4.0,
            tx: 0.0,
            ty: 0.0,
        };
        assert!(a.inverse().is_none());
    }

    #[test]
    fn bright_side_normal_of_left_to_right_line_points_down() {
        // theta = 0: n = (-sin 0, cos 0) = (0, 1): brighter below on screen.
        let l = Line::new(0.0, 5.0, 10.0, 5.0);
        let (s, c) = math::sin_cos(l.theta());
        assert_eq!((-s, c), (-0.0, 1.0));
    }
}
