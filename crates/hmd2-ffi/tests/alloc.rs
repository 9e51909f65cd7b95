//! `locate` allocates nothing: a counting global allocator around `LiveTracker::locate` (and
//! `hmd2_locate`) on the querying thread while the worker thread runs windows (own test binary:
//! the allocator is process-wide; only the querying thread's allocations are counted).

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

use common::*;
use hmd2_ffi::*;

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

#[test]
fn locate_allocates_nothing_while_the_worker_runs_windows() {
    let t = LiveTracker::new(&tiny(), &LiveConfig { latency: Some(10), ..Default::default() }).unwrap();
    let (poses, points) = walk(1800, 2);
    t.push_points(points).unwrap();
    let mut out = [Hmd2JointLocation::default(); 84];
    let mut info = Hmd2LocateInfo::default();
    let (mut calls, mut active, mut allocs) = (0u64, 0u64, 0u64);
    let frames0 = t.frames_out().0;
    for (i, p) in poses.iter().enumerate() {
        let t_ns = i as i64 * 1_000_000_000 / 60;
        t.push_head_pose(t_ns, *p, 1.0).unwrap();
        // Paced so that the worker keeps up and finalises frames during the queries.
        std::thread::sleep(std::time::Duration::from_millis(2));
        for set in Hmd2JointSet::all() {
            let before = ALLOCATIONS.load(Ordering::Relaxed);
            COUNTING.with(|c| c.set(true));
            let r = t.locate(t_ns + 15_000_000, set, &mut out, &mut info);
            COUNTING.with(|c| c.set(false));
            allocs += ALLOCATIONS.load(Ordering::Relaxed) - before;
            r.unwrap();
            calls += 1;
            active += u64::from(info.is_active);
        }
    }
    let frames = t.frames_out().0 - frames0;
    t.flush().unwrap();
    eprintln!("{calls} locate calls ({active} with a body) while {frames} frames were finalised: {allocs} allocations");
    assert!(frames > 1000, "the worker finalised {frames} frames during the calls");
    assert!(active > calls / 2);
    assert_eq!(allocs, 0, "locate allocated");
}

#[test]
fn hmd2_locate_allocates_nothing() {
    use std::ffi::CString;
    unsafe {
        let mut cfg = std::mem::zeroed::<Hmd2Config>();
        hmd2_config_default(&mut cfg);
        let dir = CString::new(tiny().to_str().unwrap()).unwrap();
        let mut tr: *mut Hmd2Tracker = std::ptr::null_mut();
        assert_eq!(hmd2_tracker_create(dir.as_ptr(), &cfg, &mut tr), Hmd2Status::Ok);
        let (poses, _) = walk(240, 4);
        for (i, p) in poses.iter().enumerate() {
            let pose = Hmd2Posef::from_iso(p);
            assert_eq!(hmd2_push_head_pose(tr, i as i64 * 1_000_000_000 / 60, &pose, 1.0), Hmd2Status::Ok);
        }
        assert_eq!(hmd2_flush(tr), Hmd2Status::Ok);
        let mut out = [Hmd2JointLocation::default(); 84];
        let mut info = Hmd2LocateInfo::default();
        COUNTING.with(|c| c.set(true));
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        for k in 0..1000 {
            let s = hmd2_locate(tr, 3_000_000_000 + k * 1_000_000, 2, out.as_mut_ptr(), 84, &mut info);
            assert_eq!(s, Hmd2Status::Ok);
        }
        let n = ALLOCATIONS.load(Ordering::Relaxed) - before;
        COUNTING.with(|c| c.set(false));
        assert_eq!(info.is_active, 1);
        assert_eq!(n, 0, "hmd2_locate allocated");
        hmd2_tracker_destroy(tr);
    }
}
