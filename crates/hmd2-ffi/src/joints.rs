//! Joint sets: the package skeleton's own joints and the three OpenXR body-joint enums, and how a
//! package skeleton's joints map onto them (by joint name; the Bandai-Namco BVH names and the
//! Xsens names of [`hmd2_core::Skeleton::xsens23`] are both known).
//!
//! A joint of an OpenXR set that the package skeleton has no joint for (the fingers, the palms,
//! the wrist and ankle twists, the scapulae, the FB root, the BD hand ends, and spine joints the
//! skeleton does not have) is reported **not valid** (`locationFlags = 0`) rather than invented.

use hmd2_core::Skeleton;

use crate::xr_joints::{BD_BODY_JOINTS, FB_BODY_JOINTS, META_FULL_BODY_JOINTS};

/// Which joints [`crate::hmd2_locate`] and [`crate::hmd2_get_skeleton`] fill.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hmd2JointSet {
    /// The model package's skeleton, in its own joint order ([`crate::hmd2_joint_count`] joints).
    Native = 0,
    /// `XR_FB_body_tracking`'s `XrBodyJointFB` (70 joints: upper body and hands).
    XrFbBody = 1,
    /// `XR_META_body_tracking_full_body`'s `XrFullBodyJointMETA` (84 joints: FB's 70 and the legs).
    XrMetaFullBody = 2,
    /// `XR_BD_body_tracking`'s `XrBodyJointBD` (24 joints, SMPL order).
    XrBdBody = 3,
}

impl Hmd2JointSet {
    /// All sets, in enum order.
    pub fn all() -> [Hmd2JointSet; 4] {
        [Hmd2JointSet::Native, Hmd2JointSet::XrFbBody, Hmd2JointSet::XrMetaFullBody, Hmd2JointSet::XrBdBody]
    }

    /// The set with this enum value, if any.
    pub fn from_u32(v: u32) -> Option<Self> {
        Self::all().get(v as usize).copied()
    }

    /// The OpenXR joint names of this set (`None` for [`Hmd2JointSet::Native`]).
    pub fn xr_names(self) -> Option<&'static [&'static str]> {
        match self {
            Hmd2JointSet::Native => None,
            Hmd2JointSet::XrFbBody => Some(&FB_BODY_JOINTS),
            Hmd2JointSet::XrMetaFullBody => Some(&META_FULL_BODY_JOINTS),
            Hmd2JointSet::XrBdBody => Some(&BD_BODY_JOINTS),
        }
    }
}

/// Package joint names (first one present wins) for an OpenXR FB/META joint name.
fn fb_source(name: &str) -> &'static [&'static str] {
    match name {
        "HIPS" => &["Hips", "Pelvis"],
        "SPINE_LOWER" => &["Spine", "L5"],
        "SPINE_MIDDLE" => &["L3"],
        "SPINE_UPPER" => &["T12"],
        "CHEST" => &["Chest", "T8"],
        "NECK" => &["Neck"],
        "HEAD" => &["Head"],
        "LEFT_SHOULDER" => &["Shoulder_L", "L_Shoulder"],
        "LEFT_ARM_UPPER" => &["UpperArm_L", "L_UpperArm"],
        "LEFT_ARM_LOWER" => &["LowerArm_L", "L_Forearm"],
        "LEFT_HAND_WRIST" => &["Hand_L", "L_Hand"],
        "RIGHT_SHOULDER" => &["Shoulder_R", "R_Shoulder"],
        "RIGHT_ARM_UPPER" => &["UpperArm_R", "R_UpperArm"],
        "RIGHT_ARM_LOWER" => &["LowerArm_R", "R_Forearm"],
        "RIGHT_HAND_WRIST" => &["Hand_R", "R_Hand"],
        "LEFT_UPPER_LEG" => &["UpperLeg_L", "L_UpperLeg"],
        "LEFT_LOWER_LEG" => &["LowerLeg_L", "L_LowerLeg"],
        "LEFT_FOOT_ANKLE" => &["Foot_L", "L_Foot"],
        "LEFT_FOOT_BALL" => &["Toes_L", "L_Toe"],
        "RIGHT_UPPER_LEG" => &["UpperLeg_R", "R_UpperLeg"],
        "RIGHT_LOWER_LEG" => &["LowerLeg_R", "R_LowerLeg"],
        "RIGHT_FOOT_ANKLE" => &["Foot_R", "R_Foot"],
        "RIGHT_FOOT_BALL" => &["Toes_R", "R_Toe"],
        _ => &[],
    }
}

/// Package joint names for an OpenXR BD (SMPL-ordered) joint name.
fn bd_source(name: &str) -> &'static [&'static str] {
    match name {
        "PELVIS" => &["Hips", "Pelvis"],
        "LEFT_HIP" => &["UpperLeg_L", "L_UpperLeg"],
        "RIGHT_HIP" => &["UpperLeg_R", "R_UpperLeg"],
        "SPINE1" => &["Spine", "L3"],
        "LEFT_KNEE" => &["LowerLeg_L", "L_LowerLeg"],
        "RIGHT_KNEE" => &["LowerLeg_R", "R_LowerLeg"],
        "SPINE2" => &["T12"],
        "LEFT_ANKLE" => &["Foot_L", "L_Foot"],
        "RIGHT_ANKLE" => &["Foot_R", "R_Foot"],
        "SPINE3" => &["Chest", "T8"],
        "LEFT_FOOT" => &["Toes_L", "L_Toe"],
        "RIGHT_FOOT" => &["Toes_R", "R_Toe"],
        "NECK" => &["Neck"],
        "LEFT_COLLAR" => &["Shoulder_L", "L_Shoulder"],
        "RIGHT_COLLAR" => &["Shoulder_R", "R_Shoulder"],
        "HEAD" => &["Head"],
        "LEFT_SHOULDER" => &["UpperArm_L", "L_UpperArm"],
        "RIGHT_SHOULDER" => &["UpperArm_R", "R_UpperArm"],
        "LEFT_ELBOW" => &["LowerArm_L", "L_Forearm"],
        "RIGHT_ELBOW" => &["LowerArm_R", "R_Forearm"],
        "LEFT_WRIST" => &["Hand_L", "L_Hand"],
        "RIGHT_WRIST" => &["Hand_R", "R_Hand"],
        _ => &[],
    }
}

/// For each joint of each set, the package joint it is (`-1`: not produced), and the parent in
/// the set (`-1`: none), the nearest ancestor of that package joint that the set also has.
#[derive(Debug, Clone)]
pub(crate) struct JointMaps {
    /// `source[set][k]`: package joint index of joint `k` of `set`, or −1.
    pub source: [Vec<i32>; 4],
    /// `parent[set][k]`: index in `set` of joint `k`'s parent, or −1.
    pub parent: [Vec<i32>; 4],
}

impl JointMaps {
    pub(crate) fn new(skeleton: &Skeleton) -> Self {
        let index = |names: &[&str]| {
            names.iter().find_map(|n| skeleton.joints.iter().position(|j| j.name == *n)).map_or(-1, |i| i as i32)
        };
        let native: Vec<i32> = (0..skeleton.len() as i32).collect();
        let fb: Vec<i32> = FB_BODY_JOINTS.iter().map(|n| index(fb_source(n))).collect();
        let meta: Vec<i32> = META_FULL_BODY_JOINTS.iter().map(|n| index(fb_source(n))).collect();
        let bd: Vec<i32> = BD_BODY_JOINTS.iter().map(|n| index(bd_source(n))).collect();
        let source = [native, fb, meta, bd];
        let parent = source.clone().map(|src| {
            src.iter()
                .map(|&m| {
                    if m < 0 {
                        return -1;
                    }
                    let mut p = skeleton.joints[m as usize].parent;
                    while let Some(a) = p {
                        if let Some(k) = src.iter().position(|&s| s == a as i32) {
                            return k as i32;
                        }
                        p = skeleton.joints[a].parent;
                    }
                    -1
                })
                .collect()
        });
        Self { source, parent }
    }

    pub(crate) fn count(&self, set: Hmd2JointSet) -> usize {
        self.source[set as usize].len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_match_the_registry() {
        assert_eq!(FB_BODY_JOINTS.len(), 70);
        assert_eq!(META_FULL_BODY_JOINTS.len(), 84);
        assert_eq!(BD_BODY_JOINTS.len(), 24);
        assert_eq!(&META_FULL_BODY_JOINTS[..70], &FB_BODY_JOINTS[..]);
        assert_eq!(FB_BODY_JOINTS[7], "HEAD");
        assert_eq!(BD_BODY_JOINTS[15], "HEAD");
    }

    #[test]
    fn xsens_maps_every_body_joint_once() {
        let s = Skeleton::xsens23();
        let m = JointMaps::new(&s);
        let meta = &m.source[Hmd2JointSet::XrMetaFullBody as usize];
        let used: Vec<i32> = meta.iter().copied().filter(|&x| x >= 0).collect();
        let mut dedup = used.clone();
        dedup.sort();
        dedup.dedup();
        assert_eq!(used.len(), dedup.len(), "a package joint used twice");
        assert_eq!(used.len(), 23, "all 23 Xsens joints appear in the META set");
        // Fingers are not produced.
        assert_eq!(meta[META_FULL_BODY_JOINTS.iter().position(|n| *n == "LEFT_HAND_INDEX_TIP").unwrap()], -1);
        // HEAD's parent is NECK.
        let fb = Hmd2JointSet::XrFbBody as usize;
        assert_eq!(m.parent[fb][7], 6);
        assert_eq!(m.parent[fb][1], -1, "the hips have no parent in the set (ROOT is not produced)");
    }
}
