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

use crate::error::{Error, ErrorKind, Result};
use crate::motion::Motion;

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
}
