//! The tracker pool on rendered frames (issue 5, "Must show").
//!
//! A small renderer draws a bright bar (anti-aliased by 4x4 supersampling) moving by a
//! known affine map per frame, Gaussian marine-snow blobs and sensor noise. The pool is
//! driven directly with the known motion and with hand-made detections (the truth edge
//! jittered, sometimes missed, plus snow blobs reported as short lines), so these tests
//! exercise the trackers whatever the detector does; the real Gabor filters score every
//! particle.

use snowline_core::detect::Detection;
use snowline_core::flow::{Motion, NoMotion};
use snowline_core::gabor::GaborParams;
use snowline_core::geometry::{Affine, Line};
use snowline_core::image::ImageView;
use snowline_core::particle::{normal_pair, stream, uniform, Rng};
use snowline_core::similarity::similarity;
use snowline_core::tracks::{
    EdgeScorer, GaborScorer, TrackCounters, TrackParams, TrackPool, Tracks,
};

const W: usize = 340;
const H: usize = 185;

/// One snow blob: centre, radius (σ of the Gaussian), amplitude in gray levels.
#[derive(Clone, Copy)]
struct Blob {
    x: f32,
    y: f32,
    r: f32,
    amp: f32,
}

/// Renders a frame: flat `bg`, the convex polygon `quad` (if any) at `bg + contrast`,
/// snow blobs added on top, then Gaussian noise of σ `noise` gray levels.
fn render(
    quad: Option<&[(f32, f32); 4]>,
    bg: f32,
    contrast: f32,
    snow: &[Blob],
    noise: f32,
    rng: &mut Rng,
) -> Vec<u8> {
    let mut f = vec![bg; W * H];
    if let Some(q) = quad {
        let inside = |x: f32, y: f32| {
            let mut sign = 0.0f32;
            for i in 0..4 {
                let (ax, ay) = q[i];
                let (bx, by) = q[(i + 1) % 4];
                let c = (bx - ax) * (y - ay) - (by - ay) * (x - ax);
                if c != 0.0 {
                    if sign == 0.0 {
                        sign = c.signum();
                    } else if c.signum() != sign {
                        return false;
                    }
                }
            }
            true
        };
        let xs = q.iter().map(|p| p.0);
        let ys = q.iter().map(|p| p.1);
        let x0 = xs.clone().fold(f32::INFINITY, f32::min).floor().max(0.0) as usize;
        let x1 = (xs.fold(f32::NEG_INFINITY, f32::max).ceil() as usize + 1).min(W);
        let y0 = ys.clone().fold(f32::INFINITY, f32::min).floor().max(0.0) as usize;
        let y1 = (ys.fold(f32::NEG_INFINITY, f32::max).ceil() as usize + 1).min(H);
        for y in y0..y1 {
            for x in x0..x1 {
                let mut n = 0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let px = x as f32 - 0.375 + 0.25 * sx as f32;
                        let py = y as f32 - 0.375 + 0.25 * sy as f32;
                        n += inside(px, py) as u32;
                    }
                }
                f[y * W + x] += contrast * n as f32 / 16.0;
            }
        }
    }
    for b in snow {
        let reach = (3.0 * b.r).ceil() as i32;
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                let (x, y) = (b.x.round() as i32 + dx, b.y.round() as i32 + dy);
                if x < 0 || y < 0 || x >= W as i32 || y >= H as i32 {
                    continue;
                }
                let d2 = (x as f32 - b.x).powi(2) + (y as f32 - b.y).powi(2);
                f[y as usize * W + x as usize] += b.amp * (-d2 / (2.0 * b.r * b.r)).exp();
            }
        }
    }
    f.iter()
        .map(|&v| {
            let (z, _) = normal_pair(rng);
            (v + noise * z).round().clamp(0.0, 255.0) as u8
        })
        .collect()
}

fn snowfall(rng: &mut Rng, count: usize) -> Vec<Blob> {
    (0..count)
        .map(|_| Blob {
            x: uniform(rng) * W as f32,
            y: uniform(rng) * H as f32,
            r: 0.8 + 1.5 * uniform(rng),
            amp: 60.0 + 80.0 * uniform(rng),
        })
        .collect()
}

/// A snow blob as the detector might report it: a short segment through it, with the
/// strength the Gabor filter gives that segment (kept only when positive).
fn snow_detection(b: &Blob, img: ImageView<'_, u8>, rng: &mut Rng) -> Option<Detection> {
    let a = uniform(rng) * std::f32::consts::TAU;
    let l = 6.0 + 8.0 * uniform(rng);
    let line = Line::new(
        b.x - l * a.cos(),
        b.y - l * a.sin(),
        b.x + l * a.cos(),
        b.y + l * a.sin(),
    );
    let g = snowline_core::gabor::strength(img, &line, &GaborParams::DEFAULT);
    let line = if g < 0.0 { line.reversed() } else { line };
    let g = g.abs();
    (g > 0.02).then_some(Detection { line, strength: g })
}

/// The truth edge jittered like a detector output: ±1 px, ±2°, length ±15 %.
fn jittered(truth: &Line, img: ImageView<'_, u8>, rng: &mut Rng) -> Detection {
    let mut p = truth.params();
    let (a, b) = normal_pair(rng);
    let (c, d) = normal_pair(rng);
    p.cx += 0.7 * a;
    p.cy += 0.7 * b;
    p.theta += 0.03 * c;
    p.half_len *= 1.0 + 0.1 * d;
    let line = p.line();
    Detection {
        line,
        strength: snowline_core::gabor::strength(img, &line, &GaborParams::DEFAULT).max(0.021),
    }
}

/// The per-frame motion of the bar scene (previous → current): a slow wander of
/// translation, rotation and zoom about the frame centre, bounded over 300 frames.
fn scene_motion(k: usize) -> Affine {
    let t = k as f32;
    let ang = 0.15f32.to_radians() * (t * std::f32::consts::TAU / 120.0).sin();
    let s = 1.0 + 0.0015 * (t * std::f32::consts::TAU / 90.0).cos();
    let (vx, vy) = (
        0.9 * (t * std::f32::consts::TAU / 150.0).sin(),
        0.5 * (t * std::f32::consts::TAU / 100.0).cos(),
    );
    let (cx, cy) = (W as f32 / 2.0, H as f32 / 2.0);
    let (sn, cs) = ang.sin_cos();
    let (a11, a12, a21, a22) = (s * cs, -s * sn, s * sn, s * cs);
    Affine {
        a11,
        a12,
        a21,
        a22,
        tx: cx + vx - (a11 * cx + a12 * cy),
        ty: cy + vy - (a21 * cx + a22 * cy),
    }
}

fn known_motion(map: Affine) -> Motion {
    Motion {
        map,
        valid: true,
        reason: NoMotion::None,
    }
}

/// Bar corners (local, centred on the origin) and its two long edges, oriented by the
/// bright-side convention: top edge left→right (bar below), bottom edge right→left.
const HALF_W: f32 = 80.0;
const HALF_H: f32 = 22.0;
fn bar_local() -> ([(f32, f32); 4], Line, Line) {
    let q = [
        (-HALF_W, -HALF_H),
        (HALF_W, -HALF_H),
        (HALF_W, HALF_H),
        (-HALF_W, HALF_H),
    ];
    let top = Line::new(-HALF_W, -HALF_H, HALF_W, -HALF_H);
    let bottom = Line::new(HALF_W, HALF_H, -HALF_W, HALF_H);
    (q, top, bottom)
}

struct BarRun {
    /// Per frame: (S of the followed id's track to the truth, if reported), ids seen near truth.
    near: Vec<Option<f32>>,
    /// Distinct ids that were ever the best match of the top edge.
    ids: Vec<u32>,
    /// The followed id alive (reported) after the gap.
    alive_after_gap: bool,
    /// Per frame, all tracks (for determinism checks).
    tracks: Vec<Tracks>,
    /// Bottom-edge best similarity per frame.
    bottom: Vec<Option<(u32, f32)>>,
    /// The pool's counters per frame.
    counters: Vec<TrackCounters>,
}

/// Runs the bar scene: `frames` frames, blanked over `gap`, light snow, seed `seed`.
fn run_bar(frames: usize, gap: std::ops::Range<usize>, seed: u64, params: &TrackParams) -> BarRun {
    let mut pool = Box::new(TrackPool::new());
    let mut rng = stream(0xBA5E, 0);
    let (q_local, top_local, bottom_local) = bar_local();
    let mut pose = Affine::translation(W as f32 / 2.0, H as f32 / 2.0 + 5.0);
    let mut out = Tracks::new();
    let mut near = Vec::new();
    let mut ids: Vec<u32> = Vec::new();
    let mut tracks = Vec::new();
    let mut bottom = Vec::new();
    let mut followed: Option<u32> = None;
    let mut counters = Vec::new();
    for k in 0..frames {
        let map = if k == 0 {
            Affine::IDENTITY
        } else {
            scene_motion(k)
        };
        pose = map.compose(&pose);
        let quad = q_local.map(|(x, y)| pose.apply(x, y));
        let top = pose.apply_line(&top_local);
        let bot = pose.apply_line(&bottom_local);
        let blanked = gap.contains(&k);
        let snow = snowfall(&mut rng, 12);
        let px = render(
            (!blanked).then_some(&quad),
            50.0,
            40.0,
            &snow,
            2.0,
            &mut rng,
        );
        let img = ImageView::new(&px, W, H).unwrap();
        let mut dets = Vec::new();
        if !blanked {
            for edge in [&top, &bot] {
                if uniform(&mut rng) < 0.7 {
                    dets.push(jittered(edge, img, &mut rng));
                }
            }
        }
        for b in &snow {
            if uniform(&mut rng) < 0.3 {
                if let Some(d) = snow_detection(b, img, &mut rng) {
                    dets.push(d);
                }
            }
        }
        let motion = if k == 0 {
            Motion::NONE
        } else {
            known_motion(map)
        };
        counters.push(pool.step(
            &GaborScorer {
                img,
                params: GaborParams::DEFAULT,
            },
            &motion,
            &dets,
            params,
            seed,
            &mut out,
        ));
        // the track of the top edge: the followed id if reported, else the best match
        let best = out
            .iter()
            .map(|t| (t.id, similarity(&t.line, &top)))
            .filter(|(_, s)| s.is_finite())
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if followed.is_none() {
            followed = best.filter(|(_, s)| *s <= 1.5).map(|(id, _)| id);
        }
        if let Some((id, s)) = best {
            if s <= 1.5 && !ids.contains(&id) {
                ids.push(id);
            }
        }
        near.push(
            followed
                .and_then(|id| out.iter().find(|t| t.id == id))
                .map(|t| similarity(&t.line, &top)),
        );
        bottom.push(
            out.iter()
                .map(|t| (t.id, similarity(&t.line, &bot)))
                .filter(|(_, s)| s.is_finite())
                .min_by(|a, b| a.1.total_cmp(&b.1)),
        );
        tracks.push(out.clone());
    }
    let alive_after_gap = followed.is_some_and(|id| {
        tracks
            .get(gap.end + 1)
            .is_some_and(|t| t.iter().any(|t| t.id == id))
    });
    BarRun {
        near,
        ids,
        alive_after_gap,
        tracks,
        bottom,
        counters,
    }
}

#[test]
fn bar_edge_is_tracked_within_1_5_px_on_95_percent_of_300_frames_with_one_id_through_a_gap() {
    let params = TrackParams::DEFAULT;
    let run = run_bar(300, 150..155, 1, &params);
    let good = run
        .near
        .iter()
        .filter(|s| s.is_some_and(|s| s <= 1.5))
        .count();
    let frac = good as f64 / run.near.len() as f64;
    println!(
        "top edge within 1.5 px on {good}/300 frames ({:.1} %), ids near truth: {:?}",
        100.0 * frac,
        run.ids
    );
    let total = run.counters.iter().fold(TrackCounters::ZERO, |mut a, c| {
        a.add(c);
        a
    });
    println!("counters over the run: {total:?}");
    assert!(
        total.matched > 300,
        "the edge's detections must match its track"
    );
    assert_eq!(total.pool_full, 0);
    assert!(
        frac >= 0.95,
        "only {:.1} % of frames within 1.5 px",
        100.0 * frac
    );
    assert_eq!(run.ids.len(), 1, "the edge changed id: {:?}", run.ids);
    assert!(
        run.alive_after_gap,
        "the track did not survive the 5-frame gap"
    );
}

#[test]
fn top_and_bottom_edges_of_a_bar_are_two_tracks_of_opposite_orientation() {
    let params = TrackParams::DEFAULT;
    let run = run_bar(60, 1000..1000, 2, &params);
    let last = run.tracks.last().unwrap();
    let top_id = *run.ids.first().expect("top edge tracked");
    let top_track = last
        .iter()
        .find(|t| t.id == top_id)
        .expect("top track reported on the last frame");
    let (bid, bs) = run
        .bottom
        .last()
        .copied()
        .flatten()
        .expect("bottom edge tracked");
    assert!(bs <= 1.5, "bottom edge track {bs} px away");
    assert_ne!(top_track.id, bid, "one track for both edges");
    let bot_track = last.iter().find(|t| t.id == bid).unwrap();
    let d = snowline_core::math::wrap_pi(top_track.line.theta() - bot_track.line.theta());
    assert!(
        (d.abs() - std::f32::consts::PI).abs() < 0.2,
        "orientations differ by {d} rad, not π"
    );
}

#[test]
fn snow_only_tracks_live_no_longer_than_10_frames() {
    let params = TrackParams::DEFAULT;
    let mut pool = Box::new(TrackPool::new());
    let mut rng = stream(0x5A0, 0);
    let mut out = Tracks::new();
    let mut oldest = 0;
    let mut detections = 0;
    let mut spawned = 0;
    for k in 0..300 {
        let snow = snowfall(&mut rng, 40);
        let px = render(None, 50.0, 0.0, &snow, 2.0, &mut rng);
        let img = ImageView::new(&px, W, H).unwrap();
        let dets: Vec<Detection> = snow
            .iter()
            .filter_map(|b| snow_detection(b, img, &mut rng))
            .take(64)
            .collect();
        detections += dets.len();
        let motion = if k == 0 {
            Motion::NONE
        } else {
            known_motion(Affine::IDENTITY)
        };
        let c = pool.step(
            &GaborScorer {
                img,
                params: GaborParams::DEFAULT,
            },
            &motion,
            &dets,
            &params,
            3,
            &mut out,
        );
        spawned += c.spawned;
        for t in out.iter() {
            oldest = oldest.max(t.age);
        }
    }
    println!("snow only: {detections} snow detections, {spawned} trackers spawned, oldest reported age {oldest}");
    assert!(detections > 1000, "the test must feed snow detections");
    assert!(oldest <= 10, "a snow track lived {oldest} frames");
}

#[test]
fn same_seed_is_bit_identical_and_another_seed_differs_within_tolerance() {
    let params = TrackParams::DEFAULT;
    let a = run_bar(1000, 150..155, 7, &params);
    let b = run_bar(1000, 150..155, 7, &params);
    let c = run_bar(300, 150..155, 8, &params);
    let bits = |r: &BarRun| -> Vec<[u32; 7]> {
        r.tracks
            .iter()
            .flatten()
            .map(|t| {
                [
                    t.id,
                    t.age,
                    t.line.x1.to_bits(),
                    t.line.y1.to_bits(),
                    t.line.x2.to_bits(),
                    t.line.y2.to_bits(),
                    t.strength.to_bits(),
                ]
            })
            .collect()
    };
    assert_eq!(
        bits(&a),
        bits(&b),
        "same seed, different output over 1,000 frames"
    );
    // the same 300 frames under another seed: different particles, similar scores
    assert_ne!(
        a.tracks[..300],
        c.tracks[..],
        "another seed gave identical tracks over the same 300 frames"
    );
    let score = |r: &BarRun| {
        let n = r.near.len().min(300);
        r.near[..n]
            .iter()
            .filter(|s| s.is_some_and(|s| s <= 1.5))
            .count() as f64
            / n as f64
    };
    let (sa, sc) = (score(&a), score(&c));
    println!("fraction of the first 300 frames within 1.5 px: seed 7 {sa:.3}, seed 8 {sc:.3}");
    // stated tolerance: the two seeds' scores within 3 percentage points
    assert!((sa - sc).abs() <= 0.03, "seeds disagree: {sa} vs {sc}");
}

/// Counts the edge measurements a pool step makes.
struct Counting<'a> {
    inner: GaborScorer<'a>,
    strength: std::cell::Cell<u64>,
    support: std::cell::Cell<u64>,
}

impl EdgeScorer for Counting<'_> {
    fn size(&self) -> (usize, usize) {
        self.inner.size()
    }
    fn strength(&self, line: &Line) -> f32 {
        self.strength.set(self.strength.get() + 1);
        self.inner.strength(line)
    }
    fn support(&self, line: &Line) -> f32 {
        self.support.set(self.support.get() + 1);
        self.inner.support(line)
    }
}

#[test]
fn work_per_frame_is_linear_in_the_number_of_trackers() {
    // n bright 50x10 bars far apart on a 4 x 8 grid; the detections are their top edges,
    // so n trackers live and each is matched every frame. The scorer counts calls: the
    // issue's "time linear in the number of trackers" as a count that cannot drift with
    // the machine's load (timing lives in host/benches/track.rs).
    let params = TrackParams::DEFAULT;
    let n_particles = params.particles as u64;
    let mut per_tracker = Vec::new();
    for n in [1usize, 2, 4, 8, 16, 32] {
        let mut px = vec![40u8; W * H];
        let mut dets = Vec::new();
        for b in 0..n {
            let (x0, y0) = (10 + 82 * (b % 4), 4 + 22 * (b / 4));
            for y in y0..y0 + 10 {
                for x in x0..x0 + 50 {
                    px[y * W + x] = 90;
                }
            }
            let t = y0 as f32 - 0.5;
            dets.push(Detection {
                line: Line::new(x0 as f32 + 5.0, t, x0 as f32 + 45.0, t),
                strength: 0.2,
            });
        }
        let img = ImageView::new(&px, W, H).unwrap();
        let scorer = Counting {
            inner: GaborScorer {
                img,
                params: GaborParams::DEFAULT,
            },
            strength: 0.into(),
            support: 0.into(),
        };
        let mut pool = Box::new(TrackPool::new());
        let mut out = Tracks::new();
        let still = known_motion(Affine::IDENTITY);
        for _ in 0..6 {
            pool.step(&scorer, &still, &dets, &params, 5, &mut out);
        }
        assert_eq!(pool.len(), n, "one tracker per bar");
        let (s0, m0) = (scorer.strength.get(), scorer.support.get());
        let c = pool.step(&scorer, &still, &dets, &params, 5, &mut out);
        let (s, m) = (scorer.strength.get() - s0, scorer.support.get() - m0);
        assert_eq!(c.matched as usize, n);
        assert_eq!(out.len(), n);
        // per tracker: every particle and the mean scored once, one modified strength
        assert_eq!(
            s,
            n as u64 * (n_particles + 1),
            "{n} trackers: {s} strengths"
        );
        assert_eq!(m, n as u64, "{n} trackers: {m} modified strengths");
        per_tracker.push((s + m) as f64 / n as f64);
    }
    println!("edge measurements per tracker per frame: {per_tracker:?}");
}
