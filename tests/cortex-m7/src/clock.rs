//! Counting instructions with SysTick under QEMU's `-icount`.
//!
//! With `-icount shift=0` QEMU stops using the host's clock: its virtual clock advances
//! by exactly 2^0 = 1 ns for every guest instruction executed, and every emulated timer
//! counts that virtual clock. The mps2-an500 machine clocks the Cortex-M7 (and so
//! SysTick with `CLKSOURCE` = processor clock) at 25 MHz, so one SysTick tick is 40 ns
//! of virtual time: exactly [`INSTRUCTIONS_PER_TICK`] = 40 instructions. SysTick is a
//! 24-bit down-counter; differences are taken modulo 2^24, so one measured interval must
//! stay below 2^24 ticks (671 million instructions), far above a frame's stages.
//!
//! The resolution is one tick (40 instructions) per reading. [`Clock::calibrate`] checks
//! the whole chain at start-up against a loop whose instruction count is known from its
//! machine code. QEMU does not model the DWT cycle counter (`CYCCNT` reads 0), which is
//! why SysTick is used. On real hardware the same SysTick code counts core clock cycles
//! instead of instructions.

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;

/// Instructions per SysTick tick under `-icount shift=0`: 1 ns per instruction, and a
/// 25 MHz processor clock (`mps2-an500`'s SYSCLK) gives 40 ns per tick.
pub const INSTRUCTIONS_PER_TICK: u64 = 40;

const MASK: u32 = 0x00FF_FFFF;

/// SysTick, free-running over its full 24-bit range.
pub struct Clock {
    _syst: SYST,
}

/// The result of [`Clock::calibrate`].
pub struct Calibration {
    /// Instructions of the calibration loop, counted from its machine code.
    pub expected: u64,
    /// What the clock measured for it.
    pub measured: u64,
}

impl Clock {
    /// Takes SysTick and starts it counting processor clocks.
    pub fn start() -> Self {
        let Some(cp) = cortex_m::Peripherals::take() else {
            crate::fail("core peripherals already taken")
        };
        let mut syst = cp.SYST;
        syst.disable_interrupt();
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(MASK);
        syst.clear_current();
        syst.enable_counter();
        Self { _syst: syst }
    }

    /// The current count (it counts down).
    #[inline(always)]
    pub fn now(&self) -> u32 {
        SYST::get_current()
    }

    /// Instructions between two readings `earlier` and `later`.
    #[inline(always)]
    pub fn instructions(&self, earlier: u32, later: u32) -> u64 {
        u64::from(earlier.wrapping_sub(later) & MASK) * INSTRUCTIONS_PER_TICK
    }

    /// Measures a loop of 2 × `N` + 1 instructions (`N` iterations of `subs`/`bne`,
    /// one `mov` before them), minus the cost of two back-to-back readings.
    pub fn calibrate(&self) -> Calibration {
        const N: u32 = 1_000_000;
        let a = self.now();
        let b = self.now();
        let overhead = self.instructions(a, b);
        let start = self.now();
        spin(N);
        let end = self.now();
        Calibration {
            expected: 2 * u64::from(N) + 1,
            measured: self.instructions(start, end).saturating_sub(overhead),
        }
    }
}

/// Executes exactly `2 n + 1` instructions (for `n` ≥ 1).
#[inline(always)]
#[allow(unsafe_code)]
fn spin(n: u32) {
    // SAFETY: the assembly only counts a scratch register down to zero: it reads and
    // writes no memory, does not touch the stack, and leaves every other register and
    // the flags (declared clobbered by default) as Rust expects.
    unsafe {
        core::arch::asm!(
            "mov {k}, {n}",
            "2:",
            "subs {k}, {k}, #1",
            "bne 2b",
            n = in(reg) n,
            k = out(reg) _,
            options(nomem, nostack),
        );
    }
}
