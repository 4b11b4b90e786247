//! A global allocator that counts allocations and frees on the threads that turn it on,
//! for the tests that prove a path allocates nothing (other threads allocate freely).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// Install with `#[global_allocator] static GLOBAL: CountingAllocator = CountingAllocator;`.
pub struct CountingAllocator;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static FREES: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: every call is forwarded unchanged to the system allocator; the counters are
// thread-local cells that never allocate.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.with(|a| a.set(a.get() + 1));
        }
        // SAFETY: the caller's layout, passed on as GlobalAlloc::alloc requires.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if COUNTING.with(Cell::get) {
            FREES.with(|f| f.set(f.get() + 1));
        }
        // SAFETY: `ptr` came from `alloc` above with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.with(|a| a.set(a.get() + 1));
            FREES.with(|f| f.set(f.get() + 1));
        }
        // SAFETY: `ptr` came from this allocator with `layout`, as realloc requires.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Allocations and frees on this thread since [`Allocations::start`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Allocations {
    pub allocations: u64,
    pub frees: u64,
}

impl Allocations {
    /// Starts counting on this thread (from zero).
    pub fn start() {
        ALLOCATIONS.with(|a| a.set(0));
        FREES.with(|f| f.set(0));
        COUNTING.with(|c| c.set(true));
    }

    /// Counts what `f` allocates and frees on this thread, on top of what was counted.
    pub fn during<T>(f: impl FnOnce() -> T) -> T {
        COUNTING.with(|c| c.set(true));
        let value = f();
        COUNTING.with(|c| c.set(false));
        value
    }

    /// Forgets what was counted (and counts nothing until asked).
    pub fn reset() {
        COUNTING.with(|c| c.set(false));
        ALLOCATIONS.with(|a| a.set(0));
        FREES.with(|f| f.set(0));
    }

    /// What was counted so far; counting goes on.
    pub fn now() -> Self {
        Self {
            allocations: ALLOCATIONS.with(Cell::get),
            frees: FREES.with(Cell::get),
        }
    }

    /// Stops counting on this thread and returns the counts.
    pub fn stop() -> Self {
        COUNTING.with(|c| c.set(false));
        Self::now()
    }
}
