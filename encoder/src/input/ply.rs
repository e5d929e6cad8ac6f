//! Stanford `.ply` frames in, ascii or binary little-endian: the `vertex` element's x, y, z (any
//! numeric type), optional red, green, blue, and the `face` element's `vertex_indices` (or
//! `vertex_index`) lists, split into triangles by fan. Other elements and properties are skipped.
//!
//! Hand-written rather than with `ply-rs-bw`: that crate builds a map of named values for every
//! vertex and sizes buffers from header counts, while frames from SPH and FEM tools hold tens of
//! thousands of vertices each and the counts here must be checked against the file first.

use std::io::BufRead;
use std::path::Path;
use std::str::SplitAsciiWhitespace;

use super::{fan, narrow, Frame, InputError, InputErrorKind, Result};

/// A scalar type of the PLY header (both the old `uchar` and the sized `uint8` names).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    /// Bytes in binary files.
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_float(self) -> bool {
        matches!(self, Scalar::F32 | Scalar::F64)
    }

    /// Decodes a little-endian value of this type from exactly `size()` bytes.
    fn decode_le(self, b: &[u8]) -> f64 {
        match self {
            Scalar::I8 => f64::from(b[0] as i8),
            Scalar::U8 => f64::from(b[0]),
            Scalar::I16 => f64::from(i16::from_le_bytes([b[0], b[1]])),
            Scalar::U16 => f64::from(u16::from_le_bytes([b[0], b[1]])),
            Scalar::I32 => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Scalar::U32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Scalar::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Scalar::F64 => f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]),
        }
    }
}

/// A property of an element: one value, or a list of values preceded by its length.
#[derive(Debug)]
enum Property {
    Scalar { name: String, ty: Scalar },
    List { name: String, count: Scalar, item: Scalar },
}

impl Property {
    fn name(&self) -> &str {
        match self {
            Property::Scalar { name, .. } | Property::List { name, .. } => name,
        }
    }

    /// Fewest bytes one value of this property takes in the body: a lower bound that lets a
    /// declared element count be checked against the file before anything is sized from it.
    fn min_bytes(&self, binary: bool) -> u64 {
        match (self, binary) {
            // Ascii: at least one character per value.
            (_, false) => 1,
            (Property::Scalar { ty, .. }, true) => ty.size() as u64,
            (Property::List { count, .. }, true) => count.size() as u64,
        }
    }
}

#[derive(Debug)]
struct Element {
    name: String,
    count: u64,
    properties: Vec<Property>,
}

/// Why a value could not be read from the body.
enum BodyError {
    End,
    BadNumber(String),
}

/// The data after `end_header`.
enum Body<'a> {
    Ascii(SplitAsciiWhitespace<'a>),
    Binary { bytes: &'a [u8], at: usize },
}

impl Body<'_> {
    fn next(&mut self, ty: Scalar) -> std::result::Result<f64, BodyError> {
        match self {
            Body::Ascii(tokens) => {
                let t = tokens.next().ok_or(BodyError::End)?;
                t.parse().map_err(|_| BodyError::BadNumber(t.to_string()))
            }
            Body::Binary { bytes, at } => {
                let b = bytes.get(*at..*at + ty.size()).ok_or(BodyError::End)?;
                *at += ty.size();
                Ok(ty.decode_le(b))
            }
        }
    }

    fn remaining(&self) -> u64 {
        match self {
            Body::Ascii(tokens) => tokens.clone().map(|t| t.len() as u64 + 1).sum(),
            Body::Binary { bytes, at } => (bytes.len() - *at) as u64,
        }
    }
}

/// Most header bytes [`vertex_count`] reads before it gives up on finding `end_header`.
const MAX_HEADER_BYTES: u64 = 1 << 20;

/// The `vertex` element's count, from the header alone (the checks of [`read`]'s header).
pub(super) fn vertex_count(text: impl BufRead) -> std::result::Result<usize, InputErrorKind> {
    let mut header = Vec::new();
    let mut text = text.take(MAX_HEADER_BYTES);
    loop {
        let start = header.len();
        if text.read_until(b'\n', &mut header)? == 0 || header[start..].trim_ascii() == b"end_header" {
            break;
        }
    }
    let (elements, _, _) = parse_header(&header)?;
    let vertex = elements.iter().find(|e| e.name == "vertex");
    let count = vertex.ok_or_else(|| InputErrorKind::Malformed("the header has no vertex element".into()))?.count;
    usize::try_from(count).map_err(|_| InputErrorKind::Malformed(format!("vertex count {count} is too large")))
}

/// Reads one frame from `path`.
pub(super) fn read(path: &Path) -> Result<Frame> {
    let bytes = super::read_all(path)?;
    let malformed = |m: String| InputError::new(path, InputErrorKind::Malformed(m));
    let (elements, binary, body_start) =
        parse_header(&bytes).map_err(|e| InputError::new(path, e))?;
    let mut body = if binary {
        Body::Binary { bytes: &bytes[body_start..], at: 0 }
    } else {
        let text = std::str::from_utf8(&bytes[body_start..])
            .map_err(|_| malformed("ascii body is not text".into()))?;
        Body::Ascii(text.split_ascii_whitespace())
    };
    let mut frame =
        Frame { positions: Vec::new(), faces: None, colors: None, narrowing_error: 0.0 };
    for element in &elements {
        let min_bytes: u64 = element.properties.iter().map(|p| p.min_bytes(binary)).sum();
        let available = body.remaining();
        if element.count.saturating_mul(min_bytes) > available {
            let message = format!(
                "element {} declares {} items of at least {min_bytes} bytes, {available} bytes remain",
                element.name, element.count
            );
            return Err(InputError::new(path, InputErrorKind::Truncated(message)));
        }
        // Checked above: count * min_bytes <= file size, so it fits usize and bounds the sizes.
        let count = element.count as usize;
        match element.name.as_str() {
            "vertex" => read_vertices(element, count, &mut body, &mut frame),
            "face" => read_faces(element, count, &mut body, &mut frame),
            _ => (0..count).try_for_each(|i| read_item(element, i, &mut body, |_, _| Ok(()))),
        }
        .map_err(|e| InputError::new(path, e))?;
    }
    let trailing = body.remaining();
    if trailing > 0 {
        return Err(InputError::new(path, InputErrorKind::TrailingBytes(trailing)));
    }
    Ok(frame)
}

/// Reads the `vertex` element: positions, and colours when red, green and blue are all there.
fn read_vertices(
    element: &Element,
    count: usize,
    body: &mut Body,
    frame: &mut Frame,
) -> std::result::Result<(), InputErrorKind> {
    let find = |name: &str| {
        element
            .properties
            .iter()
            .position(|p| matches!(p, Property::Scalar { name: n, .. } if n == name))
    };
    let (Some(x), Some(y), Some(z)) = (find("x"), find("y"), find("z")) else {
        return Err(InputErrorKind::Malformed("vertex element has no x, y, z properties".into()));
    };
    let rgb = match (find("red"), find("green"), find("blue")) {
        (Some(r), Some(g), Some(b)) => Some([r, g, b]),
        _ => None,
    };
    let mut xyz = [0.0; 3];
    let mut color = [0u8; 3];
    frame.positions.reserve_exact(count * 3);
    let mut colors = Vec::with_capacity(if rgb.is_some() { count } else { 0 });
    for i in 0..count {
        read_item(element, i, body, |p, v| {
            if let Some(a) = [x, y, z].iter().position(|&k| k == p) {
                xyz[a] = v;
            }
            if let Some(c) = rgb.and_then(|rgb| rgb.iter().position(|&k| k == p)) {
                color[c] = to_u8(v, &element.properties[p]);
            }
            Ok(())
        })?;
        for v in xyz {
            frame.positions.push(narrow(v, &mut frame.narrowing_error));
        }
        colors.push(color);
    }
    frame.colors = rgb.map(|_| colors);
    Ok(())
}

/// A colour value: integer types as 0..255, floating-point ones as 0..1.
fn to_u8(v: f64, property: &Property) -> u8 {
    let float = matches!(property, Property::Scalar { ty, .. } if ty.is_float());
    (if float { v * 255.0 } else { v }).round().clamp(0.0, 255.0) as u8
}

/// Reads the `face` element's index lists as triangles (none when it has no index list).
fn read_faces(
    element: &Element,
    count: usize,
    body: &mut Body,
    frame: &mut Frame,
) -> std::result::Result<(), InputErrorKind> {
    let Some(list) = element.properties.iter().position(|p| {
        matches!(p, Property::List { name, .. } if name == "vertex_indices" || name == "vertex_index")
    }) else {
        return (0..count).try_for_each(|i| read_item(element, i, body, |_, _| Ok(())));
    };
    let mut faces = Vec::with_capacity(count);
    let mut corners = Vec::new();
    for i in 0..count {
        corners.clear();
        read_item(element, i, body, |p, v| {
            if p == list {
                let index = (v.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&v))
                    .then_some(v as u32);
                corners.push(index.ok_or_else(|| {
                    InputErrorKind::Malformed(format!(
                        "face {i} has index {v}, which is not a node index"
                    ))
                })?);
            }
            Ok(())
        })?;
        fan(&corners, &mut faces);
    }
    frame.faces = (!faces.is_empty()).then_some(faces);
    Ok(())
}

/// Reads item `i` of `element`, calling `value(property index, value)` for each scalar and each
/// list entry.
fn read_item(
    element: &Element,
    i: usize,
    body: &mut Body,
    mut value: impl FnMut(usize, f64) -> std::result::Result<(), InputErrorKind>,
) -> std::result::Result<(), InputErrorKind> {
    let at = |e: BodyError| match e {
        BodyError::End => {
            InputErrorKind::Truncated(format!("file ends inside {} {i}", element.name))
        }
        BodyError::BadNumber(t) => {
            InputErrorKind::Malformed(format!("{} {i}: bad number {t:?}", element.name))
        }
    };
    for (p, property) in element.properties.iter().enumerate() {
        match *property {
            Property::Scalar { ty, .. } => value(p, body.next(ty).map_err(at)?)?,
            Property::List { count, item, .. } => {
                let n = body.next(count).map_err(at)?;
                if n.fract() != 0.0 || n < 0.0 {
                    return Err(InputErrorKind::Malformed(format!(
                        "{} {i}: bad list length {n}",
                        element.name
                    )));
                }
                // Each entry is read before the next, so a huge length fails at the file's end.
                for _ in 0..n as u64 {
                    value(p, body.next(item).map_err(at)?)?;
                }
            }
        }
    }
    Ok(())
}

/// Parses the header: the elements, whether the body is binary, and where the body starts.
fn parse_header(bytes: &[u8]) -> std::result::Result<(Vec<Element>, bool, usize), InputErrorKind> {
    let malformed = |m: &str| InputErrorKind::Malformed(m.to_string());
    let mut elements: Vec<Element> = Vec::new();
    let mut binary = None;
    let mut at = 0;
    let mut line_number = 0;
    loop {
        let Some(len) = bytes[at..].iter().position(|&c| c == b'\n') else {
            return Err(InputErrorKind::Truncated("header has no end_header line".into()));
        };
        let line = String::from_utf8_lossy(&bytes[at..at + len]);
        at += len + 1;
        line_number += 1;
        let words: Vec<&str> = line.split_ascii_whitespace().collect();
        if line_number == 1 {
            if words != ["ply"] {
                return Err(malformed("not a .ply file (no 'ply' line)"));
            }
            continue;
        }
        let bad_line = || {
            InputErrorKind::Malformed(format!("header line {line_number}: {:?}", line.trim_end()))
        };
        match words[..] {
            ["end_header"] => break,
            ["comment" | "obj_info", ..] | [] => {}
            ["format", format, _version] => {
                binary = Some(match format {
                    "ascii" => false,
                    "binary_little_endian" => true,
                    _ => return Err(InputErrorKind::Unsupported(format!("ply format {format}"))),
                })
            }
            ["element", name, count] => {
                let count = count.parse().map_err(|_| bad_line())?;
                // A second `vertex` element would add nodes, or frames would disagree on them.
                if elements.iter().any(|e| e.name == *name) {
                    return Err(bad_line());
                }
                elements.push(Element { name: name.to_string(), count, properties: Vec::new() });
            }
            ["property", ..] => {
                let element = elements.last_mut().ok_or_else(bad_line)?;
                let property = match words[1..] {
                    ["list", count, item, name] => {
                        let (Some(count), Some(item)) = (Scalar::parse(count), Scalar::parse(item))
                        else {
                            return Err(bad_line());
                        };
                        // A float length is not a length.
                        if count.is_float() {
                            return Err(bad_line());
                        }
                        Property::List { name: name.to_string(), count, item }
                    }
                    [ty, name] => Property::Scalar {
                        name: name.to_string(),
                        ty: Scalar::parse(ty).ok_or_else(bad_line)?,
                    },
                    _ => return Err(bad_line()),
                };
                if element.properties.iter().any(|p| p.name() == property.name()) {
                    return Err(bad_line());
                }
                element.properties.push(property);
            }
            _ => return Err(bad_line()),
        }
    }
    let binary = binary.ok_or_else(|| malformed("header has no format line"))?;
    // With no properties an item takes no bytes, so its count could not be checked.
    if let Some(e) = elements.iter().find(|e| e.properties.is_empty() && e.count > 0) {
        return Err(InputErrorKind::Malformed(format!("element {} has no properties", e.name)));
    }
    Ok((elements, binary, at))
}

#[cfg(test)]
mod tests {
    use super::super::tests::{assert_err, temp_dir};
    use super::super::{load, InputOptions};
    use super::*;

    /// A binary PLY with double x, y, z, uchar colours, an ignored extra property, a quad and
    /// a triangle, and an extra element after the faces.
    fn binary_ply() -> Vec<u8> {
        let mut out = b"ply\r\nformat binary_little_endian 1.0\r\ncomment from a test\r\n\
            element vertex 4\r\nproperty double x\r\nproperty double y\r\nproperty double z\r\n\
            property float density\r\nproperty uchar red\r\nproperty uchar green\r\nproperty uchar blue\r\n\
            element face 2\r\nproperty uchar flags\r\nproperty list uchar uint vertex_index\r\n\
            element edge 1\r\nproperty int vertex1\r\nproperty int vertex2\r\nend_header\r\n"
            .to_vec();
        for i in 0..4u8 {
            for v in [f64::from(i), 0.1, -2.0] {
                out.extend(v.to_le_bytes());
            }
            out.extend(1.5f32.to_le_bytes());
            out.extend([i, 10 * i, 255]);
        }
        out.extend([7, 4]);
        for v in [0u32, 1, 2, 3] {
            out.extend(v.to_le_bytes());
        }
        out.extend([7, 3]);
        for v in [3u32, 2, 1] {
            out.extend(v.to_le_bytes());
        }
        out.extend(0i32.to_le_bytes());
        out.extend(1i32.to_le_bytes());
        out
    }

    #[test]
    fn binary_frame_with_doubles_colours_and_quads() {
        let dir = temp_dir("ply-binary");
        let path = dir.join("f.ply");
        std::fs::write(&path, binary_ply()).unwrap();
        let frame = read(&path).unwrap();
        assert_eq!(&frame.positions[9..12], &[3.0, 0.1, -2.0]);
        assert_eq!(frame.narrowing_error, (0.1 - f64::from(0.1f32)).abs());
        assert_eq!(
            frame.colors.as_deref(),
            Some(&[[0, 0, 255], [1, 10, 255], [2, 20, 255], [3, 30, 255]][..])
        );
        assert_eq!(frame.faces, Some(vec![[0, 1, 2], [0, 2, 3], [3, 2, 1]]));
    }

    #[test]
    fn ascii_frame_with_float_colours_and_no_faces() {
        let dir = temp_dir("ply-ascii");
        let path = dir.join("f.ply");
        let text = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
                    property float z\nproperty float red\nproperty float green\nproperty float blue\n\
                    end_header\n1 2 3 1 0.5 0\n4 5 6\n0 0 1\n";
        std::fs::write(&path, text).unwrap();
        let frame = read(&path).unwrap();
        assert_eq!(frame.positions, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(frame.colors, Some(vec![[255, 128, 0], [0, 0, 255]]));
        assert_eq!(frame.faces, None);
    }

    #[test]
    fn every_prefix_of_a_binary_frame_is_an_error() {
        let dir = temp_dir("ply-prefix");
        let path = dir.join("f.ply");
        let full = binary_ply();
        for len in 0..full.len() {
            std::fs::write(&path, &full[..len]).unwrap();
            assert!(read(&path).is_err(), "prefix of {len} bytes read");
        }
        std::fs::write(&path, [&full[..], &[0]].concat()).unwrap();
        assert_err(read(&path), &["f.ply", "1 trailing bytes"]);
    }

    #[test]
    fn huge_vertex_count_is_truncated_not_allocated() {
        let dir = temp_dir("ply-huge");
        let path = dir.join("f.ply");
        let head = "ply\nformat binary_little_endian 1.0\nelement vertex 18446744073709551615\n\
                    property float x\nproperty float y\nproperty float z\nend_header\n";
        std::fs::write(&path, [head.as_bytes(), &[0; 12]].concat()).unwrap();
        assert_err(
            read(&path),
            &["f.ply", "truncated", "element vertex declares 18446744073709551615 items"],
        );
    }

    #[test]
    fn huge_list_length_is_truncated() {
        let dir = temp_dir("ply-huge-list");
        let path = dir.join("f.ply");
        let head = "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
                    property float z\nelement face 1\nproperty list uint int vertex_indices\nend_header\n";
        let mut bytes = head.as_bytes().to_vec();
        bytes.extend([0; 12]);
        bytes.extend(u32::MAX.to_le_bytes());
        std::fs::write(&path, bytes).unwrap();
        assert_err(read(&path), &["f.ply", "truncated", "inside face 0"]);
    }

    #[test]
    fn bad_headers_and_values_are_named() {
        let dir = temp_dir("ply-bad");
        let path = dir.join("bad.ply");
        let cases: [(&str, &str); 8] = [
            ("plx\nformat ascii 1.0\nend_header\n", "not a .ply file"),
            ("ply\nformat binary_big_endian 1.0\nend_header\n", "unsupported: ply format binary_big_endian"),
            ("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n", "no end_header"),
            ("ply\nelement vertex 1\nproperty float x\nend_header\n1\n", "no format line"),
            ("ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n1\n", "header line 4"),
            ("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n", "no x, y, z"),
            ("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 b 2\n", "vertex 0: bad number \"b\""),
            ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
              element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n0 0 0\n0 0 0\n3 0 -1 2\n", "face 0 has index -1"),
        ];
        for (text, message) in cases {
            std::fs::write(&path, text).unwrap();
            assert_err(load(&path, &InputOptions::default()), &["bad.ply", message]);
        }
        std::fs::write(&path, "").unwrap();
        assert_err(load(&path, &InputOptions::default()), &["bad.ply", "empty file"]);
    }
}
