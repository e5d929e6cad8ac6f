//! What `POST /v1/jobs` checks of an upload before queueing it (a `422` instead of a job that
//! fails later): a `.npy` or `.pc2` header, or a zip's directory and its first frame's vertex
//! count; and the scene's size against `--max-node-frames`. The full parse is the encode's.

use std::io::{self, BufRead, BufReader, Read};
use std::path::Path;

use crate::encode_process::frame_entries;
use crate::job::SceneFormat;

/// Why an upload is not queued.
pub enum Rejection {
    /// The scene is bad (422).
    Scene(String),
    /// The server could not read its own copy.
    Io(io::Error),
}

/// Bytes of a frame read to find its vertex count: a PLY header, or an OBJ's `v` lines.
const FRAME_PEEK_BYTES: u64 = 256 << 20;

/// Checks the upload at `path` of `size` bytes.
pub fn check(path: &Path, format: SceneFormat, size: u64, max_node_frames: Option<u64>) -> Result<(), Rejection> {
    let reject = |m: String| Err(Rejection::Scene(m));
    if size == 0 {
        return reject("the upload is empty".into());
    }
    let (frames, nodes) = match format {
        SceneFormat::Npy | SceneFormat::Pc2 => match crb_encoder::input::shape(path) {
            Ok(shape) => shape,
            // The error names the server's temporary file: keep what follows it.
            Err(e) => return reject(format!("the uploaded .{}: {}", format.extension(), e.kind())),
        },
        SceneFormat::Zip => zip_shape(path)?,
    };
    let node_frames = frames as u64 * nodes as u64;
    if node_frames == 0 {
        return reject(format!("the scene has {frames} frames of {nodes} nodes"));
    }
    match max_node_frames.filter(|&m| node_frames > m) {
        Some(max) => reject(format!(
            "the scene has {frames} frames of {nodes} nodes ({node_frames} node-frames), more than this server's --max-node-frames {max}"
        )),
        None => Ok(()),
    }
}

/// Frames (the zip's frame files) and nodes (the first frame's vertices) of a zip upload.
fn zip_shape(path: &Path) -> Result<(usize, usize), Rejection> {
    let reject = |m: String| Err(Rejection::Scene(m));
    let file = std::fs::File::open(path).map_err(Rejection::Io)?;
    let mut archive = match zip::ZipArchive::new(file) {
        Ok(a) => a,
        Err(e) => return reject(format!("the upload is not a readable zip: {e}")),
    };
    let frames = match frame_entries(&mut archive) {
        Ok(f) => f,
        Err(e) => return reject(format!("the uploaded zip: {e}")),
    };
    // The encode takes frames in name order: the first frame is the first of these.
    let Some((first, index)) = frames.first().cloned() else { return reject("the zip holds no .ply or .obj frames".into()) };
    let entry = match archive.by_index(index) {
        Ok(e) => e,
        Err(e) => return reject(format!("{first} in the zip: {e}")),
    };
    let text = BufReader::new(entry.take(FRAME_PEEK_BYTES));
    let nodes = if first.to_ascii_lowercase().ends_with(".ply") { ply_vertices(text) } else { obj_vertices(text) };
    match nodes {
        Ok(n) => Ok((frames.len(), n)),
        Err(m) => reject(format!("{first} in the zip: {m}")),
    }
}

/// The `element vertex N` count of a PLY header.
fn ply_vertices(mut text: impl BufRead) -> Result<usize, String> {
    let mut line = Vec::new();
    for _ in 0..1000 {
        line.clear();
        if text.read_until(b'\n', &mut line).map_err(|e| e.to_string())? == 0 {
            break;
        }
        let words: Vec<&[u8]> = line.split(|b| b.is_ascii_whitespace()).filter(|w| !w.is_empty()).collect();
        match words[..] {
            [b"element", b"vertex", n] => return std::str::from_utf8(n).ok().and_then(|n| n.parse().ok()).ok_or_else(|| "bad vertex count in the PLY header".to_string()),
            [b"end_header"] => break,
            _ => {}
        }
    }
    Err("not a PLY file with vertices (no `element vertex` in its header)".into())
}

/// The `v` lines of an OBJ file.
fn obj_vertices(text: impl BufRead) -> Result<usize, String> {
    let mut count = 0;
    for line in text.split(b'\n') {
        let line = line.map_err(|e| e.to_string())?;
        if line.starts_with(b"v ") || line.starts_with(b"v\t") {
            count += 1;
        }
    }
    Ok(count)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vertex_counts_of_frames() {
        let ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 251\nproperty float x\nend_header\n\x00\x01";
        assert_eq!(ply_vertices(&ply[..]), Ok(251));
        assert!(ply_vertices(&b"ply\nend_header\n"[..]).is_err());
        assert_eq!(obj_vertices(&b"# x\nv 0 0 0\nvn 0 0 1\nv\t1 0 0\nf 1 2 3\n"[..]), Ok(2));
    }
}
