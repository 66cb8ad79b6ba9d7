//! Plots of scores, drawn with plotters' PNG and SVG backends: the performance curve
//! (false negatives against false positives, points labelled by the swept value, like
//! thesis figures 1.6, 4.6, 4.8 and 4.10) and errors over time (figure 4.3).
//!
//! The file extension picks the backend (`.png` or `.svg`). Text needs no font file on
//! the machine: SVG carries it as `<text>` elements (the viewer renders it), and PNG
//! text is drawn from a built-in bitmap font ([`font`], DejaVu Sans Mono rasterised at
//! 11 px), so plotters is built without its `ttf` feature (which would need system
//! fonts and fontconfig). Axes, ticks, legends and labels are therefore drawn here from
//! primitives rather than by plotters' chart builder.

pub mod font;

use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::eval::FrameScore;

/// An RGB colour.
pub type Rgb = (u8, u8, u8);

/// Series colours, in order.
pub const PALETTE: [Rgb; 6] = [
    (31, 119, 180),
    (214, 39, 40),
    (44, 160, 44),
    (148, 103, 189),
    (255, 127, 14),
    (23, 190, 207),
];

/// Horizontal text alignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Align {
    /// Text starts at the point.
    Left,
    /// Text is centred on the point.
    Centre,
    /// Text ends at the point.
    Right,
}

/// What a plot is drawn with: pixels of the final image, y down.
trait Painter {
    fn line(&mut self, pts: &[(i32, i32)], c: Rgb, width: u32);
    fn dashed(&mut self, a: (f64, f64), b: (f64, f64), c: Rgb) {
        let n = ((b.0 - a.0).hypot(b.1 - a.1) / 6.0).ceil().max(1.0) as usize;
        for k in (0..n).step_by(2) {
            let t0 = k as f64 / n as f64;
            let t1 = ((k + 1) as f64 / n as f64).min(1.0);
            let p = |t: f64| {
                (
                    (a.0 + t * (b.0 - a.0)) as i32,
                    (a.1 + t * (b.1 - a.1)) as i32,
                )
            };
            self.line(&[p(t0), p(t1)], c, 1);
        }
    }
    fn circle(&mut self, c: (i32, i32), r: i32, col: Rgb, filled: bool);
    fn rect(&mut self, a: (i32, i32), b: (i32, i32), col: Rgb, filled: bool);
    /// Text with its vertical centre at `p.1`; `vertical` rotates it 90° anticlockwise.
    fn text(&mut self, p: (i32, i32), s: &str, col: Rgb, align: Align, vertical: bool);
}

struct Area<'a, DB: DrawingBackend> {
    area: DrawingArea<DB, plotters::coord::Shift>,
    svg_text: bool,
    _m: std::marker::PhantomData<&'a ()>,
}

fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
}

impl<DB: DrawingBackend> Painter for Area<'_, DB> {
    fn line(&mut self, pts: &[(i32, i32)], c: Rgb, width: u32) {
        let _ = self
            .area
            .draw(&PathElement::new(pts.to_vec(), rgb(c).stroke_width(width)));
    }
    fn circle(&mut self, p: (i32, i32), r: i32, col: Rgb, filled: bool) {
        let style = if filled {
            rgb(col).filled()
        } else {
            rgb(col).stroke_width(1)
        };
        let _ = self.area.draw(&Circle::new(p, r, style));
    }
    fn rect(&mut self, a: (i32, i32), b: (i32, i32), col: Rgb, filled: bool) {
        let style = if filled {
            rgb(col).filled()
        } else {
            rgb(col).stroke_width(1)
        };
        let _ = self.area.draw(&Rectangle::new([a, b], style));
    }
    fn text(&mut self, p: (i32, i32), s: &str, col: Rgb, align: Align, vertical: bool) {
        if self.svg_text {
            let h = match align {
                Align::Left => HPos::Left,
                Align::Centre => HPos::Center,
                Align::Right => HPos::Right,
            };
            let colour = rgb(col);
            let mut style = TextStyle::from(("sans-serif", 12).into_font())
                .color(&colour)
                .pos(Pos::new(h, VPos::Center));
            if vertical {
                style = style.transform(FontTransform::Rotate270);
            }
            let _ = self.area.draw(&Text::new(s.to_string(), p, style));
            return;
        }
        // built-in bitmap font, blended pixel by pixel
        let n = s.chars().count() as i32;
        let (cw, ch) = (font::CELL_W as i32, font::CELL_H as i32);
        let width = n * cw;
        let start = match align {
            Align::Left => 0,
            Align::Centre => -width / 2,
            Align::Right => -width,
        };
        for (k, c) in s.chars().enumerate() {
            let code = c as u32;
            let idx = if (32..=126).contains(&code) {
                code - 32
            } else {
                '?' as u32 - 32
            } as usize;
            let cell = font::CELL_W * font::CELL_H;
            let Some(g) = font::GLYPHS.get(idx * cell..(idx + 1) * cell) else {
                continue;
            };
            for j in 0..ch {
                for i in 0..cw {
                    let a = g.get((j * cw + i) as usize).copied().unwrap_or(0);
                    if a == 0 {
                        continue;
                    }
                    // along the text u, across it v (v = 0 at the text's centre line)
                    let u = start + k as i32 * cw + i;
                    let v = j - ch / 2;
                    let q = if vertical {
                        (p.0 + v, p.1 - u)
                    } else {
                        (p.0 + u, p.1 + v)
                    };
                    let _ = self
                        .area
                        .draw_pixel(q, &RGBAColor(col.0, col.1, col.2, a as f64 / 255.0));
                }
            }
        }
    }
}

/// Draws with `f` onto a `w`×`h` image written to `path` (`.png` or `.svg`).
fn render(path: &Path, w: u32, h: u32, f: &dyn Fn(&mut dyn Painter)) -> Result<(), String> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("svg") => {
            let root = SVGBackend::new(path, (w, h)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| e.to_string())?;
            let mut a = Area {
                area: root,
                svg_text: true,
                _m: std::marker::PhantomData,
            };
            f(&mut a);
            a.area.present().map_err(|e| e.to_string())
        }
        Some("png") => {
            let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| e.to_string())?;
            let mut a = Area {
                area: root,
                svg_text: false,
                _m: std::marker::PhantomData,
            };
            f(&mut a);
            a.area.present().map_err(|e| e.to_string())
        }
        _ => Err(format!(
            "{}: plots are written as .png or .svg",
            path.display()
        )),
    }
}

/// "Nice" tick positions covering [lo, hi].
pub fn ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + 1e-9 * step && out.len() < 100 {
        out.push(if t.abs() < 1e-12 * step { 0.0 } else { t });
        t += step;
    }
    out
}

fn fmt_tick(v: f64, step: f64) -> String {
    let dec = if step >= 1.0 {
        0
    } else {
        (-step.log10().floor()) as usize
            + usize::from((step / 10f64.powf(step.log10().floor()) - 2.5).abs() < 1e-9)
    };
    format!("{v:.dec$}")
}

/// A plot panel: data ranges mapped onto a pixel rectangle.
struct Panel {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
    xr: (f64, f64),
    yr: (f64, f64),
}

impl Panel {
    fn px(&self, x: f64, y: f64) -> (i32, i32) {
        let fx = (x - self.xr.0) / (self.xr.1 - self.xr.0);
        let fy = (y - self.yr.0) / (self.yr.1 - self.yr.0);
        (
            self.x0 + (fx * (self.x1 - self.x0) as f64).round() as i32,
            self.y1 - (fy * (self.y1 - self.y0) as f64).round() as i32,
        )
    }
    fn pxf(&self, x: f64, y: f64) -> (f64, f64) {
        let p = self.px(x, y);
        (p.0 as f64, p.1 as f64)
    }

    fn axes(&self, d: &mut dyn Painter, xlabel: &str, ylabel: &str, title: &str) {
        let grid = (225, 225, 225);
        let ink = (40, 40, 40);
        let xt = ticks(self.xr.0, self.xr.1, 6);
        let yt = ticks(self.yr.0, self.yr.1, 5);
        let xs = xt.get(1).zip(xt.first()).map(|(b, a)| b - a).unwrap_or(1.0);
        let ys = yt.get(1).zip(yt.first()).map(|(b, a)| b - a).unwrap_or(1.0);
        for &t in &xt {
            let (x, _) = self.px(t, self.yr.0);
            d.line(&[(x, self.y0), (x, self.y1)], grid, 1);
            d.line(&[(x, self.y1), (x, self.y1 + 4)], ink, 1);
            d.text(
                (x, self.y1 + 13),
                &fmt_tick(t, xs),
                ink,
                Align::Centre,
                false,
            );
        }
        for &t in &yt {
            let (_, y) = self.px(self.xr.0, t);
            d.line(&[(self.x0, y), (self.x1, y)], grid, 1);
            d.line(&[(self.x0 - 4, y), (self.x0, y)], ink, 1);
            d.text((self.x0 - 7, y), &fmt_tick(t, ys), ink, Align::Right, false);
        }
        d.rect((self.x0, self.y0), (self.x1, self.y1), ink, false);
        d.text(
            ((self.x0 + self.x1) / 2, self.y1 + 30),
            xlabel,
            ink,
            Align::Centre,
            false,
        );
        d.text(
            (self.x0 - 48, (self.y0 + self.y1) / 2),
            ylabel,
            ink,
            Align::Centre,
            true,
        );
        d.text(
            ((self.x0 + self.x1) / 2, self.y0 - 12),
            title,
            ink,
            Align::Centre,
            false,
        );
    }
}

fn legend(d: &mut dyn Painter, at: (i32, i32), items: &[(String, Rgb)]) {
    let w = items.iter().map(|i| i.0.chars().count()).max().unwrap_or(0) as i32
        * font::CELL_W as i32
        + 34;
    let h = items.len() as i32 * 16 + 6;
    d.rect(at, (at.0 + w, at.1 + h), (255, 255, 255), true);
    d.rect(at, (at.0 + w, at.1 + h), (150, 150, 150), false);
    for (k, (name, c)) in items.iter().enumerate() {
        let y = at.1 + 11 + 16 * k as i32;
        d.line(&[(at.0 + 6, y), (at.0 + 22, y)], *c, 2);
        d.text((at.0 + 27, y), name, (40, 40, 40), Align::Left, false);
    }
}

/// One point of a performance curve.
#[derive(Debug, Clone, PartialEq)]
pub struct CurvePoint {
    /// The label (the swept value).
    pub label: String,
    /// False-positive rate.
    pub fp: f64,
    /// False-negative rate.
    pub fn_: f64,
    /// Half-width of the 95% interval of `fp` (0 when not known).
    pub fp_ci: f64,
    /// Half-width of the 95% interval of `fn_`.
    pub fn_ci: f64,
}

/// A named curve.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// Legend name.
    pub name: String,
    /// Points in sweep order.
    pub points: Vec<CurvePoint>,
    /// The interpolated equal-error rate, if the curve crosses FP = FN.
    pub equal_error: Option<f64>,
}

/// Draws the performance curve: false negatives (y) against false positives (x), each
/// point labelled, 95% intervals as error bars, the FP = FN diagonal dashed and each
/// curve's equal-error point marked.
pub fn performance_curve(path: &Path, title: &str, curves: &[Curve]) -> Result<(), String> {
    let all = curves.iter().flat_map(|c| c.points.iter());
    let mut hi = all
        .map(|p| (p.fp + p.fp_ci).max(p.fn_ + p.fn_ci))
        .fold(0.0f64, f64::max);
    if !(hi.is_finite() && hi > 0.0) {
        hi = 1.0;
    }
    let hi = hi * 1.1;
    let (w, h) = (640u32, 520u32);
    render(path, w, h, &|d| {
        let p = Panel {
            x0: 72,
            y0: 34,
            x1: w as i32 - 24,
            y1: h as i32 - 52,
            xr: (0.0, hi),
            yr: (0.0, hi),
        };
        p.axes(
            d,
            "false positives / truth edges",
            "false negatives / truth edges",
            title,
        );
        d.dashed(p.pxf(0.0, 0.0), p.pxf(hi, hi), (120, 120, 120));
        let mut items = Vec::new();
        for (ci, c) in curves.iter().enumerate() {
            let col = PALETTE[ci % PALETTE.len()];
            let pts: Vec<(i32, i32)> = c.points.iter().map(|q| p.px(q.fp, q.fn_)).collect();
            if pts.len() > 1 {
                d.line(&pts, col, 2);
            }
            // consecutive points drawn on the same spot share one label "first–last"
            let mut labels: Vec<Option<String>> = vec![None; pts.len()];
            let mut k = 0;
            while k < pts.len() {
                let mut e = k;
                while e + 1 < pts.len()
                    && (pts[e + 1].0 - pts[k].0).abs() <= 3
                    && (pts[e + 1].1 - pts[k].1).abs() <= 3
                {
                    e += 1;
                }
                labels[k] = Some(if e > k {
                    format!("{}-{}", c.points[k].label, c.points[e].label)
                } else {
                    c.points[k].label.clone()
                });
                k = e + 1;
            }
            for ((q, &pp), lab) in c.points.iter().zip(&pts).zip(&labels) {
                if q.fp_ci > 0.0 {
                    d.line(
                        &[p.px(q.fp - q.fp_ci, q.fn_), p.px(q.fp + q.fp_ci, q.fn_)],
                        col,
                        1,
                    );
                }
                if q.fn_ci > 0.0 {
                    d.line(
                        &[p.px(q.fp, q.fn_ - q.fn_ci), p.px(q.fp, q.fn_ + q.fn_ci)],
                        col,
                        1,
                    );
                }
                d.circle(pp, 4, col, true);
                if let Some(lab) = lab {
                    d.text((pp.0 + 7, pp.1 - 9), lab, col, Align::Left, false);
                }
            }
            let mut name = c.name.clone();
            if let Some(e) = c.equal_error {
                let q = p.px(e, e);
                d.circle(q, 6, col, false);
                d.line(&[(q.0 - 8, q.1), (q.0 + 8, q.1)], col, 1);
                d.line(&[(q.0, q.1 - 8), (q.0, q.1 + 8)], col, 1);
                name = format!("{name} (equal error {e:.3})");
            }
            items.push((name, col));
        }
        items.push(("FP = FN".to_string(), (120, 120, 120)));
        legend(d, (p.x1 - 260, p.y0 + 8), &items);
    })
}

/// Draws false positives (top panel) and false negatives (bottom panel) per annotated
/// frame for each named series, with the number of truth edges per frame dashed.
pub fn errors_over_time(
    path: &Path,
    title: &str,
    series: &[(&str, &[FrameScore])],
) -> Result<(), String> {
    let frames = series.iter().flat_map(|s| s.1.iter().map(|f| f.frame));
    let fmax = frames.max().unwrap_or(1).max(1) as f64;
    let ymax = series
        .iter()
        .flat_map(|s| s.1.iter().map(|f| f.fp.max(f.fn_).max(f.truth)))
        .max()
        .unwrap_or(1)
        .max(1) as f64
        * 1.1;
    let (w, h) = (760u32, 620u32);
    render(path, w, h, &|d| {
        let panels = [("false positives", 0usize), ("false negatives", 1usize)];
        for (k, (ylabel, which)) in panels.iter().enumerate() {
            let top = 34 + k as i32 * 290;
            let p = Panel {
                x0: 72,
                y0: top,
                x1: w as i32 - 24,
                y1: top + 230,
                xr: (0.0, fmax),
                yr: (0.0, ymax),
            };
            let t = if k == 0 { title } else { "" };
            p.axes(d, "frame", ylabel, t);
            let mut items = Vec::new();
            if let Some((_, first)) = series.first() {
                for pair in first.windows(2) {
                    d.dashed(
                        p.pxf(pair[0].frame as f64, pair[0].truth as f64),
                        p.pxf(pair[1].frame as f64, pair[1].truth as f64),
                        (120, 120, 120),
                    );
                }
            }
            for (si, (name, fs)) in series.iter().enumerate() {
                let col = PALETTE[si % PALETTE.len()];
                let pts: Vec<(i32, i32)> = fs
                    .iter()
                    .map(|f| {
                        p.px(
                            f.frame as f64,
                            if *which == 0 { f.fp } else { f.fn_ } as f64,
                        )
                    })
                    .collect();
                if pts.len() > 1 {
                    d.line(&pts, col, 1);
                }
                for &q in &pts {
                    d.circle(q, 2, col, true);
                }
                items.push((name.to_string(), col));
            }
            items.push(("truth edges".to_string(), (120, 120, 120)));
            legend(d, (p.x1 - 200, p.y0 + 8), &items);
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(
            ticks(0.0, 1.0, 5),
            vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]
        );
        let t = ticks(0.0, 0.33, 6);
        assert_eq!(t.first(), Some(&0.0));
        assert!(t.last().unwrap() <= &0.33 && t.len() >= 4);
        assert_eq!(ticks(3.0, 3.0, 5), vec![3.0]);
    }

    #[test]
    fn tick_labels_show_enough_decimals() {
        assert_eq!(fmt_tick(0.05, 0.05), "0.05");
        assert_eq!(fmt_tick(0.25, 0.25), "0.25");
        assert_eq!(fmt_tick(100.0, 50.0), "100");
    }

    fn frames() -> Vec<FrameScore> {
        (0..10)
            .map(|k| FrameScore {
                frame: 10 * k,
                truth: 8,
                system: 8,
                tp: 6,
                fp: 2 + k % 3,
                fn_: 2,
            })
            .collect()
    }

    #[test]
    fn png_and_svg_plots_are_written_without_font_files() {
        let dir = std::env::temp_dir().join(format!("snowline-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let c = Curve {
            name: "tracker".into(),
            points: vec![
                CurvePoint {
                    label: "0.01".into(),
                    fp: 0.4,
                    fn_: 0.1,
                    fp_ci: 0.02,
                    fn_ci: 0.01,
                },
                CurvePoint {
                    label: "0.03".into(),
                    fp: 0.1,
                    fn_: 0.3,
                    fp_ci: 0.0,
                    fn_ci: 0.0,
                },
            ],
            equal_error: Some(0.2),
        };
        for ext in ["png", "svg"] {
            let p = dir.join(format!("curve.{ext}"));
            performance_curve(&p, "gamma_detect", std::slice::from_ref(&c)).unwrap();
            let q = dir.join(format!("time.{ext}"));
            errors_over_time(&q, "errors", &[("tracker", &frames())]).unwrap();
            assert!(std::fs::metadata(&p).unwrap().len() > 1000);
        }
        let svg = std::fs::read_to_string(dir.join("curve.svg")).unwrap();
        assert!(svg.contains("0.03") && svg.contains("equal error"));
        // the PNG has dark text pixels in the legend area, not just lines
        let img = image::open(dir.join("curve.png")).unwrap().to_rgb8();
        let dark = img.pixels().filter(|p| p.0.iter().all(|&c| c < 90)).count();
        assert!(dark > 500, "{dark} dark pixels");
        assert!(performance_curve(&dir.join("x.jpg"), "", &[]).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn font_has_visible_glyphs_for_digits() {
        let cell = font::CELL_W * font::CELL_H;
        for c in '0'..='9' {
            let i = c as usize - 32;
            let ink: u32 = font::GLYPHS[i * cell..(i + 1) * cell]
                .iter()
                .map(|&a| a as u32)
                .sum();
            assert!(ink > 1000, "glyph {c} is blank");
        }
        let space: u32 = font::GLYPHS[..cell].iter().map(|&a| a as u32).sum();
        assert_eq!(space, 0);
    }
}
