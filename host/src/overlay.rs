//! `--overlay`: the input frames with the tracks drawn in colour, each labelled with its
//! id, and the detector's lines in yellow, as in the thesis's figures.
//!
//! `--overlay DIR` writes `DIR/000000.png`, `DIR/000001.png`, …; `--overlay FILE.mp4`
//! (any name with a video extension) pipes RGB frames to `ffmpeg`, which encodes them.
//! Labels use a built-in 3×5 bitmap font (digits only), drawn at twice that size with a
//! dark outline, so no system font is needed. Drawing and encoding run on their own
//! thread, behind a bounded queue.

use std::io::Write;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::thread::JoinHandle;

use image::{Rgb, RgbImage};
use snowline_core::geometry::Line;

use crate::input::{DecodedFrame, Pixels};

/// Colour of detections.
pub const DETECTION_COLOUR: [u8; 3] = [255, 220, 0];

/// Track colours, chosen by `id % 8`: saturated, distinct from the detections' yellow.
pub const TRACK_COLOURS: [[u8; 3]; 8] = [
    [255, 60, 60],
    [60, 200, 255],
    [80, 255, 80],
    [255, 80, 255],
    [255, 150, 40],
    [120, 120, 255],
    [40, 255, 200],
    [255, 255, 255],
];

/// Digits 0–9 in a 3×5 font: one row per byte, bit 2 = left column.
const DIGITS: [[u8; 5]; 10] = [
    [0b111, 0b101, 0b101, 0b101, 0b111],
    [0b010, 0b110, 0b010, 0b010, 0b111],
    [0b111, 0b001, 0b111, 0b100, 0b111],
    [0b111, 0b001, 0b011, 0b001, 0b111],
    [0b101, 0b101, 0b111, 0b001, 0b001],
    [0b111, 0b100, 0b111, 0b001, 0b111],
    [0b111, 0b100, 0b111, 0b101, 0b111],
    [0b111, 0b001, 0b010, 0b010, 0b010],
    [0b111, 0b101, 0b111, 0b101, 0b111],
    [0b111, 0b101, 0b111, 0b001, 0b111],
];

/// What to draw on one frame, in input pixels.
#[derive(Debug, Clone, Default)]
pub struct Marks {
    /// Tracks: id and line.
    pub tracks: Vec<(u32, Line)>,
    /// Detections.
    pub detections: Vec<Line>,
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, Rgb(c));
    }
}

/// Draws a line with a square brush of side `thick` (1 or more), clipped to the image.
pub fn draw_line(img: &mut RgbImage, l: &Line, c: [u8; 3], thick: i64) {
    let (x1, y1, x2, y2) = (l.x1 as f64, l.y1 as f64, l.x2 as f64, l.y2 as f64);
    if !(x1.is_finite() && y1.is_finite() && x2.is_finite() && y2.is_finite()) {
        return;
    }
    let span = (x2 - x1).abs().max((y2 - y1).abs());
    // bounded: lines are inside (or near) the frame; cap the steps anyway
    let steps = (span.ceil() as i64).clamp(1, 1 << 14);
    let lo = -(thick - 1) / 2;
    for i in 0..=steps {
        let t = i as f64 / steps as f64;
        let x = (x1 + t * (x2 - x1)).round() as i64;
        let y = (y1 + t * (y2 - y1)).round() as i64;
        for dy in lo..lo + thick {
            for dx in lo..lo + thick {
                put(img, x + dx, y + dy, c);
            }
        }
    }
}

/// Draws the decimal `n` with its top-left corner at (x, y): 2× scaled 3×5 digits with
/// a one-pixel dark outline.
pub fn draw_number(img: &mut RgbImage, n: u32, x: i64, y: i64, c: [u8; 3]) {
    const S: i64 = 2;
    let text = n.to_string();
    for pass in 0..2 {
        for (k, ch) in text.bytes().enumerate() {
            let glyph = &DIGITS[(ch - b'0') as usize];
            let gx = x + k as i64 * 4 * S;
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..3 {
                    if bits & (0b100 >> col) == 0 {
                        continue;
                    }
                    let px = gx + col * S;
                    let py = y + row as i64 * S;
                    for dy in 0..S {
                        for dx in 0..S {
                            if pass == 0 {
                                for (ox, oy) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
                                    put(img, px + dx + ox, py + dy + oy, [0, 0, 0]);
                                }
                            } else {
                                put(img, px + dx, py + dy, c);
                            }
                        }
                    }
                }
            }
        }
    }
}

/// How the input's gray levels are shown under the marks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Levels {
    /// The input's values unchanged.
    #[default]
    AsIs,
    /// Each frame stretched linearly so that its 1st percentile becomes black and its
    /// 99.5th white (`--overlay-stretch`): dark dives, where the whole picture sits in
    /// the lowest tenth of the range, become visible. Display only; the pipeline sees
    /// the input unchanged.
    Stretch,
}

/// The look-up table of [`Levels::Stretch`] for these samples: the identity when they
/// span less than two levels.
pub fn stretch_table(samples: &[u8]) -> [u8; 256] {
    let mut hist = [0u64; 256];
    for &v in samples {
        hist[v as usize] += 1;
    }
    let n = samples.len() as u64;
    let level_at = |q_num: u64, q_den: u64| {
        let want = n * q_num / q_den;
        let mut seen = 0;
        for (v, &c) in hist.iter().enumerate() {
            seen += c;
            if seen > want {
                return v;
            }
        }
        255
    };
    let (lo, hi) = (level_at(1, 100), level_at(995, 1000));
    let mut lut = [0u8; 256];
    for (v, o) in lut.iter_mut().enumerate() {
        *o = if hi <= lo + 1 {
            v as u8
        } else {
            (((v as f64 - lo as f64) * 255.0 / (hi - lo) as f64).round()).clamp(0.0, 255.0) as u8
        };
    }
    lut
}

/// The frame as an RGB image with `marks` drawn on it.
pub fn render(frame: &DecodedFrame, marks: &Marks, levels: Levels) -> RgbImage {
    let (w, h) = (frame.width as u32, frame.height as u32);
    let lut = match levels {
        Levels::AsIs => core::array::from_fn(|v| v as u8),
        Levels::Stretch => stretch_table(&frame.data),
    };
    let mut img = match frame.pixels {
        Pixels::Rgb => {
            RgbImage::from_raw(w, h, frame.data.iter().map(|&v| lut[v as usize]).collect())
        }
        Pixels::Gray => RgbImage::from_raw(
            w,
            h,
            frame
                .data
                .iter()
                .flat_map(|&g| {
                    let v = lut[g as usize];
                    [v, v, v]
                })
                .collect(),
        ),
    }
    .unwrap_or_else(|| RgbImage::new(w, h));
    for d in &marks.detections {
        draw_line(&mut img, d, DETECTION_COLOUR, 1);
    }
    for (id, l) in &marks.tracks {
        let c = TRACK_COLOURS[(*id % 8) as usize];
        draw_line(&mut img, l, c, 2);
    }
    for (id, l) in &marks.tracks {
        let c = TRACK_COLOURS[(*id % 8) as usize];
        let (cx, cy) = ((l.x1 + l.x2) as f64 * 0.5, (l.y1 + l.y2) as f64 * 0.5);
        if cx.is_finite() && cy.is_finite() {
            draw_number(
                &mut img,
                *id,
                cx.round() as i64 + 3,
                cy.round() as i64 + 3,
                c,
            );
        }
    }
    img
}

/// Whether an overlay path names a video file (encoded with ffmpeg) rather than a
/// directory of PNGs.
pub fn is_video_path(p: &Path) -> bool {
    p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
        ["mp4", "mkv", "mov", "avi", "webm", "m4v"]
            .iter()
            .any(|x| x.eq_ignore_ascii_case(e))
    })
}

enum Sink {
    Pngs(PathBuf),
    Video {
        path: PathBuf,
        child: Option<(Child, ChildStdin)>,
        fps: u32,
    },
}

impl Sink {
    fn write(&mut self, index: u64, img: &RgbImage) -> Result<(), String> {
        match self {
            Sink::Pngs(dir) => {
                let p = dir.join(format!("{index:06}.png"));
                img.save(&p)
                    .map_err(|e| format!("cannot write overlay {}: {e}", p.display()))
            }
            Sink::Video { path, child, fps } => {
                if child.is_none() {
                    *child = Some(spawn_encoder(path, img.width(), img.height(), *fps)?);
                }
                let Some((_, stdin)) = child.as_mut() else {
                    return Ok(());
                };
                stdin
                    .write_all(img.as_raw())
                    .map_err(|e| format!("ffmpeg stopped taking overlay frames: {e}"))
            }
        }
    }

    fn finish(self) -> Result<(), String> {
        if let Sink::Video {
            path,
            child: Some((mut c, stdin)),
            ..
        } = self
        {
            drop(stdin);
            let s = c.wait().map_err(|e| e.to_string())?;
            if !s.success() {
                return Err(format!(
                    "ffmpeg could not encode the overlay {} ({s})",
                    path.display()
                ));
            }
        }
        Ok(())
    }
}

fn spawn_encoder(path: &Path, w: u32, h: u32, fps: u32) -> Result<(Child, ChildStdin), String> {
    let program = crate::input::ffmpeg_program();
    let mut c = Command::new(&program)
        .args(["-hide_banner", "-nostdin", "-loglevel", "error", "-y"])
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24"])
        .args(["-s", &format!("{w}x{h}"), "-framerate", &fps.to_string()])
        .args(["-i", "-"])
        // yuv420p (what players expect) needs even sides
        .args([
            "-vf",
            "pad=ceil(iw/2)*2:ceil(ih/2)*2",
            "-pix_fmt",
            "yuv420p",
        ])
        .arg(path)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .process_group(0)
        .spawn()
        .map_err(|_| {
            format!(
                "cannot run `{program}` to encode the overlay {}: install ffmpeg, or give \
                 --overlay a directory for PNG frames",
                path.display()
            )
        })?;
    let stdin = c.stdin.take().ok_or("ffmpeg has no input pipe")?;
    Ok((c, stdin))
}

/// The overlay writer: frames go in, PNGs or a video come out on a separate thread.
pub struct Overlay {
    tx: Option<SyncSender<(u64, DecodedFrame, Marks)>>,
    thread: Option<JoinHandle<Result<(), String>>>,
}

impl Overlay {
    /// Starts an overlay writer for `path` (a directory is created if needed).
    pub fn start(path: &Path, fps: u32, levels: Levels) -> Result<Overlay, String> {
        let sink = if is_video_path(path) {
            if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(parent)
                    .map_err(|e| format!("cannot create {}: {e}", parent.display()))?;
            }
            Sink::Video {
                path: path.into(),
                child: None,
                fps,
            }
        } else {
            std::fs::create_dir_all(path)
                .map_err(|e| format!("cannot create overlay directory {}: {e}", path.display()))?;
            Sink::Pngs(path.into())
        };
        let (tx, rx): (_, Receiver<(u64, DecodedFrame, Marks)>) = mpsc::sync_channel(2);
        let thread = std::thread::Builder::new()
            .name("snowline-overlay".into())
            .spawn(move || {
                let mut sink = sink;
                for (i, f, m) in rx {
                    sink.write(i, &render(&f, &m, levels))?;
                }
                sink.finish()
            })
            .map_err(|e| e.to_string())?;
        Ok(Overlay {
            tx: Some(tx),
            thread: Some(thread),
        })
    }

    /// Queues one frame (blocks while the writer is two frames behind). Fails if the
    /// writer has stopped; [`Overlay::finish`] then says why.
    pub fn push(&self, index: u64, frame: DecodedFrame, marks: Marks) -> bool {
        self.tx
            .as_ref()
            .is_some_and(|tx| tx.send((index, frame, marks)).is_ok())
    }

    /// Waits for every queued frame to be written (and the video to be finalised).
    pub fn finish(mut self) -> Result<(), String> {
        self.tx = None;
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err("the overlay writer failed".into()),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn track_is_drawn_in_its_colour_with_its_id_and_detections_in_yellow() {
        let f = DecodedFrame {
            data: vec![40; 64 * 48],
            width: 64,
            height: 48,
            pixels: Pixels::Gray,
        };
        let marks = Marks {
            tracks: vec![(3, Line::new(5.0, 10.0, 50.0, 10.0))],
            detections: vec![Line::new(5.0, 40.0, 50.0, 40.0)],
        };
        let img = render(&f, &marks, Levels::AsIs);
        assert_eq!(img.get_pixel(20, 10).0, TRACK_COLOURS[3]);
        assert_eq!(img.get_pixel(20, 40).0, DETECTION_COLOUR);
        assert_eq!(img.get_pixel(2, 2).0, [40, 40, 40]);
        // the label "3" near the centre (27.5 + 3, 10 + 3): its top row is 3 lit pixels
        let lit = (0..12)
            .filter(|dx| img.get_pixel(31 + dx, 13).0 == TRACK_COLOURS[3])
            .count();
        assert!(lit >= 4, "label drawn ({lit} pixels)");
    }

    #[test]
    fn stretch_maps_the_percentiles_to_black_and_white_and_leaves_flat_frames_alone() {
        // a dark frame: 1% at 0, most pixels at 10..30, 0.4% at 200 (snow)
        let mut px = vec![0u8; 10];
        px.extend((0..986).map(|i| 10 + (i % 21) as u8));
        px.extend([200u8; 4]);
        let lut = stretch_table(&px);
        // sorted, sample 10 of 1000 (the 1st percentile) is 10 and sample 995 is 30
        assert_eq!(lut[10], 0);
        assert_eq!(lut[30], 255);
        assert_eq!(lut[20], 128);
        assert_eq!(lut[0], 0);
        assert_eq!(lut[200], 255);
        assert!(lut.windows(2).all(|w| w[0] <= w[1]), "monotone");
        // a flat frame keeps its values
        let flat = stretch_table(&[77u8; 100]);
        assert!(flat.iter().enumerate().all(|(v, &o)| o as usize == v));
        // and the rendered overlay uses it, marks unchanged
        let f = DecodedFrame {
            data: px.clone(),
            width: 100,
            height: 10,
            pixels: Pixels::Gray,
        };
        let marks = Marks {
            tracks: vec![(3, Line::new(5.0, 5.0, 90.0, 5.0))],
            detections: vec![],
        };
        let img = render(&f, &marks, Levels::Stretch);
        let v = px[15]; // pixel (15, 0)
        assert_eq!(img.get_pixel(15, 0).0, [lut[v as usize]; 3]);
        assert_eq!(img.get_pixel(50, 5).0, TRACK_COLOURS[3]);
    }

    #[test]
    fn lines_far_outside_or_not_finite_do_not_panic() {
        let mut img = RgbImage::new(8, 8);
        draw_line(&mut img, &Line::new(-1e9, -1e9, 1e9, 1e9), [1, 2, 3], 2);
        draw_line(&mut img, &Line::new(f32::NAN, 0.0, 1.0, 1.0), [1, 2, 3], 2);
        draw_number(&mut img, u32::MAX, 6, 6, [9, 9, 9]);
    }

    #[test]
    fn video_paths_are_recognised_by_extension() {
        assert!(is_video_path(Path::new("out/ov.mp4")));
        assert!(is_video_path(Path::new("ov.MKV")));
        assert!(!is_video_path(Path::new("ov")));
    }
}
