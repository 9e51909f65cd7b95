//! Skeletons: joint names, parents, rest offsets (metres, in the parent's frame) and the joint
//! groups the metrics use. Skeleton-generic, because each model is trained on one skeleton.
//!
//! Joints are stored parents-first (every parent index is smaller than its child's), which lets
//! forward kinematics run in one pass.

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, ErrorKind, Result};

/// One joint of a skeleton.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Joint {
    /// The joint's name (unique in its skeleton).
    pub name: String,
    /// Index of the parent joint, `None` for the root.
    pub parent: Option<usize>,
    /// Rest offset from the parent joint, metres, in the parent's frame.
    pub offset: Vec3,
}

/// Joint index sets used by the metrics (docs/design.md §2.7).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct JointGroups {
    /// The two wrist/hand joints.
    pub hands: Vec<usize>,
    /// Joints above the pelvis: spine, neck, head, shoulders, arms, hands.
    pub upper: Vec<usize>,
    /// Hips, legs and feet, the root (pelvis and anything above it) excluded.
    pub lower: Vec<usize>,
    /// Foot and toe joints (floor penetration, foot sliding).
    pub feet: Vec<usize>,
    /// The head joint (the one stitched to the measured head pose).
    pub head: usize,
    /// The pelvis: the joint where the spine and the legs branch. Its index and every ancestor
    /// of it are "the root", excluded from Upper/Lower PE.
    pub pelvis: usize,
}

/// A kinematic tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Skeleton {
    /// The skeleton's name (`xsens23`, or a BVH file's stem).
    pub name: String,
    /// Joints, parents before children; the root is joint 0.
    pub joints: Vec<Joint>,
    /// The joint sets the metrics and the stitching use.
    pub groups: JointGroups,
    /// `R_joint_head`: the rotation from the head frame (Xsens convention: +X forward, +Y left,
    /// +Z up) to the head joint's own frame. Identity for the Xsens skeleton; BVH skeletons
    /// whose head joint frame points along the bone need a non-identity one.
    /// `R_world_head = G_head.rotation · head_frame`.
    pub head_frame: Quat,
}

/// Xsens 23-segment skeleton in Nymeria's order (docs/design.md §3.3), with default offsets in
/// metres **from the MVNX sample's segment definitions** (`xsens-mvnx-sample/test_mocap.mvnx`, one
/// real adult MVN calibration): each offset is the `pos_b` of the joint point (`jL5S1`, `jL4L3`,
/// `jRightHip`, …) in the parent segment, where the child segment's origin lies. Segment frames are
/// +X forward, +Y left, +Z up in the N-pose, so identity local rotations give the N-pose (the
/// sample's `identity` calibration frame). A test re-derives the table from the sample.
const XSENS23: [(&str, i32, [f32; 3]); 23] = [
    ("Pelvis", -1, [0.0, 0.0, 0.0]),
    ("L5", 0, [-0.000220, 0.0, 0.114960]),
    ("L3", 1, [0.000400, 0.0, 0.093251]),
    ("T12", 2, [0.0, 0.0, 0.084240]),
    ("T8", 3, [0.0, 0.0, 0.084240]),
    ("Neck", 4, [0.0, 0.0, 0.120203]),
    ("Head", 5, [0.000308, 0.0, 0.086550]),
    ("R_Shoulder", 4, [0.0, -0.028213, 0.067322]),
    ("R_UpperArm", 7, [0.0, -0.138243, 0.0]),
    ("R_Forearm", 8, [0.0, -0.263697, 0.0]),
    ("R_Hand", 9, [0.000090, -0.217663, 0.0]),
    ("L_Shoulder", 4, [0.0, 0.028213, 0.067322]),
    ("L_UpperArm", 11, [0.0, 0.138243, 0.0]),
    ("L_Forearm", 12, [0.0, 0.263697, 0.0]),
    ("L_Hand", 13, [0.000090, 0.217663, 0.0]),
    ("R_UpperLeg", 0, [0.000110, -0.095115, 0.001080]),
    ("R_LowerLeg", 15, [-0.000048, 0.0, -0.395876]),
    ("R_Foot", 16, [0.000301, 0.0, -0.400350]),
    ("R_Toe", 17, [0.150185, 0.0, -0.070518]),
    ("L_UpperLeg", 0, [0.000110, 0.095115, 0.001080]),
    ("L_LowerLeg", 19, [-0.000048, 0.0, -0.395876]),
    ("L_Foot", 20, [0.000301, 0.0, -0.400350]),
    ("L_Toe", 21, [0.150185, 0.0, -0.070518]),
];

/// MVNX segment labels in the same order as the joints of [`Skeleton::xsens23`].
pub const MVNX_SEGMENT_LABELS: [&str; 23] = [
    "Pelvis",
    "L5",
    "L3",
    "T12",
    "T8",
    "Neck",
    "Head",
    "RightShoulder",
    "RightUpperArm",
    "RightForeArm",
    "RightHand",
    "LeftShoulder",
    "LeftUpperArm",
    "LeftForeArm",
    "LeftHand",
    "RightUpperLeg",
    "RightLowerLeg",
    "RightFoot",
    "RightToe",
    "LeftUpperLeg",
    "LeftLowerLeg",
    "LeftFoot",
    "LeftToe",
];

impl Skeleton {
    /// Builds a skeleton, checking that parents come first and inferring the joint groups
    /// from names and topology (see [`JointGroups::infer`]).
    pub fn new(name: impl Into<String>, joints: Vec<Joint>, head_frame: Quat) -> Result<Self> {
        let name = name.into();
        validate_topology(&name, &joints)?;
        let groups = JointGroups::infer(&name, &joints)?;
        Ok(Self { name, joints, groups, head_frame })
    }

    /// The Xsens 23-segment skeleton in Nymeria's order with default bone lengths.
    pub fn xsens23() -> Self {
        let joints = XSENS23
            .iter()
            .map(|(n, p, o)| Joint {
                name: (*n).to_string(),
                parent: usize::try_from(*p).ok(),
                offset: Vec3::from_array(*o),
            })
            .collect();
        Self::new("xsens23", joints, Quat::IDENTITY).expect("built-in skeleton is valid")
    }

    /// Number of joints.
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// Whether there is no joint.
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    /// Index of the joint called `name`, if any.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Each joint's parent (`None` for the root).
    pub fn parents(&self) -> Vec<Option<usize>> {
        self.joints.iter().map(|j| j.parent).collect()
    }

    /// Each joint's rest offset (m, parent frame).
    pub fn rest_offsets(&self) -> Vec<Vec3> {
        self.joints.iter().map(|j| j.offset).collect()
    }

    /// Index of the head joint ([`JointGroups::head`]).
    pub fn head(&self) -> usize {
        self.groups.head
    }

    /// Children of joint `j`.
    pub fn children(&self, j: usize) -> impl Iterator<Item = usize> + '_ {
        self.joints.iter().enumerate().filter(move |(_, x)| x.parent == Some(j)).map(|(i, _)| i)
    }

    /// True when `j` is `ancestor` or lies below it.
    pub fn is_descendant(&self, mut j: usize, ancestor: usize) -> bool {
        loop {
            if j == ancestor {
                return true;
            }
            match self.joints[j].parent {
                Some(p) => j = p,
                None => return false,
            }
        }
    }
}

/// Chin height as a fraction of stature (Drillis & Contini's segment proportions; the level of
/// the head joint of a BVH/Xsens skeleton, at the top of the neck).
pub const HEAD_JOINT_FRACTION: f32 = 0.870;
/// Ankle (lateral malleolus) height as a fraction of stature (Drillis & Contini).
pub const ANKLE_FRACTION: f32 = 0.039;

impl Skeleton {
    /// The head joint's height above the ankles with every segment straight and vertical (m):
    /// the bone lengths from the pelvis up to the head, plus the hips' drop below the pelvis
    /// along the spine's first bone, plus thigh and shin (mean of the legs). Linear in the
    /// offsets. Needs feet with two-bone legs ([`crate::contact::legs`]).
    pub fn straight_head_height(&self, offsets: &[Vec3]) -> Result<f32> {
        if offsets.len() != self.len() {
            return Err(Error::invalid(
                format!("skeleton {}", self.name),
                ErrorKind::Shape,
                format!("{} offsets for {} joints", offsets.len(), self.len()),
            ));
        }
        let (head, pelvis) = (self.head(), self.groups.pelvis);
        let mut spine = 0.0;
        let mut j = head;
        let mut first_spine = head;
        while j != pelvis {
            spine += offsets[j].length();
            first_spine = j;
            j = self.joints[j].parent.ok_or_else(|| {
                Error::invalid(
                    format!("skeleton {}", self.name),
                    ErrorKind::Shape,
                    "the head joint is not below the pelvis",
                )
            })?;
        }
        let up = offsets[first_spine].try_normalize().unwrap_or(Vec3::Z);
        let legs = crate::contact::legs(self)?;
        let leg: f32 =
            legs.iter().map(|l| -offsets[l.hip].dot(up) + offsets[l.knee].length() + offsets[l.ankle].length()).sum();
        Ok(spine + leg / legs.len() as f32)
    }

    /// The stature of a body with these offsets (m, docs/design.md §2.8):
    /// [`Skeleton::straight_head_height`] / ([`HEAD_JOINT_FRACTION`] − [`ANKLE_FRACTION`]).
    /// Scaling every offset by s scales it by s.
    pub fn stature_m(&self, offsets: &[Vec3]) -> Result<f32> {
        Ok(self.straight_head_height(offsets)? / (HEAD_JOINT_FRACTION - ANKLE_FRACTION))
    }
}

/// The side a joint name says: `Some(true)` for left (`left…`, `l_…`, `…_l`), `Some(false)` for
/// right, `None` when the name says neither.
pub fn is_left(name: &str) -> Option<bool> {
    let n = name.to_ascii_lowercase();
    if n.contains("left") || n.starts_with("l_") || n.ends_with("_l") || n.starts_with("l.") || n.ends_with(".l") {
        Some(true)
    } else if n.contains("right")
        || n.starts_with("r_")
        || n.ends_with("_r")
        || n.starts_with("r.")
        || n.ends_with(".r")
    {
        Some(false)
    } else {
        None
    }
}

fn validate_topology(name: &str, joints: &[Joint]) -> Result<()> {
    if joints.is_empty() {
        return Err(Error::invalid(format!("skeleton {name}"), ErrorKind::Empty, "no joints"));
    }
    for (i, j) in joints.iter().enumerate() {
        match j.parent {
            None if i != 0 => {
                return Err(Error::invalid(
                    format!("skeleton {name}"),
                    ErrorKind::Shape,
                    format!("joint {i} `{}` has no parent but is not the first joint", j.name),
                ))
            }
            Some(p) if p >= i => {
                return Err(Error::invalid(
                    format!("skeleton {name}"),
                    ErrorKind::Shape,
                    format!("joint {i} `{}` has parent {p}, which does not come before it", j.name),
                ))
            }
            _ => {}
        }
        if !j.offset.is_finite() {
            return Err(Error::invalid(
                format!("skeleton {name}"),
                ErrorKind::NotFinite,
                format!("joint `{}` has a non-finite offset", j.name),
            ));
        }
    }
    Ok(())
}

impl JointGroups {
    /// Infers the groups of a skeleton:
    /// - head: the joint named `head` (case-insensitive), else one containing `head`;
    /// - pelvis: the first joint, going down from the root, with two or more children;
    /// - upper: descendants of the pelvis's child whose subtree holds the head;
    /// - lower: the other descendants of the pelvis;
    /// - hands: names containing `hand` or `wrist` that are not fingers (the highest such joint per
    ///   side); feet: names containing `foot`, `ankle`, `toe`.
    pub fn infer(skeleton_name: &str, joints: &[Joint]) -> Result<Self> {
        let lower_names: Vec<String> = joints.iter().map(|j| j.name.to_ascii_lowercase()).collect();
        let what = || format!("skeleton {skeleton_name}");
        let head = lower_names
            .iter()
            .position(|n| n == "head")
            .or_else(|| lower_names.iter().position(|n| n.contains("head") && !n.contains("end")))
            .ok_or_else(|| Error::invalid(what(), ErrorKind::UnknownJoint, "no joint named like `head`"))?;
        let children = |j: usize| joints.iter().enumerate().filter(move |(_, x)| x.parent == Some(j)).map(|(i, _)| i);
        let mut pelvis = 0;
        while children(pelvis).count() == 1 {
            pelvis = children(pelvis).next().unwrap_or(pelvis);
        }
        let is_desc = |mut j: usize, a: usize| loop {
            if j == a {
                return true;
            }
            match joints[j].parent {
                Some(p) => j = p,
                None => return false,
            }
        };
        let spine = children(pelvis).find(|&c| is_desc(head, c));
        let mut upper = Vec::new();
        let mut lower = Vec::new();
        for i in 0..joints.len() {
            if i == pelvis || !is_desc(i, pelvis) {
                continue;
            }
            match spine {
                Some(s) if is_desc(i, s) => upper.push(i),
                _ => lower.push(i),
            }
        }
        let mut hands = Vec::new();
        for (i, n) in lower_names.iter().enumerate() {
            let is_hand = (n.contains("hand") || n.contains("wrist")) && !n.contains("finger") && !n.contains("thumb");
            let parent_is_hand = joints[i].parent.is_some_and(|p| {
                let pn = &lower_names[p];
                pn.contains("hand") || pn.contains("wrist")
            });
            if is_hand && !parent_is_hand {
                hands.push(i);
            }
        }
        let feet = lower_names
            .iter()
            .enumerate()
            .filter(|(_, n)| n.contains("foot") || n.contains("ankle") || n.contains("toe"))
            .map(|(i, _)| i)
            .collect();
        Ok(Self { hands, upper, lower, feet, head, pelvis })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xsens_groups() {
        let s = Skeleton::xsens23();
        assert_eq!(s.len(), 23);
        assert_eq!(s.groups.head, 6);
        assert_eq!(s.groups.pelvis, 0);
        assert_eq!(s.groups.hands, vec![10, 14]);
        assert_eq!(s.groups.feet, vec![17, 18, 21, 22]);
        assert_eq!(s.groups.upper, (1..=14).collect::<Vec<_>>());
        assert_eq!(s.groups.lower, (15..=22).collect::<Vec<_>>());
        assert_eq!(s.index_of("L_Toe"), Some(22));
    }

    #[test]
    fn rejects_child_before_parent() {
        let joints = vec![
            Joint { name: "root".into(), parent: None, offset: Vec3::ZERO },
            Joint { name: "head".into(), parent: Some(2), offset: Vec3::Z },
            Joint { name: "neck".into(), parent: Some(0), offset: Vec3::Z },
        ];
        let e = Skeleton::new("bad", joints, Quat::IDENTITY).unwrap_err();
        assert_eq!(e.kind(), Some(ErrorKind::Shape));
    }
}
