//! Shared helpers of the end-to-end tests: a small synthetic clip written in every input
//! format, the `snowline` binary, and checks of the output files' structure.
#![allow(dead_code)]

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The binary under test.
pub fn snowline() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_snowline"));
    c.env_remove("SNOWLINE_FFMPEG");
    c
}

/// Runs `snowline ARGS` to completion with stdin closed.
pub fn run(args: &[&str]) -> Output {
    snowline()
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("run snowline")
}

/// stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Whether ffmpeg is installed; prints a note for skipped tests when not.
pub fn have_ffmpeg(test: &str) -> bool {
    let ok = Command::new("ffmpeg")
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        eprintln!("note: {test} skipped: ffmpeg is not installed");
    }
    ok
}

/// A tiny deterministic generator (xorshift) so clips are the same on every machine.
pub struct Rng(u64);
impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1)
    }
    pub fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        x
    }
    pub fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// A dark vignette: 50 in the centre, falling towards the corners (at least 10).
pub fn vignette(x: usize, y: usize, width: usize, height: usize) -> i64 {
    let dx = x as i64 - width as i64 / 2;
    let dy = y as i64 - height as i64 / 2;
    (50 - (dx * dx + dy * dy) * 20 / ((width * width) as i64 / 4 + 1)).max(10)
}

/// A clip's frames, gray, row-major.
pub struct Clip {
    pub width: usize,
    pub height: usize,
    pub frames: Vec<Vec<u8>>,
}

/// A clip like a slow ROV pass over a bar: a dark, slightly noisy background with a
/// vignette, a bright horizontal bar drifting right by one pixel per frame and a few
/// bright "snow" specks, different in every frame.
pub fn make_clip(width: usize, height: usize, n: usize, seed: u64) -> Clip {
    let mut rng = Rng::new(seed);
    let frames = (0..n)
        .map(|k| {
            let mut f = vec![0u8; width * height];
            for y in 0..height {
                for x in 0..width {
                    let vig = vignette(x, y, width, height);
                    let bar = y >= height / 3
                        && y < height / 3 + height / 6
                        && x >= 8 + k
                        && x < 8 + k + width / 2;
                    let v = vig + if bar { 120 } else { 0 } + rng.below(6) as i64;
                    f[y * width + x] = v.clamp(0, 255) as u8;
                }
            }
            for _ in 0..6 {
                let x = rng.below(width as u64 - 2) as usize;
                let y = rng.below(height as u64 - 2) as usize;
                for (ox, oy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    f[(y + oy) * width + x + ox] = 230;
                }
            }
            f
        })
        .collect();
    Clip {
        width,
        height,
        frames,
    }
}

/// A background clip for `make_clip`: the vignette and noise without bar or snow.
pub fn make_background(width: usize, height: usize, n: usize, seed: u64) -> Clip {
    let mut c = make_clip(width, height, n, seed);
    let mut rng = Rng::new(seed ^ 0xbb);
    for f in &mut c.frames {
        for y in 0..height {
            for x in 0..width {
                let vig = vignette(x, y, width, height);
                f[y * width + x] = (vig + rng.below(6) as i64) as u8;
            }
        }
    }
    c
}

impl Clip {
    /// Writes `dir/000.png`, `dir/001.png`, … (gray PNG).
    pub fn write_pngs(&self, dir: &Path) {
        std::fs::create_dir_all(dir).unwrap();
        for (k, f) in self.frames.iter().enumerate() {
            image::GrayImage::from_raw(self.width as u32, self.height as u32, f.clone())
                .unwrap()
                .save(dir.join(format!("{k:03}.png")))
                .unwrap();
        }
    }

    /// Y4M bytes, mono or 4:2:0 (neutral chroma).
    pub fn y4m(&self, mono: bool) -> Vec<u8> {
        let c = if mono { "Cmono" } else { "C420jpeg" };
        let mut v = format!(
            "YUV4MPEG2 W{} H{} F30:1 Ip A1:1 {c}\n",
            self.width, self.height
        )
        .into_bytes();
        let chroma = 2 * self.width.div_ceil(2) * self.height.div_ceil(2);
        for f in &self.frames {
            v.extend_from_slice(b"FRAME\n");
            v.extend_from_slice(f);
            if !mono {
                v.extend(std::iter::repeat_n(128u8, chroma));
            }
        }
        v
    }
}

/// A temporary directory with the clip as PNGs (`frames/`), background (`background/`),
/// `clip.y4m` (4:2:0) and `mono.y4m`.
pub struct Fixture {
    pub dir: tempfile::TempDir,
    pub clip: Clip,
}

impl Fixture {
    pub fn new(n: usize) -> Fixture {
        let dir = tempfile::tempdir().unwrap();
        let clip = make_clip(96, 72, n, 7);
        clip.write_pngs(&dir.path().join("frames"));
        make_background(96, 72, 6, 3).write_pngs(&dir.path().join("background"));
        std::fs::write(dir.path().join("clip.y4m"), clip.y4m(false)).unwrap();
        std::fs::write(dir.path().join("mono.y4m"), clip.y4m(true)).unwrap();
        Fixture { dir, clip }
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    pub fn s(&self, name: &str) -> String {
        self.path(name).display().to_string()
    }
}

/// Reads a file as text.
pub fn text(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Reads `summary.json`.
pub fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&text(&dir.join("summary.json"))).unwrap()
}

/// Checks the three CSV files of `dir`: header, every row complete (ends in a newline,
/// the right number of fields, every field a finite number), frame numbers from 0 and
/// never decreasing, below `frames`; one motion row per frame in order, frame 0 with
/// `valid` 0; coordinates inside (or at most a pixel outside) a `width`×`height` input.
/// Returns the rows (tracks, detections, motion).
pub fn check_outputs(dir: &Path, frames: u64, width: f64, height: f64) -> (usize, usize, usize) {
    let spec = [
        ("tracks.csv", "frame,track_id,x1,y1,x2,y2,strength", 7, 2),
        ("detections.csv", "frame,x1,y1,x2,y2,strength", 6, 1),
        (
            "motion.csv",
            "frame,a11,a12,a21,a22,tx,ty,valid",
            8,
            usize::MAX,
        ),
    ];
    let mut counts = Vec::new();
    for (name, header, fields, xy_from) in spec {
        let t = text(&dir.join(name));
        assert!(t.ends_with('\n'), "{name}: last row incomplete: {t:?}");
        let mut lines = t.lines();
        assert_eq!(lines.next(), Some(header), "{name} header");
        let mut last = 0u64;
        let mut n = 0;
        for (i, line) in lines.enumerate() {
            let v: Vec<&str> = line.split(',').collect();
            assert_eq!(v.len(), fields, "{name} row {i}: {line:?}");
            let nums: Vec<f64> = v
                .iter()
                .map(|x| {
                    x.parse::<f64>()
                        .unwrap_or_else(|_| panic!("{name}: {line:?}"))
                })
                .collect();
            assert!(nums.iter().all(|x| x.is_finite()), "{name}: {line:?}");
            let f = nums[0] as u64;
            assert!(
                f >= last && f < frames,
                "{name}: frame {f} after {last} (of {frames})"
            );
            last = f;
            if xy_from != usize::MAX {
                for j in 0..4 {
                    let c = nums[xy_from + j];
                    let lim = if j % 2 == 0 { width } else { height };
                    assert!(
                        c >= -1.0 && c <= lim,
                        "{name}: coordinate {c} outside: {line:?}"
                    );
                }
                let s = nums[fields - 1];
                assert!((0.0..=1.5).contains(&s), "{name}: strength {s}: {line:?}");
            } else {
                assert_eq!(f, i as u64, "motion rows in order, one per frame");
                assert!(nums[7] == 0.0 || nums[7] == 1.0);
                if f == 0 {
                    assert_eq!(nums[7], 0.0, "frame 0 has no motion estimate");
                }
            }
            n += 1;
        }
        counts.push(n);
    }
    assert_eq!(counts[2] as u64, frames, "one motion row per frame");
    (counts[0], counts[1], counts[2])
}

/// The three CSV files' bytes.
pub fn csv_bytes(dir: &Path) -> [Vec<u8>; 3] {
    ["tracks.csv", "detections.csv", "motion.csv"].map(|n| std::fs::read(dir.join(n)).unwrap())
}

/// A child killed (and reaped) when dropped, so a failing test leaves nothing running.
pub struct Guard(pub Option<Child>);

impl Guard {
    pub fn child(&mut self) -> &mut Child {
        self.0.as_mut().unwrap()
    }

    /// Waits up to `limit` for the child to exit.
    pub fn wait_for(&mut self, limit: Duration) -> Option<std::process::ExitStatus> {
        let t = Instant::now();
        while t.elapsed() < limit {
            if let Some(s) = self.child().try_wait().unwrap() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }

    /// The child's stderr (after it exited).
    pub fn stderr(&mut self) -> String {
        let mut s = String::new();
        if let Some(e) = self.child().stderr.as_mut() {
            let _ = e.read_to_string(&mut s);
        }
        s
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Waits until `path` has at least `lines` lines (up to `limit`).
pub fn wait_lines(path: &Path, lines: usize, limit: Duration) -> bool {
    let t = Instant::now();
    while t.elapsed() < limit {
        if std::fs::read_to_string(path).is_ok_and(|s| s.lines().count() >= lines) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

/// Sends a signal by name (`INT`, `TERM`) to a process.
pub fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill")
        .arg(format!("-{sig}"))
        .arg(pid.to_string())
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{sig} {pid}");
}
