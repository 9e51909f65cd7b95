//! glTF 2.0 export of a [`Motion`] as a binary `.glb`.
//!
//! Layout of the file:
//! - **One node per joint**, named after the joint, nested as the skeleton is; each node's rest
//!   translation is the motion's bone offset (metres, parent frame), its rest rotation the identity
//!   (hmd2's rest pose), so the node tree is exactly hmd2's forward kinematics.
//! - **Axes**: glTF is Y up, hmd2 Z up. With [`GltfOptions::y_up`] (default) the joint tree hangs
//!   under one extra node, `hmd2_z_up_to_y_up`, whose rotation is −90° about X (it maps hmd2's +Z
//!   to glTF's +Y). The joint nodes keep hmd2's numbers unchanged; a viewer shows the body upright.
//! - **One animation**, `motion`, LINEAR: a translation channel on the root joint
//!   (`root_translation + offset_root` per frame, as FK places the root) and a rotation channel on
//!   every joint (the local rotations, xyzw as glTF wants, signs chosen so consecutive keys lie in
//!   one hemisphere and interpolate the short way). Key `f` is at `f / fps` seconds.
//! - Optionally (**default on**) a **skin** over the joint nodes, with inverse bind matrices of the
//!   rest pose (identity rotations, the motion's offsets, root at its offset) in the joint tree's
//!   space. There is no mesh: the skin lets importers (Blender) build an armature.
//!
//! Every accessor has its own buffer view in one binary chunk; no extensions are used.

use std::borrow::Cow;
use std::path::Path;

use glam::{Mat4, Quat};
use gltf_json as json;
use json::validation::Checked::Valid;
use json::validation::USize64;

use crate::error::{Error, ErrorKind, Location, Result};
use crate::motion::Motion;
use crate::skeleton::{Joint, Skeleton};

/// Options of [`motion_to_glb`].
#[derive(Debug, Clone, PartialEq)]
pub struct GltfOptions {
    /// Hang the joints under a node that turns hmd2's Z up into glTF's Y up.
    pub y_up: bool,
    /// Add a skin over the joint nodes (with rest-pose inverse bind matrices).
    pub skin: bool,
    /// The animation's name.
    pub animation_name: String,
}

impl Default for GltfOptions {
    fn default() -> Self {
        Self { y_up: true, skin: true, animation_name: "motion".to_string() }
    }
}

/// Name of the axis-change node (see the module docs).
pub const Y_UP_NODE: &str = "hmd2_z_up_to_y_up";

/// Builds the binary chunk, one aligned view per accessor.
struct Bin {
    data: Vec<u8>,
    views: Vec<(usize, usize)>,
}

impl Bin {
    fn push_f32s(&mut self, values: impl IntoIterator<Item = f32>) -> usize {
        self.data.resize(self.data.len().div_ceil(4) * 4, 0);
        let start = self.data.len();
        for v in values {
            self.data.extend_from_slice(&v.to_le_bytes());
        }
        self.views.push((start, self.data.len() - start));
        self.views.len() - 1
    }
}

fn accessor(
    root: &mut json::Root,
    view: json::Index<json::buffer::View>,
    count: usize,
    ty: json::accessor::Type,
    min_max: Option<(f32, f32)>,
) -> json::Index<json::Accessor> {
    root.push(json::Accessor {
        buffer_view: Some(view),
        byte_offset: Some(USize64(0)),
        count: USize64::from(count),
        component_type: Valid(json::accessor::GenericComponentType(json::accessor::ComponentType::F32)),
        extensions: Default::default(),
        extras: Default::default(),
        type_: Valid(ty),
        min: min_max.map(|(a, _)| json::Value::from(vec![a])),
        max: min_max.map(|(_, b)| json::Value::from(vec![b])),
        name: None,
        normalized: false,
        sparse: None,
    })
}

/// The motion as `.glb` bytes (see the module docs).
pub fn motion_to_glb(motion: &Motion, opts: &GltfOptions) -> Result<Vec<u8>> {
    let frames = motion.frames();
    let n = motion.joints();
    if frames == 0 {
        return Err(Error::invalid("glTF export", ErrorKind::Empty, "the motion has no frames"));
    }
    let skel = &motion.skeleton;
    let mut root = json::Root {
        asset: json::Asset {
            generator: Some(format!("hmd2-core {}", env!("CARGO_PKG_VERSION"))),
            ..Default::default()
        },
        ..Default::default()
    };

    // Binary data.
    let mut bin = Bin { data: Vec::new(), views: Vec::new() };
    let times = bin.push_f32s((0..frames).map(|f| (f as f64 / motion.fps) as f32));
    let root_index = skel.joints.iter().position(|j| j.parent.is_none()).unwrap_or(0);
    let translations =
        bin.push_f32s(motion.root_translations.iter().flat_map(|t| (*t + motion.offsets[root_index]).to_array()));
    let mut rotation_views = Vec::with_capacity(n);
    for j in 0..n {
        let mut prev = Quat::IDENTITY;
        let keys: Vec<f32> = (0..frames)
            .flat_map(|f| {
                let mut q = motion.local_rotations[f * n + j].normalize();
                if q.dot(prev) < 0.0 {
                    q = -q;
                }
                prev = q;
                q.to_array()
            })
            .collect();
        rotation_views.push(bin.push_f32s(keys));
    }
    let ibm_view = opts.skin.then(|| {
        // Rest pose: identity rotations, the motion's offsets, root at its offset.
        let mut rest = vec![Mat4::IDENTITY; n];
        for (j, joint) in skel.joints.iter().enumerate() {
            let local = Mat4::from_translation(motion.offsets[j]);
            rest[j] = joint.parent.map_or(local, |p| rest[p] * local);
        }
        bin.push_f32s(rest.iter().flat_map(|m| m.inverse().to_cols_array()))
    });

    let buffer = root.push(json::Buffer {
        byte_length: USize64::from(bin.data.len()),
        extensions: Default::default(),
        extras: Default::default(),
        name: None,
        uri: None,
    });
    let views: Vec<json::Index<json::buffer::View>> = bin
        .views
        .iter()
        .map(|&(offset, length)| {
            root.push(json::buffer::View {
                buffer,
                byte_length: USize64::from(length),
                byte_offset: Some(USize64::from(offset)),
                byte_stride: None,
                extensions: Default::default(),
                extras: Default::default(),
                name: None,
                target: None,
            })
        })
        .collect();
    let t_last = ((frames - 1) as f64 / motion.fps) as f32;
    let time_acc = accessor(&mut root, views[times], frames, json::accessor::Type::Scalar, Some((0.0, t_last)));
    let trans_acc = accessor(&mut root, views[translations], frames, json::accessor::Type::Vec3, None);
    let rot_accs: Vec<_> = rotation_views
        .iter()
        .map(|&v| accessor(&mut root, views[v], frames, json::accessor::Type::Vec4, None))
        .collect();

    // Nodes: joints first (node j = joint j), then the axis-change node.
    let mut joint_nodes = Vec::with_capacity(n);
    for (j, joint) in skel.joints.iter().enumerate() {
        let children: Vec<json::Index<json::Node>> = skel.children(j).map(|c| json::Index::new(c as u32)).collect();
        let translation =
            if j == root_index { motion.offsets[j] + motion.root_translations[0] } else { motion.offsets[j] };
        joint_nodes.push(root.push(json::Node {
            name: Some(joint.name.clone()),
            translation: Some(translation.to_array()),
            children: (!children.is_empty()).then_some(children),
            ..Default::default()
        }));
    }
    let top = if opts.y_up {
        let q = Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
        root.push(json::Node {
            name: Some(Y_UP_NODE.to_string()),
            rotation: Some(json::scene::UnitQuaternion(q.to_array())),
            children: Some(vec![joint_nodes[root_index]]),
            ..Default::default()
        })
    } else {
        joint_nodes[root_index]
    };
    let scene = root.push(json::Scene {
        extensions: Default::default(),
        extras: Default::default(),
        name: Some(skel.name.clone()),
        nodes: vec![top],
    });
    root.scene = Some(scene);

    // Animation.
    let mut samplers = Vec::with_capacity(n + 1);
    let mut channels = Vec::with_capacity(n + 1);
    let mut add = |node: json::Index<json::Node>, output, path| {
        samplers.push(json::animation::Sampler {
            extensions: Default::default(),
            extras: Default::default(),
            input: time_acc,
            interpolation: Valid(json::animation::Interpolation::Linear),
            output,
        });
        channels.push(json::animation::Channel {
            sampler: json::Index::new((samplers.len() - 1) as u32),
            target: json::animation::Target {
                extensions: Default::default(),
                extras: Default::default(),
                node,
                path: Valid(path),
            },
            extensions: Default::default(),
            extras: Default::default(),
        });
    };
    add(joint_nodes[root_index], trans_acc, json::animation::Property::Translation);
    for (j, acc) in rot_accs.iter().enumerate() {
        add(joint_nodes[j], *acc, json::animation::Property::Rotation);
    }
    root.push(json::Animation {
        extensions: Default::default(),
        extras: Default::default(),
        channels,
        name: Some(opts.animation_name.clone()),
        samplers,
    });

    if let Some(v) = ibm_view {
        let ibm = accessor(&mut root, views[v], n, json::accessor::Type::Mat4, None);
        root.push(json::Skin {
            extensions: Default::default(),
            extras: Default::default(),
            inverse_bind_matrices: Some(ibm),
            joints: joint_nodes.clone(),
            name: Some(skel.name.clone()),
            skeleton: Some(joint_nodes[root_index]),
        });
    }

    let json_text = json::serialize::to_string(&root)
        .map_err(|e| Error::invalid("glTF export", ErrorKind::Syntax, format!("JSON: {e}")))?;
    let glb = ::gltf::binary::Glb {
        header: ::gltf::binary::Header { magic: *b"glTF", version: 2, length: 0 },
        json: Cow::Owned(json_text.into_bytes()),
        bin: Some(Cow::Owned(bin.data)),
    };
    glb.to_vec().map_err(|e| Error::invalid("glTF export", ErrorKind::Shape, format!("GLB: {e}")))
}

/// Writes the motion as a `.glb` file (see the module docs).
pub fn write_glb(path: &Path, motion: &Motion, opts: &GltfOptions) -> Result<()> {
    let bytes = motion_to_glb(motion, opts)?;
    std::fs::write(path, bytes).map_err(|e| Error::io(path, e))
}

/// Reads a motion from a `.glb`/`.gltf` file: the one [`write_glb`] writes, or any file with a
/// node tree and one animation (see [`glb_to_motion`]).
pub fn read_glb(path: &Path) -> Result<Motion> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    glb_to_motion(&bytes, path)
}

/// Parses glTF bytes into a [`Motion`]:
/// - **joints**: the first skin's joints, else every node except [`Y_UP_NODE`], ordered parents
///   first; names from the nodes (`joint<i>` when unnamed);
/// - **axes**: when the root joint hangs under [`Y_UP_NODE`] the numbers are already hmd2's (Z up);
///   otherwise the file is taken as glTF's Y up and turned +90° about X;
/// - **motion**: the first animation's rotation channels per joint and the root's translation
///   channel, key `f` as frame `f`, the rate from the key times (all channels must share them);
///   joints without a channel keep their rest rotation. The root's offset is zero and its
///   translation is the whole root position, so positions equal the file's exactly.
pub fn glb_to_motion(bytes: &[u8], path: &Path) -> Result<Motion> {
    let bad = |kind, detail: String| Error::data(path, Location::Whole, kind, detail);
    let (doc, buffers, _) =
        ::gltf::import_slice(bytes).map_err(|e| bad(ErrorKind::Syntax, format!("not a readable glTF file: {e}")))?;
    let nodes: Vec<::gltf::Node> = doc.nodes().collect();
    let mut parent = vec![None; nodes.len()];
    for n in &nodes {
        for c in n.children() {
            parent[c.index()] = Some(n.index());
        }
    }
    let is_joint: Vec<bool> = match doc.skins().next() {
        Some(skin) => {
            let mut v = vec![false; nodes.len()];
            skin.joints().for_each(|n| v[n.index()] = true);
            v
        }
        None => nodes.iter().map(|n| n.name() != Some(Y_UP_NODE)).collect(),
    };
    // Parents first: depth-first from the joint roots, children in file order.
    let mut order = Vec::new();
    let mut stack: Vec<usize> =
        (0..nodes.len()).rev().filter(|&i| is_joint[i] && !parent[i].is_some_and(|p| is_joint[p])).collect();
    while let Some(i) = stack.pop() {
        order.push(i);
        stack.extend(
            nodes[i].children().map(|c| c.index()).filter(|&c| is_joint[c]).collect::<Vec<_>>().into_iter().rev(),
        );
    }
    if order.is_empty() {
        return Err(bad(ErrorKind::Empty, "no joint nodes".into()));
    }
    let roots = order.iter().filter(|&&i| !parent[i].is_some_and(|p| is_joint[p])).count();
    if roots != 1 {
        return Err(bad(ErrorKind::Shape, format!("{roots} joint trees; a skeleton has one root")));
    }
    let mut joint_of = vec![usize::MAX; nodes.len()];
    order.iter().enumerate().for_each(|(j, &i)| joint_of[i] = j);
    let root_node = order[0];
    let z_up = parent[root_node].is_some_and(|p| nodes[p].name() == Some(Y_UP_NODE));
    let to_z_up = if z_up { Quat::IDENTITY } else { Quat::from_rotation_x(std::f32::consts::FRAC_PI_2) };

    let n = order.len();
    let mut joints = Vec::with_capacity(n);
    let mut rest_rotation = Vec::with_capacity(n);
    for (j, &i) in order.iter().enumerate() {
        let (t, r, _) = nodes[i].transform().decomposed();
        let offset = if j == 0 { glam::Vec3::ZERO } else { glam::Vec3::from_array(t) };
        let name = nodes[i].name().map_or_else(|| format!("joint{j}"), str::to_string);
        joints.push(Joint { name, parent: parent[i].filter(|&p| is_joint[p]).map(|p| joint_of[p]), offset });
        rest_rotation.push(Quat::from_array(r));
    }
    let (root_t, _, _) = nodes[root_node].transform().decomposed();

    let mut times: Option<Vec<f32>> = None;
    let mut rot: Vec<Option<Vec<Quat>>> = vec![None; n];
    let mut root_translation: Option<Vec<glam::Vec3>> = None;
    if let Some(anim) = doc.animations().next() {
        for ch in anim.channels() {
            let node = ch.target().node().index();
            let j = joint_of[node];
            if j == usize::MAX {
                continue;
            }
            let r = ch.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
            let t: Vec<f32> = r
                .read_inputs()
                .ok_or_else(|| bad(ErrorKind::Missing, "an animation channel has no key times".into()))?
                .collect();
            match &times {
                Some(prev) if prev.len() != t.len() => {
                    return Err(bad(
                        ErrorKind::Shape,
                        format!("channels have {} and {} keys; all channels must share key times", prev.len(), t.len()),
                    ))
                }
                None => times = Some(t),
                _ => {}
            }
            match r.read_outputs() {
                Some(::gltf::animation::util::ReadOutputs::Rotations(q)) => {
                    rot[j] = Some(q.into_f32().map(Quat::from_array).collect())
                }
                Some(::gltf::animation::util::ReadOutputs::Translations(v)) if j == 0 => {
                    root_translation = Some(v.map(glam::Vec3::from_array).collect())
                }
                _ => {}
            }
        }
    }
    let times = times.unwrap_or_else(|| vec![0.0]);
    let frames = times.len();
    if frames == 0 {
        return Err(bad(ErrorKind::Empty, "the animation has no keys".into()));
    }
    let span = times[frames - 1] - times[0];
    let fps = if frames > 1 && span > 0.0 { (frames - 1) as f64 / span as f64 } else { 30.0 };
    let mut local_rotations = Vec::with_capacity(frames * n);
    let mut root_translations = Vec::with_capacity(frames);
    for f in 0..frames {
        for j in 0..n {
            let q = rot[j].as_ref().and_then(|v| v.get(f).copied()).unwrap_or(rest_rotation[j]);
            local_rotations.push(if j == 0 { to_z_up * q } else { q });
        }
        let t = root_translation.as_ref().and_then(|v| v.get(f).copied()).unwrap_or(glam::Vec3::from_array(root_t));
        root_translations.push(to_z_up * t);
    }
    let name = doc
        .scenes()
        .next()
        .and_then(|s| s.name().map(str::to_string))
        .or_else(|| path.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "motion".to_string());
    let rebase = |e: Error| match e {
        Error::Invalid { kind, detail, what } => bad(kind, format!("{what}: {detail}")),
        other => other,
    };
    let skeleton = Skeleton::new(name, joints, Quat::IDENTITY).map_err(rebase)?;
    let offsets = skeleton.rest_offsets();
    Motion::new(skeleton, offsets, fps, local_rotations, root_translations).map_err(rebase)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::Skeleton;
    use glam::Vec3;

    fn wave(frames: usize) -> Motion {
        let s = Skeleton::xsens23();
        let n = s.len();
        let mut rots = Vec::new();
        let mut roots = Vec::new();
        for f in 0..frames {
            let t = f as f32 / 30.0;
            for j in 0..n {
                rots.push(Quat::from_euler(
                    glam::EulerRot::ZXY,
                    0.3 * (t + j as f32).sin(),
                    0.2 * (2.0 * t - j as f32).cos(),
                    if j == 0 { 3.0 * t } else { 0.1 * t },
                ));
            }
            roots.push(Vec3::new(t, 0.5 * t, 0.9 + 0.05 * (4.0 * t).sin()));
        }
        Motion::new(s.clone(), s.rest_offsets(), 30.0, rots, roots).unwrap()
    }

    /// Imports the .glb with the `gltf` crate, samples every key and runs FK over the node tree.
    fn import_positions(bytes: &[u8]) -> (Vec<String>, Vec<f32>, Vec<Vec<Vec3>>) {
        let (doc, buffers, _) = ::gltf::import_slice(bytes).unwrap();
        let nodes: Vec<::gltf::Node> = doc.nodes().collect();
        let mut parent = vec![None; nodes.len()];
        for n in &nodes {
            for c in n.children() {
                parent[c.index()] = Some(n.index());
            }
        }
        let anim = doc.animations().next().unwrap();
        let mut times = Vec::new();
        let mut rot: Vec<Option<Vec<Quat>>> = vec![None; nodes.len()];
        let mut trans: Vec<Option<Vec<Vec3>>> = vec![None; nodes.len()];
        for ch in anim.channels() {
            let r = ch.reader(|b| Some(&buffers[b.index()]));
            times = r.read_inputs().unwrap().collect();
            let node = ch.target().node().index();
            match r.read_outputs().unwrap() {
                ::gltf::animation::util::ReadOutputs::Translations(t) => {
                    trans[node] = Some(t.map(Vec3::from_array).collect())
                }
                ::gltf::animation::util::ReadOutputs::Rotations(q) => {
                    rot[node] = Some(q.into_f32().map(Quat::from_array).collect())
                }
                _ => panic!("unexpected channel"),
            }
        }
        let names: Vec<String> = nodes.iter().map(|n| n.name().unwrap_or("").to_string()).collect();
        // Joint nodes only (the axis-change node is left out: positions in hmd2's frame).
        let joint_nodes: Vec<usize> = (0..nodes.len()).filter(|&i| names[i] != Y_UP_NODE).collect();
        let mut out = Vec::new();
        for f in 0..times.len() {
            let mut g = vec![Mat4::IDENTITY; nodes.len()];
            for &i in &joint_nodes {
                let (t0, r0, _) = nodes[i].transform().decomposed();
                let t = trans[i].as_ref().map_or(Vec3::from_array(t0), |v| v[f]);
                let r = rot[i].as_ref().map_or(Quat::from_array(r0), |v| v[f]);
                let local = Mat4::from_rotation_translation(r, t);
                g[i] = match parent[i] {
                    Some(p) if names[p] != Y_UP_NODE => g[p] * local,
                    _ => local,
                };
            }
            out.push(joint_nodes.iter().map(|&i| g[i].w_axis.truncate()).collect());
        }
        (joint_nodes.iter().map(|&i| names[i].clone()).collect(), times, out)
    }

    #[test]
    fn glb_import_reproduces_fk() {
        let m = wave(45);
        let bytes = motion_to_glb(&m, &GltfOptions::default()).unwrap();
        let (names, times, positions) = import_positions(&bytes);
        assert_eq!(names, m.skeleton.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>());
        assert_eq!(times.len(), 45);
        assert!((times[30] - 1.0).abs() < 1e-6);
        let expect = m.global_positions();
        for (f, frame) in positions.iter().enumerate() {
            for (j, p) in frame.iter().enumerate() {
                let e = expect[f * m.joints() + j];
                assert!((*p - e).length() < 1e-3, "frame {f} joint {j}: {p} vs {e}");
            }
        }
        // The document validates, has one skin over 23 joints and the axis-change node on top.
        let g = ::gltf::Gltf::from_slice(&bytes).unwrap();
        assert_eq!(g.skins().next().unwrap().joints().count(), 23);
        let top = g.default_scene().unwrap().nodes().next().unwrap();
        assert_eq!(top.name(), Some(Y_UP_NODE));
        // Its rotation maps hmd2 +Z to glTF +Y.
        let (_, r, _) = top.transform().decomposed();
        assert!((Quat::from_array(r) * Vec3::Z - Vec3::Y).length() < 1e-6);
    }

    #[test]
    fn options_and_errors() {
        let m = wave(1);
        let bytes = motion_to_glb(&m, &GltfOptions { y_up: false, skin: false, ..Default::default() }).unwrap();
        let g = ::gltf::Gltf::from_slice(&bytes).unwrap();
        assert_eq!(g.skins().count(), 0);
        assert_eq!(g.nodes().count(), 23);
        assert_eq!(g.default_scene().unwrap().nodes().next().unwrap().name(), Some("Pelvis"));
        let empty = Motion::new(m.skeleton.clone(), m.offsets.clone(), 30.0, vec![], vec![]).unwrap();
        assert_eq!(motion_to_glb(&empty, &GltfOptions::default()).unwrap_err().kind(), Some(ErrorKind::Empty));
        let d = tempfile::tempdir().unwrap();
        write_glb(&d.path().join("m.glb"), &m, &GltfOptions::default()).unwrap();
        assert!(std::fs::metadata(d.path().join("m.glb")).unwrap().len() > 100);
    }

    #[test]
    fn read_glb_round_trips_positions() {
        let m = wave(12);
        for y_up in [true, false] {
            let bytes = motion_to_glb(&m, &GltfOptions { y_up, ..Default::default() }).unwrap();
            let back = glb_to_motion(&bytes, Path::new("wave.glb")).unwrap();
            assert_eq!(back.frames(), 12);
            assert!((back.fps - 30.0).abs() < 1e-3, "{}", back.fps);
            let names: Vec<_> = back.skeleton.joints.iter().map(|j| j.name.clone()).collect();
            assert_eq!(names, m.skeleton.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>());
            let (a, b) = (m.global_positions(), back.global_positions());
            // Without the axis node the file reads as Y up: turned +90° about X.
            let c = if y_up { Quat::IDENTITY } else { Quat::from_rotation_x(std::f32::consts::FRAC_PI_2) };
            let worst = a.iter().zip(&b).map(|(x, y)| (c * *x).distance(*y)).fold(0.0, f32::max);
            assert!(worst < 1e-5, "y_up {y_up}: {worst}");
        }
    }

    #[test]
    fn read_glb_rejects_garbage() {
        let e = glb_to_motion(b"glTF\x02\x00\x00\x00garbage", Path::new("x.glb")).unwrap_err();
        assert!(matches!(e, Error::Data { kind: ErrorKind::Syntax, .. }), "{e}");
        assert!(e.to_string().contains("x.glb"), "{e}");
    }
}
