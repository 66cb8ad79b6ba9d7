//! The rules every frame's [`Output`] obeys, checked after each step.
//!
//! [`check`] verifies one frame's output against the contract of SPEC §2 and the
//! stages' own documentation:
//!
//! | rule | why it holds |
//! |---|---|
//! | the working frame is 8×8 .. `max_width`×`max_height` (or 0×0 before the first frame) | ingest refuses anything else |
//! | every number is finite (lines, strengths, the affine map) | each stage turns a non-finite intermediate into "no result" |
//! | detection endpoints lie inside the frame grown by [`DETECTION_MARGIN`] px | segments run between edge pixels; merging projects endpoints onto a neighbour's line, which may step slightly outside |
//! | a track's centre lies inside the frame grown by [`TRACK_CENTRE_MARGIN`] px and its length is at most the frame's diagonal (+ the margin) | the tracker removes a tracker whose mean's centre leaves the frame and clamps the half-length to half the diagonal |
//! | strengths are in [−1, 1] (+ [`STRENGTH_EPS`]) | the Gabor response is normalised by the response to an ideal unit step and its taps are all positive, so \|G\| ≤ 1 |
//! | track ids are unique | an id is never reused while its tracker lives |
//! | the motion is consistent: `valid` ⇔ no reason given, the map preserves orientation (det > 0) and its translation is at most [`MAX_SHIFT_FRAMES`] frame sizes | the estimator rejects degenerate and diverged solutions |
//! | counters are consistent: one frame per step, `no_motion` = ¬`valid`, every detection and every dropped detection was a candidate, every spawn or pool-full refusal used a distinct detection | each counter counts events of its stage |
//!
//! **Where it runs.** [`Pipeline::step`](crate::Pipeline::step) calls [`record`] after
//! every frame in debug builds (`debug_assertions`) and under `cfg(fuzzing)`: a violation
//! sets [`Counters::invariant_violations`](crate::pipeline::Counters) for that frame (so
//! it appears in the totals and in the host's `summary.json`) and the step still
//! returns `Ok` — the core never panics on an ROV, even in a debug build. Only in the
//! core's own unit tests (`cfg(test)`) and in fuzz builds (`cfg(fuzzing)`) does a
//! violation panic, so that a test or the fuzzer stops at the first bad frame with the
//! message. Release builds skip the check (it costs O(`M_MAX`² + `D_MAX`) float
//! comparisons, about a microsecond; the host's `snowline soak` and the fuzz targets
//! call [`check`] themselves on every frame).

use crate::detect::D_MAX;
use crate::flow::NoMotion;
use crate::geometry::Line;
use crate::math;
use crate::pipeline::Output;
use crate::tracks::M_MAX;

/// How far (px) a detection's endpoints may lie outside the frame.
pub const DETECTION_MARGIN: f32 = 3.0;
/// How far (px) a track's centre may lie outside the frame.
pub const TRACK_CENTRE_MARGIN: f32 = 1.0;
/// Rounding allowance on |strength| ≤ 1.
pub const STRENGTH_EPS: f32 = 1e-3;
/// Largest translation of a motion estimate, in frame sizes (max(width, height)).
pub const MAX_SHIFT_FRAMES: f32 = 4.0;

/// The shape an output is checked against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// The core's maximum working width.
    pub max_width: usize,
    /// The core's maximum working height.
    pub max_height: usize,
}

impl Bounds {
    /// Bounds for a pipeline built for frames up to `max_width`×`max_height`.
    pub const fn new(max_width: usize, max_height: usize) -> Self {
        Self {
            max_width,
            max_height,
        }
    }
}

/// Which list an item of a violation belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Item {
    /// Detection number `n` of the frame.
    Detection(usize),
    /// The track with this id.
    Track(u32),
}

/// A broken rule, with the values that broke it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum InvariantViolation {
    /// The working frame size is outside 8×8 .. the bound.
    FrameSize {
        /// Working width.
        width: usize,
        /// Working height.
        height: usize,
        /// Bound.
        max_width: usize,
        /// Bound.
        max_height: usize,
    },
    /// A list holds more than its capacity (or items exist before any frame).
    Capacity {
        /// Which list.
        what: &'static str,
        /// Its length.
        len: usize,
        /// Its capacity.
        cap: usize,
    },
    /// A line or strength is NaN or infinite.
    NotFinite {
        /// The item.
        item: Item,
    },
    /// A line lies outside the frame (beyond the margin), or a track is too long.
    Outside {
        /// The item.
        item: Item,
        /// Its line (working-frame pixels).
        line: Line,
        /// Working width.
        width: usize,
        /// Working height.
        height: usize,
    },
    /// A strength outside [−1, 1].
    Strength {
        /// The item.
        item: Item,
        /// The strength.
        strength: f32,
    },
    /// Two tracks share an id.
    DuplicateId {
        /// The id.
        id: u32,
    },
    /// The affine map is not finite, flips orientation, or shifts implausibly far.
    Motion {
        /// What is wrong.
        rule: &'static str,
    },
    /// Two counters disagree with each other or with the lists.
    Counters {
        /// What must hold.
        rule: &'static str,
    },
}

impl core::fmt::Display for InvariantViolation {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            InvariantViolation::FrameSize {
                width,
                height,
                max_width,
                max_height,
            } => write!(
                f,
                "working frame {width}x{height} outside 8x8..{max_width}x{max_height}"
            ),
            InvariantViolation::Capacity { what, len, cap } => {
                write!(f, "{what}: {len} items, capacity {cap}")
            }
            InvariantViolation::NotFinite { item } => write!(f, "{item:?} is not finite"),
            InvariantViolation::Outside {
                item,
                line,
                width,
                height,
            } => write!(f, "{item:?} {line:?} is outside the {width}x{height} frame"),
            InvariantViolation::Strength { item, strength } => {
                write!(f, "{item:?} has strength {strength} outside [-1, 1]")
            }
            InvariantViolation::DuplicateId { id } => write!(f, "track id {id} appears twice"),
            InvariantViolation::Motion { rule } => write!(f, "motion: {rule}"),
            InvariantViolation::Counters { rule } => write!(f, "counters: {rule}"),
        }
    }
}

impl core::error::Error for InvariantViolation {}

fn within(v: f32, hi: f32, margin: f32) -> bool {
    v >= -margin && v <= hi + margin
}

fn strength_ok(s: f32) -> bool {
    math::abs(s) <= 1.0 + STRENGTH_EPS
}

/// Checks one frame's output (see the module docs for the rules).
///
/// ```
/// use snowline_core::{ingest::Frame, invariants, Tiny};
/// let mut p = Tiny::new();
/// let px = [200u8; 64 * 48];
/// let out = p.step(&Frame::gray(&px, 64, 48)).unwrap();
/// assert_eq!(invariants::check(out, &invariants::Bounds::new(64, 48)), Ok(()));
/// ```
pub fn check(out: &Output, bounds: &Bounds) -> Result<(), InvariantViolation> {
    let (w, h) = (out.width, out.height);
    let before_first = w == 0 && h == 0;
    if !before_first && (w < 8 || h < 8 || w > bounds.max_width || h > bounds.max_height) {
        return Err(InvariantViolation::FrameSize {
            width: w,
            height: h,
            max_width: bounds.max_width,
            max_height: bounds.max_height,
        });
    }
    let cap = |what, len, cap| {
        if len > cap {
            Err(InvariantViolation::Capacity { what, len, cap })
        } else {
            Ok(())
        }
    };
    let (dcap, tcap) = if before_first { (0, 0) } else { (D_MAX, M_MAX) };
    cap("detections", out.detections.len(), dcap)?;
    cap("tracks", out.tracks.len(), tcap)?;

    let (wf, hf) = ((w as f32 - 1.0).max(0.0), (h as f32 - 1.0).max(0.0));
    for (i, d) in out.detections.iter().enumerate() {
        let item = Item::Detection(i);
        if !d.line.is_finite() || !d.strength.is_finite() {
            return Err(InvariantViolation::NotFinite { item });
        }
        let l = &d.line;
        let m = DETECTION_MARGIN;
        if !(within(l.x1, wf, m)
            && within(l.x2, wf, m)
            && within(l.y1, hf, m)
            && within(l.y2, hf, m))
        {
            return Err(InvariantViolation::Outside {
                item,
                line: *l,
                width: w,
                height: h,
            });
        }
        if !strength_ok(d.strength) {
            return Err(InvariantViolation::Strength {
                item,
                strength: d.strength,
            });
        }
    }

    let diagonal = math::hypot(w as f32, h as f32);
    for (i, t) in out.tracks.iter().enumerate() {
        let item = Item::Track(t.id);
        if !t.line.is_finite() || !t.strength.is_finite() {
            return Err(InvariantViolation::NotFinite { item });
        }
        let (cx, cy) = t.line.centre();
        let m = TRACK_CENTRE_MARGIN;
        if !(within(cx, wf, m) && within(cy, hf, m)) || t.line.length() > diagonal + m {
            return Err(InvariantViolation::Outside {
                item,
                line: t.line,
                width: w,
                height: h,
            });
        }
        if !strength_ok(t.strength) {
            return Err(InvariantViolation::Strength {
                item,
                strength: t.strength,
            });
        }
        if out.tracks.iter().skip(i + 1).any(|u| u.id == t.id) {
            return Err(InvariantViolation::DuplicateId { id: t.id });
        }
    }

    let mo = &out.motion;
    if !mo.map.is_finite() {
        return Err(InvariantViolation::Motion {
            rule: "the map is not finite",
        });
    }
    if mo.valid != (mo.reason == NoMotion::None) {
        return Err(InvariantViolation::Motion {
            rule: "valid must hold exactly when no reason is given",
        });
    }
    if mo.map.det().partial_cmp(&0.0) != Some(core::cmp::Ordering::Greater) {
        return Err(InvariantViolation::Motion {
            rule: "the map must preserve orientation (det > 0)",
        });
    }
    let size = w.max(h) as f32;
    let shift = MAX_SHIFT_FRAMES * size;
    if !before_first && (math::abs(mo.map.tx) > shift || math::abs(mo.map.ty) > shift) {
        return Err(InvariantViolation::Motion {
            rule: "the translation is more than MAX_SHIFT_FRAMES frame sizes",
        });
    }

    let c = &out.counters;
    if !before_first && c.frames != 1 {
        return Err(InvariantViolation::Counters {
            rule: "frames = 1 per step",
        });
    }
    if !before_first && c.no_motion != u32::from(!mo.valid) {
        return Err(InvariantViolation::Counters {
            rule: "no_motion = 1 exactly when the motion is not valid",
        });
    }
    let dets = out.detections.len() as u64;
    if dets + u64::from(c.detect.dropped) > u64::from(c.detect.candidates) {
        return Err(InvariantViolation::Counters {
            rule: "detections + dropped <= candidates",
        });
    }
    if u64::from(c.track.spawned) + u64::from(c.track.pool_full) > dets {
        return Err(InvariantViolation::Counters {
            rule: "spawned + pool_full <= detections",
        });
    }
    Ok(())
}

/// What [`Pipeline::step`](crate::Pipeline::step) does with [`check`] in debug and fuzz
/// builds: on a violation, marks the frame in
/// [`Counters::invariant_violations`](crate::pipeline::Counters) and — only under
/// `cfg(test)` or `cfg(fuzzing)` — panics with the violation.
pub fn record(out: &mut Output, bounds: &Bounds) {
    match check(out, bounds) {
        Ok(()) => out.counters.invariant_violations = 0,
        Err(_v) => {
            out.counters.invariant_violations = 1;
            #[cfg(any(test, fuzzing))]
            #[allow(clippy::panic)]
            // tests and fuzzing only: stop at the first bad frame
            {
                panic!("invariant violated on frame {}: {}", out.frame, _v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::Detection;
    use crate::flow::Motion;
    use crate::geometry::Affine;
    use crate::tracks::Track;

    const B: Bounds = Bounds::new(64, 48);

    fn frame() -> Output {
        Output {
            frame: 3,
            width: 64,
            height: 48,
            counters: crate::pipeline::Counters {
                frames: 1,
                no_motion: 1,
                ..crate::pipeline::Counters::ZERO
            },
            ..Output::EMPTY
        }
    }

    fn det(line: Line, strength: f32) -> Detection {
        Detection { line, strength }
    }

    fn track(id: u32, line: Line) -> Track {
        Track {
            id,
            line,
            strength: 0.3,
            age: 1,
        }
    }

    fn with_dets(dets: &[Detection]) -> Output {
        let mut o = frame();
        for d in dets {
            o.detections.push(*d).unwrap();
        }
        o.counters.detect.candidates = dets.len() as u32;
        o
    }

    #[test]
    fn empty_output_and_a_plain_frame_pass() {
        assert_eq!(check(&Output::EMPTY, &B), Ok(()));
        let mut o = with_dets(&[det(Line::new(0.0, 0.0, 63.0, 47.0), 0.5)]);
        o.tracks
            .push(track(0, Line::new(2.0, 2.0, 60.0, 40.0)))
            .unwrap();
        o.tracks
            .push(track(1, Line::new(2.0, 40.0, 60.0, 2.0)))
            .unwrap();
        o.counters.track.spawned = 1;
        assert_eq!(check(&o, &B), Ok(()));
    }

    #[test]
    fn nan_coordinate_or_strength_is_not_finite() {
        let o = with_dets(&[det(Line::new(f32::NAN, 0.0, 3.0, 3.0), 0.5)]);
        assert!(matches!(
            check(&o, &B),
            Err(InvariantViolation::NotFinite {
                item: Item::Detection(0)
            })
        ));
        let mut o = frame();
        let mut t = track(7, Line::new(1.0, 1.0, 9.0, 9.0));
        t.strength = f32::INFINITY;
        o.tracks.push(t).unwrap();
        assert!(matches!(
            check(&o, &B),
            Err(InvariantViolation::NotFinite {
                item: Item::Track(7)
            })
        ));
    }

    #[test]
    fn detection_beyond_the_margin_is_outside_but_within_it_passes() {
        let ok = with_dets(&[det(Line::new(-2.9, 0.0, 65.9, 47.0), 0.1)]);
        assert_eq!(check(&ok, &B), Ok(()));
        let bad = with_dets(&[det(Line::new(0.0, 0.0, 10.0, 51.5), 0.1)]);
        assert!(matches!(
            check(&bad, &B),
            Err(InvariantViolation::Outside { .. })
        ));
    }

    #[test]
    fn track_centre_outside_or_longer_than_the_diagonal_is_outside() {
        // endpoints may stick out while the centre is inside
        let mut o = frame();
        o.tracks
            .push(track(0, Line::new(-20.0, 10.0, 40.0, 10.0)))
            .unwrap();
        assert_eq!(check(&o, &B), Ok(()));
        let mut o = frame();
        o.tracks
            .push(track(0, Line::new(60.0, 10.0, 80.0, 10.0)))
            .unwrap();
        assert!(matches!(
            check(&o, &B),
            Err(InvariantViolation::Outside { .. })
        ));
        let mut o = frame();
        o.tracks
            .push(track(0, Line::new(-30.0, 0.0, 100.0, 40.0)))
            .unwrap();
        assert!(matches!(
            check(&o, &B),
            Err(InvariantViolation::Outside { .. })
        ));
    }

    #[test]
    fn strength_above_one_is_refused() {
        let o = with_dets(&[det(Line::new(1.0, 1.0, 9.0, 1.0), 1.01)]);
        assert!(matches!(
            check(&o, &B),
            Err(InvariantViolation::Strength { .. })
        ));
        let o = with_dets(&[det(Line::new(1.0, 1.0, 9.0, 1.0), -1.0)]);
        assert_eq!(check(&o, &B), Ok(()));
    }

    #[test]
    fn duplicate_track_ids_are_refused() {
        let mut o = frame();
        o.tracks
            .push(track(4, Line::new(1.0, 1.0, 9.0, 1.0)))
            .unwrap();
        o.tracks
            .push(track(5, Line::new(1.0, 5.0, 9.0, 5.0)))
            .unwrap();
        o.tracks
            .push(track(4, Line::new(1.0, 9.0, 9.0, 9.0)))
            .unwrap();
        assert_eq!(
            check(&o, &B),
            Err(InvariantViolation::DuplicateId { id: 4 })
        );
    }

    #[test]
    fn frame_size_outside_the_bound_is_refused() {
        let mut o = frame();
        o.width = 65;
        assert!(matches!(
            check(&o, &B),
            Err(InvariantViolation::FrameSize { .. })
        ));
        o.width = 7;
        assert!(matches!(
            check(&o, &B),
            Err(InvariantViolation::FrameSize { .. })
        ));
    }

    #[test]
    fn motion_flags_flips_and_wild_shifts_are_refused() {
        let mut o = frame();
        o.motion = Motion {
            map: Affine::translation(1.0, 0.0),
            valid: true,
            reason: NoMotion::Blank,
        };
        o.counters.no_motion = 0;
        assert!(matches!(
            check(&o, &B),
            Err(InvariantViolation::Motion { .. })
        ));
        o.motion.reason = NoMotion::None;
        assert_eq!(check(&o, &B), Ok(()));
        o.motion.map.a11 = -1.0;
        assert!(matches!(
            check(&o, &B),
            Err(InvariantViolation::Motion { .. })
        ));
        o.motion.map = Affine::translation(0.0, 1000.0);
        assert!(matches!(
            check(&o, &B),
            Err(InvariantViolation::Motion { .. })
        ));
        o.motion.map = Affine::translation(f32::NAN, 0.0);
        assert!(matches!(
            check(&o, &B),
            Err(InvariantViolation::Motion { .. })
        ));
    }

    #[test]
    fn counters_that_disagree_with_the_lists_are_refused() {
        let mut o = with_dets(&[det(Line::new(1.0, 1.0, 9.0, 1.0), 0.2)]);
        o.counters.detect.candidates = 0;
        assert!(matches!(
            check(&o, &B),
            Err(InvariantViolation::Counters { .. })
        ));
        let mut o = with_dets(&[det(Line::new(1.0, 1.0, 9.0, 1.0), 0.2)]);
        o.counters.track.spawned = 1;
        o.counters.track.pool_full = 1;
        assert!(matches!(
            check(&o, &B),
            Err(InvariantViolation::Counters { .. })
        ));
        let mut o = frame();
        o.counters.no_motion = 0;
        assert!(matches!(
            check(&o, &B),
            Err(InvariantViolation::Counters { .. })
        ));
    }

    #[test]
    fn record_leaves_a_good_frame_unmarked() {
        let mut o = frame();
        o.counters.invariant_violations = 1;
        record(&mut o, &B);
        assert_eq!(o.counters.invariant_violations, 0);
    }

    #[test]
    #[should_panic(expected = "invariant violated on frame 3")]
    fn record_panics_on_a_violation_under_test() {
        let mut o = frame();
        o.width = 1000;
        record(&mut o, &B);
    }
}
