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
//!   space; the skin lets importers (Blender) build an armature.
//! - With the skin, optionally (**default on**, [`GltfOptions::mesh`]) a **body mesh** so that any
//!   glTF viewer shows a body, not only invisible joints: one capsule per bone (parent joint to
//!   child joint, radius from the bone's length, see [`bone_radius`]) and a sphere on every end
//!   joint, in the rest pose, each vertex bound rigidly (weight 1) to the joint the bone hangs from
//!   (a bone is rigid in its parent's frame). One primitive, one matte orange material, on its own
//!   root node [`MESH_NODE`] without a transform, as glTF wants for skinned meshes.
//!
//! Every accessor has its own buffer view in one binary chunk; no extensions are used. The files
//! pass the Khronos glTF validator without errors (`crates/hmd2-cli/tests/glb_validator.rs`).

use std::borrow::Cow;
use std::path::Path;

use glam::{Mat4, Quat, Vec3};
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
    /// Add the skinned body mesh (capsules per bone; see the module docs). Needs [`Self::skin`];
    /// ignored without it.
    pub mesh: bool,
    /// The animation's name.
    pub animation_name: String,
}

impl Default for GltfOptions {
    fn default() -> Self {
        Self { y_up: true, skin: true, mesh: true, animation_name: "motion".to_string() }
    }
}

/// Name of the axis-change node (see the module docs).
pub const Y_UP_NODE: &str = "hmd2_z_up_to_y_up";

/// Name of the node that carries the skinned body mesh (see the module docs).
pub const MESH_NODE: &str = "hmd2_body_mesh";

/// The body mesh's colour (linear RGBA, the viewer's body orange).
const BODY_COLOUR: [f32; 4] = [0.9, 0.35, 0.05, 1.0];

/// Radius (m) of a bone's capsule in the body mesh: 18 % of its length, kept within 2.5–6 cm so
/// that short spine links stay visible and long leg bones do not swell.
pub fn bone_radius(length_m: f32) -> f32 {
    (0.18 * length_m).clamp(0.025, 0.06)
}

/// Radius (m) of the sphere on an end joint: 10 cm for a head, 4 cm otherwise (hands, feet).
fn end_radius(name: &str) -> f32 {
    if name.to_ascii_lowercase().contains("head") {
        0.1
    } else {
        0.04
    }
}

/// Builds the binary chunk, one aligned view per accessor.
struct Bin {
    data: Vec<u8>,
    views: Vec<(usize, usize, Option<json::buffer::Target>)>,
}

impl Bin {
    fn push_bytes(&mut self, bytes: impl IntoIterator<Item = [u8; 4]>, target: Option<json::buffer::Target>) -> usize {
        self.data.resize(self.data.len().div_ceil(4) * 4, 0);
        let start = self.data.len();
        for b in bytes {
            self.data.extend_from_slice(&b);
        }
        self.views.push((start, self.data.len() - start, target));
        self.views.len() - 1
    }

    fn push_f32s(&mut self, values: impl IntoIterator<Item = f32>) -> usize {
        self.push_bytes(values.into_iter().map(f32::to_le_bytes), None)
    }

    /// `values` as u16, the view exactly `2 · len` bytes long.
    fn push_u16s(&mut self, values: &[u16], target: Option<json::buffer::Target>) -> usize {
        let words = values.chunks(2).map(|c| {
            let [a, b] = c[0].to_le_bytes();
            let [x, y] = c.get(1).copied().unwrap_or(0).to_le_bytes();
            [a, b, x, y]
        });
        let view = self.push_bytes(words, target);
        self.views[view].1 = 2 * values.len();
        view
    }
}

fn accessor(
    root: &mut json::Root,
    view: json::Index<json::buffer::View>,
    count: usize,
    ty: json::accessor::Type,
    min_max: Option<(f32, f32)>,
) -> json::Index<json::Accessor> {
    let min_max = min_max.map(|(a, b)| (vec![a], vec![b]));
    typed_accessor(root, view, count, ty, json::accessor::ComponentType::F32, min_max)
}

fn typed_accessor(
    root: &mut json::Root,
    view: json::Index<json::buffer::View>,
    count: usize,
    ty: json::accessor::Type,
    component: json::accessor::ComponentType,
    min_max: Option<(Vec<f32>, Vec<f32>)>,
) -> json::Index<json::Accessor> {
    let (min, max) = min_max.map_or((None, None), |(a, b)| (Some(json::Value::from(a)), Some(json::Value::from(b))));
    root.push(json::Accessor {
        buffer_view: Some(view),
        byte_offset: Some(USize64(0)),
        count: USize64::from(count),
        component_type: Valid(json::accessor::GenericComponentType(component)),
        extensions: Default::default(),
        extras: Default::default(),
        type_: Valid(ty),
        min,
        max,
        name: None,
        normalized: false,
        sparse: None,
    })
}

/// The body mesh in the rest pose (the skin's bind space): per vertex a position, a unit normal
/// and the one joint it is bound to; triangles counter-clockwise seen from outside.
#[derive(Debug, Default)]
struct BodyMesh {
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    joints: Vec<u16>,
    indices: Vec<u32>,
}

/// Segments around a capsule and rings per half sphere.
const AROUND: usize = 10;
const RINGS: usize = 3;

impl BodyMesh {
    /// A capsule from `a` to `b` (a sphere when they coincide) of radius `r`, bound to `joint`.
    fn capsule(&mut self, a: Vec3, b: Vec3, r: f32, joint: u16) {
        let len = a.distance(b);
        let d = if len > 1e-6 { (b - a) / len } else { Vec3::Z };
        // Right-handed basis (u, w, d): the ring runs counter-clockwise seen from +d.
        let u = d.any_orthonormal_vector();
        let w = d.cross(u);
        let half = std::f32::consts::FRAC_PI_2;
        // Rings from the bottom (around a) to the top (around b): latitude phi in (−π/2, π/2);
        // the equator ring is doubled (at a and at b) unless the capsule is a sphere.
        let mut rings: Vec<(Vec3, f32)> = (1..=RINGS).map(|k| (a, -half + k as f32 * half / RINGS as f32)).collect();
        let first_top = if len > 1e-6 { 0 } else { 1 };
        rings.extend((first_top..RINGS).map(|k| (b, k as f32 * half / RINGS as f32)));
        let base = self.positions.len() as u32;
        let mut vertex = |centre: Vec3, n: Vec3| {
            self.positions.push(centre + r * n);
            self.normals.push(n);
            self.joints.push(joint);
        };
        vertex(a, -d);
        for &(centre, phi) in &rings {
            let (sp, cp) = phi.sin_cos();
            for i in 0..AROUND {
                let (st, ct) = (i as f32 * std::f32::consts::TAU / AROUND as f32).sin_cos();
                vertex(centre, (cp * (ct * u + st * w) + sp * d).normalize());
            }
        }
        vertex(b, d);
        let top = base + 1 + (rings.len() * AROUND) as u32;
        let ring = |k: usize, i: usize| base + 1 + (k * AROUND + i % AROUND) as u32;
        for i in 0..AROUND {
            self.indices.extend([base, ring(0, i + 1), ring(0, i)]);
            for k in 0..rings.len() - 1 {
                let (a0, a1, b0, b1) = (ring(k, i), ring(k, i + 1), ring(k + 1, i), ring(k + 1, i + 1));
                self.indices.extend([a0, a1, b0, a1, b1, b0]);
            }
            let last = rings.len() - 1;
            self.indices.extend([top, ring(last, i), ring(last, i + 1)]);
        }
    }

    /// One capsule per bone (bound to the parent joint) and a sphere on each end joint (bound to
    /// it), at the rest positions `rest`.
    fn body(skel: &Skeleton, rest: &[Vec3]) -> Self {
        let mut mesh = Self::default();
        for (j, joint) in skel.joints.iter().enumerate() {
            if let Some(p) = joint.parent {
                let len = rest[p].distance(rest[j]);
                // Coincident joints (zero-length links in some BVH rigs) draw nothing.
                if len > 1e-4 {
                    mesh.capsule(rest[p], rest[j], bone_radius(len), p as u16);
                }
            }
            if skel.children(j).next().is_none() {
                mesh.capsule(rest[j], rest[j], end_radius(&joint.name), j as u16);
            }
        }
        mesh
    }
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
    // Rest pose: identity rotations, the motion's offsets, root at its offset.
    let mut rest = vec![Mat4::IDENTITY; n];
    for (j, joint) in skel.joints.iter().enumerate() {
        let local = Mat4::from_translation(motion.offsets[j]);
        rest[j] = joint.parent.map_or(local, |p| rest[p] * local);
    }
    let ibm_view = opts.skin.then(|| bin.push_f32s(rest.iter().flat_map(|m| m.inverse().to_cols_array())));
    // JOINTS_0 holds u16 joint indices.
    let mesh_views = (opts.skin && opts.mesh && n <= usize::from(u16::MAX)).then(|| {
        let rest_positions: Vec<Vec3> = rest.iter().map(|m| m.w_axis.truncate()).collect();
        let mesh = BodyMesh::body(skel, &rest_positions);
        let array = Some(json::buffer::Target::ArrayBuffer);
        let (lo, hi) =
            mesh.positions.iter().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        let positions = bin.push_bytes(mesh.positions.iter().flat_map(|p| p.to_array().map(f32::to_le_bytes)), array);
        let normals = bin.push_bytes(mesh.normals.iter().flat_map(|p| p.to_array().map(f32::to_le_bytes)), array);
        let joints = bin.push_bytes(
            mesh.joints.iter().flat_map(|&j| {
                let [a, b] = j.to_le_bytes();
                [[a, b, 0, 0], [0; 4]]
            }),
            array,
        );
        let weights =
            bin.push_bytes(mesh.joints.iter().flat_map(|_| [1f32, 0.0, 0.0, 0.0].map(f32::to_le_bytes)), array);
        // u16 indices while they fit (every skeleton hmd2 reads), else u32.
        let element = Some(json::buffer::Target::ElementArrayBuffer);
        let (indices, index_type) =
            match mesh.indices.iter().map(|&i| u16::try_from(i)).collect::<std::result::Result<Vec<u16>, _>>() {
                Ok(short) => (bin.push_u16s(&short, element), json::accessor::ComponentType::U16),
                Err(_) => (
                    bin.push_bytes(mesh.indices.iter().map(|i| i.to_le_bytes()), element),
                    json::accessor::ComponentType::U32,
                ),
            };
        (mesh.positions.len(), mesh.indices.len(), index_type, (lo, hi), [positions, normals, joints, weights, indices])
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
        .map(|&(offset, length, target)| {
            root.push(json::buffer::View {
                buffer,
                byte_length: USize64::from(length),
                byte_offset: Some(USize64::from(offset)),
                byte_stride: None,
                extensions: Default::default(),
                extras: Default::default(),
                name: None,
                target: target.map(Valid),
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
    let mut scene_nodes = vec![top];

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
        let skin = root.push(json::Skin {
            extensions: Default::default(),
            extras: Default::default(),
            inverse_bind_matrices: Some(ibm),
            joints: joint_nodes.clone(),
            name: Some(skel.name.clone()),
            skeleton: Some(joint_nodes[root_index]),
        });
        if let Some((vertices, indices, index_type, (lo, hi), [pos, nor, jnt, wgt, idx])) = mesh_views {
            use json::accessor::{ComponentType as C, Type as T};
            use json::mesh::Semantic;
            let min_max = Some((lo.to_array().to_vec(), hi.to_array().to_vec()));
            let attributes = [
                (Semantic::Positions, typed_accessor(&mut root, views[pos], vertices, T::Vec3, C::F32, min_max)),
                (Semantic::Normals, typed_accessor(&mut root, views[nor], vertices, T::Vec3, C::F32, None)),
                (Semantic::Joints(0), typed_accessor(&mut root, views[jnt], vertices, T::Vec4, C::U16, None)),
                (Semantic::Weights(0), typed_accessor(&mut root, views[wgt], vertices, T::Vec4, C::F32, None)),
            ];
            let indices = typed_accessor(&mut root, views[idx], indices, T::Scalar, index_type, None);
            let material = root.push(json::Material {
                name: Some("hmd2_body".to_string()),
                pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                    base_color_factor: json::material::PbrBaseColorFactor(BODY_COLOUR),
                    metallic_factor: json::material::StrengthFactor(0.0),
                    roughness_factor: json::material::StrengthFactor(0.8),
                    ..Default::default()
                },
                ..Default::default()
            });
            let mesh = root.push(json::Mesh {
                extensions: Default::default(),
                extras: Default::default(),
                name: Some("hmd2_body".to_string()),
                primitives: vec![json::mesh::Primitive {
                    attributes: attributes.into_iter().map(|(s, a)| (Valid(s), a)).collect(),
                    extensions: Default::default(),
                    extras: Default::default(),
                    indices: Some(indices),
                    material: Some(material),
                    mode: Valid(json::mesh::Mode::Triangles),
                    targets: None,
                }],
                weights: None,
            });
            scene_nodes.push(root.push(json::Node {
                name: Some(MESH_NODE.to_string()),
                mesh: Some(mesh),
                skin: Some(skin),
                ..Default::default()
            }));
        }
    }
    let scene = root.push(json::Scene {
        extensions: Default::default(),
        extras: Default::default(),
        name: Some(skel.name.clone()),
        nodes: scene_nodes,
    });
    root.scene = Some(scene);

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
    // Atomically (docs/design.md §8): a failed write leaves the previous file, never a partial one.
    crate::io::output::atomic(path, |w| std::io::Write::write_all(w, &bytes))
}

/// Reads a motion from a `.glb`/`.gltf` file: the one [`write_glb`] writes, or any file with a
/// node tree and one animation (see [`glb_to_motion`]).
pub fn read_glb(path: &Path) -> Result<Motion> {
    let mut bytes = Vec::new();
    std::io::Read::read_to_end(&mut crate::io::open_regular_file(path)?, &mut bytes).map_err(|e| Error::io(path, e))?;
    glb_to_motion(&bytes, path)
}

/// Checks every index this reader follows: the gltf crate's validation does not cover them all
/// and it panics on an animation channel whose target node is out of range.
fn check_references(root: &json::Root) -> std::result::Result<(), String> {
    let nodes = root.nodes.len();
    let in_range = |what: &str, i: usize, n: usize| {
        if i < n {
            Ok(())
        } else {
            Err(format!("{what} refers to index {i}, but there are only {n}"))
        }
    };
    for (k, node) in root.nodes.iter().enumerate() {
        for c in node.children.iter().flatten() {
            in_range(&format!("node {k}'s child"), c.value(), nodes)?;
        }
        if let Some(m) = node.mesh {
            in_range(&format!("node {k}'s mesh"), m.value(), root.meshes.len())?;
        }
        if let Some(sk) = node.skin {
            in_range(&format!("node {k}'s skin"), sk.value(), root.skins.len())?;
        }
    }
    for (k, skin) in root.skins.iter().enumerate() {
        for j in &skin.joints {
            in_range(&format!("skin {k}'s joint"), j.value(), nodes)?;
        }
    }
    for (k, acc) in root.accessors.iter().enumerate() {
        if !matches!(acc.component_type, Valid(_)) || !matches!(acc.type_, Valid(_)) {
            return Err(format!("accessor {k}'s component type or type is not one glTF defines"));
        }
    }
    for (a, anim) in root.animations.iter().enumerate() {
        for (c, ch) in anim.channels.iter().enumerate() {
            // gltf 1.4.1 unwraps the target path when reading the outputs (an unknown path
            // string panicked there; fuzzing found it).
            if !matches!(ch.target.path, Valid(_)) {
                return Err(format!("animation {a} channel {c}'s target path is not one glTF defines"));
            }
            in_range(&format!("animation {a} channel {c}'s target node"), ch.target.node.value(), nodes)?;
            in_range(&format!("animation {a} channel {c}'s sampler"), ch.sampler.value(), anim.samplers.len())?;
        }
        for (k, smp) in anim.samplers.iter().enumerate() {
            if !matches!(smp.interpolation, Valid(_)) {
                return Err(format!("animation {a} sampler {k}'s interpolation is not one glTF defines"));
            }
            in_range(&format!("animation {a} sampler {k}'s input"), smp.input.value(), root.accessors.len())?;
            in_range(&format!("animation {a} sampler {k}'s output"), smp.output.value(), root.accessors.len())?;
        }
    }
    Ok(())
}

/// Parses glTF bytes into a [`Motion`]:
/// - **joints**: the first skin's joints, else every node except [`Y_UP_NODE`] and mesh nodes, ordered parents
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
    check_references(doc.as_json()).map_err(|detail| bad(ErrorKind::Shape, detail))?;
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
        None => nodes.iter().map(|n| n.name() != Some(Y_UP_NODE) && n.mesh().is_none()).collect(),
    };
    // Parents first: depth-first from the joint roots, children in file order.
    let mut order = Vec::new();
    let mut stack: Vec<usize> =
        (0..nodes.len()).rev().filter(|&i| is_joint[i] && !parent[i].is_some_and(|p| is_joint[p])).collect();
    let mut seen = vec![false; nodes.len()];
    let max_joints = crate::io::limits::limits().max_joints;
    while let Some(i) = stack.pop() {
        // A node reached twice (a cycle, or two parents) would make this walk endless.
        if std::mem::replace(&mut seen[i], true) {
            return Err(bad(ErrorKind::Shape, format!("node {i} is reached twice: the node tree has a cycle")));
        }
        crate::io::limits::check(
            path,
            Location::Whole,
            "the number of joints",
            order.len() + 1,
            "max_joints",
            max_joints,
        )?;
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
    let max_frames = crate::io::limits::limits().max_frames;
    crate::io::limits::check(path, Location::Whole, "the number of animation keys", frames, "max_frames", max_frames)?;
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

    /// Imports the .glb with the `gltf` crate, samples every key and runs FK over the node tree:
    /// the joint names, key times and per key the joints' global positions.
    fn import_positions(bytes: &[u8]) -> (Vec<String>, Vec<f32>, Vec<Vec<Vec3>>) {
        let (names, times, globals) = import_globals(bytes);
        (names, times, globals.iter().map(|g| g.iter().map(|m| m.w_axis.truncate()).collect()).collect())
    }

    /// As [`import_positions`], with the joints' global matrices (hmd2's frame, Z up) per key.
    fn import_globals(bytes: &[u8]) -> (Vec<String>, Vec<f32>, Vec<Vec<Mat4>>) {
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
        let joint_nodes: Vec<usize> =
            (0..nodes.len()).filter(|&i| names[i] != Y_UP_NODE && nodes[i].mesh().is_none()).collect();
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
            out.push(joint_nodes.iter().map(|&i| g[i]).collect());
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

    /// Distance from `p` to the segment `a`–`b`.
    fn segment_distance(p: Vec3, a: Vec3, b: Vec3) -> f32 {
        let ab = b - a;
        let t = if ab.length_squared() > 0.0 { ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0) } else { 0.0 };
        p.distance(a + t * ab)
    }

    #[test]
    fn the_skinned_mesh_follows_the_bones() {
        let m = wave(45);
        let bytes = motion_to_glb(&m, &GltfOptions::default()).unwrap();
        let (doc, buffers, _) = ::gltf::import_slice(&bytes).unwrap();
        let mesh_node = doc.nodes().find(|n| n.name() == Some(MESH_NODE)).unwrap();
        // A root node without a transform, as skinned meshes want.
        assert!(doc.default_scene().unwrap().nodes().any(|n| n.index() == mesh_node.index()));
        assert_eq!(mesh_node.transform().matrix(), Mat4::IDENTITY.to_cols_array_2d());
        let skin = mesh_node.skin().unwrap();
        let reader = skin.reader(|b| Some(&buffers[b.index()]));
        let ibm: Vec<Mat4> =
            reader.read_inverse_bind_matrices().unwrap().map(|c| Mat4::from_cols_array_2d(&c)).collect();
        let prim = mesh_node.mesh().unwrap().primitives().next().unwrap();
        assert!(prim.material().index().is_some());
        let r = prim.reader(|b| Some(&buffers[b.index()]));
        let pos: Vec<Vec3> = r.read_positions().unwrap().map(Vec3::from_array).collect();
        let normals: Vec<Vec3> = r.read_normals().unwrap().map(Vec3::from_array).collect();
        let joints: Vec<[u16; 4]> = r.read_joints(0).unwrap().into_u16().collect();
        let weights: Vec<[f32; 4]> = r.read_weights(0).unwrap().into_f32().collect();
        let indices: Vec<u32> = r.read_indices().unwrap().into_u32().collect();
        assert_eq!(
            (pos.len(), normals.len(), joints.len(), weights.len()),
            (pos.len(), pos.len(), pos.len(), pos.len())
        );
        assert!(indices.len().is_multiple_of(3) && indices.iter().all(|&i| (i as usize) < pos.len()));
        assert!(weights.iter().all(|w| *w == [1.0, 0.0, 0.0, 0.0]));
        assert!(normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-5));
        // Outward winding: each triangle's normal agrees with its vertices' normals.
        for t in indices.chunks(3) {
            let [a, b, c] = [0, 1, 2].map(|k| pos[t[k] as usize]);
            let n = (b - a).cross(c - a);
            if n.length() > 1e-9 {
                assert!(n.dot(normals[t[0] as usize] + normals[t[1] as usize] + normals[t[2] as usize]) > 0.0);
            }
        }
        let skel = &m.skeleton;
        let (_, _, globals) = import_globals(&bytes);
        for f in [0, 17, 44] {
            let g = &globals[f];
            let skinned: Vec<Vec3> = pos
                .iter()
                .zip(&joints)
                .map(|(p, j)| (g[j[0] as usize] * ibm[j[0] as usize]).transform_point3(*p))
                .collect();
            // Every capsule's vertices lie at its radius from the posed bone: 2 poles and
            // 2 × RINGS rings of AROUND vertices on each bone.
            for (j, joint) in skel.joints.iter().enumerate() {
                let Some(p) = joint.parent else { continue };
                let (a, b) = (g[p].w_axis.truncate(), g[j].w_axis.truncate());
                let radius = bone_radius(a.distance(b));
                let on_surface = skinned
                    .iter()
                    .zip(&joints)
                    .filter(|(v, jt)| jt[0] as usize == p && (segment_distance(**v, a, b) - radius).abs() < 1e-4)
                    .count();
                assert!(on_surface >= 2 + 2 * RINGS * AROUND, "frame {f} bone {}: {on_surface}", joint.name);
            }
            // The head's sphere sits on the posed head joint.
            let head = skel.index_of("Head").unwrap();
            let h = g[head].w_axis.truncate();
            assert!(skinned.iter().any(|v| (v.distance(h) - 0.1).abs() < 1e-4), "frame {f}");
        }
    }

    /// An animation channel aimed at node 9999 once panicked inside the gltf crate
    /// (`animation/mod.rs:211`, reachable from the viewer's `--motion`); it is a typed error.
    #[test]
    fn out_of_range_references_are_errors_not_panics() {
        let bytes = motion_to_glb(&wave(3), &GltfOptions::default()).unwrap();
        let glb = ::gltf::binary::Glb::from_slice(&bytes).unwrap();
        let root: serde_json::Value = serde_json::from_slice(&glb.json).unwrap();
        type Edit = fn(&mut serde_json::Value);
        let edits: [(&str, Edit); 3] = [
            ("channel target", |r| r["animations"][0]["channels"][0]["target"]["node"] = 9999.into()),
            ("child", |r| r["nodes"][0]["children"][0] = 9999.into()),
            ("skin joint", |r| r["skins"][0]["joints"][0] = 9999.into()),
        ];
        for (what, edit) in edits {
            let mut bad_root = root.clone();
            edit(&mut bad_root);
            let json = serde_json::to_vec(&bad_root).unwrap();
            let bad =
                ::gltf::binary::Glb { header: glb.header, json: json.into(), bin: glb.bin.clone() }.to_vec().unwrap();
            let e = glb_to_motion(&bad, Path::new("hostile.glb")).unwrap_err();
            assert!(e.to_string().contains("hostile.glb"), "{what}: {e}");
        }
    }

    #[test]
    fn options_and_errors() {
        let m = wave(1);
        let bytes = motion_to_glb(&m, &GltfOptions { y_up: false, skin: false, ..Default::default() }).unwrap();
        let g = ::gltf::Gltf::from_slice(&bytes).unwrap();
        assert_eq!(g.skins().count(), 0);
        // No skin, no mesh: the mesh needs the skin.
        assert_eq!(g.meshes().count(), 0);
        assert_eq!(g.nodes().count(), 23);
        let with_mesh = ::gltf::Gltf::from_slice(&motion_to_glb(&m, &GltfOptions::default()).unwrap()).unwrap();
        assert_eq!((with_mesh.meshes().count(), with_mesh.nodes().count()), (1, 25));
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
        // With and without the body mesh: files from before it had none.
        for (y_up, mesh) in [(true, true), (false, true), (true, false), (false, false)] {
            let bytes = motion_to_glb(&m, &GltfOptions { y_up, mesh, ..Default::default() }).unwrap();
            let back = glb_to_motion(&bytes, Path::new("wave.glb")).unwrap();
            assert_eq!(back.frames(), 12);
            assert!((back.fps - 30.0).abs() < 1e-3, "{}", back.fps);
            let names: Vec<_> = back.skeleton.joints.iter().map(|j| j.name.clone()).collect();
            assert_eq!(names, m.skeleton.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>());
            let (a, b) = (m.global_positions(), back.global_positions());
            // Without the axis node the file reads as Y up: turned +90° about X.
            let c = if y_up { Quat::IDENTITY } else { Quat::from_rotation_x(std::f32::consts::FRAC_PI_2) };
            let worst = a.iter().zip(&b).map(|(x, y)| (c * *x).distance(*y)).fold(0.0, f32::max);
            assert!(worst < 1e-5, "y_up {y_up} mesh {mesh}: {worst}");
        }
    }

    #[test]
    fn read_glb_rejects_garbage() {
        let e = glb_to_motion(b"glTF\x02\x00\x00\x00garbage", Path::new("x.glb")).unwrap_err();
        assert!(matches!(e, Error::Data { kind: ErrorKind::Syntax, .. }), "{e}");
        assert!(e.to_string().contains("x.glb"), "{e}");
    }
}
