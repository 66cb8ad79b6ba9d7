//! The line detector end to end through the core pipeline (issue 3, "Must show"):
//!
//! - synthetic bars (known endpoints, contrast 10–40 gray levels, dim noisy background
//!   with vignetting, background learned from a clip without bars): ≥ 95% of the true
//!   long edges detected within signed similarity 3 px, i.e. with the right
//!   orientation, so a bar's top and bottom edges are two opposite lines;
//! - marine snow alone (bright blobs of 1–6 px, no structure) after median and
//!   background subtraction: ≤ 0.2 detections per frame on average at the defaults,
//!   and the same measured on the real `mbari-midwater-snow` frames when present;
//! - worst cases (pure noise, checkerboards) stay within the capacities, with the
//!   overflow counted.
//!
//! The bar and snow renderers live here on purpose (independent of `snowline synth`).

use snowline_core::detect::{self, DetectParams, Detections, D_MAX};
use snowline_core::geometry::Line;
use snowline_core::hough;
use snowline_core::image::ImageView;
use snowline_core::ingest::Frame;
use snowline_core::similarity::similarity;
use snowline_core::Compact;

const W: usize = 340;
const H: usize = 185;

/// `../shared/data/NAME` beside the checkout, or under `$SNOWLINE_DATA` (for worktrees
/// that do not sit beside the data).
fn data(name: &str) -> Option<std::path::PathBuf> {
    snowline_tests::shared_data(name).or_else(|| {
        let p = std::path::PathBuf::from(std::env::var_os("SNOWLINE_DATA")?).join(name);
        p.is_dir().then_some(p)
    })
}

/// xorshift64* with helpers.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn unit(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, a: f32, b: f32) -> f32 {
        a + (b - a) * self.unit()
    }
    /// Approximately normal (sum of 4 uniforms), unit variance.
    fn normal(&mut self) -> f32 {
        let s: f32 = (0..4).map(|_| self.unit()).sum();
        (s - 2.0) * (3.0f32).sqrt()
    }
}

/// Dim background with vignetting: 34 gray at the centre falling to about 14 in the
/// corners, plus a lamp glow.
fn background_level(x: usize, y: usize) -> f32 {
    let (cx, cy) = (W as f32 / 2.0, H as f32 / 2.0);
    let r2 = ((x as f32 - cx) / cx).powi(2) + ((y as f32 - cy) / cy).powi(2);
    let glow = 8.0 * (-((x as f32 - 120.0).powi(2) + (y as f32 - 20.0).powi(2)) / 2000.0).exp();
    14.0 + 20.0 * (1.0 - 0.5 * r2).max(0.0) + glow
}

/// A bar: axis from p to q, half width, contrast (gray levels added).
#[derive(Clone, Copy, Debug)]
struct Bar {
    p: (f32, f32),
    q: (f32, f32),
    hw: f32,
    contrast: f32,
}

impl Bar {
    /// The two long edges, oriented by the bright-side convention (bright on the right
    /// walking p1 → p2 on screen).
    fn edges(&self) -> [Line; 2] {
        let (dx, dy) = (self.q.0 - self.p.0, self.q.1 - self.p.1);
        let len = (dx * dx + dy * dy).sqrt();
        let (nx, ny) = (-dy / len * self.hw, dx / len * self.hw);
        // edge on the +n side: the bar is on its −n side, so it runs q → p
        let a = Line::new(self.q.0 + nx, self.q.1 + ny, self.p.0 + nx, self.p.1 + ny);
        // edge on the −n side: the bar is on its +n side, so it runs p → q
        let b = Line::new(self.p.0 - nx, self.p.1 - ny, self.q.0 - nx, self.q.1 - ny);
        [a, b]
    }

    /// Coverage of pixel (x, y) by the bar, 4x4 supersampled.
    fn cover(&self, x: usize, y: usize) -> f32 {
        let (dx, dy) = (self.q.0 - self.p.0, self.q.1 - self.p.1);
        let len = (dx * dx + dy * dy).sqrt();
        let (ux, uy) = (dx / len, dy / len);
        let mut c = 0;
        for sy in 0..4 {
            for sx in 0..4 {
                let px = x as f32 + (sx as f32 + 0.5) / 4.0 - 0.5 - self.p.0;
                let py = y as f32 + (sy as f32 + 0.5) / 4.0 - 0.5 - self.p.1;
                let t = px * ux + py * uy;
                let d = (-px * uy + py * ux).abs();
                if (0.0..=len).contains(&t) && d <= self.hw {
                    c += 1;
                }
            }
        }
        c as f32 / 16.0
    }
}

fn random_bar(rng: &mut Rng) -> Bar {
    loop {
        let len = rng.range(60.0, 200.0);
        let ang = rng.range(0.0, std::f32::consts::PI);
        let (c, s) = (ang.cos(), ang.sin());
        let cx = rng.range(20.0, W as f32 - 20.0);
        let cy = rng.range(20.0, H as f32 - 20.0);
        let p = (cx - 0.5 * len * c, cy - 0.5 * len * s);
        let q = (cx + 0.5 * len * c, cy + 0.5 * len * s);
        let m = 12.0;
        let inside = |(x, y): (f32, f32)| x > m && y > m && x < W as f32 - m && y < H as f32 - m;
        if inside(p) && inside(q) {
            return Bar {
                p,
                q,
                hw: rng.range(4.0, 7.0),
                contrast: rng.range(10.0, 40.0),
            };
        }
    }
}

/// Renders background + bars + noise (σ = `noise`) + `blobs` snow blobs.
fn render(rng: &mut Rng, bars: &[Bar], noise: f32, blobs: usize) -> Vec<u8> {
    let mut f = vec![0f32; W * H];
    for y in 0..H {
        for x in 0..W {
            let mut v = background_level(x, y) + noise * rng.normal();
            for b in bars {
                v += b.contrast * b.cover(x, y);
            }
            f[y * W + x] = v;
        }
    }
    for _ in 0..blobs {
        let (x, y) = (rng.range(0.0, W as f32), rng.range(0.0, H as f32));
        let d = rng.range(1.0, 6.0);
        let amp = rng.range(20.0, 120.0);
        let r = d / 2.0;
        let (x0, x1) = (
            (x - r - 1.0).max(0.0) as usize,
            ((x + r + 1.0) as usize).min(W - 1),
        );
        let (y0, y1) = (
            (y - r - 1.0).max(0.0) as usize,
            ((y + r + 1.0) as usize).min(H - 1),
        );
        for yy in y0..=y1 {
            for xx in x0..=x1 {
                let dd = ((xx as f32 - x).powi(2) + (yy as f32 - y).powi(2)).sqrt();
                let c = (r + 0.5 - dd).clamp(0.0, 1.0);
                f[yy * W + xx] += amp * c;
            }
        }
    }
    f.iter()
        .map(|v| v.round().clamp(0.0, 255.0) as u8)
        .collect()
}

fn pipeline_with_background(rng: &mut Rng, noise: f32, blobs: usize) -> Box<Compact> {
    let mut p = snowline::state::boxed(Compact::new);
    for _ in 0..30 {
        let bg = render(rng, &[], noise, blobs);
        p.learn_background(&Frame::gray(&bg, W, H)).unwrap();
    }
    p
}

#[test]
fn synthetic_bars_are_detected_with_both_edges_oriented() {
    let mut rng = Rng(0x5eed_0003);
    let mut p = pipeline_with_background(&mut rng, 2.0, 0);
    let (mut truth, mut found, mut wrong_side_only) = (0, 0, 0);
    let mut by_contrast = [(0u32, 0u32); 4];
    let mut dets_total = 0;
    let frames = 24;
    for k in 0..frames {
        let nb = 2 + k % 3;
        let bars: Vec<Bar> = (0..nb).map(|_| random_bar(&mut rng)).collect();
        let img = render(&mut rng, &bars, 2.0, 0);
        let out = p.step(&Frame::gray(&img, W, H)).unwrap();
        dets_total += out.detections.len();
        for b in &bars {
            for e in b.edges() {
                truth += 1;
                let bin = (((b.contrast - 10.0) / 7.5) as usize).min(3);
                by_contrast[bin].0 += 1;
                let best = out
                    .detections
                    .iter()
                    .map(|d| similarity(&e, &d.line))
                    .fold(f32::INFINITY, f32::min);
                if best <= 3.0 {
                    found += 1;
                    by_contrast[bin].1 += 1;
                } else if out
                    .detections
                    .iter()
                    .any(|d| similarity(&e.reversed(), &d.line) <= 3.0)
                {
                    wrong_side_only += 1;
                }
            }
        }
    }
    let rate = found as f64 / truth as f64;
    println!(
        "synthetic bars: {found}/{truth} long edges detected within S <= 3 px ({:.1}%), \
         {wrong_side_only} only with the wrong orientation; {:.1} detections/frame",
        100.0 * rate,
        dets_total as f64 / frames as f64
    );
    for (i, (t, f)) in by_contrast.iter().enumerate() {
        println!(
            "  contrast {:.1}-{:.1}: {f}/{t}",
            10.0 + 7.5 * i as f32,
            17.5 + 7.5 * i as f32
        );
    }
    assert_eq!(
        wrong_side_only, 0,
        "an edge came out with the wrong bright side"
    );
    assert!(
        rate >= 0.95,
        "only {:.1}% of the bar edges detected",
        100.0 * rate
    );
}

#[test]
fn marine_snow_alone_gives_almost_no_detections() {
    let mut rng = Rng(0x5eed_5a0e);
    let mut p = pipeline_with_background(&mut rng, 2.0, 250);
    let frames = 40;
    let mut dets = 0;
    for _ in 0..frames {
        let img = render(&mut rng, &[], 2.0, 250);
        let out = p.step(&Frame::gray(&img, W, H)).unwrap();
        dets += out.detections.len();
    }
    let per = dets as f64 / frames as f64;
    println!("synthetic snow (250 blobs of 1-6 px per frame): {per:.3} detections/frame");
    assert!(per <= 0.2, "{per} detections per frame on snow alone");
}

#[test]
fn real_midwater_snow_detections_per_frame() {
    let Some(dir) = data("mbari-midwater-snow") else {
        println!("skipping: ../shared/data/mbari-midwater-snow is absent");
        return;
    };
    let frames = snowline_tests::load_gray_dir(&dir);
    let crop = |f: &(Vec<u8>, usize, usize)| -> Vec<u8> {
        let (d, w, h) = f;
        let y0 = (h - H) / 2;
        (y0..y0 + H)
            .flat_map(|y| d[y * w..y * w + W].iter().copied())
            .collect()
    };
    let clip: Vec<Vec<u8>> = frames.iter().map(crop).collect();
    // background from the first half, scored on the second half (no frame is its own
    // background)
    let half = clip.len() / 2;
    let mut p = snowline::state::boxed(Compact::new);
    for f in &clip[..half] {
        p.learn_background(&Frame::gray(f, W, H)).unwrap();
    }
    let mut dets = 0;
    let mut strongest = 0.0f32;
    for f in &clip[half..] {
        let out = p.step(&Frame::gray(f, W, H)).unwrap();
        dets += out.detections.len();
        for d in &out.detections {
            strongest = strongest.max(d.strength);
        }
    }
    let n = clip.len() - half;
    let per = dets as f64 / n as f64;
    println!(
        "real midwater snow: {dets} detections in {n} frames ({per:.3}/frame), strongest G {strongest:.3}"
    );
    assert!(per <= 0.2, "{per} detections per frame on real snow");
}

#[test]
fn noise_and_checkerboards_stay_within_capacities_with_overflow_counted() {
    let mut words = vec![0u32; detect::scratch_words(W, H)];
    let mut bytes = vec![0u8; W * H];
    let mut out = Detections::new();
    let mut rng = Rng(77);
    let noise: Vec<u8> = (0..W * H).map(|_| rng.next() as u8).collect();
    let mut frames = vec![("uniform noise", noise)];
    for cell in [1usize, 2, 3, 8] {
        let f = (0..W * H)
            .map(|i| {
                let (x, y) = (i % W, i / W);
                if (x / cell + y / cell) % 2 == 0 {
                    255
                } else {
                    0
                }
            })
            .collect();
        frames.push((
            ["checker 1", "checker 2", "checker 3", "checker 8"][cell.min(4) - 1],
            f,
        ));
    }
    let permissive = DetectParams {
        gamma_detect: 0.0,
        hough: hough::HoughParams {
            min_votes: 2,
            min_length: 2.0,
            dir_window: 90.0,
            max_peaks: hough::P_MAX,
            ..hough::HoughParams::DEFAULT
        },
        ..DetectParams::DEFAULT
    };
    let mut overflowed = false;
    for (name, f) in &frames {
        for (pname, params) in [
            ("defaults", DetectParams::DEFAULT),
            ("permissive", permissive),
        ] {
            let img = ImageView::new(f, W, H).unwrap();
            let t = std::time::Instant::now();
            let c = detect::detect(img, &params, &mut words, &mut bytes, &mut out);
            let ms = t.elapsed().as_secs_f64() * 1e3;
            println!(
                "{name}, {pname}: {c:?}, {} detections, {ms:.2} ms",
                out.len()
            );
            assert!(out.len() <= D_MAX);
            // the rounds, plus the line-hysteresis round when it is on
            let rounds = params.hough.rounds + (params.hough.weak_length > 0.0) as usize;
            assert!(c.peaks as usize <= params.hough.max_peaks * rounds);
            assert!(c.candidates as usize <= hough::S_MAX);
            assert!(c.edge_pixels as usize <= (W - 2) * (H - 2));
            assert_eq!(c.skipped, 0);
            overflowed |= c.peaks_dropped > 0 || c.segments_dropped > 0 || c.dropped > 0;
            if pname == "permissive" && *name == "uniform noise" {
                assert!(
                    c.peaks_dropped > 0 || c.segments_dropped > 0 || c.dropped > 0,
                    "{name}: expected an overflow to be counted"
                );
            }
        }
    }
    assert!(overflowed);
}
