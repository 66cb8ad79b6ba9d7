//! The bounded-memory background estimator against the exact per-pixel temporal median
//! (which needs every frame stored). Figures are printed (`--nocapture`) and bounded;
//! `docs/background.md` reports them.

use snowline_core::ingest::Frame;

const PIX: usize = 340 * 191;

fn exact_median(frames: &[Vec<u8>], p: usize) -> f32 {
    let mut v: Vec<u8> = frames.iter().map(|f| f[p]).collect();
    v.sort_unstable();
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2] as f32
    } else {
        (v[n / 2 - 1] as f32 + v[n / 2] as f32) / 2.0
    }
}

/// (mean, max, 99th percentile) absolute error in gray levels.
fn errors(frames: &[Vec<u8>], w: usize, h: usize) -> (f32, f32, f32) {
    let len = w * h;
    let mut p = snowline::state::boxed(snowline_core::Sd::new);
    for f in frames {
        p.learn_background(&Frame::gray(&f[..len], w, h)).unwrap();
    }
    let mut est = vec![0u8; len];
    p.background().gray_into(&mut est);
    let mut errs: Vec<f32> = (0..len)
        .map(|p| (est[p] as f32 - exact_median(frames, p)).abs())
        .collect();
    let mean = errs.iter().sum::<f32>() / len as f32;
    errs.sort_by(|a, b| a.partial_cmp(b).unwrap());
    (mean, errs[len - 1], errs[len * 99 / 100])
}

#[test]
fn estimator_is_close_to_exact_median_on_real_rov_clip() {
    let Some(dir) = snowline_tests::shared_data("mbari-dark-hardware") else {
        eprintln!("skipping: ../shared/data/mbari-dark-hardware not present");
        return;
    };
    let frames: Vec<Vec<u8>> = snowline_tests::load_gray_dir(&dir)
        .into_iter()
        .map(|(px, w, h)| {
            assert_eq!(w * h, PIX);
            px
        })
        .collect();
    assert_eq!(frames.len(), 65);
    let (mean, max, p99) = errors(&frames, 340, 191);
    println!(
        "mbari-dark-hardware, 65 frames: mean {mean:.3}, p99 {p99:.1}, max {max:.1} gray levels"
    );
    assert!(mean <= 1.0, "mean error {mean}");
    assert!(p99 <= 4.0, "99th percentile error {p99}");
}

#[test]
fn estimator_is_close_to_exact_median_on_noisy_snowy_frames() {
    // 90 frames: a smooth lit field, Gaussian-ish sensor noise (σ ≈ 3), and 3% of pixels
    // per frame hit by bright snow.
    let (w, h) = (340, 185);
    let mut s = 0x1234_5678_9abc_def0u64;
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let frames: Vec<Vec<u8>> = (0..90)
        .map(|_| {
            let mut f = vec![0u8; PIX];
            for y in 0..h {
                for x in 0..w {
                    let base = 30.0
                        + 60.0
                            * (-(((x as f32 - 170.0) / 120.0).powi(2)
                                + ((y as f32 - 60.0) / 90.0).powi(2)))
                            .exp();
                    // sum of 4 uniforms: roughly Gaussian, σ ≈ 3
                    let n: f32 = (0..4)
                        .map(|_| (rnd() % 1000) as f32 / 1000.0 - 0.5)
                        .sum::<f32>()
                        * 5.2;
                    let mut v = base + n;
                    if rnd() % 100 < 3 {
                        v = 150.0 + (rnd() % 100) as f32;
                    }
                    f[y * w + x] = v.round().clamp(0.0, 255.0) as u8;
                }
            }
            f
        })
        .collect();
    let (mean, max, p99) = errors(&frames, w, h);
    println!("synthetic 90 frames, sigma 3 + 3% snow: mean {mean:.3}, p99 {p99:.1}, max {max:.1} gray levels");
    assert!(mean <= 1.0, "mean error {mean}");
    assert!(p99 <= 3.0, "99th percentile error {p99}");
    // no pixel keeps a snow particle: the robust start takes three disjoint windows
    assert!(max <= 6.0, "max error {max}");
}
