//! A synthetic benchmark scene: a grid of bright bars (two long edges each) on a dark
//! background with a little snow, at any resolution; and the detections of their long
//! edges, oriented by the bright-side convention.

#![allow(dead_code)]

use snowline_core::detect::Detection;
use snowline_core::geometry::Line;

/// A `w`×`h` frame with `bars` bars laid out on a grid, and the bars' long edges.
pub fn bars(w: usize, h: usize, bars: usize) -> (Vec<u8>, Vec<Detection>) {
    let mut px = vec![40u8; w * h];
    let cols = bars.div_ceil(4).clamp(1, 4);
    let rows = bars.div_ceil(cols).max(1);
    let (cw, ch) = (w as f32 / cols as f32, h as f32 / rows as f32);
    let (bw, bh) = (0.75 * cw, 0.45 * ch);
    let mut dets = Vec::new();
    for b in 0..bars {
        let (c, r) = (b % cols, b / cols);
        let (x0, y0) = (c as f32 * cw + 0.125 * cw, r as f32 * ch + 0.275 * ch);
        let (x1, y1) = (x0 + bw, y0 + bh);
        for y in y0.ceil() as usize..(y1.floor() as usize).min(h) {
            for x in x0.ceil() as usize..(x1.floor() as usize).min(w) {
                px[y * w + x] = 90;
            }
        }
        let (t, bo) = (y0.ceil() - 0.5, y1.floor() - 0.5);
        dets.push(Detection {
            line: Line::new(x0 + 2.0, t, x1 - 2.0, t),
            strength: 0.2,
        });
        dets.push(Detection {
            line: Line::new(x1 - 2.0, bo, x0 + 2.0, bo),
            strength: 0.2,
        });
    }
    // a little deterministic snow
    let mut s = 0x1234_5678u32;
    for _ in 0..(w * h / 2000) {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        let (x, y) = ((s as usize) % w, (s as usize / w) % h);
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            if let Some(p) = px.get_mut((y + dy).min(h - 1) * w + (x + dx).min(w - 1)) {
                *p = 200;
            }
        }
    }
    (px, dets)
}
