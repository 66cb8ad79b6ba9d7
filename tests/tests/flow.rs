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

#[path = "flow/gen.rs"]
mod gen;

use gen::*;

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
