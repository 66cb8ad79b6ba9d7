//! Shared helpers for the workspace-level tests in `tests/tests/`.

use std::path::PathBuf;

/// The repository root.
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// `../shared/data/NAME` beside the checkout (CI has it there), if present.
pub fn shared_data(name: &str) -> Option<PathBuf> {
    let p = repo_root()
        .join("..")
        .join("shared")
        .join("data")
        .join(name);
    p.is_dir().then_some(p)
}

/// Loads every PNG in a directory (sorted by name) as gray frames.
pub fn load_gray_dir(dir: &std::path::Path) -> Vec<(Vec<u8>, usize, usize)> {
    let mut names: Vec<_> = std::fs::read_dir(dir)
        .expect("read dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    names.sort();
    names
        .iter()
        .map(|p| {
            let img = image::open(p).expect("decode").to_luma8();
            let (w, h) = img.dimensions();
            (img.into_raw(), w as usize, h as usize)
        })
        .collect()
}

/// A deterministic test clip: a slowly moving bright bar and a darker cable over a
/// vignetted, noisy seabed with drifting snow specks. `frame(k)` renders frame `k`
/// into `buf` (w·h gray bytes). Cheap enough for thousands of frames.
pub fn render_test_frame(buf: &mut [u8], w: usize, h: usize, k: usize) {
    let mut s = (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let cx = w as f32 / 2.0;
    let cy = h as f32 / 2.0;
    let shift = (k % 200) as f32 * 0.3;
    for y in 0..h {
        for x in 0..w {
            let dx = (x as f32 - cx) / cx;
            let dy = (y as f32 - cy) / cy;
            let vignette = 1.0 - 0.5 * (dx * dx + dy * dy);
            let mut v = 20.0 + 30.0 * vignette;
            let bx = x as f32 - shift;
            if (60.0..75.0).contains(&bx) && y > 20 && y < h - 20 {
                v += 35.0;
            }
            if (y as f32 - 0.3 * x as f32 - 40.0 + shift * 0.5).abs() < 1.5 {
                v -= 10.0;
            }
            let n = (next() % 7) as f32 - 3.0;
            buf[y * w + x] = (v + n).clamp(0.0, 255.0) as u8;
        }
    }
    for _ in 0..(w * h / 800) {
        let r = next() as usize;
        let x = r % w;
        let y = (r >> 20) % h;
        let size = 1 + (r >> 40) % 3;
        for j in y..(y + size).min(h) {
            for i in x..(x + size).min(w) {
                buf[j * w + i] = 200;
            }
        }
    }
}
