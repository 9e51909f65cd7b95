//! The display-time query through the C functions and [`LiveTracker`]: the head joint is where
//! the pushed head is (every joint set), joints not produced are not valid, the skeleton and its
//! generation, and bad arguments refused with a status and a message.

mod common;

use std::ffi::{CStr, CString};

use common::*;
use hmd2_ffi::*;

const NS: i64 = 1_000_000_000;

fn head_index(t: &LiveTracker, set: Hmd2JointSet) -> usize {
    let h = t.skeleton().head() as i32;
    t.joint_sources(set).iter().position(|&s| s == h).expect("every set has the head")
}

#[test]
fn the_head_joint_is_within_1_mm_of_the_pushed_head_in_every_set() {
    let t = LiveTracker::new(&tiny(), &LiveConfig { latency: Some(10), ..Default::default() }).unwrap();
    let (poses, points) = walk(600, 5);
    t.push_points(points).unwrap();
    let stage = y_up();
    #[allow(non_snake_case)]
    let T_device_head = hmd2_core::calibration::default_T_device_head();
    // Samples at 90 Hz-ish irregular times (the tracker resamples), 60 Hz poses interpolated.
    let mut times = Vec::new();
    let (mut checked, mut active) = (0, 0);
    let mut worst = 0.0f32;
    let mut check = |tq: i64, pq: hmd2_core::Iso3| {
        let want = (stage * (pq * T_device_head)).translation;
        for set in Hmd2JointSet::all() {
            let mut out = vec![Hmd2JointLocation::default(); t.joint_count(set)];
            let mut info = Hmd2LocateInfo::default();
            t.locate(tq, set, &mut out, &mut info).unwrap();
            checked += 1;
            if info.is_active == 0 {
                assert!(out.iter().all(|j| j.location_flags == 0));
                continue;
            }
            active += 1;
            let hi = head_index(&t, set);
            assert_eq!(out[hi].location_flags, 0xF, "the head is valid and tracked");
            worst = worst.max(out[hi].pose.to_iso().translation.distance(want));
            assert_eq!(info.head_extrapolation_ns, 0);
            for (k, j) in out.iter().enumerate() {
                if k != hi {
                    assert_ne!(j.location_flags & 0xC, 0xC, "only the head is tracked");
                }
            }
        }
    };
    for (i, p) in poses.iter().enumerate() {
        let t_ns = 5 * NS + i as i64 * NS / 60 + (i as i64 % 3) * 1_000_000;
        t.push_head_pose(t_ns, *p, 1.0).unwrap();
        times.push((t_ns, *p));
        if i % 7 == 0 {
            // While streaming: the newest sample (past the finalised frames).
            check(t_ns, *p);
        }
        // Paced so that the worker finalises frames while the queries run.
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    t.flush().unwrap();
    // After the flush: every frame finalised; the head at every 5th pushed sample's time.
    for &(tq, pq) in times.iter().step_by(5) {
        check(tq, pq);
    }
    eprintln!("{checked} queries, {active} with a body; head joint vs pushed head: at most {worst:e} m");
    assert!(active > 200, "{active} queries had a body");
    assert!(worst < 1e-3, "the head joint is {worst} m from the pushed head");
}

#[test]
fn later_display_times_extrapolate_and_say_so() {
    let t = LiveTracker::new(&tiny(), &LiveConfig { latency: Some(10), ..Default::default() }).unwrap();
    let (poses, _) = walk(240, 9);
    for (i, p) in poses.iter().enumerate() {
        t.push_head_pose(i as i64 * NS / 60, *p, 1.0).unwrap();
    }
    t.flush().unwrap();
    let last = (poses.len() as i64 - 1) * NS / 60;
    let mut out = [Hmd2JointLocation::default(); 84];
    let mut info = Hmd2LocateInfo::default();
    t.locate(last + 30_000_000, Hmd2JointSet::XrMetaFullBody, &mut out, &mut info).unwrap();
    assert_eq!(info.is_active, 1);
    assert_eq!(info.head_extrapolation_ns, 30_000_000);
    assert_eq!(info.newest_frame_ns, last, "flush finalised every frame");
    assert_eq!(info.body_extrapolation_ns, 30_000_000);
    // Far ahead: the head extrapolation stops at MAX_HEAD_EXTRAPOLATION_S.
    t.locate(last + 5 * NS, Hmd2JointSet::XrMetaFullBody, &mut out, &mut info).unwrap();
    assert_eq!(info.head_extrapolation_ns, (MAX_HEAD_EXTRAPOLATION_S * 1e9) as i64);
    // Fingers are not produced; the legs are.
    assert_eq!(out[20].location_flags, 0, "LEFT_HAND_THUMB_METACARPAL");
    assert_eq!(out[71].location_flags, 0x3, "LEFT_LOWER_LEG");
}

#[test]
fn skeleton_and_body_height() {
    let t = LiveTracker::new(&tiny(), &LiveConfig::default()).unwrap();
    let mut sk = vec![Hmd2SkeletonJoint::default(); 70];
    let g0 = t.get_skeleton(Hmd2JointSet::XrFbBody, &mut sk).unwrap();
    assert_eq!(sk[7].joint, 7);
    assert_eq!(sk[7].parent_joint, 6, "HEAD's parent is NECK");
    assert_eq!(sk[20].parent_joint, -1, "a finger joint: not produced");
    let h0 = t.body_height();
    assert!((1.3..2.1).contains(&h0), "the mean skeleton stands {h0} m");
    let bone = |sk: &[Hmd2SkeletonJoint]| sk[7].pose.to_iso().translation.distance(sk[6].pose.to_iso().translation);
    let b0 = bone(&sk);
    t.set_body_height(h0 * 1.1).unwrap();
    t.flush().unwrap();
    let g1 = t.get_skeleton(Hmd2JointSet::XrFbBody, &mut sk).unwrap();
    assert_eq!(g1, g0 + 1, "the skeleton generation counts the change");
    assert!((t.body_height() - h0 * 1.1).abs() < 1e-4);
    assert!((bone(&sk) / b0 - 1.1).abs() < 1e-4, "bones scale with the height");
    assert!(matches!(t.set_body_height(7.0), Err(FfiError::InvalidArgument { .. })));
}

fn last_error() -> String {
    unsafe { CStr::from_ptr(hmd2_last_error_message()) }.to_string_lossy().into_owned()
}

#[test]
fn the_c_functions_refuse_bad_arguments() {
    unsafe {
        assert_eq!(hmd2_abi_version(), HMD2_ABI_VERSION);
        let mut cfg = std::mem::zeroed::<Hmd2Config>();
        assert_eq!(hmd2_config_default(&mut cfg), Hmd2Status::Ok);
        let mut tr: *mut Hmd2Tracker = std::ptr::null_mut();
        // A folder that is not a package.
        let bad = CString::new("/nonexistent/package").unwrap();
        assert_eq!(hmd2_tracker_create(bad.as_ptr(), &cfg, &mut tr), Hmd2Status::Package);
        assert!(tr.is_null());
        assert!(last_error().contains("/nonexistent/package"), "{}", last_error());
        assert_eq!(hmd2_tracker_create(std::ptr::null(), &cfg, &mut tr), Hmd2Status::NullArgument);
        let mut wrong = cfg;
        wrong.abi_version = 99;
        let dir = CString::new(tiny().to_str().unwrap()).unwrap();
        assert_eq!(hmd2_tracker_create(dir.as_ptr(), &wrong, &mut tr), Hmd2Status::InvalidArgument);
        assert!(last_error().contains("abi_version"));
        assert_eq!(hmd2_tracker_create(dir.as_ptr(), &cfg, &mut tr), Hmd2Status::Ok, "{}", last_error());
        assert!(!tr.is_null());

        let pose = Hmd2Posef::IDENTITY;
        assert_eq!(hmd2_push_head_pose(tr, 10, &pose, 1.0), Hmd2Status::Ok);
        assert_eq!(hmd2_push_head_pose(tr, 10, &pose, 1.0), Hmd2Status::InvalidArgument, "time not after");
        let mut nan = pose;
        nan.position.x = f32::NAN;
        assert_eq!(hmd2_push_head_pose(tr, 20, &nan, 1.0), Hmd2Status::InvalidArgument);
        let mut unnormalised = pose;
        unnormalised.orientation.w = 2.0;
        assert_eq!(hmd2_push_head_pose(tr, 20, &unnormalised, 1.0), Hmd2Status::InvalidArgument);
        assert_eq!(hmd2_push_head_pose(tr, 20, std::ptr::null(), 1.0), Hmd2Status::NullArgument);
        assert_eq!(hmd2_push_head_pose(std::ptr::null_mut(), 20, &pose, 1.0), Hmd2Status::NullArgument);
        assert_eq!(
            hmd2_push_points(tr, 5, std::ptr::null(), std::ptr::null(), std::ptr::null()),
            Hmd2Status::NullArgument
        );
        let inf = [f32::INFINITY; 3];
        assert_eq!(
            hmd2_push_points(tr, 1, inf.as_ptr(), std::ptr::null(), std::ptr::null()),
            Hmd2Status::InvalidArgument
        );

        let mut out = [Hmd2JointLocation::default(); 84];
        let mut info = Hmd2LocateInfo::default();
        assert_eq!(hmd2_locate(tr, 20, 4, out.as_mut_ptr(), 84, &mut info), Hmd2Status::InvalidArgument);
        assert!(last_error().contains("joint_set"));
        assert_eq!(hmd2_locate(tr, 20, 1, out.as_mut_ptr(), 69, &mut info), Hmd2Status::BufferTooSmall);
        assert_eq!(hmd2_locate(tr, 20, 1, std::ptr::null_mut(), 70, &mut info), Hmd2Status::NullArgument);
        // Before any frame is finalised: success, nothing valid.
        assert_eq!(hmd2_locate(tr, 20, 2, out.as_mut_ptr(), 84, std::ptr::null_mut()), Hmd2Status::Ok);
        assert_eq!(hmd2_locate(tr, 20, 2, out.as_mut_ptr(), 84, &mut info), Hmd2Status::Ok);
        assert_eq!(info.is_active, 0);
        assert!(out.iter().all(|j| j.location_flags == 0));
        assert_eq!(hmd2_joint_count(tr, 0), 23);
        assert_eq!(hmd2_joint_count(tr, 1), 70);
        assert_eq!(hmd2_joint_count(tr, 2), 84);
        assert_eq!(hmd2_joint_count(tr, 3), 24);
        assert_eq!(hmd2_joint_count(tr, 9), 0);
        assert_eq!(hmd2_set_body_height(tr, -1.0), Hmd2Status::InvalidArgument);
        let mut t_ns = 0;
        assert_eq!(hmd2_next_frame(tr, 0, out.as_mut_ptr(), 84, &mut t_ns), Hmd2Status::NoFrame);
        hmd2_tracker_destroy(tr);
        hmd2_tracker_destroy(std::ptr::null_mut());
    }
}
