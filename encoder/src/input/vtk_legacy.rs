//! Legacy `.vtk` files pared down to what crb reads, before `vtkio` parses them.
//!
//! In: the bytes of a legacy file. Out: the same file holding only its header, `DATASET`,
//! points, cells and the point data that may be colours (see [`super::vtk`]), or the file
//! unchanged when it is not PolyData or an UnstructuredGrid (vtkio then says what it is).
//!
//! vtkio's legacy parser knows the data types of VTK 4 (`float`, `int`, ...) but neither
//! `unsigned_short` nor the `vtktype*` names that VTK 9 and meshio write in version 5.1 files
//! (`vtktypeint64` in a cell-data FIELD array is common), and it gives up on a file at the
//! first array of such a type, although crb uses none of them. This walks the file's sections
//! ("Simple Legacy Formats" in VTK's File Formats document), knowing the size of every array
//! type the format defines, and drops what crb does not use: cell data, field data, METADATA
//! and other point data. The sections kept are copied byte for byte, their types renamed to
//! vtkio's where it has the same type under another name.
//!
//! Safe for untrusted input: every count is checked against the bytes left before it is used,
//! and nothing is allocated from one.

use std::borrow::Cow;

use super::vtk::is_color_name;
use super::InputErrorKind;

/// A legacy file pared down, and where each copied run of it came from.
pub(super) struct Pared<'a> {
    /// The file as vtkio gets it.
    pub bytes: Cow<'a, [u8]>,
    /// `(offset in bytes, offset in the original)` where each copied run starts, increasing.
    runs: Vec<(usize, usize)>,
}

impl Pared<'_> {
    /// Where byte `at` of [`Pared::bytes`] was in the original file (within the few bytes a
    /// renamed type moves it), for error messages.
    pub fn original_offset(&self, at: usize) -> usize {
        match self.runs.partition_point(|&(start, _)| start <= at) {
            0 => at,
            k => self.runs[k - 1].1 + (at - self.runs[k - 1].0),
        }
    }
}

/// A value type of the legacy format: bits per value in a binary file, and vtkio's name for
/// it, when vtkio reads it.
struct ValueType {
    bits: u64,
    vtkio: Option<&'static str>,
}

/// Every value type the legacy format defines, by the names writers use (compared without
/// case, as vtkio does). `vtkIdType` is written as 32 bits (`vtkDataWriter` narrows ids to
/// `int`); `long` and `unsigned_long` are 64, as vtkio and VTK on 64-bit Unix read them.
const VALUE_TYPES: [(&str, u64, Option<&str>); 22] = [
    ("bit", 1, Some("bit")),
    ("unsigned_char", 8, Some("unsigned_char")),
    ("char", 8, Some("char")),
    ("unsigned_short", 16, None),
    ("short", 16, Some("short")),
    ("unsigned_int", 32, Some("unsigned_int")),
    ("int", 32, Some("int")),
    ("unsigned_long", 64, Some("unsigned_long")),
    ("long", 64, Some("long")),
    ("float", 32, Some("float")),
    ("double", 64, Some("double")),
    ("vtkIdType", 32, Some("vtkIdType")),
    ("vtktypeint8", 8, Some("char")),
    ("vtktypeuint8", 8, Some("unsigned_char")),
    ("vtktypeint16", 16, Some("short")),
    ("vtktypeuint16", 16, None),
    ("vtktypeint32", 32, Some("int")),
    ("vtktypeuint32", 32, Some("unsigned_int")),
    ("vtktypeint64", 64, Some("long")),
    ("vtktypeuint64", 64, Some("unsigned_long")),
    ("vtktypefloat32", 32, Some("float")),
    ("vtktypefloat64", 64, Some("double")),
];

fn value_type(name: &str) -> Option<ValueType> {
    VALUE_TYPES.iter().find(|t| t.0.eq_ignore_ascii_case(name)).map(|&(_, bits, vtkio)| ValueType { bits, vtkio })
}

/// The keywords that open a section (or an array of one) of PolyData or an UnstructuredGrid.
const KEYWORDS: [&str; 22] = [
    "DATASET", "POINTS", "CELLS", "VERTICES", "LINES", "POLYGONS", "TRIANGLE_STRIPS", "OFFSETS", "CONNECTIVITY", "CELL_TYPES", "POINT_DATA",
    "CELL_DATA", "FIELD", "METADATA", "SCALARS", "COLOR_SCALARS", "LOOKUP_TABLE", "VECTORS", "NORMALS", "TEXTURE_COORDINATES", "TENSORS",
    "TENSORS6",
];

/// Where the scan is in the file.
struct Scanner<'a> {
    bytes: &'a [u8],
    at: usize,
    binary: bool,
}

/// A section's header line, split into words.
struct Header<'a> {
    /// Where the line starts.
    at: usize,
    words: Vec<&'a str>,
}

impl<'a> Header<'a> {
    fn keyword(&self) -> String {
        self.words[0].to_ascii_uppercase()
    }

    /// Word `i` as a count.
    fn count(&self, i: usize) -> Result<u64, InputErrorKind> {
        let word = self.words.get(i).ok_or_else(|| self.malformed("too few words"))?;
        word.parse().map_err(|_| self.malformed(&format!("{word:?} is not a count")))
    }

    /// Word `i`, which must be there.
    fn word(&self, i: usize) -> Result<&'a str, InputErrorKind> {
        self.words.get(i).copied().ok_or_else(|| self.malformed("too few words"))
    }

    fn malformed(&self, why: &str) -> InputErrorKind {
        InputErrorKind::Malformed(format!("the legacy VTK line {:?} at byte {}: {why}", self.words.join(" "), self.at))
    }
}

impl<'a> Scanner<'a> {
    /// The next line, without its line break (`\n` or `\r\n`); `None` at the end of the file.
    fn raw_line(&mut self) -> Option<(usize, &'a [u8])> {
        if self.at >= self.bytes.len() {
            return None;
        }
        let start = self.at;
        let rest = &self.bytes[start..];
        let len = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
        self.at = (start + len + 1).min(self.bytes.len());
        Some((start, rest[..len].strip_suffix(b"\r").unwrap_or(&rest[..len])))
    }

    /// The next line that is not blank, split into words; `None` at the end of the file.
    fn header(&mut self) -> Result<Option<Header<'a>>, InputErrorKind> {
        while let Some((at, line)) = self.raw_line() {
            let text = std::str::from_utf8(line).map_err(|_| InputErrorKind::Malformed(format!("not a valid legacy VTK file: byte {at} starts a line that is not text")))?;
            let words: Vec<&str> = text.split_ascii_whitespace().collect();
            if !words.is_empty() {
                return Ok(Some(Header { at, words }));
            }
        }
        Ok(None)
    }

    /// The next header, put back unless `keep(keyword)`.
    fn header_if(&mut self, keep: impl Fn(&str) -> bool) -> Result<Option<Header<'a>>, InputErrorKind> {
        let at = self.at;
        match self.header()? {
            Some(h) if keep(&h.keyword()) => Ok(Some(h)),
            _ => {
                self.at = at;
                Ok(None)
            }
        }
    }

    /// Skips `count` values of `ty` (binary: their bytes; ascii: that many words), as `what`
    /// (for messages); returns the range they lie in.
    fn values(&mut self, what: &str, count: u64, ty: &ValueType) -> Result<std::ops::Range<usize>, InputErrorKind> {
        let start = self.at.min(self.bytes.len());
        let left = (self.bytes.len() - start) as u64;
        if self.binary {
            let bytes = count.checked_mul(ty.bits).map(|b| b.div_ceil(8)).filter(|&b| b <= left).ok_or_else(|| {
                InputErrorKind::Truncated(format!("{what}: {count} values of {} bits do not fit the {left} bytes left after byte {start}", ty.bits))
            })?;
            self.at = start + bytes as usize;
        } else {
            let rest = &self.bytes[start..];
            let mut i = 0;
            for k in 0..count {
                while rest.get(i).is_some_and(u8::is_ascii_whitespace) {
                    i += 1;
                }
                let word = i;
                while rest.get(i).is_some_and(|b| !b.is_ascii_whitespace()) {
                    i += 1;
                }
                // A section's keyword where a value should be: the count is more than there are.
                if i == word || KEYWORDS.iter().any(|w| w.as_bytes().eq_ignore_ascii_case(&rest[word..i])) {
                    return Err(InputErrorKind::Truncated(format!("{what}: {k} values before byte {}, not the {count} declared", start + word)));
                }
            }
            self.at = start + i;
        }
        Ok(start..self.at)
    }

    /// Skips a METADATA block: lines up to a blank one.
    fn metadata(&mut self) {
        while let Some((_, line)) = self.raw_line() {
            if line.iter().all(u8::is_ascii_whitespace) {
                break;
            }
        }
    }
}

/// The type named by word `i` of `header`, which must be one the format defines.
fn typed(header: &Header<'_>, i: usize, array: &str) -> Result<ValueType, InputErrorKind> {
    let name = header.word(i)?;
    if name.eq_ignore_ascii_case("string") || name.eq_ignore_ascii_case("utf8_string") {
        return Err(InputErrorKind::Unsupported(format!("{array} holds strings ({name}), which crb cannot skip in a legacy VTK file")));
    }
    value_type(name).ok_or_else(|| header.malformed(&format!("{array} has type {name:?}, which the legacy VTK format does not define")))
}

/// The pared file being written.
struct Out<'a> {
    bytes: &'a [u8],
    out: Vec<u8>,
    runs: Vec<(usize, usize)>,
}

impl Out<'_> {
    /// Appends a header line, with word `renamed.0` replaced by `renamed.1`.
    fn line(&mut self, header: &Header<'_>, renamed: Option<(usize, &str)>) {
        self.runs.push((self.out.len(), header.at));
        for (i, word) in header.words.iter().enumerate() {
            if i > 0 {
                self.out.push(b' ');
            }
            let word = match renamed {
                Some((k, name)) if k == i => name,
                _ => word,
            };
            self.out.extend_from_slice(word.as_bytes());
        }
        self.out.push(b'\n');
    }

    /// Appends the values in `range` of the original, then a line break.
    fn values(&mut self, range: std::ops::Range<usize>) {
        self.runs.push((self.out.len(), range.start));
        self.out.extend_from_slice(&self.bytes[range]);
        self.out.push(b'\n');
    }
}

/// Which data the attribute sections under way belong to.
#[derive(Clone, Copy, PartialEq)]
enum Attributes {
    None,
    /// `POINT_DATA n`, not yet written out (it is once an attribute of it is kept).
    Point { count: u64, written: bool, at: usize },
    Cell(u64),
}

/// `bytes` pared down to the sections crb reads (see the module docs).
pub(super) fn pare(bytes: &[u8]) -> Result<Pared<'_>, InputErrorKind> {
    let unchanged = || Ok(Pared { bytes: Cow::Borrowed(bytes), runs: Vec::new() });
    let mut scan = Scanner { bytes, at: 0, binary: false };
    // The version line, a title (which may be blank) and ASCII or BINARY; anything else is
    // left to vtkio to refuse.
    let (Some((_, version)), Some(_), Some(header)) = (scan.raw_line(), scan.raw_line(), scan.header()?) else {
        return unchanged();
    };
    if !version.starts_with(b"# vtk DataFile") {
        return unchanged();
    }
    scan.binary = match header.keyword().as_str() {
        "ASCII" => false,
        "BINARY" => true,
        _ => return unchanged(),
    };
    let mut out = Out { bytes, out: bytes[..scan.at].to_vec(), runs: vec![(0, 0)] };
    let mut attributes = Attributes::None;
    while let Some(h) = scan.header()? {
        let keyword = h.keyword();
        // The kept sections' types, renamed; the arrays of each section, skipped.
        match keyword.as_str() {
            "DATASET" => {
                if !matches!(h.word(1)?.to_ascii_uppercase().as_str(), "POLYDATA" | "UNSTRUCTURED_GRID") {
                    return unchanged();
                }
                out.line(&h, None);
            }
            "POINTS" => {
                let ty = typed(&h, 2, "POINTS")?;
                let name = ty.vtkio.ok_or_else(|| h.malformed("crb does not read points of this type"))?;
                let range = scan.values("POINTS", h.count(1)?.checked_mul(3).ok_or_else(|| h.malformed("too many points"))?, &ty)?;
                out.line(&h, Some((2, name)));
                out.values(range);
            }
            "CELLS" | "VERTICES" | "LINES" | "POLYGONS" | "TRIANGLE_STRIPS" => {
                let (cells, size) = (h.count(1)?, h.count(2)?);
                out.line(&h, None);
                // Version 5: an OFFSETS array of the first count, then a CONNECTIVITY array of
                // the second; before it, the second count of ints in `n i_1 .. i_n` runs.
                match scan.header_if(|k| k == "OFFSETS")? {
                    Some(offsets) => {
                        copy_array(&mut scan, &mut out, &offsets, &keyword, cells)?;
                        let connectivity = scan.header_if(|k| k == "CONNECTIVITY")?.ok_or_else(|| h.malformed("its OFFSETS are not followed by CONNECTIVITY"))?;
                        copy_array(&mut scan, &mut out, &connectivity, &keyword, size)?;
                    }
                    None => {
                        let range = scan.values(&keyword, size, &value_type("int").expect("defined"))?;
                        out.values(range);
                    }
                }
            }
            "CELL_TYPES" => {
                let range = scan.values("CELL_TYPES", h.count(1)?, &value_type("int").expect("defined"))?;
                out.line(&h, None);
                out.values(range);
            }
            "POINT_DATA" => attributes = Attributes::Point { count: h.count(1)?, written: false, at: h.at },
            "CELL_DATA" => attributes = Attributes::Cell(h.count(1)?),
            "FIELD" => skip_field(&mut scan, &h)?,
            "METADATA" => scan.metadata(),
            _ => attribute(&mut scan, &mut out, &h, &mut attributes)?,
        }
    }
    Ok(Pared { bytes: Cow::Owned(out.out), runs: out.runs })
}

/// Copies a cell section's `OFFSETS type` or `CONNECTIVITY type` array of `count` values.
fn copy_array(scan: &mut Scanner<'_>, out: &mut Out<'_>, array: &Header<'_>, section: &str, count: u64) -> Result<(), InputErrorKind> {
    let what = format!("{section} {}", array.keyword());
    let ty = typed(array, 1, &what)?;
    let range = scan.values(&what, count, &ty)?;
    out.line(array, None);
    out.values(range);
    Ok(())
}

/// Skips a `FIELD name n` block: `n` arrays of `name components tuples type` and their values.
fn skip_field(scan: &mut Scanner<'_>, field: &Header<'_>) -> Result<(), InputErrorKind> {
    let field_name = field.word(1)?;
    for _ in 0..field.count(2)? {
        let array = scan.header()?.ok_or_else(|| InputErrorKind::Truncated(format!("FIELD {field_name:?} ends before its {} arrays", field.words[2])))?;
        // VTK writes an empty array as this one word.
        if array.keyword() == "NULL_ARRAY" {
            continue;
        }
        let what = format!("FIELD {field_name:?} array {:?}", array.words[0]);
        let count = array.count(1)?.checked_mul(array.count(2)?).ok_or_else(|| array.malformed("too many values"))?;
        let ty = typed(&array, 3, &what)?;
        scan.values(&what, count, &ty)?;
        if scan.header_if(|k| k == "METADATA")?.is_some() {
            scan.metadata();
        }
    }
    Ok(())
}

/// An attribute section of point or cell data (SCALARS, COLOR_SCALARS, ...): skipped, or kept
/// when it is point data named as colours in a type vtkio reads.
fn attribute(scan: &mut Scanner<'_>, out: &mut Out<'_>, h: &Header<'_>, attributes: &mut Attributes) -> Result<(), InputErrorKind> {
    let keyword = h.keyword();
    let count = match *attributes {
        Attributes::Point { count, .. } => count,
        Attributes::Cell(count) => count,
        Attributes::None => return Err(h.malformed("not a section of a legacy VTK file")),
    };
    let name = h.word(1)?;
    let what = format!("{keyword} {name:?}");
    // Components per value, and the word that names the type (None: a fixed one).
    let (components, type_word, ty) = match keyword.as_str() {
        "SCALARS" => (h.words.get(3).map_or(Ok(1), |_| h.count(3))?, Some(2), typed(h, 2, &what)?),
        // Floats in [0, 1] in ascii files, bytes in binary ones.
        "COLOR_SCALARS" => (h.count(2)?, None, value_type(if scan.binary { "unsigned_char" } else { "float" }).expect("defined")),
        "LOOKUP_TABLE" => (4, None, value_type(if scan.binary { "unsigned_char" } else { "float" }).expect("defined")),
        "VECTORS" | "NORMALS" => (3, Some(2), typed(h, 2, &what)?),
        "TEXTURE_COORDINATES" => (h.count(2)?, Some(3), typed(h, 3, &what)?),
        "TENSORS" => (9, Some(2), typed(h, 2, &what)?),
        "TENSORS6" => (6, Some(2), typed(h, 2, &what)?),
        _ => return Err(h.malformed("not a section of a legacy VTK file")),
    };
    // A LOOKUP_TABLE section holds its own count of entries; SCALARS name the table they use.
    let values = if keyword == "LOOKUP_TABLE" { h.count(2)? } else { count };
    let lookup = if keyword == "SCALARS" { scan.header_if(|k| k == "LOOKUP_TABLE")? } else { None };
    let total = values.checked_mul(components).ok_or_else(|| h.malformed("too many values"))?;
    let range = scan.values(&what, total, &ty)?;
    let renamed = match type_word {
        Some(i) => ty.vtkio.map(|n| Some((i, n))),
        None => Some(None),
    };
    if let (Attributes::Point { count, written, at }, Some(renamed)) = (attributes, renamed) {
        if is_color_name(name) && keyword != "LOOKUP_TABLE" {
            if !*written {
                let count = count.to_string();
                let point_data = Header { at: *at, words: vec!["POINT_DATA", &count] };
                out.line(&point_data, None);
                *written = true;
            }
            out.line(h, renamed);
            if let Some(lookup) = &lookup {
                out.line(lookup, None);
            }
            out.values(range);
        }
    }
    if scan.header_if(|k| k == "METADATA")?.is_some() {
        scan.metadata();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cell_data_and_fields_of_types_vtkio_lacks_are_dropped() {
        let text = "# vtk DataFile Version 5.1\nmeshio\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 3 double\n0 0 0 1 0 0 0 1 0\n\
            CELLS 2 3\nOFFSETS vtktypeint64\n0 3\nCONNECTIVITY vtktypeint64\n0 1 2\nCELL_TYPES 1\n5\n\n\
            CELL_DATA 1\nFIELD FieldData 2\nid 1 1 vtktypeint64\n7\nNULL_ARRAY\nPOINT_DATA 3\n\
            SCALARS temp unsigned_short 1\nLOOKUP_TABLE default\n1 2 3\nCOLOR_SCALARS rgb 3\n1 0 0 0 1 0 0 0 1\nMETADATA\nINFORMATION 0\n\n";
        let pared = pare(text.as_bytes()).unwrap();
        let kept = String::from_utf8(pared.bytes.to_vec()).unwrap();
        assert!(!kept.contains("FIELD") && !kept.contains("temp") && !kept.contains("METADATA"), "{kept}");
        assert!(kept.contains("CONNECTIVITY vtktypeint64\n0 1 2\n") && kept.contains("POINT_DATA 3\nCOLOR_SCALARS rgb 3\n1 0 0"), "{kept}");
        // A position in the pared file maps back to the same text in the original.
        let at = kept.find("COLOR_SCALARS").unwrap();
        assert_eq!(&text[pared.original_offset(at)..][..13], "COLOR_SCALARS");
    }

    #[test]
    fn test_field_array_of_an_undefined_type_is_named() {
        let text = "# vtk DataFile Version 5.1\nx\nASCII\nDATASET POLYDATA\nPOINTS 1 float\n0 0 0\nCELL_DATA 1\nFIELD f 1\nweird 1 1 int128\n7\n";
        let Err(e) = pare(text.as_bytes()) else { panic!("accepted") };
        let message = e.to_string();
        assert!(message.contains("\"weird\"") && message.contains("int128"), "{message}");
    }

    #[test]
    fn test_binary_counts_past_the_end_are_truncation_not_allocation() {
        let mut head = b"# vtk DataFile Version 5.1\nx\nBINARY\nDATASET POLYDATA\nPOINTS 1 float\n".to_vec();
        head.extend([0u8; 12]);
        head.extend(b"\nCELL_DATA 1\nFIELD f 1\n");
        let with = |array: &[u8]| [&head[..], array].concat();
        assert!(matches!(pare(&with(b"id 4000000000 4000000000 vtktypeint64\n\0\0")), Err(InputErrorKind::Truncated(_))));
        assert!(matches!(pare(&with(b"id 18446744073709551615 2 vtktypeint64\n")), Err(InputErrorKind::Malformed(_))));
        assert!(pare(&with(b"id 1 1 vtktypeint64\n\0\0\0\0\0\0\0\x07\n")).is_ok());
    }
}
