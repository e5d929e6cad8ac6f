//! glTF 2.0 input (`.glb`, `.gltf`): the meshes of the scene, animated, in world space.
//!
//! One animation plays, the first by default ([`AnimationChoice`]: another by name or index,
//! or all at once from time 0, each holding its last key after it ends), sampled at the
//! scene's frame rate from time 0 to its last key `T`: frame `f` is at `f / fps` seconds for
//! `f = 0 ..= floor(T × fps)`, and when `T` falls between two frames one more frame is at `T`,
//! so the last key is always shown (that last step is shorter than `1 / fps`). At each frame
//! the node hierarchy is evaluated (TRS or matrix, with animated translation, rotation, scale
//! and morph weights; STEP, LINEAR and CUBICSPLINE), then every mesh instance of the default
//! scene: morph targets (POSITION deltas), then skinning (`JOINTS_0` / `WEIGHTS_0` with the
//! skin's inverse bind matrices) or the node's world matrix.
//!
//! Each vertex is a node, numbered in scene order: the scene's root nodes in file order, each
//! followed depth first by its children in the order its `children` lists them (pre-order);
//! within a node's mesh, its primitives in order, each primitive's vertices in accessor order.
//! Primitives of one mesh that share their vertex attributes share nodes (numbered where the
//! first of them is). Faces come from TRIANGLES / TRIANGLE_STRIP / TRIANGLE_FAN primitives,
//! colours from `COLOR_0` (linear in glTF, stored as sRGB bytes).
//!
//! Compressed and quantized geometry is read too: `KHR_draco_mesh_compression` and
//! `EXT_meshopt_compression` (decoded by [`gltf_codecs`]) and `KHR_mesh_quantization`'s integer
//! positions and morph targets. Draco and meshopt tools reorder vertices; nodes follow the
//! order the file stores.
//!
//! Safe for untrusted input: buffers are resolved here (the GLB chunk, base64 `data:` URIs, or
//! relative files beside a `.gltf`, never an absolute path or one leaving its directory), and
//! every accessor is checked against its buffer before it is read; problems are one-line
//! [`InputError`]s naming the file.

use std::collections::HashMap;
use std::path::{Component, Path};

use glam::{DMat4, DQuat, DVec3};
use gltf::animation::util::ReadOutputs;
use gltf::animation::{Interpolation, Property};

use super::{gltf_codecs, malformed, unsupported, AnimationChoice, AnimationInfo, InputError, InputErrorKind, InputOptions, Result, DEFAULT_FRAME_RATE};
use crate::scene::Scene;

/// Most node-frames read (positions held in memory, 12 bytes each): 2^28 is 3 GiB.
const MAX_NODE_FRAMES: u64 = 1 << 28;
/// Node-frames any file may be sampled into (96 MiB of positions, such as 10,000 vertices for
/// 800 frames); a larger file may have [`NODE_FRAMES_PER_BYTE`] per byte, up to
/// [`MAX_NODE_FRAMES`]. A glTF file's animation is sampled, not stored, so without this a
/// kilobyte file of a few hundred vertices and a key at hour 9 would fill gigabytes.
const NODE_FRAMES_FLOOR: u64 = 1 << 23;
/// Node-frames a file may be sampled into per byte of it: 256 is a minute of a 50,000-vertex
/// character at 30 fps from a 3 MB file, several times what real files ask.
const NODE_FRAMES_PER_BYTE: u64 = 256;
/// Most frames an animation may be sampled into.
const MAX_FRAMES: u64 = 1 << 20;
/// Whether a file that requires the extension `name` can still be read: the compressed and
/// quantized geometry of [`gltf_codecs`] and [`read_vec3`], and those of materials, textures,
/// lights and metadata, which change only what crb does not read.
fn reads_with(name: &str) -> bool {
    ["KHR_materials_", "KHR_texture_", "EXT_texture_", "MSFT_texture_"].iter().any(|p| name.starts_with(p))
        || matches!(name, "KHR_lights_punctual" | "EXT_lights_image_based" | "KHR_xmp_json_ld")
        || [gltf_codecs::MESHOPT, gltf_codecs::DRACO, gltf_codecs::QUANTIZATION].contains(&name)
}

/// Validation errors a message lists; the rest are counted.
const LISTED_ERRORS: usize = 3;
/// Deepest node hierarchy followed (a cycle would be infinitely deep).
const MAX_DEPTH: usize = 256;

/// The data of every buffer of `doc` (not yet validated), resolved. A meshopt fallback buffer
/// has none: only compressed views, decoded by [`gltf_codecs`], point into it. With
/// `self_contained`, a buffer in a file of its own is refused.
fn load_buffers(path: &Path, doc: &gltf::json::Root, blob: Option<Vec<u8>>, self_contained: bool) -> Result<Vec<Vec<u8>>> {
    let mut blob = blob;
    let mut out = Vec::new();
    for (i, b) in doc.buffers.iter().enumerate() {
        let fallback = gltf_codecs::is_fallback(b);
        let data = match b.uri.as_deref() {
            None if fallback => Vec::new(),
            None => blob.take().ok_or_else(|| malformed(path, format!("buffer {i} is the GLB binary chunk, which is missing")))?,
            Some(uri) if uri.starts_with("data:") => {
                use base64::Engine as _;
                let (_, data) = uri.split_once(";base64,").ok_or_else(|| unsupported(path, format!("buffer {i}: only base64 data: URIs are read")))?;
                base64::engine::general_purpose::STANDARD.decode(data).map_err(|e| malformed(path, format!("buffer {i}: bad base64: {e}")))?
            }
            Some(_) if fallback => Vec::new(),
            Some(uri) if self_contained => {
                return Err(unsupported(path, format!("buffer {i}: uri {uri:?} names another file; only a self-contained file is read here (a .glb, or buffers as data: URIs)")));
            }
            Some(uri) => {
                let rel = Path::new(uri);
                if uri.contains(':') || !rel.components().all(|c| matches!(c, Component::Normal(_) | Component::CurDir)) {
                    return Err(unsupported(path, format!("buffer {i}: uri {uri:?} is not a relative path inside the file's directory")));
                }
                let file = path.parent().unwrap_or(Path::new(".")).join(rel);
                std::fs::read(&file).map_err(|e| InputError::new(&file, InputErrorKind::Io(e)))?
            }
        };
        if (data.len() as u64) < b.byte_length.0 && !fallback {
            return Err(InputError::new(path, InputErrorKind::Truncated(format!("buffer {i} holds {} bytes, {} declared", data.len(), b.byte_length.0))));
        }
        out.push(data);
    }
    Ok(out)
}

/// Checks that every accessor lies inside its buffer, so the `gltf` crate's readers (which
/// slice without checking) cannot panic.
fn check_accessors(path: &Path, doc: &gltf::Document, buffers: &[Vec<u8>]) -> Result<()> {
    for view in doc.views() {
        let end = view.offset().checked_add(view.length());
        if past(end, buffers[view.buffer().index()].len()) {
            return Err(malformed(path, format!("buffer view {} runs past the end of buffer {}", view.index(), view.buffer().index())));
        }
    }
    for a in doc.accessors() {
        if a.sparse().is_some() {
            return Err(unsupported(path, format!("accessor {} is sparse", a.index())));
        }
        let Some(view) = a.view() else {
            return Err(unsupported(path, format!("accessor {} has no buffer view", a.index())));
        };
        let size = a.size();
        let stride = view.stride().unwrap_or(size);
        if stride < size {
            return Err(malformed(path, format!("accessor {}: stride {stride} is below the element size {size}", a.index())));
        }
        // The last element ends at offset + stride × (count − 1) + size, which must fit the view.
        let end = if a.count() == 0 {
            Some(0)
        } else {
            (a.count() - 1).checked_mul(stride).and_then(|v| v.checked_add(size)).and_then(|v| v.checked_add(a.offset()))
        };
        if past(end, view.length()) {
            return Err(malformed(path, format!("accessor {} ({} elements) runs past the end of buffer view {}", a.index(), a.count(), view.index())));
        }
    }
    Ok(())
}

/// Refuses an accessor whose element type or component type is not what its use reads: the
/// `gltf` crate's readers take both from the use (a POSITION is three floats), and would read
/// another shape's bytes as that one's. Channels whose target path the crate does not know
/// (an extension's, such as `pointer`) are skipped by [`read_clips`], so not checked here.
fn check_uses(path: &Path, doc: &gltf::Document) -> Result<()> {
    use gltf::accessor::{DataType as T, Dimensions as D};
    use gltf::json::validation::Checked;
    let want = |a: gltf::Accessor<'_>, dims: &[D], types: &[T], what: &str| {
        if dims.contains(&a.dimensions()) && types.contains(&a.data_type()) {
            Ok(())
        } else {
            Err(malformed(path, format!("accessor {} ({what}) holds {:?} of {:?}, not {dims:?} of {types:?}", a.index(), a.dimensions(), a.data_type())))
        }
    };
    const FLOAT: &[T] = &[T::F32];
    // Rotations and morph weights may be normalized integers, weights unsigned ones.
    const SIGNED_NORMALIZED: &[T] = &[T::F32, T::I8, T::U8, T::I16, T::U16];
    const UNSIGNED_NORMALIZED: &[T] = &[T::F32, T::U8, T::U16];
    // KHR_mesh_quantization's positions: integers, normalized or not.
    const QUANTIZED: &[T] = &[T::F32, T::I8, T::U8, T::I16, T::U16];
    for mesh in doc.meshes() {
        for prim in mesh.primitives() {
            for (semantic, a) in prim.attributes() {
                match semantic {
                    gltf::Semantic::Positions => want(a, &[D::Vec3], QUANTIZED, "POSITION")?,
                    gltf::Semantic::Joints(_) => want(a, &[D::Vec4], &[T::U8, T::U16], "JOINTS")?,
                    gltf::Semantic::Weights(_) => want(a, &[D::Vec4], UNSIGNED_NORMALIZED, "WEIGHTS")?,
                    gltf::Semantic::Colors(_) => want(a, &[D::Vec3, D::Vec4], UNSIGNED_NORMALIZED, "COLOR")?,
                    _ => {}
                }
            }
            if let Some(a) = prim.indices() {
                want(a, &[D::Scalar], &[T::U8, T::U16, T::U32], "indices")?;
            }
            for target in prim.morph_targets() {
                if let Some(a) = target.positions() {
                    want(a, &[D::Vec3], &[T::F32, T::I8, T::I16], "morph target POSITION")?;
                }
            }
        }
    }
    for skin in doc.skins() {
        if let Some(a) = skin.inverse_bind_matrices() {
            want(a, &[D::Mat4], FLOAT, "inverseBindMatrices")?;
        }
    }
    for (anim, json) in doc.animations().zip(&doc.as_json().animations) {
        for (ch, channel) in anim.channels().zip(&json.channels) {
            let output = ch.sampler().output();
            want(ch.sampler().input(), &[D::Scalar], FLOAT, "animation input")?;
            match channel.target.path {
                Checked::Valid(Property::Translation | Property::Scale) => want(output, &[D::Vec3], FLOAT, "translations or scales")?,
                Checked::Valid(Property::Rotation) => want(output, &[D::Vec4], SIGNED_NORMALIZED, "rotations")?,
                Checked::Valid(Property::MorphTargetWeights) => want(output, &[D::Scalar], SIGNED_NORMALIZED, "morph weights")?,
                Checked::Invalid => {}
            }
        }
    }
    Ok(())
}

/// Whether an end offset computed with checked arithmetic is missing (overflow) or past `limit`.
fn past(end: Option<usize>, limit: usize) -> bool {
    !matches!(end, Some(e) if e <= limit)
}

/// A node's local transform: translation, rotation, scale, or a matrix that replaces them.
type Trs = (DVec3, DQuat, DVec3, Option<DMat4>);

/// One sampled animation channel.
struct Channel {
    node: usize,
    property: Property,
    interpolation: Interpolation,
    times: Vec<f32>,
    /// Flattened outputs: `width` floats per element (per key, or 3 per key for CUBICSPLINE).
    values: Vec<f32>,
    width: usize,
}

impl Channel {
    /// The value at time `t`, `width` floats.
    fn sample(&self, t: f64) -> Vec<f64> {
        let w = self.width;
        let keys = self.times.len();
        let cubic = self.interpolation == Interpolation::CubicSpline;
        let value = |k: usize| -> Vec<f64> {
            let at = if cubic { (k * 3 + 1) * w } else { k * w };
            self.values[at..at + w].iter().map(|&v| f64::from(v)).collect()
        };
        let t0 = f64::from(self.times[0]);
        if keys == 1 || t <= t0 {
            return value(0);
        }
        if t >= f64::from(self.times[keys - 1]) {
            return value(keys - 1);
        }
        // The last key at or before t.
        let k = self.times.partition_point(|&x| f64::from(x) <= t).saturating_sub(1).min(keys - 2);
        let (ta, tb) = (f64::from(self.times[k]), f64::from(self.times[k + 1]));
        let dt = tb - ta;
        let s = if dt > 0.0 { ((t - ta) / dt).clamp(0.0, 1.0) } else { 0.0 };
        let (a, b) = (value(k), value(k + 1));
        match self.interpolation {
            Interpolation::Step => a,
            Interpolation::Linear if self.property == Property::Rotation => {
                let qa = DQuat::from_xyzw(a[0], a[1], a[2], a[3]).normalize();
                let qb = DQuat::from_xyzw(b[0], b[1], b[2], b[3]).normalize();
                qa.slerp(qb, s).to_array().to_vec()
            }
            Interpolation::Linear => a.iter().zip(&b).map(|(x, y)| x + (y - x) * s).collect(),
            Interpolation::CubicSpline => {
                let out_a: Vec<f64> = self.values[(k * 3 + 2) * w..(k * 3 + 3) * w].iter().map(|&v| f64::from(v)).collect();
                let in_b: Vec<f64> = self.values[((k + 1) * 3) * w..((k + 1) * 3 + 1) * w].iter().map(|&v| f64::from(v)).collect();
                let (s2, s3) = (s * s, s * s * s);
                let v: Vec<f64> = (0..w)
                    .map(|i| (2.0 * s3 - 3.0 * s2 + 1.0) * a[i] + (s3 - 2.0 * s2 + s) * dt * out_a[i] + (-2.0 * s3 + 3.0 * s2) * b[i] + (s3 - s2) * dt * in_b[i])
                    .collect();
                if self.property == Property::Rotation {
                    let q = DQuat::from_xyzw(v[0], v[1], v[2], v[3]).normalize();
                    q.to_array().to_vec()
                } else {
                    v
                }
            }
        }
    }
}

/// A skinned vertex set: skin index, then `JOINTS_0` and `WEIGHTS_0` per vertex.
type Skinning = (usize, Vec<[u16; 4]>, Vec<[f32; 4]>);

/// One mesh instance's vertex set: the node it hangs from, and what its vertices are made of.
struct Part {
    node: usize,
    base: Vec<[f32; 3]>,
    /// Per morph target, a POSITION delta per vertex (zero for a target without one).
    targets: Vec<Vec<[f32; 3]>>,
    /// Default morph weights (the node's, else the mesh's).
    default_weights: Vec<f32>,
    /// Skin index, joints and weights per vertex, when skinned.
    skin: Option<Skinning>,
    first_node: usize,
}

/// Reads a `.glb` or `.gltf` at `path` into `scene`, sampled at `scene.frame_rate`, playing
/// the animations `opts` picks.
pub(crate) fn read(path: &Path, scene: &mut Scene, opts: &InputOptions) -> Result<()> {
    guarded(path, |bytes| read_inner(path, bytes, scene, opts))
}

/// The animations of the `.glb` or `.gltf` at `path`, in file order.
pub(crate) fn animations(path: &Path) -> Result<Vec<AnimationInfo>> {
    guarded(path, |bytes| {
        let (doc, buffers) = open(path, bytes, false)?;
        Ok(read_clips(path, &doc, &buffers)?.iter().enumerate().map(|(index, c)| c.info(index)).collect())
    })
}

/// Reads the file at `path` and runs `f` on its bytes, a panic of the `gltf` crate turned into
/// an error (it indexes and subtracts on unchecked values while it parses and validates).
fn guarded<T>(path: &Path, f: impl FnOnce(&[u8]) -> Result<T>) -> Result<T> {
    let bytes = super::read_all(path)?;
    // The checks of `open` make the readers safe; this only turns a missed case into an error.
    super::quietly(|| f(&bytes)).unwrap_or_else(|| Err(malformed(path, "glTF data the reader could not follow")))
}

/// The parsed document and its buffers, every accessor checked to lie inside its buffer.
fn open(path: &Path, bytes: &[u8], self_contained: bool) -> Result<(gltf::Document, Vec<Vec<u8>>)> {
    let not_gltf = |e: gltf::Error| malformed(path, format!("not a valid glTF 2.0 file: {e}"));
    let gltf = gltf::Gltf::from_slice_without_validation(bytes).map_err(not_gltf)?;
    // Before validation: a compressed file's accessors have no buffer views, and validation
    // would list every one of them instead of the reason.
    if let Some(name) = gltf.document.extensions_required().find(|e| !reads_with(e)) {
        return Err(unsupported(path, format!("the file requires {name}, an extension crb does not read; export it without that extension")));
    }
    let mut json = gltf.document.into_json();
    let mut buffers = load_buffers(path, &json, gltf.blob, self_contained)?;
    gltf_codecs::decompress(path, &mut json, &mut buffers, bytes.len())?;
    // What is left required changes nothing read here; the gltf crate's validation would
    // refuse those it has no support for.
    json.extensions_required.clear();
    let doc = gltf::Document::from_json(json).map_err(|e| match e {
        gltf::Error::Validation(errors) => {
            let listed: Vec<String> = errors.iter().take(LISTED_ERRORS).map(|(at, e)| format!("{at}: {e}")).collect();
            let more = errors.len().saturating_sub(LISTED_ERRORS);
            let more = if more > 0 { format!("; and {more} more") } else { String::new() };
            malformed(path, format!("not a valid glTF 2.0 file: {}{more}", listed.join("; ")))
        }
        e => not_gltf(e),
    })?;
    check_accessors(path, &doc, &buffers)?;
    check_uses(path, &doc)?;
    Ok((doc, buffers))
}

/// One animation of the file, its channels read and checked.
struct Clip {
    name: Option<String>,
    channels: Vec<Channel>,
    /// The last key time of any channel, seconds.
    duration: f64,
}

impl Clip {
    fn info(&self, index: usize) -> AnimationInfo {
        AnimationInfo { index, name: self.name.clone(), duration: self.duration }
    }
}

/// Every animation of `doc`, in file order.
fn read_clips(path: &Path, doc: &gltf::Document, buffers: &[Vec<u8>]) -> Result<Vec<Clip>> {
    let get = |b: gltf::Buffer<'_>| buffers.get(b.index()).map(Vec::as_slice);
    let mut clips = Vec::new();
    for (anim, json) in doc.animations().zip(&doc.as_json().animations) {
        let mut channels = Vec::new();
        let mut duration = 0f64;
        for (ch, channel) in anim.channels().zip(&json.channels) {
            // A path of an extension's (KHR_animation_pointer's `pointer`) moves nothing read here.
            if channel.target.path == gltf::json::validation::Checked::Invalid {
                continue;
            }
            let r = ch.reader(get);
            let times: Vec<f32> = r.read_inputs().ok_or_else(|| malformed(path, format!("animation {}: a sampler input is unreadable", anim.index())))?.collect();
            if times.is_empty() || times.iter().any(|t| !t.is_finite() || *t < 0.0) || times.windows(2).any(|w| w[1] < w[0]) {
                return Err(malformed(path, format!("animation {}: sampler times must be finite, non-negative and increasing", anim.index())));
            }
            let per = if ch.sampler().interpolation() == Interpolation::CubicSpline { 3 } else { 1 };
            let (values, width): (Vec<f32>, usize) = match r.read_outputs().ok_or_else(|| malformed(path, format!("animation {}: a sampler output is unreadable", anim.index())))? {
                ReadOutputs::Translations(t) => (t.flatten().collect(), 3),
                ReadOutputs::Scales(s) => (s.flatten().collect(), 3),
                ReadOutputs::Rotations(q) => (q.into_f32().flatten().collect(), 4),
                ReadOutputs::MorphTargetWeights(w) => {
                    let v: Vec<f32> = w.into_f32().collect();
                    let width = v.len() / (times.len() * per).max(1);
                    (v, width)
                }
            };
            if width == 0 || values.len() != times.len() * per * width || values.iter().any(|v| !v.is_finite()) {
                return Err(malformed(path, format!("animation {}: a sampler has {} output values for {} keys, or non-finite ones", anim.index(), values.len(), times.len())));
            }
            duration = duration.max(f64::from(*times.last().expect("non-empty")));
            channels.push(Channel { node: ch.target().node().index(), property: ch.target().property(), interpolation: ch.sampler().interpolation(), times, values, width });
        }
        clips.push(Clip { name: anim.name().map(str::to_owned), channels, duration });
    }
    Ok(clips)
}

/// Most animations an error message lists; the rest are counted.
const LISTED_ANIMATIONS: usize = 16;

/// The channels that play under `choice`, and how long they play (seconds).
fn choose(path: &Path, mut clips: Vec<Clip>, choice: &AnimationChoice) -> Result<(Vec<Channel>, f64)> {
    let index = match choice {
        // Later clips' channels come after earlier ones', so they win on a shared target.
        AnimationChoice::All => {
            let duration = clips.iter().map(|c| c.duration).fold(0.0, f64::max);
            return Ok((clips.into_iter().flat_map(|c| c.channels).collect(), duration));
        }
        AnimationChoice::First if clips.is_empty() => return Ok((Vec::new(), 0.0)),
        AnimationChoice::First => 0,
        AnimationChoice::Named(want) => {
            let by_name = clips.iter().position(|c| c.name.as_deref() == Some(want.as_str()));
            match by_name.or_else(|| want.parse::<usize>().ok().filter(|&i| i < clips.len())) {
                Some(i) => i,
                None => {
                    let mut available: Vec<String> = clips.iter().take(LISTED_ANIMATIONS).enumerate().map(|(i, c)| c.info(i).to_string()).collect();
                    if clips.len() > LISTED_ANIMATIONS {
                        available.push(format!("and {} more", clips.len() - LISTED_ANIMATIONS));
                    }
                    let available = if available.is_empty() { "no animations".to_owned() } else { format!("the animations {}", available.join(", ")) };
                    return Err(InputError::new(path, InputErrorKind::NoSuchAnimation { requested: want.clone(), available }));
                }
            }
        }
    };
    let clip = clips.swap_remove(index);
    Ok((clip.channels, clip.duration))
}

/// Sample times, seconds, of `duration` seconds of animation at `fps`: `f / fps` for every
/// whole frame `f` from 0 to `duration × fps`, then `duration` itself when it falls between
/// two frames, so that the last key is always shown (the last step is then shorter).
fn sample_times(path: &Path, duration: f64, fps: f64) -> Result<Vec<f64>> {
    // Keys at f / fps written as float32 land within a rounding error of a whole frame, so
    // within that of one the end counts as on it.
    const ON_A_FRAME: f64 = 1e-3;
    let whole = (duration * fps + ON_A_FRAME).floor();
    let between = duration * fps - whole > ON_A_FRAME;
    // Counted in f64: a long animation at a high rate would overflow an integer.
    let frames = whole + 1.0 + f64::from(u8::from(between));
    if frames > MAX_FRAMES as f64 {
        return Err(unsupported(path, format!("{duration} s of animation at {fps} fps is {frames} frames, over the limit of {MAX_FRAMES}")));
    }
    let mut times: Vec<f64> = (0..=whole as u64).map(|f| f as f64 / fps).collect();
    if between {
        times.push(duration);
    }
    Ok(times)
}

/// The default scene's node tree in pre-order (each parent before its children): its roots in
/// file order, each followed depth first by its children in file order. Vertices are numbered
/// in this order, so it is the one a reader of the file predicts.
struct Tree {
    /// Node indices in pre-order.
    order: Vec<usize>,
    /// Each node's parent (`usize::MAX` for a root or a node outside the scene).
    parent: Vec<usize>,
    /// Whether each node is in the scene.
    seen: Vec<bool>,
}

fn scene_tree(path: &Path, doc: &gltf::Document) -> Result<Tree> {
    let gscene = doc.default_scene().or_else(|| doc.scenes().next()).ok_or_else(|| malformed(path, "the file has no scene"))?;
    let node_count = doc.nodes().count();
    let mut tree = Tree { order: Vec::new(), parent: vec![usize::MAX; node_count], seen: vec![false; node_count] };
    // Pushed in reverse so that they pop in file order.
    let mut stack: Vec<(gltf::Node<'_>, usize, usize)> = gscene.nodes().map(|n| (n, usize::MAX, 0)).collect();
    stack.reverse();
    while let Some((n, p, depth)) = stack.pop() {
        if tree.seen[n.index()] || depth > MAX_DEPTH {
            return Err(malformed(path, format!("node {} is reached twice or too deep in the scene tree (a cycle?)", n.index())));
        }
        tree.seen[n.index()] = true;
        tree.parent[n.index()] = p;
        tree.order.push(n.index());
        let first_child = stack.len();
        stack.extend(n.children().map(|c| (c, n.index(), depth + 1)));
        stack[first_child..].reverse();
    }
    Ok(tree)
}

/// Every mesh instance of the scene, with the faces and colours of its vertices.
struct Meshes {
    /// One part per node with a mesh and per distinct vertex-attribute set, in node order.
    parts: Vec<Part>,
    faces: Vec<[u32; 3]>,
    /// Per vertex, in sRGB bytes, when any part has `COLOR_0`.
    colors: Option<Vec<[u8; 3]>>,
    /// Vertices in all.
    total: usize,
}

fn mesh_parts(path: &Path, doc: &gltf::Document, tree: &Tree, buffers: &[Vec<u8>]) -> Result<Meshes> {
    let get = |b: gltf::Buffer<'_>| buffers.get(b.index()).map(Vec::as_slice);
    let nodes: Vec<gltf::Node<'_>> = doc.nodes().collect();
    let mut parts: Vec<Part> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut colors: Vec<Option<[u8; 3]>> = Vec::new();
    let mut any_color = false;
    let mut total = 0usize;
    for &ni in &tree.order {
        let node = &nodes[ni];
        let Some(mesh) = node.mesh() else { continue };
        let mut shared: HashMap<String, usize> = HashMap::new();
        for prim in mesh.primitives() {
            let attrs: Vec<String> = prim.attributes().map(|(s, a)| format!("{}={}", s.to_string(), a.index())).collect();
            let targets_key: Vec<Option<usize>> = prim.morph_targets().map(|t| t.positions().map(|a| a.index())).collect();
            let key = format!("{attrs:?}{targets_key:?}");
            let r = prim.reader(get);
            let part_index = match shared.get(&key) {
                Some(&p) => p,
                None => {
                    let positions = prim.get(&gltf::Semantic::Positions).ok_or_else(|| unsupported(path, format!("mesh {} primitive {}: no POSITION", mesh.index(), prim.index())))?;
                    let base = read_vec3(&positions, buffers);
                    let n = base.len();
                    let mut targets = Vec::new();
                    for (k, t) in prim.morph_targets().enumerate() {
                        let d: Vec<[f32; 3]> = t.positions().map_or_else(|| vec![[0.0; 3]; n], |a| read_vec3(&a, buffers));
                        if d.len() != n {
                            return Err(malformed(path, format!("mesh {} morph target {k}: {} deltas for {n} vertices", mesh.index(), d.len())));
                        }
                        targets.push(d);
                    }
                    let mut default_weights = node.weights().or(mesh.weights()).map(<[f32]>::to_vec).unwrap_or_default();
                    default_weights.resize(targets.len(), 0.0);
                    let skin = match (node.skin(), r.read_joints(0), r.read_weights(0)) {
                        (Some(skin), Some(j), Some(w)) => {
                            let j: Vec<[u16; 4]> = j.into_u16().collect();
                            let w: Vec<[f32; 4]> = w.into_f32().collect();
                            let joints = skin.joints().count();
                            if j.len() != n || w.len() != n || j.iter().flatten().any(|&x| x as usize >= joints) {
                                return Err(malformed(path, format!("mesh {}: JOINTS_0 / WEIGHTS_0 do not match the vertices or the skin's {joints} joints", mesh.index())));
                            }
                            Some((skin.index(), j, w))
                        }
                        _ => None,
                    };
                    let cols: Option<Vec<[f32; 4]>> = r.read_colors(0).map(|c| c.into_rgba_f32().collect());
                    match cols {
                        Some(c) if c.len() == n => {
                            any_color = true;
                            colors.extend(c.iter().map(|c| Some([c[0], c[1], c[2]].map(linear_to_srgb))));
                        }
                        _ => colors.resize(colors.len() + n, None),
                    }
                    parts.push(Part { node: ni, base, targets, default_weights, skin, first_node: total });
                    total += n;
                    shared.insert(key, parts.len() - 1);
                    parts.len() - 1
                }
            };
            let part = &parts[part_index];
            let n = part.base.len() as u32;
            let indices: Vec<u32> = match r.read_indices() {
                Some(i) => i.into_u32().collect(),
                None => (0..n).collect(),
            };
            if let Some(&bad) = indices.iter().find(|&&i| i >= n) {
                return Err(malformed(path, format!("mesh {} primitive {}: index {bad} is past its {n} vertices", mesh.index(), prim.index())));
            }
            let base = part.first_node as u32;
            let tris: Vec<[u32; 3]> = match prim.mode() {
                gltf::mesh::Mode::Triangles => indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect(),
                gltf::mesh::Mode::TriangleStrip => indices.windows(3).enumerate().map(|(k, t)| if k % 2 == 0 { [t[0], t[1], t[2]] } else { [t[1], t[0], t[2]] }).collect(),
                gltf::mesh::Mode::TriangleFan => indices.windows(2).skip(1).map(|t| [indices[0], t[0], t[1]]).collect(),
                _ => Vec::new(),
            };
            faces.extend(tris.into_iter().filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2]).map(|t| t.map(|i| i + base)));
        }
    }
    if total == 0 {
        return Err(InputError::new(path, InputErrorKind::NoNodes));
    }
    let colors = any_color.then(|| colors.into_iter().map(|c| c.unwrap_or([255, 255, 255])).collect());
    Ok(Meshes { parts, faces, colors, total })
}

/// Refuses `total` vertices sampled into `frames` frames when that is over what a file of
/// `file_bytes` may be sampled into (see [`NODE_FRAMES_PER_BYTE`]).
fn check_budget(path: &Path, file_bytes: usize, frames: u64, total: usize) -> Result<()> {
    let limit = (file_bytes as u64).saturating_mul(NODE_FRAMES_PER_BYTE).clamp(NODE_FRAMES_FLOOR, MAX_NODE_FRAMES);
    if frames.saturating_mul(total as u64) > limit {
        return Err(unsupported(
            path,
            format!("{total} vertices × {frames} frames is over the limit of {limit} node-frames for a file of {file_bytes} bytes (choose a shorter animation or a lower frame rate)"),
        ));
    }
    Ok(())
}

/// The sample times of the animations `animation` picks, at `fps`.
fn chosen_times(path: &Path, doc: &gltf::Document, buffers: &[Vec<u8>], animation: &AnimationChoice, fps: f64) -> Result<(Vec<Channel>, Vec<f64>)> {
    if !(fps > 0.0 && fps.is_finite()) {
        return Err(unsupported(path, format!("frame rate {fps} is not positive")));
    }
    let (channels, duration) = choose(path, read_clips(path, doc, buffers)?, animation)?;
    Ok((channels, sample_times(path, duration, fps)?))
}

/// Frames and vertices the file would be read into, without sampling it (the service's check
/// of an upload before it is queued).
pub(crate) fn shape(path: &Path, opts: &InputOptions) -> Result<(usize, usize)> {
    guarded(path, |bytes| {
        let (doc, buffers) = open(path, bytes, opts.self_contained)?;
        let tree = scene_tree(path, &doc)?;
        let fps = f64::from(opts.frame_rate.unwrap_or(DEFAULT_FRAME_RATE));
        let (_, times) = chosen_times(path, &doc, &buffers, &opts.animation, fps)?;
        let meshes = mesh_parts(path, &doc, &tree, &buffers)?;
        check_budget(path, bytes.len(), times.len() as u64, meshes.total)?;
        Ok((times.len(), meshes.total))
    })
}

/// Every skin's joints and inverse bind matrices (the identity for a skin without them).
fn skins(path: &Path, doc: &gltf::Document, buffers: &[Vec<u8>]) -> Result<Skins> {
    let get = |b: gltf::Buffer<'_>| buffers.get(b.index()).map(Vec::as_slice);
    let inverse_binds = doc
        .skins()
        .map(|s| {
            let joints = s.joints().count();
            match s.reader(get).read_inverse_bind_matrices() {
                Some(m) => {
                    let m: Vec<DMat4> = m.map(|c| DMat4::from_cols_array_2d(&c.map(|col| col.map(f64::from)))).collect();
                    if m.len() < joints {
                        return Err(malformed(path, format!("skin {}: {} inverse bind matrices for {joints} joints", s.index(), m.len())));
                    }
                    Ok(m)
                }
                None => Ok(vec![DMat4::IDENTITY; joints]),
            }
        })
        .collect::<Result<_>>()?;
    let joints = doc.skins().map(|s| s.joints().map(|j| j.index()).collect()).collect();
    Ok(Skins { inverse_binds, joints })
}

fn read_inner(path: &Path, bytes: &[u8], scene: &mut Scene, opts: &InputOptions) -> Result<()> {
    let (doc, buffers) = open(path, bytes, opts.self_contained)?;
    let tree = scene_tree(path, &doc)?;
    let (channels, times) = chosen_times(path, &doc, &buffers, &opts.animation, f64::from(scene.frame_rate))?;
    let meshes = mesh_parts(path, &doc, &tree, &buffers)?;
    check_budget(path, bytes.len(), times.len() as u64, meshes.total)?;
    let skins = skins(path, &doc, &buffers)?;
    let rest: Vec<Trs> = doc
        .nodes()
        .map(|n| match n.transform() {
            gltf::scene::Transform::Matrix { matrix } => (DVec3::ZERO, DQuat::IDENTITY, DVec3::ONE, Some(DMat4::from_cols_array_2d(&matrix.map(|c| c.map(f64::from))))),
            gltf::scene::Transform::Decomposed { translation, rotation, scale } => (
                DVec3::from_array(translation.map(f64::from)),
                DQuat::from_array(rotation.map(f64::from)).normalize(),
                DVec3::from_array(scale.map(f64::from)),
                None,
            ),
        })
        .collect();
    let mut positions = Vec::with_capacity(times.len() * meshes.total * 3);
    let mut world = vec![DMat4::IDENTITY; rest.len()];
    for &t in &times {
        let weights = pose(&tree, &rest, &channels, t, &mut world);
        for part in &meshes.parts {
            part.place(&world, weights.get(&part.node), &skins, &tree.seen, &mut positions);
        }
    }
    scene.frames = times.len();
    scene.nodes = meshes.total;
    scene.positions = positions.into();
    scene.faces = Some(meshes.faces);
    scene.colors = meshes.colors;
    Ok(())
}

/// Every skin's inverse bind matrices and joint nodes.
struct Skins {
    inverse_binds: Vec<Vec<DMat4>>,
    joints: Vec<Vec<usize>>,
}

/// Sets `world` to every node's world matrix at time `t` of `channels` over the `rest` pose,
/// and returns the animated morph weights, by node.
fn pose(tree: &Tree, rest: &[Trs], channels: &[Channel], t: f64, world: &mut [DMat4]) -> HashMap<usize, Vec<f64>> {
    let mut trs = rest.to_vec();
    let mut weights: HashMap<usize, Vec<f64>> = HashMap::new();
    for ch in channels {
        let v = ch.sample(t);
        let e = &mut trs[ch.node];
        match ch.property {
            Property::Translation => e.0 = DVec3::new(v[0], v[1], v[2]),
            Property::Rotation => e.1 = DQuat::from_xyzw(v[0], v[1], v[2], v[3]).normalize(),
            Property::Scale => e.2 = DVec3::new(v[0], v[1], v[2]),
            Property::MorphTargetWeights => {
                weights.insert(ch.node, v);
            }
        }
    }
    for &ni in &tree.order {
        let (tr, rot, sc, m) = trs[ni];
        let local = m.unwrap_or_else(|| DMat4::from_scale_rotation_translation(sc, rot, tr));
        world[ni] = if tree.parent[ni] == usize::MAX { local } else { world[tree.parent[ni]] * local };
    }
    weights
}

impl Part {
    /// Appends the part's vertices, posed: morphed by `weights` (its node's animated weights,
    /// else its defaults), then skinned, or moved by its node's `world` matrix. Joints outside
    /// the scene (`seen` false) keep their inverse bind matrix alone.
    fn place(&self, world: &[DMat4], weights: Option<&Vec<f64>>, skins: &Skins, seen: &[bool], out: &mut Vec<f32>) {
        let w: Vec<f64> = match weights {
            Some(w) => (0..self.targets.len()).map(|k| w.get(k).copied().unwrap_or(0.0)).collect(),
            None => self.default_weights.iter().map(|&x| f64::from(x)).collect(),
        };
        let joint_mats: Option<Vec<DMat4>> = self
            .skin
            .as_ref()
            .map(|(s, _, _)| skins.joints[*s].iter().zip(&skins.inverse_binds[*s]).map(|(&j, ibm)| if seen[j] { world[j] * *ibm } else { *ibm }).collect());
        for (v, b) in self.base.iter().enumerate() {
            let mut p = DVec3::from_array(b.map(f64::from));
            for (k, d) in self.targets.iter().enumerate() {
                if w[k] != 0.0 {
                    p += w[k] * DVec3::from_array(d[v].map(f64::from));
                }
            }
            let placed = match (&self.skin, &joint_mats) {
                (Some((_, j, wt)), Some(m)) => {
                    let mut acc = DVec3::ZERO;
                    let mut sum = 0.0;
                    for k in 0..4 {
                        let wk = f64::from(wt[v][k]);
                        if wk != 0.0 {
                            acc += wk * m[j[v][k] as usize].transform_point3(p);
                            sum += wk;
                        }
                    }
                    if sum > 0.0 {
                        acc / sum
                    } else {
                        world[self.node].transform_point3(p)
                    }
                }
                _ => world[self.node].transform_point3(p),
            };
            out.extend_from_slice(&[placed.x as f32, placed.y as f32, placed.z as f32]);
        }
    }
}

/// The three-component values of `a` (checked by [`check_accessors`] and [`check_uses`]), as
/// floats: float32, or integers as they are, or normalized integers mapped to [0, 1] or
/// [-1, 1] (`KHR_mesh_quantization`; the gltf crate's readers take float32 positions only).
fn read_vec3(a: &gltf::Accessor<'_>, buffers: &[Vec<u8>]) -> Vec<[f32; 3]> {
    use gltf::accessor::DataType as T;
    let view = a.view().expect("check_accessors refuses accessors without a view");
    let data = &buffers[view.buffer().index()][view.offset() + a.offset()..];
    let (size, stride) = (a.data_type().size(), view.stride().unwrap_or(a.size()));
    let normalized = a.normalized();
    let value = |b: &[u8]| -> f32 {
        match a.data_type() {
            T::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            T::I8 if normalized => (f32::from(b[0] as i8) / 127.0).max(-1.0),
            T::U8 if normalized => f32::from(b[0]) / 255.0,
            T::I16 if normalized => (f32::from(i16::from_le_bytes([b[0], b[1]])) / 32767.0).max(-1.0),
            T::U16 if normalized => f32::from(u16::from_le_bytes([b[0], b[1]])) / 65535.0,
            T::I8 => f32::from(b[0] as i8),
            T::U8 => f32::from(b[0]),
            T::I16 => f32::from(i16::from_le_bytes([b[0], b[1]])),
            T::U16 => f32::from(u16::from_le_bytes([b[0], b[1]])),
            T::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
        }
    };
    (0..a.count()).map(|i| std::array::from_fn(|k| value(&data[i * stride + k * size..]))).collect()
}

/// Linear [0, 1] → sRGB byte.
fn linear_to_srgb(c: f32) -> u8 {
    let c = f64::from(c).clamp(0.0, 1.0);
    let s = if c <= 0.0031308 { c * 12.92 } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 };
    (s * 255.0).round() as u8
}

#[cfg(test)]
mod tests {
    use super::super::{load, AnimationChoice, InputOptions};
    use crate::{encode, gltf_export, procedural, EncodeOptions, Scene};
    use crb_decoder::CrbFile;
    use std::path::PathBuf;

    fn opts() -> InputOptions {
        InputOptions { frame_rate: Some(30.0), ..Default::default() }
    }

    fn encode_file(scene: &Scene, eps: f64) -> CrbFile {
        CrbFile::parse(&encode(scene, &EncodeOptions { eps, ..Default::default() }).unwrap().bytes).unwrap()
    }

    fn max_distance(a: &[f32], b: &[f32]) -> f64 {
        a.chunks_exact(3).zip(b.chunks_exact(3)).map(|(p, q)| (0..3).map(|k| f64::from(p[k] - q[k]).powi(2)).sum::<f64>().sqrt()).fold(0.0, f64::max)
    }

    fn write(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> PathBuf {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }

    /// A file the `read_gltf` / `read_glb` fuzz targets found, from `fuzz/corpus/regressions`.
    fn regression(dir: &tempfile::TempDir, target: &str, name: &str) -> PathBuf {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus/regressions");
        write(dir, name, &std::fs::read(root.join(target).join(name)).unwrap())
    }

    #[test]
    fn rotation_output_is_vec3_is_refused_naming_the_accessor() {
        // A rotation channel's output is three floats a key, which the gltf crate read as four.
        let dir = tempfile::tempdir().unwrap();
        let path = regression(&dir, "read_gltf", "rotation_output_is_vec3.gltf");
        let e = load(&path, &opts()).expect_err("refused").to_string();
        assert!(e.contains("accessor 4 (rotations) holds Vec3 of F32, not [Vec4]"), "{e}");
    }

    #[test]
    fn channel_path_unknown_is_skipped_and_the_rest_plays() {
        // "rotavion": no path of glTF's; an extension's path moves nothing crb reads either.
        let dir = tempfile::tempdir().unwrap();
        let path = regression(&dir, "read_glb", "channel_path_unknown.glb");
        let scene = load(&path, &opts()).unwrap();
        assert_eq!((scene.frames, scene.nodes), (31, 4));
        // The translation channel still plays: joint node 3 goes from (0, 1, 0) to (1, 1, 0) by
        // 0.5 s, and moves vertex 2 half as far (weights 0.5, 0.5); vertex 0 follows node 2 only.
        let moved = |n: usize| (0..3).map(|k| scene.position(15, n)[k] - scene.position(0, n)[k]).collect::<Vec<_>>();
        assert_eq!(moved(0), [0.0, 0.0, 0.0]);
        assert!((moved(2)[0] - 0.5).abs() < 1e-5 && moved(2)[1].abs() < 1e-5, "{:?}", moved(2));
    }

    #[test]
    fn length_below_header_and_position_accessor_missing_are_errors_without_a_panic_message() {
        // The gltf crate panics on both while it parses (a GLB length under its own header
        // subtracted; a POSITION index looked up before it is checked): caught and quiet.
        let dir = tempfile::tempdir().unwrap();
        for (target, name) in [("read_glb", "length_below_header.glb"), ("read_gltf", "position_accessor_missing.gltf")] {
            let path = regression(&dir, target, name);
            let e = load(&path, &opts()).expect_err("refused").to_string();
            assert!(e.starts_with(&path.display().to_string()) && e.contains("glTF"), "{name}: {e}");
        }
    }

    #[test]
    fn round_trip_glb_crb_glb_stays_within_eps() {
        let eps = 0.01;
        let file1 = encode_file(&procedural::demo_scene(), eps);
        let dir = tempfile::tempdir().unwrap();
        let g1 = write(&dir, "one.glb", &gltf_export::export(&file1).unwrap().to_glb());
        let s1 = load(&g1, &opts()).unwrap();
        let h = file1.header();
        assert_eq!((s1.frames, s1.nodes), (h.frames as usize, h.nodes as usize));
        assert_eq!(s1.faces.as_deref(), file1.faces());
        assert_eq!(s1.colors.as_deref(), file1.colors(), "sRGB bytes survive the linear COLOR_0");
        // The importer's skinning reproduces the decoder's frames up to float rounding (and
        // the tiny interpolation between float32 key times and f / 30 in binary64).
        let mut frame = vec![0f32; s1.nodes * 3];
        for f in 0..s1.frames {
            file1.frame_into(f as u32, &mut frame).unwrap();
            let d = max_distance(s1.frame(f), &frame);
            assert!(d < 1e-4, "frame {f}: import differs from frame_into by {d}");
        }
        // glb → crb → glb: the second import is within ε of the first.
        let file2 = encode_file(&s1, eps);
        let g2 = write(&dir, "two.glb", &gltf_export::export(&file2).unwrap().to_glb());
        let s2 = load(&g2, &opts()).unwrap();
        assert_eq!((s2.frames, s2.nodes), (s1.frames, s1.nodes));
        let worst = (0..s1.frames).map(|f| max_distance(s1.frame(f), s2.frame(f))).fold(0.0, f64::max);
        assert!(worst <= eps + 1e-4, "round trip moved a node by {worst} > ε {eps}");
        // The .gltf + .bin form reads the same.
        let gl = dir.path().join("three.gltf");
        gltf_export::write(&file1, &gl, gltf_export::BinStorage::Sidecar, false).unwrap();
        assert_eq!(load(&gl, &opts()).unwrap().positions, s1.positions);
    }

    /// A triangle under an animated parent, with a morph target whose weight is animated.
    const MORPH_GLTF: &str = r#"{"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],
      "nodes":[{"children":[1],"translation":[0,0,0]},{"mesh":0,"scale":[2,2,2]}],
      "meshes":[{"primitives":[{"attributes":{"POSITION":0},"targets":[{"POSITION":1}]}],"weights":[0]}],
      "animations":[{"channels":[{"sampler":0,"target":{"node":0,"path":"translation"}},{"sampler":1,"target":{"node":1,"path":"weights"}}],
        "samplers":[{"input":2,"output":3},{"input":2,"output":4}]}],
      "accessors":[
        {"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]},
        {"bufferView":1,"componentType":5126,"count":3,"type":"VEC3"},
        {"bufferView":2,"componentType":5126,"count":2,"type":"SCALAR","min":[0],"max":[1]},
        {"bufferView":3,"componentType":5126,"count":2,"type":"VEC3"},
        {"bufferView":4,"componentType":5126,"count":2,"type":"SCALAR"}],
      "bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":36},{"buffer":0,"byteOffset":36,"byteLength":36},
        {"buffer":0,"byteOffset":72,"byteLength":8},{"buffer":0,"byteOffset":80,"byteLength":24},{"buffer":0,"byteOffset":104,"byteLength":8}],
      "buffers":[{"byteLength":112,"uri":"m.bin"}]}"#;

    fn morph_bin() -> Vec<u8> {
        let v: [f32; 28] = [0., 0., 0., 1., 0., 0., 0., 1., 0., /* deltas */ 0., 0., 1., 0., 0., 1., 0., 0., 1., /* times */ 0., 1., /* translations */ 0., 0., 0., 3., 0., 0., /* weights */ 0., 1.];
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    #[test]
    fn morph_weights_and_parent_animation_are_evaluated_in_world_space() {
        let dir = tempfile::tempdir().unwrap();
        write(&dir, "m.bin", &morph_bin());
        let s = load(&write(&dir, "m.gltf", MORPH_GLTF.as_bytes()), &opts()).unwrap();
        assert_eq!((s.frames, s.nodes), (31, 3));
        assert_eq!(s.faces, Some(vec![[0, 1, 2]]));
        // Frame 15 (t = 0.5): parent at x = 1.5, weight 0.5 → z = 0.5, scaled by 2.
        let p = s.position(15, 1);
        assert!((p[0] - 3.5).abs() < 1e-5 && p[1].abs() < 1e-6 && (p[2] - 1.0).abs() < 1e-5, "{p:?}");
        let p = s.position(30, 2);
        assert!((p[0] - 3.0).abs() < 1e-5 && (p[1] - 2.0).abs() < 1e-5 && (p[2] - 2.0).abs() < 1e-5, "{p:?}");
    }

    /// Three vertices of each of the three POSITION accessors of [`scene_gltf`].
    const SCENE_POSITIONS: [[[f32; 3]; 3]; 3] = [
        [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        [[0.0, 0.0, 0.5], [0.5, 0.0, 0.5], [0.0, 0.5, 0.5]],
        [[0.25, 0.25, 0.0], [0.75, 0.25, 0.0], [0.25, 0.75, 0.0]],
    ];
    /// Key times of [`scene_gltf`]'s two animations: "Slide" (1 s, whole at 30 fps) and
    /// "Lift" (2.05 s, between frames 61 and 62 at 30 fps).
    const SLIDE_TIMES: [f32; 2] = [0.0, 1.0];
    const LIFT_TIMES: [f32; 3] = [0.0, 0.5, 2.05];
    const SLIDE_X: [f32; 2] = [10.0, 11.0];
    const LIFT_Y: [f32; 3] = [0.0, 1.0, 2.0];

    /// A `.gltf` (buffer inline, base64) with two meshes under a hierarchy whose `children`
    /// are not in index order: the scene's roots are nodes 0 and 3; node 0 (mesh 0, scale 2,
    /// translation animated by "Slide") has children 2 (mesh 0) then 1 (mesh 1); node 3 is
    /// mesh 1, its translation animated by "Lift". Mesh 1 has two primitives with their own
    /// POSITION accessors.
    fn scene_gltf() -> String {
        use base64::Engine as _;
        let mut floats: Vec<f32> = SCENE_POSITIONS.iter().flatten().flatten().copied().collect();
        floats.extend(SLIDE_TIMES);
        floats.extend(SLIDE_X.iter().flat_map(|&x| [x, 0.0, 0.0]));
        floats.extend(LIFT_TIMES);
        floats.extend(LIFT_Y.iter().flat_map(|&y| [100.0, y, 0.0]));
        let bin: Vec<u8> = floats.iter().flat_map(|v| v.to_le_bytes()).collect();
        let b64 = base64::engine::general_purpose::STANDARD.encode(&bin);
        // (byte offset, count, type) of each accessor, one buffer view each.
        let accessors = [(0, 3, "VEC3"), (36, 3, "VEC3"), (72, 3, "VEC3"), (108, 2, "SCALAR"), (116, 2, "VEC3"), (140, 3, "SCALAR"), (152, 3, "VEC3")];
        let width = |t: &str| if t == "VEC3" { 12 } else { 4 };
        let views: Vec<String> = accessors.iter().map(|&(o, n, t)| format!(r#"{{"buffer":0,"byteOffset":{o},"byteLength":{}}}"#, n * width(t))).collect();
        let accs: Vec<String> = accessors
            .iter()
            .enumerate()
            .map(|(i, &(_, n, t))| {
                // POSITION accessors and sampler inputs must give their range.
                let range = match i {
                    0..=2 => {
                        let bound = |pick: fn(f32, f32) -> f32| (0..3).map(|k| SCENE_POSITIONS[i].iter().map(|p| p[k]).reduce(pick).unwrap().to_string()).collect::<Vec<_>>().join(",");
                        format!(r#","min":[{}],"max":[{}]"#, bound(f32::min), bound(f32::max))
                    }
                    3 => r#","min":[0],"max":[1]"#.into(),
                    _ => r#","min":[0],"max":[2.05]"#.into(),
                };
                let range = if matches!(i, 4 | 6) { String::new() } else { range };
                format!(r#"{{"bufferView":{i},"componentType":5126,"count":{n},"type":"{t}"{range}}}"#)
            })
            .collect();
        format!(
            r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0,3]}}],
              "nodes":[{{"mesh":0,"scale":[2,2,2],"translation":[10,0,0],"children":[2,1]}},{{"mesh":1,"translation":[0,20,0]}},
                {{"mesh":0,"translation":[0,0,30]}},{{"mesh":1,"translation":[100,0,0]}}],
              "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}}}}]}},
                {{"primitives":[{{"attributes":{{"POSITION":1}}}},{{"attributes":{{"POSITION":2}}}}]}}],
              "animations":[
                {{"name":"Slide","channels":[{{"sampler":0,"target":{{"node":0,"path":"translation"}}}}],"samplers":[{{"input":3,"output":4}}]}},
                {{"name":"Lift","channels":[{{"sampler":0,"target":{{"node":3,"path":"translation"}}}}],"samplers":[{{"input":5,"output":6}}]}}],
              "accessors":[{}],"bufferViews":[{}],
              "buffers":[{{"byteLength":{},"uri":"data:application/octet-stream;base64,{b64}"}}]}}"#,
            accs.join(","),
            views.join(","),
            bin.len()
        )
    }

    #[test]
    fn a_required_extension_is_named_in_one_short_line_and_invalid_files_list_three_errors() {
        let dir = tempfile::tempdir().unwrap();
        let requiring = |name: &str| scene_gltf().replacen(r#"{"asset":"#, &format!(r#"{{"extensionsUsed":["{name}"],"extensionsRequired":["{name}"],"asset":"#), 1);
        // An unknown extension's accessors may have no buffer views; the reason comes before
        // validation's list.
        let other = requiring("EXT_mesh_gpu_instancing").replace(r#""bufferView":1,"#, "");
        let e = load(&write(&dir, "other.gltf", other.as_bytes()), &opts()).expect_err("refused").to_string();
        assert!(e.contains("requires EXT_mesh_gpu_instancing, an extension crb does not read") && e.len() < 300, "{e}");
        // A material extension changes nothing crb reads.
        let scene = load(&write(&dir, "variants.gltf", requiring("KHR_materials_variants").as_bytes()), &opts()).unwrap();
        assert_eq!(scene.nodes, 18);
        let broken = scene_gltf().replace(r#""componentType":5126"#, r#""componentType":1"#);
        let e = load(&write(&dir, "broken.gltf", broken.as_bytes()), &opts()).expect_err("refused").to_string();
        assert!(e.contains("not a valid glTF 2.0 file: accessors[0].componentType") && e.ends_with("and 4 more"), "{e}");
    }

    #[test]
    fn a_small_file_sampled_into_more_node_frames_than_its_budget_is_refused() {
        // 18 vertices for the 1 s of "Slide": at a million fps, 1,000,001 frames (under the
        // frame limit) and 18 M node-frames, more than a 2 KB file may fill (2^23); at 100,000
        // fps, 1.8 M.
        let dir = tempfile::tempdir().unwrap();
        let path = write(&dir, "scene.gltf", scene_gltf().as_bytes());
        let e = load(&path, &InputOptions { frame_rate: Some(1e6), ..opts() }).expect_err("refused").to_string();
        assert!(e.contains("18 vertices × 1000001 frames is over the limit of 8388608 node-frames") && e.contains("lower frame rate"), "{e}");
        let scene = load(&path, &InputOptions { frame_rate: Some(1e5), ..opts() }).unwrap();
        assert_eq!((scene.nodes, scene.frames), (18, 100_001));
    }

    /// Linear interpolation of `values` keyed at `times`, held before the first and after the
    /// last key: the glTF LINEAR sampler, written out again for the tests.
    fn lerp(times: &[f32], values: &[f32], t: f64) -> f64 {
        let k = times.iter().rposition(|&x| f64::from(x) <= t).unwrap_or(0);
        if k + 1 == times.len() {
            return f64::from(values[k]);
        }
        let (ta, tb) = (f64::from(times[k]), f64::from(times[k + 1]));
        let s = ((t - ta) / (tb - ta)).clamp(0.0, 1.0);
        f64::from(values[k]) + s * f64::from(values[k + 1] - values[k])
    }

    /// [`scene_gltf`]'s 18 vertices at time `t`, evaluated by hand, in the documented order:
    /// node 0 (mesh 0), node 2 (mesh 0), node 1 (mesh 1: both primitives), node 3 (mesh 1).
    fn scene_expected(t: f64, slide: bool, lift: bool) -> Vec<[f64; 3]> {
        let x0 = if slide { lerp(&SLIDE_TIMES, &SLIDE_X, t) } else { 10.0 };
        let y3 = if lift { lerp(&LIFT_TIMES, &LIFT_Y, t) } else { 0.0 };
        let p = |a: usize, v: usize| SCENE_POSITIONS[a][v].map(f64::from);
        // Under node 0: its translation, then its scale of 2 on the child's translation and vertex.
        let under0 = |tc: [f64; 3], q: [f64; 3]| [x0 + 2.0 * (tc[0] + q[0]), 2.0 * (tc[1] + q[1]), 2.0 * (tc[2] + q[2])];
        let mut out = Vec::new();
        out.extend((0..3).map(|v| under0([0.0; 3], p(0, v))));
        out.extend((0..3).map(|v| under0([0.0, 0.0, 30.0], p(0, v))));
        out.extend([1, 2].into_iter().flat_map(|a| (0..3).map(move |v| (a, v))).map(|(a, v)| under0([0.0, 20.0, 0.0], p(a, v))));
        out.extend([1, 2].into_iter().flat_map(|a| (0..3).map(move |v| (a, v))).map(|(a, v)| {
            let q = p(a, v);
            [100.0 + q[0], y3 + q[1], q[2]]
        }));
        out
    }

    fn assert_scene_frame(s: &Scene, f: usize, t: f64, slide: bool, lift: bool) {
        for (n, want) in scene_expected(t, slide, lift).iter().enumerate() {
            let got = s.position(f, n);
            let d = (0..3).map(|k| (f64::from(got[k]) - want[k]).powi(2)).sum::<f64>().sqrt();
            assert!(d < 1e-4, "frame {f} (t = {t}), node {n}: {got:?}, expected {want:?}");
        }
    }

    fn load_scene(animation: AnimationChoice) -> super::super::Result<Scene> {
        let dir = tempfile::tempdir().unwrap();
        load(&write(&dir, "scene.gltf", scene_gltf().as_bytes()), &InputOptions { animation, ..opts() })
    }

    #[test]
    fn nodes_follow_the_scene_tree_in_file_order_depth_first() {
        let s = load_scene(AnimationChoice::First).unwrap();
        assert_eq!(s.nodes, 18);
        // One triangle per primitive instance, numbered as its vertices are.
        assert_eq!(s.faces, Some((0..6).map(|k| [3 * k, 3 * k + 1, 3 * k + 2]).collect()));
        for f in [0, 15, 30] {
            assert_scene_frame(&s, f, f as f64 / 30.0, true, false);
        }
    }

    #[test]
    fn the_first_animation_plays_by_default_and_others_by_name_or_index() {
        // "Slide" is 1 s: 31 frames, "Lift" held at its rest pose.
        let s = load_scene(AnimationChoice::First).unwrap();
        assert_eq!(s.frames, 31);
        for by in ["Lift", "1"] {
            let s = load_scene(AnimationChoice::Named(by.into())).unwrap();
            assert_eq!(s.frames, 63, "{by}");
            assert_scene_frame(&s, 20, 20.0 / 30.0, false, true);
        }
        // Both at once, over the longer; "Slide" holds its last key after 1 s.
        let s = load_scene(AnimationChoice::All).unwrap();
        assert_eq!(s.frames, 63);
        for f in [0, 15, 40, 61] {
            assert_scene_frame(&s, f, f as f64 / 30.0, true, true);
        }
    }

    #[test]
    fn an_unknown_animation_is_refused_with_the_list_of_those_there_are() {
        for want in ["Walk", "2"] {
            let e = load_scene(AnimationChoice::Named(want.into())).unwrap_err().to_string();
            for part in [format!("no animation named {want:?}"), r#"0 "Slide" (1 s)"#.into(), r#"1 "Lift" (2.05 s)"#.into()] {
                assert!(e.contains(&part), "{e:?} does not say {part:?}");
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let path = write(&dir, "scene.gltf", scene_gltf().as_bytes());
        let names: Vec<Option<String>> = super::super::animations(&path).unwrap().into_iter().map(|a| a.name).collect();
        assert_eq!(names, [Some("Slide".into()), Some("Lift".into())]);
        // A format without animations refuses the choice rather than ignoring it.
        let npy = dir.path().join("x.npy");
        let e = load(&npy, &InputOptions { animation: AnimationChoice::All, ..opts() }).unwrap_err().to_string();
        assert!(e.contains("only be chosen in .glb and .gltf"), "{e}");
    }

    #[test]
    fn the_last_key_is_a_frame_when_the_duration_falls_between_frames() {
        // "Lift" ends at 2.05 s: 61.5 frames at 30 fps, so frames 0..=61 at f / 30, then 2.05 s.
        let s = load_scene(AnimationChoice::Named("Lift".into())).unwrap();
        assert_eq!(s.frames, 63);
        assert_scene_frame(&s, 61, 61.0 / 30.0, false, true);
        assert_scene_frame(&s, 62, f64::from(LIFT_TIMES[2]), false, true);
        assert_eq!(s.position(62, 12)[1], 2.0, "the last key's value, exactly");
        // A whole number of frames gets no extra one (the end is frame 30 of "Slide").
        let times = super::sample_times(std::path::Path::new("x"), 1.0, 30.0).unwrap();
        assert_eq!((times.len(), times[30]), (31, 1.0));
        let times = super::sample_times(std::path::Path::new("x"), 2.05, 30.0).unwrap();
        assert_eq!((times.len(), times[61], times[62]), (63, 61.0 / 30.0, 2.05));
    }

    fn assert_refused(path: &std::path::Path, words: &str) {
        let e = load(path, &opts()).err().unwrap_or_else(|| panic!("{} was accepted", path.display()));
        let msg = e.to_string();
        assert!(msg.contains(&path.file_name().unwrap().to_string_lossy().to_string()) && msg.contains(words), "{msg}");
        assert!(!msg.contains('\n'), "one line: {msg}");
    }

    #[test]
    fn test_buffer_view_past_the_end_of_its_buffer_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        write(&dir, "m.bin", &morph_bin()[..100]);
        assert_refused(&write(&dir, "short.gltf", MORPH_GLTF.as_bytes()), "buffer 0 holds 100 bytes");
        write(&dir, "m.bin", &morph_bin());
        let bad = MORPH_GLTF.replace(r#""byteOffset":104,"byteLength":8"#, r#""byteOffset":108,"byteLength":8"#);
        assert_refused(&write(&dir, "view.gltf", bad.as_bytes()), "runs past the end");
    }

    #[test]
    fn test_uri_outside_the_directory_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        for uri in ["../m.bin", "/etc/passwd", "file:///etc/passwd"] {
            let bad = MORPH_GLTF.replace("m.bin", uri);
            assert_refused(&write(&dir, "uri.gltf", bad.as_bytes()), "not a relative path");
        }
    }

    #[test]
    fn test_node_cycle_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        write(&dir, "m.bin", &morph_bin());
        let bad = MORPH_GLTF.replace(r#"{"mesh":0,"scale":[2,2,2]}"#, r#"{"mesh":0,"scale":[2,2,2],"children":[0]}"#);
        assert_refused(&write(&dir, "cycle.gltf", bad.as_bytes()), "m");
    }

    #[test]
    fn test_every_prefix_and_garbage_of_a_glb_is_an_error_not_a_panic() {
        let positions: Vec<f32> = (0..6).flat_map(|f| [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.3 * f as f32, 0.5, 0.2].map(|v| v + f as f32 * 0.1)).collect();
        let scene = Scene { frames: 6, nodes: 4, positions: positions.into(), faces: Some(vec![[0, 1, 2], [1, 3, 2]]), frame_rate: 30.0, ..Scene::default() };
        let glb = gltf_export::export(&encode_file(&scene, 0.01)).unwrap().to_glb();
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(load(&write(&dir, "ok.glb", &glb), &opts()).unwrap().nodes, 4);
        for cut in (0..glb.len()).step_by(7) {
            assert_refused(&write(&dir, "cut.glb", &glb[..cut]), "cut.glb");
        }
        let mut flipped = glb.clone();
        for k in (20..flipped.len()).step_by(53) {
            flipped[k] ^= 0xa5;
            let _ = load(&write(&dir, "flip.glb", &flipped), &opts()); // any answer but a panic
            flipped[k] ^= 0xa5;
        }
        assert_refused(&write(&dir, "junk.gltf", b"{not json"), "not a valid glTF");
    }
}
