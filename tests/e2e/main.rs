//! End-to-end tests: engine numbers against independent references, scripts, the book.

mod bad_input;
mod book;
mod collision;
mod csm;
mod diagnostics;
mod dsl;
mod ecosystem;
mod examples;
mod exec;
mod fuzz;
mod goals;
mod handover;
mod kinematics;
mod layering;
mod limits;
mod modelling;
mod planning;
mod planning_by_hand;
mod recording;
mod sandbox;
mod shortening;
mod stacking;
mod stratified;
mod tick;
mod timing;
mod two_boxes;
mod urdf;
mod vergence;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::PathBuf;

/// Counts allocations made by the current thread, so a test can show that a hot path
/// allocates nothing while other tests run in parallel.
struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by this thread so far.
pub fn allocations() -> usize {
    ALLOCATIONS.with(|a| a.get())
}

/// The repository's root folder.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A file of the repository.
pub fn file(rel: &str) -> PathBuf {
    root().join(rel)
}
