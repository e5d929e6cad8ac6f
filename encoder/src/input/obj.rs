//! Wavefront `.obj` frames in: `v` lines (optionally `v x y z r g b`, colours in 0..1) and `f`
//! lines (`v`, `v/vt`, `v//vn`, `v/vt/vn` corners, negative indices relative to the end).
//!
//! Hand-written rather than with `tobj`: tobj renumbers vertices per object in order of first
//! use by a face and drops unused ones, while crb needs node `i` to be the `i`-th `v` line in
//! every frame, faces or not (point clouds have none).

use std::path::Path;

use super::{fan, narrow, Frame, InputError, InputErrorKind, Result};

/// The number of vertices: the lines whose first word is `v`, as [`read`] takes them, counted
/// without parsing them.
pub(super) fn vertex_count(text: impl std::io::BufRead) -> std::io::Result<usize> {
    let mut count = 0;
    for line in text.split(b'\n') {
        count += usize::from(line?.split(|c| c.is_ascii_whitespace()).find(|w| !w.is_empty()) == Some(b"v"));
    }
    Ok(count)
}

/// Reads one frame from `path`. Colours are kept only when every vertex has them.
pub(super) fn read(path: &Path) -> Result<Frame> {
    let bytes = super::read_all(path)?;
    // Only comments and names may be non-ASCII, and crb reads neither.
    let text = String::from_utf8_lossy(&bytes);
    let mut frame =
        Frame { positions: Vec::new(), faces: None, colors: None, narrowing_error: 0.0 };
    let mut colors = Vec::new();
    let mut faces = Vec::new();
    let mut corners = Vec::new();
    let mut values = Vec::with_capacity(7);
    for (n, line) in text.lines().enumerate() {
        let malformed = |message: String| {
            InputError::new(path, InputErrorKind::Malformed(format!("line {}: {message}", n + 1)))
        };
        let mut tokens = line.split_ascii_whitespace();
        match tokens.next() {
            Some("v") => {
                values.clear();
                for t in tokens {
                    values.push(
                        t.parse::<f64>().map_err(|_| malformed(format!("bad number {t:?}")))?,
                    );
                }
                // x y z, x y z w (w ignored) or x y z r g b.
                if !matches!(values.len(), 3 | 4 | 6) {
                    return Err(malformed(format!(
                        "a vertex needs 3, 4 or 6 numbers, found {}",
                        values.len()
                    )));
                }
                for &v in &values[..3] {
                    frame.positions.push(narrow(v, &mut frame.narrowing_error));
                }
                if values.len() == 6 {
                    colors
                        .push([3, 4, 5].map(|i| (values[i].clamp(0.0, 1.0) * 255.0).round() as u8));
                }
            }
            Some("f") => {
                corners.clear();
                let vertices = frame.positions.len() / 3;
                for t in tokens {
                    let v = t.split('/').next().unwrap_or(t);
                    let i: i64 =
                        v.parse().map_err(|_| malformed(format!("bad face corner {t:?}")))?;
                    // 1-based; negative counts back from the last vertex read so far.
                    let index = if i > 0 { i - 1 } else { vertices as i64 + i };
                    let index = u32::try_from(index).ok().filter(|_| i != 0);
                    corners.push(
                        index.ok_or_else(|| {
                            malformed(format!("face corner {t:?} is not a vertex"))
                        })?,
                    );
                }
                fan(&corners, &mut faces);
            }
            _ => {}
        }
    }
    if !faces.is_empty() {
        frame.faces = Some(faces);
    }
    if !colors.is_empty() && colors.len() * 3 == frame.positions.len() {
        frame.colors = Some(colors);
    }
    Ok(frame)
}

#[cfg(test)]
mod tests {
    use super::super::tests::{assert_err, temp_dir};
    use super::super::{load, InputOptions};
    use super::*;

    #[test]
    fn corner_forms_negative_indices_and_polygons() {
        let dir = temp_dir("obj-forms");
        let path = dir.join("quad.obj");
        let text = "# comment\no quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n\
                    f 1/1/1 2/1/1 3/1/1 4/1/1\nf -4//1 -3//1 -2//1\nf 1/1 3/1 4/1\n";
        std::fs::write(&path, text).unwrap();
        let frame = read(&path).unwrap();
        assert_eq!(frame.positions.len(), 12);
        assert_eq!(frame.faces, Some(vec![[0, 1, 2], [0, 2, 3], [0, 1, 2], [0, 2, 3]]));
        assert_eq!(frame.colors, None);
    }

    #[test]
    fn vertex_colours_are_taken_only_when_complete() {
        let dir = temp_dir("obj-colours");
        let path = dir.join("c.obj");
        std::fs::write(&path, "v 0 0 0 1 0.5 0\nv 1 0 0 0 0 1\n").unwrap();
        assert_eq!(read(&path).unwrap().colors, Some(vec![[255, 128, 0], [0, 0, 255]]));
        std::fs::write(&path, "v 0 0 0 1 0.5 0\nv 1 0 0\n").unwrap();
        assert_eq!(read(&path).unwrap().colors, None);
    }

    #[test]
    fn decimal_text_records_narrowing_error() {
        let dir = temp_dir("obj-narrow");
        let path = dir.join("n.obj");
        std::fs::write(&path, "v 0.1 0.25 3\n").unwrap();
        let frame = read(&path).unwrap();
        assert_eq!(frame.narrowing_error, (0.1 - f64::from(0.1f32)).abs());
    }

    #[test]
    fn bad_lines_name_file_and_line() {
        let dir = temp_dir("obj-bad");
        let path = dir.join("bad.obj");
        std::fs::write(&path, "v 0 0 0\nv 1 x 0\n").unwrap();
        assert_err(load(&path, &InputOptions::default()), &["bad.obj", "line 2", "bad number"]);
        std::fs::write(&path, "v 0 0 0\nv 1 0\n").unwrap();
        assert_err(load(&path, &InputOptions::default()), &["bad.obj", "line 2", "3, 4 or 6"]);
        std::fs::write(&path, "v 0 0 0\nf 1 0 1\n").unwrap();
        assert_err(
            load(&path, &InputOptions::default()),
            &["bad.obj", "line 2", "\"0\" is not a vertex"],
        );
        std::fs::write(&path, "v 0 0 0\nf 1 -2 1\n").unwrap();
        assert_err(load(&path, &InputOptions::default()), &["bad.obj", "\"-2\" is not a vertex"]);
        std::fs::write(&path, "v 0 0 0\nv 0 0 1\nv 0 1 0\nf 1 2 4\n").unwrap();
        assert_err(load(&path, &InputOptions::default()), &["bad.obj", "face 0 refers to node 3"]);
        std::fs::write(&path, "# only a comment\n").unwrap();
        assert_err(load(&path, &InputOptions::default()), &["bad.obj", "no nodes"]);
        std::fs::write(&path, "").unwrap();
        assert_err(load(&path, &InputOptions::default()), &["bad.obj", "empty file"]);
    }
}
