//! ParaView `.pvd` collections in: the list of per-timestep files, and the `.pvd` text out.
//!
//! A collection is `<VTKFile type="Collection"><Collection>` holding one
//! `<DataSet timestep="t" file="path"/>` per frame (ParaView, SPlisHSPlasH, FEniCS and most FEM
//! and CFD codes write them). Files are taken in increasing `timestep` (ties keep the file's
//! order), relative paths resolved against the `.pvd`'s directory. A collection whose data sets
//! share a timestep as `part`s of one frame is refused: crb reads one file per frame.

use std::path::{Path, PathBuf};

use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;

use super::{InputError, InputErrorKind, Result};

/// The frame files a collection lists, in timestep order (see the [module docs](self)).
pub(super) fn read(path: &Path) -> Result<Vec<PathBuf>> {
    let bytes = super::read_all(path)?;
    let fail = |kind| InputError::new(path, kind);
    let malformed = |m: String| fail(InputErrorKind::Malformed(m));
    let text = std::str::from_utf8(&bytes).map_err(|e| malformed(format!("not UTF-8 text: {e}")))?;
    let mut reader = Reader::from_str(text);
    let mut depth = Vec::<String>::new();
    let (mut root, mut closed) = (false, false);
    let mut sets: Vec<(f64, PathBuf)> = Vec::new();
    loop {
        let at = reader.buffer_position();
        let event = reader.read_event().map_err(|e| malformed(format!("bad XML at byte {at}: {e}")))?;
        let element = match &event {
            Event::Start(e) | Event::Empty(e) => Some(e),
            _ => None,
        };
        if let Some(e) = element {
            let name = String::from_utf8_lossy(e.local_name().as_ref()).into_owned();
            match (depth.as_slice(), name.as_str()) {
                ([], "VTKFile") => {
                    if root {
                        return Err(malformed("more than one <VTKFile> element".into()));
                    }
                    root = true;
                    let ty = attribute(e, "type").map_err(&malformed)?;
                    if ty.as_deref() != Some("Collection") {
                        return Err(malformed(format!("<VTKFile type={:?}>, not a Collection", ty.unwrap_or_default())));
                    }
                }
                ([], other) => return Err(malformed(format!("<{other}> where <VTKFile> should be"))),
                ([r, c], "DataSet") if r == "VTKFile" && c == "Collection" => {
                    let index = sets.len();
                    let timestep = match attribute(e, "timestep").map_err(&malformed)? {
                        None => index as f64,
                        Some(t) => t.trim().parse::<f64>().ok().filter(|t| t.is_finite()).ok_or_else(|| {
                            malformed(format!("data set {index}: timestep {t:?} is not a finite number"))
                        })?,
                    };
                    let file = attribute(e, "file").map_err(&malformed)?.filter(|f| !f.is_empty());
                    let file = file.ok_or_else(|| malformed(format!("data set {index} has no file attribute")))?;
                    let file = Path::new(&file);
                    let resolved = match path.parent() {
                        Some(dir) if file.is_relative() => dir.join(file),
                        _ => file.to_path_buf(),
                    };
                    sets.push((timestep, resolved));
                }
                _ => {}
            }
            if matches!(event, Event::Start(_)) {
                depth.push(name);
            }
        }
        match event {
            Event::End(_) => {
                depth.pop();
                if depth.is_empty() {
                    closed = true;
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    if !closed || !depth.is_empty() {
        return Err(fail(InputErrorKind::Truncated("ends before </VTKFile>".into())));
    }
    if sets.is_empty() {
        return Err(fail(InputErrorKind::NoFrames));
    }
    // Stable, so data sets without timesteps (or with equal ones) keep the file's order.
    sets.sort_by(|a, b| a.0.total_cmp(&b.0));
    if let Some(w) = sets.windows(2).find(|w| w[0].0 == w[1].0) {
        let kind = InputErrorKind::Unsupported(format!(
            "timestep {} lists more than one file ({} and {}); crb reads one file per frame",
            w[0].0,
            w[0].1.display(),
            w[1].1.display()
        ));
        return Err(fail(kind));
    }
    Ok(sets.into_iter().map(|(_, file)| file).collect())
}

/// The unescaped value of attribute `name`, if present.
fn attribute(e: &BytesStart<'_>, name: &str) -> std::result::Result<Option<String>, String> {
    match e.try_get_attribute(name) {
        Ok(None) => Ok(None),
        Ok(Some(a)) => a.unescape_value().map(|v| Some(v.into_owned())).map_err(|err| format!("bad {name} attribute: {err}")),
        Err(err) => Err(format!("bad attributes: {err}")),
    }
}

/// The text of a collection of `files` (paths as written, relative to the `.pvd`), timestep `f`
/// for the `f`-th.
pub(crate) fn collection(files: impl IntoIterator<Item = String>) -> String {
    let mut s = String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n  <Collection>\n");
    for (f, file) in files.into_iter().enumerate() {
        s += &format!("    <DataSet timestep=\"{f}\" part=\"0\" file=\"{}\"/>\n", escape(&file));
    }
    s += "  </Collection>\n</VTKFile>\n";
    s
}

/// `text` with the five XML specials escaped, for an attribute value.
pub(crate) fn escape(text: &str) -> String {
    quick_xml::escape::escape(text).into_owned()
}
