//! The detector on real line-annotated images (York Urban, 51 images of 640x480 with
//! hand-labelled segments in `../shared/data/yorkurban-train/`), scored by the SPEC §5
//! protocol (`snowline::eval::score_frame`: one-to-one greedy matching by ascending
//! unsigned similarity, τ = 3·640/340 px) next to OpenCV's `HoughLinesP` and LSD, whose
//! segments `fixtures/yorkurban/make_fixture.py` saved.
//!
//! Ours runs at its design resolution: the image is ingested by the core (gray =
//! 0.2989 R + 0.5870 G + 0.1140 B, 2x box downscale to 320x240), detected with the
//! default parameters, and the lines are mapped back to full-resolution pixels. Every
//! system's segments shorter than 20 px are dropped before scoring (the fixture's
//! floor); the truth keeps all its lines. Skips with a note when the data is absent.
//!
//! `cargo test -p snowline-tests --test yorkurban -- --nocapture` prints the table that
//! docs/detector.md quotes; `YU_SET='sigma=1.5;max_peaks=64'` scores other `detect`
//! parameters (by their configuration names).

use std::collections::BTreeMap;

use snowline::eval::{score_frame, tau_for_width};
use snowline_core::detect::{self, DetectParams, Detections};
use snowline_core::geometry::Line;
use snowline_core::image::ImageView;
use snowline_core::ingest::{ingest, Frame, IngestParams};
use snowline_core::similarity::similarity_unsigned;

const MIN_LEN: f32 = 20.0;

fn data(name: &str) -> Option<std::path::PathBuf> {
    snowline_tests::shared_data(name).or_else(|| {
        let p = std::path::PathBuf::from(std::env::var_os("SNOWLINE_DATA")?).join(name);
        p.is_dir().then_some(p)
    })
}

fn parse_lines(text: &str, skip_key: bool) -> Vec<(String, Line)> {
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let (key, nums) = if skip_key {
                (f.first()?.to_string(), &f[1..])
            } else {
                (String::new(), &f[..])
            };
            let v: Vec<f32> = nums.iter().filter_map(|s| s.trim().parse().ok()).collect();
            (v.len() == 4).then(|| (key, Line::new(v[0], v[1], v[2], v[3])))
        })
        .collect()
}

#[derive(Default, Clone, Copy)]
struct Tally {
    lines: u64,
    tp: u64,
    fp: u64,
    fn_: u64,
    truth: u64,
    /// truth lines by length bucket (< 40, 40–100, ≥ 100 px): (total, matched)
    by_len: [(u64, u64); 3],
}

impl Tally {
    fn p(&self) -> f64 {
        self.tp as f64 / (self.tp + self.fp).max(1) as f64
    }
    fn r(&self) -> f64 {
        self.tp as f64 / self.truth.max(1) as f64
    }
    fn f1(&self) -> f64 {
        let (p, r) = (self.p(), self.r());
        if p + r > 0.0 {
            2.0 * p * r / (p + r)
        } else {
            0.0
        }
    }
}

fn bucket(l: &Line) -> usize {
    match l.length() {
        x if x < 40.0 => 0,
        x if x < 100.0 => 1,
        _ => 2,
    }
}

/// Which truth lines the greedy matching pairs (by index).
fn matched_truth(system: &[Line], truth: &[Line], tau: f32) -> Vec<bool> {
    let mut cand: Vec<(f32, usize, usize)> = Vec::new();
    for (i, s) in system.iter().enumerate() {
        for (j, t) in truth.iter().enumerate() {
            let d = similarity_unsigned(s, t);
            if d <= tau {
                cand.push((d, i, j));
            }
        }
    }
    cand.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let (mut us, mut ut) = (vec![false; system.len()], vec![false; truth.len()]);
    for (_, i, j) in cand {
        if !us[i] && !ut[j] {
            us[i] = true;
            ut[j] = true;
        }
    }
    ut
}

/// Our detector on one image, in full-resolution pixels.
fn ours(rgb: &[u8], w: usize, h: usize) -> Vec<Line> {
    let params = IngestParams {
        downscale: 2,
        ..IngestParams::DEFAULT
    };
    let mut gray = vec![0u8; w * h];
    let (gw, gh) = ingest(&Frame::rgb(rgb, w, h), &params, &mut gray, w, h).unwrap();
    let img = ImageView::new(&gray[..gw * gh], gw, gh).unwrap();
    let mut words = vec![0u32; detect::scratch_words(gw, gh)];
    let mut bytes = vec![0u8; gw * gh];
    let mut out = Detections::new();
    let mut p = DetectParams::DEFAULT;
    if let Ok(v) = std::env::var("YU_SET") {
        use snowline_core::param::Tunable;
        for kv in v.split(';').filter(|s| !s.is_empty()) {
            let (k, x) = kv.split_once('=').unwrap();
            p.set(k, x.parse().unwrap()).unwrap();
        }
    }
    detect::detect(img, &p, &mut words, &mut bytes, &mut out);
    // output pixel i covers input pixels 2i, 2i + 1: its centre is at 2i + 0.5
    let up = |v: f32| 2.0 * v + 0.5;
    out.iter()
        .map(|d| Line::new(up(d.line.x1), up(d.line.y1), up(d.line.x2), up(d.line.y2)))
        .collect()
}

#[test]
fn yorkurban_precision_recall_next_to_opencv() {
    let Some(dir) = data("yorkurban-train") else {
        println!("skipping: ../shared/data/yorkurban-train is absent");
        return;
    };
    let fx = snowline_tests::repo_root()
        .join("fixtures")
        .join("yorkurban");
    let mut systems: BTreeMap<&str, BTreeMap<String, Vec<Line>>> = BTreeMap::new();
    for (key, file) in [
        ("opencv HoughLinesP", "houghp.csv"),
        ("opencv LSD", "lsd.csv"),
    ] {
        let text = std::fs::read_to_string(fx.join(file)).expect("fixture");
        let m = systems.entry(key).or_default();
        for (img, l) in parse_lines(&text, true) {
            m.entry(img).or_default().push(l);
        }
    }
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "jpg"))
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .collect();
    names.sort();
    let tau = tau_for_width(640);
    let mut tallies: BTreeMap<&str, Tally> = BTreeMap::new();
    for name in &names {
        let truth: Vec<Line> = parse_lines(
            &std::fs::read_to_string(dir.join(format!("{name}.csv"))).unwrap(),
            false,
        )
        .into_iter()
        .map(|(_, l)| l)
        .collect();
        let img = image::open(dir.join(format!("{name}.jpg")))
            .unwrap()
            .to_rgb8();
        let (w, h) = (img.width() as usize, img.height() as usize);
        let mine = ours(img.as_raw(), w, h);
        let mut per: Vec<(&str, Vec<Line>)> = vec![("snowline detector", mine)];
        for (k, m) in &systems {
            per.push((k, m.get(name).cloned().unwrap_or_default()));
        }
        for (k, lines) in per {
            let lines: Vec<Line> = lines
                .into_iter()
                .filter(|l| l.length() >= MIN_LEN)
                .collect();
            let s = score_frame(&lines, &truth, tau);
            let t = tallies.entry(k).or_default();
            t.lines += lines.len() as u64;
            t.tp += s.tp;
            t.fp += s.fp;
            t.fn_ += s.fn_;
            t.truth += s.truth;
            for (tl, hit) in truth.iter().zip(matched_truth(&lines, &truth, tau)) {
                let b = &mut t.by_len[bucket(tl)];
                b.0 += 1;
                b.1 += hit as u64;
            }
        }
    }
    println!(
        "York Urban: {} images, {} truth lines, tau {tau:.2} px, system segments >= {MIN_LEN} px",
        names.len(),
        tallies.values().next().map_or(0, |t| t.truth)
    );
    println!(
        "| system | lines | TP | FP | FN | precision | recall | F1 | recall <40 px | 40-100 px | >=100 px |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for (k, t) in &tallies {
        let br = |i: usize| t.by_len[i].1 as f64 / t.by_len[i].0.max(1) as f64;
        println!(
            "| {k} | {} | {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            t.lines,
            t.tp,
            t.fp,
            t.fn_,
            t.p(),
            t.r(),
            t.f1(),
            br(0),
            br(1),
            br(2)
        );
    }
    assert!(names.len() >= 40, "expected the 51 York Urban images");
    let o = tallies["snowline detector"];
    assert_eq!(o.tp + o.fn_, o.truth);
    // regression floors, well under what the defaults score (docs/detector.md)
    assert!(o.p() >= 0.45, "precision fell to {:.3}", o.p());
    assert!(o.f1() >= 0.24, "F1 fell to {:.3}", o.f1());
    assert!(
        o.by_len[2].1 as f64 / o.by_len[2].0 as f64 >= 0.4,
        "long-line recall fell"
    );
}
