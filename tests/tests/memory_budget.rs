//! `memory_budget.md` is a proof, not prose: every figure in its preset tables is
//! recomputed here from `size_of` and from the formulas, and the parts must add up to
//! the whole state, so a buffer left out of the document fails this test.
//!
//! On a mismatch the test prints the table as it should read.

use snowline_core::pipeline::Budget;
use snowline_core::{Compact, Sd};

struct Preset {
    name: &'static str,
    w: usize,
    h: usize,
    t: usize,
    budget: Budget,
}

fn presets() -> [Preset; 2] {
    [
        Preset {
            name: "Sd",
            w: Sd::MAX_WIDTH,
            h: Sd::MAX_HEIGHT,
            t: Sd::T_MAX,
            budget: Sd::BUDGET,
        },
        Preset {
            name: "Compact",
            w: Compact::MAX_WIDTH,
            h: Compact::MAX_HEIGHT,
            t: Compact::T_MAX,
            budget: Compact::BUDGET,
        },
    ]
}

/// (key, bytes) rows of one preset's table, in document order.
fn rows(p: &Preset) -> Vec<(&'static str, usize)> {
    let b = &p.budget;
    let parts = b.median
        + b.background
        + b.frames
        + b.scratch
        + b.flow
        + b.flow_cache
        + b.tracks
        + b.output
        + b.scalars;
    vec![
        ("median", b.median),
        ("background", b.background),
        ("frames", b.frames),
        ("scratch", b.scratch),
        ("flow", b.flow),
        ("flow_cache", b.flow_cache),
        ("tracks", b.tracks),
        ("output", b.output),
        ("scalars", b.scalars),
        ("padding", b.total - parts),
        ("total", b.total),
    ]
}

/// Parses `| `key` | formula | bytes |` rows under the heading that names `preset`.
fn doc_rows(doc: &str, preset: &str) -> Vec<(String, usize)> {
    let heading = format!("`{preset}`");
    let mut inside = false;
    let mut out = Vec::new();
    for line in doc.lines() {
        if line.starts_with("## ") {
            inside = line.contains(&heading);
            continue;
        }
        if !inside || !line.starts_with("| `") {
            continue;
        }
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        // ["", key, formula, bytes, ""]
        if cells.len() < 5 {
            continue;
        }
        let key = cells[1].trim_matches('`').to_string();
        let bytes: String = cells[3].chars().filter(|c| c.is_ascii_digit()).collect();
        if let Ok(n) = bytes.parse() {
            out.push((key, n));
        }
    }
    out
}

fn doc() -> String {
    std::fs::read_to_string(snowline_tests::repo_root().join("memory_budget.md"))
        .expect("memory_budget.md at the repo root")
}

fn group(n: usize) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    out
}

#[test]
fn every_figure_in_the_budget_tables_equals_size_of() {
    let doc = doc();
    let mut wrong = Vec::new();
    for p in presets() {
        let want = rows(&p);
        let got = doc_rows(&doc, p.name);
        let want_keys: Vec<_> = want.iter().map(|(k, _)| k.to_string()).collect();
        let got_keys: Vec<_> = got.iter().map(|(k, _)| k.clone()).collect();
        if want_keys != got_keys || want.iter().zip(&got).any(|((_, a), (_, b))| a != b) {
            let mut t = format!("\nTable for `{}` should have these bytes:\n", p.name);
            for (k, v) in &want {
                t.push_str(&format!("| `{k}` | … | {} |\n", group(*v)));
            }
            wrong.push(t);
        }
    }
    assert!(
        wrong.is_empty(),
        "memory_budget.md is out of date:{}",
        wrong.join("")
    );
}

#[test]
fn the_parts_account_for_the_whole_state() {
    // Padding is what the layout adds between parts; anything large there means a
    // buffer is missing from the table.
    for p in presets() {
        let r = rows(&p);
        let padding = r.iter().find(|(k, _)| *k == "padding").unwrap().1;
        assert!(padding < 64, "{}: {padding} bytes unaccounted", p.name);
    }
}

#[test]
fn big_buffers_follow_their_formulas() {
    for p in presets() {
        let pix = p.w * p.h;
        let b = &p.budget;
        let word = std::mem::size_of::<usize>();
        // T_MAX frames of PIX bytes, plus head, filled, len
        assert_eq!(
            b.median,
            (p.t * pix + 3 * word).next_multiple_of(word),
            "{} median",
            p.name
        );
        // u16 8.8 estimate per pixel, plus len and a u32 frame count (padded)
        assert_eq!(
            b.background,
            (2 * pix + 2 * word).next_multiple_of(word),
            "{} background",
            p.name
        );
        assert_eq!(b.frames, 2 * pix, "{} frames", p.name);
        let scr = snowline_core::preset::scratch_words(p.w, p.h);
        assert_eq!(
            b.scratch,
            (4 * scr + pix).next_multiple_of(4),
            "{} scratch",
            p.name
        );
        // the pyramid cache: its key, the five levels' halves and the frame, two bytes a
        // value; the host preset has it, the 1 MiB one does not
        let levels: usize = (0..5)
            .map(|k| p.w.div_ceil(1 << k) * p.h.div_ceil(1 << k))
            .sum();
        let cache = 2 * (8 + levels + pix.div_ceil(2));
        assert_eq!(2 * snowline_core::flow::cache_len(p.w, p.h), cache);
        let want = if p.name == "Compact" { 0 } else { cache };
        assert_eq!(b.flow_cache, want, "{} flow_cache", p.name);
    }
}

#[test]
fn compact_preset_fits_one_mebibyte() {
    let total = Compact::BUDGET.total;
    assert!(total <= 1 << 20, "Compact state is {total} bytes > 1 MiB");
    let doc = doc();
    let stated = doc_rows(&doc, "Compact")
        .into_iter()
        .find(|(k, _)| k == "total")
        .map(|(_, v)| v);
    assert_eq!(stated, Some(total));
}
