//! Tracking alone: `TrackPool::step` with 32 live trackers × 30 particles at 340x185, how
//! its time grows with the number of trackers (it must be linear) and with resolution,
//! against the baseline of the bare Gabor evaluations it makes (same process).
//!
//! `cargo bench -p snowline --bench track` (add `-- --quick` for a fast look). Figures
//! are recorded in `docs/tracking.md`.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion};
use snowline_core::detect::Detection;
use snowline_core::flow::{Motion, NoMotion};
use snowline_core::gabor::GaborParams;
use snowline_core::geometry::Affine;
use snowline_core::geometry::Line;
use snowline_core::image::ImageView;
use snowline_core::tracks::{EdgeScorer, GaborScorer, TrackParams, TrackPool, Tracks};

const GP: GaborParams = GaborParams::DEFAULT;

#[path = "support/scene.rs"]
mod scene;

const STILL: Motion = Motion {
    map: Affine::IDENTITY,
    valid: true,
    reason: NoMotion::None,
};

/// The trackers' scoring before the coarse likelihood: every particle weighted by the
/// full 16-tap Gabor filter, and the modified Gabor recomputing the mean's strength. The
/// baseline of the `likelihood` ratio below (same process, same scene).
struct FullScorer<'a>(GaborScorer<'a>);

impl EdgeScorer for FullScorer<'_> {
    fn size(&self) -> (usize, usize) {
        self.0.size()
    }
    fn strength(&self, line: &Line) -> f32 {
        self.0.strength(line)
    }
    fn support(&self, line: &Line) -> f32 {
        self.0.support(line)
    }
}

/// A pool with one tracker per detection, after a few frames to settle.
fn warmed(img: ImageView<'_, u8>, dets: &[Detection], p: &TrackParams) -> Box<TrackPool> {
    let mut pool = Box::new(TrackPool::new());
    let mut out = Tracks::new();
    for _ in 0..5 {
        pool.step(
            &GaborScorer { img, params: GP },
            &STILL,
            dets,
            p,
            1,
            &mut out,
        );
    }
    pool
}

/// Median wall time of `f` over `runs` calls.
fn median(runs: usize, mut f: impl FnMut()) -> Duration {
    let mut t: Vec<Duration> = (0..runs)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed()
        })
        .collect();
    t.sort();
    t[runs / 2]
}

/// `SNOWLINE_TRACK_STEPS=n`: run only n steps of the warmed 32x30 pool at 340x185 and
/// exit, for instruction counting under callgrind (the difference of two runs with
/// different n is the cost of those steps, free of timer noise and of the machine's load):
/// `SNOWLINE_TRACK_STEPS=20 valgrind --tool=callgrind target/release/deps/track-*`.
fn steps_only() -> bool {
    let Some(n) = std::env::var("SNOWLINE_TRACK_STEPS")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
    else {
        return false;
    };
    let var = |k: &str, d: usize| {
        std::env::var(k)
            .ok()
            .and_then(|s| s.parse::<usize>().ok())
            .unwrap_or(d)
    };
    // SNOWLINE_TRACK_N trackers (default 32) on a SNOWLINE_TRACK_W x SNOWLINE_TRACK_H frame
    let (trackers, w, h) = (
        var("SNOWLINE_TRACK_N", 32).clamp(1, 32),
        var("SNOWLINE_TRACK_W", 340),
        var("SNOWLINE_TRACK_H", 185),
    );
    let p = TrackParams::DEFAULT;
    let (px, dets) = scene::bars(w, h, 16);
    let dets = &dets[..trackers];
    let img = ImageView::new(&px, w, h).unwrap();
    let mut pool = warmed(img, dets, &p);
    let mut out = Tracks::new();
    // SNOWLINE_TRACK_FULL=1: weight the particles with the full filter (the baseline)
    let full = var("SNOWLINE_TRACK_FULL", 0) != 0;
    // each step timed too: the median is a quick figure to alternate with another
    // build's (under callgrind it is meaningless, and the count is unaffected)
    let mut t = Vec::with_capacity(n);
    for _ in 0..n {
        let g = GaborScorer { img, params: GP };
        let s = std::time::Instant::now();
        if full {
            pool.step(&FullScorer(g), &STILL, dets, &p, 1, &mut out);
        } else {
            pool.step(&g, &STILL, dets, &p, 1, &mut out);
        }
        t.push(s.elapsed().as_secs_f64() * 1e6);
    }
    t.sort_by(|a, b| a.total_cmp(b));
    let median = t.get(n / 2).copied().unwrap_or(0.0);
    println!(
        "{n} steps, {} live trackers, median step {median:.1} us",
        pool.len()
    );
    true
}

fn main() {
    if steps_only() {
        return;
    }
    let p = TrackParams::DEFAULT;
    let mut c = Criterion::default()
        .configure_from_args()
        .sample_size(30)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));

    // 32 trackers x 30 particles at 340x185, with and without matched detections
    let (px, dets) = scene::bars(340, 185, 16);
    let img = ImageView::new(&px, 340, 185).unwrap();
    let mut pool = warmed(img, &dets, &p);
    println!("live trackers at 340x185: {}", pool.len());
    let mut out = Tracks::new();
    let mut g = c.benchmark_group("track");
    g.bench_function("step_32x30_matched", |b| {
        b.iter(|| {
            pool.step(
                &GaborScorer { img, params: GP },
                &STILL,
                black_box(&dets),
                &p,
                1,
                &mut out,
            )
        })
    });
    g.bench_function("step_32x30_coasting_detections_absent", |b| {
        // no detections: alpha = 0 for every tracker; restore the pool each batch
        b.iter_batched(
            || warmed(img, &dets, &p),
            |mut pl| {
                pl.step(
                    &GaborScorer { img, params: GP },
                    &STILL,
                    &[],
                    &p,
                    1,
                    &mut out,
                )
            },
            criterion::BatchSize::LargeInput,
        )
    });
    // the baseline: the Gabor evaluations alone (30 particles + mean strength + modified)
    g.bench_function("baseline_gabor_1024_strength_32_modified", |b| {
        b.iter(|| {
            let mut s = 0.0f32;
            for d in dets.iter() {
                for _ in 0..32 {
                    s += snowline_core::gabor::strength(img, black_box(&d.line), &GP);
                }
                s += snowline_core::gabor::modified_strength(img, &d.line, &GP);
            }
            s
        })
    });
    g.finish();

    let mut g = c.benchmark_group("track_vs_trackers");
    for n in [1usize, 2, 4, 8, 16, 32] {
        let d = &dets[..n];
        let mut pool = warmed(img, d, &p);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| pool.step(&GaborScorer { img, params: GP }, &STILL, d, &p, 1, &mut out))
        });
    }
    g.finish();

    let mut g = c.benchmark_group("track_vs_resolution");
    for (w, h) in [(170usize, 92usize), (340, 185), (384, 288)] {
        let (px, dets) = scene::bars(w, h, 16);
        let img = ImageView::new(&px, w, h).unwrap();
        let mut pool = warmed(img, &dets, &p);
        g.bench_with_input(
            BenchmarkId::from_parameter(format!("{w}x{h}")),
            &w,
            |b, _| {
                b.iter(|| {
                    pool.step(
                        &GaborScorer { img, params: GP },
                        &STILL,
                        &dets,
                        &p,
                        1,
                        &mut out,
                    )
                })
            },
        );
    }
    g.finish();

    // Ratios in one process: time per tracker across pool sizes, and tracking over the
    // bare Gabor baseline.
    println!("\nratios (median of 300 runs each):");
    let base = {
        let mut pool = warmed(img, &dets[..1], &p);
        median(300, || {
            pool.step(
                &GaborScorer { img, params: GP },
                &STILL,
                &dets[..1],
                &p,
                1,
                &mut out,
            );
        })
    };
    for n in [1usize, 2, 4, 8, 16, 32] {
        let d = &dets[..n];
        let mut pool = warmed(img, d, &p);
        let live = pool.len();
        let t = median(300, || {
            pool.step(&GaborScorer { img, params: GP }, &STILL, d, &p, 1, &mut out);
        });
        println!(
            "  {n:>2} trackers ({live} live): {:>8.1} us, {:>6.2} us/tracker, {:>5.2}x the 1-tracker time",
            t.as_secs_f64() * 1e6,
            t.as_secs_f64() * 1e6 / n as f64,
            t.as_secs_f64() / base.as_secs_f64()
        );
    }
    let gabor = median(300, || {
        let mut s = 0.0f32;
        for d in dets.iter() {
            for _ in 0..32 {
                s += snowline_core::gabor::strength(img, black_box(&d.line), &GP);
            }
            s += snowline_core::gabor::modified_strength(img, &d.line, &GP);
        }
        black_box(s);
    });
    let coarse = median(300, || {
        let mut s = 0.0f32;
        for d in dets.iter() {
            for _ in 0..30 {
                s += snowline_core::gabor::strength_coarse(img, black_box(&d.line), &GP);
            }
            let g = snowline_core::gabor::strength(img, &d.line, &GP);
            s += g + snowline_core::gabor::modified_strength_given(img, &d.line, &GP, g);
        }
        black_box(s);
    });
    // the same 32x30 step with the full filter for every particle (the scoring before the
    // coarse likelihood), interleaved with the current one so that both see the same load
    let (mut full_t, mut coarse_t) = (Vec::new(), Vec::new());
    let mut pool_full = warmed(img, &dets, &p);
    let mut pool_coarse = warmed(img, &dets, &p);
    for _ in 0..300 {
        let s = Instant::now();
        pool_full.step(
            &FullScorer(GaborScorer { img, params: GP }),
            &STILL,
            &dets,
            &p,
            1,
            &mut out,
        );
        full_t.push(s.elapsed());
        let s = Instant::now();
        pool_coarse.step(
            &GaborScorer { img, params: GP },
            &STILL,
            &dets,
            &p,
            1,
            &mut out,
        );
        coarse_t.push(s.elapsed());
    }
    full_t.sort();
    coarse_t.sort();
    println!(
        "  32x30 step, full-filter likelihood {:.1} us, coarse likelihood {:.1} us: {:.2}x faster",
        full_t[150].as_secs_f64() * 1e6,
        coarse_t[150].as_secs_f64() * 1e6,
        full_t[150].as_secs_f64() / coarse_t[150].as_secs_f64()
    );
    println!(
        "  Gabor evaluations of one step: full-filter scoring {:.1} us, coarse scoring {:.1} us ({:.2}x)",
        gabor.as_secs_f64() * 1e6,
        coarse.as_secs_f64() * 1e6,
        gabor.as_secs_f64() / coarse.as_secs_f64()
    );
    let mut pool = warmed(img, &dets, &p);
    let t32 = median(300, || {
        pool.step(
            &GaborScorer { img, params: GP },
            &STILL,
            &dets,
            &p,
            1,
            &mut out,
        );
    });
    println!(
        "  32x30 step {:.1} us; its Gabor evaluations alone {:.1} us ({:.0} % of the step)",
        t32.as_secs_f64() * 1e6,
        coarse.as_secs_f64() * 1e6,
        100.0 * coarse.as_secs_f64() / t32.as_secs_f64()
    );
    c.final_summary();
}
