//! Canny agrees with scikit-image: `fixtures/canny/` holds real frame crops and
//! `skimage.feature.canny(sigma, low, high)` edge maps made by
//! `fixtures/canny/make_fixture.py`. At least 97% of the reference's edge pixels must
//! have one of ours within 1 px (8-neighbourhood), and at least 97% of ours one of the
//! reference's. That bar is checked on the default path (`decimate` = 1, full
//! resolution); the half-resolution grid (`decimate` = 2) is printed beside it and held
//! to 85%, what it reached when measured (docs/detector.md, "Speed").

use snowline_core::canny::{canny, is_edge, scratch_words, CannyParams};

fn load(path: &std::path::Path) -> (Vec<u8>, usize, usize) {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_luma8();
    let (w, h) = img.dimensions();
    (img.into_raw(), w as usize, h as usize)
}

/// Fraction of `a`'s set pixels with a set pixel of `b` within one pixel.
fn covered(a: &[bool], b: &[bool], w: usize, h: usize) -> (usize, usize) {
    let mut total = 0;
    let mut hit = 0;
    for y in 0..h {
        for x in 0..w {
            if !a[y * w + x] {
                continue;
            }
            total += 1;
            let mut found = false;
            for dy in -1isize..=1 {
                for dx in -1isize..=1 {
                    let (xx, yy) = (x as isize + dx, y as isize + dy);
                    if xx >= 0
                        && yy >= 0
                        && (xx as usize) < w
                        && (yy as usize) < h
                        && b[yy as usize * w + xx as usize]
                    {
                        found = true;
                    }
                }
            }
            if found {
                hit += 1;
            }
        }
    }
    (hit, total)
}

#[test]
fn canny_matches_skimage_within_one_pixel_both_ways_at_both_decimations() {
    let dir = snowline_tests::repo_root().join("fixtures").join("canny");
    let cases = std::fs::read_to_string(dir.join("cases.csv")).expect("cases.csv");
    let mut n = 0;
    for line in cases.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let name = f[0];
        let sigma: f32 = f[6].parse().unwrap();
        let low: f32 = f[7].parse().unwrap();
        let high: f32 = f[8].parse().unwrap();
        let (img, w, h) = load(&dir.join(format!("{name}.input.png")));
        let (refm, rw, rh) = load(&dir.join(format!("{name}.skimage.png")));
        assert_eq!((rw, rh), (w, h));
        let mut words = vec![0u32; scratch_words(w, h)];
        let mut edges = vec![0u8; w * h];
        // the default path (full resolution) and the half grid (`decimate` 2)
        let default = CannyParams::absolute(sigma, low, high);
        assert_eq!(default.decimate, CannyParams::DEFAULT.decimate);
        for dec in [1u8, 2] {
            let p = default.with_decimate(dec);
            canny(&img, w, h, &p, &mut words, &mut edges).unwrap();
            let ours: Vec<bool> = edges.iter().map(|&e| is_edge(e)).collect();
            let theirs: Vec<bool> = refm.iter().map(|&v| v > 127).collect();
            let (h1, t1) = covered(&theirs, &ours, w, h);
            let (h2, t2) = covered(&ours, &theirs, w, h);
            let exact = ours.iter().zip(&theirs).filter(|(a, b)| **a && **b).count();
            let r1 = h1 as f64 / t1.max(1) as f64;
            let r2 = h2 as f64 / t2.max(1) as f64;
            println!(
                "{name} (decimate {dec}): skimage {t1} px, ours {t2} px, identical {exact}; \
                 skimage covered by ours {:.2}%, ours covered by skimage {:.2}%",
                100.0 * r1,
                100.0 * r2
            );
            assert!(
                t1 > 100,
                "{name}: fixture has too few edges to mean anything"
            );
            // the bar holds for the default path; the half grid (not the default: its
            // hysteresis joins weak chains 2 px from strong ones, docs/detector.md) is
            // held to what it gave when it was measured, so it cannot silently get worse
            let bar = if dec == CannyParams::DEFAULT.decimate {
                0.97
            } else {
                0.85
            };
            assert!(
                r1 >= bar,
                "{name} (decimate {dec}): only {:.2}% of skimage's edges matched",
                100.0 * r1
            );
            assert!(
                r2 >= bar,
                "{name} (decimate {dec}): only {:.2}% of our edges matched",
                100.0 * r2
            );
        }
        n += 1;
    }
    assert!(n >= 3, "expected at least three fixture cases");
}
