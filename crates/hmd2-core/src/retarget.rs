//! Retargeting: a motion on one skeleton mapped onto another whose joints can be matched by name
//! and topology (docs/design.md §4.1). Bandai-Namco, SAMP/SMPL-X, Xsens, CMU-, LAFAN1- and
//! Mixamo-style skeletons all map onto each other, so users can bring their own mocap and
//! training can mix sources.
//!
//! ## Matching ([`find_roles`])
//! Each skeleton's body joints get a [`Role`]. Only four kinds of names are read; the rest is
//! topology, because names like `shoulder` mean the collar in Mixamo and the upper arm in SMPL-X:
//! - the **head**: a joint named `head`;
//! - the **knees**: names that, with the side and separators removed, are `lowerleg`, `knee`,
//!   `shin`, `calf` or `leg` (Mixamo's `LeftLeg`); the **elbows**: `lowerarm`, `forearm`,
//!   `elbow` or `lowarm`. The side comes from the name ([`crate::skeleton::is_left`], plus
//!   CMU's `lShin`/`rShin` style);
//! - thigh = a knee's parent, foot (ankle) = a knee's child, toe = a foot's first child; upper
//!   arm = an elbow's parent, hand (wrist) = an elbow's child, collar = the upper arm's parent
//!   unless that is the chest;
//! - pelvis = the lowest common ancestor of the two thighs, chest = that of both upper arms and
//!   the head, neck = the chest's child towards the head, lower spine = the pelvis's child
//!   towards the chest.
//!
//! ## The rule ([`Retargeter`])
//! Per frame, with `G` the global joint rotations and `P` the global positions, in the target's
//! parents-first order:
//! Joints without a role (extra spine joints, twist bones) match a source joint of the same
//! name (reduced as above) that no role took.
//!
//! 1. **Rotation transfer**: a matched target joint `j` (source joint `s`) takes
//!    `G_t[j] = G_s[s] · C_j`, with the constant `C_j = G_s,ref[s]⁻¹ · G_t,ref[j]` from a pair of
//!    reference poses in which both skeletons stand the same way ([`Reference`]; each is turned
//!    to face +X first, so the two need not face the same way). An unmatched joint keeps its
//!    parent's rotation (identity local rotation).
//! 2. **Direction fix**: the result is rotated so that its bones point where the source's do —
//!    the shortest arc taking the target bone `j → c` onto the source's `s → s_c` for a joint
//!    with one matched child, the best-fit rotation (Kabsch, weighted by bone length) over all
//!    matched children for a branching joint (pelvis, chest). So step 1 only decides the twist
//!    about a bone, which positions do not show; the positions come from the source.
//! 3. Local rotations `R_j = G_t[parent]⁻¹ · G_t[j]`; the root (the target's pelvis) is placed
//!    at the source pelvis.
//!
//! [`Retargeter::target_offsets`] gives the target skeleton the source subject's body (each
//! matched bone is the source's vector between the matched joints, turned into the target's
//! joint frame; unmatched bones are scaled by the ratio of the two skeletons' leg lengths), so
//! that the retargeted body touches the world where the source did: a sitting subject's pelvis
//! stays on the seat, the hips sit where the subject's were.
//!
//! ```
//! use hmd2_core::glam::{Quat, Vec3};
//! use hmd2_core::retarget::{Reference, Retargeter};
//! use hmd2_core::{Motion, Skeleton};
//!
//! // Xsens onto itself: the identity mapping reproduces every joint position.
//! let s = Skeleton::xsens23();
//! let mut rotations = vec![Quat::IDENTITY; s.len()];
//! rotations[s.index_of("L_LowerLeg").unwrap()] = Quat::from_rotation_y(0.8); // a bent knee
//! let m = Motion::new(s.clone(), s.rest_offsets(), 30.0, rotations, vec![Vec3::new(0.0, 0.0, 0.9)])?;
//! let r = Retargeter::new(&s, &s, Reference::RestPose)?;
//! let out = r.retarget(&m)?;
//! let (a, b) = (m.global_positions(), out.global_positions());
//! assert!(a.iter().zip(&b).all(|(p, q)| p.distance(*q) < 1e-4));
//! # Ok::<(), hmd2_core::Error>(())
//! ```

use std::collections::BTreeMap;

use glam::{Mat3, Quat, Vec3};

use crate::error::{Error, ErrorKind, Result};
use crate::kinematics::forward_kinematics;
use crate::motion::Motion;
use crate::skeleton::Skeleton;

/// Left or right.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Side {
    /// The subject's left.
    Left,
    /// The subject's right.
    Right,
}

/// What a joint is in the body, whatever the skeleton calls it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Role {
    /// Where the legs and the spine branch.
    Pelvis,
    /// The pelvis's child towards the chest.
    SpineLow,
    /// Where the neck and the arms branch.
    Chest,
    /// The chest's child towards the head.
    Neck,
    /// The head.
    Head,
    /// The clavicle, between the chest and the upper arm (absent in some skeletons).
    Collar(Side),
    /// The shoulder joint (its bone is the upper arm).
    UpperArm(Side),
    /// The elbow.
    Forearm(Side),
    /// The wrist.
    Hand(Side),
    /// The hip joint (its bone is the thigh).
    Thigh(Side),
    /// The knee.
    Shin(Side),
    /// The ankle.
    Foot(Side),
    /// The ball of the foot.
    Toe(Side),
}

const KNEE_NAMES: [&str; 5] = ["lowerleg", "knee", "shin", "calf", "leg"];
const ELBOW_NAMES: [&str; 4] = ["lowerarm", "forearm", "elbow", "lowarm"];

/// A joint name reduced for matching: namespace (`mixamorig:`) dropped, lower case, without
/// separators and side, plus the side if the name says one.
fn reduce(name: &str) -> (String, Option<Side>) {
    let base = name.rsplit(':').next().unwrap_or(name);
    let side = match crate::skeleton::is_left(base) {
        Some(true) => Some(Side::Left),
        Some(false) => Some(Side::Right),
        // CMU style: `lShin`, `rForeArm` (a lower-case l/r before an upper-case letter).
        None => {
            let mut c = base.chars();
            match (c.next(), c.next()) {
                (Some('l'), Some(u)) if u.is_ascii_uppercase() => Some(Side::Left),
                (Some('r'), Some(u)) if u.is_ascii_uppercase() => Some(Side::Right),
                _ => None,
            }
        }
    };
    let mut n: String = base.chars().filter(|c| c.is_ascii_alphanumeric()).collect::<String>().to_ascii_lowercase();
    for s in ["left", "right"] {
        n = n.replace(s, "");
    }
    if side.is_some() {
        let raw = base.to_ascii_lowercase();
        let raw_cmu = base.chars().nth(1).is_some_and(|u| u.is_ascii_uppercase());
        if raw.starts_with("l_") || raw.starts_with("r_") || raw.starts_with("l.") || raw.starts_with("r.") || raw_cmu {
            n.remove(0);
        } else if raw.ends_with("_l") || raw.ends_with("_r") || raw.ends_with(".l") || raw.ends_with(".r") {
            n.pop();
        }
    }
    (n, side)
}

fn ancestors(s: &Skeleton, mut j: usize) -> Vec<usize> {
    let mut out = vec![j];
    while let Some(p) = s.joints[j].parent {
        out.push(p);
        j = p;
    }
    out
}

/// The lowest common ancestor of `joints`.
fn common_ancestor(s: &Skeleton, joints: &[usize]) -> Option<usize> {
    let first = ancestors(s, *joints.first()?);
    first.into_iter().find(|&a| joints.iter().all(|&j| s.is_descendant(j, a)))
}

/// The child of `from` on the path down to `to` (`to` a strict descendant of `from`).
fn child_towards(s: &Skeleton, from: usize, to: usize) -> Option<usize> {
    ancestors(s, to).into_iter().take_while(|&a| a != from).last()
}

/// Finds every [`Role`] a skeleton has (see the module docs for the rule). Fails, naming the
/// skeleton, when a required role (head, both knees, both elbows) cannot be found or is
/// ambiguous.
pub fn find_roles(s: &Skeleton) -> Result<BTreeMap<Role, usize>> {
    let err = |detail: String| Error::invalid(format!("skeleton {}", s.name), ErrorKind::UnknownJoint, detail);
    let reduced: Vec<(String, Option<Side>)> = s.joints.iter().map(|j| reduce(&j.name)).collect();
    let find = |names: &[&str], side: Option<Side>, what: &str| -> Result<usize> {
        let hits: Vec<usize> = (0..s.len())
            .filter(|&i| reduced[i].1 == side && names.contains(&reduced[i].0.as_str()))
            // The highest such joint: `LeftLeg` but not a `LeftLeg_end` twist helper below it.
            .filter(|&i| {
                !ancestors(s, i).iter().skip(1).any(|&a| reduced[a].1 == side && names.contains(&reduced[a].0.as_str()))
            })
            .collect();
        match hits.as_slice() {
            [one] => Ok(*one),
            [] => Err(err(format!("no {what} joint (a name like {names:?})"))),
            more => Err(err(format!(
                "{} joints could be the {what}: {:?}",
                more.len(),
                more.iter().map(|&i| &s.joints[i].name).collect::<Vec<_>>()
            ))),
        }
    };
    let mut roles = BTreeMap::new();
    let head = find(&["head"], None, "head")?;
    roles.insert(Role::Head, head);
    let first_child = |j: usize| s.children(j).next();
    let mut upper_arms = Vec::new();
    let mut thighs = Vec::new();
    for side in [Side::Left, Side::Right] {
        let label = if side == Side::Left { "left" } else { "right" };
        let knee = find(&KNEE_NAMES, Some(side), &format!("{label} knee"))?;
        let thigh = s.joints[knee].parent.ok_or_else(|| err(format!("the {label} knee is the root")))?;
        roles.insert(Role::Shin(side), knee);
        roles.insert(Role::Thigh(side), thigh);
        thighs.push(thigh);
        if let Some(foot) = first_child(knee) {
            roles.insert(Role::Foot(side), foot);
            if let Some(toe) = first_child(foot) {
                roles.insert(Role::Toe(side), toe);
            }
        }
        let elbow = find(&ELBOW_NAMES, Some(side), &format!("{label} elbow"))?;
        let upper = s.joints[elbow].parent.ok_or_else(|| err(format!("the {label} elbow is the root")))?;
        roles.insert(Role::Forearm(side), elbow);
        roles.insert(Role::UpperArm(side), upper);
        upper_arms.push(upper);
        if let Some(hand) = first_child(elbow) {
            roles.insert(Role::Hand(side), hand);
        }
    }
    let pelvis = common_ancestor(s, &thighs).ok_or_else(|| err("the thighs have no common ancestor".into()))?;
    let chest = common_ancestor(s, &[upper_arms[0], upper_arms[1], head])
        .filter(|&c| c != pelvis && s.is_descendant(c, pelvis))
        .ok_or_else(|| err("no chest joint between the pelvis and the arms and head".into()))?;
    roles.insert(Role::Pelvis, pelvis);
    roles.insert(Role::Chest, chest);
    if let Some(n) = child_towards(s, chest, head).filter(|&n| n != head) {
        roles.insert(Role::Neck, n);
    }
    if let Some(sp) = child_towards(s, pelvis, chest).filter(|&sp| sp != chest) {
        roles.insert(Role::SpineLow, sp);
    }
    for (i, side) in [Side::Left, Side::Right].into_iter().enumerate() {
        if let Some(p) = s.joints[upper_arms[i]].parent.filter(|&p| p != chest) {
            roles.insert(Role::Collar(side), p);
        }
    }
    Ok(roles)
}

/// The pair of poses that fixes the constant rotation between the two skeletons' joint frames.
#[derive(Debug, Clone, Copy)]
pub enum Reference<'a> {
    /// Both skeletons' rest poses (identity local rotations) are the same posture, e.g. two
    /// T-poses (SMPL-X, Mixamo, Xsens' N-pose against another N-pose).
    RestPose,
    /// One frame of local rotations per skeleton in which both bodies stand the same way (e.g.
    /// an upright idle frame of each dataset); needed when a rest pose is not a body posture
    /// (Bandai-Namco's rest has every bone along its parent's X axis).
    Poses {
        /// The source skeleton's local rotations (one per joint).
        source: &'a [Quat],
        /// The target skeleton's local rotations (one per joint).
        target: &'a [Quat],
    },
}

/// Maps motions of one skeleton onto another (the rule is in the module docs).
#[derive(Debug, Clone)]
pub struct Retargeter {
    source: Skeleton,
    target: Skeleton,
    /// Per target joint: its source joint.
    map: Vec<Option<usize>>,
    /// Per target joint: `C_j`.
    correction: Vec<Quat>,
}

/// Global rotations of a pose, turned about Z so that the body faces +X (forward = left × up,
/// left = left thigh − right thigh, horizontal).
fn facing_normalised_globals(
    s: &Skeleton,
    offsets: &[Vec3],
    locals: &[Quat],
    roles: &BTreeMap<Role, usize>,
) -> Result<Vec<Quat>> {
    let g = forward_kinematics(s, offsets, locals, Vec3::ZERO)?;
    let left = g[roles[&Role::Thigh(Side::Left)]].translation - g[roles[&Role::Thigh(Side::Right)]].translation;
    let left_h = Vec3::new(left.x, left.y, 0.0).try_normalize().ok_or_else(|| {
        Error::invalid(
            format!("skeleton {}", s.name),
            ErrorKind::Shape,
            "reference pose: the hips coincide horizontally",
        )
    })?;
    let forward = left_h.cross(Vec3::Z);
    let yaw = forward.y.atan2(forward.x);
    let turn = Quat::from_rotation_z(-yaw);
    Ok(g.iter().map(|t| (turn * t.rotation).normalize()).collect())
}

impl Retargeter {
    /// Matches the two skeletons ([`find_roles`]) and computes the per-joint corrections from the
    /// reference poses. The target's root must be its pelvis (drop a static placeholder root
    /// first: [`Motion::drop_static_root`]).
    pub fn new(source: &Skeleton, target: &Skeleton, reference: Reference<'_>) -> Result<Self> {
        let rs = find_roles(source)?;
        let rt = find_roles(target)?;
        if rt[&Role::Pelvis] != 0 {
            return Err(Error::invalid(
                format!("skeleton {}", target.name),
                ErrorKind::Shape,
                format!(
                    "the retarget target's root must be its pelvis, which is joint `{}`",
                    target.joints[rt[&Role::Pelvis]].name
                ),
            ));
        }
        let mut map = vec![None; target.len()];
        for (role, &tj) in &rt {
            if let Some(&sj) = rs.get(role) {
                map[tj] = Some(sj);
            }
        }
        // Joints without a role (extra spine joints, twist bones) match a source joint of the
        // same reduced name and side that no role took, e.g. Xsens' L3/T12 on another Xsens body.
        let taken: std::collections::BTreeSet<usize> = map.iter().flatten().copied().collect();
        let source_names: Vec<(String, Option<Side>)> = source.joints.iter().map(|j| reduce(&j.name)).collect();
        for (slot, joint) in map.iter_mut().zip(&target.joints) {
            if slot.is_none() {
                let want = reduce(&joint.name);
                *slot = (0..source.len()).find(|&sj| !taken.contains(&sj) && source_names[sj] == want);
            }
        }
        let shape = |what: &str, n: usize, want: usize| {
            Error::invalid("retarget reference", ErrorKind::Shape, format!("{what}: {n} rotations for {want} joints"))
        };
        let (ls, lt) = match reference {
            Reference::RestPose => (vec![Quat::IDENTITY; source.len()], vec![Quat::IDENTITY; target.len()]),
            Reference::Poses { source: a, target: b } => {
                if a.len() != source.len() {
                    return Err(shape("source pose", a.len(), source.len()));
                }
                if b.len() != target.len() {
                    return Err(shape("target pose", b.len(), target.len()));
                }
                (a.to_vec(), b.to_vec())
            }
        };
        let gs = facing_normalised_globals(source, &source.rest_offsets(), &ls, &rs)?;
        let gt = facing_normalised_globals(target, &target.rest_offsets(), &lt, &rt)?;
        let correction = (0..target.len())
            .map(|j| map[j].map_or(Quat::IDENTITY, |s| (gs[s].inverse() * gt[j]).normalize()))
            .collect();
        Ok(Self { source: source.clone(), target: target.clone(), map, correction })
    }

    /// Makes the head keep the source's head pose: with `R_joint_head` head frames for both
    /// skeletons (e.g. from [`Motion::estimate_head_frame`]), the target head's correction
    /// becomes `hf_source · hf_target⁻¹`, so `G_t,head · hf_target = G_s,head · hf_source`.
    pub fn align_head(&mut self, source_head_frame: Quat, target_head_frame: Quat) {
        let h = self.target.head();
        if self.map[h].is_some() {
            self.correction[h] = (source_head_frame * target_head_frame.inverse()).normalize();
        }
    }

    /// The source joint each target joint takes its motion from (`None`: unmatched).
    pub fn joint_map(&self) -> &[Option<usize>] {
        &self.map
    }

    /// The target skeleton's bone offsets with the body of the subject of `motion` (a motion on
    /// the source skeleton): a bone between two matched joints becomes the source's vector
    /// between their source joints, expressed in the target parent's frame (`C_p⁻¹ · v`, with
    /// `v` the mean over the motion's frames of that vector in the source parent's frame: exact
    /// for a direct parent–child pair, the average posture of skipped source joints otherwise);
    /// the other bones keep the target's direction, scaled by the ratio of the source's to the
    /// target's leg length (thigh + shin).
    pub fn target_offsets(&self, motion: &Motion) -> Result<Vec<Vec3>> {
        self.check_source(motion)?;
        let js = motion.joints();
        let g = motion.global_transforms();
        let frames = motion.frames().max(1);
        let mean_vector = |a: usize, b: usize| -> Vec3 {
            g.chunks(js).map(|f| f[a].rotation.inverse() * (f[b].translation - f[a].translation)).sum::<Vec3>()
                / frames as f32
        };
        let rest = self.target.rest_offsets();
        let rt = find_roles(&self.target)?;
        // Thigh + shin: the offsets of the knee (hip → knee) and of the ankle (knee → ankle).
        let leg = |o: &[Vec3], roles: &BTreeMap<Role, usize>| -> f32 {
            [Role::Shin(Side::Left), Role::Foot(Side::Left)]
                .iter()
                .filter_map(|r| roles.get(r))
                .map(|&j| o[j].length())
                .sum::<f32>()
        };
        let rs = find_roles(&self.source)?;
        let (lt, ls) = (leg(&rest, &rt), leg(&motion.offsets, &rs));
        let ratio = if lt > 1e-6 && ls > 1e-6 { ls / lt } else { 1.0 };
        let mut out = Vec::with_capacity(self.target.len());
        for (j, joint) in self.target.joints.iter().enumerate() {
            out.push(match (joint.parent, joint.parent.and_then(|p| self.map[p]), self.map[j]) {
                (Some(p), Some(sp), Some(sj)) => self.correction[p].inverse() * mean_vector(sp, sj),
                (Some(_), _, _) => rest[j] * ratio,
                (None, _, _) => rest[j],
            });
        }
        Ok(out)
    }

    fn check_source(&self, motion: &Motion) -> Result<()> {
        if motion.skeleton.joints.len() != self.source.len()
            || motion
                .skeleton
                .joints
                .iter()
                .zip(&self.source.joints)
                .any(|(a, b)| a.name != b.name || a.parent != b.parent)
        {
            return Err(Error::invalid(
                "retarget",
                ErrorKind::Shape,
                format!(
                    "the motion's skeleton `{}` is not the retargeter's source `{}`",
                    motion.skeleton.name, self.source.name
                ),
            ));
        }
        Ok(())
    }

    /// Retargets `motion` (on the source skeleton) onto the target skeleton with the subject's
    /// proportions ([`Retargeter::target_offsets`]); same frames and rate.
    pub fn retarget(&self, motion: &Motion) -> Result<Motion> {
        let offsets = self.target_offsets(motion)?;
        self.retarget_with_offsets(motion, offsets)
    }

    /// [`Retargeter::retarget`] with given target bone offsets (e.g. the target's own rest
    /// offsets, to keep its proportions; then positions differ from the source's where bone
    /// lengths do).
    pub fn retarget_with_offsets(&self, motion: &Motion, offsets: Vec<Vec3>) -> Result<Motion> {
        self.check_source(motion)?;
        let (js, jt) = (motion.joints(), self.target.len());
        if offsets.len() != jt {
            return Err(Error::invalid(
                "retarget",
                ErrorKind::Shape,
                format!("{} offsets for {jt} joints", offsets.len()),
            ));
        }
        let children: Vec<Vec<usize>> =
            (0..jt).map(|j| self.target.children(j).filter(|&c| self.map[c].is_some()).collect()).collect();
        let g_src = motion.global_transforms();
        let mut rotations = Vec::with_capacity(motion.frames() * jt);
        let mut roots = Vec::with_capacity(motion.frames());
        let mut g = vec![Quat::IDENTITY; jt];
        for f in 0..motion.frames() {
            let src = &g_src[f * js..(f + 1) * js];
            for j in 0..jt {
                let parent = self.target.joints[j].parent.map_or(Quat::IDENTITY, |p| g[p]);
                let mut q = match self.map[j] {
                    Some(s) => (src[s].rotation * self.correction[j]).normalize(),
                    None => parent,
                };
                if let Some(s) = self.map[j] {
                    let pairs: Vec<(Vec3, Vec3, f32)> = children[j]
                        .iter()
                        .filter_map(|&c| {
                            let sc = self.map[c]?;
                            let d = (src[sc].translation - src[s].translation).try_normalize()?;
                            let o = offsets[c];
                            let u = (q * o).try_normalize()?;
                            Some((u, d, o.length()))
                        })
                        .collect();
                    q = (best_rotation(&pairs) * q).normalize();
                }
                g[j] = q;
                rotations.push((parent.inverse() * q).normalize());
            }
            let pelvis_src = self.map[0].map_or(Vec3::ZERO, |s| src[s].translation);
            roots.push(pelvis_src - offsets[0]);
        }
        Motion::new(self.target.clone(), offsets, motion.fps, rotations, roots)
    }
}

/// The rotation taking each `u` onto its `d`: the shortest arc for one pair, the weighted
/// best fit (Kabsch) for several, identity for none.
fn best_rotation(pairs: &[(Vec3, Vec3, f32)]) -> Quat {
    match pairs {
        [] => Quat::IDENTITY,
        [(u, d, _)] => Quat::from_rotation_arc(*u, *d),
        many => {
            // H = Σ w · u dᵀ; R = V · diag(1, 1, det) · Uᵀ.
            let mut h = nalgebra::Matrix3::<f32>::zeros();
            for (u, d, w) in many {
                let u = nalgebra::Vector3::new(u.x, u.y, u.z);
                let d = nalgebra::Vector3::new(d.x, d.y, d.z);
                h += u * d.transpose() * w.max(1e-3);
            }
            let svd = h.svd(true, true);
            let (Some(uu), Some(vt)) = (svd.u, svd.v_t) else { return Quat::IDENTITY };
            let v = vt.transpose();
            let det = (v * uu.transpose()).determinant();
            let fix = nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, det.signum()));
            let r = v * fix * uu.transpose();
            let m = Mat3::from_cols(
                Vec3::new(r[(0, 0)], r[(1, 0)], r[(2, 0)]),
                Vec3::new(r[(0, 1)], r[(1, 1)], r[(2, 1)]),
                Vec3::new(r[(0, 2)], r[(1, 2)], r[(2, 2)]),
            );
            let q = Quat::from_mat3(&m);
            if q.is_finite() {
                q.normalize()
            } else {
                Quat::IDENTITY
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::Joint;

    fn names_of(s: &Skeleton, roles: &BTreeMap<Role, usize>) -> BTreeMap<Role, String> {
        roles.iter().map(|(r, &j)| (*r, s.joints[j].name.clone())).collect()
    }

    /// A skeleton from (name, parent) with bones of 0.1 m along local X (shape is irrelevant to
    /// matching).
    fn chain(name: &str, joints: &[(&str, i32)]) -> Skeleton {
        let joints = joints
            .iter()
            .map(|&(n, p)| Joint {
                name: n.into(),
                parent: (p >= 0).then_some(p as usize),
                offset: if p >= 0 { Vec3::X * 0.1 } else { Vec3::ZERO },
            })
            .collect();
        Skeleton::new(name, joints, Quat::IDENTITY).unwrap()
    }

    #[test]
    fn roles_of_the_common_naming_schemes() {
        let s = Skeleton::xsens23();
        let r = names_of(&s, &find_roles(&s).unwrap());
        assert_eq!(r[&Role::Pelvis], "Pelvis");
        assert_eq!(r[&Role::SpineLow], "L5");
        assert_eq!(r[&Role::Chest], "T8");
        assert_eq!(r[&Role::Neck], "Neck");
        assert_eq!(r[&Role::Collar(Side::Left)], "L_Shoulder");
        assert_eq!(r[&Role::UpperArm(Side::Left)], "L_UpperArm");
        assert_eq!(r[&Role::Thigh(Side::Right)], "R_UpperLeg");
        assert_eq!(r[&Role::Toe(Side::Right)], "R_Toe");

        let mixamo = chain(
            "mixamo",
            &[
                ("mixamorig:Hips", -1),
                ("mixamorig:Spine", 0),
                ("mixamorig:Spine1", 1),
                ("mixamorig:Spine2", 2),
                ("mixamorig:Neck", 3),
                ("mixamorig:Head", 4),
                ("mixamorig:LeftShoulder", 3),
                ("mixamorig:LeftArm", 6),
                ("mixamorig:LeftForeArm", 7),
                ("mixamorig:LeftHand", 8),
                ("mixamorig:RightShoulder", 3),
                ("mixamorig:RightArm", 10),
                ("mixamorig:RightForeArm", 11),
                ("mixamorig:RightHand", 12),
                ("mixamorig:LeftUpLeg", 0),
                ("mixamorig:LeftLeg", 14),
                ("mixamorig:LeftFoot", 15),
                ("mixamorig:LeftToeBase", 16),
                ("mixamorig:RightUpLeg", 0),
                ("mixamorig:RightLeg", 18),
                ("mixamorig:RightFoot", 19),
                ("mixamorig:RightToeBase", 20),
            ],
        );
        let r = names_of(&mixamo, &find_roles(&mixamo).unwrap());
        assert_eq!(r[&Role::Chest], "mixamorig:Spine2");
        assert_eq!(r[&Role::SpineLow], "mixamorig:Spine");
        assert_eq!(r[&Role::Collar(Side::Left)], "mixamorig:LeftShoulder");
        assert_eq!(r[&Role::UpperArm(Side::Left)], "mixamorig:LeftArm");
        assert_eq!(r[&Role::Shin(Side::Left)], "mixamorig:LeftLeg");
        assert_eq!(r[&Role::Thigh(Side::Left)], "mixamorig:LeftUpLeg");

        // SMPL-X: `left_shoulder` is the upper arm, `left_collar` the clavicle.
        let smplx = chain(
            "smplx",
            &[
                ("pelvis", -1),
                ("left_hip", 0),
                ("left_knee", 1),
                ("left_ankle", 2),
                ("left_foot", 3),
                ("right_hip", 0),
                ("right_knee", 5),
                ("right_ankle", 6),
                ("right_foot", 7),
                ("spine1", 0),
                ("spine2", 9),
                ("spine3", 10),
                ("left_collar", 11),
                ("left_shoulder", 12),
                ("left_elbow", 13),
                ("left_wrist", 14),
                ("neck", 11),
                ("head", 16),
                ("right_collar", 11),
                ("right_shoulder", 18),
                ("right_elbow", 19),
                ("right_wrist", 20),
            ],
        );
        let r = names_of(&smplx, &find_roles(&smplx).unwrap());
        assert_eq!(r[&Role::UpperArm(Side::Left)], "left_shoulder");
        assert_eq!(r[&Role::Collar(Side::Right)], "right_collar");
        assert_eq!(r[&Role::Chest], "spine3");
        assert_eq!(r[&Role::SpineLow], "spine1");
        assert_eq!(r[&Role::Foot(Side::Left)], "left_ankle");

        // CMU (lShin) and Bandai-Namco (LowerLeg_L).
        let cmu = chain(
            "cmu",
            &[
                ("hip", -1),
                ("abdomen", 0),
                ("chest", 1),
                ("neck", 2),
                ("head", 3),
                ("lCollar", 2),
                ("lShldr", 5),
                ("lForeArm", 6),
                ("lHand", 7),
                ("rCollar", 2),
                ("rShldr", 9),
                ("rForeArm", 10),
                ("rHand", 11),
                ("lThigh", 0),
                ("lShin", 13),
                ("lFoot", 14),
                ("rThigh", 0),
                ("rShin", 16),
                ("rFoot", 17),
            ],
        );
        let r = names_of(&cmu, &find_roles(&cmu).unwrap());
        assert_eq!(r[&Role::Shin(Side::Left)], "lShin");
        assert_eq!(r[&Role::Forearm(Side::Right)], "rForeArm");
        assert_eq!(r[&Role::Pelvis], "hip");
        assert!(!r.contains_key(&Role::Toe(Side::Left)));
    }

    #[test]
    fn a_skeleton_without_knees_is_refused_by_name() {
        let s = chain("stick", &[("root", -1), ("head", 0)]);
        let e = find_roles(&s).unwrap_err();
        assert_eq!(e.kind(), Some(ErrorKind::UnknownJoint));
        assert!(e.to_string().contains("stick") && e.to_string().contains("knee"), "{e}");
    }

    /// The Xsens skeleton with every joint frame turned by its own constant rotation: the same
    /// rest posture with other bone frames (like a BVH exporter's bone-aligned axes).
    fn rotated_frames(s: &Skeleton, seed: u32) -> (Skeleton, Vec<Quat>) {
        let frame: Vec<Quat> = (0..s.len())
            .map(|j| {
                let a = (j as f32 * 1.7 + seed as f32).sin();
                Quat::from_euler(glam::EulerRot::XYZ, a, 0.5 * a + 0.3, -0.7 * a).normalize()
            })
            .collect();
        let mut t = s.clone();
        t.name = "xsens-rotated".into();
        for (j, joint) in t.joints.iter_mut().enumerate() {
            if let Some(p) = joint.parent {
                // offset in the new parent frame: F_p⁻¹ · offset.
                joint.offset = frame[p].inverse() * s.joints[j].offset;
            }
        }
        (t, frame)
    }

    fn random_motion(s: &Skeleton, frames: usize) -> Motion {
        let mut rot = Vec::new();
        let mut roots = Vec::new();
        for f in 0..frames {
            for j in 0..s.len() {
                let a = ((f * 31 + j * 17) as f32 * 0.37).sin() * 0.6;
                rot.push(Quat::from_euler(glam::EulerRot::ZYX, a, -0.5 * a, 0.3 * a));
            }
            roots.push(Vec3::new(f as f32 * 0.01, 0.0, 0.9));
        }
        Motion::new(s.clone(), s.rest_offsets(), 30.0, rot, roots).unwrap()
    }

    #[test]
    fn other_bone_frames_give_the_same_positions_and_rotations() {
        let s = Skeleton::xsens23();
        let (t, frame) = rotated_frames(&s, 3);
        let m = random_motion(&s, 5);
        // Rest poses: the target's rest in its frames is the same posture as the source's when
        // its local rotations are F_p⁻¹·F_j... so give the reference explicitly.
        let target_ref: Vec<Quat> = (0..t.len())
            .map(|j| match t.joints[j].parent {
                Some(p) => frame[p].inverse() * frame[j],
                None => frame[j],
            })
            .collect();
        let source_ref = vec![Quat::IDENTITY; s.len()];
        let r = Retargeter::new(&s, &t, Reference::Poses { source: &source_ref, target: &target_ref }).unwrap();
        assert!(r.joint_map().iter().filter(|m| m.is_some()).count() >= 18);
        let out = r.retarget_with_offsets(&m, t.rest_offsets()).unwrap();
        let (a, b) = (m.global_transforms(), out.global_transforms());
        for f in 0..m.frames() {
            for j in 0..s.len() {
                let (ga, gb) = (a[f * s.len() + j], b[f * s.len() + j]);
                assert!(ga.translation.distance(gb.translation) < 1e-4, "frame {f} joint {j}");
                // Global rotations agree up to the joint's frame change: G_t = G_s · F_j.
                if r.joint_map()[j].is_some() {
                    let want = ga.rotation * frame[j];
                    assert!(crate::rotation::angle_between_rad(want, gb.rotation) < 1e-3, "frame {f} joint {j}");
                }
            }
        }
    }

    #[test]
    fn proportions_follow_the_source_and_the_pelvis_stays_put() {
        // A source 20 % taller than the target: the retargeted bones take the source's lengths.
        let t = Skeleton::xsens23();
        let mut s = t.clone();
        s.name = "tall".into();
        for j in s.joints.iter_mut() {
            j.offset *= 1.2;
        }
        let m = random_motion(&s, 4);
        let r = Retargeter::new(&s, &t, Reference::RestPose).unwrap();
        let out = r.retarget(&m).unwrap();
        let shin = t.index_of("L_LowerLeg").unwrap();
        let want = s.joints[shin].offset.length();
        assert!((out.offsets[shin].length() - want).abs() < 1e-4);
        let (a, b) = (m.global_positions(), out.global_positions());
        for (p, q) in a.iter().zip(&b) {
            assert!(p.distance(*q) < 1e-3, "{p} vs {q}");
        }
        // Its own proportions instead: the pelvis still follows the source pelvis.
        let own = r.retarget_with_offsets(&m, t.rest_offsets()).unwrap();
        let p = own.global_positions();
        assert!(p[0].distance(a[0]) < 1e-5);
        // The head of the shorter body is lower than the source's.
        let h = t.head();
        assert!(p[h].z < a[h].z - 0.05);
    }

    #[test]
    fn a_hand_made_bent_knee_maps_onto_a_skeleton_with_an_extra_spine_joint() {
        // Source: Xsens. Target: Xsens without T12 (fewer spine joints), same frames.
        let s = Skeleton::xsens23();
        let mut joints = Vec::new();
        let mut index = vec![usize::MAX; s.len()];
        let drop = s.index_of("T12").unwrap();
        for (j, joint) in s.joints.iter().enumerate() {
            if j == drop {
                continue;
            }
            let mut parent = joint.parent;
            let mut offset = joint.offset;
            if parent == Some(drop) {
                offset += s.joints[drop].offset;
                parent = s.joints[drop].parent;
            }
            index[j] = joints.len();
            joints.push(Joint { name: joint.name.clone(), parent: parent.map(|p| index[p]), offset });
        }
        let t = Skeleton::new("xsens22", joints, Quat::IDENTITY).unwrap();
        let mut rot = vec![Quat::IDENTITY; s.len()];
        let knee = s.index_of("L_LowerLeg").unwrap();
        rot[knee] = Quat::from_rotation_y(1.2);
        rot[s.index_of("R_UpperLeg").unwrap()] = Quat::from_rotation_y(-0.9);
        let m = Motion::new(s.clone(), s.rest_offsets(), 30.0, rot, vec![Vec3::new(0.0, 0.0, 1.0)]).unwrap();
        let out = Retargeter::new(&s, &t, Reference::RestPose).unwrap().retarget(&m).unwrap();
        let (a, b) = (m.global_positions(), out.global_positions());
        // Expected by hand: the left ankle is behind the knee by sin(1.2)·|shin| and up by
        // (1 − cos 1.2)·|shin|.
        let shin = s.joints[s.index_of("L_Foot").unwrap()].offset.length();
        let ka = a[knee];
        let aa = a[s.index_of("L_Foot").unwrap()];
        assert!((ka.z - aa.z - shin * 1.2f32.cos()).abs() < 1e-3);
        for name in ["L_Foot", "L_Toe", "R_Foot", "Head", "L_Hand", "R_Hand"] {
            let (i, k) = (s.index_of(name).unwrap(), t.index_of(name).unwrap());
            assert!(a[i].distance(b[k]) < 1e-3, "{name}: {} vs {}", a[i], b[k]);
        }
    }
}
