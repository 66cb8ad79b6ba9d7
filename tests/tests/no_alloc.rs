//! The core never allocates: a counting global allocator watches 1,200 pipeline steps
//! (and background learning and parameter changes between them) and must see zero
//! allocations and zero frees on the stepping thread.

#![allow(unsafe_code)] // GlobalAlloc is an unsafe trait; each block says why it is sound.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);
static FREES: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static WATCHING: Cell<bool> = const { Cell::new(false) };
}

fn watching() -> bool {
    WATCHING.try_with(|w| w.get()).unwrap_or(false)
}

// The test binary's allocator: counts calls made while this thread is watching, and
// forwards everything to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if watching() {
            ALLOCS.fetch_add(1, Ordering::SeqCst);
        }
        // SAFETY: forwarded unchanged; the caller upholds `alloc`'s contract.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        if watching() {
            FREES.fetch_add(1, Ordering::SeqCst);
        }
        // SAFETY: `p` came from `System.alloc` with layout `l` (every path above).
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if watching() {
            ALLOCS.fetch_add(1, Ordering::SeqCst);
        }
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

#[test]
fn counting_allocator_sees_an_allocation() {
    // The harness can fail: an allocation inside the window is counted.
    let before = ALLOCS.load(Ordering::SeqCst);
    let v = watch(|| std::hint::black_box(vec![1u8; 10]));
    assert!(ALLOCS.load(Ordering::SeqCst) > before);
    drop(v);
}

#[test]
fn pipeline_steps_allocate_nothing() {
    use snowline_core::ingest::Frame;
    let (w, h) = (340, 185);
    let frames: Vec<Vec<u8>> = (0..64)
        .map(|k| {
            let mut b = vec![0u8; w * h];
            snowline_tests::render_test_frame(&mut b, w, h, k);
            b
        })
        .collect();
    let mut p = snowline::state::boxed(snowline_core::Sd::new);
    let a0 = ALLOCS.load(Ordering::SeqCst);
    let f0 = FREES.load(Ordering::SeqCst);
    let mut total_tracks = 0usize;
    watch(|| {
        for f in frames.iter().take(8) {
            p.learn_background(&Frame::gray(f, w, h)).unwrap();
        }
        for k in 0..1200 {
            if k == 400 {
                p.set("median", "t", 5.0).unwrap();
            }
            if k == 800 {
                p.set("median", "t", 3.0).unwrap();
                p.reset_background();
            }
            let out = p
                .step(&Frame::gray(&frames[k % frames.len()], w, h))
                .unwrap();
            total_tracks += out.tracks.len() + out.detections.len();
        }
    });
    std::hint::black_box(total_tracks);
    assert_eq!(
        ALLOCS.load(Ordering::SeqCst) - a0,
        0,
        "allocations during step"
    );
    assert_eq!(FREES.load(Ordering::SeqCst) - f0, 0, "frees during step");
    assert_eq!(p.totals().frames, 1200);
}
