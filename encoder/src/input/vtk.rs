//! VTK frames in, through the `vtkio` crate: legacy `.vtk` (ascii or big-endian binary) and XML
//! `.vtu` (UnstructuredGrid) and `.vtp` (PolyData) files, inline, base64, appended or
//! zlib-compressed data.
//!
//! What is read: the points (any numeric type), and the cells that are surfaces or solids with a
//! surface — triangles, quads and pixels (two triangles each), polygons (fanned), triangle strips
//! and tetrahedra (their boundary: the faces that belong to exactly one tetrahedron). Vertices,
//! lines and other solid cells are not faces and are skipped. Colours come from point data named
//! `rgb`, `color(s)` or `colour(s)` (any case) of 3 components, uint8 or floats in [0, 1];
//! anything else leaves the frame without colours.
//!
//! `vtkio` trusts its input in places (slices and `unwrap`s on header values), so its parse runs
//! under [`std::panic::catch_unwind`] and a panic becomes a [`InputErrorKind::Malformed`] error;
//! every count and index it returns is checked here before use, never trusted.

use std::collections::HashMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use vtkio::model::{Attribute, CellType, DataSet, Piece, VertexNumbers};
use vtkio::{IOBuffer, Vtk};

use super::{fan, narrow, Frame, InputError, InputErrorKind, Result};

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
    let parsed = catch_unwind(AssertUnwindSafe(|| {
        if legacy {
            Vtk::parse_legacy_be(&bytes[..])
        } else {
            Vtk::parse_xml(&bytes[..])
        }
    }));
    let vtk = match parsed {
        Ok(Ok(vtk)) => vtk,
        Ok(Err(e)) => return Err(fail(InputErrorKind::Malformed(format!("not a valid VTK file: {}", one_line(&e.to_string()))))),
        Err(_) => return Err(fail(InputErrorKind::Malformed("not a valid VTK file (the VTK parser gave up on it)".into()))),
    };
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
    if points.len() % 3 != 0 {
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
/// starting at node `base`) to `out`; tetrahedra give their boundary triangles.
fn append_faces(numbers: &VertexNumbers, kinds: CellKinds<'_>, base: usize, nodes: usize, out: &mut Vec<[u32; 3]>) -> std::result::Result<(), InputErrorKind> {
    let mut tets = Vec::new();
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
            CellType::Tetra => {
                wants(4)?;
                tets.push([local[0], local[1], local[2], local[3]]);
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
    tet_boundary(&tets, out);
    Ok(())
}

/// Appends the faces of `tets` that belong to exactly one of them, wound outwards for a
/// positively oriented tetrahedron (VTK's order), in the order the tetrahedra list them.
fn tet_boundary(tets: &[[u32; 4]], out: &mut Vec<[u32; 3]>) {
    let mut seen: HashMap<[u32; 3], (u32, [u32; 3])> = HashMap::with_capacity(tets.len() * 4);
    let mut order = Vec::with_capacity(tets.len() * 4);
    for &[a, b, c, d] in tets {
        for face in [[a, c, b], [a, b, d], [a, d, c], [b, c, d]] {
            let mut key = face;
            key.sort_unstable();
            let entry = seen.entry(key).or_insert_with(|| {
                order.push(key);
                (0, face)
            });
            entry.0 += 1;
        }
    }
    out.extend(order.iter().filter_map(|k| seen.get(k).filter(|(n, _)| *n == 1).map(|&(_, face)| face)));
}

/// The piece's colours, if it has point data named as colours that fits (see the module docs).
fn piece_colors(point_data: &[Attribute], nodes: usize) -> std::result::Result<Option<Vec<[u8; 3]>>, InputErrorKind> {
    for attribute in point_data {
        let Attribute::DataArray(array) = attribute else { continue };
        if !COLOR_NAMES.contains(&array.name.to_ascii_lowercase().as_str()) || array.elem.num_comp() != 3 {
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
