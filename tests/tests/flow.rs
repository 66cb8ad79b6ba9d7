//! Global affine motion on synthetic frame pairs with known motion, against OpenCV's
//! `findTransformECC`, and on the real MBARI clip (issue 4).
//!
//! The frame pairs are rendered here (`render_case`): a continuous scene (textured
//! seabed, or sparse bright bars on dark water) is area-sampled (3×3 per pixel) in the
//! previous frame at x and in the current frame at A⁻¹x, so the previous → current map
//! is exactly A; optional marine snow (small bright Gaussian flakes, each drifting on
//! its own) and sensor noise (σ = 2 gray levels) are added, then rounded to u8.
//! `fixtures/flow/` holds the 24 cases as PNG with `cases.csv` (truth) and `ecc.csv`
//! (OpenCV's result, from `fixtures/flow/ecc.py`). `SNOWLINE_REGEN=1 cargo test -p
//! snowline-tests --test flow regenerate` rewrites the PNGs and `cases.csv`; otherwise
//! `fixtures_match_generator` checks that the files are what the generator makes.
//! `SEED_OFFSET=n` renders the cases with other noise and snow and `FLOW_FIXTURE_DIR`
//! points all of this at another directory (robustness checks, see docs/motion.md).

#[path = "flow/gen.rs"]
mod gen;

use gen::*;
use snowline_core::flow::{scratch_words, Flow, FlowParams, NoMotion};
use snowline_core::geometry::Affine;

/// One fixture case: its name, truth and the two frames.
fn fixture_cases() -> Vec<(String, Affine, Vec<u8>, Vec<u8>)> {
    let text = std::fs::read_to_string(fixture_dir().join("cases.csv")).unwrap();
    parse_csv(&text)
        .into_iter()
        .map(|row| {
            let truth = affine_from(&row[3..9]).unwrap();
            let a = load_png(&png_path(&row[0], 0));
            let b = load_png(&png_path(&row[0], 1));
            (row[0].clone(), truth, a, b)
        })
        .collect()
}

fn magnitude(m: &Affine) -> f32 {
    m.mean_endpoint_error(&Affine::IDENTITY, W as f32, H as f32)
}

/// The bar: mean endpoint error ≤ 0.1 px for motions up to 1 px, ≤ 0.3 px for
/// motions up to 12 px, with the pyramid; the thesis's one step is printed beside it.
#[test]
fn synthetic_motions_meet_endpoint_bounds_and_beat_the_one_step() {
    println!("| case | motion (px) | full estimate (px) | thesis one-step (px) |");
    println!("|---|---|---|---|");
    let mut failures = Vec::new();
    for (name, truth, a, b) in fixture_cases() {
        let full = run_flow(&a, &b, W, H, &FlowParams::DEFAULT);
        let one = run_one_step(&a, &b, W, H);
        let (mag, e_full, e_one) = (
            magnitude(&truth),
            epe(&full.map, &truth),
            epe(&one.map, &truth),
        );
        println!("| {name} | {mag:.2} | {e_full:.3} | {e_one:.3} |");
        let bound = if mag <= 1.0 { 0.1 } else { 0.3 };
        if e_full.is_nan() || e_full > bound || full.reason != NoMotion::None {
            failures.push(format!("{name}: {e_full} > {bound} ({:?})", full.reason));
        }
        // beyond a pixel the single linearisation cannot follow; the pyramid can
        if mag > 1.0 && (e_one.is_nan() || e_one <= 5.0 * e_full) {
            failures.push(format!(
                "{name}: one-step {e_one} not far worse than {e_full}"
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// OpenCV's `findTransformECC(MOTION_AFFINE)` on the same frames (`fixtures/flow/ecc.csv`,
/// from `ecc.py`): ours is at least as accurate on at least 90 % of the cases.
#[test]
fn at_least_as_accurate_as_opencv_ecc_on_nine_cases_in_ten() {
    let text = std::fs::read_to_string(fixture_dir().join("ecc.csv")).unwrap();
    let ecc = parse_csv(&text);
    let cases = fixture_cases();
    assert_eq!(ecc.len(), cases.len());
    let mut wins = 0;
    for ((name, truth, a, b), row) in cases.iter().zip(&ecc) {
        assert_eq!(&row[0], name);
        let ours = epe(&run_flow(a, b, W, H, &FlowParams::DEFAULT).map, truth);
        // ECC's error recomputed from its map (an empty row: it did not converge)
        let theirs = affine_from(&row[1..7]).map_or(f32::INFINITY, |m| epe(&Some(m), truth));
        let recorded: f32 = row[7].parse().unwrap_or(f32::INFINITY);
        assert!(
            theirs.is_infinite() || (theirs - recorded).abs() < 1e-3,
            "{name}"
        );
        println!(
            "{name:24} ours {ours:.4}  ecc {theirs:.4}{}",
            if ours <= theirs { "" } else { "  (ecc better)" }
        );
        wins += (ours <= theirs) as usize;
    }
    println!("at least as accurate on {wins} of {}", cases.len());
    assert!(10 * wins >= 9 * cases.len(), "{wins} of {}", cases.len());
}

/// The real clip: `../shared/data/mbari-dark-hardware` (or `$SNOWLINE_SHARED_DATA/…`).
fn real_clip() -> Option<Vec<(Vec<u8>, usize, usize)>> {
    let dir = snowline_tests::shared_data("mbari-dark-hardware").or_else(|| {
        let p = std::path::PathBuf::from(std::env::var_os("SNOWLINE_SHARED_DATA")?)
            .join("mbari-dark-hardware");
        p.is_dir().then_some(p)
    });
    match dir {
        Some(d) => Some(snowline_tests::load_gray_dir(&d)),
        None => {
            println!("note: mbari-dark-hardware not found beside the checkout; skipped");
            None
        }
    }
}

/// On the real clip (65 frames, camera moving slowly, half the frames repeated) every
/// pair has an estimate, and estimating k → k+g and k+g → k gives inverse maps.
#[test]
fn real_clip_estimates_are_valid_and_forward_backward_consistent() {
    let Some(frames) = real_clip() else { return };
    let (w, h) = (frames[0].1, frames[0].2);
    let mut words = vec![0u32; scratch_words(w, h)];
    let mut bytes = vec![0u8; w * h];
    let p = FlowParams::DEFAULT;
    // the pipeline's way: one state, consecutive frames (warm starts)
    let mut seq = Flow::new();
    for k in 1..frames.len() {
        let m = seq.estimate(
            view(&frames[k - 1].0, w, h),
            view(&frames[k].0, w, h),
            &p,
            &mut words,
            &mut bytes,
        );
        assert!(m.valid, "pair {k}: {:?}", seq.report());
    }
    for g in [1usize, 4, 16] {
        let mut fb = Vec::new();
        for k in 0..frames.len() - g {
            let mut est = |a: usize, b: usize| {
                let mut f = Flow::new();
                let m = f.estimate(
                    view(&frames[a].0, w, h),
                    view(&frames[b].0, w, h),
                    &p,
                    &mut words,
                    &mut bytes,
                );
                assert!(m.valid, "{a} -> {b}: {:?}", f.report());
                m.map
            };
            let (fwd, bwd) = (est(k, k + g), est(k + g, k));
            fb.push(
                bwd.compose(&fwd)
                    .mean_endpoint_error(&Affine::IDENTITY, w as f32, h as f32),
            );
        }
        fb.sort_by(f32::total_cmp);
        let (median, max) = (fb[fb.len() / 2], fb[fb.len() - 1]);
        println!(
            "gap {g:2}: forward-backward endpoint error median {median:.4} px, max {max:.4} px"
        );
        assert!(
            median < 0.05 && max < 0.2,
            "gap {g}: median {median}, max {max}"
        );
    }
}

/// Writes the fixture PNGs and `cases.csv` (only with `SNOWLINE_REGEN=1`).
#[test]
fn regenerate() {
    if std::env::var("SNOWLINE_REGEN").as_deref() != Ok("1") {
        println!("set SNOWLINE_REGEN=1 to rewrite fixtures/flow");
        return;
    }
    std::fs::create_dir_all(fixture_dir()).unwrap();
    let mut csv = String::from("name,scene,snow,a11,a12,a21,a22,tx,ty\n");
    for c in cases() {
        let (a, b) = render_case(&c);
        for (k, px) in [a, b].into_iter().enumerate() {
            image::GrayImage::from_raw(W as u32, H as u32, px)
                .unwrap()
                .save(png_path(&c.name, k))
                .unwrap();
        }
        let t = &c.truth;
        csv += &format!(
            "{},{:?},{},{:.9},{:.9},{:.9},{:.9},{:.6},{:.6}\n",
            c.name, c.scene, c.snow as u8, t.a11, t.a12, t.a21, t.a22, t.tx, t.ty
        );
    }
    std::fs::write(fixture_dir().join("cases.csv"), csv).unwrap();
}

/// The committed PNGs are exactly what the generator renders, and `cases.csv` holds
/// the generator's truth.
#[test]
fn fixtures_match_generator() {
    let text = std::fs::read_to_string(fixture_dir().join("cases.csv")).unwrap();
    let rows = parse_csv(&text);
    let cs = cases();
    assert_eq!(rows.len(), cs.len());
    for (c, row) in cs.iter().zip(&rows) {
        assert_eq!(row[0], c.name);
        let t = affine_from(&row[3..9]).unwrap();
        assert!(t.mean_endpoint_error(&c.truth, W as f32, H as f32) < 1e-4);
    }
    // rendering is slow-ish in the test profile: check a spread of four cases
    for c in cs.iter().step_by(7) {
        let (a, b) = render_case(c);
        assert_eq!(load_png(&png_path(&c.name, 0)), a, "{}", c.name);
        assert_eq!(load_png(&png_path(&c.name, 1)), b, "{}", c.name);
    }
}
