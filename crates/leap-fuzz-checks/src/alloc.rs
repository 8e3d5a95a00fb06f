//! A global allocator that remembers the largest single allocation made on the
//! current thread, so a check can assert that a parser never allocates far
//! more than its input justifies (a corrupt length field must not reserve
//! gigabytes). libFuzzer's own `-malloc_limit_mb` needs a sanitizer build; this
//! works in plain builds and in the stable replay test too.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
    static INSTALLED: Cell<bool> = const { Cell::new(false) };
}

/// Install with `#[global_allocator] static A: PeakAlloc = PeakAlloc;`.
pub struct PeakAlloc;

fn note(size: usize) {
    // `try_with`: allocations during thread teardown must not panic.
    let _ = LARGEST.try_with(|l| {
        if size > l.get() {
            l.set(size);
        }
    });
    let _ = INSTALLED.try_with(|i| i.set(true));
}

unsafe impl GlobalAlloc for PeakAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Runs `f` and returns its result with the largest single allocation (bytes)
/// it made on this thread; 0 when [`PeakAlloc`] is not the global allocator.
pub fn largest_allocation<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = LARGEST.with(|l| l.replace(0));
    let r = f();
    let peak = LARGEST.with(|l| l.get());
    LARGEST.with(|l| l.set(before.max(peak)));
    (r, peak)
}

/// Whether [`PeakAlloc`] has seen an allocation on this thread (the replay test
/// checks it, so the allocation bound cannot pass vacuously).
pub fn installed() -> bool {
    let v: Vec<u8> = Vec::with_capacity(64);
    drop(std::hint::black_box(v));
    INSTALLED.with(|i| i.get())
}

/// Runs `f` and panics if any single allocation exceeded `limit` bytes;
/// `what` names the parser in the message.
pub fn bounded<R>(what: &str, input_len: usize, limit: usize, f: impl FnOnce() -> R) -> R {
    let (r, peak) = largest_allocation(f);
    assert!(
        peak <= limit,
        "{what}: one allocation of {peak} bytes for an input of {input_len} bytes (limit {limit})"
    );
    r
}
