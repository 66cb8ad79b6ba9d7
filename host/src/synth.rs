//! `snowline synth`: synthetic ROV clips with exact ground truth (SPEC §4) — the
//! controlled test cases the thesis wished it had (§4.5: "recording the same scene
//! with the camera moving at different speeds").
//!
//! # Image formation model
//!
//! Everything is computed in `f64` with `libm`, from one seed, so a seed gives the same
//! bytes on every platform. Per frame k, in this order:
//!
//! 1. **Camera.** The scene is one rigid plane (the structure and the seabed it stands
//!    on) seen through a similarity map A_k: scene → image,
//!    q = s_k R(φ_k) (p − c_k) + (W/2, H/2). The camera centre c_k follows a slow
//!    drift (an Ornstein–Uhlenbeck velocity pulled back towards the structure) plus
//!    occasional fast *pans* (bursts with a sin² speed profile); the zoom s_k models
//!    approach/retreat (a slow sinusoid in log s) and φ_k a slow roll. `--speed`
//!    multiplies every velocity and rate. The true inter-frame map of frame k is
//!    M_k = A_k ∘ A_{k−1}⁻¹ (previous → current pixels), written in the `motion.csv`
//!    format; exact for everything rigid (not for snow, fish or a tether).
//!    When the structure moves more than 1.5 px per frame the exposure is integrated
//!    over sub-frames spanning ¼ of a frame interval either side of k (motion blur).
//! 2. **Reflectance R(x, y)** (0..1). The seabed: r_bed = 0.33 plus a smooth value-noise
//!    texture (amplitude 0.04, scale ~40 px, no straight edges) fixed to the scene.
//!    Over it, painted far to near (painter's order, so nearer bars occlude farther
//!    ones), the structure: bars (rotated rectangles, widths 7–16 px at zoom 1, so
//!    both long edges of a wide bar are separately visible) and a narrower dark cable.
//!    Each element has a reflectance step Δ (bars bright, the cable dark) that fades
//!    with its distance d behind the front of the structure and with the camera
//!    distance: Δ_eff = Δ · contrast · exp(−1.1 d) · exp(−0.8 (1/s_k − 1)).
//!    Edges have a 1.5 px linear ramp (optics blur). `--contrast` scales Δ.
//! 3. **Lighting** (fixed to the camera): vignetting V = 1 − 0.55 (r/r_max)² and a
//!    static light beam (additive back-scatter, a Gaussian band from the top of the
//!    frame, the artefact the thesis's background subtraction removes),
//!    I = g_k (V R + B). A bright **tether** (scenario `tether`) is drawn in image
//!    coordinates (it moves on its own, not with the structure) and the camera's
//!    **auto-gain** g_k follows the frame's mean brightness with a first-order lag
//!    (g* = mean_ref / mean_k, g_k = g_{k−1} + 0.25 (g* − g_{k−1})), so the bright
//!    tether darkens the rest of the scene, as in the thesis's video.
//! 4. **Marine snow** (image coordinates, in front of everything, lit by the lamps):
//!    particles with a density (per 10 000 px), size distribution (mostly sub-2-px,
//!    a few large), brightness often above the targets' contrast, their own drift plus
//!    a per-particle parallax multiple of the camera motion, finite lifetimes with
//!    fade in/out, and motion *streaks* (a capsule from the previous to the current
//!    position) when they move fast. Occasional **fish**: soft ellipses crossing the
//!    frame. `--snow` scales the density.
//! 5. **Sensor.** Low dynamic range: gray = 40 + 255·0.32·I (the thesis's frames use
//!    about a fifth of the range), Gaussian sensor noise (σ = 2.2 levels by default,
//!    `--noise`), rounded and clamped to 0..255.
//!
//! The **background clip** has the same lighting, sensor and snow statistics (its own
//! random streams) but neither structure nor seabed texture (the water column; the
//! thesis learned its background from ~3 s with no target), gain 1.
//!
//! # Ground truth
//!
//! Every `truth_every` (10) frames, each side of each element (4 per bar/cable, 2 per
//! tether) is sampled every 0.5 px in the image. A sample is *visible* when it lies
//! inside the frame (3 px margin), no nearer element covers it wholly (coverage 1,
//! past that element's edge ramp), and the clean image (no snow, fish or noise) differs
//! by at least `min_step` gray levels (default 4) between 1.5 px inside and 1.5 px
//! outside the side, with the element's own sign — so occluded, faded, clipped or
//! washed-out parts are not truth. The coverage test matters where a hidden side runs
//! within 1.5 px of a nearer element's parallel edge: the step test alone sees that
//! element's step there and would add a second truth line on one intensity step. Runs of visible samples (gaps up to 3 px bridged)
//! at least 10 px long are truth lines, oriented by the bright-side convention of
//! `snowline_core::geometry` (walking p1→p2 the brighter side is on the right on
//! screen), with `edge_id` = 4 · element + side, stable across frames (two visible
//! pieces of one side share its id). An annotated frame with no visible edge gets an
//! empty row.
//!
//! # Cost
//!
//! Per frame O(W·H·(elements + octaves)) plus the snow particles' footprints: 300
//! frames of 340x185 take about a second in release.

use std::io::Write;
use std::path::{Path, PathBuf};

use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use snowline_core::geometry::{Affine, Line};

use crate::cli::{CliError, CliResult};

// ---------------------------------------------------------------------------------
// Scenarios and parameters

/// A named scenario: the defaults every knob starts from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ScenarioName {
    /// Slow inspection of a frame structure, moderate snow: the thesis's good case.
    Inspection,
    /// The same with five times the snow, larger and brighter particles.
    #[value(name = "heavy_snow")]
    HeavySnow,
    /// Fast pans, zooms and roll (motion blur): where the thesis failed most.
    #[value(name = "fast_motion")]
    FastMotion,
    /// Low-contrast targets (a third of the contrast), slightly more noise.
    Faint,
    /// A bright tether crosses the view and the auto-gain darkens the scene.
    Tether,
    /// No structure: only seabed, lighting and snow. Every line is a false positive.
    Empty,
}

impl ScenarioName {
    /// Every scenario, in documentation order.
    pub const ALL: [ScenarioName; 6] = [
        ScenarioName::Inspection,
        ScenarioName::HeavySnow,
        ScenarioName::FastMotion,
        ScenarioName::Faint,
        ScenarioName::Tether,
        ScenarioName::Empty,
    ];

    /// The command-line name.
    pub fn as_str(&self) -> &'static str {
        match self {
            ScenarioName::Inspection => "inspection",
            ScenarioName::HeavySnow => "heavy_snow",
            ScenarioName::FastMotion => "fast_motion",
            ScenarioName::Faint => "faint",
            ScenarioName::Tether => "tether",
            ScenarioName::Empty => "empty",
        }
    }
}

/// Every parameter of the generator. [`SynthParams::scenario`] gives a scenario's
/// defaults; the knobs multiply or replace them.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SynthParams {
    /// Scenario name (for the record).
    pub scenario: &'static str,
    /// Frames of the main clip.
    pub frames: usize,
    /// Frames of the background clip.
    pub background_frames: usize,
    /// Seed of every random stream.
    pub seed: u64,
    /// Frame width.
    pub width: usize,
    /// Frame height.
    pub height: usize,
    /// Annotate every this many frames (from frame 0).
    pub truth_every: usize,
    /// Minimum visible step (gray levels) for a truth edge.
    pub min_step: f64,
    /// Minimum truth line length (pixels).
    pub min_length: f64,
    /// Draw the structure.
    pub structure: bool,
    /// Target contrast multiplier.
    pub contrast: f64,
    /// Snow particles per 10 000 pixels.
    pub snow_density: f64,
    /// Largest snow radius (pixels at 340 px width).
    pub snow_size: f64,
    /// Snow's own drift speed (pixels per frame).
    pub snow_speed: f64,
    /// Snow peak brightness (in reflectance units; the targets' Δ is about 0.36).
    pub snow_brightness: f64,
    /// Fish per 100 frames.
    pub fish_rate: f64,
    /// Camera speed multiplier (drift, pans, zoom and roll rates).
    pub speed: f64,
    /// Pans per 100 frames.
    pub pan_rate: f64,
    /// Peak pan speed at `speed` 1 (pixels per frame).
    pub pan_speed: f64,
    /// Amplitude of log zoom (approach / retreat).
    pub zoom_amplitude: f64,
    /// Roll amplitude (degrees).
    pub roll_degrees: f64,
    /// Sensor noise σ (gray levels).
    pub noise: f64,
    /// Light-beam strength (added reflectance units at its axis).
    pub beam: f64,
    /// Vignetting depth at the corners.
    pub vignette: f64,
    /// A tether crossing with auto-gain.
    pub tether: bool,
}

impl SynthParams {
    /// The defaults of `name` at 340x185, 300 frames, 90 background frames.
    pub fn scenario(name: ScenarioName) -> Self {
        let base = SynthParams {
            scenario: name.as_str(),
            frames: 300,
            background_frames: 90,
            seed: 0,
            width: 340,
            height: 185,
            truth_every: 10,
            min_step: 4.0,
            min_length: 10.0,
            structure: true,
            contrast: 1.0,
            snow_density: 8.0,
            snow_size: 2.2,
            snow_speed: 0.6,
            snow_brightness: 0.7,
            fish_rate: 0.5,
            speed: 1.0,
            pan_rate: 0.6,
            pan_speed: 2.5,
            zoom_amplitude: 0.12,
            roll_degrees: 2.0,
            noise: 2.2,
            beam: 0.35,
            vignette: 0.55,
            tether: false,
        };
        match name {
            ScenarioName::Inspection => base,
            ScenarioName::HeavySnow => SynthParams {
                snow_density: 40.0,
                snow_size: 3.2,
                snow_brightness: 0.9,
                ..base
            },
            ScenarioName::FastMotion => SynthParams {
                speed: 3.0,
                pan_rate: 1.5,
                ..base
            },
            ScenarioName::Faint => SynthParams {
                contrast: 0.35,
                noise: 2.6,
                ..base
            },
            ScenarioName::Tether => SynthParams {
                tether: true,
                ..base
            },
            ScenarioName::Empty => SynthParams {
                structure: false,
                ..base
            },
        }
    }

    fn validate(&self) -> Result<(), String> {
        if self.width < 16 || self.height < 16 || self.width > 4096 || self.height > 4096 {
            return Err(format!(
                "frame size {}x{} is outside 16x16..4096x4096",
                self.width, self.height
            ));
        }
        let knobs = [
            ("contrast", self.contrast),
            ("snow", self.snow_density),
            ("speed", self.speed),
            ("noise", self.noise),
            ("snow-size", self.snow_size),
            ("min-step", self.min_step),
        ];
        for (name, v) in knobs {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("--{name} must be a finite number ≥ 0, not {v}"));
            }
        }
        if self.truth_every == 0 {
            return Err("--truth-every must be at least 1".into());
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------
// Random numbers

/// The generator's random stream: xoshiro256++ with a few helpers.
struct Rng(Xoshiro256PlusPlus);

impl Rng {
    fn new(seed: u64, stream: u64) -> Self {
        // distinct, decorrelated streams per purpose
        let s = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        Rng(Xoshiro256PlusPlus::seed_from_u64(s))
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.unit()
    }
    /// Standard normal (Box–Muller).
    fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.unit();
        let u2 = self.unit();
        libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(std::f64::consts::TAU * u2)
    }
    /// Approximately standard normal, cheap (Irwin–Hall of 4 uniforms): sensor noise.
    fn normal_fast(&mut self) -> f64 {
        let x = self.0.next_u64();
        let s = (x & 0xFFFF) + ((x >> 16) & 0xFFFF) + ((x >> 32) & 0xFFFF) + (x >> 48);
        (s as f64 / 65536.0 - 2.0) * 1.732_050_8
    }
}

const STREAM_LAYOUT: u64 = 1;
const STREAM_CAMERA: u64 = 2;
const STREAM_SNOW: u64 = 3;
const STREAM_NOISE: u64 = 4;
const STREAM_BG_SNOW: u64 = 5;
const STREAM_BG_NOISE: u64 = 6;
const STREAM_TEXTURE: u64 = 7;
const STREAM_FISH: u64 = 8;

// ---------------------------------------------------------------------------------
// Scene

/// One rigid rectangle of the structure, in scene coordinates.
#[derive(Debug, Clone, Copy)]
struct Element {
    cx: f64,
    cy: f64,
    /// Direction of the long axis (radians).
    angle: f64,
    half_len: f64,
    half_wid: f64,
    /// Reflectance step against the seabed level (signed).
    delta: f64,
    /// Distance behind the front of the structure (fades the contrast).
    depth: f64,
}

/// A side of a placed element: start, end, outward unit normal.
type Side = ((f64, f64), (f64, f64), (f64, f64));

/// An element placed in the image for one frame.
#[derive(Debug, Clone, Copy)]
struct Placed {
    cx: f64,
    cy: f64,
    ux: f64,
    uy: f64,
    half_len: f64,
    half_wid: f64,
    /// Absolute reflectance.
    refl: f64,
    /// Bounding box (x0, y0, x1, y1) including the ramp.
    bbox: (f64, f64, f64, f64),
}

/// Edge ramp half-width (pixels): a 1.5 px ramp.
const RAMP: f64 = 0.75;
const BED: f64 = 0.33;

impl Placed {
    fn new(cx: f64, cy: f64, angle: f64, half_len: f64, half_wid: f64, refl: f64) -> Self {
        let (uy, ux) = (libm::sin(angle), libm::cos(angle));
        let ex = (half_len * ux).abs() + (half_wid * uy).abs() + RAMP + 1.0;
        let ey = (half_len * uy).abs() + (half_wid * ux).abs() + RAMP + 1.0;
        Placed {
            cx,
            cy,
            ux,
            uy,
            half_len,
            half_wid,
            refl,
            bbox: (cx - ex, cy - ey, cx + ex, cy + ey),
        }
    }

    /// Coverage in 0..1 at (x, y).
    #[inline]
    fn coverage(&self, x: f64, y: f64) -> f64 {
        let dx = x - self.cx;
        let dy = y - self.cy;
        let u = dx * self.ux + dy * self.uy;
        let v = -dx * self.uy + dy * self.ux;
        let a = ramp(self.half_wid - v.abs());
        if a == 0.0 {
            return 0.0;
        }
        a * ramp(self.half_len - u.abs())
    }

    /// The four sides as (p, q, outward normal): 0 the +v long side, 1 the −v long
    /// side, 2 the +u end, 3 the −u end.
    fn sides(&self) -> [Side; 4] {
        let (ux, uy, vx, vy) = (self.ux, self.uy, -self.uy, self.ux);
        let (l, w) = (self.half_len, self.half_wid);
        let p = |a: f64, b: f64| (self.cx + a * ux + b * vx, self.cy + a * uy + b * vy);
        [
            (p(-l, w), p(l, w), (vx, vy)),
            (p(-l, -w), p(l, -w), (-vx, -vy)),
            (p(l, -w), p(l, w), (ux, uy)),
            (p(-l, -w), p(-l, w), (-ux, -uy)),
        ]
    }
}

#[inline]
fn ramp(d: f64) -> f64 {
    ((d + RAMP) / (2.0 * RAMP)).clamp(0.0, 1.0)
}

/// The rigid structure of a scenario (scene coordinates, origin at the view centre of
/// zoom 1, scaled with the frame size).
fn layout(p: &SynthParams, rng: &mut Rng) -> Vec<Element> {
    if !p.structure {
        return Vec::new();
    }
    let (w, h) = (p.width as f64, p.height as f64);
    let k = w / 340.0; // pixel sizes scale with the frame width
    let deg = std::f64::consts::PI / 180.0;
    let mut el = Vec::new();
    let jitter = |rng: &mut Rng, a: f64| a + rng.range(-6.0, 6.0) * deg;
    // the cable on the seabed, far behind, dark
    let (cx, cy) = (rng.range(-0.2, 0.2) * w, rng.range(0.15, 0.4) * h);
    let a = rng.range(-25.0, 25.0) * deg;
    el.push(Element {
        cx,
        cy,
        angle: jitter(rng, a),
        half_len: 1.2 * w,
        half_wid: 2.8 * k,
        delta: -0.22,
        depth: 0.9,
    });
    // rear bars: a second frame behind, fainter
    let rear = if rng.unit() < 0.5 { 1 } else { 2 };
    for _ in 0..rear {
        let (cx, cy) = (rng.range(-0.5, 0.5) * w, rng.range(-0.35, 0.1) * h);
        let a = if rng.unit() < 0.5 { 0.0 } else { 90.0 * deg };
        el.push(Element {
            cx,
            cy,
            angle: jitter(rng, a),
            half_len: rng.range(0.25, 0.5) * w,
            half_wid: rng.range(3.5, 5.5) * k,
            delta: 0.33,
            depth: rng.range(0.55, 0.85),
        });
    }
    // a diagonal brace at mid depth
    let (cx, cy) = (rng.range(-0.25, 0.25) * w, rng.range(-0.1, 0.1) * h);
    let a = if rng.unit() < 0.5 { 35.0 } else { -35.0 } * deg;
    el.push(Element {
        cx,
        cy,
        angle: jitter(rng, a),
        half_len: rng.range(0.3, 0.45) * w,
        half_wid: rng.range(3.5, 5.0) * k,
        delta: 0.32,
        depth: 0.3,
    });
    // the front frame: posts and rails
    // two of three post positions
    let skip = (rng.unit() * 3.0) as usize;
    let posts = [-0.42, 0.0, 0.42];
    for (pi, px) in posts.into_iter().enumerate() {
        if pi == skip {
            continue;
        }
        el.push(Element {
            cx: (px + rng.range(-0.06, 0.06)) * w,
            cy: rng.range(-0.1, 0.1) * h,
            angle: jitter(rng, 90.0 * deg),
            half_len: rng.range(0.55, 0.8) * h,
            half_wid: rng.range(4.0, 8.0) * k,
            delta: 0.36,
            depth: rng.range(0.0, 0.15),
        });
    }
    for ry in [-0.3, 0.3] {
        el.push(Element {
            cx: rng.range(-0.1, 0.1) * w,
            cy: (ry + rng.range(-0.05, 0.05)) * h,
            angle: jitter(rng, 0.0),
            half_len: rng.range(0.6, 0.8) * w,
            half_wid: rng.range(4.0, 7.0) * k,
            delta: 0.36,
            depth: rng.range(0.0, 0.15),
        });
    }
    // painter's order: far first
    el.sort_by(|a, b| b.depth.total_cmp(&a.depth));
    el
}

/// Smooth value noise fixed to the scene (the seabed texture).
struct Texture {
    lattice: Vec<f64>,
}

const TEX_N: usize = 64;

impl Texture {
    fn new(rng: &mut Rng) -> Self {
        Texture {
            lattice: (0..TEX_N * TEX_N).map(|_| rng.range(-1.0, 1.0)).collect(),
        }
    }
    #[inline]
    fn lat(&self, i: i64, j: i64) -> f64 {
        let n = TEX_N as i64;
        let (i, j) = (i.rem_euclid(n) as usize, j.rem_euclid(n) as usize);
        self.lattice.get(j * TEX_N + i).copied().unwrap_or(0.0)
    }
    fn octave(&self, x: f64, y: f64) -> f64 {
        let (fx, fy) = (libm::floor(x), libm::floor(y));
        let (tx, ty) = (x - fx, y - fy);
        let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
        let (i, j) = (fx as i64, fy as i64);
        let a = self.lat(i, j) + sx * (self.lat(i + 1, j) - self.lat(i, j));
        let b = self.lat(i, j + 1) + sx * (self.lat(i + 1, j + 1) - self.lat(i, j + 1));
        a + sy * (b - a)
    }
    /// Texture at scene point (x, y), amplitude about ±1.
    fn at(&self, x: f64, y: f64, scale: f64) -> f64 {
        0.7 * self.octave(x / scale, y / scale)
            + 0.3 * self.octave(x / (0.37 * scale) + 17.0, y / (0.37 * scale) + 5.0)
    }
}

// ---------------------------------------------------------------------------------
// Camera

/// The camera's state at one instant: centre in the scene, roll, zoom.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Cam {
    cx: f64,
    cy: f64,
    roll: f64,
    zoom: f64,
}

/// Scene → image map (f64): q = s R(φ) (p − c) + (W/2, H/2).
#[derive(Debug, Clone, Copy)]
struct Map {
    a11: f64,
    a12: f64,
    a21: f64,
    a22: f64,
    tx: f64,
    ty: f64,
}

impl Map {
    fn of(c: &Cam, w: f64, h: f64) -> Self {
        let (s, co) = (libm::sin(c.roll), libm::cos(c.roll));
        let (a11, a12, a21, a22) = (c.zoom * co, -c.zoom * s, c.zoom * s, c.zoom * co);
        Map {
            a11,
            a12,
            a21,
            a22,
            tx: w / 2.0 - (a11 * c.cx + a12 * c.cy),
            ty: h / 2.0 - (a21 * c.cx + a22 * c.cy),
        }
    }
    fn apply(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.a11 * x + self.a12 * y + self.tx,
            self.a21 * x + self.a22 * y + self.ty,
        )
    }
    fn inverse(&self) -> Map {
        let d = self.a11 * self.a22 - self.a12 * self.a21;
        let (a11, a12, a21, a22) = (self.a22 / d, -self.a12 / d, -self.a21 / d, self.a11 / d);
        Map {
            a11,
            a12,
            a21,
            a22,
            tx: -(a11 * self.tx + a12 * self.ty),
            ty: -(a21 * self.tx + a22 * self.ty),
        }
    }
    /// `self ∘ o`.
    fn compose(&self, o: &Map) -> Map {
        Map {
            a11: self.a11 * o.a11 + self.a12 * o.a21,
            a12: self.a11 * o.a12 + self.a12 * o.a22,
            a21: self.a21 * o.a11 + self.a22 * o.a21,
            a22: self.a21 * o.a12 + self.a22 * o.a22,
            tx: self.a11 * o.tx + self.a12 * o.ty + self.tx,
            ty: self.a21 * o.tx + self.a22 * o.ty + self.ty,
        }
    }
    fn to_affine(self) -> Affine {
        Affine {
            a11: self.a11 as f32,
            a12: self.a12 as f32,
            a21: self.a21 as f32,
            a22: self.a22 as f32,
            tx: self.tx as f32,
            ty: self.ty as f32,
        }
    }
}

/// Camera states for frames 0..=n (one extra for motion blur).
fn camera_path(p: &SynthParams, rng: &mut Rng, n: usize) -> Vec<Cam> {
    let (w, h) = (p.width as f64, p.height as f64);
    let k = w / 340.0;
    let sp = p.speed;
    let mut out = Vec::with_capacity(n + 1);
    let (mut x, mut y) = (rng.range(-0.1, 0.1) * w, rng.range(-0.1, 0.1) * h);
    let (mut vx, mut vy) = (0.0f64, 0.0f64);
    let zoom_phase = rng.range(0.0, std::f64::consts::TAU);
    let zoom_period = rng.range(220.0, 360.0);
    let roll_phase = rng.range(0.0, std::f64::consts::TAU);
    let roll_period = rng.range(150.0, 260.0);
    // active pan: (frames left, duration, direction, peak speed)
    let mut pan: Option<(f64, f64, f64, f64)> = None;
    let drift_sigma = 0.05 * k;
    for i in 0..=n {
        let t = i as f64 * sp;
        let zoom = libm::exp(
            p.zoom_amplitude * libm::sin(std::f64::consts::TAU * t / zoom_period + zoom_phase),
        );
        let roll = p.roll_degrees.to_radians()
            * libm::sin(std::f64::consts::TAU * t / roll_period + roll_phase);
        out.push(Cam {
            cx: x,
            cy: y,
            roll,
            zoom,
        });
        // drift: OU velocity with a pull back towards the structure
        vx = 0.96 * vx + drift_sigma * rng.normal() - 0.004 * x;
        vy = 0.96 * vy + drift_sigma * rng.normal() - 0.004 * y;
        let (mut px, mut py) = (0.0, 0.0);
        match pan {
            Some((left, dur, dir, peak)) => {
                let ph = 1.0 - left / dur;
                let s = libm::sin(std::f64::consts::PI * ph);
                px = peak * s * s * libm::cos(dir);
                py = peak * s * s * libm::sin(dir);
                pan = (left > 1.0).then_some((left - 1.0, dur, dir, peak));
            }
            None => {
                if rng.unit() < p.pan_rate / 100.0 * sp {
                    // pan towards the far side of the structure's centre, roughly
                    let dir = libm::atan2(-y, -x) + rng.range(-1.2, 1.2);
                    let dur = rng.range(15.0, 35.0);
                    let peak = p.pan_speed * k * rng.range(0.6, 1.0);
                    pan = Some((dur, dur, dir, peak));
                }
            }
        }
        x += sp * vx + sp * px;
        y += sp * vy + sp * py;
    }
    out
}

fn lerp_cam(a: &Cam, b: &Cam, t: f64) -> Cam {
    Cam {
        cx: a.cx + t * (b.cx - a.cx),
        cy: a.cy + t * (b.cy - a.cy),
        roll: a.roll + t * (b.roll - a.roll),
        zoom: a.zoom + t * (b.zoom - a.zoom),
    }
}

// ---------------------------------------------------------------------------------
// Lighting, snow, fish, tether

struct Lighting {
    /// V(x, y) per pixel.
    vignette: Vec<f64>,
    /// B(x, y) per pixel.
    beam: Vec<f64>,
}

impl Lighting {
    fn new(p: &SynthParams) -> Self {
        let (w, h) = (p.width, p.height);
        let (wf, hf) = (w as f64, h as f64);
        let rmax2 = (wf * wf + hf * hf) / 4.0;
        // beam axis from above the frame's top, slightly right of centre, going down-left
        let (ax, ay) = (0.58 * wf, -0.15 * hf);
        let (dx, dy) = (-0.25f64, 1.0f64);
        let dn = libm::sqrt(dx * dx + dy * dy);
        let (dx, dy) = (dx / dn, dy / dn);
        let sigma = 0.09 * wf;
        let mut vignette = Vec::with_capacity(w * h);
        let mut beam = Vec::with_capacity(w * h);
        for j in 0..h {
            for i in 0..w {
                let (x, y) = (i as f64, j as f64);
                let r2 = (x - wf / 2.0).powi(2) + (y - hf / 2.0).powi(2);
                vignette.push(1.0 - p.vignette * r2 / rmax2);
                let (rx, ry) = (x - ax, y - ay);
                let along = rx * dx + ry * dy;
                let across = -rx * dy + ry * dx;
                let fall = libm::exp(-along / (0.9 * hf)).min(1.0);
                let wid = sigma * (0.6 + along.max(0.0) / hf);
                beam.push(p.beam * fall * libm::exp(-across * across / (2.0 * wid * wid)));
            }
        }
        Lighting { vignette, beam }
    }
}

#[derive(Debug, Clone, Copy)]
struct Particle {
    x: f64,
    y: f64,
    px: f64,
    py: f64,
    vx: f64,
    vy: f64,
    r: f64,
    b: f64,
    parallax: f64,
    age: f64,
    life: f64,
}

struct Snow {
    parts: Vec<Particle>,
}

impl Snow {
    fn spawn(p: &SynthParams, rng: &mut Rng, fresh: bool) -> Particle {
        let (w, h) = (p.width as f64, p.height as f64);
        let k = w / 340.0;
        let (x, y) = (rng.range(-4.0, w + 4.0), rng.range(-4.0, h + 4.0));
        // sizes: mostly small, a heavy tail up to snow_size
        let u = rng.unit();
        let r = k * (0.5 + (p.snow_size - 0.5).max(0.0) * u * u * u);
        let life = rng.range(20.0, 160.0);
        let ang = rng.range(0.0, std::f64::consts::TAU);
        let spd = p.snow_speed * k * rng.range(0.2, 1.5);
        Particle {
            x,
            y,
            px: x,
            py: y,
            vx: spd * libm::cos(ang),
            // sinking bias
            vy: spd * libm::sin(ang) + 0.15 * k,
            r,
            b: p.snow_brightness * rng.range(0.35, 1.0),
            parallax: rng.range(0.3, 2.5),
            age: if fresh { 0.0 } else { rng.range(0.0, life) },
            life,
        }
    }

    fn new(p: &SynthParams, rng: &mut Rng) -> Self {
        let n = (p.snow_density * (p.width * p.height) as f64 / 10_000.0).round() as usize;
        Snow {
            parts: (0..n).map(|_| Snow::spawn(p, rng, false)).collect(),
        }
    }

    /// Moves every particle by its own velocity plus `parallax` × the camera's image
    /// motion `m` at its position; respawns the dead and the departed.
    fn advance(&mut self, p: &SynthParams, rng: &mut Rng, m: &Map) {
        let (w, h) = (p.width as f64, p.height as f64);
        for q in self.parts.iter_mut() {
            q.age += 1.0;
            let (mx, my) = m.apply(q.x, q.y);
            let (cx, cy) = (mx - q.x, my - q.y);
            q.vx += 0.05 * rng.normal() * p.snow_speed;
            q.vy += 0.05 * rng.normal() * p.snow_speed;
            q.px = q.x;
            q.py = q.y;
            q.x += q.vx + q.parallax * cx;
            q.y += q.vy + q.parallax * cy;
            let out = q.x < -8.0 || q.y < -8.0 || q.x > w + 8.0 || q.y > h + 8.0;
            if out || q.age > q.life {
                *q = Snow::spawn(p, rng, true);
            }
        }
    }

    /// Adds the particles (lit by `light`) to the linear image `img`.
    fn draw(&self, img: &mut [f64], w: usize, h: usize, light: &Lighting) {
        for q in &self.parts {
            let fade = (q.age / 4.0)
                .min(1.0)
                .min(((q.life - q.age) / 4.0).max(0.0));
            if fade <= 0.0 {
                continue;
            }
            let (dx, dy) = (q.x - q.px, q.y - q.py);
            let len = libm::sqrt(dx * dx + dy * dy);
            // a streak spreads the particle's light along its path
            let peak = q.b * fade * libm::sqrt(2.0 * q.r / (2.0 * q.r + len));
            let reach = 2.5 * q.r + 1.0;
            let x0 = (q.x.min(q.px) - reach).max(0.0) as usize;
            let y0 = (q.y.min(q.py) - reach).max(0.0) as usize;
            let x1 = ((q.x.max(q.px) + reach).min(w as f64 - 1.0)).max(-1.0);
            let y1 = ((q.y.max(q.py) + reach).min(h as f64 - 1.0)).max(-1.0);
            if x1 < 0.0 || y1 < 0.0 {
                continue;
            }
            let inv2r2 = 1.0 / (2.0 * q.r * q.r);
            for j in y0..=(y1 as usize) {
                for i in x0..=(x1 as usize) {
                    let (x, y) = (i as f64, j as f64);
                    // distance to the segment prev → current
                    let t = if len > 1e-9 {
                        (((x - q.px) * dx + (y - q.py) * dy) / (len * len)).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    let (ex, ey) = (x - (q.px + t * dx), y - (q.py + t * dy));
                    let d2 = ex * ex + ey * ey;
                    if d2 > reach * reach {
                        continue;
                    }
                    let k = j * w + i;
                    if let (Some(v), Some(l)) = (img.get_mut(k), light.vignette.get(k)) {
                        *v += peak * l * libm::exp(-d2 * inv2r2);
                    }
                }
            }
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Fish {
    x: f64,
    y: f64,
    vx: f64,
    vy: f64,
    a: f64,
    b: f64,
    refl: f64,
}

impl Fish {
    fn maybe_spawn(p: &SynthParams, rng: &mut Rng) -> Option<Fish> {
        if rng.unit() >= p.fish_rate / 100.0 {
            return None;
        }
        let (w, h) = (p.width as f64, p.height as f64);
        let k = w / 340.0;
        let left = rng.unit() < 0.5;
        let spd = k * rng.range(1.5, 4.0);
        let ang = rng.range(-0.4, 0.4);
        Some(Fish {
            x: if left { -30.0 * k } else { w + 30.0 * k },
            y: rng.range(0.2, 0.8) * h,
            vx: if left { spd } else { -spd } * libm::cos(ang),
            vy: spd * libm::sin(ang),
            a: k * rng.range(10.0, 22.0),
            b: k * rng.range(3.0, 6.0),
            refl: if rng.unit() < 0.5 { 0.15 } else { 0.75 },
        })
    }

    fn draw(&self, refl: &mut [f64], w: usize, h: usize) {
        let n = libm::sqrt(self.vx * self.vx + self.vy * self.vy).max(1e-9);
        let (ux, uy) = (self.vx / n, self.vy / n);
        let x0 = (self.x - self.a - 2.0).max(0.0) as usize;
        let y0 = (self.y - self.a - 2.0).max(0.0) as usize;
        let x1 = (self.x + self.a + 2.0).min(w as f64 - 1.0);
        let y1 = (self.y + self.a + 2.0).min(h as f64 - 1.0);
        if x1 < 0.0 || y1 < 0.0 {
            return;
        }
        for j in y0..=(y1 as usize) {
            for i in x0..=(x1 as usize) {
                let (dx, dy) = (i as f64 - self.x, j as f64 - self.y);
                let (u, v) = (dx * ux + dy * uy, -dx * uy + dy * ux);
                let e = libm::sqrt((u / self.a).powi(2) + (v / self.b).powi(2));
                let cov = ((1.0 - e) * self.b / 1.5 + 0.5).clamp(0.0, 1.0);
                if let Some(r) = refl.get_mut(j * w + i) {
                    *r += cov * (self.refl - *r);
                }
            }
        }
    }
}

/// The tether (image coordinates): where it is on frame `k`, if visible.
fn tether_at(p: &SynthParams, k: usize) -> Option<Placed> {
    if !p.tether {
        return None;
    }
    let (w, h) = (p.width as f64, p.height as f64);
    let n = p.frames.max(1) as f64;
    let (t0, t1) = (0.3 * n, 0.75 * n);
    let t = k as f64;
    if t < t0 || t > t1 {
        return None;
    }
    // sweeps in from the left, swinging, and out at the right
    let ph = (t - t0) / (t1 - t0);
    let cx = -0.3 * w + 1.6 * w * ph;
    let cy = 0.5 * h + 0.15 * h * libm::sin(6.0 * ph);
    let angle = (70.0 + 25.0 * libm::sin(4.0 * ph)).to_radians();
    Some(Placed::new(cx, cy, angle, 1.5 * h, 9.0 * w / 340.0, 1.5))
}

// ---------------------------------------------------------------------------------
// Rendering

/// A generated clip, in memory.
#[derive(Debug, Clone)]
pub struct Clip {
    /// Frame width.
    pub width: usize,
    /// Frame height.
    pub height: usize,
    /// Gray frames of the main clip.
    pub frames: Vec<Vec<u8>>,
    /// Gray frames of the background clip.
    pub background: Vec<Vec<u8>>,
    /// Truth rows: (frame, lines with edge ids); frames every `truth_every`.
    pub truth: Vec<(u64, Vec<(Line, u64)>)>,
    /// True previous → current maps (index k: frame k−1 → k; index 0 is `None`).
    pub motion: Vec<Option<Affine>>,
    /// Per-frame auto-gain (1 without a tether).
    pub gain: Vec<f64>,
    /// The parameters used.
    pub params: SynthParams,
}

/// Renders the reflectance of the rigid scene seen through `cam` (the seabed texture
/// and the structure), accumulating `weight` × it into `acc`.
fn render_scene(
    acc: &mut [f64],
    weight: f64,
    p: &SynthParams,
    tex: &Texture,
    elems: &[Element],
    cam: &Cam,
) {
    let (w, h) = (p.width, p.height);
    let map = Map::of(cam, w as f64, h as f64);
    let inv = map.inverse();
    let placed = place(p, elems, cam);
    let scale = 40.0 * w as f64 / 340.0;
    let amp = 0.04;
    for j in 0..h {
        // scene coordinates of the row start and per-pixel step
        let (sx0, sy0) = inv.apply(0.0, j as f64);
        for i in 0..w {
            let (sx, sy) = (sx0 + inv.a11 * i as f64, sy0 + inv.a21 * i as f64);
            let mut r = BED + amp * tex.at(sx, sy, scale);
            let (x, y) = (i as f64, j as f64);
            for e in &placed {
                if x < e.bbox.0 || x > e.bbox.2 || y < e.bbox.1 || y > e.bbox.3 {
                    continue;
                }
                let c = e.coverage(x, y);
                if c > 0.0 {
                    r += c * (e.refl - r);
                }
            }
            if let Some(a) = acc.get_mut(j * w + i) {
                *a += weight * r;
            }
        }
    }
}

/// The structure placed in the image for camera `cam`, in painter's order.
fn place(p: &SynthParams, elems: &[Element], cam: &Cam) -> Vec<Placed> {
    let map = Map::of(cam, p.width as f64, p.height as f64);
    elems
        .iter()
        .map(|e| {
            let (cx, cy) = map.apply(e.cx, e.cy);
            let fade = libm::exp(-1.1 * e.depth) * libm::exp(-0.8 * (1.0 / cam.zoom - 1.0));
            Placed::new(
                cx,
                cy,
                e.angle + cam.roll,
                e.half_len * cam.zoom,
                e.half_wid * cam.zoom,
                BED + e.delta * p.contrast * fade,
            )
        })
        .collect()
}

const DR_LOW: f64 = 40.0;
const DR_GAIN: f64 = 255.0 * 0.32;

/// The clean (noise-, snow- and fish-free) gray value at (x, y) of a frame, for truth.
struct CleanFrame<'a> {
    p: &'a SynthParams,
    tex: &'a Texture,
    inv: Map,
    placed: Vec<Placed>,
    light: &'a Lighting,
    gain: f64,
}

impl CleanFrame<'_> {
    fn refl(&self, x: f64, y: f64) -> f64 {
        let (sx, sy) = self.inv.apply(x, y);
        let scale = 40.0 * self.p.width as f64 / 340.0;
        let mut r = BED + 0.04 * self.tex.at(sx, sy, scale);
        for e in &self.placed {
            let c = e.coverage(x, y);
            if c > 0.0 {
                r += c * (e.refl - r);
            }
        }
        r
    }
    /// Lighting by bilinear interpolation of the per-pixel tables.
    fn light(&self, x: f64, y: f64) -> (f64, f64) {
        let (w, h) = (self.p.width, self.p.height);
        let xi = x.clamp(0.0, (w - 1) as f64);
        let yi = y.clamp(0.0, (h - 1) as f64);
        let (i, j) = (libm::floor(xi) as usize, libm::floor(yi) as usize);
        let (i1, j1) = ((i + 1).min(w - 1), (j + 1).min(h - 1));
        let (fx, fy) = (xi - i as f64, yi - j as f64);
        let bil = |t: &[f64]| {
            let g = |a: usize, b: usize| t.get(b * w + a).copied().unwrap_or(0.0);
            let top = g(i, j) + fx * (g(i1, j) - g(i, j));
            let bot = g(i, j1) + fx * (g(i1, j1) - g(i, j1));
            top + fy * (bot - top)
        };
        (bil(&self.light.vignette), bil(&self.light.beam))
    }
    fn gray(&self, x: f64, y: f64) -> f64 {
        let (v, b) = self.light(x, y);
        (DR_LOW + DR_GAIN * self.gain * (v * self.refl(x, y) + b)).clamp(0.0, 255.0)
    }
}

/// Truth edges stay this far (pixels) from the frame border: nearer, neither an
/// annotator nor a σ = 3 edge detector can see them.
const MARGIN: f64 = 3.0;

/// Visible truth lines of a clean frame: (line, edge id).
fn truth_lines(cf: &CleanFrame<'_>) -> Vec<(Line, u64)> {
    let p = cf.p;
    let (w, h) = (p.width as f64, p.height as f64);
    let mut out = Vec::new();
    for (ei, e) in cf.placed.iter().enumerate() {
        let nearer = cf.placed.get(ei + 1..).unwrap_or(&[]);
        let sign = if e.refl >= cf.refl_bed_level() {
            1.0
        } else {
            -1.0
        };
        for (si, (a, b, n)) in e.sides().iter().enumerate() {
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let len = libm::sqrt(dx * dx + dy * dy);
            if len < p.min_length {
                continue;
            }
            let steps = (len / 0.5).ceil() as usize;
            let mut runs: Vec<(f64, f64)> = Vec::new();
            let mut cur: Option<(f64, f64)> = None;
            for s in 0..=steps {
                let t = (s as f64 * 0.5).min(len);
                let (x, y) = (a.0 + dx * t / len, a.1 + dy * t / len);
                let inside =
                    x >= MARGIN && y >= MARGIN && x <= w - 1.0 - MARGIN && y <= h - 1.0 - MARGIN;
                let (pi, po) = (
                    (x - 1.5 * n.0, y - 1.5 * n.1),
                    (x + 1.5 * n.0, y + 1.5 * n.1),
                );
                // the side itself wholly under a nearer element (past its edge's ramp):
                // occluded, whatever step the nearer element's own edge makes beside it
                let hidden = || nearer.iter().any(|o| o.coverage(x, y) >= 1.0);
                let vis = inside && !hidden() && {
                    let gi = cf.gray(pi.0, pi.1);
                    let go = cf.gray(po.0, po.1);
                    sign * (gi - go) >= p.min_step
                };
                if vis {
                    cur = Some(match cur {
                        Some((s0, e0)) if t - e0 <= 3.0 => (s0, t),
                        Some(run) => {
                            runs.push(run);
                            (t, t)
                        }
                        None => (t, t),
                    });
                }
            }
            runs.extend(cur);
            for (t0, t1) in runs {
                if t1 - t0 < p.min_length {
                    continue;
                }
                let p0 = (a.0 + dx * t0 / len, a.1 + dy * t0 / len);
                let p1 = (a.0 + dx * t1 / len, a.1 + dy * t1 / len);
                // bright side: inside (−n) for a bright element, outside for a dark one
                let bright = (-sign * n.0, -sign * n.1);
                let (ldx, ldy) = (p1.0 - p0.0, p1.1 - p0.1);
                // geometry convention: bright-side normal (−dy, dx) of p1→p2
                let line = if -ldy * bright.0 + ldx * bright.1 >= 0.0 {
                    Line::new(p0.0 as f32, p0.1 as f32, p1.0 as f32, p1.1 as f32)
                } else {
                    Line::new(p1.0 as f32, p1.1 as f32, p0.0 as f32, p0.1 as f32)
                };
                // a run of exactly min_length may round below it in f32
                if line.length() >= p.min_length as f32 {
                    out.push((line, (4 * ei + si) as u64));
                }
            }
        }
    }
    out
}

impl CleanFrame<'_> {
    fn refl_bed_level(&self) -> f64 {
        BED
    }
}

/// Converts a linear image to gray with the sensor model.
fn to_gray(lin: &[f64], gain: f64, p: &SynthParams, rng: &mut Rng) -> Vec<u8> {
    lin.iter()
        .map(|&v| {
            let g = DR_LOW + DR_GAIN * gain * v + p.noise * rng.normal_fast();
            libm::round(g).clamp(0.0, 255.0) as u8
        })
        .collect()
}

/// Generates a whole clip in memory.
pub fn generate(p: &SynthParams) -> Result<Clip, String> {
    p.validate()?;
    let (w, h) = (p.width, p.height);
    let npx = w * h;
    let mut rl = Rng::new(p.seed, STREAM_LAYOUT);
    let elems = layout(p, &mut rl);
    let tex = Texture::new(&mut Rng::new(p.seed, STREAM_TEXTURE));
    let cams = camera_path(p, &mut Rng::new(p.seed, STREAM_CAMERA), p.frames);
    let light = Lighting::new(p);
    let mut rs = Rng::new(p.seed, STREAM_SNOW);
    let mut rn = Rng::new(p.seed, STREAM_NOISE);
    let mut rf = Rng::new(p.seed, STREAM_FISH);
    let mut snow = Snow::new(p, &mut rs);
    let mut fish: Option<Fish> = None;
    let mut frames = Vec::with_capacity(p.frames);
    let mut truth = Vec::new();
    let mut motion = Vec::with_capacity(p.frames);
    let mut gains = Vec::with_capacity(p.frames);
    let mut gain = 1.0f64;
    let mut mean_ref: Option<f64> = None;
    let maps: Vec<Map> = cams
        .iter()
        .map(|c| Map::of(c, w as f64, h as f64))
        .collect();
    let mut refl = vec![0.0f64; npx];
    let mut lin = vec![0.0f64; npx];
    for k in 0..p.frames {
        let (cam, map) = (cams[k], maps[k]);
        let prev_map = if k > 0 { maps[k - 1] } else { map };
        let m = map.compose(&prev_map.inverse());
        motion.push((k > 0).then(|| m.to_affine()));
        // 1–2: reflectance with motion blur over ±¼ frame when the scene moves fast
        let disp = motion_extent(&m, w as f64, h as f64);
        let nsub = ((disp / 1.5).ceil() as usize).clamp(1, 5);
        refl.iter_mut().for_each(|v| *v = 0.0);
        if nsub == 1 {
            render_scene(&mut refl, 1.0, p, &tex, &elems, &cam);
        } else {
            let prev = if k > 0 { cams[k - 1] } else { cam };
            let next = cams[k + 1];
            for s in 0..nsub {
                let t = -0.25 + 0.5 * (s as f64 + 0.5) / nsub as f64;
                let c = if t < 0.0 {
                    lerp_cam(&cam, &prev, -t)
                } else {
                    lerp_cam(&cam, &next, t)
                };
                render_scene(&mut refl, 1.0 / nsub as f64, p, &tex, &elems, &c);
            }
        }
        let teth = tether_at(p, k);
        if let Some(t) = &teth {
            for j in 0..h {
                for i in 0..w {
                    let c = t.coverage(i as f64, j as f64);
                    if c > 0.0 {
                        if let Some(r) = refl.get_mut(j * w + i) {
                            *r += c * (t.refl - *r);
                        }
                    }
                }
            }
        }
        if fish.is_none() {
            fish = Fish::maybe_spawn(p, &mut rf);
        }
        if let Some(f) = &mut fish {
            f.draw(&mut refl, w, h);
            f.x += f.vx;
            f.y += f.vy;
            if f.x < -3.0 * f.a || f.x > w as f64 + 3.0 * f.a {
                fish = None;
            }
        }
        // 3: lighting
        for ((l, r), (v, b)) in lin
            .iter_mut()
            .zip(&refl)
            .zip(light.vignette.iter().zip(&light.beam))
        {
            *l = v * r + b;
        }
        // 4: snow
        if k > 0 {
            snow.advance(p, &mut rs, &m);
        }
        snow.draw(&mut lin, w, h, &light);
        // auto-gain on the frame's mean (the reference is the first frame's)
        let mean = lin.iter().sum::<f64>() / npx as f64;
        let mref = *mean_ref.get_or_insert(mean);
        if p.tether {
            let target = mref / mean.max(1e-9);
            gain += 0.25 * (target - gain);
        }
        gains.push(gain);
        // 5: sensor
        frames.push(to_gray(&lin, gain, p, &mut rn));
        if k % p.truth_every == 0 {
            let mut placed = place(p, &elems, &cam);
            placed.extend(teth);
            let cf = CleanFrame {
                p,
                tex: &tex,
                inv: map.inverse(),
                placed,
                light: &light,
                gain,
            };
            truth.push((k as u64, truth_lines(&cf)));
        }
    }
    // background: water column, same lighting and sensor, own snow
    let mut rbs = Rng::new(p.seed, STREAM_BG_SNOW);
    let mut rbn = Rng::new(p.seed, STREAM_BG_NOISE);
    let mut bsnow = Snow::new(p, &mut rbs);
    let still = Map::of(
        &Cam {
            cx: 0.0,
            cy: 0.0,
            roll: 0.0,
            zoom: 1.0,
        },
        w as f64,
        h as f64,
    );
    let mut background = Vec::with_capacity(p.background_frames);
    for k in 0..p.background_frames {
        if k > 0 {
            bsnow.advance(p, &mut rbs, &still);
        }
        for ((l, v), b) in lin.iter_mut().zip(&light.vignette).zip(&light.beam) {
            *l = v * BED + b;
        }
        bsnow.draw(&mut lin, w, h, &light);
        background.push(to_gray(&lin, 1.0, p, &mut rbn));
    }
    Ok(Clip {
        width: w,
        height: h,
        frames,
        background,
        truth,
        motion,
        gain: gains,
        params: p.clone(),
    })
}

/// Largest displacement of the frame's corners under `m`.
fn motion_extent(m: &Map, w: f64, h: f64) -> f64 {
    [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]
        .iter()
        .map(|&(x, y)| {
            let (a, b) = m.apply(x, y);
            libm::sqrt((a - x).powi(2) + (b - y).powi(2))
        })
        .fold(0.0, f64::max)
}

// ---------------------------------------------------------------------------------
// Files

/// The Y4M stream header for mono frames.
pub fn y4m_header(w: usize, h: usize) -> String {
    format!("YUV4MPEG2 W{w} H{h} F30:1 Ip A1:1 Cmono\n")
}

/// `truth.csv` text: `frame,x1,y1,x2,y2,edge_id`, an empty row for a frame without
/// visible edges.
pub fn truth_csv(clip: &Clip) -> String {
    let mut s = String::from("frame,x1,y1,x2,y2,edge_id\n");
    for (f, lines) in &clip.truth {
        if lines.is_empty() {
            s.push_str(&format!("{f},,,,,\n"));
        }
        for (l, id) in lines {
            s.push_str(&format!(
                "{f},{:.2},{:.2},{:.2},{:.2},{id}\n",
                l.x1, l.y1, l.x2, l.y2
            ));
        }
    }
    s
}

/// `motion_truth.csv` text in the `motion.csv` format.
pub fn motion_csv(clip: &Clip) -> String {
    let mut s = String::from(snowline_core::report::MOTION_HEADER);
    s.push('\n');
    for (k, m) in clip.motion.iter().enumerate() {
        let (a, v) = match m {
            Some(a) => (*a, 1),
            None => (Affine::IDENTITY, 0),
        };
        s.push_str(&format!(
            "{k},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{v}\n",
            a.a11, a.a12, a.a21, a.a22, a.tx, a.ty
        ));
    }
    s
}

fn write_pngs(dir: &Path, frames: &[Vec<u8>], w: usize, h: usize) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("creating {}: {e}", dir.display()))?;
    for (k, f) in frames.iter().enumerate() {
        let path = dir.join(format!("{k:06}.png"));
        image::save_buffer(&path, f, w as u32, h as u32, image::ExtendedColorType::L8)
            .map_err(|e| format!("writing {}: {e}", path.display()))?;
    }
    Ok(())
}

fn write_y4m(path: &Path, frames: &[Vec<u8>], w: usize, h: usize) -> Result<(), String> {
    let err = |e: std::io::Error| format!("writing {}: {e}", path.display());
    let f = std::fs::File::create(path).map_err(err)?;
    let mut f = std::io::BufWriter::new(f);
    f.write_all(y4m_header(w, h).as_bytes()).map_err(err)?;
    for fr in frames {
        f.write_all(b"FRAME\n").map_err(err)?;
        f.write_all(fr).map_err(err)?;
    }
    f.flush().map_err(err)
}

/// What to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriteOptions {
    /// PNG frame folders.
    pub png: bool,
    /// `.y4m` clips.
    pub y4m: bool,
}

/// Writes a clip into `dir`: `frames/`, `background/`, `clip.y4m`, `background.y4m`,
/// `truth.csv`, `motion_truth.csv`, `synth.json` (the parameters).
pub fn write_clip(clip: &Clip, dir: &Path, opts: WriteOptions) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("creating {}: {e}", dir.display()))?;
    let (w, h) = (clip.width, clip.height);
    if opts.png {
        write_pngs(&dir.join("frames"), &clip.frames, w, h)?;
        write_pngs(&dir.join("background"), &clip.background, w, h)?;
    }
    if opts.y4m {
        write_y4m(&dir.join("clip.y4m"), &clip.frames, w, h)?;
        write_y4m(&dir.join("background.y4m"), &clip.background, w, h)?;
    }
    let put = |name: &str, text: String| {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| format!("writing {}: {e}", p.display()))
    };
    put("truth.csv", truth_csv(clip))?;
    put("motion_truth.csv", motion_csv(clip))?;
    put(
        "synth.json",
        serde_json::to_string_pretty(&clip.params).map_err(|e| e.to_string())? + "\n",
    )?;
    Ok(())
}

// ---------------------------------------------------------------------------------
// Command line

/// Arguments of `snowline synth`.
#[derive(Debug, clap::Args)]
pub struct SynthArgs {
    /// Scenario (defaults of every knob).
    #[arg(long, value_enum, default_value = "inspection")]
    pub scenario: ScenarioName,
    /// Frames of the main clip.
    #[arg(long, default_value_t = 300)]
    pub frames: usize,
    /// Frames of the background clip.
    #[arg(long, default_value_t = 90)]
    pub background_frames: usize,
    /// Seed of every random stream.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Frame size WxH.
    #[arg(long, default_value = "340x185", value_parser = parse_size)]
    pub size: (usize, usize),
    /// Snow density multiplier (1 = the scenario's).
    #[arg(long)]
    pub snow: Option<f64>,
    /// Camera speed multiplier (1 = the scenario's).
    #[arg(long)]
    pub speed: Option<f64>,
    /// Target contrast multiplier (1 = the scenario's).
    #[arg(long)]
    pub contrast: Option<f64>,
    /// Sensor noise σ in gray levels (replaces the scenario's).
    #[arg(long)]
    pub noise: Option<f64>,
    /// Fish per 100 frames (replaces the scenario's).
    #[arg(long)]
    pub fish: Option<f64>,
    /// Minimum visible step of a truth edge, gray levels.
    #[arg(long)]
    pub min_step: Option<f64>,
    /// Annotate every N frames.
    #[arg(long, default_value_t = 10)]
    pub truth_every: usize,
    /// Skip the .y4m files.
    #[arg(long)]
    pub no_y4m: bool,
    /// Skip the PNG folders.
    #[arg(long)]
    pub no_png: bool,
}

fn parse_size(s: &str) -> Result<(usize, usize), String> {
    let (a, b) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}` is not WxH"))?;
    let w = a
        .trim()
        .parse()
        .map_err(|_| format!("`{a}` is not a width"))?;
    let h = b
        .trim()
        .parse()
        .map_err(|_| format!("`{b}` is not a height"))?;
    Ok((w, h))
}

impl SynthArgs {
    /// The generator parameters these arguments ask for.
    pub fn params(&self) -> SynthParams {
        let mut p = SynthParams::scenario(self.scenario);
        p.frames = self.frames;
        p.background_frames = self.background_frames;
        p.seed = self.seed;
        (p.width, p.height) = self.size;
        if let Some(v) = self.snow {
            p.snow_density *= v;
        }
        if let Some(v) = self.speed {
            p.speed *= v;
        }
        if let Some(v) = self.contrast {
            p.contrast *= v;
        }
        if let Some(v) = self.noise {
            p.noise = v;
        }
        if let Some(v) = self.fish {
            p.fish_rate = v;
        }
        if let Some(v) = self.min_step {
            p.min_step = v;
        }
        p.truth_every = self.truth_every;
        p
    }
}

/// Runs `snowline synth`.
pub fn main(args: SynthArgs) -> CliResult {
    let p = args.params();
    let clip = generate(&p).map_err(CliError)?;
    write_clip(
        &clip,
        &args.out,
        WriteOptions {
            png: !args.no_png,
            y4m: !args.no_y4m,
        },
    )
    .map_err(CliError)?;
    let nt: usize = clip.truth.iter().map(|t| t.1.len()).sum();
    eprintln!(
        "snowline synth: {} `{}` frames ({}x{}), {} background frames, {} truth lines on {} annotated frames → {}",
        clip.frames.len(),
        p.scenario,
        p.width,
        p.height,
        clip.background.len(),
        nt,
        clip.truth.len(),
        args.out.display()
    );
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(name: ScenarioName, frames: usize, seed: u64) -> SynthParams {
        SynthParams {
            frames,
            background_frames: 5,
            seed,
            ..SynthParams::scenario(name)
        }
    }

    #[test]
    fn same_seed_gives_identical_bytes_and_other_seed_differs() {
        let p = small(ScenarioName::Inspection, 12, 7);
        let a = generate(&p).unwrap();
        let b = generate(&p).unwrap();
        assert_eq!(a.frames, b.frames);
        assert_eq!(a.background, b.background);
        assert_eq!(truth_csv(&a), truth_csv(&b));
        assert_eq!(motion_csv(&a), motion_csv(&b));
        let c = generate(&small(ScenarioName::Inspection, 12, 8)).unwrap();
        assert_ne!(a.frames, c.frames);
    }

    /// Mean of the frame's pixels within `r` px of (x, y).
    fn sample(f: &[u8], w: usize, h: usize, x: f32, y: f32) -> f32 {
        let (xi, yi) = (x.round_ties_even() as i64, y.round_ties_even() as i64);
        let mut s = 0.0f32;
        let mut n = 0.0f32;
        for dj in -1..=1i64 {
            for di in -1..=1i64 {
                let (i, j) = (xi + di, yi + dj);
                if i >= 0 && j >= 0 && (i as usize) < w && (j as usize) < h {
                    s += f[j as usize * w + i as usize] as f32;
                    n += 1.0;
                }
            }
        }
        s / n.max(1.0)
    }

    #[test]
    fn truth_edges_sit_on_intensity_steps_with_bright_side_on_the_right() {
        // no snow, fish or noise: the rendered image itself must show each step
        let p = SynthParams {
            snow_density: 0.0,
            fish_rate: 0.0,
            noise: 0.0,
            ..small(ScenarioName::Inspection, 31, 3)
        };
        let clip = generate(&p).unwrap();
        let (w, h) = (clip.width, clip.height);
        let mut checked = 0;
        for (f, lines) in &clip.truth {
            let img = &clip.frames[*f as usize];
            for (l, _) in lines {
                let len = l.length();
                assert!(len >= 10.0, "short truth line {l:?}");
                let (dx, dy) = ((l.x2 - l.x1) / len, (l.y2 - l.y1) / len);
                let (nx, ny) = (-dy, dx); // bright-side normal
                                          // sample across the edge at several points along it; find the step
                let mut steps = 0;
                let mut tried = 0;
                for t in [0.2f32, 0.35, 0.5, 0.65, 0.8] {
                    let (cx, cy) = (l.x1 + t * (l.x2 - l.x1), l.y1 + t * (l.y2 - l.y1));
                    let pts: Vec<(f32, f32)> = (-4..=4)
                        .map(|o| (cx + o as f32 * nx, cy + o as f32 * ny))
                        .collect();
                    let inside = |&(x, y): &(f32, f32)| {
                        x >= 1.0 && y >= 1.0 && x <= w as f32 - 2.0 && y <= h as f32 - 2.0
                    };
                    if !pts.iter().all(inside) {
                        continue;
                    }
                    tried += 1;
                    let profile: Vec<f32> =
                        pts.iter().map(|&(x, y)| sample(img, w, h, x, y)).collect();
                    // a rise along +n (towards the bright side) right at the line: the
                    // step across ±1 px around offsets −1, 0 or +1
                    let rise = (3..=5)
                        .map(|k| profile[k + 1] - profile[k - 1])
                        .fold(f32::MIN, f32::max);
                    if rise >= 2.0 {
                        steps += 1;
                    }
                }
                if tried == 0 {
                    continue;
                }
                assert!(
                    2 * steps >= tried,
                    "no step at truth line {l:?} (frame {f}): {steps} of {tried}"
                );
                checked += 1;
            }
        }
        assert!(checked > 20, "only {checked} truth lines checked");
    }

    #[test]
    fn a_side_under_a_nearer_element_is_not_truth_even_beside_its_edge() {
        // a dark cable (half width 2.8) whose lower side runs 1.9 px inside a nearer
        // bright bar for x in 90..250: there the only step is the bar's own top edge
        // (cable dark above, bar bright below, the cable's sign), so the step test
        // alone took the hidden side for a visible one, a second truth line 1.9 px
        // from the bar's
        let p = small(ScenarioName::Inspection, 1, 0);
        let tex = Texture::new(&mut Rng::new(0, STREAM_TEXTURE));
        let light = Lighting::new(&p);
        let cam = Cam {
            cx: 0.0,
            cy: 0.0,
            roll: 0.0,
            zoom: 1.0,
        };
        let cable = Placed::new(170.0, 90.0, 0.0, 100.0, 2.8, BED - 0.22);
        let bar = Placed::new(170.0, 90.0 + 2.8 - 1.9 + 6.0, 0.0, 80.0, 6.0, BED + 0.33);
        let cf = CleanFrame {
            p: &p,
            tex: &tex,
            inv: Map::of(&cam, 340.0, 185.0).inverse(),
            placed: vec![cable, bar],
            light: &light,
            gain: 1.0,
        };
        let lines = truth_lines(&cf);
        let of =
            |id: u64| -> Vec<Line> { lines.iter().filter(|l| l.1 == id).map(|l| l.0).collect() };
        let (lower, upper, bar_top) = (of(0), of(1), of(5));
        // the cable's lower side: only its two pieces left and right of the bar
        assert_eq!(lower.len(), 2, "{lower:?}");
        for l in &lower {
            let (a, b) = (l.x1.min(l.x2), l.x1.max(l.x2));
            assert!(b <= 92.0 || a >= 248.0, "hidden piece {l:?}");
            assert!((l.y1 - 92.8).abs() < 0.01 && (l.y2 - 92.8).abs() < 0.01);
        }
        // the cable's upper side and the bar's top edge both run the bar's length
        assert!(
            upper.iter().any(|l| (l.x1 - l.x2).abs() > 190.0),
            "{upper:?}"
        );
        assert!(bar_top.len() == 1 && (bar_top[0].x1 - bar_top[0].x2).abs() > 155.0);
        assert!((bar_top[0].y1 - 90.9).abs() < 0.01, "{bar_top:?}");
    }

    #[test]
    fn truth_is_every_tenth_frame_with_empty_rows_for_empty_scenario() {
        let clip = generate(&small(ScenarioName::Empty, 25, 1)).unwrap();
        let frames: Vec<u64> = clip.truth.iter().map(|t| t.0).collect();
        assert_eq!(frames, vec![0, 10, 20]);
        assert!(clip.truth.iter().all(|t| t.1.is_empty()));
        let csv = truth_csv(&clip);
        assert_eq!(csv, "frame,x1,y1,x2,y2,edge_id\n0,,,,,\n10,,,,,\n20,,,,,\n");
        // and eval reads it as three annotated frames without lines
        let t = crate::eval::parse_truth(&csv, Path::new("truth.csv")).unwrap();
        assert_eq!(t.frames.len(), 3);
        assert_eq!(t.lines(), 0);
    }

    #[test]
    fn truth_lines_are_inside_the_frame_and_long_enough() {
        let clip = generate(&small(ScenarioName::FastMotion, 41, 5)).unwrap();
        let (w, h) = (clip.width as f32, clip.height as f32);
        let mut n = 0;
        for (_, lines) in &clip.truth {
            for (l, _) in lines {
                for (x, y) in [(l.x1, l.y1), (l.x2, l.y2)] {
                    assert!((0.0..w).contains(&x) && (0.0..h).contains(&y), "{l:?}");
                }
                assert!(l.length() >= 10.0);
                n += 1;
            }
        }
        assert!(n > 10);
    }

    #[test]
    fn motion_truth_maps_structure_between_frames() {
        let p = small(ScenarioName::FastMotion, 20, 2);
        let cams = camera_path(&p, &mut Rng::new(p.seed, STREAM_CAMERA), p.frames);
        let clip = generate(&p).unwrap();
        assert!(clip.motion[0].is_none());
        for k in 1..p.frames {
            let a = Map::of(&cams[k - 1], 340.0, 185.0);
            let b = Map::of(&cams[k], 340.0, 185.0);
            let m = clip.motion[k].unwrap();
            // a scene point seen at q in frame k−1 is at m(q) in frame k
            let (qx, qy) = a.apply(12.0, -30.0);
            let (rx, ry) = b.apply(12.0, -30.0);
            let (mx, my) = m.apply(qx as f32, qy as f32);
            assert!((mx - rx as f32).abs() < 1e-2 && (my - ry as f32).abs() < 1e-2);
        }
    }

    fn mean_speed(clip: &Clip) -> f32 {
        let ms: Vec<f32> = clip
            .motion
            .iter()
            .flatten()
            .map(|m| m.mean_endpoint_error(&Affine::IDENTITY, 340.0, 185.0))
            .collect();
        ms.iter().sum::<f32>() / ms.len() as f32
    }

    #[test]
    fn speed_knob_scales_camera_motion() {
        let slow = generate(&small(ScenarioName::Inspection, 60, 4)).unwrap();
        let fast = generate(&SynthParams {
            speed: 3.0,
            ..small(ScenarioName::Inspection, 60, 4)
        })
        .unwrap();
        let (a, b) = (mean_speed(&slow), mean_speed(&fast));
        assert!(b > 2.0 * a, "speed 1: {a} px/frame, speed 3: {b}");
    }

    /// Fraction of pixels brighter than the background frame's same pixel by `d`.
    fn bright_fraction(clip: &Clip, d: i32) -> f32 {
        let bg = &clip.background[0];
        let f = &clip.frames[0];
        let n = f
            .iter()
            .zip(bg)
            .filter(|(a, b)| **a as i32 - **b as i32 > d)
            .count();
        n as f32 / f.len() as f32
    }

    #[test]
    fn snow_knob_adds_bright_particles() {
        let p = SynthParams {
            noise: 0.0,
            ..small(ScenarioName::Empty, 1, 9)
        };
        let few = generate(&p).unwrap();
        let many = generate(&SynthParams {
            snow_density: p.snow_density * 5.0,
            ..p.clone()
        })
        .unwrap();
        let (a, b) = (bright_fraction(&few, 12), bright_fraction(&many, 12));
        assert!(b > 2.5 * a && a > 0.0, "snow 1: {a}, snow 5: {b}");
    }

    #[test]
    fn contrast_knob_scales_edge_steps_and_truth() {
        let base = SynthParams {
            snow_density: 0.0,
            fish_rate: 0.0,
            noise: 0.0,
            ..small(ScenarioName::Inspection, 1, 6)
        };
        let hi = generate(&base).unwrap();
        let lo = generate(&SynthParams {
            contrast: 0.3,
            ..base.clone()
        })
        .unwrap();
        // same geometry, smaller intensity spread against the background frame
        let spread = |c: &Clip| {
            c.frames[0]
                .iter()
                .zip(&c.background[0])
                .map(|(a, b)| (*a as f32 - *b as f32).abs())
                .sum::<f32>()
        };
        assert!(spread(&lo) < 0.6 * spread(&hi));
        let len = |c: &Clip| c.truth[0].1.iter().map(|t| t.0.length()).sum::<f32>();
        assert!(len(&lo) < len(&hi), "{} vs {}", len(&lo), len(&hi));
    }

    #[test]
    fn tether_darkens_the_scene_through_auto_gain() {
        let clip = generate(&small(ScenarioName::Tether, 60, 1)).unwrap();
        let min_gain = clip.gain.iter().cloned().fold(f64::MAX, f64::min);
        assert!(clip.gain[0] == 1.0 && min_gain < 0.9, "min gain {min_gain}");
        let none = generate(&small(ScenarioName::Inspection, 60, 1)).unwrap();
        assert!(none.gain.iter().all(|g| *g == 1.0));
    }

    #[test]
    fn demo_fixture_has_the_layout_demo_reads_and_matches_the_generator() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/demo");
        let count = |d: &str| {
            std::fs::read_dir(dir.join(d))
                .unwrap()
                .filter(|e| {
                    e.as_ref()
                        .unwrap()
                        .path()
                        .extension()
                        .is_some_and(|x| x == "png")
                })
                .count()
        };
        assert_eq!(count("frames"), 200);
        assert_eq!(count("background"), 60);
        let truth = crate::eval::read_truth(&dir.join("truth.csv")).unwrap();
        assert_eq!(truth.frames.len(), 20);
        let motion = std::fs::read_to_string(dir.join("motion_truth.csv")).unwrap();
        assert_eq!(motion.lines().count(), 201);
        // the committed frames are what the README's command makes (first frames only,
        // to keep the test short: the streams are sequential, so a prefix must match)
        let p = SynthParams {
            frames: 11,
            background_frames: 2,
            seed: 1,
            ..SynthParams::scenario(ScenarioName::Inspection)
        };
        let clip = generate(&p).unwrap();
        for k in [0usize, 10] {
            let img = image::open(dir.join(format!("frames/{k:06}.png")))
                .unwrap()
                .to_luma8();
            assert!(
                img.as_raw() == &clip.frames[k],
                "frame {k} differs: regenerate fixtures/demo"
            );
        }
        let img = image::open(dir.join("background/000001.png"))
            .unwrap()
            .to_luma8();
        assert!(img.as_raw() == &clip.background[1]);
        let mine = truth_csv(&clip);
        let head: Vec<&str> = mine.lines().take(5).collect();
        let committed = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
        assert_eq!(head, committed.lines().take(5).collect::<Vec<_>>());
    }

    #[test]
    fn y4m_header_says_mono() {
        assert_eq!(
            y4m_header(340, 185),
            "YUV4MPEG2 W340 H185 F30:1 Ip A1:1 Cmono\n"
        );
    }

    #[test]
    fn bad_sizes_and_knobs_are_errors() {
        let mut p = small(ScenarioName::Inspection, 1, 0);
        p.width = 4;
        assert!(generate(&p).is_err());
        let mut p = small(ScenarioName::Inspection, 1, 0);
        p.contrast = f64::NAN;
        assert!(generate(&p).is_err());
        assert!(parse_size("12").is_err());
        assert_eq!(parse_size("64x48"), Ok((64, 48)));
    }
}
