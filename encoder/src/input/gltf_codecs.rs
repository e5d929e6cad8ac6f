//! glTF's compressed geometry, decoded into plain buffers before [`super::gltf`] reads the
//! document, so that the reader sees an uncompressed file:
//!
//! - `EXT_meshopt_compression` buffer views, with meshoptimizer's own decoders and filters
//!   (the `meshopt` crate, which the exporter also uses);
//! - `KHR_draco_mesh_compression` primitives, with `draco-core` (a pure-Rust port of Google's
//!   Draco decoder, every bitstream version and both edgebreaker traversals).
//!
//! Each decoded view or accessor gets a buffer of its own, appended to the file's buffers, and
//! the document is pointed at it. `KHR_mesh_quantization` needs nothing here: its integer
//! attributes are dequantized where the reader reads them.
//!
//! The document is not validated yet (its compressed accessors have no data to check), so every
//! index it gives is checked here before it is followed. The bytes decoded in all are bounded
//! by [`decoded_limit`], since both codecs turn a few bytes of a constant into megabytes.

// meshoptimizer's safe wrappers take the vertex size from a compile-time type; glTF gives it
// at run time (any multiple of 4 up to 256), so the decoder and filters are called directly.
#![allow(unsafe_code)]

use std::path::Path;

use gltf::json::validation::Checked;
use gltf::json::{self, Index};
use serde::Deserialize;

use super::{malformed, unsupported, Result};

/// The extension names, as files spell them.
pub(super) use crate::gltf_meshopt::EXTENSION as MESHOPT;
pub(super) const DRACO: &str = "KHR_draco_mesh_compression";
pub(super) const QUANTIZATION: &str = "KHR_mesh_quantization";

/// Most bytes decoded from a file of `file_bytes`: 256 per byte (the reader's node-frame
/// budget per byte), at least 64 MiB and at most 2 GiB.
fn decoded_limit(file_bytes: usize) -> u64 {
    (file_bytes as u64).saturating_mul(256).clamp(64 << 20, 2 << 30)
}

/// Whether a buffer holds no data of its own: meshopt's fallback, which only compressed views
/// point into (a viewer without the extension would fetch it from its uri, if it has one).
pub(super) fn is_fallback(buffer: &json::Buffer) -> bool {
    let ext = buffer.extensions.as_ref().and_then(|e| e.others.get(MESHOPT));
    ext.and_then(|e| e.get("fallback")).and_then(serde_json::Value::as_bool) == Some(true)
}

/// Decodes every compressed buffer view and Draco primitive of `doc` into new buffers of
/// `buffers` (one per buffer of `doc`, resolved), and points the document at them. `file_bytes`
/// is the size of the file, for the bound on what is decoded.
pub(super) fn decompress(path: &Path, doc: &mut json::Root, buffers: &mut Vec<Vec<u8>>, file_bytes: usize) -> Result<()> {
    let mut budget = decoded_limit(file_bytes);
    for v in 0..doc.buffer_views.len() {
        let Some(ext) = doc.buffer_views[v].extensions.as_ref().and_then(|e| e.others.get(MESHOPT)) else { continue };
        let ext = MeshoptView::deserialize(ext).map_err(|e| malformed(path, format!("buffer view {v}: bad {MESHOPT}: {e}")))?;
        let data = ext.decode(path, v, buffers, &mut budget)?;
        let length = data.len().into();
        let buffer = add_buffer(&mut doc.buffers, buffers, data);
        let view = &mut doc.buffer_views[v];
        (view.buffer, view.byte_offset, view.byte_length) = (buffer, None, length);
    }
    for m in 0..doc.meshes.len() {
        for p in 0..doc.meshes[m].primitives.len() {
            let prim = &doc.meshes[m].primitives[p];
            let Some(ext) = prim.extensions.as_ref().and_then(|e| e.others.get(DRACO)) else { continue };
            let at = format!("mesh {m} primitive {p}");
            let ext = DracoPrimitive::deserialize(ext).map_err(|e| malformed(path, format!("{at}: bad {DRACO}: {e}")))?;
            decode_draco(path, &at, doc, (m, p), &ext, buffers, &mut budget)?;
        }
    }
    Ok(())
}

/// Appends `data` as a new buffer of the document and of `buffers`, and returns its index.
fn add_buffer(doc_buffers: &mut Vec<json::Buffer>, buffers: &mut Vec<Vec<u8>>, data: Vec<u8>) -> Index<json::Buffer> {
    doc_buffers.push(json::Buffer { byte_length: data.len().into(), name: None, uri: None, extensions: None, extras: Default::default() });
    buffers.push(data);
    Index::new((doc_buffers.len() - 1) as u32)
}

/// The bytes `length` bytes long at `offset` of buffer `index`, or an error naming `what`.
fn slice<'a>(path: &Path, buffers: &'a [Vec<u8>], index: usize, offset: usize, length: usize, what: &str) -> Result<&'a [u8]> {
    let data = buffers.get(index).ok_or_else(|| malformed(path, format!("{what}: no buffer {index}")))?;
    offset
        .checked_add(length)
        .and_then(|end| data.get(offset..end))
        .ok_or_else(|| malformed(path, format!("{what}: bytes {offset}..+{length} run past the end of buffer {index} ({} bytes)", data.len())))
}

/// Takes `bytes` from the budget, or refuses the file.
fn spend(path: &Path, budget: &mut u64, bytes: u64, what: &str) -> Result<()> {
    *budget = budget.checked_sub(bytes).ok_or_else(|| unsupported(path, format!("{what} decodes to more data than a file of this size may ({bytes} bytes)")))?;
    Ok(())
}

/// A buffer view's `EXT_meshopt_compression` object.
#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct MeshoptView {
    buffer: usize,
    #[serde(default)]
    byte_offset: usize,
    byte_length: usize,
    byte_stride: usize,
    count: usize,
    mode: String,
    #[serde(default)]
    filter: Option<String>,
}

impl MeshoptView {
    /// The view's data, decoded and unfiltered: `count × byte_stride` bytes.
    fn decode(&self, path: &Path, v: usize, buffers: &[Vec<u8>], budget: &mut u64) -> Result<Vec<u8>> {
        let what = format!("buffer view {v} ({MESHOPT})");
        let src = slice(path, buffers, self.buffer, self.byte_offset, self.byte_length, &what)?;
        let (count, stride) = (self.count, self.byte_stride);
        let size = count.checked_mul(stride).ok_or_else(|| malformed(path, format!("{what}: {count} elements of {stride} bytes")))?;
        spend(path, budget, size as u64, &what)?;
        let bad = |why: &str| malformed(path, format!("{what}: {why}"));
        // u32 storage: the filters read 16- and 32-bit values in place.
        let mut out = vec![0u32; size.div_ceil(4)];
        let code = match self.mode.as_str() {
            "ATTRIBUTES" => {
                if stride == 0 || stride % 4 != 0 || stride > 256 {
                    return Err(bad(&format!("byteStride {stride} of ATTRIBUTES is not a multiple of 4 up to 256")));
                }
                // SAFETY: `out` holds count × stride bytes, as the decoder writes.
                unsafe { meshopt::ffi::meshopt_decodeVertexBuffer(out.as_mut_ptr().cast(), count, stride, src.as_ptr(), src.len()) }
            }
            "TRIANGLES" | "INDICES" => {
                if stride != 2 && stride != 4 {
                    return Err(bad(&format!("byteStride {stride} of indices is not 2 or 4")));
                }
                if self.mode == "TRIANGLES" && count % 3 != 0 {
                    return Err(bad(&format!("{count} TRIANGLES indices are not whole triangles")));
                }
                let decode = if self.mode == "TRIANGLES" { meshopt::ffi::meshopt_decodeIndexBuffer } else { meshopt::ffi::meshopt_decodeIndexSequence };
                // SAFETY: `out` holds count × stride bytes, as the decoder writes.
                unsafe { decode(out.as_mut_ptr().cast(), count, stride, src.as_ptr(), src.len()) }
            }
            mode => return Err(bad(&format!("unknown mode {mode:?}"))),
        };
        if code != 0 {
            return Err(bad(&format!("the compressed data does not decode (meshoptimizer error {code})")));
        }
        let filter = match self.filter.as_deref().unwrap_or("NONE") {
            "NONE" => None,
            "OCTAHEDRAL" if stride == 4 || stride == 8 => Some(meshopt::ffi::meshopt_decodeFilterOct as unsafe extern "C" fn(_, _, _)),
            "QUATERNION" if stride == 8 => Some(meshopt::ffi::meshopt_decodeFilterQuat as _),
            "EXPONENTIAL" if stride % 4 == 0 => Some(meshopt::ffi::meshopt_decodeFilterExp as _),
            "COLOR" if stride == 4 || stride == 8 => Some(meshopt::ffi::meshopt_decodeFilterColor as _),
            f => return Err(bad(&format!("filter {f:?} with byteStride {stride} is not one the extension defines"))),
        };
        if let Some(filter) = filter {
            if self.mode != "ATTRIBUTES" {
                return Err(bad("a filter on indices"));
            }
            // SAFETY: `out` holds count elements of `stride` bytes, aligned to 4.
            unsafe { filter(out.as_mut_ptr().cast(), count, stride) };
        }
        let mut bytes: Vec<u8> = bytemuck::cast_slice(&out).to_vec();
        bytes.truncate(size);
        Ok(bytes)
    }
}

/// A primitive's `KHR_draco_mesh_compression` object: the view of its Draco bitstream and the
/// Draco attribute id of each glTF attribute it compresses.
#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct DracoPrimitive {
    buffer_view: usize,
    attributes: std::collections::BTreeMap<String, u32>,
}

/// Decodes the Draco bitstream of primitive `(mesh, primitive)` of `doc` and gives its index
/// accessor and the accessors of the attributes it compresses buffer views of the result.
fn decode_draco(
    path: &Path,
    at: &str,
    doc: &mut json::Root,
    (m, p): (usize, usize),
    ext: &DracoPrimitive,
    buffers: &mut Vec<Vec<u8>>,
    budget: &mut u64,
) -> Result<()> {
    let view = doc.buffer_views.get(ext.buffer_view).ok_or_else(|| malformed(path, format!("{at}: {DRACO} names no buffer view {}", ext.buffer_view)))?;
    let offset = view.byte_offset.map_or(0, |o| o.0 as usize);
    let src = slice(path, buffers, view.buffer.value(), offset, view.byte_length.0 as usize, at)?;
    let limits = draco_core::DecodeLimits::default().with_max_decoded_bytes(*budget).with_max_faces(*budget / 12).with_max_points(*budget / 4);
    let mut stream = draco_core::DecoderBuffer::new(src).with_limits(limits);
    let mut mesh = draco_core::Mesh::new();
    draco_core::MeshDecoder::new().decode(&mut stream, &mut mesh).map_err(|e| malformed(path, format!("{at}: the Draco data does not decode: {e}")))?;
    let points = mesh.num_points();

    let prim = &doc.meshes[m].primitives[p];
    let mut outputs: Vec<(usize, Vec<u8>)> = Vec::new();
    if let Some(indices) = prim.indices {
        let accessor = accessor(path, at, &doc.accessors, indices.value(), "indices")?;
        let want = mesh.num_faces() * 3;
        if accessor.count.0 as usize != want {
            return Err(malformed(path, format!("{at}: the indices accessor counts {} indices, the Draco data holds {want}", accessor.count.0)));
        }
        let size = component_size(accessor);
        spend(path, budget, (want * size) as u64, at)?;
        let mut data = Vec::with_capacity(want * size);
        for i in mesh.faces().iter().flatten().map(|i| i.0) {
            match size {
                1 => data.push(u8::try_from(i).map_err(|_| malformed(path, format!("{at}: index {i} does not fit UNSIGNED_BYTE")))?),
                2 => data.extend(u16::try_from(i).map_err(|_| malformed(path, format!("{at}: index {i} does not fit UNSIGNED_SHORT")))?.to_le_bytes()),
                _ => data.extend(i.to_le_bytes()),
            }
        }
        outputs.push((indices.value(), data));
    }
    for (semantic, &id) in &ext.attributes {
        let Some(index) = prim.attributes.iter().find(|(s, _)| matches!(s, Checked::Valid(s) if s.to_string() == *semantic)).map(|(_, a)| a.value()) else {
            return Err(malformed(path, format!("{at}: {DRACO} compresses {semantic}, which the primitive does not list")));
        };
        let accessor = accessor(path, at, &doc.accessors, index, semantic)?;
        let attribute = mesh.attribute_by_unique_id(id).ok_or_else(|| malformed(path, format!("{at}: the Draco data has no attribute {id} ({semantic})")))?;
        if accessor.count.0 as usize != points {
            return Err(malformed(path, format!("{at}: accessor {index} ({semantic}) counts {} vertices, the Draco data holds {points}", accessor.count.0)));
        }
        let components = match accessor.type_ {
            Checked::Valid(t) => t.multiplicity(),
            Checked::Invalid => return Err(malformed(path, format!("{at}: accessor {index} has no valid type"))),
        };
        let size = component_size(accessor);
        spend(path, budget, (points * components * size) as u64, at)?;
        outputs.push((index, attribute_bytes(path, at, semantic, attribute, accessor, points, components)?));
    }
    for (index, data) in outputs {
        let buffer = add_buffer(&mut doc.buffers, buffers, data);
        doc.buffer_views.push(json::buffer::View {
            buffer,
            byte_length: doc.buffers[buffer.value()].byte_length,
            byte_offset: None,
            byte_stride: None,
            name: None,
            target: None,
            extensions: None,
            extras: Default::default(),
        });
        let a = &mut doc.accessors[index];
        a.buffer_view = Some(Index::new((doc.buffer_views.len() - 1) as u32));
        a.byte_offset = None;
    }
    Ok(())
}

/// Accessor `index`, which the primitive uses as `what`.
fn accessor<'a>(path: &Path, at: &str, accessors: &'a [json::Accessor], index: usize, what: &str) -> Result<&'a json::Accessor> {
    accessors.get(index).ok_or_else(|| malformed(path, format!("{at}: {what} names no accessor {index}")))
}

/// Bytes a component of `accessor` takes (4 when its type is unknown; validation refuses it).
fn component_size(accessor: &json::Accessor) -> usize {
    match accessor.component_type {
        Checked::Valid(json::accessor::GenericComponentType(t)) => t.size(),
        Checked::Invalid => 4,
    }
}

/// The values of a decoded Draco attribute, laid out as `accessor` declares them: the decoded
/// bytes when Draco kept the accessor's component type, else (for a float accessor) the values
/// widened to float32.
fn attribute_bytes(
    path: &Path,
    at: &str,
    semantic: &str,
    attribute: &draco_core::PointAttribute,
    accessor: &json::Accessor,
    points: usize,
    components: usize,
) -> Result<Vec<u8>> {
    use draco_core::DataType as D;
    use json::accessor::ComponentType as C;
    let Checked::Valid(json::accessor::GenericComponentType(want)) = accessor.component_type else {
        return Err(malformed(path, format!("{at}: the {semantic} accessor has no valid component type")));
    };
    let same = matches!(
        (want, attribute.data_type()),
        (C::I8, D::Int8) | (C::U8, D::Uint8) | (C::I16, D::Int16) | (C::U16, D::Uint16) | (C::U32, D::Uint32) | (C::F32, D::Float32)
    );
    if same && usize::from(attribute.num_components()) == components {
        let width = components * want.size();
        let stride = attribute.byte_stride() as usize;
        let data = attribute.buffer().data();
        let mut out = Vec::with_capacity(points * width);
        for point in 0..points {
            let value = attribute.mapped_index(draco_core::PointIndex(point as u32)).0 as usize;
            let bytes = value.checked_mul(stride).and_then(|s| data.get(s..s + width));
            out.extend_from_slice(bytes.ok_or_else(|| malformed(path, format!("{at}: {semantic} of vertex {point} is missing from the Draco data")))?);
        }
        return Ok(out);
    }
    if want == C::F32 {
        return Ok(attribute.read_f32s(points, components).into_iter().flat_map(f32::to_le_bytes).collect());
    }
    Err(malformed(path, format!("{at}: {semantic} decodes as {:?} × {}, the accessor declares {want:?} × {components}", attribute.data_type(), attribute.num_components())))
}

#[cfg(test)]
mod tests {
    use super::super::{load, InputOptions};
    use crate::{encode, gltf_export, EncodeOptions, Scene};
    use crb_decoder::CrbFile;
    use serde_json::{json, Value};

    fn opts() -> InputOptions {
        InputOptions { frame_rate: Some(30.0), ..Default::default() }
    }

    /// The error of loading `bytes` as `name`.
    fn refused(name: &str, bytes: &[u8]) -> String {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        load(&path, &opts()).expect_err("refused").to_string()
    }

    #[test]
    fn crb_own_meshopt_export_reads_back_as_its_plain_export() {
        let positions: Vec<f32> = (0..8).flat_map(|f| [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.3 * f as f32, 0.5, 0.2].map(|v| v + f as f32 * 0.1)).collect();
        let scene = Scene { frames: 8, nodes: 4, positions: positions.into(), faces: Some(vec![[0, 1, 2], [1, 3, 2]]), frame_rate: 30.0, ..Scene::default() };
        let file = CrbFile::parse(&encode(&scene, &EncodeOptions { eps: 0.01, ..Default::default() }).unwrap().bytes).unwrap();
        let plain = gltf_export::export(&file).unwrap();
        let mut packed = gltf_export::export(&file).unwrap();
        packed.compress_meshopt();
        let dir = tempfile::tempdir().unwrap();
        let read = |name: &str, glb: Vec<u8>| {
            std::fs::write(dir.path().join(name), glb).unwrap();
            load(&dir.path().join(name), &opts()).unwrap()
        };
        let (plain, packed) = (read("plain.glb", plain.to_glb()), read("packed.glb", packed.to_glb()));
        assert_eq!((packed.frames, packed.nodes), (plain.frames, plain.nodes));
        // The index codec may rotate a triangle's corners, keeping its winding.
        let rotated = |t: &[u32; 3]| (0..3).map(|k| [t[k], t[(k + 1) % 3], t[(k + 2) % 3]]).min().unwrap();
        let faces = |s: &Scene| s.faces.as_ref().unwrap().iter().map(rotated).collect::<Vec<_>>();
        assert_eq!(faces(&packed), faces(&plain));
        assert!(packed.positions[..] == plain.positions[..], "meshopt's codecs are lossless");
    }

    /// A one-triangle `.gltf` whose positions and indices are meshopt views of buffer 0, their
    /// decoded place in fallback buffer 1; `edit` changes the positions' extension object.
    fn meshopt_gltf(edit: impl FnOnce(&mut Value)) -> Vec<u8> {
        use base64::Engine as _;
        let points: [[f32; 3]; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let vertices = meshopt::encode_vertex_buffer(&points).unwrap();
        let indices = meshopt::encode_index_buffer(&[0, 1, 2], 3).unwrap();
        let mut data = vertices.clone();
        data.resize(vertices.len().next_multiple_of(4), 0);
        let at = data.len();
        data.extend(&indices);
        let mut positions = json!({"buffer": 0, "byteOffset": 0, "byteLength": vertices.len(), "byteStride": 12, "count": 3, "mode": "ATTRIBUTES"});
        edit(&mut positions);
        let doc = json!({
            "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
            "extensionsUsed": ["EXT_meshopt_compression"], "extensionsRequired": ["EXT_meshopt_compression"],
            "accessors": [
                {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
                {"bufferView": 1, "componentType": 5125, "count": 3, "type": "SCALAR"}],
            "bufferViews": [
                {"buffer": 1, "byteOffset": 0, "byteLength": 36, "byteStride": 12, "extensions": {"EXT_meshopt_compression": positions}},
                {"buffer": 1, "byteOffset": 36, "byteLength": 12, "extensions": {"EXT_meshopt_compression":
                    {"buffer": 0, "byteOffset": at, "byteLength": indices.len(), "byteStride": 4, "count": 3, "mode": "TRIANGLES"}}}],
            "buffers": [
                {"byteLength": data.len(), "uri": format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(&data))},
                {"byteLength": 48, "extensions": {"EXT_meshopt_compression": {"fallback": true}}}],
        });
        serde_json::to_vec(&doc).unwrap()
    }

    #[test]
    fn meshopt_views_decode_and_hostile_ones_are_refused_naming_the_view() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("ok.gltf"), meshopt_gltf(|_| {})).unwrap();
        let scene = load(&dir.path().join("ok.gltf"), &opts()).unwrap();
        assert_eq!((scene.nodes, scene.faces.as_deref()), (3, Some(&[[0, 1, 2]][..])));
        assert_eq!(scene.position(0, 1), [1.0, 0.0, 0.0]);
        // (file name, how its positions' extension object is spoiled, what the error says)
        type Case = (&'static str, fn(&mut Value), &'static str);
        let cases: [Case; 7] = [
            ("mode", |e| e["mode"] = json!("SPIRAL"), "buffer view 0 (EXT_meshopt_compression): unknown mode \"SPIRAL\""),
            ("stride", |e| e["byteStride"] = json!(6), "byteStride 6 of ATTRIBUTES is not a multiple of 4"),
            ("count", |e| e["count"] = json!(1u64 << 40), "decodes to more data than a file of this size may"),
            ("past", |e| e["byteLength"] = json!(4000), "run past the end of buffer 0"),
            ("cut", |e| e["byteLength"] = json!(5), "the compressed data does not decode (meshoptimizer error"),
            ("filter", |e| e["filter"] = json!("QUATERNION"), "filter \"QUATERNION\" with byteStride 12 is not one the extension defines"),
            ("missing", |e| drop(e.as_object_mut().unwrap().remove("count")), "bad EXT_meshopt_compression: missing field `count`"),
        ];
        for (name, edit, want) in cases {
            let e = refused(&format!("{name}.gltf"), &meshopt_gltf(edit));
            assert!(e.contains(want) && e.len() < 300, "{name}: {e}");
        }
    }

    #[test]
    fn a_draco_primitive_that_does_not_decode_or_names_nothing_is_refused() {
        use base64::Engine as _;
        let garbage = b"DRACO\x02\x02\x01\x01\x00\x00\xff\xff\xff\xff\x7f\x00\x00\x00";
        let gltf = |ext: Value| {
            serde_json::to_vec(&json!({
                "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
                "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "extensions": {"KHR_draco_mesh_compression": ext}}]}],
                "extensionsUsed": ["KHR_draco_mesh_compression"], "extensionsRequired": ["KHR_draco_mesh_compression"],
                "accessors": [
                    {"componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
                    {"componentType": 5125, "count": 3, "type": "SCALAR"}],
                "bufferViews": [{"buffer": 0, "byteLength": garbage.len()}],
                "buffers": [{"byteLength": garbage.len(), "uri": format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(garbage))}],
            }))
            .unwrap()
        };
        let e = refused("garbage.gltf", &gltf(json!({"bufferView": 0, "attributes": {"POSITION": 0}})));
        assert!(e.contains("mesh 0 primitive 0: the Draco data does not decode") && e.len() < 300, "{e}");
        let e = refused("no_view.gltf", &gltf(json!({"bufferView": 7, "attributes": {"POSITION": 0}})));
        assert!(e.contains("KHR_draco_mesh_compression names no buffer view 7"), "{e}");
        let e = refused("bad.gltf", &gltf(json!({"bufferView": "zero"})));
        assert!(e.contains("bad KHR_draco_mesh_compression"), "{e}");
    }
}
