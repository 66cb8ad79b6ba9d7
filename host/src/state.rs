//! Heap placement of the core's pipeline state.
//!
//! The state is megabytes: built on an ordinary stack (especially in debug builds, which
//! copy it several times while moving it into a `Box`) it would overflow. It is built
//! once on a short-lived thread with a large stack and handed back boxed; from then on
//! it never moves.

/// Builds `f()` on a thread with a 256 MiB stack (address space only; pages are touched
/// only as used) and returns it boxed.
pub fn boxed<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> Box<T> {
    std::thread::Builder::new()
        .name("snowline-alloc".into())
        .stack_size(256 << 20)
        .spawn(move || Box::new(f()))
        .expect("spawn the state-building thread")
        .join()
        .expect("state-building thread panicked")
}
