//! What `POST /v1/jobs` checks of an upload before queueing it (a `422` instead of a job that
//! fails later): a `.npy` or `.pc2` header, a zip's directory and its first frame's vertex
//! count, or a `.glb`'s document, meshes and chosen animation (not sampled); and the scene's
//! size against `--max-node-frames`. The full parse is the encode's.

use std::io;
use std::path::Path;

use crb_encoder::input::InputErrorKind;

use crate::job::JobParams;

/// Why an upload is not queued.
pub enum Rejection {
    /// The scene is bad (422).
    Scene(String),
    /// The server could not read its own copy.
    Io(io::Error),
}

/// Checks the upload at `path` of `size` bytes.
pub fn check(path: &Path, params: &JobParams, size: u64, max_node_frames: Option<u64>) -> Result<(), Rejection> {
    let reject = |m: String| Err(Rejection::Scene(m));
    if size == 0 {
        return reject("the upload is empty".into());
    }
    let format = params.format;
    let (frames, nodes) = match crb_encoder::input::shape(path, &params.input_options()) {
        Ok(shape) => shape,
        // The server's own copy unreadable; a zip entry's bad deflate stream is the scene's.
        Err(e) if matches!(e.kind(), InputErrorKind::Io(_)) && e.path() == path => return Err(Rejection::Io(io::Error::other(e.to_string()))),
        // The error names the server's temporary file: keep what follows it, and the entry
        // of a zip's frame.
        Err(e) => {
            let entry = e.path().strip_prefix(path).ok().filter(|p| !p.as_os_str().is_empty());
            let what = match entry {
                Some(entry) => format!("{} in the uploaded zip", entry.display()),
                None => format!("the uploaded .{}", format.extension()),
            };
            return reject(format!("{what}: {}", e.kind()));
        }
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
