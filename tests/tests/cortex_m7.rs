//! The core on a bare-metal Cortex-M7, bit-identical to the host (issue 8).
//!
//! Builds the firmware in `tests/cortex-m7/` (`thumbv7em-none-eabihf`, cortex-m-rt,
//! semihosting), writes a synthetic 340x185 clip and background clip (`snowline
//! synth`'s inspection scenario) to a temporary directory, runs the firmware on them under
//! `qemu-system-arm -M mps2-an500 -icount shift=0`, runs the same core code on the host
//! on the same frames, configuration and seed, and requires `tracks.csv`,
//! `detections.csv` and `motion.csv` to be identical bytes, and identical again to what
//! `snowline run` writes for the same files. It also checks the
//! firmware's instruction counter against its calibration loop, reads static RAM and
//! flash from the ELF's section headers and checks them against the Cortex-M7 rows of
//! `memory_budget.md`, and requires statics plus the measured stack to fit in 1 MiB.
//!
//! `SNOWLINE_KEEP_FIRMWARE_RUN=1` keeps the clips and the firmware's outputs.
//!
//! Without `qemu-system-arm` (or the `thumbv7em-none-eabihf` target) the test prints
//! what to install and passes, except under CI (`CI` set), where it fails.
//! docs/target.md explains the firmware, the QEMU command line and the figures.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use clap::Parser as _;
use snowline::synth::{self, ScenarioName, SynthParams};
use snowline_core::ingest::Frame;
use snowline_core::{report, Compact};

const W: usize = 340;
const H: usize = 185;
const CLIP_FRAMES: usize = 40;
const BG_FRAMES: usize = 10;
/// Seed of the pipeline's random streams.
const SEED: u64 = 7;
/// Seed of the synthetic clip.
const CLIP_SEED: u64 = 8;
/// The firmware times the detector's steps on every this many frames.
const PROFILE_EVERY: usize = 10;
const TARGET: &str = "thumbv7em-none-eabihf";
const MIB: u64 = 1 << 20;

// ---------------------------------------------------------------------------------
// The clip: `snowline synth`'s inspection scenario (a frame structure, marine snow,
// fish, slow camera drift, pans, zoom and roll), rendered in memory and written as
// `.y4m` here.
// ---------------------------------------------------------------------------------

fn synthetic_clip(frames: usize, background_frames: usize) -> (Vec<Vec<u8>>, Vec<Vec<u8>>) {
    let t0 = Instant::now();
    let p = SynthParams {
        frames,
        background_frames,
        seed: CLIP_SEED,
        ..SynthParams::scenario(ScenarioName::Inspection)
    };
    let clip = synth::generate(&p).expect("synthesise the clip");
    assert_eq!((clip.width, clip.height), (W, H));
    eprintln!("clip synthesised in {:.1} s", t0.elapsed().as_secs_f64());
    (clip.frames, clip.background)
}

fn write_y4m(path: &Path, frames: &[Vec<u8>]) {
    let mut bytes = format!("YUV4MPEG2 W{W} H{H} F30:1 Ip A1:1 Cmono\n").into_bytes();
    for f in frames {
        bytes.extend_from_slice(b"FRAME\n");
        bytes.extend_from_slice(f);
    }
    std::fs::write(path, bytes).expect("write a y4m clip");
}

// ---------------------------------------------------------------------------------
// The host side: the same core, the same calls, the same report functions.
// ---------------------------------------------------------------------------------

struct Csv {
    tracks: String,
    detections: String,
    motion: String,
}

/// The core on the host: `set` are `(section, field, value)` parameters, applied in
/// order before the seed, as the firmware's `set=` arguments are.
fn host_run(clip: &[Vec<u8>], bg: &[Vec<u8>], seed: u64, set: &[(&str, &str, f64)]) -> Csv {
    let mut pipe = snowline::state::boxed(Compact::new);
    for &(section, field, value) in set {
        pipe.set(section, field, value).expect("valid parameter");
    }
    let mut params = *pipe.params();
    params.seed = seed;
    pipe.set_params(params).expect("valid seed");
    for f in bg {
        pipe.learn_background(&Frame::gray(f, W, H))
            .expect("background frame");
    }
    let ingest = pipe.params().ingest;
    let mut csv = Csv {
        tracks: format!("{}\n", report::TRACKS_HEADER),
        detections: format!("{}\n", report::DETECTIONS_HEADER),
        motion: format!("{}\n", report::MOTION_HEADER),
    };
    for f in clip {
        let out = pipe.step(&Frame::gray(f, W, H)).expect("step");
        report::write_tracks(&mut csv.tracks, out, &ingest).unwrap();
        report::write_detections(&mut csv.detections, out, &ingest).unwrap();
        report::write_motion(&mut csv.motion, out, &ingest).unwrap();
    }
    csv
}

/// `snowline run CLIP [--background BG] --out DIR --seed S --quiet [--set k=v]...`, in
/// this process.
fn snowline_run(clip: &Path, bg: Option<&Path>, out: &Path, seed: u64, set: &[(&str, &str, f64)]) {
    let mut args = vec![
        "snowline".to_string(),
        "run".into(),
        clip.display().to_string(),
        "--out".into(),
        out.display().to_string(),
        "--seed".into(),
        seed.to_string(),
        "--quiet".into(),
    ];
    if let Some(bg) = bg {
        args.extend(["--background".into(), bg.display().to_string()]);
    }
    for (section, field, value) in set {
        args.extend(["--set".into(), format!("{section}.{field}={value}")]);
    }
    let cli = snowline::cli::Cli::try_parse_from(&args).expect("snowline run arguments");
    assert_eq!(snowline::cli::main_with(cli), 0, "snowline run {args:?}");
}

/// Requires the firmware's three CSV files in `fw_dir` to equal `host`'s and those
/// `snowline run` wrote into `run_dir`, byte for byte.
fn assert_identical(fw_dir: &Path, host: &Csv, run_dir: &Path) {
    for (name, host_csv) in [
        ("tracks.csv", &host.tracks),
        ("detections.csv", &host.detections),
        ("motion.csv", &host.motion),
    ] {
        let fw = std::fs::read_to_string(fw_dir.join(name)).expect("firmware output file");
        assert!(
            fw == *host_csv,
            "{name} differs between the Cortex-M7 and the host at {}",
            first_difference(host_csv, &fw)
        );
        let run = std::fs::read_to_string(run_dir.join(name)).expect("snowline run output");
        assert!(
            fw == run,
            "{name} differs between the Cortex-M7 and `snowline run` at {}",
            first_difference(&run, &fw)
        );
        eprintln!(
            "{name}: {} rows, identical on the Cortex-M7, the host and `snowline run`",
            fw.lines().count() - 1
        );
    }
}

/// A fresh temporary directory for one test.
fn temp_dir(case: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("snowline-cortex-m7-{}-{case}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("out")).unwrap();
    eprintln!("clips and firmware outputs in {}", dir.display());
    dir
}

fn clean_up(dir: &Path) {
    if std::env::var_os("SNOWLINE_KEEP_FIRMWARE_RUN").is_some() {
        eprintln!(
            "clip, background and firmware outputs kept in {}",
            dir.display()
        );
    } else {
        let _ = std::fs::remove_dir_all(dir);
    }
}

// ---------------------------------------------------------------------------------
// Building and running the firmware.
// ---------------------------------------------------------------------------------

fn firmware_dir() -> PathBuf {
    snowline_tests::repo_root().join("tests").join("cortex-m7")
}

/// Says why the test cannot run here; fails under CI, passes with a note elsewhere.
fn unavailable(msg: &str) {
    assert!(std::env::var_os("CI").is_none(), "{msg}");
    eprintln!("skipping the Cortex-M7 test: {msg}");
}

fn have(cmd: &str, arg: &str) -> bool {
    Command::new(cmd)
        .arg(arg)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn target_installed() -> bool {
    Command::new("rustup")
        .args(["target", "list", "--installed"])
        .output()
        .is_ok_and(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .any(|l| l.trim() == TARGET)
        })
}

fn build_firmware() -> PathBuf {
    let dir = firmware_dir();
    let target_dir = dir.join("target");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let t0 = Instant::now();
    let out = Command::new(cargo)
        .current_dir(&dir)
        .args(["build", "--release", "--target", TARGET, "--target-dir"])
        .arg(&target_dir)
        // the firmware's .cargo/config.toml carries the linker script and target CPU;
        // flags from the environment would replace them
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .env_remove("CARGO_TARGET_DIR")
        .output()
        .expect("run cargo");
    assert!(
        out.status.success(),
        "the firmware does not build:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("firmware built in {:.1} s", t0.elapsed().as_secs_f64());
    target_dir
        .join(TARGET)
        .join("release")
        .join("snowline-cortex-m7")
}

/// The data rows of one of the firmware's CSV files of counts (header skipped), each
/// with its text, checked to hold `cols` numbers.
fn u64_rows(csv: &str, cols: usize) -> Vec<(&str, Vec<u64>)> {
    csv.lines()
        .skip(1)
        .map(|row| {
            let v: Vec<u64> = row.split(',').map(|x| x.parse().unwrap()).collect();
            assert_eq!(v.len(), cols, "{row}");
            (row, v)
        })
        .collect()
}

/// The QEMU command line (also printed, and documented in docs/target.md).
fn qemu_command(elf: &Path, args: &[String]) -> Command {
    let mut semi = String::from("enable=on,target=native,arg=snowline-cortex-m7");
    for a in args {
        assert!(
            !a.contains(','),
            "QEMU option values cannot hold a comma: {a}"
        );
        write!(semi, ",arg={a}").unwrap();
    }
    let mut c = Command::new("qemu-system-arm");
    c.args([
        "-M",
        "mps2-an500",
        "-nographic",
        "-monitor",
        "none",
        "-serial",
        "none",
    ])
    .args(["-semihosting-config", &semi])
    .args(["-icount", "shift=0"])
    .arg("-kernel")
    .arg(elf)
    .stdin(Stdio::null());
    c
}

/// Runs QEMU to completion (at most `limit`), returning its stdout.
fn run_qemu(mut cmd: Command, limit: Duration) -> String {
    eprintln!("running {cmd:?}");
    let t0 = Instant::now();
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start qemu-system-arm");
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait for qemu") {
            break s;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("QEMU did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let out = child.wait_with_output().expect("qemu output");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    eprintln!("QEMU ran {:.1} s", t0.elapsed().as_secs_f64());
    assert!(
        status.success(),
        "the firmware failed ({status}):\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// `key=value` lines of the firmware's stdout.
fn report_value(stdout: &str, key: &str) -> u64 {
    stdout
        .lines()
        .find_map(|l| l.strip_prefix(key)?.strip_prefix('='))
        .unwrap_or_else(|| panic!("the firmware did not report {key}:\n{stdout}"))
        .trim()
        .parse()
        .unwrap_or_else(|_| panic!("{key} is not a number"))
}

// ---------------------------------------------------------------------------------
// The ELF: section totals in the manner of `size -A`.
// ---------------------------------------------------------------------------------

#[derive(Debug)]
struct Section {
    name: String,
    kind: u32,
    flags: u32,
    addr: u32,
    size: u32,
}

const SHT_NOBITS: u32 = 8;
const SHF_WRITE: u32 = 1;
const SHF_ALLOC: u32 = 2;

fn sections(elf: &[u8]) -> Vec<Section> {
    let u16_at = |o: usize| u16::from_le_bytes(elf[o..o + 2].try_into().unwrap()) as usize;
    let u32_at = |o: usize| u32::from_le_bytes(elf[o..o + 4].try_into().unwrap());
    assert_eq!(&elf[..4], b"\x7fELF", "not an ELF file");
    assert_eq!(elf[4], 1, "not a 32-bit ELF");
    assert_eq!(elf[5], 1, "not little-endian");
    let shoff = u32_at(0x20) as usize;
    let shentsize = u16_at(0x2E);
    let shnum = u16_at(0x30);
    let shstrndx = u16_at(0x32);
    let header = |i: usize| shoff + i * shentsize;
    let strtab = u32_at(header(shstrndx) + 16) as usize;
    (0..shnum)
        .map(|i| {
            let h = header(i);
            let name_off = strtab + u32_at(h) as usize;
            let end = elf[name_off..].iter().position(|&b| b == 0).unwrap();
            Section {
                name: String::from_utf8_lossy(&elf[name_off..name_off + end]).into_owned(),
                kind: u32_at(h + 4),
                flags: u32_at(h + 8),
                addr: u32_at(h + 12),
                size: u32_at(h + 20),
            }
        })
        .collect()
}

/// Bytes of flash (code, constants, vector table and the `.data` image), static RAM in
/// the 1 MiB region, and external RAM.
#[derive(Debug, Default)]
struct Footprint {
    vector_table: u64,
    text: u64,
    rodata: u64,
    data: u64,
    bss: u64,
    extram: u64,
}

impl Footprint {
    fn flash(&self) -> u64 {
        self.vector_table + self.text + self.rodata + self.data
    }
    fn static_ram(&self) -> u64 {
        self.data + self.bss
    }
}

fn footprint(elf: &[u8]) -> Footprint {
    let mut f = Footprint::default();
    for s in sections(elf) {
        if s.flags & SHF_ALLOC == 0 || s.size == 0 {
            continue;
        }
        let n = u64::from(s.size);
        let in_ram = (0x2000_0000..0x2000_0000 + MIB as u32).contains(&s.addr);
        let in_extram = s.addr >= 0x6000_0000;
        match (s.name.as_str(), s.kind, s.flags & SHF_WRITE != 0) {
            (".vector_table", _, _) => f.vector_table += n,
            (_, _, false) if s.name.starts_with(".text") => f.text += n,
            (_, _, false) => f.rodata += n,
            _ if in_extram => f.extram += n,
            (_, SHT_NOBITS, true) if in_ram => f.bss += n,
            (_, _, true) if in_ram => f.data += n,
            _ => panic!("unexpected section {s:?}"),
        }
    }
    f
}

// ---------------------------------------------------------------------------------
// memory_budget.md: the Cortex-M7 table.
// ---------------------------------------------------------------------------------

const BUDGET_HEADING: &str = "## Cortex-M7 target";

/// `| name | how it is measured | bytes |` rows under [`BUDGET_HEADING`].
fn budget_rows() -> Vec<(String, u64)> {
    let doc = std::fs::read_to_string(snowline_tests::repo_root().join("memory_budget.md"))
        .expect("memory_budget.md at the repo root");
    let mut inside = false;
    let mut rows = Vec::new();
    for line in doc.lines() {
        if line.starts_with("## ") {
            inside = line.starts_with(BUDGET_HEADING);
            continue;
        }
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        if !inside || cells.len() < 5 {
            continue;
        }
        let digits: String = cells[3].chars().filter(char::is_ascii_digit).collect();
        if let Ok(n) = digits.parse() {
            rows.push((cells[1].to_string(), n));
        }
    }
    rows
}

fn group(n: u64) -> String {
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

/// Rows checked exactly (they change only when a type changes size) and rows checked
/// within a tolerance (code size moves with every change of the stages).
fn check_budget(measured: &[(&str, u64, f64)]) {
    let doc = budget_rows();
    let mut wrong = Vec::new();
    for &(name, value, _) in measured {
        eprintln!("measured: | {name} | ... | {} |", group(value));
    }
    for &(name, value, tolerance) in measured {
        let ok = doc.iter().find(|(n, _)| n == name).is_some_and(|&(_, d)| {
            let (lo, hi) = (d as f64 * (1.0 - tolerance), d as f64 * (1.0 + tolerance));
            (lo..=hi).contains(&(value as f64))
        });
        if !ok {
            wrong.push(format!("| {name} | ... | {} |", group(value)));
        }
    }
    assert!(
        wrong.is_empty(),
        "memory_budget.md ({BUDGET_HEADING}) is out of date; the rows should read:\n{}",
        wrong.join("\n")
    );
}

// ---------------------------------------------------------------------------------

fn first_difference(a: &str, b: &str) -> String {
    for (i, (x, y)) in a.lines().zip(b.lines()).enumerate() {
        if x != y {
            return format!("line {}:\n  host:     {x}\n  firmware: {y}", i + 1);
        }
    }
    format!(
        "one is a prefix of the other: host {} lines, firmware {} lines",
        a.lines().count(),
        b.lines().count()
    )
}

#[test]
fn cortex_m7_firmware_matches_the_host_byte_for_byte_and_fits_its_budget() {
    if !target_installed() {
        return unavailable(&format!("rustup target add {TARGET}"));
    }
    let elf_path = build_firmware();
    let elf = std::fs::read(&elf_path).expect("read the firmware ELF");
    let fp = footprint(&elf);
    eprintln!("ELF {}: {fp:?}", elf_path.display());

    if !have("qemu-system-arm", "--version") {
        return unavailable("qemu-system-arm not found (Debian: apt-get install qemu-system-arm)");
    }
    let dir = temp_dir("default");
    let out_dir = dir.join("out");
    let (clip, bg) = synthetic_clip(CLIP_FRAMES, BG_FRAMES);
    let (clip_path, bg_path) = (dir.join("clip.y4m"), dir.join("background.y4m"));
    write_y4m(&clip_path, &clip);
    write_y4m(&bg_path, &bg);

    let args = [
        clip_path.display().to_string(),
        out_dir.display().to_string(),
        format!("bg={}", bg_path.display()),
        format!("seed={SEED}"),
        format!("profile={PROFILE_EVERY}"),
    ];
    let stdout = run_qemu(qemu_command(&elf_path, &args), Duration::from_secs(600));
    eprintln!("{stdout}");

    // the instruction counter: a loop of known length, to one 40-instruction tick
    let expected = report_value(&stdout, "calibration_loop_instructions");
    let measured = report_value(&stdout, "calibration_measured_instructions");
    assert!(
        expected.abs_diff(measured) <= 40,
        "SysTick under -icount shift=0 measured {measured} instructions for a loop of {expected}"
    );
    assert_eq!(report_value(&stdout, "frames"), CLIP_FRAMES as u64);
    assert_eq!(report_value(&stdout, "background_frames"), BG_FRAMES as u64);

    // identical bytes
    let host = host_run(&clip, &bg, SEED, &[]);
    let run_dir = dir.join("snowline-run");
    snowline_run(&clip_path, Some(&bg_path), &run_dir, SEED, &[]);
    assert_identical(&out_dir, &host, &run_dir);
    assert_eq!(
        host.motion.lines().count(),
        CLIP_FRAMES + 1,
        "one motion row per frame"
    );

    // instructions per frame: every row adds up, and work stays bounded
    let instr = std::fs::read_to_string(out_dir.join("instructions.csv")).unwrap();
    let mut max_total = 0;
    for (row, v) in u64_rows(&instr, 7) {
        assert_eq!(
            v[1..6].iter().sum::<u64>(),
            v[6],
            "stages add up to the total: {row}"
        );
        max_total = max_total.max(v[6]);
    }
    assert_eq!(
        max_total,
        report_value(&stdout, "instructions_per_frame_max")
    );

    // the detector's steps, timed apart on some frames, add up to its stage
    let steps = std::fs::read_to_string(out_dir.join("detect_steps.csv")).unwrap();
    let mut sums = [0u64; 4];
    let mut phases = [0u64; 5];
    let mut profiled = 0;
    for (row, v) in u64_rows(&steps, 11) {
        // Canny's phases, read at its probe, add up to the Canny step
        let ph: u64 = v[6..11].iter().sum();
        assert!(
            ph.abs_diff(v[1]) <= v[1] / 50 + 2_000,
            "Canny phases {ph} vs the Canny step {}: {row}",
            v[1]
        );
        for (s, &x) in phases.iter_mut().zip(&v[6..11]) {
            *s += x;
        }
        let (parts, stage) = (v[1] + v[2] + v[3], v[5]);
        assert!(
            parts.abs_diff(stage) <= stage / 20 + 4_000,
            "detector steps {parts} vs its stage {stage} (the profile's copy of detect's \
             sequence in tests/cortex-m7/src/profile.rs has drifted): {row}"
        );
        for (s, x) in sums.iter_mut().zip([v[1], v[2], v[3], stage]) {
            *s += x;
        }
        profiled += 1;
    }
    assert_eq!(profiled, CLIP_FRAMES.div_ceil(PROFILE_EVERY));
    eprintln!(
        "detector steps per profiled frame (mean): canny {}, hough {}, gabor {}, stage {}",
        sums[0] / profiled as u64,
        sums[1] / profiled as u64,
        sums[2] / profiled as u64,
        sums[3] / profiled as u64
    );
    let p = profiled as u64;
    eprintln!(
        "Canny phases per profiled frame (mean): smoothing {}, gradient with suppression and histogram {}, thresholds {}, classification {}, hysteresis {}",
        phases[0] / p,
        phases[1] / p,
        phases[2] / p,
        phases[3] / p,
        phases[4] / p
    );

    // motion's phases, from a second estimator that keeps the pipeline's state
    let msteps = std::fs::read_to_string(out_dir.join("motion_steps.csv")).unwrap();
    let mut msum = [0u64; 10];
    let mut mrows = 0u64;
    for (row, v) in u64_rows(&msteps, 11) {
        let parts: u64 = v[1..9].iter().sum();
        assert!(
            parts.abs_diff(v[9]) <= v[9] / 50 + 2_000,
            "motion phases {parts} vs the whole estimate {}: {row}",
            v[9]
        );
        assert!(
            v[9].abs_diff(v[10]) <= v[10] / 20 + 4_000,
            "the profile's estimate {} vs the pipeline's motion stage {} (its state has \
             drifted from the pipeline's): {row}",
            v[9],
            v[10]
        );
        for (s, &x) in msum.iter_mut().zip(&v[1..11]) {
            *s += x;
        }
        mrows += 1;
    }
    assert!(mrows > 0, "no motion profile rows");
    let m = |i: usize| msum[i] / mrows;
    eprintln!(
        "motion phases per profiled frame (mean): level-0 smoothing {}, level-1 build {}, coarser levels {}, start {}, level 0 {}, level 1 {}, level 2 {}, level 3 {}; whole {}, stage {}",
        m(0),
        m(1),
        m(2),
        m(3),
        m(4),
        m(5),
        m(6),
        m(7),
        m(8),
        m(9)
    );

    // memory: statics and the measured stack fit the 1 MiB the linker was given
    let state = report_value(&stdout, "state_bytes");
    let stack = report_value(&stdout, "stack_bytes");
    let step_stack = report_value(&stdout, "stack_step_bytes");
    assert!(
        stack < report_value(&stdout, "stack_capacity_bytes"),
        "the stack used all the RAM above the statics: it may have overflowed into them"
    );
    // The state is a compile-time constant (`static mut PIPELINE: Compact =
    // Compact::new()`): its initial image is in `.data`, copied from flash at reset, so
    // no code builds it at run time and no stack frame can hold a temporary of it.
    assert!(
        fp.data >= state && fp.data < state + 1024,
        "the pipeline state is the initialised static in .data ({} bytes, state {state})",
        fp.data
    );
    assert!(
        fp.static_ram() + stack <= MIB,
        "statics {} + stack {stack} exceed 1 MiB",
        fp.static_ram()
    );
    check_budget(&[
        ("pipeline state (size_of on the target)", state, 0.0),
        ("static RAM (.data + .bss)", fp.static_ram(), 0.0),
        ("stack needed by `step`", step_stack, 0.25),
        ("stack high-water mark", stack, 0.25),
        ("RAM used of 1,048,576", fp.static_ram() + stack, 0.01),
        (
            "core's need: state + stack of `step`",
            state + step_stack,
            0.01,
        ),
        (
            "external RAM (frame buffer, I/O buffers, profile scratch)",
            fp.extram,
            0.0,
        ),
        ("flash: .text", fp.text, 0.15),
        ("flash: .rodata", fp.rodata, 0.15),
        (
            "flash: .data image (the state's initial value)",
            fp.data,
            0.0,
        ),
        (
            "flash total (+ vector table, .data image)",
            fp.flash(),
            0.15,
        ),
    ]);
    clean_up(&dir);
}

/// The other median path (window `t` = 5, the Compact preset's `T_MAX`), without a
/// background, another seed, on a shorter clip: the same bytes again.
#[test]
fn cortex_m7_matches_the_host_with_median_window_5_and_no_background() {
    const FRAMES: usize = 12;
    const SEED_B: u64 = 3;
    let set = [("median", "t", 5.0)];
    if !target_installed() {
        return unavailable(&format!("rustup target add {TARGET}"));
    }
    let elf_path = build_firmware();
    if !have("qemu-system-arm", "--version") {
        return unavailable("qemu-system-arm not found (Debian: apt-get install qemu-system-arm)");
    }
    let dir = temp_dir("median5");
    let out_dir = dir.join("out");
    let (clip, _) = synthetic_clip(FRAMES, 0);
    let clip_path = dir.join("clip.y4m");
    write_y4m(&clip_path, &clip);
    let args = [
        clip_path.display().to_string(),
        out_dir.display().to_string(),
        format!("seed={SEED_B}"),
        "set=median.t=5".to_string(),
    ];
    let stdout = run_qemu(qemu_command(&elf_path, &args), Duration::from_secs(600));
    assert_eq!(report_value(&stdout, "frames"), FRAMES as u64);
    let host = host_run(&clip, &[], SEED_B, &set);
    let run_dir = dir.join("snowline-run");
    snowline_run(&clip_path, None, &run_dir, SEED_B, &set);
    assert_identical(&out_dir, &host, &run_dir);
    eprintln!(
        "t = 5: preprocess {} instructions per frame (mean), total {}",
        report_value(&stdout, "preprocess_per_frame_mean"),
        report_value(&stdout, "instructions_per_frame_mean")
    );
    clean_up(&dir);
}
