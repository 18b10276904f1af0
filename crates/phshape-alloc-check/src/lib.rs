//! A counting global allocator for tests: how many heap allocations a closure makes on the
//! calling thread.
//!
//! Install it in a test crate with
//!
//! ```text
//! #[global_allocator]
//! static ALLOCATOR: phshape_alloc_check::Counting = phshape_alloc_check::Counting;
//! ```
//!
//! and measure with [`allocations_in`]. Counts are per thread, so the test harness and other
//! tests running in parallel never enter a measurement. It lives in its own crate because
//! the rest of the workspace forbids unsafe code, which a global allocator needs.

#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

/// The system allocator, counting the allocations and reallocations of a thread while
/// [`allocations_in`] runs on it.
pub struct Counting;

fn note() {
    // `try_with`: a thread being torn down has lost its counters; it is not measuring.
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        let _ = ALLOCATIONS.try_with(|a| a.set(a.get() + 1));
    }
}

// SAFETY: every call goes straight to `System` with the caller's arguments; the counters are
// const-initialized thread-local cells, which never allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: the caller's contract for `alloc` is passed on unchanged.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        // SAFETY: `ptr` and `layout` come from this allocator, which is `System`'s.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as for `realloc`.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Runs `f` and returns the heap allocations (and reallocations) it made on this thread,
/// with its result. Always zero unless [`Counting`] is the global allocator: check with
/// [`is_installed`] so that a zero cannot pass vacuously.
pub fn allocations_in<R>(f: impl FnOnce() -> R) -> (usize, R) {
    ALLOCATIONS.with(|a| a.set(0));
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (ALLOCATIONS.with(Cell::get), r)
}

/// Whether [`Counting`] counts: one boxed value must be seen.
pub fn is_installed() -> bool {
    let (count, b) = allocations_in(|| std::hint::black_box(Box::new(1u64)));
    drop(b);
    count == 1
}
