//! Global affine motion at 340x185 (issue 4): the full estimate (pyramid, iterations,
//! robust weights), the thesis's one-step estimate, and a naive f32 one-step in the same
//! process as the baseline for a ratio.
//!
//! `full_cached` is the full estimate as a stream runs it (`Flow::estimate_cached`, what
//! the `Sd` pipeline calls): the previous frame's pyramid halves come from the cache the
//! call before filled. Each sample starts from a fresh estimator and a copy of a cache
//! primed with the first frame as the current one (the copy is set-up, not timed), so
//! it is the same a → b problem as `full`, with no warm start in either.
//!
//! `cargo bench -p snowline --bench flow` (frames from `fixtures/flow/`).
//!
//! The machine is shared, so next to criterion's wall-clock group (`flow_340x185`)
//! the same functions are timed in *thread CPU time* (`flow_340x185_cpu`), read from
//! `/proc/thread-self/schedstat` (nanoseconds on the CPU): time the thread spent
//! waiting for a core while others ran is not counted. It advances at scheduler events,
//! so that group takes 30 equal samples of ≈ 0.2 s. Off Linux only wall time runs.

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{black_box, BatchSize, BenchmarkGroup, Criterion, SamplingMode};
use snowline_core::flow::{cache_len, one_step, scratch_words, Flow, FlowParams};
use snowline_core::image::ImageView;
use snowline_core::math;
use std::path::PathBuf;

#[path = "support/timing.rs"]
mod timing;
use timing::median_us;

/// Thread CPU time in nanoseconds, from `/proc/thread-self/schedstat`.
struct CpuTime(WallTime);

fn thread_cpu_ns() -> u64 {
    snowline::bench::thread_sched().map_or(0, |(on_cpu, _)| on_cpu)
}

impl Measurement for CpuTime {
    type Intermediate = u64;
    type Value = u64;
    fn start(&self) -> u64 {
        thread_cpu_ns()
    }
    fn end(&self, i: u64) -> u64 {
        thread_cpu_ns().saturating_sub(i)
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, v: &u64) -> f64 {
        *v as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        self.0.formatter()
    }
}

const W: usize = 340;
const H: usize = 185;

fn load(name: &str) -> Vec<u8> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../fixtures/flow")
        .join(name);
    let img = image::open(&p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .to_luma8();
    assert_eq!(img.dimensions(), (W as u32, H as u32));
    img.into_raw()
}

/// The textbook one-step estimate in f32: separable Gaussian into float images,
/// derivative images, then the full 6-column row and its 21 + 6 products per pixel,
/// Gaussian elimination with partial pivoting. Returns [vx0, vy0, d, r, s1, s2].
fn naive_one_step(a: &[u8], b: &[u8], sigma: f32) -> [f32; 6] {
    let r = math::ceil(3.0 * sigma) as isize;
    let k: Vec<f32> = (-r..=r)
        .map(|i| math::exp(-0.5 * (i * i) as f32 / (sigma * sigma)))
        .collect();
    let ks: f32 = k.iter().sum();
    let k: Vec<f32> = k.iter().map(|v| v / ks).collect();
    let smooth = |src: &[u8]| {
        let mut t = vec![0f32; W * H];
        let mut o = vec![0f32; W * H];
        for y in 0..H {
            for x in 0..W {
                let mut s = 0.0;
                for (j, kv) in k.iter().enumerate() {
                    let xx = (x as isize + j as isize - r).clamp(0, W as isize - 1) as usize;
                    s += kv * src[y * W + xx] as f32;
                }
                t[y * W + x] = s;
            }
        }
        for y in 0..H {
            for x in 0..W {
                let mut s = 0.0;
                for (j, kv) in k.iter().enumerate() {
                    let yy = (y as isize + j as isize - r).clamp(0, H as isize - 1) as usize;
                    s += kv * t[yy * W + x];
                }
                o[y * W + x] = s;
            }
        }
        o
    };
    let (i1, i2) = (smooth(a), smooth(b));
    let (cx, cy) = (0.5 * (W as f32 - 1.0), 0.5 * (H as f32 - 1.0));
    let mut n = [[0f32; 6]; 6];
    let mut rhs = [0f32; 6];
    for y in 1..H - 1 {
        for x in 1..W - 1 {
            let s = |xx: usize, yy: usize| i1[yy * W + xx] + i2[yy * W + xx];
            let gx = 0.25 * (s(x + 1, y) - s(x - 1, y));
            let gy = 0.25 * (s(x, y + 1) - s(x, y - 1));
            let gt = i1[y * W + x] - i2[y * W + x];
            let (xs, ys) = (x as f32 - cx, y as f32 - cy);
            let m = [
                gx,
                gy,
                xs * gx + ys * gy,
                xs * gy - ys * gx,
                xs * gx - ys * gy,
                ys * gx + xs * gy,
            ];
            for i in 0..6 {
                for j in i..6 {
                    n[i][j] += m[i] * m[j];
                }
                rhs[i] -= m[i] * gt;
            }
        }
    }
    for i in 0..6 {
        for j in 0..i {
            n[i][j] = n[j][i];
        }
    }
    // Gaussian elimination with partial pivoting
    for c in 0..6 {
        let p = (c..6)
            .max_by(|&u, &v| math::abs(n[u][c]).total_cmp(&math::abs(n[v][c])))
            .unwrap_or(c);
        n.swap(c, p);
        rhs.swap(c, p);
        for rr in c + 1..6 {
            let f = n[rr][c] / n[c][c];
            for cc in c..6 {
                n[rr][cc] -= f * n[c][cc];
            }
            rhs[rr] -= f * rhs[c];
        }
    }
    let mut x = [0f32; 6];
    for rr in (0..6).rev() {
        let mut s = rhs[rr];
        for cc in rr + 1..6 {
            s -= n[rr][cc] * x[cc];
        }
        x[rr] = s / n[rr][rr];
    }
    x
}

fn pairs() -> Vec<(String, Vec<u8>, Vec<u8>)> {
    ["tex_snow_rot5", "bars_snow_t12", "bars_clear_t0.5"]
        .iter()
        .map(|n| {
            (
                n.to_string(),
                load(&format!("{n}_0.png")),
                load(&format!("{n}_1.png")),
            )
        })
        .collect()
}

fn run<M: Measurement>(g: &mut BenchmarkGroup<'_, M>) {
    let mut words = vec![0u32; scratch_words(W, H)];
    let mut bytes = vec![0u8; W * H];
    for (name, a, b) in &pairs() {
        let (va, vb) = (
            ImageView::new(a, W, H).unwrap(),
            ImageView::new(b, W, H).unwrap(),
        );
        g.bench_function(format!("full/{name}"), |bn| {
            bn.iter(|| {
                // a fresh state: no warm start from the previous iteration
                let mut f = Flow::new();
                black_box(f.estimate(va, vb, &FlowParams::DEFAULT, &mut words, &mut bytes))
            })
        });
        // primed: the cache holds `a` as the last current frame
        let mut primed = vec![0u16; cache_len(W, H)];
        let d = FlowParams::DEFAULT;
        Flow::new().estimate_cached(vb, va, &d, &mut words, &mut bytes, &mut primed);
        {
            let (mut f, mut cache) = (Flow::new(), primed.clone());
            let m = f.estimate_cached(va, vb, &d, &mut words, &mut bytes, &mut cache);
            let fresh = Flow::new().estimate(va, vb, &d, &mut words, &mut bytes);
            assert!(
                f.report().cached_previous && m == fresh,
                "{name}: not the same estimate"
            );
        }
        g.bench_function(format!("full_cached/{name}"), |bn| {
            bn.iter_batched_ref(
                || (Flow::new(), primed.clone()),
                |(f, cache)| {
                    black_box(f.estimate_cached(va, vb, &d, &mut words, &mut bytes, cache))
                },
                BatchSize::SmallInput,
            )
        });
        g.bench_function(format!("one_step/{name}"), |bn| {
            bn.iter(|| {
                black_box(one_step(va, vb, &FlowParams::DEFAULT, &mut words, &mut bytes).ok())
            })
        });
        g.bench_function(format!("naive_one_step/{name}"), |bn| {
            bn.iter(|| black_box(naive_one_step(a, b, FlowParams::DEFAULT.sigma)))
        });
    }
}

/// `FLOW_TIME=N`: the medians of N timed calls of the full, cached and one-step estimates
/// on each pair, one line, and exit (a quick run to alternate with another build's; this
/// machine's speed drifts over seconds, so builds compare only within adjacent runs).
/// Each cached call's time includes restoring the primed cache (a copy of
/// `cache_len` u16, a few µs).
fn quick(n: usize) {
    let mut words = vec![0u32; scratch_words(W, H)];
    let mut bytes = vec![0u8; W * H];
    let d = FlowParams::DEFAULT;
    let mut line = String::new();
    for (name, a, b) in &pairs() {
        let (va, vb) = (
            ImageView::new(a, W, H).unwrap(),
            ImageView::new(b, W, H).unwrap(),
        );
        let full = median_us(n, || {
            black_box(Flow::new().estimate(va, vb, &d, &mut words, &mut bytes));
        });
        let mut primed = vec![0u16; cache_len(W, H)];
        Flow::new().estimate_cached(vb, va, &d, &mut words, &mut bytes, &mut primed);
        let mut cache = primed.clone();
        let cached = median_us(n, || {
            cache.copy_from_slice(&primed);
            black_box(Flow::new().estimate_cached(va, vb, &d, &mut words, &mut bytes, &mut cache));
        });
        let one = median_us(n, || {
            black_box(one_step(va, vb, &d, &mut words, &mut bytes).ok());
        });
        line += &format!("{name}: full {full:.1} cached {cached:.1} one {one:.1} us  ");
    }
    println!("{}", line.trim_end());
}

fn main() {
    if let Some(n) = std::env::var("FLOW_TIME")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
        quick(n.max(1));
        return;
    }
    let mut c = Criterion::default().configure_from_args();
    {
        let mut g = c.benchmark_group("flow_340x185");
        run(&mut g);
        g.finish();
    }
    if thread_cpu_ns() > 0 {
        let mut c = Criterion::default()
            .with_measurement(CpuTime(WallTime))
            .configure_from_args();
        let mut g = c.benchmark_group("flow_340x185_cpu");
        // the kernel advances a thread's schedstat at scheduler events only: equal,
        // long samples (≈ 0.2 s each) keep that granularity out of the figures
        g.sampling_mode(SamplingMode::Flat)
            .sample_size(30)
            .measurement_time(std::time::Duration::from_secs(6));
        run(&mut g);
        g.finish();
    }
    c.final_summary();
}
