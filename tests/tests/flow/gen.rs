//! Synthetic frame pairs with known affine motion (shared by the flow tests).

#![allow(dead_code)]

use snowline_core::flow::{one_step, scratch_words, Flow, FlowParams, NoMotion};
use snowline_core::geometry::Affine;
use snowline_core::image::ImageView;
use std::path::PathBuf;

pub const W: usize = 340;
pub const H: usize = 185;

/// xorshift64* — deterministic test randomness.
pub struct Rng(pub u64);
impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.uniform()
    }
    pub fn gauss(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scene {
    Texture,
    Bars,
}

/// Smooth value noise: hashed lattice values, smoothstep-interpolated, 4 octaves.
pub fn lattice(seed: u64, i: i64, j: i64) -> f64 {
    let mut h = seed
        ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

pub fn value_noise(seed: u64, x: f64, y: f64) -> f64 {
    let (i, j) = (x.floor(), y.floor());
    let (fx, fy) = (x - i, y - j);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(fx), s(fy));
    let (i, j) = (i as i64, j as i64);
    let a = lattice(seed, i, j);
    let b = lattice(seed, i + 1, j);
    let c = lattice(seed, i, j + 1);
    let d = lattice(seed, i + 1, j + 1);
    let top = a + sx * (b - a);
    let bot = c + sx * (d - c);
    top + sy * (bot - top)
}

pub struct Bar {
    cx: f64,
    cy: f64,
    c: f64,
    s: f64,
    half_len: f64,
    half_width: f64,
    level: f64,
}

pub struct SceneDef {
    kind: Scene,
    pub seed: u64,
    bars: Vec<Bar>,
}

impl SceneDef {
    pub fn new(kind: Scene, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let mut bars = Vec::new();
        if kind == Scene::Bars {
            // a frame-like structure: long bars at a few orientations, ends visible
            for _ in 0..5 {
                let th = rng.range(0.0, std::f64::consts::PI);
                bars.push(Bar {
                    cx: rng.range(60.0, W as f64 - 60.0),
                    cy: rng.range(40.0, H as f64 - 40.0),
                    c: th.cos(),
                    s: th.sin(),
                    half_len: rng.range(30.0, 90.0),
                    half_width: rng.range(3.0, 9.0),
                    level: rng.range(70.0, 150.0),
                });
            }
        }
        Self { kind, seed, bars }
    }

    /// Scene brightness at a (continuous) point of the previous frame.
    fn at(&self, x: f64, y: f64) -> f64 {
        match self.kind {
            Scene::Texture => {
                let mut v = 0.0;
                let mut amp = 90.0;
                let mut f = 1.0 / 24.0;
                for o in 0..4 {
                    v += amp * (value_noise(self.seed + o, x * f, y * f) - 0.5);
                    amp *= 0.55;
                    f *= 2.0;
                }
                110.0 + v
            }
            Scene::Bars => {
                // soft edges: the lens blurs a step into a logistic profile of scale
                // 0.5 px (about a Gaussian of sigma 0.9 px), so 3x3 area sampling is exact
                // enough and edge positions are not quantised to the sub-samples
                let step = |d: f64| 1.0 / (1.0 + (d / 0.5).exp());
                let mut v: f64 = 25.0;
                for b in &self.bars {
                    let (dx, dy) = (x - b.cx, y - b.cy);
                    let along = dx * b.c + dy * b.s;
                    let across = -dx * b.s + dy * b.c;
                    let inside = step(across.abs() - b.half_width) * step(along.abs() - b.half_len);
                    v = v.max(25.0 + (b.level - 25.0) * inside);
                }
                v
            }
        }
    }
}

/// Area-samples the scene seen through `m` (frame pixel → scene point).
pub fn render(scene: &SceneDef, m: &Affine, out: &mut [f64]) {
    const SS: usize = 3;
    for y in 0..H {
        for x in 0..W {
            let mut acc = 0.0;
            for j in 0..SS {
                for i in 0..SS {
                    let px = x as f64 + (i as f64 + 0.5) / SS as f64 - 0.5;
                    let py = y as f64 + (j as f64 + 0.5) / SS as f64 - 0.5;
                    let sx = m.a11 as f64 * px + m.a12 as f64 * py + m.tx as f64;
                    let sy = m.a21 as f64 * px + m.a22 as f64 * py + m.ty as f64;
                    acc += scene.at(sx, sy);
                }
            }
            out[y * W + x] = acc / (SS * SS) as f64;
        }
    }
}

/// Adds flakes (x, y, sigma, amplitude) to a float frame.
pub fn add_snow(img: &mut [f64], flakes: &[(f64, f64, f64, f64)]) {
    for &(fx, fy, s, a) in flakes {
        let r = (4.0 * s).ceil() as i64;
        for y in (fy as i64 - r).max(0)..=(fy as i64 + r).min(H as i64 - 1) {
            for x in (fx as i64 - r).max(0)..=(fx as i64 + r).min(W as i64 - 1) {
                let d2 = (x as f64 - fx).powi(2) + (y as f64 - fy).powi(2);
                img[y as usize * W + x as usize] += a * (-0.5 * d2 / (s * s)).exp();
            }
        }
    }
}

pub fn quantise(img: &[f64], rng: &mut Rng, noise: f64) -> Vec<u8> {
    img.iter()
        .map(|&v| (v + noise * rng.gauss()).round().clamp(0.0, 255.0) as u8)
        .collect()
}

/// Rotation by `deg` and zoom `1 + zoom` about the frame centre, then (tx, ty).
pub fn motion(deg: f64, zoom: f64, tx: f64, ty: f64) -> Affine {
    let (s, c) = deg.to_radians().sin_cos();
    let k = 1.0 + zoom;
    let (a11, a12, a21, a22) = (k * c, -k * s, k * s, k * c);
    let (cx, cy) = (0.5 * (W as f64 - 1.0), 0.5 * (H as f64 - 1.0));
    Affine {
        a11: a11 as f32,
        a12: a12 as f32,
        a21: a21 as f32,
        a22: a22 as f32,
        tx: (cx - (a11 * cx + a12 * cy) + tx) as f32,
        ty: (cy - (a21 * cx + a22 * cy) + ty) as f32,
    }
}

#[derive(Clone, Debug)]
pub struct Case {
    pub name: String,
    pub scene: Scene,
    pub snow: bool,
    pub truth: Affine,
    pub seed: u64,
}

/// The 24 fixture cases: 6 motions × {texture, bars} × {clear, snow}.
pub fn cases() -> Vec<Case> {
    let motions = [
        ("t0.5", motion(0.0, 0.0, 0.45, -0.3)),
        ("rot0.3", motion(0.3, 0.0, 0.2, 0.15)),
        ("zoom0.6", motion(0.0, 0.006, -0.35, 0.25)),
        ("t12", motion(0.0, 0.0, 11.0, -4.5)),
        ("rot5", motion(5.0, 0.0, 3.0, 2.0)),
        ("zoom5", motion(-2.0, 0.05, -4.0, 6.0)),
    ];
    let mut out = Vec::new();
    let mut seed = 1;
    for scene in [Scene::Texture, Scene::Bars] {
        for snow in [false, true] {
            for (name, m) in motions {
                seed += 1;
                out.push(Case {
                    name: format!(
                        "{}_{}_{}",
                        if scene == Scene::Texture {
                            "tex"
                        } else {
                            "bars"
                        },
                        if snow { "snow" } else { "clear" },
                        name
                    ),
                    scene,
                    snow,
                    truth: m,
                    seed,
                });
            }
        }
    }
    out
}

/// Renders a case: (previous, current).
pub fn render_case(c: &Case) -> (Vec<u8>, Vec<u8>) {
    let scene = SceneDef::new(c.scene, c.seed * 7919);
    let mut a = vec![0.0; W * H];
    let mut b = vec![0.0; W * H];
    render(&scene, &Affine::IDENTITY, &mut a);
    render(&scene, &c.truth.inverse().unwrap(), &mut b);
    // SEED_OFFSET=n renders the same cases with other noise and snow (robustness checks)
    let off: u64 = std::env::var("SEED_OFFSET")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    let mut rng = Rng::new(c.seed + 1000 * off);
    if c.snow {
        let n = 120;
        let mut flakes0 = Vec::new();
        let mut flakes1 = Vec::new();
        for _ in 0..n {
            let (x, y) = (rng.range(0.0, W as f64), rng.range(0.0, H as f64));
            let s = rng.range(0.6, 2.0);
            let amp = rng.range(60.0, 200.0);
            flakes0.push((x, y, s, amp));
            // each flake drifts on its own, some vanish and others appear
            if rng.uniform() < 0.8 {
                flakes1.push((x + rng.range(-6.0, 6.0), y + rng.range(-6.0, 6.0), s, amp));
            } else {
                flakes1.push((rng.range(0.0, W as f64), rng.range(0.0, H as f64), s, amp));
            }
        }
        add_snow(&mut a, &flakes0);
        add_snow(&mut b, &flakes1);
    }
    (quantise(&a, &mut rng, 2.0), quantise(&b, &mut rng, 2.0))
}

pub fn fixture_dir() -> PathBuf {
    match std::env::var("FLOW_FIXTURE_DIR") {
        Ok(d) => PathBuf::from(d),
        Err(_) => snowline_tests::repo_root().join("fixtures").join("flow"),
    }
}

pub fn view(px: &[u8], w: usize, h: usize) -> ImageView<'_, u8> {
    ImageView::new(px, w, h).unwrap()
}

pub struct Est {
    pub map: Option<Affine>,
    pub reason: NoMotion,
}

pub fn run_flow(a: &[u8], b: &[u8], w: usize, h: usize, p: &FlowParams) -> Est {
    let mut words = vec![0u32; scratch_words(w, h)];
    let mut bytes = vec![0u8; w * h];
    let mut f = Flow::new();
    let m = f.estimate(view(a, w, h), view(b, w, h), p, &mut words, &mut bytes);
    Est {
        map: m.valid.then_some(m.map),
        reason: m.reason,
    }
}

pub fn run_one_step(a: &[u8], b: &[u8], w: usize, h: usize) -> Est {
    let mut words = vec![0u32; scratch_words(w, h)];
    let mut bytes = vec![0u8; w * h];
    // the raw thesis estimate: no uncertainty or misfit check, to report its error
    let p = FlowParams {
        max_uncertainty: 1e6,
        max_misfit: 1e6,
        ..FlowParams::DEFAULT
    };
    match one_step(view(a, w, h), view(b, w, h), &p, &mut words, &mut bytes) {
        Ok((_, m, _)) => Est {
            map: Some(m),
            reason: NoMotion::None,
        },
        Err(e) => Est {
            map: None,
            reason: e,
        },
    }
}

pub fn epe(m: &Option<Affine>, truth: &Affine) -> f32 {
    m.map_or(f32::INFINITY, |m| {
        m.mean_endpoint_error(truth, W as f32, H as f32)
    })
}

pub fn png_path(name: &str, k: usize) -> PathBuf {
    fixture_dir().join(format!("{name}_{k}.png"))
}

pub fn load_png(p: &std::path::Path) -> Vec<u8> {
    image::open(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .to_luma8()
        .into_raw()
}

pub fn parse_csv(text: &str) -> Vec<Vec<String>> {
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split(',').map(|s| s.trim().to_string()).collect())
        .collect()
}

pub fn affine_from(cols: &[String]) -> Option<Affine> {
    let v: Vec<f32> = cols.iter().map(|s| s.parse().unwrap_or(f32::NAN)).collect();
    let a = Affine {
        a11: v[0],
        a12: v[1],
        a21: v[2],
        a22: v[3],
        tx: v[4],
        ty: v[5],
    };
    a.is_finite().then_some(a)
}
