//! Preprocessing stages at 340x185 (issue 2): ingest, temporal median (t = 5) and
//! background subtraction, each optimised kernel beside a deliberately naive version in
//! the same process, so the ratio is meaningful on a noisy machine.
//!
//! `cargo bench -p snowline --bench stages`

use criterion::{black_box, Criterion};
use snowline_core::background::{Background, BackgroundParams};
use snowline_core::ingest::{ingest, Frame, IngestParams};
use snowline_core::median::TemporalMedian;

const W: usize = 340;
const H: usize = 185;
const PIX: usize = W * H;

fn frames(n: usize) -> Vec<Vec<u8>> {
    let mut s = 0x2545_f491_4f6c_dd1du64;
    (0..n)
        .map(|_| {
            (0..PIX * 3)
                .map(|_| {
                    s ^= s << 13;
                    s ^= s >> 7;
                    s ^= s << 17;
                    (s >> 24) as u8
                })
                .collect()
        })
        .collect()
}

fn naive_gray(rgb: &[u8], out: &mut [u8]) {
    for (o, p) in out.iter_mut().zip(rgb.chunks_exact(3)) {
        *o = (0.2989 * p[0] as f64 + 0.5870 * p[1] as f64 + 0.1140 * p[2] as f64 + 0.5) as u8;
    }
}

fn naive_median(frames: &[&[u8]], out: &mut [u8]) {
    for (p, o) in out.iter_mut().enumerate() {
        let mut v: Vec<u8> = frames.iter().map(|f| f[p]).collect();
        v.sort_unstable();
        *o = v[(v.len() - 1) / 2];
    }
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    let fr = frames(6);
    let gray: Vec<Vec<u8>> = fr.iter().map(|f| f[..PIX].to_vec()).collect();
    let params = IngestParams::DEFAULT;

    let mut out = vec![0u8; PIX];
    c.bench_function("ingest/gray 340x185", |b| {
        b.iter(|| {
            ingest(
                &Frame::gray(black_box(&gray[0]), W, H),
                &params,
                &mut out,
                W,
                H,
            )
        })
    });
    c.bench_function("ingest/rgb 340x185", |b| {
        b.iter(|| {
            ingest(
                &Frame::rgb(black_box(&fr[0]), W, H),
                &params,
                &mut out,
                W,
                H,
            )
        })
    });
    c.bench_function("ingest/rgb naive f64", |b| {
        b.iter(|| naive_gray(black_box(&fr[0]), &mut out))
    });

    let mut m = snowline::state::boxed(TemporalMedian::<PIX, 9>::new);
    for g in &gray[..5] {
        m.next_slot()[..PIX].copy_from_slice(g);
        m.commit(PIX);
    }
    c.bench_function("median/t=5 network", |b| {
        b.iter(|| m.median_into(5, black_box(&mut out)))
    });
    c.bench_function("median/t=3 network", |b| {
        b.iter(|| m.median_into(3, black_box(&mut out)))
    });
    let refs: Vec<&[u8]> = gray[..5].iter().map(|g| g.as_slice()).collect();
    c.bench_function("median/t=5 naive sort", |b| {
        b.iter(|| naive_median(black_box(&refs), &mut out))
    });

    let mut bg = snowline::state::boxed(Background::<PIX>::new);
    for g in &gray {
        bg.learn(g).unwrap();
    }
    let mut sub = vec![0u8; PIX];
    let bp = BackgroundParams::DEFAULT;
    c.bench_function("background/subtract", |b| {
        b.iter(|| bg.subtract(black_box(&gray[1]), &mut sub, &bp))
    });

    // The three together, as the pipeline runs them per frame (gray input, t = 5).
    let mut k = 0usize;
    c.bench_function("preprocess/ingest+median5+background", |b| {
        b.iter(|| {
            k = (k + 1) % gray.len();
            let (w, h) =
                ingest(&Frame::gray(&gray[k], W, H), &params, m.next_slot(), W, H).unwrap();
            m.commit(w * h);
            m.median_into(5, &mut out);
            bg.subtract(&out, &mut sub, &bp)
        })
    });
    c.bench_function("preprocess/naive", |b| {
        b.iter(|| {
            naive_gray(&fr[0], &mut out);
            naive_median(&refs, &mut sub);
            for (o, (&x, &y)) in out.iter_mut().zip(sub.iter().zip(&gray[2])) {
                *o = (x as f32 - y as f32 + 128.0).clamp(0.0, 255.0) as u8;
            }
        })
    });
    c.final_summary();
}
