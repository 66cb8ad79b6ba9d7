//! The line detector at 340x185 (issue 3): the whole `detect::detect` on a typical snowy
//! frame, each stage alone, and deliberately naive versions in the same process so the
//! ratios mean something on a shared machine.
//!
//! The frame is a real one when `../shared/data/mbari-midwater-snow` is beside the
//! checkout (dense real marine snow: frame 30, cropped to 340x185, background = the
//! per-pixel median of the clip, subtracted by the core's pipeline with its offset of
//! 128), and a synthetic snowy frame otherwise. A second frame adds a man-made
//! structure (a bright bar and a frame corner) to the snow so the Hough and Gabor stages
//! have lines to work on.
//!
//! `cargo bench -p snowline --bench detect` — criterion's estimates, then a table of
//! medians over 400 timed runs of each.

use criterion::{black_box, Criterion};
use snowline_core::canny;
use snowline_core::detect::{self, DetectParams, Detections};
use snowline_core::gabor;
use snowline_core::hough::{self, Segments};
use snowline_core::image::ImageView;
use snowline_core::ingest::Frame;

#[path = "support/timing.rs"]
mod timing;
use timing::median_us;

const W: usize = 340;
const H: usize = 185;
const PIX: usize = W * H;

fn shared_data(name: &str) -> Option<std::path::PathBuf> {
    let here = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    [
        here.join("../../shared/data").join(name),
        std::path::PathBuf::from("/work/shared/data").join(name),
    ]
    .into_iter()
    .find(|p| p.is_dir())
}

/// Real snow frames cropped to 340x185, or `None`.
fn snow_frames() -> Option<Vec<Vec<u8>>> {
    let dir = shared_data("mbari-midwater-snow")?;
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    names.sort();
    let mut out = Vec::new();
    for p in names {
        let img = image::open(&p).ok()?.to_luma8();
        let (w, h) = img.dimensions();
        let (w, h) = (w as usize, h as usize);
        if w < W || h < H {
            return None;
        }
        let y0 = (h - H) / 2;
        let raw = img.into_raw();
        let mut f = Vec::with_capacity(PIX);
        for y in y0..y0 + H {
            f.extend_from_slice(&raw[y * w..y * w + W]);
        }
        out.push(f);
    }
    (!out.is_empty()).then_some(out)
}

/// Preprocessed (median t = 1, background subtracted) frame `k` of the clip.
fn preprocess(frames: &[Vec<u8>], k: usize) -> Vec<u8> {
    let mut p = snowline::state::boxed(snowline_core::Compact::new);
    for f in frames {
        p.learn_background(&Frame::gray(f, W, H)).unwrap();
    }
    p.step(&Frame::gray(&frames[k], W, H)).unwrap();
    p.preprocessed().to_vec()
}

/// A synthetic stand-in: 128 ± noise with 400 bright blobs of 1–6 px.
fn synthetic_snow() -> Vec<u8> {
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    let mut rnd = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut f: Vec<u8> = (0..PIX).map(|_| 126 + (rnd() % 5) as u8).collect();
    for _ in 0..400 {
        let (x, y, r) = (
            (rnd() % W as u64) as i32,
            (rnd() % H as u64) as i32,
            1 + (rnd() % 3) as i32,
        );
        let v = 150 + (rnd() % 100) as u8;
        for dy in -r..r {
            for dx in -r..r {
                let (xx, yy) = (x + dx, y + dy);
                if xx >= 0 && yy >= 0 && (xx as usize) < W && (yy as usize) < H {
                    f[yy as usize * W + xx as usize] = v;
                }
            }
        }
    }
    f
}

/// `snow` plus a bright bar and a dark frame corner (long straight edges).
fn with_structure(snow: &[u8]) -> Vec<u8> {
    let mut f = snow.to_vec();
    for y in 0..H {
        for x in 0..W {
            let i = y * W + x;
            // a bar from (40, 60) to (300, 110), 8 px thick, +25
            let (x1, y1, x2, y2) = (40.0f32, 60.0f32, 300.0f32, 110.0f32);
            let len = ((x2 - x1).powi(2) + (y2 - y1).powi(2)).sqrt();
            let (dx, dy) = ((x2 - x1) / len, (y2 - y1) / len);
            let (rx, ry) = (x as f32 - x1, y as f32 - y1);
            let t = rx * dx + ry * dy;
            let d = (-rx * dy + ry * dx).abs();
            if (0.0..=len).contains(&t) && d < 4.0 {
                f[i] = f[i].saturating_add(25);
            }
            // a darker rectangle corner at the lower right, -15
            if x > 230 && y > 140 {
                f[i] = f[i].saturating_sub(15);
            }
        }
    }
    f
}

/// Naive baseline of the smoothing step: a direct 2-D (non-separable) Gaussian with
/// the same radius and border renormalisation.
fn naive_blur(img: &[u8], sigma: f32, out: &mut [f32]) {
    let r = (4.0 * sigma + 0.5) as isize;
    let k: Vec<f32> = (0..=r)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    for y in 0..H as isize {
        for x in 0..W as isize {
            let (mut num, mut den) = (0.0f32, 0.0f32);
            for dy in -r..=r {
                let yy = y + dy;
                if yy < 0 || yy >= H as isize {
                    continue;
                }
                for dx in -r..=r {
                    let xx = x + dx;
                    if xx < 0 || xx >= W as isize {
                        continue;
                    }
                    let wgt = k[dx.unsigned_abs()] * k[dy.unsigned_abs()];
                    num += wgt * img[yy as usize * W + xx as usize] as f32;
                    den += wgt;
                }
            }
            out[y as usize * W + x as usize] = num / den;
        }
    }
}

/// FNV-1a over bytes.
fn fnv(h: u64, bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(h, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

/// The two worst-case frames: uniform noise (xorshift, fixed seed) and an 8 px
/// checkerboard of 0 and 255.
fn worst_case_frames() -> (Vec<u8>, Vec<u8>) {
    let mut s = 77u64;
    let noise = (0..PIX)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 24) as u8
        })
        .collect();
    let checker = (0..PIX)
        .map(|i| {
            if ((i % W) / 8 + (i / W) / 8) % 2 == 0 {
                255
            } else {
                0
            }
        })
        .collect();
    (noise, checker)
}

/// Digests of the Canny output (default and absolute thresholds, σ 3 and 2) and of the
/// detections for each frame, plus uniform noise and an 8 px checkerboard.
fn print_digests(
    frames: &[&Vec<u8>],
    params: &DetectParams,
    words: &mut [u32],
    bytes: &mut [u8],
    out: &mut Detections,
) {
    let (noise, checker) = worst_case_frames();
    let mut all: Vec<&Vec<u8>> = frames.to_vec();
    all.push(&noise);
    all.push(&checker);
    let cps = [
        params.canny,
        canny::CannyParams::absolute(3.0, 0.5, 1.2),
        canny::CannyParams::absolute(2.0, 2.0, 5.0),
    ];
    for (k, f) in all.iter().enumerate() {
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        for cp in &cps {
            let st = canny::canny(f, W, H, cp, words, bytes).unwrap();
            h = fnv(h, bytes);
            h = fnv(h, &st.low.to_bits().to_le_bytes());
            h = fnv(h, &st.high.to_bits().to_le_bytes());
            h = fnv(h, &st.max_magnitude.to_bits().to_le_bytes());
            h = fnv(h, &st.edge_pixels.to_le_bytes());
        }
        let c = detect::detect(ImageView::new(f, W, H).unwrap(), params, words, bytes, out);
        h = fnv(h, format!("{c:?}").as_bytes());
        for d in out.iter() {
            let l = d.line;
            for v in [l.x1, l.y1, l.x2, l.y2, d.strength] {
                h = fnv(h, &v.to_bits().to_le_bytes());
            }
        }
        println!("digest frame {k}: {h:016x} ({} detections)", out.len());
    }
}

fn main() {
    let (snow, source) = match snow_frames() {
        Some(fr) => (
            preprocess(&fr, 30),
            "mbari-midwater-snow f031, background-subtracted",
        ),
        None => (synthetic_snow(), "synthetic snow (shared data absent)"),
    };
    let lines = with_structure(&snow);
    // `DETECT_DECIMATE=1|2` overrides the Canny grid (for the digests and DETECT_CALLS)
    let mut params = DetectParams::DEFAULT;
    if let Some(d) = std::env::var("DETECT_DECIMATE")
        .ok()
        .and_then(|v| v.parse::<u8>().ok())
    {
        params.canny.decimate = d;
    }
    let mut words = vec![0u32; detect::scratch_words(W, H)];
    let mut bytes = vec![0u8; PIX];
    let mut out = Detections::new();

    // what the frames hold
    for (name, f) in [("snow", &snow), ("snow+structure", &lines)] {
        let img = ImageView::new(f, W, H).unwrap();
        let c = detect::detect(img, &params, &mut words, &mut bytes, &mut out);
        println!(
            "{name}: {} edge px, {} peaks, {} segments, {} detections",
            c.edge_pixels,
            c.peaks,
            c.candidates,
            out.len()
        );
    }

    // `DETECT_DIGEST=1`: print a digest of the Canny maps, thresholds and detections of
    // the frames above and two worst cases, then exit (an optimisation that must not change
    // the output compares these before and after)
    if std::env::var_os("DETECT_DIGEST").is_some() {
        print_digests(&[&snow, &lines], &params, &mut words, &mut bytes, &mut out);
        return;
    }

    // `DETECT_TIME=N`: the median of N timed calls on each frame, one line, and exit: a
    // quick run to alternate with another build's (two builds' figures compare only
    // within a pair of adjacent runs; this machine's speed drifts over seconds)
    if let Some(n) = std::env::var("DETECT_TIME")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
        let mut line = String::new();
        for (name, f) in [("snow", &snow), ("structure", &lines)] {
            let img = ImageView::new(f, W, H).unwrap();
            let m = median_us(n.max(1), || {
                detect::detect(black_box(img), &params, &mut words, &mut bytes, &mut out);
            });
            line += &format!("{name} {m:.1} us  ");
        }
        println!("{}", line.trim_end());
        return;
    }
    // `DETECT_CALLS=N`: run the whole detector N times on the structured frame and exit
    // (for `valgrind --tool=callgrind`: instructions per call = total / N)
    if let Some(n) = std::env::var("DETECT_CALLS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
        let img = ImageView::new(&lines, W, H).unwrap();
        for _ in 0..n {
            detect::detect(black_box(img), &params, &mut words, &mut bytes, &mut out);
        }
        return;
    }

    let mut c = Criterion::default().configure_from_args();
    for (name, f) in [("snow", &snow), ("snow+structure", &lines)] {
        let img = ImageView::new(f, W, H).unwrap();
        c.bench_function(&format!("detect/whole {name} 340x185"), |b| {
            b.iter(|| detect::detect(black_box(img), &params, &mut words, &mut bytes, &mut out))
        });
    }

    // per stage on the structured frame
    let img = ImageView::new(&lines, W, H).unwrap();
    let cp = params.canny;
    let run_canny = |words: &mut [u32], bytes: &mut [u8]| {
        canny::canny(black_box(&lines), W, H, &cp, words, bytes).unwrap()
    };
    let mut edges = vec![0u8; PIX];
    run_canny(&mut words, &mut edges);
    let mut segs = Segments::new();
    let mut work = edges.clone();
    hough::segments(&mut work, W, H, &params.hough, &mut words, &mut segs).unwrap();
    let segs_fixed = segs.clone();
    c.bench_function("detect/canny", |b| {
        b.iter(|| run_canny(&mut words, &mut bytes))
    });
    c.bench_function("detect/hough+segments", |b| {
        b.iter(|| {
            work.copy_from_slice(&edges);
            hough::segments(&mut work, W, H, &params.hough, &mut words, &mut segs).unwrap()
        })
    });
    c.bench_function("detect/gabor all candidates", |b| {
        b.iter(|| {
            segs_fixed
                .iter()
                .map(|s| gabor::strength(img, s, &params.gabor))
                .sum::<f32>()
        })
    });

    // the table of medians, with the naive baselines
    let mut blur = vec![0.0f32; PIX];
    let all_theta = DetectParams {
        hough: hough::HoughParams {
            dir_window: 90.0,
            ..params.hough
        },
        ..params
    };
    let grid = |d: u8| DetectParams {
        canny: params.canny.with_decimate(d),
        ..params
    };
    let (dec1, dec2) = (grid(1), grid(2));
    let probe = snowline_core::geometry::Line::new(60.0, 70.0, 280.0, 105.0);
    // worst cases (tests/tests/detector.rs checks their counters)
    let (noise, checker) = worst_case_frames();
    for (name, f) in [("uniform noise", &noise), ("8 px checkerboard", &checker)] {
        let c = detect::detect(
            ImageView::new(f, W, H).unwrap(),
            &params,
            &mut words,
            &mut bytes,
            &mut out,
        );
        println!("{name}: {c:?}");
    }
    let rows: Vec<(&str, f64)> = vec![
        (
            "detect, snow frame",
            median_us(400, || {
                detect::detect(
                    ImageView::new(black_box(&snow), W, H).unwrap(),
                    &params,
                    &mut words,
                    &mut bytes,
                    &mut out,
                );
            }),
        ),
        (
            "detect, snow + structure",
            median_us(400, || {
                detect::detect(black_box(img), &params, &mut words, &mut bytes, &mut out);
            }),
        ),
        (
            "detect, snow frame, decimate 1 (full resolution)",
            median_us(400, || {
                detect::detect(
                    ImageView::new(black_box(&snow), W, H).unwrap(),
                    &dec1,
                    &mut words,
                    &mut bytes,
                    &mut out,
                );
            }),
        ),
        (
            "detect, snow frame, decimate 2 (half grid)",
            median_us(400, || {
                detect::detect(
                    ImageView::new(black_box(&snow), W, H).unwrap(),
                    &dec2,
                    &mut words,
                    &mut bytes,
                    &mut out,
                );
            }),
        ),
        (
            "detect, snow + structure, decimate 1",
            median_us(400, || {
                detect::detect(black_box(img), &dec1, &mut words, &mut bytes, &mut out);
            }),
        ),
        (
            "detect, snow + structure, decimate 2",
            median_us(400, || {
                detect::detect(black_box(img), &dec2, &mut words, &mut bytes, &mut out);
            }),
        ),
        (
            "  canny (sigma 3, auto thresholds)",
            median_us(400, || {
                run_canny(&mut words, &mut bytes);
            }),
        ),
        (
            "  hough + segments + merge",
            median_us(400, || {
                work.copy_from_slice(&edges);
                hough::segments(&mut work, W, H, &params.hough, &mut words, &mut segs).unwrap();
            }),
        ),
        (
            "  gabor on all candidates",
            median_us(400, || {
                black_box(
                    segs_fixed
                        .iter()
                        .map(|s| gabor::strength(img, s, &params.gabor))
                        .sum::<f32>(),
                );
            }),
        ),
        (
            "gabor::strength, one call",
            median_us(400, || {
                for _ in 0..100 {
                    black_box(gabor::strength(img, black_box(&probe), &params.gabor));
                }
            }) / 100.0,
        ),
        (
            "gabor::modified_strength, one call",
            median_us(400, || {
                for _ in 0..100 {
                    black_box(gabor::modified_strength(
                        img,
                        black_box(&probe),
                        &params.gabor,
                    ));
                }
            }) / 100.0,
        ),
        (
            "worst case: uniform noise",
            median_us(200, || {
                detect::detect(
                    ImageView::new(black_box(&noise), W, H).unwrap(),
                    &params,
                    &mut words,
                    &mut bytes,
                    &mut out,
                );
            }),
        ),
        (
            "worst case: 8 px checkerboard",
            median_us(200, || {
                detect::detect(
                    ImageView::new(black_box(&checker), W, H).unwrap(),
                    &params,
                    &mut words,
                    &mut bytes,
                    &mut out,
                );
            }),
        ),
        (
            "baseline: detect voting all theta (MATLAB hough)",
            median_us(200, || {
                detect::detect(black_box(img), &all_theta, &mut words, &mut bytes, &mut out);
            }),
        ),
        (
            "baseline: naive 2-D Gaussian blur alone",
            median_us(5, || naive_blur(black_box(&lines), 3.0, &mut blur)),
        ),
    ];
    println!("\nframe: {source}; {} segments evaluated", segs_fixed.len());
    println!("{:<52} {:>10}", "median over runs", "µs");
    let whole = rows[1].1;
    for (name, us) in &rows {
        println!("{name:<52} {us:>10.2}   ({:.2}x whole)", us / whole);
    }
    opencv_ratio(&snow, &params, &mut words, &mut bytes, &mut out);
}

/// The bar in the same command: the whole detector on the snowy frame against
/// OpenCV's GaussianBlur(σ = 3) + Canny + HoughLinesP on the same frame with the same
/// thresholds (`fixtures/bench/opencv_detect.py`, one thread), ours timed before and
/// after theirs. Skipped with a note when python3 or OpenCV is missing.
fn opencv_ratio(
    snow: &[u8],
    params: &DetectParams,
    words: &mut [u32],
    bytes: &mut [u8],
    out: &mut Detections,
) {
    let script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/bench/opencv_detect.py");
    let png = std::env::temp_dir().join(format!("snowline-detect-{}.png", std::process::id()));
    if image::GrayImage::from_raw(W as u32, H as u32, snow.to_vec())
        .and_then(|i| i.save(&png).ok())
        .is_none()
    {
        println!("\nOpenCV baseline skipped: cannot write {}", png.display());
        return;
    }
    let st = canny::canny(snow, W, H, &params.canny, words, bytes).unwrap();
    let img = ImageView::new(snow, W, H).unwrap();
    let mut ours = || {
        median_us(400, || {
            detect::detect(black_box(img), params, words, bytes, out);
        })
    };
    let before = ours();
    let res = std::process::Command::new("python3")
        .arg(&script)
        .arg(&png)
        .arg(st.low.to_string())
        .arg(st.high.to_string())
        .args(["--min-votes", &params.hough.min_votes.to_string()])
        .args(["--min-length", &params.hough.min_length.to_string()])
        .args(["--fill-gap", &params.hough.fill_gap.to_string()])
        .output();
    let after = ours();
    let _ = std::fs::remove_file(&png);
    let theirs = match res {
        Ok(o) if o.status.success() => String::from_utf8_lossy(&o.stdout).to_string(),
        Ok(o) => {
            println!(
                "\nOpenCV baseline skipped: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            );
            return;
        }
        Err(e) => {
            println!("\nOpenCV baseline skipped: python3: {e}");
            return;
        }
    };
    let field = |k: &str| -> Option<f64> {
        let i = theirs.find(&format!("\"{k}\": "))? + k.len() + 4;
        theirs[i..].split([',', '}']).next()?.trim().parse().ok()
    };
    let (Some(cv_ms), Some(cv_edges), Some(cv_segs)) =
        (field("median_ms"), field("edge_pixels"), field("segments"))
    else {
        println!("\nOpenCV baseline printed no timing: {theirs}");
        return;
    };
    let ours_ms = 0.5 * (before + after) / 1000.0;
    println!(
        "\nsame command, snowy frame, thresholds low {:.3} high {:.3}:\n  \
         snowline detect (Canny + Hough + segments + Gabor): {ours_ms:.3} ms median \
         ({:.3} before, {:.3} after OpenCV), {} edge px\n  \
         OpenCV GaussianBlur + Canny + HoughLinesP:          {cv_ms:.3} ms median, \
         {cv_edges} edge px, {cv_segs} segments\n  \
         ratio OpenCV / snowline = {:.2} (issue 3 bar: snowline ≤ 0.5 ms, about 1.5 ms / 0.5 ms = 3x)",
        st.low,
        st.high,
        before / 1000.0,
        after / 1000.0,
        st.edge_pixels,
        cv_ms / ours_ms
    );
}
