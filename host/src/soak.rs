//! `snowline soak`: a very long synthetic dive streamed through the whole pipeline,
//! watching memory, time per frame and the core's invariants.
//!
//! Frames are rendered on the fly (nothing is stored), cheaply: a seabed texture with
//! vignetting made once per episode, rotated bright bars (each a pair of opposite edges)
//! rasterised over their bounding boxes only, marine-snow specks, a noise table read at a
//! random offset, and a gain. The conditions cycle through eight *episodes* per
//! *window* (`--window` frames), the same mix in every window so windows are comparable:
//!
//! | episode | scene | what it exercises |
//! |---|---|---|
//! | calm | 2 bars, light snow, slow drift | ordinary tracking |
//! | snowstorm | 2 bars, heavy snow | many false candidates |
//! | lattice | 24 short bars (48 edges) | the tracker pool fills (`pool_full`, `replaced`) |
//! | empty | no bars, light snow | the pool empties |
//! | fast camera | 3 bars moving 3–6 px/frame and rotating | motion estimation, tracks exiting |
//! | low contrast | faint bars, more noise | weak edges near `gamma_detect` |
//! | auto-gain | gain ramps and jumps | a changing background |
//! | blackout | all-0 and all-255 frames between normal ones; a background learned at its start and forgotten at its end; `t` and the thresholds changed | blank frames, runtime tuning |
//!
//! Episode details (angles, speeds, positions, snow) are drawn from a seeded
//! xorshift per window, so every window differs. Every frame's output goes through
//! [`snowline_core::invariants::check`] (NaN, lines outside the frame, strengths out of
//! range, duplicate ids, inconsistent counters); a step that returns an error counts too.
//!
//! Per window it records wall time per frame (median, 99th percentile, max), CPU time of
//! the soaking thread per frame (from `/proc/thread-self/stat`, immune to other
//! processes on a shared machine), the resident set size (`VmRSS` of
//! `/proc/self/status`), the tracks per frame and how often the pool was full or empty.
//! The first window is the warm-up. The verdict (exit code 1 when it fails):
//! - no invariant violation and no step error;
//! - RSS at the end at most [`RSS_SLACK_KIB`] above RSS after the warm-up;
//! - CPU time per frame not drifting: the median over the last tenth of the windows within
//!   ±[`DRIFT_LIMIT`] of the median over the first tenth after the warm-up;
//! - the pool filled (a `pool_full` refusal or a `replaced` tracker) and later emptied
//!   (a frame with no track) at least once per window on average — checked only with at
//!   least two windows.
//!
//! The loop allocates nothing per frame (buffers and the window table are reserved
//! up front), so RSS can only grow if the core or the renderer leaked.

use std::io::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use snowline_core::ingest::Frame;
use snowline_core::invariants::{self, Bounds};
use snowline_core::pipeline::Pipeline;

use crate::cli::{CliError, CliResult};

/// Allowed RSS growth from the end of the warm-up to the end (KiB).
pub const RSS_SLACK_KIB: u64 = 256;
/// Allowed relative change of the CPU time per frame between the first and last windows.
pub const DRIFT_LIMIT: f64 = 0.25;
/// Episodes per window.
pub const EPISODES: usize = 8;

/// Arguments of `snowline soak`.
#[derive(Debug, clap::Args)]
pub struct SoakArgs {
    /// Frames to stream.
    #[arg(long, default_value_t = 1_000_000)]
    pub frames: u64,
    /// Frame size WxH (at most 384x288; the smallest preset that fits is used).
    #[arg(long, default_value = "340x185", value_parser = parse_size)]
    pub size: (usize, usize),
    /// Frames per window (one cycle of the eight episodes; a multiple of 8).
    #[arg(long, default_value_t = 10_000)]
    pub window: u64,
    /// Seed of the scenes and of the pipeline.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also write the figures as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Print only the final summary.
    #[arg(long)]
    pub quiet: bool,
}

fn parse_size(s: &str) -> Result<(usize, usize), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}` is not WxH (e.g. 340x185)"))?;
    let w: usize = w
        .trim()
        .parse()
        .map_err(|_| format!("bad width in `{s}`"))?;
    let h: usize = h
        .trim()
        .parse()
        .map_err(|_| format!("bad height in `{s}`"))?;
    Ok((w, h))
}

/// What to soak.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SoakConfig {
    /// Frames to stream.
    pub frames: u64,
    /// Frame width.
    pub width: usize,
    /// Frame height.
    pub height: usize,
    /// Frames per window (a multiple of [`EPISODES`]).
    pub window: u64,
    /// Seed.
    pub seed: u64,
}

/// One window's figures.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct WindowStats {
    /// Window index (0 = warm-up).
    pub index: u64,
    /// Frames in the window.
    pub frames: u64,
    /// Median wall time per frame (ms).
    pub median_ms: f64,
    /// 99th percentile wall time per frame (ms).
    pub p99_ms: f64,
    /// Slowest frame (ms).
    pub max_ms: f64,
    /// CPU time of the soaking thread per frame (ms).
    pub cpu_ms: f64,
    /// Resident set size at the window's end (KiB).
    pub rss_kib: u64,
    /// Mean tracks per frame.
    pub tracks_mean: f64,
    /// Most tracks on one frame.
    pub tracks_max: usize,
    /// Frames on which a detection found the pool full (dropped, or replacing a
    /// weaker tracker).
    pub pool_full_frames: u64,
    /// Trackers replaced by a stronger detection on a full pool.
    pub replaced: u64,
    /// Frames with no track.
    pub empty_frames: u64,
    /// Times the pool went from full to empty.
    pub fill_empty_cycles: u64,
    /// Frames with a valid motion estimate.
    pub motion_frames: u64,
    /// Invariant violations (frames).
    pub violations: u64,
    /// Steps that returned an error.
    pub errors: u64,
}

/// The soak's result.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SoakReport {
    /// Frames streamed.
    pub frames: u64,
    /// Frame size.
    pub width: usize,
    /// Frame size.
    pub height: usize,
    /// Preset used.
    pub preset: &'static str,
    /// Per-window figures.
    pub windows: Vec<WindowStats>,
    /// RSS after the warm-up window (KiB).
    pub rss_warm_kib: u64,
    /// RSS at the end (KiB).
    pub rss_end_kib: u64,
    /// Peak RSS (`VmHWM`, KiB).
    pub rss_peak_kib: u64,
    /// Median CPU ms/frame over the first tenth of the windows after warm-up.
    pub cpu_first_ms: f64,
    /// Median CPU ms/frame over the last tenth of the windows.
    pub cpu_last_ms: f64,
    /// Invariant violations in total.
    pub violations: u64,
    /// First violation's message.
    pub first_violation: Option<String>,
    /// Step errors in total.
    pub errors: u64,
    /// Full→empty pool cycles in total.
    pub fill_empty_cycles: u64,
    /// Whole run wall time (s).
    pub seconds: f64,
    /// The scale-dependent settings the soak ran with (see [`soak_params`]).
    pub floors: Floors,
}

/// The scale-dependent settings of a soak (detector floors and pool size).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Floors {
    /// Canny σ (px).
    pub sigma: f32,
    /// Fewest votes of a Hough peak.
    pub min_votes: u32,
    /// Shortest segment kept (px).
    pub min_length: f32,
    /// Largest gap bridged inside a segment (px).
    pub fill_gap: f32,
    /// Trackers the pool may hold (`track.pool_size`).
    pub pool_size: u32,
}

/// The pipeline's parameters for a soak at `w`x`h` seeded with `seed`: the defaults,
/// with the detector's lengths scaled with the frame when it is smaller than the
/// thesis's 340x185.
///
/// The defaults' floors (σ = 3, 20 votes, 20 px segments) are chosen for 340x185; in a
/// 64x48 frame they are a third of the frame, and the lattice episode's bars (8–14% of
/// the diagonal, as at 340x185) are never detected, so the tracker pool would never
/// fill. A smaller frame is treated as the same optics downscaled, as one would
/// configure it for a `--downscale`d video: σ, the vote and length floors and the gap
/// scale with the diagonal, down to σ = 1.5 px, 6 votes, 6 px and 4 px. So does the
/// tracker pool's runtime size (`track.pool_size`, at least 8): a frame a fifth as wide
/// holds a fifth as many distinguishable edges, and a 48-tracker pool could never fill
/// at 64x48. Every frame size runs the same code (the pool's full-pool and replacement
/// paths included); only these five values change.
pub fn soak_params(w: usize, h: usize, seed: u64) -> snowline_core::Params {
    let mut p = snowline_core::Params {
        seed,
        ..snowline_core::Params::DEFAULT
    };
    let diag = ((w * w + h * h) as f32).sqrt();
    let s = (diag / (340.0f32 * 340.0 + 185.0 * 185.0).sqrt()).min(1.0);
    if s < 1.0 {
        let d = snowline_core::Params::DEFAULT.detect;
        p.detect.canny.sigma = (d.canny.sigma * s).max(1.5);
        p.detect.hough.min_votes = ((d.hough.min_votes as f32 * s).round() as u32).max(6);
        p.detect.hough.min_length = (d.hough.min_length * s).max(6.0);
        p.detect.hough.fill_gap = (d.hough.fill_gap * s).max(4.0);
        let m = snowline_core::Params::DEFAULT.track.pool_size;
        p.track.pool_size = ((m as f32 * s).round() as u32).clamp(8, m);
    }
    p
}

impl Floors {
    fn of(p: &snowline_core::Params) -> Self {
        Floors {
            sigma: p.detect.canny.sigma,
            min_votes: p.detect.hough.min_votes,
            min_length: p.detect.hough.min_length,
            fill_gap: p.detect.hough.fill_gap,
            pool_size: p.track.pool_size,
        }
    }
}

impl SoakReport {
    /// RSS growth after warm-up (KiB, negative when it shrank).
    pub fn rss_growth_kib(&self) -> i64 {
        self.rss_end_kib as i64 - self.rss_warm_kib as i64
    }

    /// Relative change of CPU time per frame, last windows against the first.
    pub fn drift(&self) -> f64 {
        if self.cpu_first_ms > 0.0 {
            self.cpu_last_ms / self.cpu_first_ms - 1.0
        } else {
            0.0
        }
    }

    /// The reasons the soak failed (empty when it passed).
    pub fn failures(&self) -> Vec<String> {
        let mut f = Vec::new();
        if self.violations > 0 {
            f.push(format!(
                "{} invariant violations (first: {})",
                self.violations,
                self.first_violation.as_deref().unwrap_or("?")
            ));
        }
        if self.errors > 0 {
            f.push(format!("{} steps returned an error", self.errors));
        }
        if self.rss_growth_kib() > RSS_SLACK_KIB as i64 {
            f.push(format!(
                "RSS grew by {} KiB after warm-up (limit {RSS_SLACK_KIB})",
                self.rss_growth_kib()
            ));
        }
        // drift needs enough windows to compare and CPU times above the tick resolution
        if self.windows.len() >= 4 && self.cpu_first_ms > 0.0 && self.drift().abs() > DRIFT_LIMIT {
            f.push(format!(
                "CPU time per frame drifted by {:+.1}% (limit ±{:.0}%)",
                100.0 * self.drift(),
                100.0 * DRIFT_LIMIT
            ));
        }
        if self.windows.len() >= 2 && self.fill_empty_cycles < self.windows.len() as u64 / 2 {
            f.push(format!(
                "the pool filled and emptied only {} times in {} windows",
                self.fill_empty_cycles,
                self.windows.len()
            ));
        }
        f
    }
}

/// Resident set size and its peak (KiB) from `/proc/self/status`; zeros where that file
/// does not exist.
pub fn rss_kib() -> (u64, u64) {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        s.lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

/// CPU time (user + system) of the calling thread in seconds, from
/// `/proc/thread-self/stat` (clock ticks of 1/100 s); 0 where unavailable.
pub fn thread_cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/thread-self/stat").unwrap_or_default();
    // fields after the parenthesised command name: state is field 3, utime 14, stime 15
    let rest = s.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
    (tick(11) + tick(12)) as f64 / 100.0
}

/// A small xorshift generator for the scenes (not the core's random streams).
#[derive(Debug, Clone)]
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    fn next(&mut self) -> u64 {
        let mut s = self.0;
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        self.0 = s;
        s
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Bar {
    cx: f32,
    cy: f32,
    angle: f32,
    half_len: f32,
    half_width: f32,
    value: f32,
}

const MAX_BARS: usize = 24;
const NOISE_LEN: usize = 8192;

/// The scene of one episode, rendered frame by frame.
struct Scene {
    w: usize,
    h: usize,
    kind: usize,
    base: Vec<u8>,
    noise: Vec<i8>,
    bars: [Bar; MAX_BARS],
    n_bars: usize,
    vx: f32,
    vy: f32,
    omega: f32,
    snow: usize,
    gain: f32,
    rng: Rng,
}

impl Scene {
    fn new(w: usize, h: usize) -> Self {
        let mut rng = Rng::new(7);
        let noise = (0..NOISE_LEN).map(|_| (rng.below(9) as i8) - 4).collect();
        Scene {
            w,
            h,
            kind: 0,
            base: vec![0; w * h],
            noise,
            bars: [Bar::default(); MAX_BARS],
            n_bars: 0,
            vx: 0.0,
            vy: 0.0,
            omega: 0.0,
            snow: 0,
            gain: 1.0,
            rng,
        }
    }

    /// Starts episode `kind` (0..EPISODES) with details from `seed`.
    fn start(&mut self, kind: usize, seed: u64) {
        let (w, h) = (self.w as f32, self.h as f32);
        let mut r = Rng::new(seed);
        self.kind = kind;
        self.rng = Rng::new(seed ^ 0x5EED);
        // seabed: vignette, a light beam from the top, a gentle texture
        let level = r.range(15.0, 45.0);
        let beam_x = r.range(0.2, 0.8) * w;
        for y in 0..self.h {
            for x in 0..self.w {
                let dx = (x as f32 - w / 2.0) / (w / 2.0);
                let dy = (y as f32 - h / 2.0) / (h / 2.0);
                let vignette = 1.0 - 0.45 * (dx * dx + dy * dy);
                let beam = 25.0
                    * (-((x as f32 - beam_x) / (0.3 * w)).powi(2)).exp()
                    * (1.0 - y as f32 / h);
                let texture = (((x * 7 + y * 13) % 17) as f32) * 0.4;
                self.base[y * self.w + x] =
                    (level * vignette + beam + texture).clamp(0.0, 255.0) as u8;
            }
        }
        let (n_bars, len, contrast, snow, speed) = match kind {
            0 => (2, (0.3, 0.6), (40.0, 80.0), self.w * self.h / 2000, 0.3),
            1 => (2, (0.3, 0.6), (40.0, 80.0), self.w * self.h / 150, 0.3),
            2 => (24, (0.08, 0.14), (50.0, 90.0), self.w * self.h / 3000, 0.1),
            3 => (0, (0.0, 0.0), (0.0, 0.0), self.w * self.h / 1500, 0.3),
            4 => (3, (0.3, 0.7), (40.0, 80.0), self.w * self.h / 2000, 4.5),
            5 => (2, (0.3, 0.6), (6.0, 12.0), self.w * self.h / 2000, 0.3),
            6 => (2, (0.3, 0.6), (40.0, 80.0), self.w * self.h / 1000, 0.5),
            _ => (2, (0.3, 0.6), (40.0, 80.0), self.w * self.h / 2000, 0.3),
        };
        self.n_bars = n_bars;
        let diag = (w * w + h * h).sqrt();
        for b in self.bars.iter_mut().take(n_bars) {
            *b = Bar {
                cx: r.range(0.1, 0.9) * w,
                cy: r.range(0.1, 0.9) * h,
                angle: r.range(0.0, std::f32::consts::PI),
                half_len: 0.5 * r.range(len.0, len.1) * diag,
                half_width: r.range(2.0, 6.0),
                value: r.range(contrast.0, contrast.1),
            };
        }
        let heading = r.range(0.0, std::f32::consts::TAU);
        let sp = speed * r.range(0.7, 1.3);
        self.vx = sp * heading.cos();
        self.vy = sp * heading.sin();
        self.omega = if kind == 4 { r.range(-0.01, 0.01) } else { 0.0 };
        self.snow = snow;
        self.gain = 1.0;
    }

    /// Renders frame `k` of the episode into `buf` and moves the scene on.
    fn render(&mut self, k: u64, buf: &mut [u8]) {
        let (w, h) = (self.w, self.h);
        if self.kind == 7 && k % 97 < 6 {
            buf.fill(if k % 97 < 3 { 0 } else { 255 });
            return;
        }
        if self.kind == 6 {
            // auto-gain: a slow ramp with a jump every 150 frames
            let ramp = 0.75 + 0.5 * ((k % 300) as f32 / 300.0);
            self.gain = if (k / 150) % 2 == 0 { ramp } else { ramp * 1.3 };
        }
        buf.copy_from_slice(&self.base);
        // bars, with the camera's drift and rotation about the frame centre
        let (fw, fh) = (w as f32, h as f32);
        let (sr, cr) = self.omega.sin_cos();
        for b in self.bars.iter_mut().take(self.n_bars) {
            let (rx, ry) = (b.cx - fw / 2.0, b.cy - fh / 2.0);
            b.cx = fw / 2.0 + cr * rx - sr * ry + self.vx;
            b.cy = fh / 2.0 + sr * rx + cr * ry + self.vy;
            b.angle += self.omega;
            // wrap around a frame grown by the bar's length so targets come and go
            let m = b.half_len;
            b.cx = (b.cx + m).rem_euclid(fw + 2.0 * m) - m;
            b.cy = (b.cy + m).rem_euclid(fh + 2.0 * m) - m;
            let (s, c) = b.angle.sin_cos();
            let ext_x = (b.half_len * c).abs() + (b.half_width * s).abs() + 1.0;
            let ext_y = (b.half_len * s).abs() + (b.half_width * c).abs() + 1.0;
            let x0 = (b.cx - ext_x).max(0.0) as usize;
            let x1 = ((b.cx + ext_x).min(fw - 1.0)).max(0.0) as usize;
            let y0 = (b.cy - ext_y).max(0.0) as usize;
            let y1 = ((b.cy + ext_y).min(fh - 1.0)).max(0.0) as usize;
            for y in y0..=y1.min(h - 1) {
                let row = &mut buf[y * w..(y + 1) * w];
                let py = y as f32 - b.cy;
                for x in x0..=x1.min(w - 1) {
                    let px = x as f32 - b.cx;
                    let u = px * c + py * s;
                    let v = -px * s + py * c;
                    if u.abs() <= b.half_len && v.abs() <= b.half_width {
                        row[x] = (row[x] as f32 + b.value).min(255.0) as u8;
                    }
                }
            }
        }
        // noise from the table at a random offset, then gain
        let off = self.rng.below(NOISE_LEN);
        let gain = self.gain;
        for (i, p) in buf.iter_mut().enumerate() {
            let n = self.noise[(off + i) % NOISE_LEN] as f32;
            let v = (*p as f32 + n) * gain;
            *p = v.clamp(0.0, 255.0) as u8;
        }
        // marine snow: bright specks of 1–3 px
        for _ in 0..self.snow {
            let r = self.rng.next() as usize;
            let (x, y, sz) = (r % w, (r >> 20) % h, 1 + (r >> 40) % 3);
            let v = 180 + ((r >> 48) % 76) as u8;
            for j in y..(y + sz).min(h) {
                for i in x..(x + sz).min(w) {
                    buf[j * w + i] = buf[j * w + i].max(v);
                }
            }
        }
    }
}

fn median_of(v: &mut [f32]) -> (f64, f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    v.sort_unstable_by(f32::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64;
    (at(0.5), at(0.99), at(1.0))
}

fn median_f64(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_unstable_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs the soak on `p`; `progress` sees each window as it ends.
fn soak_on<
    const W: usize,
    const H: usize,
    const PIX: usize,
    const T: usize,
    const SCR: usize,
    const FC: usize,
>(
    p: &mut Pipeline<W, H, PIX, T, SCR, FC>,
    cfg: &SoakConfig,
    preset: &'static str,
    progress: &mut dyn FnMut(&WindowStats),
) -> SoakReport {
    let (w, h) = (cfg.width, cfg.height);
    let bounds = Bounds::new(W, H);
    let window = cfg.window.max(EPISODES as u64);
    let episode = window / EPISODES as u64;
    let n_windows = cfg.frames.div_ceil(window);
    let mut scene = Scene::new(w, h);
    let mut buf = vec![0u8; w * h];
    let mut times: Vec<f32> = Vec::with_capacity(window as usize);
    let mut windows: Vec<WindowStats> = Vec::with_capacity(n_windows as usize);
    let params = soak_params(w, h, cfg.seed);
    let mut report = SoakReport {
        frames: 0,
        width: w,
        height: h,
        preset,
        windows: Vec::new(),
        rss_warm_kib: 0,
        rss_end_kib: 0,
        rss_peak_kib: 0,
        cpu_first_ms: 0.0,
        cpu_last_ms: 0.0,
        violations: 0,
        first_violation: None,
        errors: 0,
        fill_empty_cycles: 0,
        seconds: 0.0,
        floors: Floors::of(&params),
    };
    if p.set_params(params).is_err() {
        report.errors += 1;
    }
    let t_max = T.min(5);
    let start = Instant::now();
    let mut seen_full = false;
    let mut k_total: u64 = 0;
    for wi in 0..n_windows {
        let mut st = WindowStats {
            index: wi,
            ..WindowStats::default()
        };
        times.clear();
        let cpu0 = thread_cpu_seconds();
        let mut tracks_sum = 0u64;
        for e in 0..EPISODES {
            if k_total >= cfg.frames {
                break;
            }
            let seed = episode_seed(cfg.seed, wi, e);
            scene.start(e, seed);
            // runtime tuning between episodes: the thesis's operator has live control
            let (gd, gt, t) = match e {
                5 => (0.015, 0.35, 1),
                7 => (0.03, 0.45, 3.min(t_max)),
                _ => (0.02, 0.4, 1),
            };
            let _ = p.set("detect", "gamma_detect", gd);
            let _ = p.set("track", "gamma_track", gt);
            let _ = p.set("median", "t", t as f64);
            if e == 7 {
                for _ in 0..10 {
                    buf.copy_from_slice(&scene.base);
                    if p.learn_background(&Frame::gray(&buf, w, h)).is_err() {
                        st.errors += 1;
                    }
                }
            }
            for k in 0..episode {
                if k_total >= cfg.frames {
                    break;
                }
                scene.render(k, &mut buf);
                let t0 = Instant::now();
                let r = p.step(&Frame::gray(&buf, w, h));
                let dt = t0.elapsed();
                match r {
                    Ok(out) => {
                        if let Err(v) = invariants::check(out, &bounds) {
                            st.violations += 1;
                            if report.first_violation.is_none() {
                                report.first_violation = Some(format!("frame {}: {v}", out.frame));
                            }
                        }
                        let n = out.tracks.len();
                        tracks_sum += n as u64;
                        st.tracks_max = st.tracks_max.max(n);
                        st.replaced += out.counters.track.replaced as u64;
                        if out.counters.track.pool_full > 0 || out.counters.track.replaced > 0 {
                            st.pool_full_frames += 1;
                            seen_full = true;
                        }
                        if n == 0 {
                            st.empty_frames += 1;
                            if seen_full {
                                st.fill_empty_cycles += 1;
                                seen_full = false;
                            }
                        }
                        if out.motion.valid {
                            st.motion_frames += 1;
                        }
                    }
                    Err(_) => st.errors += 1,
                }
                times.push(dt.as_secs_f32() * 1e3);
                k_total += 1;
            }
            if e == 7 {
                p.reset_background();
            }
        }
        st.frames = times.len() as u64;
        let cpu = thread_cpu_seconds() - cpu0;
        st.cpu_ms = if st.frames > 0 {
            1e3 * cpu / st.frames as f64
        } else {
            0.0
        };
        (st.median_ms, st.p99_ms, st.max_ms) = median_of(&mut times);
        st.tracks_mean = tracks_sum as f64 / st.frames.max(1) as f64;
        st.rss_kib = rss_kib().0;
        if wi == 0 {
            report.rss_warm_kib = st.rss_kib;
        }
        report.violations += st.violations;
        report.errors += st.errors;
        report.fill_empty_cycles += st.fill_empty_cycles;
        progress(&st);
        windows.push(st);
    }
    report.frames = k_total;
    report.seconds = start.elapsed().as_secs_f64();
    let (rss, peak) = rss_kib();
    report.rss_end_kib = rss;
    report.rss_peak_kib = peak;
    // drift: first and last tenth of the windows after the warm-up (full windows only)
    let full: Vec<&WindowStats> = windows
        .iter()
        .skip(1)
        .filter(|s| s.frames == window)
        .collect();
    let tenth = (full.len() / 10).max(1);
    report.cpu_first_ms = median_f64(full.iter().take(tenth).map(|s| s.cpu_ms).collect());
    report.cpu_last_ms = median_f64(full.iter().rev().take(tenth).map(|s| s.cpu_ms).collect());
    report.windows = windows;
    report
}

/// The scene seed of episode `e` of window `wi` in a soak seeded with `seed`.
fn episode_seed(seed: u64, wi: u64, e: usize) -> u64 {
    seed ^ (wi << 8 | e as u64).wrapping_mul(0xA24B_AED4_963E_E407)
}

/// Renders frames `0..=k_last` of episode `e` of window `wi` of a soak seeded with `seed`
/// at `w`x`h`, exactly as `snowline soak` streams them, calling `f(k, pixels)` for each:
/// a frame the soak flagged can be replayed in a test.
pub fn replay_episode(
    (w, h): (usize, usize),
    seed: u64,
    wi: u64,
    e: usize,
    k_last: u64,
    f: &mut dyn FnMut(u64, &[u8]),
) {
    let mut scene = Scene::new(w, h);
    let mut buf = vec![0u8; w * h];
    scene.start(e, episode_seed(seed, wi, e));
    for k in 0..=k_last {
        scene.render(k, &mut buf);
        f(k, &buf);
    }
}

/// Runs a soak, calling `progress` after each window.
pub fn run(
    cfg: &SoakConfig,
    progress: &mut dyn FnMut(&WindowStats),
) -> Result<SoakReport, CliError> {
    let (w, h) = (cfg.width, cfg.height);
    if w < 8 || h < 8 {
        return Err(CliError(format!(
            "--size {w}x{h}: frames of at least 8x8 are needed"
        )));
    }
    if cfg.window < EPISODES as u64 || cfg.window % EPISODES as u64 != 0 {
        return Err(CliError(format!(
            "--window {}: a multiple of {EPISODES} (one frame per episode at least) is needed",
            cfg.window
        )));
    }
    if w <= 64 && h <= 48 {
        let mut p = crate::state::boxed(snowline_core::Tiny::new);
        Ok(soak_on(&mut *p, cfg, "Tiny", progress))
    } else if w <= 340 && h <= 185 {
        let mut p = crate::state::boxed(snowline_core::Compact::new);
        Ok(soak_on(&mut *p, cfg, "Compact", progress))
    } else if w <= 384 && h <= 288 {
        let mut p = crate::state::boxed(snowline_core::Sd::new);
        Ok(soak_on(&mut *p, cfg, "Sd", progress))
    } else {
        Err(CliError(format!(
            "--size {w}x{h} is above the largest preset (Sd, 384x288)"
        )))
    }
}

/// Runs `snowline soak`.
pub fn main(args: SoakArgs) -> CliResult {
    let cfg = SoakConfig {
        frames: args.frames,
        width: args.size.0,
        height: args.size.1,
        window: args.window,
        seed: args.seed,
    };
    let quiet = args.quiet;
    let mut progress = |s: &WindowStats| {
        if !quiet {
            eprintln!(
                "window {:>4}: {:>6} frames  median {:.3} ms  p99 {:.3} ms  max {:.2} ms  cpu {:.3} ms/frame  RSS {} KiB  tracks {:.1} (max {})  pool-full frames {}  replaced {}  full→empty {}  violations {}  errors {}",
                s.index, s.frames, s.median_ms, s.p99_ms, s.max_ms, s.cpu_ms, s.rss_kib,
                s.tracks_mean, s.tracks_max, s.pool_full_frames, s.replaced, s.fill_empty_cycles,
                s.violations, s.errors
            );
        }
    };
    let r = run(&cfg, &mut progress)?;
    let mut out = std::io::stdout().lock();
    let _ = writeln!(
        out,
        "snowline soak: {} frames of {}x{} ({} preset) in {:.0} s, {} windows of {}",
        r.frames,
        r.width,
        r.height,
        r.preset,
        r.seconds,
        r.windows.len(),
        cfg.window
    );
    let _ = writeln!(
        out,
        "  RSS after warm-up {} KiB, at the end {} KiB ({:+} KiB), peak {} KiB",
        r.rss_warm_kib,
        r.rss_end_kib,
        r.rss_growth_kib(),
        r.rss_peak_kib
    );
    let _ = writeln!(
        out,
        "  CPU per frame: first windows {:.3} ms, last windows {:.3} ms ({:+.1}%)",
        r.cpu_first_ms,
        r.cpu_last_ms,
        100.0 * r.drift()
    );
    let _ = writeln!(
        out,
        "  detector: sigma {} px, min_votes {}, min_length {} px, fill_gap {} px; pool_size {}",
        r.floors.sigma,
        r.floors.min_votes,
        r.floors.min_length,
        r.floors.fill_gap,
        r.floors.pool_size
    );
    let _ = writeln!(
        out,
        "  invariant violations {}, step errors {}, pool full→empty cycles {}, trackers replaced {}",
        r.violations,
        r.errors,
        r.fill_empty_cycles,
        r.windows.iter().map(|w| w.replaced).sum::<u64>()
    );
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&r)?)
            .map_err(|e| CliError(format!("cannot write {}: {e}", path.display())))?;
    }
    let failures = r.failures();
    if failures.is_empty() {
        let _ = writeln!(out, "  PASS");
        Ok(0)
    } else {
        for f in &failures {
            let _ = writeln!(out, "  FAIL: {f}");
        }
        Ok(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_frames_scale_the_detector_floors_and_the_thesis_size_keeps_the_defaults() {
        let d = snowline_core::Params::DEFAULT;
        let full = soak_params(340, 185, 3);
        assert_eq!(full.seed, 3);
        assert_eq!(Floors::of(&full), Floors::of(&d));
        assert_eq!(Floors::of(&soak_params(384, 288, 3)), Floors::of(&d));
        let tiny = Floors::of(&soak_params(64, 48, 3));
        // 64x48 has a diagonal of 80 px, 0.21 of 340x185's: every floor hits its minimum
        assert_eq!(
            tiny,
            Floors {
                sigma: 1.5,
                min_votes: 6,
                min_length: 6.0,
                fill_gap: 4.0,
                pool_size: 10,
            }
        );
        // in between, the values scale with the diagonal
        let mid = Floors::of(&soak_params(170, 92, 3));
        assert!((mid.min_length - 10.0).abs() < 0.1, "{mid:?}");
        assert_eq!(mid.min_votes, 10);
        assert!(snowline_core::Params::DEFAULT.validate(3).is_ok());
        assert!(soak_params(64, 48, 3).validate(3).is_ok());
    }

    #[test]
    fn size_parses_and_bad_sizes_say_why() {
        assert_eq!(parse_size("340x185"), Ok((340, 185)));
        assert!(parse_size("340").unwrap_err().contains("WxH"));
        assert!(parse_size("ax5").unwrap_err().contains("width"));
    }

    #[test]
    fn scene_renders_every_episode_without_leaving_the_buffer() {
        let (w, h) = (40, 30);
        let mut s = Scene::new(w, h);
        let mut buf = vec![0u8; w * h];
        for e in 0..EPISODES {
            s.start(e, e as u64);
            for k in 0..50 {
                s.render(k, &mut buf);
            }
        }
        // the lattice episode draws bars: the frame is not uniform
        s.start(2, 3);
        s.render(0, &mut buf);
        assert!(buf.iter().max() > buf.iter().min());
    }

    #[test]
    fn sizes_above_every_preset_and_bad_windows_are_refused() {
        let mut cfg = SoakConfig {
            frames: 8,
            width: 400,
            height: 300,
            window: 8,
            seed: 1,
        };
        assert!(run(&cfg, &mut |_| {})
            .unwrap_err()
            .0
            .contains("largest preset"));
        cfg.width = 64;
        cfg.height = 48;
        cfg.window = 12;
        assert!(run(&cfg, &mut |_| {}).unwrap_err().0.contains("multiple"));
    }
}
