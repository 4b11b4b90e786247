//! rallyd's global allocator: the system's, except on the loop thread, whose small
//! allocations come from a pool set aside in the binary. rally's own code allocates
//! nothing in a tick; iceoryx2's publisher does — one reference-counted cell of a few
//! dozen bytes per sample loaned, freed as the sample is sent — and a call into the
//! system allocator can take a lock or fault a page in the middle of a tick. The pool
//! takes those instead: a lock-free stack of fixed blocks, no system call, no lock.
//!
//! What the loop thread still asks of the system (anything larger than a block, or the
//! pool run dry) is counted: [`loop_allocations`] is 0 in a healthy run (telemetry
//! shows it, tests/allocations.rs asserts it).
//!
//! Written by hand: the real-time allocators of the crates registry (TLSF and its
//! relatives) manage a pool for the whole process behind a lock or ask for a region at
//! run time; this is a static pool for one thread's few small cells, in 60 lines.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::{Cell, UnsafeCell};
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};

/// Install with `#[global_allocator] static GLOBAL: LoopAllocator = LoopAllocator;`.
pub struct LoopAllocator;

const BLOCK: usize = 128;
const BLOCKS: usize = 1024;
/// The end of the free list.
const NONE: u32 = BLOCKS as u32;

#[repr(C, align(64))]
struct Pool(UnsafeCell<[[u8; BLOCK]; BLOCKS]>);

// SAFETY: each block is handed to one owner at a time through the lock-free stack below.
unsafe impl Sync for Pool {}

static POOL: Pool = Pool(UnsafeCell::new([[0; BLOCK]; BLOCKS]));

/// The free list: NEXT[i] is the block after i; the head packs a tag (against ABA) in the
/// upper 32 bits and a block index in the lower.
static NEXT: [AtomicU32; BLOCKS] = free_list();
static HEAD: AtomicU64 = AtomicU64::new(0);

const fn free_list() -> [AtomicU32; BLOCKS] {
    let mut next = [const { AtomicU32::new(0) }; BLOCKS];
    let mut i = 0;
    while i < BLOCKS {
        next[i] = AtomicU32::new((i + 1) as u32);
        i += 1;
    }
    next
}

thread_local! {
    static ON_LOOP: Cell<bool> = const { Cell::new(false) };
    /// The loop thread's counts: system allocations and frees, pool blocks taken.
    static SYSTEM_ON_LOOP: Cell<u64> = const { Cell::new(0) };
    static POOL_ON_LOOP: Cell<u64> = const { Cell::new(0) };
}

/// Marks the calling thread as the loop's: from now on its small allocations come from
/// the pool, and what it asks of the system is counted.
pub fn mark_loop_thread() {
    ON_LOOP.with(|on| on.set(true));
}

/// Allocations and frees the calling (loop) thread made in the system allocator since it
/// was marked.
pub fn loop_allocations() -> u64 {
    SYSTEM_ON_LOOP.with(Cell::get)
}

/// Blocks the calling (loop) thread took from the pool since it was marked.
pub fn pool_allocations() -> u64 {
    POOL_ON_LOOP.with(Cell::get)
}

fn count(counter: &'static std::thread::LocalKey<Cell<u64>>) {
    counter.with(|c| c.set(c.get() + 1));
}

fn pop() -> Option<usize> {
    let mut head = HEAD.load(Ordering::Acquire);
    loop {
        let index = (head & 0xffff_ffff) as u32;
        if index == NONE {
            return None;
        }
        let next = NEXT[index as usize].load(Ordering::Relaxed);
        let tagged = ((head >> 32).wrapping_add(1) << 32) | u64::from(next);
        match HEAD.compare_exchange_weak(head, tagged, Ordering::AcqRel, Ordering::Acquire) {
            Ok(_) => return Some(index as usize),
            Err(now) => head = now,
        }
    }
}

fn push(index: usize) {
    let mut head = HEAD.load(Ordering::Acquire);
    loop {
        NEXT[index].store((head & 0xffff_ffff) as u32, Ordering::Relaxed);
        let tagged = ((head >> 32).wrapping_add(1) << 32) | index as u64;
        match HEAD.compare_exchange_weak(head, tagged, Ordering::AcqRel, Ordering::Acquire) {
            Ok(_) => return,
            Err(now) => head = now,
        }
    }
}

/// The pool block `ptr` points into, if it does.
fn block_of(ptr: *mut u8) -> Option<usize> {
    let start = POOL.0.get() as usize;
    let offset = (ptr as usize).checked_sub(start)?;
    (offset < BLOCK * BLOCKS).then_some(offset / BLOCK)
}

// SAFETY: pool blocks are BLOCK bytes, aligned to 64, handed out once until freed; all
// else is the system allocator's, called with the caller's own layout and pointer.
unsafe impl GlobalAlloc for LoopAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if ON_LOOP.with(Cell::get) {
            if layout.size() <= BLOCK
                && layout.align() <= 64
                && let Some(index) = pop()
            {
                count(&POOL_ON_LOOP);
                // SAFETY: index < BLOCKS, so the block lies inside the pool.
                return unsafe { (POOL.0.get() as *mut u8).add(index * BLOCK) };
            }
            count(&SYSTEM_ON_LOOP);
        }
        // SAFETY: the caller's layout, as GlobalAlloc::alloc requires.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if let Some(index) = block_of(ptr) {
            push(index);
            return;
        }
        if ON_LOOP.with(Cell::get) {
            count(&SYSTEM_ON_LOOP);
        }
        // SAFETY: `ptr` came from System.alloc with this layout (it is not a pool block).
        unsafe { System.dealloc(ptr, layout) }
    }
}
