//! NumPy `.npy` arrays in: positions `[frames, nodes, 3]` (float32 or float64), faces `[F, 3]`
//! (int32 or int64) and colours `[nodes, 3]` (uint8); and the header writer for `.npy` out.
//!
//! The header is parsed here rather than with the `npyz` crate: crb needs three keys of a flat
//! dict, and `npyz` multiplies the shape without overflow checks (a hostile header panics debug
//! builds) and brings a PEG parser for Python literals with it. Format: NumPy's NEP 1 ("a simple
//! file format for NumPy arrays"), versions 1.0 to 3.0.

use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use super::{malformed, narrow, unsupported, InputError, InputErrorKind, Result};
use crate::mapped::MappedFloats;
use crate::scene::{Positions, Scene};

/// Every `.npy` file starts with these 6 bytes.
pub(crate) const MAGIC: &[u8; 6] = b"\x93NUMPY";
/// Magic, version (2 bytes) and header length: a u16 in version 1, a u32 in versions 2 and 3.
const PREAMBLE_V1_BYTES: usize = 10;
const PREAMBLE_V2_BYTES: usize = 12;
/// Header text is padded so the data starts on this boundary (NEP 1, "format specification").
const DATA_ALIGN_BYTES: usize = 64;
/// Elements converted per read, so a big array is never held twice in memory.
const CHUNK_ELEMENTS: usize = 1 << 16;

/// An element type from a header's `descr`, such as `<f4`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Dtype {
    /// NumPy kind character: `f` float, `i` signed, `u` unsigned integer, and others.
    kind: u8,
    /// Bytes per element.
    size: usize,
    big_endian: bool,
}

/// An opened array: its header, checked against the file size, and a reader at its data.
struct Array {
    dtype: Dtype,
    /// The descr as written, for messages.
    descr: String,
    shape: Vec<u64>,
    reader: BufReader<std::fs::File>,
    /// Product of `shape`, checked: it fits the file.
    elements: usize,
    /// Byte offset of the data in the file.
    data_start: u64,
}

/// Reads float32 or float64 `[frames, nodes, 3]` positions into `scene`, narrowing float64.
/// Little-endian float32, the common case and the one that can be large, is mapped and read
/// in place rather than copied ([`Positions::Mapped`]).
pub(super) fn read_positions(path: &Path, scene: &mut Scene) -> Result<()> {
    let (mut array, frames, nodes) = open_positions(path)?;
    // Both fit usize: their product with 3 is `elements`.
    (scene.frames, scene.nodes) = (frames as usize, nodes as usize);
    if array.dtype == (Dtype { kind: b'f', size: 4, big_endian: false }) {
        if let Some(mapped) = MappedFloats::map(array.reader.get_ref(), array.data_start, array.elements) {
            scene.positions = Positions::Mapped(mapped);
            return Ok(());
        }
    }
    let mut positions = Vec::with_capacity(array.elements);
    let mut error = 0.0f64;
    match (array.dtype.kind, array.dtype.size) {
        (b'f', 4) => array.for_each(path, |b| positions.push(f32::from_bits(b as u32)))?,
        (b'f', 8) => {
            // Kept as given too: verification measures against the float64 original.
            let mut given = Vec::with_capacity(array.elements);
            array.for_each(path, |b| {
                given.push(f64::from_bits(b));
                positions.push(narrow(f64::from_bits(b), &mut error));
            })?;
            scene.positions_f64 = Some(given);
        }
        _ => unreachable!("open_positions checked the dtype"),
    }
    scene.positions = positions.into();
    scene.narrowing_error = error;
    Ok(())
}

/// Frames and nodes of the positions at `path`, from its header alone (checked against the
/// file size, so the data is all there).
pub(super) fn positions_shape(path: &Path) -> Result<(usize, usize)> {
    open_positions(path).map(|(_, frames, nodes)| (frames as usize, nodes as usize))
}

/// Opens a float32 or float64 `[frames, nodes, 3]` array.
fn open_positions(path: &Path) -> Result<(Array, u64, u64)> {
    let array = open(path)?;
    let [frames, nodes, 3] = array.shape[..] else {
        return Err(unsupported(path, format!("shape {:?}, expected [frames, nodes, 3]", array.shape)));
    };
    if !matches!((array.dtype.kind, array.dtype.size), (b'f', 4 | 8)) {
        return Err(unsupported(path, format!("dtype {} for positions, expected float32 or float64", array.descr)));
    }
    Ok((array, frames, nodes))
}

/// Reads int32 or int64 `[F, 3]` triangles (unsigned also taken); indices must fit u32.
pub(super) fn read_faces(path: &Path) -> Result<Vec<[u32; 3]>> {
    let mut array = open(path)?;
    if !matches!(array.shape[..], [_, 3]) {
        return Err(unsupported(
            path,
            format!("shape {:?} for faces, expected [F, 3]", array.shape),
        ));
    }
    let signed = match (array.dtype.kind, array.dtype.size) {
        (b'i', 4 | 8) => true,
        (b'u', 4 | 8) => false,
        _ => {
            return Err(unsupported(
                path,
                format!("dtype {} for faces, expected int32 or int64", array.descr),
            ))
        }
    };
    // Sign-extend the raw bits so a negative index shows as itself in the message.
    let bits = array.dtype.size * 8;
    let mut corners = Vec::with_capacity(array.elements);
    let mut bad = None;
    array.for_each(path, |b| {
        let v = if signed { ((b << (64 - bits)) as i64 >> (64 - bits)) as i128 } else { b as i128 };
        match u32::try_from(v) {
            Ok(v) => corners.push(v),
            Err(_) => {
                bad.get_or_insert((corners.len(), v));
                corners.push(0);
            }
        }
    })?;
    if let Some((i, v)) = bad {
        let message = format!("face {} has index {v}, which is not a node index", i / 3);
        return Err(InputError::new(path, InputErrorKind::Malformed(message)));
    }
    Ok(corners.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// Reads uint8 `[nodes, 3]` RGB colours.
pub(super) fn read_colors(path: &Path) -> Result<Vec<[u8; 3]>> {
    let mut array = open(path)?;
    if !matches!(array.shape[..], [_, 3]) {
        return Err(unsupported(
            path,
            format!("shape {:?} for colours, expected [nodes, 3]", array.shape),
        ));
    }
    if (array.dtype.kind, array.dtype.size) != (b'u', 1) {
        return Err(unsupported(
            path,
            format!("dtype {} for colours, expected uint8", array.descr),
        ));
    }
    let mut bytes = Vec::with_capacity(array.elements);
    array.for_each(path, |b| bytes.push(b as u8))?;
    Ok(bytes.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// The header of a C-order `.npy` of `descr` elements (e.g. `<f4`) and `shape`, padded so the
/// data that follows is aligned. Version 1.0: the few dimensions crb writes keep the text far
/// below its 64 KiB limit.
pub(crate) fn header(descr: &str, shape: &[usize]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
    let trailing_comma = if shape.len() == 1 { "," } else { "" };
    let dict = format!(
        "{{'descr': '{descr}', 'fortran_order': False, 'shape': ({}{trailing_comma}), }}",
        dims.join(", ")
    );
    // Text is the dict, space padding, then '\n', ending the header on the alignment boundary.
    let total = (PREAMBLE_V1_BYTES + dict.len() + 1).next_multiple_of(DATA_ALIGN_BYTES);
    let text_len = (total - PREAMBLE_V1_BYTES) as u16;
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&text_len.to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out.resize(total - 1, b' ');
    out.push(b'\n');
    out
}

/// Opens `path`, parses its header and checks that the data it declares is exactly what
/// follows it in the file.
fn open(path: &Path) -> Result<Array> {
    let (file, file_len) = super::open(path)?;
    let io_error = |e: std::io::Error| InputError::new(path, e.into());
    let mut reader = BufReader::new(file);
    let mut preamble = [0u8; PREAMBLE_V2_BYTES];
    let got = read_up_to(&mut reader, &mut preamble).map_err(io_error)?;
    if got < MAGIC.len() || &preamble[..MAGIC.len()] != MAGIC {
        return Err(malformed(path, "not an .npy file (bad magic)"));
    }
    let (preamble_len, text_len) = match preamble[6] {
        1 if got >= PREAMBLE_V1_BYTES => {
            (PREAMBLE_V1_BYTES, usize::from(u16::from_le_bytes([preamble[8], preamble[9]])))
        }
        2 | 3 if got >= PREAMBLE_V2_BYTES => {
            let len = u32::from_le_bytes([preamble[8], preamble[9], preamble[10], preamble[11]]);
            (PREAMBLE_V2_BYTES, len as usize)
        }
        1..=3 => {
            return Err(InputError::new(
                path,
                InputErrorKind::Truncated("inside the header".into()),
            ))
        }
        v => return Err(unsupported(path, format!(".npy version {v}.{}", preamble[7]))),
    };
    let data_start = (preamble_len + text_len) as u64;
    if data_start > file_len {
        let message = format!(
            "header declares {text_len} bytes of header text, the file has {file_len} bytes in all"
        );
        return Err(InputError::new(path, InputErrorKind::Truncated(message)));
    }
    let mut text = vec![0u8; text_len];
    reader.seek(SeekFrom::Start(preamble_len as u64)).map_err(io_error)?;
    reader.read_exact(&mut text).map_err(io_error)?;
    // Version 3 allows UTF-8 here; the keys crb reads are ASCII, so lossy decoding is enough.
    let text = String::from_utf8_lossy(&text);
    let (descr, fortran_order, shape) =
        parse_dict(&text).map_err(|m| malformed(path, format!("bad header: {m}")))?;
    if fortran_order {
        return Err(unsupported(
            path,
            "fortran-order array (save it in C order, e.g. numpy.ascontiguousarray)",
        ));
    }
    let dtype = parse_descr(&descr).ok_or_else(|| unsupported(path, format!("dtype {descr}")))?;
    // Checked: a hostile shape may overflow, and it must fit the file before anything is sized
    // from it. elements * size <= file_len also bounds every allocation by the file size.
    let elements = shape.iter().try_fold(1u64, |n, &d| n.checked_mul(d));
    let data_len = elements.and_then(|n| n.checked_mul(dtype.size as u64));
    let available = file_len - data_start;
    match data_len {
        Some(n) if n == available => {}
        Some(n) if n < available => {
            return Err(InputError::new(path, InputErrorKind::TrailingBytes(available - n)))
        }
        _ => {
            let declared = data_len.map_or_else(|| "more than 2^64".to_string(), |n| n.to_string());
            let message = format!("shape {shape:?} of {descr} needs {declared} bytes of data, the file has {available}");
            return Err(InputError::new(path, InputErrorKind::Truncated(message)));
        }
    }
    let elements = (available / dtype.size as u64) as usize;
    Ok(Array { dtype, descr, shape, reader, elements, data_start })
}

impl Array {
    /// Calls `f` on each element's raw bits, in file order, zero-extended to 64 bits.
    fn for_each(&mut self, path: &Path, mut f: impl FnMut(u64)) -> Result<()> {
        let size = self.dtype.size;
        let mut buf = vec![0u8; CHUNK_ELEMENTS.min(self.elements) * size];
        let mut left = self.elements;
        while left > 0 {
            let n = left.min(CHUNK_ELEMENTS);
            let chunk = &mut buf[..n * size];
            self.reader.read_exact(chunk).map_err(|e| InputError::new(path, e.into()))?;
            for e in chunk.chunks_exact(size) {
                let mut bits = [0u8; 8];
                if self.dtype.big_endian {
                    bits[8 - size..].copy_from_slice(e);
                    f(u64::from_be_bytes(bits));
                } else {
                    bits[..size].copy_from_slice(e);
                    f(u64::from_le_bytes(bits));
                }
            }
            left -= n;
        }
        Ok(())
    }
}

/// Reads until `buf` is full or the reader ends; returns the bytes read.
fn read_up_to(reader: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match reader.read(&mut buf[got..])? {
            0 => break,
            n => got += n,
        }
    }
    Ok(got)
}

/// Parses `<f4`-style descrs of at most 8-byte numbers; `None` for anything else (structured
/// dtypes never get here: their descr is a list, which [`parse_dict`] rejects).
fn parse_descr(descr: &str) -> Option<Dtype> {
    let bytes = descr.as_bytes();
    let (&order, rest) = bytes.split_first()?;
    let (&kind, size) = rest.split_first()?;
    let size: usize = std::str::from_utf8(size).ok()?.parse().ok()?;
    let big_endian = match order {
        b'<' => false,
        b'>' => true,
        b'|' if size == 1 => false,
        _ => return None,
    };
    (matches!(kind, b'f' | b'i' | b'u') && matches!(size, 1 | 2 | 4 | 8)).then_some(Dtype {
        kind,
        size,
        big_endian,
    })
}

/// Parses the header dict, e.g. `{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }`,
/// into (descr, fortran_order, shape). Only strings, booleans and tuples of integers are
/// understood, which is all NumPy writes for plain arrays.
fn parse_dict(text: &str) -> std::result::Result<(String, bool, Vec<u64>), String> {
    let mut p = Parser { s: text.trim_end().as_bytes(), at: 0 };
    let (mut descr, mut fortran, mut shape) = (None, None, None);
    p.expect(b'{')?;
    while !p.eat(b'}') {
        let key = p.string()?;
        p.expect(b':')?;
        match key.as_str() {
            "descr" => {
                descr =
                    Some(p.string().map_err(|_| "descr is not a plain type string".to_string())?)
            }
            "fortran_order" => fortran = Some(p.boolean()?),
            "shape" => shape = Some(p.tuple()?),
            other => return Err(format!("unknown key '{other}'")),
        }
        if !p.eat(b',') {
            p.expect(b'}')?;
            break;
        }
    }
    if p.at != p.s.len() {
        return Err("text after the dict".into());
    }
    match (descr, fortran, shape) {
        (Some(d), Some(f), Some(s)) => Ok((d, f, s)),
        _ => Err("missing one of 'descr', 'fortran_order', 'shape'".into()),
    }
}

/// A cursor over header text; every method skips leading whitespace.
struct Parser<'a> {
    s: &'a [u8],
    at: usize,
}

impl Parser<'_> {
    fn peek(&mut self) -> Option<u8> {
        while self.s.get(self.at).is_some_and(u8::is_ascii_whitespace) {
            self.at += 1;
        }
        self.s.get(self.at).copied()
    }

    fn eat(&mut self, c: u8) -> bool {
        let hit = self.peek() == Some(c);
        self.at += usize::from(hit);
        hit
    }

    fn expect(&mut self, c: u8) -> std::result::Result<(), String> {
        if self.eat(c) {
            Ok(())
        } else {
            Err(format!("expected '{}' at byte {}", c as char, self.at))
        }
    }

    fn string(&mut self) -> std::result::Result<String, String> {
        let quote = self
            .peek()
            .filter(|&c| c == b'\'' || c == b'"')
            .ok_or(format!("expected a string at byte {}", self.at))?;
        let start = self.at + 1;
        let len = self.s[start..].iter().position(|&c| c == quote).ok_or("unterminated string")?;
        self.at = start + len + 1;
        Ok(String::from_utf8_lossy(&self.s[start..start + len]).into_owned())
    }

    fn boolean(&mut self) -> std::result::Result<bool, String> {
        self.peek();
        for (word, value) in [(&b"True"[..], true), (b"False", false)] {
            if self.s[self.at..].starts_with(word) {
                self.at += word.len();
                return Ok(value);
            }
        }
        Err(format!("expected True or False at byte {}", self.at))
    }

    fn tuple(&mut self) -> std::result::Result<Vec<u64>, String> {
        self.expect(b'(')?;
        let mut dims = Vec::new();
        while !self.eat(b')') {
            self.peek();
            let digits = self.s[self.at..].iter().take_while(|c| c.is_ascii_digit()).count();
            let text = std::str::from_utf8(&self.s[self.at..self.at + digits]).unwrap_or_default();
            let dim =
                text.parse().map_err(|_| format!("expected a dimension at byte {}", self.at))?;
            self.at += digits;
            // Python 2 NumPy wrote long integers as `3L`.
            self.at += usize::from(self.s.get(self.at) == Some(&b'L'));
            dims.push(dim);
            if !self.eat(b',') {
                self.expect(b')')?;
                break;
            }
        }
        Ok(dims)
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{assert_err, temp_dir};
    use super::super::{load, InputOptions};
    use super::*;

    /// An `.npy` of `descr` and `shape` holding `data` (already encoded).
    fn npy(descr: &str, shape: &[usize], data: &[u8]) -> Vec<u8> {
        let mut out = header(descr, shape);
        out.extend_from_slice(data);
        out
    }

    fn f32_bytes(v: &[f32]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    #[test]
    fn header_is_aligned_and_parses_back() {
        for shape in [&[5usize][..], &[2, 3], &[381, 7319, 3]] {
            let h = header("<f4", shape);
            assert_eq!(h.len() % DATA_ALIGN_BYTES, 0);
            assert_eq!(h.last(), Some(&b'\n'));
            let (d, f, s) =
                parse_dict(std::str::from_utf8(&h[PREAMBLE_V1_BYTES..]).unwrap()).unwrap();
            assert_eq!((d.as_str(), f), ("<f4", false));
            assert_eq!(s, shape.iter().map(|&d| d as u64).collect::<Vec<_>>());
        }
    }

    #[test]
    fn dict_parser_takes_numpy_variants() {
        let (d, f, s) =
            parse_dict("{\"shape\": (2L, 3L), \"fortran_order\": True, \"descr\": \">f8\"}  \n")
                .unwrap();
        assert_eq!((d.as_str(), f, s), (">f8", true, vec![2, 3]));
        assert!(parse_dict("{'descr': [('x', '<f4')], 'fortran_order': False, 'shape': (2,), }")
            .is_err());
        assert!(parse_dict("{'descr': '<f4', 'shape': (2,), }").is_err());
    }

    #[test]
    fn float32_positions_with_faces_and_colors_beside() {
        let dir = temp_dir("npy-f32");
        let pos: Vec<f32> = (0..2 * 3 * 3).map(|i| i as f32 * 0.5).collect();
        std::fs::write(dir.join("positions.npy"), npy("<f4", &[2, 3, 3], &f32_bytes(&pos)))
            .unwrap();
        let faces: Vec<u8> = [0i32, 1, 2].iter().flat_map(|x| x.to_le_bytes()).collect();
        std::fs::write(dir.join("faces.npy"), npy("<i4", &[1, 3], &faces)).unwrap();
        std::fs::write(dir.join("colors.npy"), npy("|u1", &[3, 3], &[1, 2, 3, 4, 5, 6, 7, 8, 9]))
            .unwrap();
        let scene = load(&dir.join("positions.npy"), &InputOptions::default()).unwrap();
        assert_eq!((scene.frames, scene.nodes, scene.narrowing_error), (2, 3, 0.0));
        assert_eq!(scene.positions, pos);
        assert!(scene.positions.is_mapped(), "little-endian float32 is read in place");
        assert_eq!(scene.faces, Some(vec![[0, 1, 2]]));
        assert_eq!(scene.colors, Some(vec![[1, 2, 3], [4, 5, 6], [7, 8, 9]]));
    }

    #[test]
    fn mapped_positions_encode_as_positions_in_memory_do() {
        let scene = crate::procedural::demo_scene().subset(0..12, &(0..300).collect::<Vec<_>>());
        let path = temp_dir("npy-mapped").join("p.npy");
        std::fs::write(&path, npy("<f4", &[12, 300, 3], &f32_bytes(&scene.positions))).unwrap();
        let mapped = load(&path, &InputOptions::default()).unwrap();
        assert!(mapped.positions.is_mapped() && !scene.positions.is_mapped());
        let opts = crate::EncodeOptions { eps: 0.01, backend: crate::BackendChoice::Cpu, ..Default::default() };
        let in_memory = Scene { faces: None, colors: None, ..scene.clone() };
        assert_eq!(crate::encode(&mapped, &opts).unwrap().bytes, crate::encode(&in_memory, &opts).unwrap().bytes);
        // Writing to mapped positions copies them into memory first; the file is untouched.
        let mut written = load(&path, &InputOptions::default()).unwrap();
        written.positions[0] += 1.0;
        assert!(!written.positions.is_mapped());
        assert_eq!((written.positions[0], mapped.positions[0]), (scene.positions[0] + 1.0, scene.positions[0]));
    }

    #[test]
    fn float64_positions_are_narrowed_and_error_recorded() {
        let dir = temp_dir("npy-f64");
        let pos = [0.1f64, 1.0, 2.0, 1e-3, 5.0, 1.0 / 3.0];
        let data: Vec<u8> = pos.iter().flat_map(|x| x.to_le_bytes()).collect();
        let path = dir.join("p.npy");
        std::fs::write(&path, npy("<f8", &[1, 2, 3], &data)).unwrap();
        let scene = load(&path, &InputOptions::default()).unwrap();
        let expected = pos.iter().map(|&x| (x - f64::from(x as f32)).abs()).fold(0.0, f64::max);
        assert!(expected > 0.0);
        assert_eq!(scene.narrowing_error, expected);
        assert_eq!(scene.positions[0], 0.1f32);
    }

    #[test]
    fn big_endian_int64_faces_override_companion() {
        let dir = temp_dir("npy-be-faces");
        let path = dir.join("p.npy");
        std::fs::write(&path, npy("<f4", &[1, 3, 3], &f32_bytes(&[0.0; 9]))).unwrap();
        let faces: Vec<u8> = [2i64, 1, 0].iter().flat_map(|x| x.to_be_bytes()).collect();
        let mine = dir.join("mine.npy");
        std::fs::write(&mine, npy(">i8", &[1, 3], &faces)).unwrap();
        let opts = InputOptions { faces: Some(mine), ..Default::default() };
        assert_eq!(load(&path, &opts).unwrap().faces, Some(vec![[2, 1, 0]]));
    }

    #[test]
    fn explicit_topology_wins_over_companion_faces() {
        let dir = temp_dir("npy-topology");
        let path = dir.join("p.npy");
        std::fs::write(&path, npy("<f4", &[1, 3, 3], &f32_bytes(&[0.0; 9]))).unwrap();
        let faces: Vec<u8> = [0i32, 1, 2].iter().flat_map(|x| x.to_le_bytes()).collect();
        std::fs::write(dir.join("faces.npy"), npy("<i4", &[1, 3], &faces)).unwrap();
        std::fs::write(dir.join("mesh.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 3 2 1\n").unwrap();
        let opts = InputOptions { topology: Some(dir.join("mesh.obj")), ..Default::default() };
        assert_eq!(load(&path, &opts).unwrap().faces, Some(vec![[2, 1, 0]]));
    }

    #[test]
    fn negative_face_index_is_rejected() {
        let dir = temp_dir("npy-neg-face");
        let path = dir.join("p.npy");
        std::fs::write(&path, npy("<f4", &[1, 3, 3], &f32_bytes(&[0.0; 9]))).unwrap();
        let faces: Vec<u8> = [0i32, -1, 2].iter().flat_map(|x| x.to_le_bytes()).collect();
        std::fs::write(dir.join("faces.npy"), npy("<i4", &[1, 3], &faces)).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["faces.npy", "face 0 has index -1"]);
    }

    #[test]
    fn face_index_past_node_count_names_faces_file() {
        let dir = temp_dir("npy-face-range");
        let path = dir.join("p.npy");
        std::fs::write(&path, npy("<f4", &[1, 3, 3], &f32_bytes(&[0.0; 9]))).unwrap();
        let faces: Vec<u8> = [0i32, 1, 3].iter().flat_map(|x| x.to_le_bytes()).collect();
        std::fs::write(dir.join("faces.npy"), npy("<i4", &[1, 3], &faces)).unwrap();
        assert_err(
            load(&path, &InputOptions::default()),
            &["faces.npy", "face 0 refers to node 3"],
        );
    }

    #[test]
    fn colour_count_must_match_nodes() {
        let dir = temp_dir("npy-colors");
        let path = dir.join("p.npy");
        std::fs::write(&path, npy("<f4", &[1, 3, 3], &f32_bytes(&[0.0; 9]))).unwrap();
        std::fs::write(dir.join("colors.npy"), npy("|u1", &[2, 3], &[0; 6])).unwrap();
        assert_err(
            load(&path, &InputOptions::default()),
            &["colors.npy", "has 2 colours", "3 nodes"],
        );
    }

    #[test]
    fn wrong_dtype_shape_and_order_are_rejected() {
        let dir = temp_dir("npy-types");
        let path = dir.join("p.npy");
        std::fs::write(&path, npy("<i4", &[1, 1, 3], &[0; 12])).unwrap();
        assert_err(
            load(&path, &InputOptions::default()),
            &["p.npy", "dtype <i4", "float32 or float64"],
        );
        std::fs::write(&path, npy("<f4", &[2, 3], &[0; 24])).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["p.npy", "shape [2, 3]"]);
        let mut fortran = npy("<f4", &[1, 1, 3], &[0; 12]);
        let at = fortran.windows(5).position(|w| w == b"False").unwrap();
        fortran[at..at + 5].copy_from_slice(b"True ");
        std::fs::write(&path, fortran).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["p.npy", "fortran-order"]);
        std::fs::write(&path, npy("<U4", &[1, 1, 3], &[0; 48])).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["p.npy", "dtype <U4"]);
    }

    #[test]
    fn huge_declared_shape_is_truncated_not_allocated() {
        let dir = temp_dir("npy-huge");
        let path = dir.join("p.npy");
        std::fs::write(&path, npy("<f4", &[1 << 40, 1 << 40, 3], &[0; 12])).unwrap();
        assert_err(
            load(&path, &InputOptions::default()),
            &["p.npy", "truncated", "more than 2^64"],
        );
        std::fs::write(&path, npy("<f4", &[1000, 1000, 3], &[0; 12])).unwrap();
        assert_err(
            load(&path, &InputOptions::default()),
            &["p.npy", "truncated", "12000000 bytes"],
        );
    }

    #[test]
    fn every_prefix_of_a_valid_file_is_an_error() {
        let dir = temp_dir("npy-prefix");
        let path = dir.join("p.npy");
        let full = npy("<f4", &[1, 2, 3], &f32_bytes(&[1.0; 6]));
        for len in 0..full.len() {
            std::fs::write(&path, &full[..len]).unwrap();
            assert!(load(&path, &InputOptions::default()).is_err(), "prefix of {len} bytes loaded");
        }
        std::fs::write(&path, [&full[..], &[0]].concat()).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["p.npy", "1 trailing bytes"]);
    }

    #[test]
    fn empty_bad_magic_and_zero_frames_are_named() {
        let dir = temp_dir("npy-empty");
        let path = dir.join("p.npy");
        std::fs::write(&path, b"").unwrap();
        assert_err(load(&path, &InputOptions::default()), &["p.npy", "empty file"]);
        std::fs::write(&path, b"PK\x03\x04 not npy at all").unwrap();
        assert_err(load(&path, &InputOptions::default()), &["p.npy", "bad magic"]);
        std::fs::write(&path, npy("<f4", &[0, 5, 3], &[])).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["p.npy", "no frames"]);
        std::fs::write(&path, npy("<f4", &[5, 0, 3], &[])).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["p.npy", "no nodes"]);
    }

    #[test]
    fn infinite_coordinate_names_frame_and_node() {
        let dir = temp_dir("npy-inf");
        let path = dir.join("p.npy");
        let mut pos = vec![0.0f32; 2 * 4 * 3];
        pos[(4 + 3) * 3 + 1] = f32::INFINITY;
        std::fs::write(&path, npy("<f4", &[2, 4, 3], &f32_bytes(&pos))).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["p.npy", "frame 1, node 3", "inf"]);
        // float64 beyond the float32 range narrows to infinity and is caught the same way.
        let big: Vec<u8> = [1e300f64, 0.0, 0.0].iter().flat_map(|x| x.to_le_bytes()).collect();
        std::fs::write(&path, npy("<f8", &[1, 1, 3], &big)).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["p.npy", "frame 0, node 0"]);
    }

    #[test]
    fn real_dataset_loads_with_mesh() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../shared/datasets/fem_bunny/positions.npy");
        if !path.exists() {
            eprintln!("skipped: {} not found", path.display());
            return;
        }
        let scene = load(&path, &InputOptions::default()).unwrap();
        assert_eq!((scene.frames, scene.nodes), (381, 7319));
        assert!(scene.positions.is_mapped());
        assert_eq!(scene.faces.as_ref().map(Vec::len), Some(12200));
        assert_eq!(scene.colors.as_ref().map(Vec::len), Some(7319));
    }
}
