//! Named shapes of the pipeline state.
//!
//! | preset | max frame | `T_MAX` | for |
//! |---|---|---|---|
//! | [`Sd`] | 384x288 | 9 | de-interlaced SD video: NTSC 720x480 → 360x240, PAL 720x576 → 360x288 |
//! | [`Compact`] | 340x185 | 5 | the thesis's cropped frames; fits 1 MiB |
//! | [`Tiny`] | 64x48 | 3 | unit tests and fuzzing |
//!
//! [`Sd`] and [`Tiny`] keep the motion estimator's pyramid cache ([`cache_len`]); it
//! changes no output. All share `M_MAX` = 32 trackers of `N_PARTICLES` = 30 particles and `D_MAX`
//! detections. `memory_budget.md` derives every byte of each.

use crate::flow::cache_len;
use crate::pipeline::Pipeline;

/// `u32` scratch words for a `w`×`h` preset: the larger need of the stages that share
/// the arena (see `memory_budget.md`).
pub const fn scratch_words(w: usize, h: usize) -> usize {
    let a = crate::flow::scratch_words(w, h);
    let b = crate::detect::scratch_words(w, h);
    if a > b {
        a
    } else {
        b
    }
}

/// De-interlaced standard definition: up to 384x288, `T_MAX` = 9 (the default), with
/// the motion estimator's pyramid cache.
pub type Sd =
    Pipeline<384, 288, { 384 * 288 }, 9, { scratch_words(384, 288) }, { cache_len(384, 288) }>;

/// The thesis's 340x185 frames, `T_MAX` = 5: the preset the 1 MiB goal is about. It has
/// no pyramid cache (the cache's 3.7 bytes per pixel do not fit beside the state).
pub type Compact = Pipeline<340, 185, { 340 * 185 }, 5, { scratch_words(340, 185) }, 0>;

/// A tiny shape for unit tests and fuzzing: 64x48, `T_MAX` = 3, with the cache.
pub type Tiny = Pipeline<64, 48, { 64 * 48 }, 3, { scratch_words(64, 48) }, { cache_len(64, 48) }>;
