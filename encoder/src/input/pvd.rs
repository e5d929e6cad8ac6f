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

#[cfg(test)]
mod tests {
    use super::super::tests::{assert_err, temp_dir};
    use super::super::{load, InputOptions};

    fn vtk(x0: f32, points: usize) -> String {
        let coords: String = (0..points).map(|i| format!("{} 0 0\n", x0 + i as f32)).collect();
        format!("# vtk DataFile Version 3.0\nf\nASCII\nDATASET POLYDATA\nPOINTS {points} float\n{coords}")
    }

    fn pvd(sets: &[(&str, &str)]) -> String {
        let mut s = String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n");
        for (t, f) in sets {
            s += &format!("<DataSet timestep=\"{t}\" group=\"\" part=\"0\" file=\"{f}\"/>\n");
        }
        s + "</Collection>\n</VTKFile>\n"
    }

    #[test]
    fn collection_loads_in_timestep_order_relative_to_itself() {
        let dir = temp_dir("pvd-order");
        std::fs::create_dir_all(dir.join("data")).unwrap();
        for f in 0..3 {
            std::fs::write(dir.join(format!("data/s{f}.vtk")), vtk(f as f32, 2)).unwrap();
        }
        let path = dir.join("sim.pvd");
        std::fs::write(&path, pvd(&[("0.2", "data/s2.vtk"), ("0", "data/s0.vtk"), ("0.1", "data/s1.vtk")])).unwrap();
        // Loaded from another working directory would resolve the same: the paths are joined.
        let scene = load(&path, &InputOptions::default()).unwrap();
        assert_eq!((scene.frames, scene.nodes), (3, 2));
        assert_eq!([scene.position(0, 0)[0], scene.position(1, 0)[0], scene.position(2, 0)[0]], [0.0, 1.0, 2.0]);
    }

    #[test]
    fn missing_frame_mismatched_frame_and_shared_timestep_are_named() {
        let dir = temp_dir("pvd-bad");
        std::fs::write(dir.join("a.vtk"), vtk(0.0, 2)).unwrap();
        std::fs::write(dir.join("b.vtk"), vtk(0.0, 3)).unwrap();
        let path = dir.join("sim.pvd");
        std::fs::write(&path, pvd(&[("0", "a.vtk"), ("1", "../gone/c.vtk")])).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["gone/c.vtk", "cannot read"]);
        std::fs::write(&path, pvd(&[("0", "a.vtk"), ("1", "b.vtk")])).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["b.vtk", "frame 1 has 3 nodes"]);
        std::fs::write(&path, pvd(&[("0", "a.vtk"), ("0", "b.vtk")])).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["sim.pvd", "more than one file"]);
        std::fs::write(&path, pvd(&[("x", "a.vtk")])).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["sim.pvd", "not a finite number"]);
        std::fs::write(&path, pvd(&[])).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["sim.pvd", "no frames"]);
        std::fs::write(&path, pvd(&[("0", "a.vtk")]).replace("Collection\"", "PolyData\"")).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["sim.pvd", "not a Collection"]);
    }

    #[test]
    fn every_prefix_of_a_collection_fails() {
        let dir = temp_dir("pvd-prefix");
        std::fs::write(dir.join("a.vtk"), vtk(0.0, 2)).unwrap();
        let path = dir.join("sim.pvd");
        let full = pvd(&[("0", "a.vtk"), ("1", "a.vtk")]).into_bytes();
        for len in 0..full.len() {
            std::fs::write(&path, &full[..len]).unwrap();
            if load(&path, &InputOptions::default()).is_ok() {
                assert!(full[len..].iter().all(u8::is_ascii_whitespace), "prefix of {len} bytes loaded");
            }
        }
    }
}
