//! The state never travels through the stack: `step` runs on a thread with a 64 KiB
//! stack while the (megabyte) state sits boxed on the heap.

use snowline_core::ingest::Frame;

fn run_on_small_stack<P: Send + 'static>(mut p: Box<P>, f: fn(&mut P, &[u8], usize, usize)) {
    let (w, h) = (340, 185);
    let mut frames = vec![vec![0u8; w * h]; 12];
    for (k, b) in frames.iter_mut().enumerate() {
        snowline_tests::render_test_frame(b, w, h, k);
    }
    std::thread::Builder::new()
        .stack_size(64 * 1024)
        .spawn(move || {
            for fr in &frames {
                f(&mut p, fr, w, h);
            }
        })
        .unwrap()
        .join()
        .expect("step overflowed or panicked on a 64 KiB stack");
}

#[test]
fn sd_step_runs_on_a_64_kib_stack() {
    let p = snowline::state::boxed(snowline_core::Sd::new);
    run_on_small_stack(p, |p, fr, w, h| {
        p.set("median", "t", 5.0).unwrap();
        p.step(&Frame::gray(fr, w, h)).unwrap();
    });
}

#[test]
fn compact_step_runs_on_a_64_kib_stack() {
    let p = snowline::state::boxed(snowline_core::Compact::new);
    run_on_small_stack(p, |p, fr, w, h| {
        p.step(&Frame::gray(fr, w, h)).unwrap();
    });
}
