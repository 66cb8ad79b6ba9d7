//! The snowline core, bare-metal on a Cortex-M7 (QEMU's `mps2-an500` machine).
//!
//! The firmware reads a clip (and optionally a background clip) from the host through
//! semihosting, runs the [`Compact`] pipeline (340x185, `T_MAX` = 5) whose whole state
//! lives in a `static`, and writes through semihosting:
//!
//! - `OUT/tracks.csv`, `OUT/detections.csv`, `OUT/motion.csv`: the exact files of
//!   `snowline run`, formatted by the same [`snowline_core::report`] functions the host
//!   uses, so the host can compare them byte for byte;
//! - `OUT/instructions.csv`: `frame,preprocess,motion,detect,track,other,total`, the
//!   instructions each stage of each frame executed (see [`clock`]);
//! - on stdout, `key=value` lines: calibration of the instruction counter, the stack's
//!   high-water mark, the state's size, totals.
//!
//! Arguments (QEMU `-semihosting-config ...,arg=...`; the first is the program name):
//! `CLIP.y4m OUT_DIR [bg=BACKGROUND.y4m] [seed=N] [frames=N] [profile=N]
//! [set=section.field=value]...`; `profile=N` times the detector's steps every N-th
//! frame into `OUT/detect_steps.csv`, and motion's phases into `OUT/motion_steps.csv`
//! (see [`profile`]).
//!
//! See `docs/target.md` for the QEMU command line and the figures.

#![no_std]
#![no_main]
#![deny(unsafe_code)]
#![warn(missing_docs)]

mod clock;
mod out;
mod profile;
mod stack;
mod y4m;

use core::mem::MaybeUninit;

use cortex_m_rt::entry;
use semihosting::println;
use snowline_core::image::ImageView;
use snowline_core::ingest::Frame;
use snowline_core::{report, Compact, Stage};

use crate::clock::Clock;
use crate::out::{FileOut, Path};
use crate::y4m::Y4m;

/// Largest input frame the buffer holds: 720x576 (PAL) 4:2:0, all planes.
const FRAME_BYTES: usize = 720 * 576 * 3 / 2;
/// The Compact preset's frame and scratch sizes, for the detector profile's scratch.
const PIX: usize = 340 * 185;
const SCR: usize = snowline_core::preset::scratch_words(340, 185);

/// What the command line asked for.
struct Args<'a> {
    clip: &'a str,
    out_dir: &'a str,
    background: Option<&'a str>,
    seed: Option<u64>,
    max_frames: u64,
    /// Profile the detector's steps every this many frames (0: never).
    profile_every: u64,
}

/// Stack bytes below the caller of `timed_step`: each stage's deepest point, and the
/// rest of `step` after the last stage.
#[derive(Default, Clone, Copy)]
struct StageStack {
    stage: [usize; 4],
    rest: usize,
    /// Stack in use (from its top) when `timed_step` was called.
    base_used: usize,
}

/// Instructions of one frame: the four stages, the rest of `step`, and the total.
#[derive(Default, Clone, Copy)]
struct Split {
    stage: [u64; 4],
    other: u64,
    total: u64,
}

/// The camera buffer, in external RAM (see memory.x: the `.extram` section is neither
/// loaded nor zeroed, hence `MaybeUninit`): input, not pipeline state.
#[link_section = ".extram.frame"]
#[allow(unsafe_code)]
static mut FRAME: MaybeUninit<[u8; FRAME_BYTES]> = MaybeUninit::uninit();

/// I/O buffers of the clip readers and output files, in external RAM so that the
/// firmware's own needs stay out of the 1 MiB (`IO_CHUNK` bytes each).
#[link_section = ".extram.io"]
#[allow(unsafe_code)]
static mut IO: MaybeUninit<[u8; IO_CHUNKS * IO_CHUNK]> = MaybeUninit::uninit();
const IO_CHUNK: usize = 1024;
const IO_CHUNKS: usize = 8;

/// Scratch of the detector profile ([`profile`]), in external RAM: not pipeline state.
#[link_section = ".extram.profile_words"]
#[allow(unsafe_code)]
static mut PROFILE_WORDS: MaybeUninit<[u32; SCR]> = MaybeUninit::uninit();
#[link_section = ".extram.profile_bytes"]
#[allow(unsafe_code)]
static mut PROFILE_BYTES: MaybeUninit<[u8; PIX]> = MaybeUninit::uninit();
/// The motion profile's copy of the previous preprocessed frame, in external RAM.
#[link_section = ".extram.profile_prev"]
#[allow(unsafe_code)]
static mut PROFILE_PREV: MaybeUninit<[u8; PIX]> = MaybeUninit::uninit();

#[entry]
fn main() -> ! {
    // Statics declared inside `#[entry]` are turned into safe `&'static mut` references
    // by cortex-m-rt (the entry runs once). `Compact::new()` is a `const fn`, so the
    // state is evaluated at compile time: its image sits in `.data` (and so in flash),
    // the reset handler copies it to RAM, and no code builds it at run time. Building it
    // at run time (`MaybeUninit::write(Compact::new())`) left it to LLVM whether the
    // 1 MB value went straight into the static or through a stack temporary, which
    // overflowed the stack (docs/target.md).
    static mut PIPELINE: Compact = Compact::new();

    let setup_stack = stack::Probe::paint();
    // IEEE 754 arithmetic, as on the host: no flush-to-zero, no default NaN, round to
    // nearest (the reset state; a start-up file or HAL could change it).
    let fpscr = cortex_m::register::fpscr::read();
    println!("fpscr=0x{:08x}", fpscr.bits());
    if fpscr.fz() || fpscr.dn() || !fpscr.rmode().is_nearest() {
        fail("the FPU is not in IEEE mode (FZ, DN or rounding mode set)");
    }
    let clock = Clock::start();
    let cal = clock.calibrate();
    println!("calibration_loop_instructions={}", cal.expected);
    println!("calibration_measured_instructions={}", cal.measured);
    println!("instructions_per_tick={}", clock::INSTRUCTIONS_PER_TICK);
    let checked = check_sqrt();
    println!("sqrt_checked={checked}");

    let pipe: &'static mut Compact = PIPELINE;
    #[allow(unsafe_code, clippy::deref_addrof)]
    // SAFETY: `FRAME` is named only here, and `main` runs once and never returns, so
    // this is the only reference to it that ever exists.
    let frame_cell = unsafe { &mut *(&raw mut FRAME) };
    let frame_buf: &'static mut [u8; FRAME_BYTES] = frame_cell.write([0; FRAME_BYTES]);
    #[allow(unsafe_code, clippy::deref_addrof)]
    // SAFETY: as for `FRAME`: named only here, in code that runs once.
    let (prof_words, prof_bytes, prof_prev, io) = unsafe {
        (
            (*(&raw mut PROFILE_WORDS)).write([0; SCR]),
            (*(&raw mut PROFILE_BYTES)).write([0; PIX]),
            (*(&raw mut PROFILE_PREV)).write([0; PIX]),
            (*(&raw mut IO)).write([0; IO_CHUNKS * IO_CHUNK]),
        )
    };
    let mut io = io.chunks_exact_mut(IO_CHUNK);
    let mut io_buf = move || io.next().unwrap_or_else(|| fail("out of I/O buffers"));

    let argv = match semihosting::experimental::env::args::<512>() {
        Ok(a) => a,
        Err(_) => fail("cannot read the command line"),
    };
    let mut words = [""; 32];
    let mut n_words = 0;
    for a in &argv {
        let Ok(a) = a else {
            fail("command line is not UTF-8")
        };
        if let Some(slot) = words.get_mut(n_words) {
            *slot = a;
            n_words += 1;
        }
    }
    let args = parse_args(words.get(1..n_words).unwrap_or(&[]), pipe);

    let mut params = *pipe.params();
    if let Some(seed) = args.seed {
        params.seed = seed;
    }
    if pipe.set_params(params).is_err() {
        fail("invalid seed");
    }

    if let Some(bg) = args.background {
        let mut bg = Y4m::open(&Path::new(bg), io_buf()).unwrap_or_else(|e| fail(e));
        let mut n = 0u32;
        while let Some(f) = bg.next_frame(frame_buf).unwrap_or_else(|e| fail(e)) {
            if pipe.learn_background(&f).is_err() {
                fail("background frame refused by the pipeline");
            }
            n += 1;
        }
        println!("background_frames={}", n);
    }

    let mut clip = Y4m::open(&Path::new(args.clip), io_buf()).unwrap_or_else(|e| fail(e));
    println!("clip={}x{}", clip.width(), clip.height());
    let dir = args.out_dir;
    let mut tracks = FileOut::create(&Path::join(dir, "tracks.csv"), io_buf());
    let mut dets = FileOut::create(&Path::join(dir, "detections.csv"), io_buf());
    let mut motion = FileOut::create(&Path::join(dir, "motion.csv"), io_buf());
    let mut instr = FileOut::create(&Path::join(dir, "instructions.csv"), io_buf());
    let mut steps = (args.profile_every > 0)
        .then(|| FileOut::create(&Path::join(dir, "detect_steps.csv"), io_buf()));
    tracks.line(report::TRACKS_HEADER);
    dets.line(report::DETECTIONS_HEADER);
    motion.line(report::MOTION_HEADER);
    instr.line("frame,preprocess,motion,detect,track,other,total");
    if let Some(f) = steps.as_mut() {
        f.line("frame,canny,hough,gabor,segments,detect_stage,smooth,gradient,thresholds,classify,hysteresis");
    }
    let mut msteps = (args.profile_every > 0)
        .then(|| FileOut::create(&Path::join(dir, "motion_steps.csv"), io_buf()));
    if let Some(f) = msteps.as_mut() {
        f.line("frame,smooth0,build1,reduce,start,level0,level1,level2,level3,whole,motion_stage");
    }
    let mut mprof = profile::MotionProfile::new();

    let mut stack_used = setup_stack.high_water().used;
    let mut step_stack = StageStack::default();
    let ingest = pipe.params().ingest;
    let mut frames = 0u64;
    let mut sum = Split::default();
    let mut max_total = 0u64;
    while frames < args.max_frames {
        let Some(f) = clip.next_frame(frame_buf).unwrap_or_else(|e| fail(e)) else {
            break;
        };
        let (out, split, st) = timed_step(pipe, &clock, &f, stack::sp());
        for (m, x) in step_stack.stage.iter_mut().zip(st.stage) {
            *m = (*m).max(x);
        }
        step_stack.rest = step_stack.rest.max(st.rest);
        step_stack.base_used = step_stack.base_used.max(st.base_used);
        // what the firmware needs around `step` (report writing, profile)
        let rest = stack::Probe::paint();
        let Some(out) = out else {
            fail("frame refused by the pipeline")
        };
        let rows = report::write_tracks(&mut tracks, out, &ingest)
            .and(report::write_detections(&mut dets, out, &ingest))
            .and(report::write_motion(&mut motion, out, &ingest));
        if rows.is_err() {
            fail("cannot write the output files");
        }
        instr.fmt(format_args!(
            "{},{},{},{},{},{},{}\n",
            out.frame,
            split.stage[0],
            split.stage[1],
            split.stage[2],
            split.stage[3],
            split.other,
            split.total
        ));
        let (w, h) = (out.width, out.height);
        if let Some(f) = steps.as_mut().filter(|_| frames % args.profile_every == 0) {
            let Ok(img) = ImageView::new(pipe.preprocessed(), w, h) else {
                fail("preprocessed frame has the wrong size")
            };
            let p = &pipe.params().detect;
            let d = profile::detect_split(img, p, prof_words, prof_bytes, &clock);
            let c = d.canny_phases;
            f.fmt(format_args!(
                "{},{},{},{},{},{},{},{},{},{},{}\n",
                frames,
                d.canny,
                d.hough,
                d.gabor,
                d.segments,
                split.stage[2],
                c[0],
                c[1],
                c[2],
                c[3],
                c[4]
            ));
        }
        if args.profile_every > 0 {
            // every frame, so that the profile's estimator keeps the pipeline's state
            let p = &pipe.params().flow;
            let m = mprof.estimate(
                pipe.preprocessed(),
                w,
                h,
                p,
                prof_prev,
                prof_words,
                prof_bytes,
                &clock,
            );
            if let (Some(f), Some(m)) = (
                msteps.as_mut().filter(|_| frames % args.profile_every == 0),
                m,
            ) {
                let [s0, b1, rd, st, l0, l1, l2, l3] = m.phases;
                f.fmt(format_args!(
                    "{},{},{},{},{},{},{},{},{},{},{}\n",
                    frames, s0, b1, rd, st, l0, l1, l2, l3, m.whole, split.stage[1]
                ));
            }
        }
        for (s, x) in sum.stage.iter_mut().zip(split.stage) {
            *s += x;
        }
        sum.other += split.other;
        sum.total += split.total;
        max_total = max_total.max(split.total);
        frames += 1;
        stack_used = stack_used.max(rest.high_water().used);
    }
    tracks.finish();
    dets.finish();
    motion.finish();
    instr.finish();
    if let Some(f) = msteps {
        f.finish();
    }
    if let Some(f) = steps {
        f.finish();
    }

    let per = |x: u64| x.checked_div(frames).unwrap_or(0);
    println!("frames={}", frames);
    println!("instructions_total={}", sum.total);
    println!("instructions_per_frame_mean={}", per(sum.total));
    println!("instructions_per_frame_max={}", max_total);
    println!("preprocess_per_frame_mean={}", per(sum.stage[0]));
    println!("motion_per_frame_mean={}", per(sum.stage[1]));
    println!("detect_per_frame_mean={}", per(sum.stage[2]));
    println!("track_per_frame_mean={}", per(sum.stage[3]));
    println!("other_per_frame_mean={}", per(sum.other));
    println!("state_bytes={}", core::mem::size_of::<Compact>());
    let deepest = step_stack
        .stage
        .iter()
        .fold(step_stack.rest, |a, &b| a.max(b));
    // the deepest point of `step` is also the deepest of the whole stack when it
    // happens inside it: add `timed_step`'s base depth
    stack_used = stack_used.max(deepest + step_stack.base_used);
    println!("stack_bytes={}", stack_used);
    println!("stack_step_bytes={}", deepest);
    println!(
        "stack_stage_bytes=preprocess:{},motion:{},detect:{},track:{},rest:{}",
        step_stack.stage[0],
        step_stack.stage[1],
        step_stack.stage[2],
        step_stack.stage[3],
        step_stack.rest
    );
    println!("stack_capacity_bytes={}", setup_stack.high_water().capacity);
    let t = pipe.totals();
    println!(
        "counters=no_motion:{},candidates:{},dropped:{},spawned:{},removed:{},merged:{},pool_full:{}",
        t.no_motion,
        t.detect.candidates,
        t.detect.dropped,
        t.track.spawned,
        t.track.removed,
        t.track.merged,
        t.track.pool_full
    );
    println!("done");
    semihosting::process::exit(0)
}

/// One `step_probed`, with the instructions spent in each stage and the stack each
/// stage needed below `base`, the caller's stack pointer (so this function's own
/// frame, into which the compiler inlines much of `step`, counts too).
///
/// The probe repaints the stack after each stage, so each stage's deepest point is
/// found; the painting and the stack scans run between two clock readings that the
/// instruction counts leave out.
#[inline(never)]
fn timed_step<'p>(
    pipe: &'p mut Compact,
    clock: &Clock,
    frame: &Frame<'_>,
    base: usize,
) -> (Option<&'p snowline_core::Output>, Split, StageStack) {
    let mut split = Split::default();
    let mut stack = StageStack {
        base_used: stack::top().saturating_sub(base),
        ..StageStack::default()
    };
    let depth = |h: stack::HighWater| base.saturating_sub(h.lowest);
    let mut probe = stack::Probe::paint();
    let mut excluded = 0;
    let start = clock.now();
    let mut last = start;
    let out = pipe.step_probed(frame, |s| {
        let now = clock.now();
        let i = match s {
            Stage::Preprocess => 0,
            Stage::Motion => 1,
            Stage::Detect => 2,
            Stage::Track => 3,
            _ => return,
        };
        if let Some(x) = split.stage.get_mut(i) {
            *x += clock.instructions(last, now);
        }
        if let Some(x) = stack.stage.get_mut(i) {
            *x = (*x).max(depth(probe.high_water()));
        }
        probe = stack::Probe::paint();
        last = clock.now();
        excluded += clock.instructions(now, last);
    });
    let end = clock.now();
    stack.rest = depth(probe.high_water());
    split.total = clock.instructions(start, end).saturating_sub(excluded);
    split.other = split.total.saturating_sub(split.stage.iter().sum());
    (out.ok(), split, stack)
}

fn parse_args<'a>(words: &[&'a str], pipe: &mut Compact) -> Args<'a> {
    let mut args = Args {
        clip: "",
        out_dir: "",
        background: None,
        seed: None,
        max_frames: u64::MAX,
        profile_every: 0,
    };
    let mut positional = 0;
    for &w in words {
        if let Some(v) = w.strip_prefix("bg=") {
            args.background = Some(v);
        } else if let Some(v) = w.strip_prefix("seed=") {
            args.seed = Some(
                v.parse()
                    .unwrap_or_else(|_| fail("seed=N: N is not a number")),
            );
        } else if let Some(v) = w.strip_prefix("frames=") {
            args.max_frames = v
                .parse()
                .unwrap_or_else(|_| fail("frames=N: N is not a number"));
        } else if let Some(v) = w.strip_prefix("profile=") {
            args.profile_every = v
                .parse()
                .unwrap_or_else(|_| fail("profile=N: N is not a number"));
        } else if let Some(v) = w.strip_prefix("set=") {
            let Some((key, value)) = v.split_once('=') else {
                fail("set=section.field=value")
            };
            let Some((section, field)) = key.split_once('.') else {
                fail("set=section.field=value")
            };
            let Ok(value) = value.parse::<f64>() else {
                fail("set=section.field=value: value is not a number")
            };
            if pipe.set(section, field, value).is_err() {
                fail("set=: unknown or invalid parameter");
            }
        } else {
            match positional {
                0 => args.clip = w,
                1 => args.out_dir = w,
                _ => fail("too many arguments"),
            }
            positional += 1;
        }
    }
    if positional < 2 {
        fail("usage: CLIP.y4m OUT_DIR [bg=BG.y4m] [seed=N] [frames=N] [profile=N] [set=s.f=v]...");
    }
    args
}

/// Prints `error=...` and exits with status 1.
/// The core's square root (the FPU's `vsqrt.f32` on this target) against libm's
/// software `sqrtf`, which the host's `sqrtss` matches: both are correctly rounded, so
/// they must agree bit for bit. Checks 2^20 non-negative inputs spread evenly over the
/// bit patterns from +0 to +inf (subnormals included) and the last finite value, and
/// stops the firmware at the first difference. Returns how many were checked.
fn check_sqrt() -> u32 {
    const STEP: u32 = 0x7f80_0000 >> 20;
    let mut n = 0;
    let mut bits = 0u32;
    while bits <= 0x7f80_0000 {
        // (NaN inputs are left out: the FPU keeps a NaN's payload, as x86's `sqrtss`
        // does, where libm's software version returns the default NaN.)
        for b in [bits, bits | 1, bits.saturating_sub(1)] {
            if b > 0x7f80_0000 {
                continue;
            }
            let x = f32::from_bits(b);
            let (ours, reference) = (snowline_core::math::sqrt(x), libm::sqrtf(x));
            if ours.to_bits() != reference.to_bits() {
                println!(
                    "sqrt(0x{b:08x}) = 0x{:08x}, libm 0x{:08x}",
                    ours.to_bits(),
                    reference.to_bits()
                );
                fail("the core's square root differs from libm's on this target");
            }
            n += 1;
        }
        bits += STEP;
    }
    let x = f32::MAX;
    if snowline_core::math::sqrt(x).to_bits() != libm::sqrtf(x).to_bits() {
        fail("the core's square root differs from libm's at f32::MAX");
    }
    n + 1
}

fn fail(msg: &str) -> ! {
    println!("error={}", msg);
    semihosting::process::exit(1)
}
