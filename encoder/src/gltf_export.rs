//! glTF 2.0 export: a parsed `.crb` in, a `.glb` (or `.gltf` + `.bin`) that any glTF viewer
//! plays out.
//!
//! The scene becomes one skinned mesh whose vertices are the nodes at their reference
//! (frame-0) positions, and one animation sampled at every frame (LINEAR interpolation, key `f`
//! at `f / frame_rate` seconds):
//!
//! - every **rigid body** is a joint; its rotation and translation tracks are the RB's
//!   per-frame transform `x = M p + t`, with `M` turned into a unit quaternion (the decoder's
//!   `M` is a rotation rounded to binary32, so the decomposition is exact up to float rounding;
//!   [`ExportReport::max_decomposition_error`] bounds what it moves any node);
//! - every **unassigned node** is a translation-only joint of its own, whose track is its
//!   decoded position minus its reference position; at most [`MAX_UN_JOINTS`] of them, and at
//!   most [`MAX_ANIMATION_BYTES`] of keyframes in all, or the export is refused;
//! - each vertex has `JOINTS_0` = its joint and `WEIGHTS_0` = (1, 0, 0, 0); inverse bind
//!   matrices are the identity, joints are children of one untransformed skeleton root.
//!
//! Faces become a TRIANGLES primitive; nodes that no face uses a POINTS primitive of the same
//! mesh (three.js's GLTFLoader draws POINTS primitives unskinned, so there they stay at rest;
//! Blender and Babylon skin them). A scene without faces is refused, as its only primitive
//! would not play in three.js. Colours (sRGB bytes in the `.crb`) become linear float
//! `COLOR_0`, as glTF defines vertex colours.

use std::path::Path;

use crb_decoder::{CrbFile, NO_RB};
use gltf::json::{self, accessor, animation, buffer, mesh, validation::Checked::Valid, validation::USize64, Index};

use crate::atomic_file;

/// Most unassigned nodes exported as joints of their own: each adds a node, a channel and 12
/// bytes a frame; past a few thousand, loaders and skinning shaders (one bone matrix per
/// joint) slow to a crawl.
pub const MAX_UN_JOINTS: usize = 4096;

/// Most bytes of animation keyframes (times, rotations, translations) in one export.
pub const MAX_ANIMATION_BYTES: u64 = 256 << 20;

/// `JOINTS_0` is stored as UNSIGNED_SHORT.
const MAX_JOINTS: usize = 1 << 16;

/// Bytes of keyframes per frame: a rigid body's rotation (4 floats) and translation (3 floats).
const RB_KEY_BYTES: u64 = 28;
/// Bytes of keyframes per frame: an unassigned node's translation.
const UN_KEY_BYTES: u64 = 12;

/// Why an export was refused. Messages are lower case and complete; the caller adds the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GltfExportError {
    /// The scene has more unassigned nodes than [`MAX_UN_JOINTS`].
    #[error("{uns} unassigned nodes, but glTF export makes each a joint and allows at most {limit} (a skin with more does not play smoothly in viewers); re-encode with a larger ε so fewer nodes stay unassigned")]
    TooManyUnJoints {
        /// Unassigned nodes in the file.
        uns: usize,
        /// [`MAX_UN_JOINTS`].
        limit: usize,
    },
    /// Rigid bodies plus unassigned nodes exceed what `JOINTS_0` (UNSIGNED_SHORT) indexes.
    #[error("{joints} joints (rigid bodies plus unassigned nodes), but glTF JOINTS_0 indexes at most {limit}")]
    TooManyJoints {
        /// Joints needed.
        joints: usize,
        /// 65536.
        limit: usize,
    },
    /// The keyframes would exceed [`MAX_ANIMATION_BYTES`].
    #[error("the animation would need {bytes} bytes of keyframes ({frames} frames × {rbs} rigid bodies and {uns} unassigned nodes), over the {limit}-byte limit of glTF export")]
    AnimationTooLarge {
        /// Keyframe bytes needed.
        bytes: u64,
        /// [`MAX_ANIMATION_BYTES`].
        limit: u64,
        /// Frames.
        frames: u32,
        /// Rigid bodies.
        rbs: usize,
        /// Unassigned nodes.
        uns: usize,
    },
    /// A points-only scene: its one primitive would be POINTS, which three.js does not skin.
    #[error("the scene has no faces: glTF export needs a mesh, as a points-only skinned mesh (mode POINTS) does not animate in three.js")]
    NoFaces,
    /// The output path's extension is neither `.glb` nor `.gltf`.
    #[error("{0}: the output must end in .glb or .gltf")]
    UnknownExtension(String),
    /// Writing failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file being written.
        path: String,
        /// Why.
        source: std::io::Error,
    },
}

/// How the binary data of a `.gltf` is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BinStorage {
    /// A `.bin` file beside the `.gltf` (same stem).
    #[default]
    Sidecar,
    /// A base64 `data:` URI inside the JSON (a third larger).
    Embedded,
}

/// What an export made.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ExportReport {
    /// Joints of the skin: rigid bodies first, then unassigned nodes.
    pub joints: usize,
    /// Of which rigid bodies.
    pub rb_joints: usize,
    /// Of which unassigned nodes.
    pub un_joints: usize,
    /// Largest distance, over all RB nodes and frames, between `M p + t` and the exported
    /// rotation + translation applied to `p` (a bound, from ‖R(q) − M‖_F × |p|), scene units.
    pub max_decomposition_error: f64,
    /// Bytes of the binary buffer.
    pub bin_bytes: usize,
}

/// An exported scene: the glTF JSON and its binary buffer, not yet packed.
pub struct Export {
    pub(crate) root: json::Root,
    pub(crate) bin: Vec<u8>,
    /// What was made.
    pub report: ExportReport,
}

/// Checks the limits of the module docs before anything is built.
pub fn check_limits(file: &CrbFile) -> Result<(), GltfExportError> {
    let h = file.header();
    if matches!(file.faces(), None | Some([])) {
        return Err(GltfExportError::NoFaces);
    }
    let rbs = h.rb_count as usize;
    let uns = file.un_nodes().len();
    if uns > MAX_UN_JOINTS {
        return Err(GltfExportError::TooManyUnJoints { uns, limit: MAX_UN_JOINTS });
    }
    if rbs + uns > MAX_JOINTS {
        return Err(GltfExportError::TooManyJoints { joints: rbs + uns, limit: MAX_JOINTS });
    }
    let bytes = u64::from(h.frames) * (4 + rbs as u64 * RB_KEY_BYTES + uns as u64 * UN_KEY_BYTES);
    if bytes > MAX_ANIMATION_BYTES {
        return Err(GltfExportError::AnimationTooLarge { bytes, limit: MAX_ANIMATION_BYTES, frames: h.frames, rbs, uns });
    }
    Ok(())
}

/// The unit quaternion `[x, y, z, w]` (glTF order) nearest the rotation `m` (row-major), by
/// Shepperd's method in binary64.
pub fn quaternion_of(m: &[f64; 9]) -> [f64; 4] {
    let (m00, m01, m02, m10, m11, m12, m20, m21, m22) = (m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8]);
    let trace = m00 + m11 + m22;
    let (w, x, y, z) = if trace > 0.0 {
        let s = (trace + 1.0).sqrt() * 2.0;
        (s / 4.0, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    } else if m00 > m11 && m00 > m22 {
        let s = (1.0 + m00 - m11 - m22).sqrt() * 2.0;
        ((m21 - m12) / s, s / 4.0, (m01 + m10) / s, (m02 + m20) / s)
    } else if m11 > m22 {
        let s = (1.0 + m11 - m00 - m22).sqrt() * 2.0;
        ((m02 - m20) / s, (m01 + m10) / s, s / 4.0, (m12 + m21) / s)
    } else {
        let s = (1.0 + m22 - m00 - m11).sqrt() * 2.0;
        ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, s / 4.0)
    };
    let n = (w * w + x * x + y * y + z * z).sqrt();
    [x / n, y / n, z / n, w / n]
}

/// sRGB byte → linear [0, 1] (the sRGB transfer function).
fn srgb_to_linear(c: u8) -> f32 {
    let c = f64::from(c) / 255.0;
    (if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }) as f32
}

/// The binary buffer under construction, one view per accessor.
struct Bin<'r> {
    root: &'r mut json::Root,
    data: Vec<u8>,
}

impl Bin<'_> {
    fn view(&mut self, bytes: &[u8], target: Option<buffer::Target>) -> Index<buffer::View> {
        self.data.resize(self.data.len().next_multiple_of(4), 0);
        let offset = self.data.len();
        self.data.extend_from_slice(bytes);
        self.root.push(buffer::View {
            buffer: Index::new(0),
            byte_length: USize64::from(bytes.len()),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            name: None,
            target: target.map(Valid),
            extensions: None,
            extras: Default::default(),
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn accessor(
        &mut self,
        bytes: &[u8],
        count: usize,
        component: accessor::ComponentType,
        type_: accessor::Type,
        normalized: bool,
        bounds: Option<(Vec<f32>, Vec<f32>)>,
        target: Option<buffer::Target>,
    ) -> Index<accessor::Accessor> {
        let view = self.view(bytes, target);
        let (min, max) = match bounds {
            Some((lo, hi)) => (Some(serde_json::json!(lo)), Some(serde_json::json!(hi))),
            None => (None, None),
        };
        self.root.push(accessor::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(count),
            component_type: Valid(accessor::GenericComponentType(component)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(type_),
            min,
            max,
            name: None,
            normalized,
            sparse: None,
        })
    }

    fn floats(&mut self, values: &[f32], type_: accessor::Type, width: usize, bounded: bool) -> Index<accessor::Accessor> {
        let bounds = bounded.then(|| bounds_of(values, width));
        let target = (width == 3 && type_ == accessor::Type::Vec3 && bounded).then_some(buffer::Target::ArrayBuffer);
        self.accessor(&f32_bytes(values), values.len() / width, accessor::ComponentType::F32, type_, false, bounds, target)
    }
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn bounds_of(values: &[f32], width: usize) -> (Vec<f32>, Vec<f32>) {
    let mut lo = vec![f32::INFINITY; width];
    let mut hi = vec![f32::NEG_INFINITY; width];
    for chunk in values.chunks_exact(width) {
        for (k, &v) in chunk.iter().enumerate() {
            lo[k] = lo[k].min(v);
            hi[k] = hi[k].max(v);
        }
    }
    (lo, hi)
}

/// Builds the glTF document of `file` (see the module docs). `file` must be complete.
pub fn export(file: &CrbFile) -> Result<Export, GltfExportError> {
    check_limits(file)?;
    let h = file.header();
    let nodes = h.nodes as usize;
    let frames = h.frames;
    let rbs = h.rb_count as usize;
    let un_nodes = file.un_nodes();
    let uns = un_nodes.len();
    let reference = file.reference_positions();
    let node_rb = file.node_rb();

    let mut root = json::Root { asset: json::Asset { generator: Some(format!("crb {}", env!("CARGO_PKG_VERSION"))), ..Default::default() }, ..Default::default() };
    let mut bin = Bin { root: &mut root, data: Vec::new() };

    // Vertices: reference positions, colours, one joint each.
    let position = bin.floats(reference, accessor::Type::Vec3, 3, true);
    let mut joint_of = vec![0u16; nodes];
    for (n, &rb) in node_rb.iter().enumerate() {
        if rb != NO_RB {
            joint_of[n] = rb as u16;
        }
    }
    for (u, &n) in un_nodes.iter().enumerate() {
        joint_of[n as usize] = (rbs + u) as u16;
    }
    let joints_bytes: Vec<u8> = joint_of.iter().flat_map(|&j| [j.to_le_bytes(), [0, 0], [0, 0], [0, 0]].concat()).collect();
    let joints0 = bin.accessor(&joints_bytes, nodes, accessor::ComponentType::U16, accessor::Type::Vec4, false, None, Some(buffer::Target::ArrayBuffer));
    let weights_bytes: Vec<u8> = (0..nodes).flat_map(|_| [255u8, 0, 0, 0]).collect();
    let weights0 = bin.accessor(&weights_bytes, nodes, accessor::ComponentType::U8, accessor::Type::Vec4, true, None, Some(buffer::Target::ArrayBuffer));
    let color0 = file.colors().map(|colors| {
        let linear: Vec<f32> = colors.iter().flat_map(|c| c.map(srgb_to_linear)).collect();
        let bytes = f32_bytes(&linear);
        bin.accessor(&bytes, nodes, accessor::ComponentType::F32, accessor::Type::Vec3, false, None, Some(buffer::Target::ArrayBuffer))
    });

    // Primitives: the faces, and the nodes no face uses as points.
    let faces = file.faces().expect("check_limits refuses files without faces");
    let mut used = vec![false; nodes];
    let index_bytes: Vec<u8> = faces.iter().flat_map(|f| f.iter().flat_map(|&i| i.to_le_bytes())).collect();
    for &i in faces.iter().flatten() {
        used[i as usize] = true;
    }
    let triangles = bin.accessor(&index_bytes, faces.len() * 3, accessor::ComponentType::U32, accessor::Type::Scalar, false, None, Some(buffer::Target::ElementArrayBuffer));
    let loose: Vec<u32> = (0..nodes as u32).filter(|&n| !used[n as usize]).collect();
    let points = (!loose.is_empty()).then(|| {
        let bytes: Vec<u8> = loose.iter().flat_map(|i| i.to_le_bytes()).collect();
        bin.accessor(&bytes, loose.len(), accessor::ComponentType::U32, accessor::Type::Scalar, false, None, Some(buffer::Target::ElementArrayBuffer))
    });
    let mut attributes = std::collections::BTreeMap::new();
    attributes.insert(Valid(mesh::Semantic::Positions), position);
    attributes.insert(Valid(mesh::Semantic::Joints(0)), joints0);
    attributes.insert(Valid(mesh::Semantic::Weights(0)), weights0);
    if let Some(c) = color0 {
        attributes.insert(Valid(mesh::Semantic::Colors(0)), c);
    }
    let material = bin.root.push(json::Material {
        name: Some("crb".into()),
        double_sided: true,
        pbr_metallic_roughness: json::material::PbrMetallicRoughness {
            metallic_factor: json::material::StrengthFactor(0.0),
            roughness_factor: json::material::StrengthFactor(0.8),
            ..Default::default()
        },
        ..Default::default()
    });
    let primitive = |indices, mode| mesh::Primitive {
        attributes: attributes.clone(),
        extensions: None,
        extras: Default::default(),
        indices: Some(indices),
        material: Some(material),
        mode: Valid(mode),
        targets: None,
    };
    let mut primitives = vec![primitive(triangles, mesh::Mode::Triangles)];
    if let Some(p) = points {
        primitives.push(primitive(p, mesh::Mode::Points));
    }
    let mesh = bin.root.push(json::Mesh { extensions: None, extras: Default::default(), name: Some("crb".into()), primitives, weights: None });

    // The keyframes: rotation and translation of every RB, translation of every UN.
    let mut rotations = vec![vec![0f32; frames as usize * 4]; rbs];
    let mut translations = vec![vec![0f32; frames as usize * 3]; rbs + uns];
    let mut radius = vec![0f64; rbs];
    for (n, &rb) in node_rb.iter().enumerate() {
        if rb != NO_RB {
            let p = &reference[n * 3..n * 3 + 3];
            let r = p.iter().map(|&v| f64::from(v).powi(2)).sum::<f64>().sqrt();
            radius[rb as usize] = radius[rb as usize].max(r);
        }
    }
    let mut rows = vec![0f32; rbs * 12];
    let mut un_pos = vec![0f32; uns * 3];
    let mut max_decomposition_error = 0f64;
    for f in 0..frames {
        let fi = f as usize;
        file.rb_transforms_into(f, &mut rows).expect("a complete file has every frame");
        for rb in 0..rbs {
            let r = &rows[rb * 12..rb * 12 + 12];
            let m = [r[0], r[1], r[2], r[4], r[5], r[6], r[8], r[9], r[10]].map(f64::from);
            let mut q = quaternion_of(&m);
            // Keep neighbouring keys in one hemisphere so LINEAR (slerp) takes the short way.
            if fi > 0 {
                let prev = &rotations[rb][(fi - 1) * 4..fi * 4];
                if (0..4).map(|k| f64::from(prev[k]) * q[k]).sum::<f64>() < 0.0 {
                    q = q.map(|v| -v);
                }
            }
            let qf = q.map(|v| v as f32);
            let rq = crb_decoder::transform::rotation_matrix([qf[3], qf[0], qf[1], qf[2]].map(f64::from));
            let frob = rq.iter().zip(&m).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
            max_decomposition_error = max_decomposition_error.max(frob * radius[rb]);
            rotations[rb][fi * 4..fi * 4 + 4].copy_from_slice(&qf);
            translations[rb][fi * 3..fi * 3 + 3].copy_from_slice(&[r[3], r[7], r[11]]);
        }
        file.un_positions_into(f, &mut un_pos).expect("a complete file has every frame");
        for (u, &n) in un_nodes.iter().enumerate() {
            let n = n as usize;
            for k in 0..3 {
                translations[rbs + u][fi * 3 + k] = un_pos[u * 3 + k] - reference[n * 3 + k];
            }
        }
    }

    // Joints: children of one skeleton root, at their frame-0 pose.
    let mut joints = Vec::with_capacity(rbs + uns);
    for j in 0..rbs + uns {
        let name = if j < rbs { format!("rb{j}") } else { format!("un{}", un_nodes[j - rbs]) };
        let rotation = (j < rbs).then(|| json::scene::UnitQuaternion(rotations[j][..4].try_into().expect("4 floats")));
        let translation = Some(translations[j][..3].try_into().expect("3 floats"));
        joints.push(bin.root.push(json::Node { name: Some(name), rotation, translation, ..Default::default() }));
    }
    let skeleton = bin.root.push(json::Node { name: Some("crb skeleton".into()), children: Some(joints.clone()), ..Default::default() });
    let skin = bin.root.push(json::Skin {
        extensions: None,
        extras: Default::default(),
        inverse_bind_matrices: None,
        joints: joints.clone(),
        name: Some("crb".into()),
        skeleton: Some(skeleton),
    });
    let mesh_node = bin.root.push(json::Node { name: Some("crb mesh".into()), mesh: Some(mesh), skin: Some(skin), ..Default::default() });

    let times: Vec<f32> = (0..frames).map(|f| f as f32 / h.frame_rate).collect();
    let input = bin.floats(&times, accessor::Type::Scalar, 1, true);
    let mut channels = Vec::new();
    let mut samplers = Vec::new();
    let mut track = |bin: &mut Bin<'_>, node: Index<json::Node>, values: &[f32], path: animation::Property| {
        let (type_, width) = if path == animation::Property::Rotation { (accessor::Type::Vec4, 4) } else { (accessor::Type::Vec3, 3) };
        let output = bin.floats(values, type_, width, false);
        samplers.push(animation::Sampler { extensions: None, extras: Default::default(), input, interpolation: Valid(animation::Interpolation::Linear), output });
        channels.push(animation::Channel {
            sampler: Index::new(samplers.len() as u32 - 1),
            target: animation::Target { extensions: None, extras: Default::default(), node, path: Valid(path) },
            extensions: None,
            extras: Default::default(),
        });
    };
    for (j, &node) in joints.iter().enumerate() {
        if j < rbs {
            track(&mut bin, node, &rotations[j], animation::Property::Rotation);
        }
        track(&mut bin, node, &translations[j], animation::Property::Translation);
    }
    let data = std::mem::take(&mut bin.data);
    root.push(json::Animation { extensions: None, extras: Default::default(), channels, name: Some("crb".into()), samplers });
    root.push(json::Buffer { byte_length: USize64::from(data.len()), name: None, uri: None, extensions: None, extras: Default::default() });
    let scene = root.push(json::Scene { extensions: None, extras: Default::default(), name: Some("crb".into()), nodes: vec![mesh_node, skeleton] });
    root.scene = Some(scene);
    let report = ExportReport { joints: rbs + uns, rb_joints: rbs, un_joints: uns, max_decomposition_error, bin_bytes: data.len() };
    Ok(Export { root, bin: data, report })
}

impl Export {
    /// Re-encodes the buffer with `EXT_meshopt_compression` (see [`crate::gltf_meshopt`]).
    pub fn compress_meshopt(&mut self) {
        self.bin = crate::gltf_meshopt::compress(&mut self.root, &self.bin);
        self.report.bin_bytes = self.bin.len();
    }

    /// The `.glb`: JSON and binary chunks in one file.
    pub fn to_glb(&self) -> Vec<u8> {
        let json = serde_json::to_vec(&self.root).expect("a glTF root serialises");
        let glb = gltf::binary::Glb {
            header: gltf::binary::Header { magic: *b"glTF", version: 2, length: 0 },
            json: json.into(),
            bin: Some(self.bin.as_slice().into()),
        };
        glb.to_vec().expect("a glb in memory cannot fail to write")
    }

    /// The `.gltf` JSON with the buffer at `uri` (a sidecar file name, or a `data:` URI).
    fn gltf_json(&self, uri: String) -> Vec<u8> {
        let mut root = self.root.clone();
        root.buffers[0].uri = Some(uri);
        serde_json::to_vec_pretty(&root).expect("a glTF root serialises")
    }

    /// The binary buffer (the `.bin` beside a `.gltf`).
    pub fn bin(&self) -> &[u8] {
        &self.bin
    }

    /// The `.gltf` JSON with the buffer inside as a base64 `data:` URI.
    pub fn to_gltf_embedded(&self) -> Vec<u8> {
        use base64::Engine as _;
        self.gltf_json(format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(&self.bin)))
    }

    /// The `.gltf` JSON referring to its buffer as `bin_name` (a relative URI).
    pub fn to_gltf_with_bin(&self, bin_name: &str) -> Vec<u8> {
        self.gltf_json(bin_name.to_string())
    }
}

/// Exports `file` to `path` (`.glb`, or `.gltf` with `bin` storage), every file replaced
/// atomically (a sidecar `.bin` first, so the `.gltf` never names a missing one). Returns
/// what was made and the paths written.
/// With `meshopt`, the buffer is [`Export::compress_meshopt`]ped.
pub fn write(file: &CrbFile, path: &Path, bin: BinStorage, meshopt: bool) -> Result<(ExportReport, Vec<std::path::PathBuf>), GltfExportError> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let ext = match ext.as_deref() {
        Some(e @ ("glb" | "gltf")) => e.to_string(),
        _ => return Err(GltfExportError::UnknownExtension(path.display().to_string())),
    };
    let mut exported = export(file)?;
    if meshopt {
        exported.compress_meshopt();
    }
    fn io(p: &Path) -> impl FnOnce(std::io::Error) -> GltfExportError + '_ {
        move |source| GltfExportError::Io { path: p.display().to_string(), source }
    }
    let mut written = Vec::new();
    if ext == "glb" {
        atomic_file::write(path, &exported.to_glb()).map_err(io(path))?;
    } else if bin == BinStorage::Embedded {
        atomic_file::write(path, &exported.to_gltf_embedded()).map_err(io(path))?;
    } else {
        let bin_path = path.with_extension("bin");
        let name = bin_path.file_name().and_then(|n| n.to_str()).ok_or_else(|| GltfExportError::UnknownExtension(path.display().to_string()))?.to_string();
        atomic_file::write(&bin_path, exported.bin()).map_err(io(&bin_path))?;
        written.push(bin_path);
        atomic_file::write(path, &exported.to_gltf_with_bin(&name)).map_err(io(path))?;
    }
    written.insert(0, path.to_path_buf());
    Ok((exported.report, written))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{encode, procedural, EncodeOptions, Scene};

    fn encoded(scene: &Scene, eps: f64) -> CrbFile {
        let out = encode(scene, &EncodeOptions { eps, ..Default::default() }).unwrap();
        CrbFile::parse(&out.bytes).unwrap()
    }

    /// Skinned positions of every vertex at every key, evaluated here from the glTF as read
    /// back by the `gltf` crate: joint world matrix (skeleton root × the joint's animated TRS)
    /// × inverse bind matrix, weighted.
    fn evaluate_skin(glb: &[u8]) -> Vec<Vec<[f64; 3]>> {
        let g = gltf::Gltf::from_slice(glb).unwrap();
        let blob = g.blob.clone().unwrap();
        let get = |_: gltf::Buffer<'_>| Some(blob.as_slice());
        let node = g.nodes().find(|n| n.skin().is_some()).unwrap();
        let skin = node.skin().unwrap();
        assert!(skin.reader(get).read_inverse_bind_matrices().is_none(), "identity bind matrices");
        let skeleton = skin.skeleton().unwrap();
        assert_eq!(skeleton.transform().matrix(), glam::Mat4::IDENTITY.to_cols_array_2d());
        let joints: Vec<usize> = skin.joints().map(|j| j.index()).collect();
        let prim = node.mesh().unwrap().primitives().next().unwrap();
        let r = prim.reader(get);
        let positions: Vec<[f32; 3]> = r.read_positions().unwrap().collect();
        let vj: Vec<[u16; 4]> = r.read_joints(0).unwrap().into_u16().collect();
        let vw: Vec<[f32; 4]> = r.read_weights(0).unwrap().into_f32().collect();
        // Per node: its rotation and translation keys.
        let mut rot: Vec<Option<Vec<[f32; 4]>>> = vec![None; g.nodes().count()];
        let mut tra: Vec<Option<Vec<[f32; 3]>>> = vec![None; g.nodes().count()];
        let mut keys = 0;
        let anim = g.animations().next().unwrap();
        for ch in anim.channels() {
            assert_eq!(ch.sampler().interpolation(), gltf::animation::Interpolation::Linear);
            let cr = ch.reader(get);
            keys = cr.read_inputs().unwrap().count();
            let n = ch.target().node().index();
            match cr.read_outputs().unwrap() {
                gltf::animation::util::ReadOutputs::Rotations(q) => rot[n] = Some(q.into_f32().collect()),
                gltf::animation::util::ReadOutputs::Translations(t) => tra[n] = Some(t.collect()),
                _ => panic!("only rotations and translations are animated"),
            }
        }
        (0..keys)
            .map(|f| {
                let mats: Vec<glam::DMat4> = joints
                    .iter()
                    .map(|&n| {
                        let q = rot[n].as_ref().map_or([0.0, 0.0, 0.0, 1.0], |k| k[f]).map(f64::from);
                        let t = tra[n].as_ref().map_or([0.0; 3], |k| k[f]).map(f64::from);
                        glam::DMat4::from_rotation_translation(glam::DQuat::from_array(q), glam::DVec3::from_array(t))
                    })
                    .collect();
                positions
                    .iter()
                    .zip(vj.iter().zip(&vw))
                    .map(|(p, (j, w))| {
                        let p = glam::DVec3::from_array(p.map(f64::from));
                        let mut out = glam::DVec3::ZERO;
                        for k in 0..4 {
                            out += f64::from(w[k]) * mats[j[k] as usize].transform_point3(p);
                        }
                        out.to_array()
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn exported_skin_evaluated_on_the_cpu_matches_frame_into() {
        let scene = procedural::demo_scene();
        let file = encoded(&scene, 0.01);
        assert!(file.header().rb_count > 0 && !file.un_nodes().is_empty(), "the demo has RBs and UNs");
        let export = export(&file).unwrap();
        assert!(export.report.max_decomposition_error < 1e-5, "{:?}", export.report);
        let skinned = evaluate_skin(&export.to_glb());
        assert_eq!(skinned.len(), file.header().frames as usize);
        let mut frame = vec![0f32; file.header().nodes as usize * 3];
        let mut worst = 0f64;
        for (f, got) in skinned.iter().enumerate() {
            file.frame_into(f as u32, &mut frame).unwrap();
            for (g, w) in got.iter().zip(frame.chunks_exact(3)) {
                let d = (0..3).map(|k| (g[k] - f64::from(w[k])).powi(2)).sum::<f64>().sqrt();
                worst = worst.max(d);
            }
        }
        // Float rounding only (coordinates are a few units): far below ε = 0.01.
        assert!(worst < 1e-5, "skinned positions differ from frame_into by up to {worst}");
    }

    #[test]
    fn quaternion_of_recovers_rotations_in_every_branch() {
        for (axis, angle) in [([1.0, 0.0, 0.0], 0.3), ([0.0, 1.0, 0.0], 3.1), ([0.0, 0.0, 1.0], 3.0), ([1.0, 1.0, 0.0], std::f64::consts::PI), ([0.3, -0.5, 0.8], 2.0)] {
            let q = glam::DQuat::from_axis_angle(glam::DVec3::from_array(axis).normalize(), angle);
            let m = glam::DMat3::from_quat(q).transpose().to_cols_array(); // row-major
            let got = glam::DQuat::from_array(quaternion_of(&m));
            assert!(got.dot(q).abs() > 1.0 - 1e-12, "{axis:?} {angle}: {got:?} for {q:?}");
        }
    }

    #[test]
    fn a_points_only_scene_is_refused() {
        let bytes = include_bytes!("../../format-spec/vectors/two_boxes.crb");
        let file = CrbFile::parse(bytes).unwrap();
        let e = export(&file).err().unwrap();
        assert!(matches!(e, GltfExportError::NoFaces), "{e}");
    }

    #[test]
    fn too_many_unassigned_nodes_are_refused_with_the_limit() {
        // Free particles on their own paths, with one triangle so that faces exist.
        let (frames, nodes) = (3, MAX_UN_JOINTS + 200);
        let mut positions = Vec::with_capacity(frames * nodes * 3);
        for f in 0..frames {
            for i in 0..nodes {
                let a = i as f32 * 0.618 + f as f32 * (1.0 + (i % 7) as f32);
                positions.extend_from_slice(&[(i % 64) as f32 * 0.5 + a.cos(), (i / 64) as f32 * 0.5 + a.sin(), (i as f32 * 0.37).sin() * f as f32]);
            }
        }
        let scene = Scene { frames, nodes, positions: positions.into(), faces: Some(vec![[0, 1, 2]]), frame_rate: 30.0, ..Scene::default() };
        let file = encoded(&scene, 1e-3);
        assert!(file.un_nodes().len() > MAX_UN_JOINTS, "{} UNs", file.un_nodes().len());
        let e = export(&file).err().unwrap();
        assert!(matches!(e, GltfExportError::TooManyUnJoints { .. }), "{e}");
        assert!(e.to_string().contains("at most 4096"), "{e}");
    }

    #[test]
    fn write_makes_glb_gltf_with_bin_and_embedded_gltf() {
        let file = encoded(&procedural::demo_scene(), 0.02);
        let dir = tempfile::tempdir().unwrap();
        let (_, w) = write(&file, &dir.path().join("a.glb"), BinStorage::Sidecar, false).unwrap();
        assert_eq!(w.len(), 1);
        assert_eq!(&std::fs::read(&w[0]).unwrap()[..4], b"glTF");
        let (_, w) = write(&file, &dir.path().join("b.gltf"), BinStorage::Sidecar, false).unwrap();
        assert_eq!(w, vec![dir.path().join("b.gltf"), dir.path().join("b.bin")]);
        let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&w[0]).unwrap()).unwrap();
        assert_eq!(json["buffers"][0]["uri"], "b.bin");
        let (_, w) = write(&file, &dir.path().join("c.gltf"), BinStorage::Embedded, false).unwrap();
        let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&w[0]).unwrap()).unwrap();
        assert!(json["buffers"][0]["uri"].as_str().unwrap().starts_with("data:application/octet-stream;base64,"));
        assert!(matches!(write(&file, &dir.path().join("d.obj"), BinStorage::Sidecar, false), Err(GltfExportError::UnknownExtension(_))));
        assert!(!dir.path().join("d.obj").exists());
    }
}
