//! `EXT_meshopt_compression` for glTF export (`crb export --meshopt`): every buffer view is
//! re-encoded with meshoptimizer's lossless codecs (vertex data and keyframes as ATTRIBUTES,
//! the faces as TRIANGLES), no filters, so the decoded bytes are exactly the plain export's and
//! the error bound holds as it does there.
//!
//! Layout, as the extension describes it: buffer 0 (the GLB's binary chunk, or the `.bin`)
//! holds the compressed streams, and the few views the codecs do not take (a stride that is not
//! a multiple of 4) as they are; buffer 1 has no data (`fallback: true`) and gives the
//! compressed views their decoded place. A loader without the extension cannot read the file,
//! so the extension is also listed as required.

use gltf::json::{self, accessor, mesh, validation::Checked::Valid, validation::USize64, Index};
use serde_json::json;

/// The extension's name.
pub const EXTENSION: &str = "EXT_meshopt_compression";

/// How a view is coded.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Interleaved vertex data or keyframes of `stride` bytes an element.
    Attributes,
    /// A triangle list of u32 indices.
    Triangles,
}

/// What one view holds: its element size and count, and the codec for it.
#[derive(Clone, Copy)]
struct Layout {
    stride: usize,
    count: usize,
    mode: Mode,
}

/// Re-encodes `root`'s views (all in buffer 0, laid out in `bin`) and returns the new buffer 0.
pub fn compress(root: &mut json::Root, bin: &[u8]) -> Vec<u8> {
    let layouts = layouts(root);
    let mut out = Vec::with_capacity(bin.len() / 2);
    for (view, layout) in root.buffer_views.iter_mut().zip(layouts) {
        let offset = view.byte_offset.map_or(0, |o| o.0 as usize);
        let bytes = &bin[offset..offset + view.byte_length.0 as usize];
        out.resize(out.len().next_multiple_of(4), 0);
        let encoded = layout.and_then(|l| encode(bytes, l).map(|e| (l, e)));
        match encoded {
            Some((l, encoded)) => {
                let mode = if l.mode == Mode::Triangles { "TRIANGLES" } else { "ATTRIBUTES" };
                let ext = json!({ EXTENSION: {
                    "buffer": 0, "byteOffset": out.len(), "byteLength": encoded.len(),
                    "byteStride": l.stride, "count": l.count, "mode": mode,
                } });
                view.extensions.get_or_insert_with(Default::default).others.extend(ext.as_object().expect("an object").clone());
                view.buffer = Index::new(1);
                out.extend_from_slice(&encoded);
            }
            None => {
                view.byte_offset = Some(USize64::from(out.len()));
                out.extend_from_slice(bytes);
            }
        }
    }
    out.resize(out.len().next_multiple_of(4), 0);
    root.buffers[0].byte_length = USize64::from(out.len());
    let mut fallback = json::Buffer { byte_length: USize64::from(bin.len()), name: None, uri: None, extensions: Some(Default::default()), extras: Default::default() };
    fallback.extensions.as_mut().expect("set").others.insert(EXTENSION.into(), json!({ "fallback": true }));
    root.buffers.truncate(1);
    root.buffers.push(fallback);
    for list in [&mut root.extensions_used, &mut root.extensions_required] {
        list.push(EXTENSION.into());
    }
    out
}

/// Each view's layout, from the accessor that reads it (the export makes one view an
/// accessor); `None` for a view no codec takes.
fn layouts(root: &json::Root) -> Vec<Option<Layout>> {
    let mut layouts = vec![None; root.buffer_views.len()];
    let triangle_indices: Vec<usize> = root
        .meshes
        .iter()
        .flat_map(|m| &m.primitives)
        .filter(|p| p.mode == Valid(mesh::Mode::Triangles))
        .filter_map(|p| p.indices.map(|i| i.value()))
        .collect();
    for (i, a) in root.accessors.iter().enumerate() {
        let (Some(view), Valid(component), Valid(type_)) = (a.buffer_view, a.component_type, a.type_) else { continue };
        let stride = component.0.size() * type_.multiplicity();
        let count = a.count.0 as usize;
        let mode = if triangle_indices.contains(&i) && component.0 == accessor::ComponentType::U32 && count.is_multiple_of(3) { Mode::Triangles } else { Mode::Attributes };
        // The extension's ATTRIBUTES streams have a stride of 4 to 256 bytes, a multiple of 4.
        if mode == Mode::Triangles || (stride.is_multiple_of(4) && stride <= 256) {
            layouts[view.value()] = Some(Layout { stride, count, mode });
        }
    }
    layouts
}

/// `bytes` in the layout's codec; `None` where the codec refuses (the view stays plain).
fn encode(bytes: &[u8], layout: Layout) -> Option<Vec<u8>> {
    match layout.mode {
        Mode::Triangles => {
            let indices: Vec<u32> = bytes.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
            // The codec sizes its output from the vertex count: the indices give it.
            let vertices = indices.iter().max().map_or(0, |&m| m as usize + 1);
            meshopt::encode_index_buffer(&indices, vertices).ok()
        }
        Mode::Attributes => match layout.stride {
            4 => attributes::<4>(bytes),
            8 => attributes::<8>(bytes),
            12 => attributes::<12>(bytes),
            16 => attributes::<16>(bytes),
            _ => None,
        },
    }
}

/// Vertex codec version 0, the one `EXT_meshopt_compression` defines.
fn attributes<const N: usize>(bytes: &[u8]) -> Option<Vec<u8>> {
    let elements: Vec<[u8; N]> = bytes.chunks_exact(N).map(|c| c.try_into().expect("N bytes")).collect();
    meshopt::encode_vertex_buffer_level(&elements, 2, Some(0)).ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{encode, gltf_export, procedural, EncodeOptions};

    /// The views of a compressed export decode to exactly the plain export's bytes.
    #[test]
    fn compressed_views_decode_to_the_plain_bytes() {
        let scene = procedural::demo_scene();
        let crb = encode(&scene, &EncodeOptions { eps: 0.01, ..EncodeOptions::default() }).unwrap();
        let file = crb_decoder::CrbFile::parse(&crb.bytes).unwrap();
        let plain = gltf_export::export(&file).unwrap();
        let mut root = plain.root.clone();
        let packed = compress(&mut root, &plain.bin);
        assert!(packed.len() * 4 < plain.bin.len() * 3, "{} of {} bytes", packed.len(), plain.bin.len());
        assert_eq!(root.extensions_required, [EXTENSION]);
        let mut compressed = 0;
        for (before, after) in plain.root.buffer_views.iter().zip(&root.buffer_views) {
            let (o, n) = (before.byte_offset.map_or(0, |o| o.0 as usize), before.byte_length.0 as usize);
            let original = &plain.bin[o..o + n];
            let Some(ext) = after.extensions.as_ref().and_then(|e| e.others.get(EXTENSION)) else {
                let at = after.byte_offset.map_or(0, |o| o.0 as usize);
                assert_eq!(&packed[at..at + n], original, "a plain view is copied as it is");
                continue;
            };
            compressed += 1;
            let field = |k: &str| ext[k].as_u64().unwrap() as usize;
            let stream = &packed[field("byteOffset")..field("byteOffset") + field("byteLength")];
            let (count, stride) = (field("count"), field("byteStride"));
            let decoded: Vec<u8> = match ext["mode"].as_str().unwrap() {
                // The index codec may rotate a triangle's corners (keeping its winding).
                "TRIANGLES" => {
                    let rotated = |t: &[u32]| -> [u32; 3] { (0..3).map(|k| [t[k], t[(k + 1) % 3], t[(k + 2) % 3]]).min().unwrap() };
                    let decoded = meshopt::decode_index_buffer::<u32>(stream, count).unwrap();
                    let given: Vec<u32> = original.chunks_exact(4).map(|c| u32::from_le_bytes(c.try_into().unwrap())).collect();
                    assert!(decoded.chunks_exact(3).map(rotated).eq(given.chunks_exact(3).map(rotated)), "the triangles decode to themselves");
                    continue;
                }
                _ => match stride {
                    4 => meshopt::decode_vertex_buffer::<[u8; 4]>(stream, count).unwrap().concat(),
                    8 => meshopt::decode_vertex_buffer::<[u8; 8]>(stream, count).unwrap().concat(),
                    12 => meshopt::decode_vertex_buffer::<[u8; 12]>(stream, count).unwrap().concat(),
                    16 => meshopt::decode_vertex_buffer::<[u8; 16]>(stream, count).unwrap().concat(),
                    s => panic!("stride {s}"),
                },
            };
            assert!(decoded == original, "view of stride {stride} decodes to its bytes");
            assert_eq!(after.buffer.value(), 1, "a compressed view lives in the fallback buffer");
        }
        assert!(compressed >= plain.root.buffer_views.len() - 1, "{compressed} of {} views compressed", plain.root.buffer_views.len());
    }
}
