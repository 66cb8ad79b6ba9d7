//! The text rows of `tracks.csv`, `detections.csv` and `motion.csv` (SPEC §4), written
//! into any `core::fmt::Write`.
//!
//! The host and the bare-metal firmware both format their output through these
//! functions, so the same frames give the same bytes on both. Coordinates are mapped
//! back from the working frame to the input's pixels with
//! [`IngestParams::to_input`](crate::ingest::IngestParams::to_input); numbers are
//! written with a fixed number of decimals (coordinates 2, strengths 4, affine entries
//! 6), which `core::fmt` renders identically on every target.
//!
//! The direction p1→p2 of a line keeps the bright-side convention of
//! [`crate::geometry`]: walking from p1 to p2 the brighter side is on the right (on
//! screen, y down). Crop and downscale keep that convention; they do not mirror.

use core::fmt::{self, Write};

use crate::geometry::{Affine, Line};
use crate::ingest::IngestParams;
use crate::pipeline::Output;

/// Header line of `tracks.csv`.
pub const TRACKS_HEADER: &str = "frame,track_id,x1,y1,x2,y2,strength";
/// Header line of `detections.csv`.
pub const DETECTIONS_HEADER: &str = "frame,x1,y1,x2,y2,strength";
/// Header line of `motion.csv`.
pub const MOTION_HEADER: &str = "frame,a11,a12,a21,a22,tx,ty,valid";

/// A working-frame line in input pixels.
pub fn line_to_input(l: &Line, ingest: &IngestParams) -> Line {
    let (x1, y1) = ingest.to_input(l.x1, l.y1);
    let (x2, y2) = ingest.to_input(l.x2, l.y2);
    Line::new(x1, y1, x2, y2)
}

/// The working→input coordinate map of `ingest` as an affine map.
pub fn working_to_input(ingest: &IngestParams) -> Affine {
    let (ox, oy) = ingest.to_input(0.0, 0.0);
    let (x1, _) = ingest.to_input(1.0, 0.0);
    let (_, y1) = ingest.to_input(0.0, 1.0);
    Affine {
        a11: x1 - ox,
        a12: 0.0,
        a21: 0.0,
        a22: y1 - oy,
        tx: ox,
        ty: oy,
    }
}

/// A working-frame motion (previous → current) expressed in input pixels:
/// S ∘ A ∘ S⁻¹ with S the working→input map.
pub fn motion_to_input(a: &Affine, ingest: &IngestParams) -> Affine {
    let s = working_to_input(ingest);
    match s.inverse() {
        Some(si) => s.compose(&a.compose(&si)),
        None => *a,
    }
}

fn write_line<W: Write>(w: &mut W, l: &Line) -> fmt::Result {
    write!(w, "{:.2},{:.2},{:.2},{:.2}", l.x1, l.y1, l.x2, l.y2)
}

/// Writes one `tracks.csv` row per track of `out` (each ending in `\n`).
pub fn write_tracks<W: Write>(w: &mut W, out: &Output, ingest: &IngestParams) -> fmt::Result {
    for t in &out.tracks {
        write!(w, "{},{},", out.frame, t.id)?;
        write_line(w, &line_to_input(&t.line, ingest))?;
        writeln!(w, ",{:.4}", t.strength)?;
    }
    Ok(())
}

/// Writes one `detections.csv` row per detection of `out`.
pub fn write_detections<W: Write>(w: &mut W, out: &Output, ingest: &IngestParams) -> fmt::Result {
    for d in &out.detections {
        write!(w, "{},", out.frame)?;
        write_line(w, &line_to_input(&d.line, ingest))?;
        writeln!(w, ",{:.4}", d.strength)?;
    }
    Ok(())
}

/// Writes the `motion.csv` row of `out` (identity with `valid` = 0 when there is no
/// estimate).
pub fn write_motion<W: Write>(w: &mut W, out: &Output, ingest: &IngestParams) -> fmt::Result {
    let m = if out.motion.valid {
        motion_to_input(&out.motion.map, ingest)
    } else {
        Affine::IDENTITY
    };
    writeln!(
        w,
        "{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{}",
        out.frame, m.a11, m.a12, m.a21, m.a22, m.tx, m.ty, out.motion.valid as u8
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    struct S {
        buf: [u8; 256],
        len: usize,
    }
    impl Write for S {
        fn write_str(&mut self, s: &str) -> fmt::Result {
            let b = s.as_bytes();
            let end = self.len + b.len();
            self.buf
                .get_mut(self.len..end)
                .ok_or(fmt::Error)?
                .copy_from_slice(b);
            self.len = end;
            Ok(())
        }
    }

    #[test]
    fn motion_in_input_pixels_scales_translation_by_deinterlace() {
        let ingest = IngestParams {
            deinterlace: true,
            ..IngestParams::DEFAULT
        };
        // one working pixel right = two input pixels right
        let m = motion_to_input(&Affine::translation(1.0, 0.5), &ingest);
        assert!(math_close(m.tx, 2.0) && math_close(m.ty, 1.0) && math_close(m.a11, 1.0));
    }

    fn math_close(a: f32, b: f32) -> bool {
        crate::math::abs(a - b) < 1e-5
    }

    #[test]
    fn track_row_has_seven_fields_and_fixed_decimals() {
        let mut out = crate::pipeline::Output {
            frame: 12,
            ..crate::pipeline::Output::EMPTY
        };
        out.tracks
            .push(crate::tracks::Track {
                id: 3,
                line: Line::new(1.0, 2.0, 30.5, 2.25),
                strength: 0.5,
                age: 4,
            })
            .unwrap();
        let mut s = S {
            buf: [0; 256],
            len: 0,
        };
        write_tracks(&mut s, &out, &IngestParams::DEFAULT).unwrap();
        assert_eq!(
            core::str::from_utf8(&s.buf[..s.len]).unwrap(),
            "12,3,1.00,2.00,30.50,2.25,0.5000\n"
        );
    }
}
