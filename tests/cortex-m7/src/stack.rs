//! The stack's high-water mark, by painting.
//!
//! cortex-m-rt puts the stack at the top of RAM (`_stack_start`) growing down towards
//! the end of the statics (`_stack_end`). At start-up every word between `_stack_end`
//! and a little below the current stack pointer is filled with a pattern; at the end,
//! the lowest word that no longer holds it is the deepest the stack ever reached.

const PATTERN: u32 = 0x5A5A_A5A5;
/// Words left unpainted right below the stack pointer, for `paint`'s own frame.
const MARGIN_WORDS: usize = 64;

extern "C" {
    static _stack_start: u32;
    static _stack_end: u32;
}

/// A painted stack.
pub struct Probe {
    bottom: *mut u32,
    top: usize,
}

/// What [`Probe::high_water`] found.
pub struct HighWater {
    /// Bytes of stack used, counted from its top (all frames, `main`'s included).
    pub used: usize,
    /// Bytes between the top of RAM and the end of the statics.
    pub capacity: usize,
    /// Address of the deepest word touched.
    pub lowest: usize,
}

/// The top of the stack (the end of RAM).
pub fn top() -> usize {
    (&raw const _stack_start) as usize
}

/// The current stack pointer.
#[inline(always)]
pub fn sp() -> usize {
    cortex_m::register::msp::read() as usize
}

impl Probe {
    /// Paints the free stack (everything below the caller's frame).
    #[inline(never)]
    #[allow(unsafe_code)]
    pub fn paint() -> Self {
        let bottom = (&raw const _stack_end).cast_mut();
        let top = top();
        let sp = sp();
        let end = sp.saturating_sub(4 * MARGIN_WORDS);
        let mut p = bottom;
        while (p as usize) < end {
            // SAFETY: `p` walks the words from the end of the statics (`_stack_end`, set
            // by the linker script) to below the live stack frames: memory that no Rust
            // object owns. No interrupt is enabled, so nothing else uses the stack.
            unsafe { p.write_volatile(PATTERN) };
            p = p.wrapping_add(1);
        }
        Self { bottom, top }
    }

    /// The deepest the stack reached since [`paint`](Self::paint).
    #[inline(never)]
    #[allow(unsafe_code)]
    pub fn high_water(&self) -> HighWater {
        let mut p = self.bottom;
        while (p as usize) < self.top {
            // SAFETY: `p` stays between `_stack_end` and `_stack_start`, RAM of this
            // program that holds only stack; reading a word of it has no side effect.
            let w = unsafe { p.read_volatile() };
            if w != PATTERN {
                break;
            }
            p = p.wrapping_add(1);
        }
        HighWater {
            used: self.top - p as usize,
            lowest: p as usize,
            capacity: self.top - self.bottom as usize,
        }
    }
}
