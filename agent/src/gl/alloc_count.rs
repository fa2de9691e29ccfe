//! A counting global allocator for tests and benches that prove a loop does not allocate (the
//! frame loop must not). It lives here because this is the agent's one module allowed unsafe
//! code. Install it in a test or bench binary:
//!
//! ```ignore
//! #[global_allocator]
//! static ALLOC: glperf_agent::gl::alloc_count::CountingAlloc = glperf_agent::gl::alloc_count::CountingAlloc;
//! ```
//!
//! Only Rust allocations are counted (the GL driver's C code calls malloc directly), per thread.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

/// The system allocator, counting allocations per thread.
pub struct CountingAlloc;

// SAFETY: every call is forwarded unchanged to the system allocator; the counter is a
// const-initialised thread-local Cell, whose access never allocates.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        // SAFETY: the caller upholds `alloc`'s contract.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations (including reallocations) made so far on this thread while [`CountingAlloc`] is
/// the global allocator; always 0 otherwise.
pub fn allocations() -> u64 {
    ALLOCS.with(|c| c.get())
}
