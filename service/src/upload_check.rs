//! What `POST /v1/jobs` checks of an upload before queueing it (a `422` instead of a job that
//! fails later): a `.npy` or `.pc2` header, or a zip's directory and its first frame's vertex
//! count; and the scene's size against `--max-node-frames`. The full parse is the encode's.

use std::io::{self, BufReader, Read};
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
    let nodes = crb_encoder::input::frame_nodes(&first, BufReader::new(entry.take(FRAME_PEEK_BYTES)));
    match nodes {
        Ok(n) => Ok((frames.len(), n)),
        Err(m) => reject(format!("{first} in the zip: {m}")),
    }
}
