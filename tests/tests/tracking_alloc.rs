//! The whole pipeline with a busy tracker pool allocates nothing and keeps a constant
//! state over 10,000 steps, and a step with a full pool and a full detection list runs
//! on a 64 KiB stack (issue 5).
//!
//! The scene is a dense grid of bright bars (far more than `M_MAX` = 48 trackable edges
//! and `D_MAX` = 64 detectable ones) drifting and wobbling, with snow, so every capacity
//! of the tracker is exercised: the counters must show the pool full and the detection
//! list at capacity, or the test proves nothing.

#![allow(unsafe_code)] // GlobalAlloc is an unsafe trait; each block says why it is sound.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use snowline_core::detect::{Detection, D_MAX};
use snowline_core::flow::Motion;
use snowline_core::geometry::{Affine, Line};
use snowline_core::image::ImageView;
use snowline_core::ingest::Frame;
use snowline_core::tracks::{GaborScorer, TrackParams, TrackPool, Tracks, M_MAX};

struct Counting;

// Counts are per thread: tests run in parallel (the harness self-test allocates on
// purpose), and only the watching thread's own allocations may count against it.
thread_local! {
    static WATCHING: Cell<bool> = const { Cell::new(false) };
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
    static FREES: Cell<usize> = const { Cell::new(0) };
}

fn count(c: &'static std::thread::LocalKey<Cell<usize>>) {
    if WATCHING.try_with(|w| w.get()).unwrap_or(false) {
        let _ = c.try_with(|n| n.set(n.get() + 1));
    }
}

fn allocs() -> usize {
    ALLOCS.with(|n| n.get())
}

fn frees() -> usize {
    FREES.with(|n| n.get())
}

// The test binary's allocator: counts calls made while this thread is watching, and
// forwards everything to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count(&ALLOCS);
        // SAFETY: forwarded unchanged; the caller upholds `alloc`'s contract.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        count(&FREES);
        // SAFETY: `p` came from `System.alloc` with layout `l` (every path above).
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count(&ALLOCS);
        // SAFETY: as for `dealloc`; `n` is the caller's new size.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn watch<R>(f: impl FnOnce() -> R) -> R {
    WATCHING.with(|w| w.set(true));
    let r = f();
    WATCHING.with(|w| w.set(false));
    r
}

const W: usize = 340;
const H: usize = 185;

/// Frame `k` of the busy scene: 7x5 bars (28x12 px, 70 long edges) on a dim
/// background, shifted by a slow circular drift, with xorshift snow and noise.
fn busy_frame(k: usize) -> Vec<u8> {
    busy_frame_sized(k, W, H, 46.0, 34.0)
}

/// The busy scene at any size, bars on a `px` x `py` grid (bars 0.6 x 0.35 of a cell).
fn busy_frame_sized(k: usize, w: usize, h: usize, px: f32, py: f32) -> Vec<u8> {
    let t = k as f32 * std::f32::consts::TAU / 64.0;
    let (ox, oy) = (3.0 * t.cos(), 2.0 * t.sin());
    let mut s = (k as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut f = vec![0u8; w * h];
    let (bw, bh) = (0.6 * px, 0.35 * py);
    for y in 0..h {
        for x in 0..w {
            let (xf, yf) = (x as f32 - ox - 0.2 * px, y as f32 - oy - 0.3 * py);
            let (cx, cy) = (xf.rem_euclid(px), yf.rem_euclid(py));
            let inside =
                xf >= 0.0 && yf >= 0.0 && xf < w as f32 - px * 0.5 && yf < h as f32 - py * 0.5;
            let bar = inside && cx < bw && cy < bh;
            let v = if bar { 100.0 } else { 45.0 } + (next() % 5) as f32 - 2.0;
            f[y * w + x] = v as u8;
        }
    }
    for _ in 0..(w * h / 1000) {
        let r = next() as usize;
        let (x, y) = (r % w, (r >> 24) % h);
        for j in y..(y + 2).min(h) {
            for i in x..(x + 2).min(w) {
                f[j * w + i] = 220;
            }
        }
    }
    f
}

/// Detector settings under which the busy scene fills every capacity: the scene's bars
/// are small (edges 8–28 px), so the Hough vote and length minima are lowered below
/// the detector's defaults (20 votes, 20 px), pinned here so that a change of defaults
/// cannot quietly stop the capacities from being reached.
fn busy_detector<
    const PW: usize,
    const PH: usize,
    const PIX: usize,
    const T: usize,
    const S: usize,
    const FC: usize,
>(
    p: &mut snowline_core::Pipeline<PW, PH, PIX, T, S, FC>,
    min_length: f64,
) {
    p.set("detect", "min_votes", 12.0).unwrap();
    p.set("detect", "min_length", min_length).unwrap();
}

#[test]
fn counting_allocator_sees_an_allocation() {
    let before = allocs();
    let v = watch(|| std::hint::black_box(vec![1u8; 10]));
    assert!(allocs() > before);
    drop(v);
}

/// Runs `steps` steps of `p` over `frames` (w×h) watched by the counting allocator,
/// with live parameter changes; returns (allocations, frees, frames with a full
/// detection list, most tracks in one frame).
fn watched_run<
    const PW: usize,
    const PH: usize,
    const PIX: usize,
    const T: usize,
    const S: usize,
    const FC: usize,
>(
    p: &mut snowline_core::Pipeline<PW, PH, PIX, T, S, FC>,
    frames: &[Vec<u8>],
    (w, h): (usize, usize),
    steps: usize,
) -> (usize, usize, usize, usize) {
    let a0 = allocs();
    let f0 = frees();
    let (mut full_lists, mut max_tracks) = (0usize, 0usize);
    watch(|| {
        for k in 0..steps {
            // live control between frames, as an operator would
            if k == steps * 3 / 10 {
                p.set("track", "gamma_track", 0.5).unwrap();
                p.set("detect", "gamma_detect", 0.03).unwrap();
            }
            if k == steps * 6 / 10 {
                p.set("track", "gamma_track", 0.4).unwrap();
                p.set("median", "t", 3.0).unwrap();
            }
            let out = p
                .step(&Frame::gray(&frames[k % frames.len()], w, h))
                .unwrap();
            full_lists += (out.detections.len() == D_MAX) as usize;
            max_tracks = max_tracks.max(out.tracks.len());
        }
    });
    (allocs() - a0, frees() - f0, full_lists, max_tracks)
}

#[test]
fn ten_thousand_pipeline_steps_allocate_nothing_and_keep_a_constant_state() {
    // The Tiny shape (64x48) keeps 10,000 full steps affordable in the test profile.
    let (w, h) = (64, 48);
    let frames: Vec<Vec<u8>> = (0..64)
        .map(|k| busy_frame_sized(k, w, h, 30.0, 22.0))
        .collect();
    let mut p = snowline::state::boxed(snowline_core::Tiny::new);
    busy_detector(&mut p, 8.0);
    p.set("track", "min_length", 8.0).unwrap();
    let size = std::mem::size_of_val(&*p);
    let budget = snowline_core::Tiny::BUDGET;
    let (allocs, frees, _, max_tracks) = watched_run(&mut p, &frames, (w, h), 10_000);
    let t = *p.totals();
    println!(
        "Tiny, 10,000 steps: {allocs} allocations, {frees} frees, most tracks {max_tracks}, {:?}",
        t.track
    );
    assert_eq!((allocs, frees), (0, 0), "allocations or frees during step");
    assert_eq!(t.frames, 10_000);
    assert_eq!(std::mem::size_of_val(&*p), size, "state size changed");
    assert_eq!(snowline_core::Tiny::BUDGET, budget);
    assert!(
        t.track.spawned > 0 && max_tracks > 0,
        "the trackers never ran"
    );
    assert!(max_tracks <= M_MAX);
}

#[test]
fn compact_steps_with_a_full_pool_and_full_detection_lists_allocate_nothing() {
    let frames: Vec<Vec<u8>> = (0..64).map(busy_frame).collect();
    let mut p = snowline::state::boxed(snowline_core::Compact::new);
    busy_detector(&mut p, 15.0);
    let (allocs, frees, full_lists, max_tracks) = watched_run(&mut p, &frames, (W, H), 300);
    let t = *p.totals();
    println!(
        "Compact, 300 steps: {allocs} allocations, {frees} frees; frames with a full \
         detection list: {full_lists}; most tracks in a frame: {max_tracks}; {:?}",
        t.track
    );
    assert_eq!((allocs, frees), (0, 0), "allocations or frees during step");
    assert!(max_tracks <= M_MAX);
    // the capacities were reached, so the bounded paths ran
    assert!(full_lists > 0, "the detection list never reached D_MAX");
    assert!(t.track.pool_full > 0, "the tracker pool never filled");
}

/// `M_MAX` live trackers and 64 detections: the largest tracker step there is.
fn full_pool_and_detections() -> (Vec<u8>, Vec<Detection>, Box<TrackPool>) {
    let px = busy_frame(0);
    let img = ImageView::new(&px, W, H).unwrap();
    let mut dets = Vec::new();
    'grid: for r in 0..5 {
        for c in 0..7 {
            let (x0, y0) = (10.0 + 46.0 * c as f32 + 3.0, 10.0 + 34.0 * r as f32);
            // top edge left→right (bar below), bottom edge right→left
            for line in [
                Line::new(x0 - 0.5 + 0.0, y0 - 0.5, x0 + 22.0, y0 - 0.5),
                Line::new(x0 + 22.0, y0 + 11.5, x0, y0 + 11.5),
            ] {
                dets.push(Detection {
                    line,
                    strength: 0.2,
                });
                if dets.len() == D_MAX {
                    break 'grid;
                }
            }
        }
    }
    assert_eq!(dets.len(), D_MAX);
    let mut pool = Box::new(TrackPool::new());
    let mut out = Tracks::new();
    let params = TrackParams {
        min_length: 20.0,
        ..TrackParams::DEFAULT
    };
    let motion = Motion {
        map: Affine::IDENTITY,
        valid: true,
        ..Motion::NONE
    };
    let scorer = GaborScorer {
        img,
        params: snowline_core::gabor::GaborParams::DEFAULT,
    };
    pool.step(&scorer, &motion, &dets, &params, 1, &mut out);
    assert_eq!(pool.len(), M_MAX, "the pool must be full");
    (px, dets, pool)
}

#[test]
fn a_step_with_a_full_pool_and_a_full_detection_list_runs_on_a_64_kib_stack() {
    let (px, dets, mut pool) = full_pool_and_detections();
    let c = std::thread::Builder::new()
        .stack_size(64 * 1024)
        .spawn(move || {
            let img = ImageView::new(&px, W, H).unwrap();
            let scorer = GaborScorer {
                img,
                params: snowline_core::gabor::GaborParams::DEFAULT,
            };
            let motion = Motion {
                map: Affine::translation(0.3, -0.2),
                valid: true,
                ..Motion::NONE
            };
            let params = TrackParams {
                min_length: 20.0,
                ..TrackParams::DEFAULT
            };
            let mut out = Tracks::new();
            let mut c = snowline_core::tracks::TrackCounters::ZERO;
            for _ in 0..5 {
                c = pool.step(&scorer, &motion, &dets, &params, 1, &mut out);
            }
            (c, pool.len())
        })
        .unwrap()
        .join()
        .expect("the tracker step overflowed or panicked on a 64 KiB stack");
    println!("full pool step counters: {c:?}");
    // every detection matched a tracker, started one (replacing a weaker one) or was refused
    assert_eq!(
        c.0.pool_full as usize + c.0.matched as usize + c.0.spawned as usize,
        D_MAX
    );
    assert_eq!(c.1, M_MAX);
}

#[test]
fn a_pipeline_step_with_full_capacities_runs_on_a_64_kib_stack() {
    let frames: Vec<Vec<u8>> = (0..24).map(busy_frame).collect();
    let mut p = snowline::state::boxed(snowline_core::Compact::new);
    busy_detector(&mut p, 15.0);
    let (full, pool_full) = std::thread::Builder::new()
        .stack_size(64 * 1024)
        .spawn(move || {
            let mut full = 0;
            for f in &frames {
                let out = p.step(&Frame::gray(f, W, H)).unwrap();
                full += (out.detections.len() == D_MAX) as usize;
            }
            (full, p.totals().track.pool_full)
        })
        .unwrap()
        .join()
        .expect("step overflowed or panicked on a 64 KiB stack");
    assert!(
        full > 0 && pool_full > 0,
        "capacities not reached: {full} {pool_full}"
    );
}
