//! The streaming path allocates nothing per pushed frame: a counting global allocator around
//! `Tracker::push`, over a walk through a scene. Pushes that run a window (and the rare ones that
//! rebuild the scene index) may allocate; they are counted and reported, not asserted.
//! (Own test binary: the allocator is process-wide.)

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

use common::*;
use hmd2_infer::tracker::{Tracker, TrackerConfig};

/// Counts allocations made by the thread that switched counting on (ONNX Runtime's own threads
/// and C++ heap do not go through Rust's allocator; the engine's Rust side does).
struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNTING.with(|c| c.get()) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        System.alloc(layout)
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        System.alloc_zeroed(layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        System.realloc(ptr, layout, new_size)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f` on this thread.
fn allocations<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, ALLOCATIONS.load(Ordering::Relaxed) - before)
}

#[test]
fn no_allocation_per_pushed_frame_between_windows() {
    let (poses, points) = walk(1200, 21);
    let samples = samples(&poses);
    let mut t = Tracker::new(engine(1), TrackerConfig { latency: Some(10), ..Default::default() }).unwrap();
    t.add_points(&points);
    let mut out = Vec::with_capacity(1024);
    // Warm up: the first windows size the buffers, queues and history.
    let warm = 240;
    for s in &samples[..warm] {
        t.push(s.clone()).unwrap();
        t.drain_into(&mut out);
        out.clear();
    }
    let (mut quiet, mut quiet_allocs, mut windows, mut window_allocs, mut rebuilds, mut rebuild_allocs) =
        (0u64, 0u64, 0u64, 0u64, 0u64, 0u64);
    let mut worst_quiet = 0;
    for s in &samples[warm..] {
        let s = s.clone();
        let (w0, r0) = (t.engine().timings().windows, t.stats().scene_rebuilds);
        let (r, n) = allocations(|| t.push(s));
        r.unwrap();
        let (ran_window, rebuilt) = (t.engine().timings().windows > w0, t.stats().scene_rebuilds > r0);
        if ran_window {
            windows += 1;
            window_allocs += n;
        } else if rebuilt {
            rebuilds += 1;
            rebuild_allocs += n;
        } else {
            quiet += 1;
            quiet_allocs += n;
            worst_quiet = worst_quiet.max(n);
        }
        t.drain_into(&mut out);
        out.clear();
    }
    eprintln!(
        "pushes without a window: {quiet}, {quiet_allocs} allocations; with a window: {windows}, {} allocations \
         per window; with a scene-index rebuild: {rebuilds}, {rebuild_allocs} allocations",
        window_allocs / windows.max(1)
    );
    assert!(windows >= 90, "h = 10 over {} pushes gives windows: {windows}", samples.len() - warm);
    assert!(quiet >= 700, "{quiet} pushes without a window");
    assert!(t.engine().timings().pc_encoder > std::time::Duration::ZERO, "the scene's grids were encoded");
    assert_eq!(quiet_allocs, 0, "a push without a window allocated (at most {worst_quiet} in one push)");
}
