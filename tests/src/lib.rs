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
