//! VTK frames in, through the `vtkio` crate: legacy `.vtk` (ascii or big-endian binary, pared
//! down first by [`vtk_legacy`](super::vtk_legacy)) and XML `.vtu` (UnstructuredGrid) and `.vtp`
//! (PolyData) files, inline, base64 or raw appended data, uncompressed or compressed with any of
//! VTK's compressors (zlib, LZ4, LZMA), and parallel `.pvtu` /
//! `.pvtp` files, whose pieces are joined ([`read_parallel`]).
//!
//! What is read: the points (any numeric type), and the cells that are surfaces or solids with
//! a surface — triangles, quads and pixels (two triangles each), polygons (fanned), triangle
//! strips and the solids: tetrahedra, hexahedra, voxels, wedges and pyramids, which give their
//! boundary (the faces that belong to exactly one solid of the block, wound outwards, quads as
//! two triangles). Vertices, lines and other cells are not faces and are skipped. Colours come
//! from point data named `rgb`, `color(s)` or `colour(s)` (any case) of 3 components, uint8 or
//! floats in [0, 1]; anything else leaves the frame without colours.
//!
//! `vtkio` trusts its input in places (slices and `unwrap`s on header values of compressed and
//! binary arrays), so its parse runs under [`quietly`](super::quietly) and a panic becomes an
//! [`InputErrorKind::Malformed`] error (without a panic message on stderr); every count and
//! index it returns is checked here before use, never trusted. It drops point data whose size
//! does not match the points, so such a colour array gives no colours rather than an error.
//! vtkio allocates a compressed array's declared uncompressed size before it inflates it, so
//! those headers are read here first and a size beyond the compressor's largest expansion of
//! the whole file is refused (an allocation failure would abort the process, past any
//! `catch_unwind`).

use std::collections::HashMap;
use std::path::Path;

use vtkio::model::{Attribute, CellType, DataSet, Piece, VertexNumbers};
use vtkio::{IOBuffer, Vtk};

use super::{fan, narrow, quietly, Frame, InputError, InputErrorKind, Result};

/// Point-data names taken as per-node colours, compared lower-cased.
const COLOR_NAMES: [&str; 5] = ["rgb", "color", "colors", "colour", "colours"];

/// One piece's points and cells, borrowed from the parsed file.
struct PieceRef<'a> {
    points: &'a IOBuffer,
    /// The cells, with their types where the file gives them (UnstructuredGrid).
    cells: Vec<(&'a VertexNumbers, CellKinds<'a>)>,
    point_data: &'a [Attribute],
}

/// How to read the cells of one `VertexNumbers` block.
#[derive(Clone, Copy)]
enum CellKinds<'a> {
    /// PolyData `Polys`: every cell a polygon.
    Polygons,
    /// PolyData `Strips`: every cell a triangle strip.
    Strips,
    /// UnstructuredGrid: one type per cell.
    Typed(&'a [CellType]),
}

/// Reads the VTK file at `path`. Faces and colours are read only when `mesh` (the first frame);
/// later frames give their points.
pub(super) fn read(path: &Path, mesh: bool) -> Result<Frame> {
    let bytes = super::read_all(path)?;
    let fail = |kind| InputError::new(path, kind);
    let legacy = super::extension(path).as_deref() == Some("vtk");
    let vtk = quietly(|| if legacy { parse_legacy(&bytes) } else { parse_xml(&bytes) })
        .unwrap_or_else(|| Err(InputErrorKind::Malformed("not a valid VTK file (the VTK parser gave up on it)".into())))
        .map_err(fail)?;
    let pieces = pieces(&vtk.data).map_err(fail)?;
    let mut frame = Frame { positions: Vec::new(), faces: None, colors: None, narrowing_error: 0.0 };
    let mut faces = Vec::new();
    let mut colors = Vec::new();
    let mut colored = mesh;
    for piece in &pieces {
        let base = frame.positions.len() / 3;
        append_points(piece.points, &mut frame).map_err(fail)?;
        let nodes = frame.positions.len() / 3 - base;
        if mesh {
            for &(numbers, kinds) in &piece.cells {
                append_faces(numbers, kinds, base, nodes, &mut faces).map_err(fail)?;
            }
        }
        if colored {
            match piece_colors(piece.point_data, nodes).map_err(fail)? {
                Some(c) => colors.extend(c),
                // Colours for some pieces only would misalign: none at all.
                None => colored = false,
            }
        }
    }
    if mesh && !faces.is_empty() {
        frame.faces = Some(faces);
    }
    if colored && !frame.positions.is_empty() {
        frame.colors = Some(colors);
    }
    Ok(frame)
}

/// Reads a parallel `.pvtu` or `.pvtp` file at `path`: the files of its pieces
/// (`<Piece Source="...">`, relative paths resolved against its directory), each read as
/// [`read`] does, joined in the order it lists them into one frame: all their points, their
/// faces renumbered, colours when every piece has them. Points that pieces share (ghost
/// layers, interfaces) are as many nodes as pieces that hold them.
pub(super) fn read_parallel(path: &Path, mesh: bool) -> Result<Frame> {
    let mut frame = Frame { positions: Vec::new(), faces: None, colors: None, narrowing_error: 0.0 };
    let (mut faces, mut colors) = (Vec::new(), Some(Vec::new()));
    for piece in parallel_pieces(path)? {
        let part = read(&piece, mesh)?;
        let base = frame.positions.len() / 3;
        // Below the node count of a frame in memory; an index past 2^32 is refused.
        let renumber = |i: u32| u32::try_from(base as u64 + u64::from(i)).map_err(|_| InputError::new(&piece, InputErrorKind::Unsupported(format!("point index {i} above 2^32"))));
        for t in part.faces.iter().flatten() {
            faces.push([renumber(t[0])?, renumber(t[1])?, renumber(t[2])?]);
        }
        match (&mut colors, part.colors) {
            (Some(all), Some(c)) => all.extend(c),
            _ => colors = None,
        }
        frame.positions.extend(part.positions);
        frame.narrowing_error = frame.narrowing_error.max(part.narrowing_error);
    }
    if mesh {
        frame.faces = (!faces.is_empty()).then_some(faces);
        frame.colors = colors.filter(|c| !c.is_empty());
    }
    Ok(frame)
}

/// The piece files a `.pvtu` / `.pvtp` lists, in its order.
fn parallel_pieces(path: &Path) -> Result<Vec<std::path::PathBuf>> {
    use quick_xml::events::Event;
    let bytes = super::read_all(path)?;
    let malformed = |m: String| InputError::new(path, InputErrorKind::Malformed(m));
    let wanted: &[u8] = if super::extension(path).as_deref() == Some("pvtp") { b"PPolyData" } else { b"PUnstructuredGrid" };
    let mut reader = quick_xml::Reader::from_reader(&bytes[..]);
    let (mut root, mut pieces) = (false, Vec::new());
    loop {
        let at = reader.buffer_position();
        match reader.read_event().map_err(|e| malformed(format!("bad XML at byte {at}: {e}")))? {
            Event::Eof => break,
            Event::Start(e) | Event::Empty(e) => match e.local_name().as_ref() {
                b"VTKFile" => {
                    let ty = e.try_get_attribute("type").ok().flatten().map(|a| a.value.into_owned()).unwrap_or_default();
                    if ty != wanted {
                        let (ty, wanted) = (String::from_utf8_lossy(&ty), String::from_utf8_lossy(wanted));
                        return Err(malformed(format!("<VTKFile type={ty:?}>, not {wanted}")));
                    }
                    root = true;
                }
                b"Piece" if root => {
                    let source = e.try_get_attribute("Source").ok().flatten().and_then(|a| a.unescape_value().ok().map(|v| v.into_owned()));
                    let source = source.filter(|s| !s.is_empty()).ok_or_else(|| malformed(format!("piece {} has no Source attribute", pieces.len())))?;
                    pieces.push(path.parent().unwrap_or(Path::new("")).join(source));
                }
                _ => {}
            },
            _ => {}
        }
    }
    if !root {
        return Err(malformed("no <VTKFile> element".into()));
    }
    if pieces.is_empty() {
        return Err(InputError::new(path, InputErrorKind::NoNodes));
    }
    Ok(pieces)
}

/// What to say of a VTK data set type crb does not read, by its file's extension: the type,
/// then what to convert it to.
pub(super) fn unread_type(extension: &str) -> Option<String> {
    let (ty, advice) = match extension {
        "vti" | "pvti" => ("ImageData", "its points are a fixed lattice, so they do not move from frame to frame; for a moving surface of its data, extract it (ParaView: Contour or Extract Surface) and save that as .vtp"),
        "vtr" | "pvtr" => ("RectilinearGrid", "its points are fixed axis coordinates; convert it to an UnstructuredGrid (ParaView: Clean to Grid, then save as .vtu) or extract its surface as .vtp"),
        "vts" | "pvts" => ("StructuredGrid", "convert it to an UnstructuredGrid (ParaView: Clean to Grid, then save as .vtu) or extract its surface (Extract Surface, then .vtp)"),
        "vtm" | "vtmb" => ("MultiBlock", "merge its blocks into one UnstructuredGrid (ParaView: Merge Blocks, then save as .vtu)"),
        _ => return None,
    };
    Some(format!("VTK {ty} (.{extension}) is not read: crb reads moving points of UnstructuredGrid (.vtu, .pvtu), PolyData (.vtp, .pvtp) and legacy .vtk files; {advice}"))
}

/// A legacy file, pared down to the sections crb reads ([`vtk_legacy`](super::vtk_legacy)):
/// the parse must reach the end of the file (vtkio stops quietly at the first section it cannot
/// read, so a truncated file would otherwise load without its last sections). Byte offsets in
/// messages are the original file's.
fn parse_legacy(bytes: &[u8]) -> std::result::Result<Vtk, InputErrorKind> {
    let pared = super::vtk_legacy::pare(bytes)?;
    let bytes = &pared.bytes[..];
    let at = |rest: &[u8]| pared.original_offset(bytes.len() - rest.len());
    match vtkio::parser::parse_be(bytes) {
        Ok((rest, vtk)) => match rest.iter().position(|b| !b.is_ascii_whitespace()) {
            None => Ok(vtk),
            Some(i) => Err(InputErrorKind::Malformed(format!("not a valid legacy VTK file: cannot read the section at byte {}", at(&rest[i..])))),
        },
        Err(nom::Err::Incomplete(_)) => Err(InputErrorKind::Truncated("the legacy VTK file ends inside a section".into())),
        Err(nom::Err::Error(e) | nom::Err::Failure(e)) => {
            Err(InputErrorKind::Malformed(format!("not a valid legacy VTK file: cannot read byte {}", at(e.input))))
        }
    }
}

/// An XML file (`.vtu`, `.vtp`), raw appended data moved inline
/// ([`vtk_appended`](super::vtk_appended)), its compressed arrays' headers checked first.
fn parse_xml(bytes: &[u8]) -> std::result::Result<Vtk, InputErrorKind> {
    let bytes = super::vtk_appended::inline_raw(bytes)?;
    check_compressed_sizes(&bytes)?;
    Vtk::parse_xml(&bytes[..]).map_err(|e| InputErrorKind::Malformed(format!("not a valid VTK file: {}", one_line(&e.to_string()))))
}

/// deflate's largest expansion, bytes out per byte in: no zlib block inflates further, and no
/// LZ4 block either (at most 255 out per byte in).
const ZLIB_MAX_RATIO: u64 = 1032;

/// What an LZMA-compressed array may declare beyond [`ZLIB_MAX_RATIO`] times the file: LZMA has
/// no useful bound of its own (a run of zeros shrinks thousands of times), so a small file may
/// still hold a large constant array, up to this much.
const LZMA_ALLOWANCE: u64 = 64 << 20;

/// The most uncompressed bytes an array of `compressor` (the VTKFile attribute) may declare in a
/// file of `len` bytes, and the compressor's name for messages.
fn inflate_limit(compressor: &str, len: u64) -> (u64, &'static str) {
    let ratio = ZLIB_MAX_RATIO.saturating_mul(len);
    match compressor {
        "vtkLZ4DataCompressor" => (ratio, "LZ4"),
        "vtkLZMADataCompressor" => (ratio.max(LZMA_ALLOWANCE), "LZMA"),
        _ => (ratio, "zlib"),
    }
}

/// Refuses a compressed array whose block header (`[nb][nu][np]`, VTK's compressed layout)
/// declares more uncompressed bytes than its compressor could inflate the whole file to
/// ([`inflate_limit`]): vtkio allocates the declared size before decompressing, and an
/// allocation that fails aborts the process. Headers it cannot find are left to vtkio, which
/// then fails on them.
fn check_compressed_sizes(bytes: &[u8]) -> std::result::Result<(), InputErrorKind> {
    use base64::Engine as _;
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_reader(bytes);
    let attr = |e: &quick_xml::events::BytesStart<'_>, name: &str| {
        e.try_get_attribute(name).ok().flatten().map(|a| String::from_utf8_lossy(&a.value).into_owned())
    };
    let (mut header_bytes, mut big_endian, mut compressor) = (4usize, false, String::new());
    // Each compressed array's header, base64 (inline) or where it starts in the appended data.
    let mut inline: Vec<(String, Vec<u8>)> = Vec::new();
    let mut appended: Vec<(String, u64)> = Vec::new();
    let mut appended_data: Option<(usize, bool)> = None;
    let mut pending: Option<String> = None;
    loop {
        let event = match reader.read_event() {
            Ok(Event::Eof) | Err(_) => break,
            Ok(e) => e,
        };
        match &event {
            Event::Start(e) | Event::Empty(e) => match e.local_name().as_ref() {
                b"VTKFile" => {
                    let Some(name) = attr(e, "compressor") else { return Ok(()) };
                    compressor = name;
                    header_bytes = if attr(e, "header_type").as_deref() == Some("UInt64") { 8 } else { 4 };
                    big_endian = attr(e, "byte_order").as_deref() == Some("BigEndian");
                }
                b"DataArray" => {
                    let name = attr(e, "Name").unwrap_or_default();
                    match attr(e, "format").as_deref() {
                        Some("binary") => pending = Some(name),
                        Some("appended") => appended.extend(attr(e, "offset").and_then(|o| o.trim().parse().ok()).map(|o| (name, o))),
                        _ => {}
                    }
                }
                b"AppendedData" => {
                    let raw = attr(e, "encoding").as_deref() != Some("base64");
                    let after = reader.buffer_position() as usize;
                    // The data starts after an underscore.
                    appended_data = bytes.get(after..).and_then(|b| b.iter().position(|&c| c == b'_')).map(|u| (after + u + 1, raw));
                    break;
                }
                _ => {}
            },
            Event::Text(t) => {
                if let Some(name) = pending.take() {
                    let text: Vec<u8> = t.iter().copied().filter(|c| !c.is_ascii_whitespace()).collect();
                    inline.push((name, text));
                }
            }
            _ => pending = None,
        }
    }
    let b64_len = 4 * header_bytes; // 3 header numbers, 12 or 24 bytes: 16 or 32 characters
    let from_b64 = |text: &[u8]| text.get(..b64_len).and_then(|t| base64::engine::general_purpose::STANDARD.decode(t).ok());
    let mut headers: Vec<(String, Vec<u8>)> = inline.into_iter().filter_map(|(name, text)| from_b64(&text).map(|h| (name, h))).collect();
    if let Some((start, raw)) = appended_data {
        for (name, offset) in appended {
            let at = usize::try_from(offset).ok().and_then(|o| o.checked_add(start));
            let header = at.and_then(|at| bytes.get(at..)).and_then(|b| if raw { b.get(..3 * header_bytes).map(<[u8]>::to_vec) } else { from_b64(b) });
            headers.extend(header.map(|h| (name, h)));
        }
    }
    let (limit, algorithm) = inflate_limit(&compressor, bytes.len() as u64);
    for (name, header) in headers {
        let num = |i: usize| {
            let b = &header[i * header_bytes..(i + 1) * header_bytes];
            let mut v = [0u8; 8];
            if big_endian {
                v[8 - header_bytes..].copy_from_slice(b);
                u64::from_be_bytes(v)
            } else {
                v[..header_bytes].copy_from_slice(b);
                u64::from_le_bytes(v)
            }
        };
        if header.len() < 3 * header_bytes {
            continue;
        }
        let (blocks, block, last) = (num(0), num(1), num(2));
        // vtkio sizes its buffer as nu × (nb − 1) + np, which wraps for nb = 0 (an empty
        // array, as VTK compresses one): it would ask for about 2^64 bytes, or any size.
        if blocks == 0 {
            return Err(InputErrorKind::Unsupported(format!(
                "compressed array {name:?} is empty (0 blocks), which the VTK parser cannot read; write the file without compression"
            )));
        }
        // nu × (nb − 1) + np bytes, as vtkio sizes its buffer.
        let declared = block.checked_mul(blocks.saturating_sub(1)).and_then(|n| n.checked_add(last));
        if blocks > bytes.len() as u64 || declared.is_none_or(|n| n > limit) {
            return Err(InputErrorKind::Malformed(format!(
                "compressed array {name:?} declares {blocks} blocks of {block} bytes, more than {algorithm} can inflate this {}-byte file to",
                bytes.len()
            )));
        }
    }
    Ok(())
}

/// The first line of a message (vtkio's can span several).
fn one_line(message: &str) -> String {
    message.lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join("; ")
}

/// The inline pieces of a PolyData or UnstructuredGrid data set.
fn pieces(data: &DataSet) -> std::result::Result<Vec<PieceRef<'_>>, InputErrorKind> {
    let external = || InputErrorKind::Unsupported("pieces stored in other files (parallel VTK formats)".into());
    let mut out = Vec::new();
    match data {
        DataSet::PolyData { pieces, .. } => {
            for piece in pieces {
                let Piece::Inline(p) = piece else { return Err(external()) };
                let mut cells = Vec::new();
                cells.extend(p.polys.as_ref().map(|v| (v, CellKinds::Polygons)));
                cells.extend(p.strips.as_ref().map(|v| (v, CellKinds::Strips)));
                out.push(PieceRef { points: &p.points, cells, point_data: &p.data.point });
            }
        }
        DataSet::UnstructuredGrid { pieces, .. } => {
            for piece in pieces {
                let Piece::Inline(p) = piece else { return Err(external()) };
                let cells = vec![(&p.cells.cell_verts, CellKinds::Typed(&p.cells.types))];
                out.push(PieceRef { points: &p.points, cells, point_data: &p.data.point });
            }
        }
        other => {
            let name = match other {
                DataSet::ImageData { .. } => "ImageData (StructuredPoints)",
                DataSet::StructuredGrid { .. } => "StructuredGrid",
                DataSet::RectilinearGrid { .. } => "RectilinearGrid",
                _ => "field data",
            };
            return Err(InputErrorKind::Unsupported(format!("VTK {name}; crb reads PolyData and UnstructuredGrid")));
        }
    }
    Ok(out)
}

/// Appends a piece's points (xyz triples of any numeric type) to `frame`.
fn append_points(points: &IOBuffer, frame: &mut Frame) -> std::result::Result<(), InputErrorKind> {
    if !points.len().is_multiple_of(3) {
        return Err(InputErrorKind::Malformed(format!("{} point coordinates, not a multiple of 3", points.len())));
    }
    let error = &mut frame.narrowing_error;
    match points {
        IOBuffer::F32(v) => frame.positions.extend_from_slice(v),
        IOBuffer::F64(v) => frame.positions.extend(v.iter().map(|&x| narrow(x, error))),
        other => {
            let v = other.cast_into::<f64>().ok_or_else(|| InputErrorKind::Unsupported("bit-array point coordinates".into()))?;
            frame.positions.extend(v.iter().map(|&x| narrow(x, error)));
        }
    }
    Ok(())
}

/// Calls `each(cell, corners)` for every cell of `numbers`, after checking its layout: the
/// legacy `n i_1 .. i_n` runs must fill the array exactly, XML offsets must be non-decreasing
/// and end at the connectivity's end.
fn for_each_cell(numbers: &VertexNumbers, mut each: impl FnMut(usize, &[u64]) -> std::result::Result<(), InputErrorKind>) -> std::result::Result<usize, InputErrorKind> {
    let mut corners = Vec::new();
    match numbers {
        VertexNumbers::Legacy { num_cells, vertices } => {
            let mut at = 0;
            let mut cell = 0;
            while at < vertices.len() {
                let n = vertices[at] as usize;
                let end = at.checked_add(1 + n).filter(|&e| e <= vertices.len()).ok_or_else(|| {
                    InputErrorKind::Truncated(format!("cell {cell} declares {n} points past the end of the cell list"))
                })?;
                corners.clear();
                corners.extend(vertices[at + 1..end].iter().map(|&v| u64::from(v)));
                each(cell, &corners)?;
                (at, cell) = (end, cell + 1);
            }
            if cell != *num_cells as usize {
                return Err(InputErrorKind::Malformed(format!("cell list holds {cell} cells, its header declares {num_cells}")));
            }
            Ok(cell)
        }
        VertexNumbers::XML { connectivity, offsets } => {
            // Offsets are cell ends; some writers (legacy version 5) put a 0 before the first.
            let ends = match offsets.first() {
                Some(0) => &offsets[1..],
                _ => &offsets[..],
            };
            let mut start = 0u64;
            for (cell, &end) in ends.iter().enumerate() {
                if end < start || end > connectivity.len() as u64 {
                    return Err(InputErrorKind::Malformed(format!(
                        "cell {cell} ends at offset {end}, outside {start}..={} (the connectivity's length)",
                        connectivity.len()
                    )));
                }
                each(cell, &connectivity[start as usize..end as usize])?;
                start = end;
            }
            if start != connectivity.len() as u64 {
                let unused = connectivity.len() as u64 - start;
                return Err(InputErrorKind::Malformed(format!("{unused} connectivity entries after the last cell's offset")));
            }
            Ok(ends.len())
        }
    }
}

/// Appends the triangles of one block of cells (indices relative to a piece of `nodes` points
/// starting at node `base`) to `out`; solid cells give their boundary triangles.
fn append_faces(numbers: &VertexNumbers, kinds: CellKinds<'_>, base: usize, nodes: usize, out: &mut Vec<[u32; 3]>) -> std::result::Result<(), InputErrorKind> {
    let mut solid_faces = Vec::new();
    let mut local = Vec::new();
    let count = for_each_cell(numbers, |cell, corners| {
        local.clear();
        for &v in corners {
            if v >= nodes as u64 {
                return Err(InputErrorKind::Malformed(format!("cell {cell} refers to point {v}, but the piece has {nodes} points")));
            }
            // Below the node count of a frame already in memory, so it fits u32 once checked.
            let index = u32::try_from(base as u64 + v).map_err(|_| InputErrorKind::Unsupported(format!("point index {v} above 2^32")))?;
            local.push(index);
        }
        let ty = match kinds {
            CellKinds::Polygons => CellType::Polygon,
            CellKinds::Strips => CellType::TriangleStrip,
            CellKinds::Typed(types) => *types.get(cell).ok_or_else(|| {
                InputErrorKind::Malformed(format!("cell {cell} has no type ({} cell types for more cells)", types.len()))
            })?,
        };
        let wants = |n: usize| {
            if local.len() == n {
                Ok(())
            } else {
                Err(InputErrorKind::Malformed(format!("cell {cell} is a {ty:?} of {} points, not {n}", local.len())))
            }
        };
        match ty {
            CellType::Triangle => {
                wants(3)?;
                out.push([local[0], local[1], local[2]]);
            }
            CellType::Quad => {
                wants(4)?;
                out.extend([[local[0], local[1], local[2]], [local[0], local[2], local[3]]]);
            }
            // A pixel's corners go row by row: 0 1 / 2 3, so its outline is 0 1 3 2.
            CellType::Pixel => {
                wants(4)?;
                out.extend([[local[0], local[1], local[3]], [local[0], local[3], local[2]]]);
            }
            CellType::Polygon => fan(&local, out),
            CellType::TriangleStrip => {
                for (i, w) in local.windows(3).enumerate() {
                    // Every other triangle of a strip is wound backwards.
                    out.push(if i % 2 == 0 { [w[0], w[1], w[2]] } else { [w[1], w[0], w[2]] });
                }
            }
            CellType::Tetra | CellType::Hexahedron | CellType::Voxel | CellType::Wedge | CellType::Pyramid => {
                let (corners, faces) = match ty {
                    CellType::Tetra => (4, TETRA_FACES),
                    CellType::Wedge => (6, WEDGE_FACES),
                    CellType::Pyramid => (5, PYRAMID_FACES),
                    _ => (8, HEXAHEDRON_FACES),
                };
                wants(corners)?;
                if ty == CellType::Voxel {
                    let voxel = local.clone();
                    local.clear();
                    local.extend(VOXEL_AS_HEXAHEDRON.iter().map(|&k| voxel[k]));
                }
                solid_faces.extend(faces.iter().map(|face| face.iter().map(|&k| local[k]).collect::<Vec<u32>>()));
            }
            _ => {}
        }
        Ok(())
    })?;
    if let CellKinds::Typed(types) = kinds {
        if types.len() != count {
            return Err(InputErrorKind::Malformed(format!("{} cell types for {count} cells", types.len())));
        }
    }
    boundary(&solid_faces, out);
    Ok(())
}

/// The faces of each solid cell type as corner positions in the cell, every one wound outwards
/// (right-hand rule) for VTK's corner order: VTK's own face tables (`vtkTetra`, `vtkHexahedron`,
/// `vtkWedge`, `vtkPyramid`); the tetrahedron's in the order and rotation crb has always
/// written them, so files of tetrahedra keep their faces.
const TETRA_FACES: &[&[usize]] = &[&[0, 2, 1], &[0, 1, 3], &[0, 3, 2], &[1, 2, 3]];
const HEXAHEDRON_FACES: &[&[usize]] = &[&[0, 4, 7, 3], &[1, 2, 6, 5], &[0, 1, 5, 4], &[3, 7, 6, 2], &[0, 3, 2, 1], &[4, 5, 6, 7]];
const WEDGE_FACES: &[&[usize]] = &[&[0, 1, 2], &[3, 5, 4], &[0, 3, 4, 1], &[1, 4, 5, 2], &[2, 5, 3, 0]];
const PYRAMID_FACES: &[&[usize]] = &[&[0, 3, 2, 1], &[0, 1, 4], &[1, 2, 4], &[2, 3, 4], &[3, 0, 4]];
/// A voxel's corners go along x, then y, then z; in a hexahedron's order they are these.
const VOXEL_AS_HEXAHEDRON: [usize; 8] = [0, 1, 3, 2, 4, 5, 7, 6];

/// Appends the faces (triangles or quads, as corner lists) that belong to exactly one solid
/// cell, as triangles wound like the face (a quad `a b c d` as `a b c` and `a c d`, less any
/// triangle a collapsed corner makes degenerate), in the order the cells list them.
fn boundary(faces: &[Vec<u32>], out: &mut Vec<[u32; 3]>) {
    // A face is the same face in two cells whatever corner each starts at and however it is
    // wound: keyed by its sorted corners, padded for triangles.
    let key = |face: &[u32]| {
        let mut key = [u32::MAX; 4];
        key[..face.len()].copy_from_slice(face);
        key.sort_unstable();
        key
    };
    let mut count: HashMap<[u32; 4], u32> = HashMap::with_capacity(faces.len());
    for face in faces {
        *count.entry(key(face)).or_insert(0) += 1;
    }
    for face in faces.iter().filter(|f| count[&key(f)] == 1) {
        match face[..] {
            [a, b, c] => out.push([a, b, c]),
            [a, b, c, d] => out.extend([[a, b, c], [a, c, d]].into_iter().filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])),
            _ => unreachable!("the face tables hold triangles and quads"),
        }
    }
}

/// Whether point data of this name is taken as colours (see the module docs).
pub(super) fn is_color_name(name: &str) -> bool {
    COLOR_NAMES.contains(&name.to_ascii_lowercase().as_str())
}

/// The piece's colours, if it has point data named as colours that fits (see the module docs).
fn piece_colors(point_data: &[Attribute], nodes: usize) -> std::result::Result<Option<Vec<[u8; 3]>>, InputErrorKind> {
    for attribute in point_data {
        let Attribute::DataArray(array) = attribute else { continue };
        if !is_color_name(&array.name) || array.elem.num_comp() != 3 {
            continue;
        }
        if array.data.len() != nodes * 3 {
            return Err(InputErrorKind::Malformed(format!(
                "point data {:?} holds {} values for {nodes} points of 3 components",
                array.name,
                array.data.len()
            )));
        }
        let colors = match &array.data {
            IOBuffer::U8(v) => Some(v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()),
            data @ (IOBuffer::F32(_) | IOBuffer::F64(_)) => data.cast_into::<f64>().filter(|v| v.iter().all(|x| (0.0..=1.0).contains(x))).map(|v| {
                // In [0, 1], checked above, so the cast cannot saturate.
                v.chunks_exact(3).map(|c| [c[0], c[1], c[2]].map(|x| (x * 255.0).round() as u8)).collect()
            }),
            _ => None,
        };
        return Ok(colors);
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::super::tests::{assert_err, temp_dir};
    use super::super::{load, InputOptions};
    use super::*;

    /// An ascii `.vtu` of two tetrahedra sharing a face, one quad and one triangle, with uint8
    /// colours; the x of point 0 is `x0`.
    fn vtu(x0: f32) -> String {
        format!(
            r#"<?xml version="1.0"?>
<VTKFile type="UnstructuredGrid" version="0.1" byte_order="LittleEndian">
  <UnstructuredGrid>
    <Piece NumberOfPoints="5" NumberOfCells="4">
      <PointData>
        <DataArray type="UInt8" Name="Colors" NumberOfComponents="3" format="ascii">1 2 3 4 5 6 7 8 9 10 11 12 13 14 15</DataArray>
      </PointData>
      <Points>
        <DataArray type="Float64" NumberOfComponents="3" format="ascii">{x0} 0 0 1 0 0 0 1 0 0 0 1 1 1 1</DataArray>
      </Points>
      <Cells>
        <DataArray type="Int32" Name="connectivity" format="ascii">0 1 2 3 1 2 3 4 0 1 4 2 0 1 2</DataArray>
        <DataArray type="Int32" Name="offsets" format="ascii">4 8 12 15</DataArray>
        <DataArray type="UInt8" Name="types" format="ascii">10 10 9 5</DataArray>
      </Cells>
    </Piece>
  </UnstructuredGrid>
</VTKFile>
"#
        )
    }

    /// A legacy ascii `.vtk` PolyData: 4 points, one quad polygon, float colours.
    fn legacy(x0: f32) -> String {
        format!(
            "# vtk DataFile Version 3.0\nframe\nASCII\nDATASET POLYDATA\nPOINTS 4 float\n{x0} 0 0 1 0 0 1 1 0 0 1 0\nPOLYGONS 1 5\n4 0 1 2 3\nPOINT_DATA 4\nCOLOR_SCALARS rgb 3\n1 0 0 0 1 0 0 0 1 1 1 1\n"
        )
    }

    #[test]
    fn vtu_tets_give_their_boundary_and_quads_two_triangles() {
        let dir = temp_dir("vtk-vtu");
        let path = dir.join("f.vtu");
        std::fs::write(&path, vtu(0.5)).unwrap();
        let scene = load(&path, &InputOptions::default()).unwrap();
        assert_eq!((scene.frames, scene.nodes), (1, 5));
        assert_eq!(scene.position(0, 0), [0.5, 0.0, 0.0]);
        let faces = scene.faces.unwrap();
        // 2 quad triangles + 1 triangle + 8 tet faces less the shared one counted twice.
        assert_eq!(faces.len(), 2 + 1 + 6);
        assert_eq!(&faces[..3], &[[0, 1, 4], [0, 4, 2], [0, 1, 2]]);
        assert!(!faces.iter().any(|f| { let mut k = *f; k.sort_unstable(); k == [1, 2, 3] }), "shared face kept");
        assert_eq!(scene.colors.unwrap()[4], [13, 14, 15]);
    }

    #[test]
    fn legacy_polydata_with_float_colours_loads() {
        let dir = temp_dir("vtk-legacy");
        let path = dir.join("f.vtk");
        std::fs::write(&path, legacy(0.0)).unwrap();
        let scene = load(&path, &InputOptions::default()).unwrap();
        assert_eq!((scene.frames, scene.nodes), (1, 4));
        assert_eq!(scene.faces, Some(vec![[0, 1, 2], [0, 2, 3]]));
        assert_eq!(scene.colors, Some(vec![[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255]]));
    }

    #[test]
    fn directory_of_vtu_frames_loads_in_natural_order() {
        let dir = temp_dir("vtk-dir");
        for f in [10, 2, 1] {
            std::fs::write(dir.join(format!("out_{f}.vtu")), vtu(f as f32)).unwrap();
        }
        let scene = load(&dir, &InputOptions::default()).unwrap();
        assert_eq!(scene.frames, 3);
        assert_eq!([scene.position(0, 0)[0], scene.position(1, 0)[0], scene.position(2, 0)[0]], [1.0, 2.0, 10.0]);
        let scene = load(&dir.join("out_*.vtu"), &InputOptions::default()).unwrap();
        assert_eq!(scene.frames, 3);
    }

    #[test]
    fn frame_with_other_point_count_names_file_and_frame() {
        let dir = temp_dir("vtk-count");
        std::fs::write(dir.join("a1.vtk"), legacy(0.0)).unwrap();
        let five = "# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 5 float\n0 0 0 1 0 0 1 1 0 0 1 0 2 2 2\n";
        std::fs::write(dir.join("a2.vtk"), five).unwrap();
        assert_err(load(&dir, &InputOptions::default()), &["a2.vtk", "frame 1 has 5 nodes", "frame 0 has 4"]);
    }

    #[test]
    fn every_prefix_of_a_vtu_and_a_legacy_file_fails_without_panicking() {
        let dir = temp_dir("vtk-prefix");
        for (name, text) in [("p.vtu", vtu(0.0)), ("p.vtk", legacy(0.0))] {
            let path = dir.join(name);
            let full = text.into_bytes();
            for len in 0..full.len() {
                std::fs::write(&path, &full[..len]).unwrap();
                if let Ok(scene) = load(&path, &InputOptions::default()) {
                    // A legacy file's sections are optional, so a cut just before one (or in
                    // the trailing newline) leaves a valid file, with all of its points.
                    let rest = String::from_utf8_lossy(&full[len..]);
                    let at_section = ["POLYGONS", "POINT_DATA", "COLOR_SCALARS"].iter().any(|k| rest.trim_start().starts_with(k));
                    assert!(rest.trim().is_empty() || name == "p.vtk" && at_section, "{name}: prefix of {len} bytes loaded");
                    assert_eq!(scene.nodes, if name == "p.vtk" { 4 } else { 5 });
                }
            }
        }
    }

    #[test]
    fn lying_counts_and_indices_are_errors_naming_the_file() {
        let dir = temp_dir("vtk-lies");
        let path = dir.join("f.vtu");
        let cases = [
            (vtu(0.0).replace("NumberOfPoints=\"5\"", "NumberOfPoints=\"500000000000\""), "f.vtu"),
            (vtu(0.0).replace("4 8 12 15", "4 8 12 99"), "f.vtu"),
            (vtu(0.0).replace("4 8 12 15", "4 8 12 14"), "f.vtu"),
            (vtu(0.0).replace("4 8 12 15", "8 4 12 15"), "f.vtu"),
            (vtu(0.0).replace("0 1 2 3 1 2", "0 1 2 9 1 2"), "refers to point 9"),
            (vtu(0.0).replace("10 10 9 5", "10 10 9"), "f.vtu"),
            (vtu(0.0).replace("10 10 9 5", "10 10 5 5"), "f.vtu"),
            (vtu(0.0).replace("1 1 1 1</DataArray>", "1 1 1</DataArray>"), "f.vtu"),
            (vtu(0.0).replace("1 1 1 1</DataArray>", "1 1 nan 1</DataArray>"), "non-finite"),
        ];
        for (text, part) in cases {
            std::fs::write(&path, &text).unwrap();
            assert_err(load(&path, &InputOptions::default()), &["f.vtu", part]);
        }
        let path = dir.join("f.vtk");
        for text in [
            legacy(0.0).replace("POINTS 4", "POINTS 40000000000"),
            legacy(0.0).replace("POLYGONS 1 5", "POLYGONS 1 9"),
            legacy(0.0).replace("POLYGONS 1 5", "POLYGONS 2 5"),
            legacy(0.0).replace("\n4 0 1 2 3", "\n4 0 1 2 7"),
            legacy(0.0).replace("POINT_DATA 4", "POINT_DATA 9"),
            legacy(0.0).replace("DATASET POLYDATA", "DATASET STRUCTURED_POINTS"),
        ] {
            std::fs::write(&path, &text).unwrap();
            assert_err(load(&path, &InputOptions::default()), &["f.vtk"]);
        }
    }

    #[test]
    fn colour_array_of_the_wrong_length_is_dropped_by_vtkio() {
        let dir = temp_dir("vtk-colour-length");
        let path = dir.join("f.vtu");
        std::fs::write(&path, vtu(0.0).replace("13 14 15", "13 14")).unwrap();
        let scene = load(&path, &InputOptions::default()).unwrap();
        assert_eq!((scene.nodes, scene.colors), (5, None));
    }

    #[test]
    fn zlib_compressed_inline_points_load() {
        use base64::Engine as _;
        use std::io::Write as _;
        let dir = temp_dir("vtk-zlib");
        let path = dir.join("f.vtp");
        let raw: Vec<u8> = [1f32, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
        z.write_all(&raw).unwrap();
        let z = z.finish().unwrap();
        let header: Vec<u8> = [1u32, 36, 36, z.len() as u32].iter().flat_map(|v| v.to_le_bytes()).collect();
        let b64 = |b: &[u8]| base64::engine::general_purpose::STANDARD.encode(b);
        let text = format!(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt32\" compressor=\"vtkZLibDataCompressor\">\n<PolyData><Piece NumberOfPoints=\"3\"><Points><DataArray type=\"Float32\" NumberOfComponents=\"3\" format=\"binary\">{}{}</DataArray></Points></Piece></PolyData></VTKFile>\n",
            b64(&header),
            b64(&z)
        );
        std::fs::write(&path, text).unwrap();
        let scene = load(&path, &InputOptions::default()).unwrap();
        assert_eq!((scene.nodes, scene.position(0, 2)), (3, [7.0, 8.0, 9.0]));
    }

    #[test]
    fn damaged_binary_and_compressed_files_fail_without_panicking() {
        let dir = temp_dir("vtk-damaged");
        let path = dir.join("f.vtp");
        // A zlib-compressed inline array whose block header claims absurd sizes, and base64
        // that does not decode.
        let head = "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt32\" compressor=\"vtkZLibDataCompressor\">\n<PolyData><Piece NumberOfPoints=\"1\"><Points><DataArray type=\"Float32\" NumberOfComponents=\"3\" format=\"binary\">";
        let tail = "</DataArray></Points></Piece></PolyData></VTKFile>\n";
        // 2 blocks of 2^45 bytes, which vtkio would allocate up front.
        let huge: Vec<u8> = [2u64, 1 << 45, 0, 1, 1].iter().flat_map(|v| v.to_le_bytes()).collect();
        use base64::Engine as _;
        let huge = base64::engine::general_purpose::STANDARD.encode(huge) + "eHg=";
        std::fs::write(&path, format!("{}{huge}{tail}", head.replace("UInt32", "UInt64"))).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["f.vtp", "more than zlib can inflate"]);
        // LZMA may declare up to 64 MiB in a small file, not 2^46 bytes.
        let lzma = head.replace("UInt32", "UInt64").replace("vtkZLibDataCompressor", "vtkLZMADataCompressor");
        std::fs::write(&path, format!("{lzma}{huge}{tail}")).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["f.vtp", "more than LZMA can inflate"]);
        // An empty array: 0 blocks of 32768 bytes, the last of 0.
        let empty: Vec<u8> = [0u32, 32768, 0].iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(&path, format!("{head}{}{tail}", base64::engine::general_purpose::STANDARD.encode(empty))).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["f.vtp", "\"\"", "is empty (0 blocks)", "without compression"]);
        for body in ["AAAAAA==", "AQAAAP///38AAAAAAQAAAA==", "/////w==", "!!!!", "", "AAAAAAAAAAAAAAAAAAAAAA=="] {
            std::fs::write(&path, format!("{head}{body}{tail}")).unwrap();
            assert_err(load(&path, &InputOptions::default()), &["f.vtp"]);
        }
        let path = dir.join("f.vtk");
        let mut binary = b"# vtk DataFile Version 3.0\nx\nBINARY\nDATASET POLYDATA\nPOINTS 2 float\n".to_vec();
        binary.extend([0u8; 20]);
        std::fs::write(&path, &binary).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["f.vtk"]);
    }

    #[test]
    fn pvtu_pieces_are_joined_in_order() {
        let dir = temp_dir("vtk-pvtu");
        std::fs::create_dir(dir.join("parts")).unwrap();
        std::fs::write(dir.join("parts/a.vtu"), vtu(0.25)).unwrap();
        std::fs::write(dir.join("parts/b.vtu"), vtu(0.75)).unwrap();
        let pvtu = r#"<?xml version="1.0"?>
<VTKFile type="PUnstructuredGrid" version="0.1" byte_order="LittleEndian">
  <PUnstructuredGrid GhostLevel="0">
    <PPoints><PDataArray type="Float64" NumberOfComponents="3"/></PPoints>
    <Piece Source="parts/b.vtu"/>
    <Piece Source="parts/a.vtu"/>
  </PUnstructuredGrid>
</VTKFile>
"#;
        std::fs::write(dir.join("f_1.pvtu"), pvtu).unwrap();
        let one = load(&dir.join("parts/a.vtu"), &InputOptions::default()).unwrap();
        let scene = load(&dir.join("f_1.pvtu"), &InputOptions::default()).unwrap();
        assert_eq!((scene.frames, scene.nodes), (1, 10));
        assert_eq!((scene.position(0, 0), scene.position(0, 5)), ([0.75, 0.0, 0.0], [0.25, 0.0, 0.0]));
        let faces = one.faces.unwrap();
        let second: Vec<[u32; 3]> = faces.iter().map(|t| t.map(|i| i + 5)).collect();
        assert_eq!(scene.faces.unwrap(), [faces.clone(), second].concat());
        assert_eq!(scene.colors.unwrap().len(), 10);
        // A directory of .pvtu frames and their pieces: the .pvtu files are the frames.
        std::fs::write(dir.join("f_2.pvtu"), pvtu).unwrap();
        std::fs::copy(dir.join("parts/a.vtu"), dir.join("stray.vtu")).unwrap();
        assert_eq!(load(&dir, &InputOptions::default()).unwrap().frames, 2);
        // A piece that is missing is named.
        std::fs::write(dir.join("f_2.pvtu"), pvtu.replace("parts/a.vtu", "parts/gone.vtu")).unwrap();
        assert_err(load(&dir.join("f_2.pvtu"), &InputOptions::default()), &["gone.vtu", "cannot read"]);
        std::fs::write(dir.join("f_2.pvtu"), pvtu.replace("PUnstructuredGrid", "PPolyData")).unwrap();
        assert_err(load(&dir.join("f_2.pvtu"), &InputOptions::default()), &["f_2.pvtu", "not PUnstructuredGrid"]);
    }

    #[test]
    fn structured_vtk_files_say_what_they_are_and_what_to_convert_them_to() {
        let dir = temp_dir("vtk-structured");
        for f in 0..2 {
            std::fs::write(dir.join(format!("grid_{f}.vtr")), "<VTKFile type=\"RectilinearGrid\"/>").unwrap();
        }
        assert_err(load(&dir, &InputOptions::default()), &["vtk-structured", "no frames crb reads", "RectilinearGrid (.vtr)", ".vtu"]);
        assert_err(load(&dir.join("grid_*.vtr"), &InputOptions::default()), &["grid_0.vtr", "RectilinearGrid"]);
        let vti = dir.join("image.vti");
        std::fs::write(&vti, "<VTKFile/>").unwrap();
        assert_err(load(&vti, &InputOptions::default()), &["image.vti", "ImageData (.vti)", "do not move", ".vtp"]);
    }

    #[test]
    fn legacy_5_1_cell_data_of_vtktypeint64_is_skipped() {
        // As meshio writes them: OFFSETS / CONNECTIVITY, then FIELD arrays of vtktypeint64.
        let dir = temp_dir("vtk-int64");
        let path = dir.join("f.vtk");
        let text = "# vtk DataFile Version 5.1\nwritten by meshio v5.3.5\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 4 double\n\
            0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0\nCELLS 2 4\nOFFSETS vtktypeint64\n0\n4\nCONNECTIVITY vtktypeint64\n0\n1\n2\n3\n\
            CELL_TYPES 1\n10\n\nPOINT_DATA 4\nFIELD FieldData 1\nid 1 4 vtktypeint64\n0 1 2 3\n\nCELL_DATA 1\nFIELD FieldData 1\nmaterial 1 1 vtktypeint64\n7\n";
        std::fs::write(&path, text).unwrap();
        let scene = load(&path, &InputOptions::default()).unwrap();
        assert_eq!((scene.nodes, scene.faces.map(|f| f.len())), (4, Some(4)));
        std::fs::write(&path, text.replace("material 1 1 vtktypeint64", "material 1 1 vtktypeint7")).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["f.vtk", "\"material\"", "vtktypeint7"]);
    }

    /// The boundary faces of solid cells given as (VTK cell type, corners).
    fn solid_boundary(cells: &[(CellType, Vec<u32>)]) -> Vec<[u32; 3]> {
        let connectivity: Vec<u64> = cells.iter().flat_map(|c| c.1.iter().map(|&v| u64::from(v))).collect();
        let offsets = cells.iter().scan(0, |end, c| { *end += c.1.len() as u64; Some(*end) }).collect();
        let types: Vec<CellType> = cells.iter().map(|c| c.0).collect();
        let nodes = 1 + connectivity.iter().max().copied().unwrap_or(0) as usize;
        let mut out = Vec::new();
        append_faces(&VertexNumbers::XML { connectivity, offsets }, CellKinds::Typed(&types), 0, nodes, &mut out).unwrap();
        out
    }

    #[test]
    fn tet_boundary_drops_shared_faces() {
        assert_eq!(solid_boundary(&[(CellType::Tetra, vec![0, 1, 2, 3]), (CellType::Tetra, vec![1, 2, 3, 4])]).len(), 6);
        assert_eq!(solid_boundary(&[(CellType::Tetra, vec![0, 1, 2, 3])]), [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]);
    }

    /// Twice the signed volume enclosed by `faces` over `points`, and whether every face's
    /// normal points away from `inside` (a point inside the convex solid).
    fn enclosed(points: &[[f64; 3]], faces: &[[u32; 3]], inside: [f64; 3]) -> (f64, bool) {
        let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        let cross = |a: [f64; 3], b: [f64; 3]| [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
        let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let mut volume = 0.0;
        let mut outward = true;
        for f in faces {
            let [a, b, c] = f.map(|i| points[i as usize]);
            let n = cross(sub(b, a), sub(c, a));
            volume += dot(a, n) / 3.0;
            outward &= dot(n, sub(a, inside)) > 0.0;
        }
        (volume, outward)
    }

    #[test]
    fn a_2x2x2_block_of_hexahedra_gives_24_outward_quads() {
        // Points of a 3×3×3 lattice, x fastest; hexahedron corners in VTK's order: the bottom
        // face counter-clockwise seen from above, then the top face likewise.
        let id = |x: u32, y: u32, z: u32| x + 3 * y + 9 * z;
        let points: Vec<[f64; 3]> = (0..27).map(|i| [f64::from(i % 3), f64::from(i / 3 % 3), f64::from(i / 9)]).collect();
        let mut cells = Vec::new();
        for (x, y, z) in (0..8).map(|c| (c & 1, c >> 1 & 1, c >> 2)) {
            let bottom = [id(x, y, z), id(x + 1, y, z), id(x + 1, y + 1, z), id(x, y + 1, z)];
            let corners: Vec<u32> = bottom.iter().copied().chain(bottom.iter().map(|&v| v + 9)).collect();
            cells.push((CellType::Hexahedron, corners));
        }
        let faces = solid_boundary(&cells);
        assert_eq!(faces.len(), 48, "24 boundary quads, two triangles each");
        let (volume, outward) = enclosed(&points, &faces, [1.0, 1.0, 1.0]);
        assert!(outward && (volume - 16.0).abs() < 1e-9, "volume {volume} (twice the block's 8), outward {outward}");
        // The same block as voxels (corners x, then y, then z) gives the same surface.
        let voxels: Vec<_> = cells.iter().map(|(_, c)| (CellType::Voxel, [0, 1, 3, 2, 4, 5, 7, 6].map(|k| c[k]).to_vec())).collect();
        assert_eq!(solid_boundary(&voxels), faces);
    }

    #[test]
    fn wedges_and_pyramids_give_their_outward_boundary() {
        // A unit cube (corners x, then y, then z) split along its diagonal plane x = y into two
        // wedges, each with its bottom triangle wound away from its top (VTK's order): one
        // wedge alone, then both (their shared quad dropped); then a pyramid on the bottom face.
        let cube: Vec<[f64; 3]> = (0..8).map(|i| [f64::from(i & 1), f64::from(i >> 1 & 1), f64::from(i >> 2)]).collect();
        let wedge_a = vec![0, 3, 1, 4, 7, 5];
        let wedge_b = vec![0, 2, 3, 4, 6, 7];
        for cells in [vec![(CellType::Wedge, wedge_a.clone())], vec![(CellType::Wedge, wedge_a), (CellType::Wedge, wedge_b)]] {
            let faces = solid_boundary(&cells);
            let volume = 0.5 * cells.len() as f64;
            let inside = if cells.len() == 1 { [0.7, 0.3, 0.5] } else { [0.5, 0.5, 0.5] };
            assert_eq!(faces.len(), 2 + 3 * 2 + 4 * (cells.len() - 1), "{cells:?}");
            let (v, outward) = enclosed(&cube, &faces, inside);
            assert!(outward && (v - 2.0 * volume).abs() < 1e-9, "{cells:?}: volume {v}, outward {outward}");
        }
        let mut points = cube.clone();
        points.push([0.5, 0.5, 1.0]);
        let faces = solid_boundary(&[(CellType::Pyramid, vec![0, 1, 3, 2, 8])]);
        assert_eq!(faces.len(), 2 + 4);
        let (v, outward) = enclosed(&points, &faces, [0.5, 0.5, 0.3]);
        assert!(outward && (v - 2.0 / 3.0).abs() < 1e-9, "volume {v}, outward {outward}");
    }
}
