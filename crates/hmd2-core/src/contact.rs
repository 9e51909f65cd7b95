//! Floor contact: the environment constraint a generated body must meet once the floor is known.
//! [`floor_from_points`] finds the floor in the SLAM points; [`lift_feet_to_floor`] enforces it. A foot below the floor is lifted onto it by
//! two-bone IK of its leg (hip fixed, knee bent in the leg's own plane, the foot's global
//! orientation kept), so the pelvis, the trunk and the head stitched to the measured head do not
//! move. Feet above the floor are left alone: only penetration is certainly wrong.
//!
//! Units: metres, world Z up. Works on [`crate::Motion`]s with any skeleton whose
//! [`crate::JointGroups::feet`] name the ankle (and optionally toe) joints of two-bone legs.

use glam::{Quat, Vec3};

use crate::error::{Error, ErrorKind, Result};
use crate::kinematics::forward_kinematics_into;
use crate::motion::Motion;
use crate::skeleton::Skeleton;
use crate::transform::Iso3;

/// The floor seen in the points: the densest 2 cm height bin among the points more than 0.8 m
/// below the lowest head position and less than 3 m below it (semi-dense SLAM sees much of the
/// floor, and a person's eyes are at least 0.8 m above it unless they lie down). `None` with
/// fewer than 20 such points. World Z up, metres.
#[allow(non_snake_case)]
pub fn floor_from_points(points: &[Vec3], T_world_head: &[Iso3]) -> Option<f32> {
    let head_min = T_world_head.iter().map(|t| t.translation.z).fold(f32::INFINITY, f32::min);
    let below: Vec<f32> =
        points.iter().map(|p| p.z).filter(|&z| z.is_finite() && z < head_min - 0.8 && z > head_min - 3.0).collect();
    if below.len() < 20 {
        return None;
    }
    let lo = below.iter().copied().fold(f32::INFINITY, f32::min);
    let mut bins = vec![0u32; ((head_min - lo) / 0.02) as usize + 2];
    for z in &below {
        bins[((z - lo) / 0.02) as usize] += 1;
    }
    let best = (0..bins.len()).max_by_key(|&i| bins[i])?;
    Some(lo + (best as f32 + 0.5) * 0.02)
}

/// One leg's joints: hip (upper leg), knee, ankle, and the ankle's descendants among the feet
/// (toes), whose lowest point must stay above the floor.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Leg {
    /// The upper-leg joint (index into the skeleton).
    pub hip: usize,
    /// The knee (lower-leg) joint.
    pub knee: usize,
    /// The ankle (foot) joint.
    pub ankle: usize,
    /// The ankle's descendants among the feet (toe joints), possibly none.
    pub toes: Vec<usize>,
}

/// The legs of a skeleton: each foot-group joint whose parent is not a foot joint is an ankle;
/// its parent is the knee, its grandparent the hip.
pub fn legs(skeleton: &Skeleton) -> Result<Vec<Leg>> {
    let feet = &skeleton.groups.feet;
    let mut out = Vec::new();
    for &ankle in feet {
        let parent = skeleton.joints.get(ankle).and_then(|j| j.parent);
        if parent.is_some_and(|p| feet.contains(&p)) {
            continue;
        }
        let knee = parent;
        let hip = knee.and_then(|k| skeleton.joints[k].parent);
        let (Some(knee), Some(hip)) = (knee, hip) else {
            return Err(Error::invalid(
                "floor contact",
                ErrorKind::Shape,
                format!("foot joint {ankle} of skeleton `{}` has no knee and hip above it", skeleton.name),
            ));
        };
        let toes = feet.iter().copied().filter(|&t| t != ankle && skeleton.is_descendant(t, ankle)).collect();
        out.push(Leg { hip, knee, ankle, toes });
    }
    if out.is_empty() {
        return Err(Error::invalid(
            "floor contact",
            ErrorKind::Empty,
            format!("skeleton `{}` names no feet", skeleton.name),
        ));
    }
    Ok(out)
}

/// What [`lift_feet_to_floor`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ContactStats {
    /// Leg-frames that were below the floor and lifted.
    pub lifted: usize,
    /// The largest lift (m).
    pub max_lift_m: f32,
}

/// Lifts every foot of `motion` that is below `floor_z` onto it (module docs), frame by frame,
/// in place. Only the hip, knee and ankle local rotations of a lifted leg change.
pub fn lift_feet_to_floor(motion: &mut Motion, floor_z: f32) -> Result<ContactStats> {
    if !floor_z.is_finite() {
        return Err(Error::invalid("floor contact", ErrorKind::NotFinite, format!("floor height {floor_z}")));
    }
    let legs = legs(&motion.skeleton)?;
    let j = motion.joints();
    let mut globals = vec![Iso3::IDENTITY; j];
    let mut stats = ContactStats::default();
    for f in 0..motion.frames() {
        let rotations = &mut motion.local_rotations[f * j..(f + 1) * j];
        forward_kinematics_into(
            &motion.skeleton,
            &motion.offsets,
            rotations,
            motion.root_translations[f],
            &mut globals,
        )?;
        for leg in &legs {
            let low =
                leg.toes.iter().map(|&t| globals[t].translation.z).fold(globals[leg.ankle].translation.z, f32::min);
            let lift = floor_z - low;
            if lift > 0.0 && lift.is_finite() {
                lift_leg(&motion.skeleton, leg, rotations, &globals, floor_z);
                stats.lifted += 1;
                stats.max_lift_m = stats.max_lift_m.max(lift);
            }
        }
    }
    Ok(stats)
}

/// Lifts one leg's lowest point onto `floor_z`, moving as little as possible: a toe below the
/// floor with the ankle above it is raised by turning the foot about the ankle (dorsiflexion);
/// an ankle below the floor is raised by two-bone IK (hip fixed, the foot's orientation kept),
/// because bending a nearly straight knee to shorten the leg by 1 cm moves the knee ~4 cm.
/// Rewrites the leg's local rotations in `rotations` from the frame's FK `globals` (not updated).
fn lift_leg(skeleton: &Skeleton, leg: &Leg, rotations: &mut [Quat], globals: &[Iso3], floor_z: f32) {
    let (k, a) = (globals[leg.knee], globals[leg.ankle]);
    if a.translation.z >= floor_z {
        let Some(&toe) =
            leg.toes.iter().min_by(|&&x, &&y| globals[x].translation.z.total_cmp(&globals[y].translation.z))
        else {
            return;
        };
        let v = globals[toe].translation - a.translation;
        let (len, axis) = (v.length(), v.cross(Vec3::Z));
        if len < 1e-4 || axis.length() < 1e-6 * len {
            return;
        }
        let elevation = |z: f32| (z / len).clamp(-1.0, 1.0).asin();
        let turn = elevation(floor_z - a.translation.z) - elevation(v.z);
        let foot = (Quat::from_axis_angle(axis.normalize(), turn) * a.rotation).normalize();
        rotations[leg.ankle] = (k.rotation.inverse() * foot).normalize();
        return;
    }
    let low = leg.toes.iter().map(|&t| globals[t].translation.z).fold(a.translation.z, f32::min);
    raise_ankle(skeleton, leg, rotations, globals, floor_z - low);
}

/// Two-bone IK: moves the ankle up by `lift` with the hip fixed and the foot's global
/// orientation kept.
fn raise_ankle(skeleton: &Skeleton, leg: &Leg, rotations: &mut [Quat], globals: &[Iso3], lift: f32) {
    let (h, k, a) = (globals[leg.hip], globals[leg.knee], globals[leg.ankle]);
    let (thigh, shin) = (k.translation - h.translation, a.translation - k.translation);
    let (l1, l2) = (thigh.length(), shin.length());
    let target = a.translation + Vec3::Z * lift;
    if l1 < 1e-4 || l2 < 1e-4 {
        return;
    }
    // Knee: the interior angle that puts the ankle at the target's distance from the hip.
    let reach = (target - h.translation).length().clamp((l1 - l2).abs() + 1e-4, l1 + l2 - 1e-4);
    let interior = |d: f32| ((l1 * l1 + l2 * l2 - d * d) / (2.0 * l1 * l2)).clamp(-1.0, 1.0).acos();
    let bend = interior((a.translation - h.translation).length()) - interior(reach);
    // Bend axis: the leg's plane; a straight leg bends about the foot's lateral axis.
    // (thigh × shin turns the shin backward, as a knee bends; for a straight leg, Z × the
    // foot's forward direction does the same.)
    let mut axis = thigh.cross(shin);
    if axis.length() < 1e-6 * l1 * l2 {
        let forward = leg.toes.first().map_or(Vec3::X, |&t| globals[t].translation - a.translation);
        axis = Vec3::Z.cross(forward);
        if axis.length() < 1e-9 {
            return;
        }
    }
    let r_knee = Quat::from_axis_angle(axis.normalize(), bend);
    let ankle_bent = k.translation + r_knee * shin;
    // Hip: swing the bent leg so the ankle lands on the target.
    let r_hip = Quat::from_rotation_arc((ankle_bent - h.translation).normalize(), (target - h.translation).normalize());
    let hip_global = (r_hip * h.rotation).normalize();
    let knee_global = (r_hip * r_knee * k.rotation).normalize();
    let parent = skeleton.joints[leg.hip].parent.map_or(Quat::IDENTITY, |p| globals[p].rotation);
    rotations[leg.hip] = (parent.inverse() * hip_global).normalize();
    rotations[leg.knee] = (hip_global.inverse() * knee_global).normalize();
    rotations[leg.ankle] = (knee_global.inverse() * a.rotation).normalize();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::Joint;

    /// A pelvis at 1 m with one leg of two 0.5 m bones and a 0.1 m toe.
    fn leg_motion(knee_bend: f32, root_z: f32) -> Motion {
        let j = |name: &str, parent: Option<usize>, o: [f32; 3]| Joint {
            name: name.into(),
            parent,
            offset: Vec3::from_array(o),
        };
        let mut s = Skeleton::new(
            "leg",
            vec![
                j("Hips", None, [0.0, 0.0, 0.0]),
                j("UpperLeg_L", Some(0), [0.0, 0.1, 0.0]),
                j("LowerLeg_L", Some(1), [0.0, 0.0, -0.5]),
                j("Foot_L", Some(2), [0.0, 0.0, -0.5]),
                j("Toes_L", Some(3), [0.1, 0.0, 0.0]),
                j("Head", Some(0), [0.0, 0.0, 0.7]),
            ],
            Quat::IDENTITY,
        )
        .unwrap();
        s.groups.feet = vec![3, 4];
        let mut r = vec![Quat::IDENTITY; 6];
        r[2] = Quat::from_rotation_y(knee_bend);
        r[3] = Quat::from_rotation_y(-knee_bend);
        let offsets = s.rest_offsets();
        Motion::new(s, offsets, 60.0, r, vec![Vec3::new(0.0, 0.0, root_z)]).unwrap()
    }

    #[test]
    fn legs_are_found_from_the_feet() {
        let m = leg_motion(0.2, 1.0);
        assert_eq!(legs(&m.skeleton).unwrap(), vec![Leg { hip: 1, knee: 2, ankle: 3, toes: vec![4] }]);
    }

    #[test]
    fn a_penetrating_foot_is_lifted_onto_the_floor_and_the_rest_stays() {
        for bend in [0.0f32, 0.3] {
            let mut m = leg_motion(bend, 1.0);
            let before = m.global_transforms();
            let floor = before[3].translation.z + 0.04; // the ankle is 4 cm below the floor
            let stats = lift_feet_to_floor(&mut m, floor).unwrap();
            assert_eq!(stats.lifted, 1);
            assert!((stats.max_lift_m - 0.04).abs() < 1e-5);
            let after = m.global_transforms();
            // The ankle rose by 4 cm straight up, the toes with it: the lowest point is on the floor.
            assert!((after[3].translation - (before[3].translation + Vec3::Z * 0.04)).length() < 1e-4, "bend {bend}");
            assert!((after[4].translation.z - floor).abs() < 1e-4);
            // The foot keeps its orientation; hips, head and bone lengths are untouched.
            assert!(crate::rotation::angle_between_rad(after[3].rotation, before[3].rotation) < 1e-4);
            for i in [0, 1, 5] {
                assert!((after[i].translation - before[i].translation).length() < 1e-6);
            }
            assert!(((after[3].translation - after[2].translation).length() - 0.5).abs() < 1e-5);
            // The knee bends forward (+X), as a knee does.
            assert!(after[2].translation.x > before[2].translation.x);
        }
    }

    #[test]
    fn a_toe_below_the_floor_is_lifted_by_turning_the_foot_only() {
        let mut m = leg_motion(0.3, 1.0);
        // Point the toe 30° down: it is 5 cm below the ankle.
        m.local_rotations[3] *= Quat::from_rotation_y(std::f32::consts::FRAC_PI_6);
        let before = m.global_transforms();
        let floor = before[4].translation.z + 0.02; // the toe is 2 cm below the floor, the ankle above it
        assert!(before[3].translation.z > floor);
        assert_eq!(lift_feet_to_floor(&mut m, floor).unwrap().lifted, 1);
        let after = m.global_transforms();
        assert!((after[4].translation.z - floor).abs() < 1e-4);
        for i in 0..4 {
            assert!((after[i].translation - before[i].translation).length() < 1e-6, "joint {i} moved");
        }
    }

    #[test]
    fn a_foot_above_the_floor_is_left_alone() {
        let mut m = leg_motion(0.3, 1.0);
        let before = m.local_rotations.clone();
        let floor = m.global_positions()[4].z - 0.01;
        assert_eq!(lift_feet_to_floor(&mut m, floor).unwrap().lifted, 0);
        assert_eq!(m.local_rotations, before);
    }

    #[test]
    fn the_floor_is_the_densest_layer_well_below_the_head() {
        let heads = [Iso3::from_translation(Vec3::new(0.0, 0.0, 1.6))];
        let mut pts: Vec<Vec3> =
            (0..200).map(|i| Vec3::new(i as f32 * 0.01, 0.0, 0.013 + (i % 3) as f32 * 0.002)).collect();
        // A table top (fewer points) and a ceiling-height shelf above the band are not the floor.
        pts.extend((0..100).map(|i| Vec3::new(i as f32 * 0.01, 1.0, 0.75)));
        pts.extend((0..300).map(|i| Vec3::new(i as f32 * 0.01, 2.0, 1.2)));
        let floor = floor_from_points(&pts, &heads).unwrap();
        assert!((floor - 0.015).abs() < 0.02, "{floor}");
        assert_eq!(floor_from_points(&pts[200..], &heads[..]).map(|f| (f - 0.75).abs() < 0.02), Some(true));
        assert_eq!(floor_from_points(&pts[..10], &heads), None);
    }

    #[test]
    fn a_non_finite_floor_is_an_error() {
        let mut m = leg_motion(0.3, 1.0);
        assert_eq!(lift_feet_to_floor(&mut m, f32::NAN).unwrap_err().kind(), Some(ErrorKind::NotFinite));
    }
}
