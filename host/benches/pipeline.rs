//! The whole pipeline step (issue 5): `Pipeline::step` at 340x185 on a drifting scene of
//! 16 bright bars (32 long edges, so 32 trackers × 30 particles are active), stage by
//! stage; how the step grows with the number of tracked edges and with resolution.
//!
//! `cargo bench -p snowline --bench pipeline` (add `-- --quick` for a fast look).
//! `SNOWLINE_PIPELINE_STEPS=n` runs only n steps of the 340x185 scene after the warm-up
//! and exits, for instruction counts under `valgrind --tool=callgrind` (the difference of
//! two runs with different n is the cost of those steps). Figures are recorded in
//! `docs/tracking.md`; `snowline bench --opencv` compares the stages with an OpenCV +
//! numpy pipeline.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion};
use snowline_core::ingest::Frame;
use snowline_core::pipeline::Stage;
use snowline_core::Sd;

/// Frame `k` of the scene: `bars` bright bars (60 px × 18 px at 340x185, scaled with the
/// frame) on a 4-column grid over a dim vignetted background, drifting on a slow circle,
/// with sensor noise and snow specks.
fn frame(k: usize, w: usize, h: usize, bars: usize) -> Vec<u8> {
    let (sx, sy) = (w as f32 / 340.0, h as f32 / 185.0);
    let t = k as f32 * std::f32::consts::TAU / 90.0;
    let (ox, oy) = (4.0 * sx * t.cos(), 3.0 * sy * t.sin());
    let mut s = (k as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let (cw, ch) = (85.0 * sx, 46.0 * sy);
    let (bw, bh) = (60.0 * sx, 18.0 * sy);
    let mut px = vec![0u8; w * h];
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = (x as f32 / w as f32 - 0.5, y as f32 / h as f32 - 0.5);
            let mut v = 35.0 + 30.0 * (1.0 - 2.0 * (dx * dx + dy * dy));
            let (xf, yf) = (x as f32 - ox - 12.0 * sx, y as f32 - oy - 14.0 * sy);
            if xf >= 0.0 && yf >= 0.0 {
                let (c, r) = ((xf / cw) as usize, (yf / ch) as usize);
                let inside = c < 4 && r * 4 + c < bars;
                if inside && xf - c as f32 * cw < bw && yf - r as f32 * ch < bh {
                    v += 45.0;
                }
            }
            v += (next() % 7) as f32 - 3.0;
            px[y * w + x] = v.clamp(0.0, 255.0) as u8;
        }
    }
    for _ in 0..(w * h / 800) {
        let r = next() as usize;
        let (x, y) = (r % w, (r >> 24) % h);
        for j in y..(y + 2).min(h) {
            for i in x..(x + 2).min(w) {
                px[j * w + i] = 210;
            }
        }
    }
    px
}

const CLIP: usize = 90;
const WARM: usize = 30;

fn clip(w: usize, h: usize, bars: usize) -> Vec<Vec<u8>> {
    (0..CLIP).map(|k| frame(k, w, h, bars)).collect()
}

/// A pipeline that has run `WARM` frames of `frames` (trackers born and confirmed).
fn warmed(frames: &[Vec<u8>], w: usize, h: usize) -> Box<Sd> {
    let mut p = snowline::state::boxed(Sd::new);
    for f in frames.iter().take(WARM) {
        p.step(&Frame::gray(f, w, h)).unwrap();
    }
    p
}

/// Median time per stage and per frame (ms), and mean reported tracks, over `n` frames.
fn timed(p: &mut Sd, frames: &[Vec<u8>], w: usize, h: usize, n: usize) -> ([f64; 5], f64) {
    let mut t: [Vec<f64>; 5] = Default::default();
    let mut tracks = 0usize;
    for k in 0..n {
        let f = &frames[(WARM + k) % frames.len()];
        let mut marks = [Instant::now(); 4];
        let t0 = Instant::now();
        let out = p
            .step_probed(&Frame::gray(f, w, h), |s| {
                let i = match s {
                    Stage::Preprocess => 0,
                    Stage::Motion => 1,
                    Stage::Detect => 2,
                    _ => 3,
                };
                marks[i] = Instant::now();
            })
            .unwrap();
        let end = Instant::now();
        tracks += out.tracks.len();
        let mut prev = t0;
        for (i, m) in marks.iter().enumerate() {
            t[i].push((*m - prev).as_secs_f64() * 1e3);
            prev = *m;
        }
        t[4].push((end - t0).as_secs_f64() * 1e3);
    }
    let mut med = [0.0; 5];
    for (m, v) in med.iter_mut().zip(t.iter_mut()) {
        v.sort_by(|a, b| a.total_cmp(b));
        *m = v[v.len() / 2];
    }
    (med, tracks as f64 / n as f64)
}

fn steps_only() -> bool {
    let Some(n) = std::env::var("SNOWLINE_PIPELINE_STEPS")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
    else {
        return false;
    };
    let frames = clip(340, 185, 16);
    let mut p = warmed(&frames, 340, 185);
    let mut tracks = 0;
    for k in 0..n {
        let f = &frames[(WARM + k) % frames.len()];
        tracks += p.step(&Frame::gray(f, 340, 185)).unwrap().tracks.len();
    }
    println!("{n} steps, {tracks} tracks reported");
    true
}

fn main() {
    if steps_only() {
        return;
    }
    let mut c = Criterion::default()
        .configure_from_args()
        .sample_size(30)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));

    let (w, h) = (340, 185);
    let frames = clip(w, h, 16);
    let mut p = warmed(&frames, w, h);
    let mut g = c.benchmark_group("pipeline");
    let mut k = 0usize;
    g.bench_function("step_340x185_16_bars", |b| {
        b.iter(|| {
            k += 1;
            let f = &frames[(WARM + k) % CLIP];
            black_box(p.step(&Frame::gray(f, w, h)).unwrap().tracks.len())
        })
    });
    g.finish();

    let mut g = c.benchmark_group("pipeline_vs_resolution");
    for (w, h) in [(170usize, 92usize), (340, 185), (384, 288)] {
        let frames = clip(w, h, 16);
        let mut p = warmed(&frames, w, h);
        let mut k = 0usize;
        g.bench_with_input(
            BenchmarkId::from_parameter(format!("{w}x{h}")),
            &w,
            |b, _| {
                b.iter(|| {
                    k += 1;
                    let f = &frames[(WARM + k) % CLIP];
                    black_box(p.step(&Frame::gray(f, w, h)).unwrap().tracks.len())
                })
            },
        );
    }
    g.finish();

    // Ratios in one process, stage by stage (median of 300 frames each).
    println!("\nstage medians (ms) over 300 frames, one core:");
    println!(
        "  {:<26} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7}",
        "scene", "preproc", "motion", "detect", "track", "step", "tracks"
    );
    let row = |name: &str, m: &[f64; 5], tracks: f64| {
        println!(
            "  {name:<26} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>7.1}",
            m[0], m[1], m[2], m[3], m[4], tracks
        );
    };
    let mut track_by_bars = Vec::new();
    for bars in [1usize, 2, 4, 8, 16] {
        let frames = clip(w, h, bars);
        let mut p = warmed(&frames, w, h);
        let (m, tr) = timed(&mut p, &frames, w, h, 300);
        row(&format!("340x185, {bars:>2} bars"), &m, tr);
        track_by_bars.push((bars, m[3], tr));
    }
    for (w, h) in [(170usize, 92usize), (384, 288)] {
        let frames = clip(w, h, 16);
        let mut p = warmed(&frames, w, h);
        let (m, tr) = timed(&mut p, &frames, w, h, 300);
        row(&format!("{w}x{h}, 16 bars"), &m, tr);
    }
    println!("\ntracking time per reported track (340x185):");
    for (bars, t, tr) in track_by_bars {
        println!(
            "  {bars:>2} bars: {:>6.1} tracks, {:>7.2} us per track",
            tr,
            1e3 * t / tr.max(1.0)
        );
    }
    c.final_summary();
}
