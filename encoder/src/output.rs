//! Writers for decoded frames: positions in, one frame at a time, files out, so a long decode
//! never sits in memory.
//!
//! [`create_sink`] picks the format from the path:
//! - `.npy`: float32 `[frames, nodes, 3]`, plus `faces.npy` (int32 `[F, 3]`) and `colors.npy`
//!   (uint8 `[nodes, 3]`) beside it when the scene has them (its sidecars), which is the layout
//!   [`crate::input::load`] picks up again;
//! - `.pc2`: a point cache (start frame 0, one frame per sample);
//! - `.mdd`: a big-endian point cache, frame `f` timed at `f / 30` seconds;
//! - a directory (an existing one, or a path without an extension) holding
//!   `frame_00000.ply`, ... in binary little-endian PLY with colours and faces when present;
//! - `.pvd`: a ParaView collection `out.pvd` listing the frames of the directory `out/`,
//!   `frame_00000.vtp`, ... (XML PolyData: points, triangles or else one vertex per node, and
//!   the colours as uint8 point data `colors`), timestep `f` for frame `f`.
//!
//! Nothing appears at the output paths before [`FrameSink::finish`] succeeds: every file is
//! written through [`crate::atomic_file`] and renamed into place complete (the sidecars first,
//! then the positions; a `.pvd` after its frame directory), a directory is filled under a temporary name and renamed. An existing
//! output keeps its old contents until then, whatever stops the writer.

use std::io::{self, Write};
use std::path::{Path, PathBuf};

use crate::atomic_file::{AtomicDir, AtomicFile};
use crate::input::{mdd, npy, pc2, pvd};

/// A destination for decoded frames.
pub trait FrameSink {
    /// Writes the next frame: `nodes` positions as `[x, y, z, ...]`.
    ///
    /// Fails with [`io::ErrorKind::InvalidInput`] when `positions` is not `nodes * 3` long or
    /// more frames are written than the sink was created for.
    fn write_frame(&mut self, positions: &[f32]) -> io::Result<()>;

    /// Flushes everything and moves the finished files into place. Fails when fewer frames were
    /// written than the sink was created for; dropped without `finish`, a sink leaves its
    /// output paths as they were.
    fn finish(self: Box<Self>) -> io::Result<()>;
}

/// An error from [`create_sink`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OutputError {
    /// The path names no format crb writes.
    #[error("{}: unknown output format (expected .npy, .pc2, .mdd, .pvd or a directory for .ply frames)", .0.display())]
    UnknownFormat(PathBuf),
    /// The scene does not fit the format (the payload says why).
    #[error("{}: {reason}", path.display())]
    TooLarge {
        /// The output path.
        path: PathBuf,
        /// Which count overflows which field.
        reason: String,
    },
    /// A file the caller did not name (a sidecar, a non-empty frame directory's contents)
    /// exists and would be replaced, and the sink was created without `replace_unnamed`.
    #[error("{}: exists and would be replaced by the output {}", path.display(), named.display())]
    WouldReplace {
        /// The file or directory that would be replaced.
        path: PathBuf,
        /// The output path the caller gave.
        named: PathBuf,
    },
    /// A file or directory could not be created or written.
    #[error("{}: cannot write: {error}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error (in the message, so not chained as a `source`).
        error: io::Error,
    },
}

/// Opens a sink for `frames` frames of `nodes` nodes at `path` (format from the path, see the
/// [module docs](self)), preparing the headers and, for `.npy` and `.ply`, the mesh data now.
/// `faces` must index below `nodes` and `colors` hold `nodes` entries, as a loaded scene's do.
/// Replaces whatever is at the output paths; see [`create_sink_with`] to refuse that.
pub fn create_sink(
    path: &Path,
    frames: usize,
    nodes: usize,
    faces: Option<&[[u32; 3]]>,
    colors: Option<&[[u8; 3]]>,
) -> Result<Box<dyn FrameSink>, OutputError> {
    create_sink_with(path, frames, nodes, faces, colors, true)
}

/// [`create_sink`], but unless `replace_unnamed`, refuses ([`OutputError::WouldReplace`]) to
/// replace what the caller did not name: a `faces.npy` or `colors.npy` sidecar that exists with other contents,
/// or a non-empty frame directory (a `.pvd`'s included). `path` itself, a file, is always replaced.
pub fn create_sink_with(
    path: &Path,
    frames: usize,
    nodes: usize,
    faces: Option<&[[u32; 3]]>,
    colors: Option<&[[u8; 3]]>,
    replace_unnamed: bool,
) -> Result<Box<dyn FrameSink>, OutputError> {
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("npy") => Ok(Box::new(NpySink::create(path, frames, nodes, faces, colors, replace_unnamed)?)),
        Some("pc2") => {
            let header = pc2::header(nodes, frames).ok_or_else(|| too_large_for_i32(path, ".pc2", frames, nodes))?;
            Ok(Box::new(RawSink::create(path, &header, frames, nodes, f32::to_le_bytes)?))
        }
        Some("mdd") => {
            let header = mdd::header(nodes, frames).ok_or_else(|| too_large_for_i32(path, ".mdd", frames, nodes))?;
            Ok(Box::new(RawSink::create(path, &header, frames, nodes, f32::to_be_bytes)?))
        }
        Some("pvd") => Ok(Box::new(PvdSink::create(path, frames, nodes, faces, colors, replace_unnamed)?)),
        _ if is_frame_dir(path) => {
            refuse_full_dir(path, path, replace_unnamed)?;
            Ok(Box::new(FrameDirSink::create(path, frames, nodes, PlyFrames::new(nodes, faces, colors))?))
        }
        _ => Err(OutputError::UnknownFormat(path.to_path_buf())),
    }
}

/// Unless `replace_unnamed`, refuses a frame directory `dir` that already holds files (for the
/// output `named`).
fn refuse_full_dir(dir: &Path, named: &Path, replace_unnamed: bool) -> Result<(), OutputError> {
    let non_empty = std::fs::read_dir(dir).is_ok_and(|mut d| d.next().is_some());
    if non_empty && !replace_unnamed {
        return Err(OutputError::WouldReplace { path: dir.to_path_buf(), named: named.to_path_buf() });
    }
    Ok(())
}

/// Whether [`create_sink`] writes a directory of `.ply` frames at `path`: it is a directory,
/// or has no extension.
fn is_frame_dir(path: &Path) -> bool {
    path.extension().is_none() || path.is_dir()
}

/// The error of a point-cache format whose counts are i32.
fn too_large_for_i32(path: &Path, format: &str, frames: usize, nodes: usize) -> OutputError {
    let reason = format!("{frames} frames of {nodes} nodes do not fit {format}'s i32 counts");
    OutputError::TooLarge { path: path.to_path_buf(), reason }
}

fn io_error(path: &Path) -> impl Fn(io::Error) -> OutputError + '_ {
    move |error| OutputError::Io { path: path.to_path_buf(), error }
}

/// Prefixes `e` with `path`, for errors from `write_frame`, which has only `io::Error`.
fn with_path(path: &Path, e: io::Error) -> io::Error {
    io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}

fn invalid(message: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, message)
}

/// Appends `positions` as little-endian f32 to `out`.
fn extend_f32_le(out: &mut Vec<u8>, positions: &[f32]) {
    out.extend(positions.iter().flat_map(|v| v.to_le_bytes()));
}

/// Counts frames against the number announced up front and checks each frame's length.
struct FrameCount {
    nodes: usize,
    written: usize,
    expected: usize,
}

/// Fails unless `positions` holds exactly `nodes` points.
fn check_frame_len(positions: &[f32], nodes: usize) -> io::Result<()> {
    if positions.len() != nodes * 3 {
        return Err(invalid(format!("frame of {} values, expected {} ({nodes} nodes)", positions.len(), nodes * 3)));
    }
    Ok(())
}

impl FrameCount {
    fn next(&mut self, positions: &[f32]) -> io::Result<()> {
        check_frame_len(positions, self.nodes)?;
        if self.written == self.expected {
            return Err(invalid(format!("more than the {} frames announced", self.expected)));
        }
        self.written += 1;
        Ok(())
    }

    fn finish(&self) -> io::Result<()> {
        if self.written != self.expected {
            return Err(invalid(format!(
                "{} frames written, {} announced",
                self.written, self.expected
            )));
        }
        Ok(())
    }
}

/// A file of raw f32 frames after a fixed header (`.npy`, `.pc2`, `.mdd`).
struct RawSink {
    path: PathBuf,
    out: AtomicFile,
    count: FrameCount,
    /// The format's byte order: `f32::to_le_bytes` or `f32::to_be_bytes`.
    to_bytes: fn(f32) -> [u8; 4],
    /// Reused encoding buffer: one frame.
    buf: Vec<u8>,
}

impl RawSink {
    fn create(
        path: &Path,
        header: &[u8],
        frames: usize,
        nodes: usize,
        to_bytes: fn(f32) -> [u8; 4],
    ) -> Result<RawSink, OutputError> {
        let mut out = AtomicFile::create(path).map_err(io_error(path))?;
        out.write_all(header).map_err(io_error(path))?;
        let count = FrameCount { nodes, written: 0, expected: frames };
        Ok(RawSink { path: path.to_path_buf(), out, count, to_bytes, buf: Vec::new() })
    }
}

impl FrameSink for RawSink {
    fn write_frame(&mut self, positions: &[f32]) -> io::Result<()> {
        self.count.next(positions)?;
        self.buf.clear();
        self.buf.extend(positions.iter().flat_map(|&v| (self.to_bytes)(v)));
        self.out.write_all(&self.buf).map_err(|e| with_path(&self.path, e))
    }

    fn finish(self: Box<Self>) -> io::Result<()> {
        self.count.finish()?;
        self.out.commit().map_err(|e| with_path(&self.path, e))
    }
}

/// `.npy` output, with `faces.npy` and `colors.npy` written beside it on creation and moved
/// into place on `finish`, before the positions.
struct NpySink {
    positions: RawSink,
    sidecars: Vec<AtomicFile>,
}

impl NpySink {
    fn create(
        path: &Path,
        frames: usize,
        nodes: usize,
        faces: Option<&[[u32; 3]]>,
        colors: Option<&[[u8; 3]]>,
        replace_unnamed: bool,
    ) -> Result<NpySink, OutputError> {
        // A sidecar that already holds these bytes (decoding twice into one directory) is not lost.
        let sidecar = |side: &Path, bytes: &[u8]| {
            if !replace_unnamed && side.exists() && std::fs::read(side).map_or(true, |old| old != bytes) {
                return Err(OutputError::WouldReplace { path: side.to_path_buf(), named: path.to_path_buf() });
            }
            prepared(side, bytes)
        };
        let mut sidecars = Vec::new();
        if let Some(faces) = faces {
            // int32, the type NumPy users and the datasets use; the reader also takes int64.
            if nodes > i32::MAX as usize {
                return Err(OutputError::TooLarge {
                    path: path.to_path_buf(),
                    reason: format!("{nodes} nodes do not fit int32 faces"),
                });
            }
            let mut bytes = npy::header("<i4", &[faces.len(), 3]);
            bytes.extend(faces.iter().flatten().flat_map(|&v| (v as i32).to_le_bytes()));
            sidecars.push(sidecar(&path.with_file_name("faces.npy"), &bytes)?);
        }
        if let Some(colors) = colors {
            let mut bytes = npy::header("|u1", &[colors.len(), 3]);
            bytes.extend(colors.iter().flatten());
            sidecars.push(sidecar(&path.with_file_name("colors.npy"), &bytes)?);
        }
        let positions = RawSink::create(path, &npy::header("<f4", &[frames, nodes, 3]), frames, nodes, f32::to_le_bytes)?;
        Ok(NpySink { positions, sidecars })
    }
}

impl FrameSink for NpySink {
    fn write_frame(&mut self, positions: &[f32]) -> io::Result<()> {
        self.positions.write_frame(positions)
    }

    fn finish(self: Box<Self>) -> io::Result<()> {
        // Check the frame count before any file moves into place.
        self.positions.count.finish()?;
        for side in self.sidecars {
            let path = side.path().to_path_buf();
            side.commit().map_err(|e| with_path(&path, e))?;
        }
        Box::new(self.positions).finish()
    }
}

/// A complete file, written to its temporary but not yet in place.
fn prepared(path: &Path, bytes: &[u8]) -> Result<AtomicFile, OutputError> {
    let mut file = AtomicFile::create(path).map_err(io_error(path))?;
    file.write_all(bytes).map_err(io_error(path))?;
    Ok(file)
}

/// The file format of a directory of frames: encodes one frame's file.
trait FrameEncoder {
    /// The frame files' extension, without the dot.
    const EXTENSION: &'static str;

    /// Appends the file of a frame with these `positions` to `out`.
    fn encode(&self, positions: &[f32], out: &mut Vec<u8>);
}

/// The name of frame `f`'s file in a frame directory.
fn frame_name(f: usize, extension: &str) -> String {
    format!("frame_{f:05}.{extension}")
}

/// A directory of frame files `frame_00000.EXT`, ..., filled under a temporary name and
/// renamed into place complete on `finish`.
struct FrameDirSink<E> {
    dir: AtomicDir,
    count: FrameCount,
    encoder: E,
    /// Reused encoding buffer: one file.
    buf: Vec<u8>,
}

impl<E: FrameEncoder> FrameDirSink<E> {
    fn create(path: &Path, frames: usize, nodes: usize, encoder: E) -> Result<FrameDirSink<E>, OutputError> {
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(io_error(parent))?;
        }
        let dir = AtomicDir::create(path).map_err(io_error(path))?;
        Ok(FrameDirSink { dir, count: FrameCount { nodes, written: 0, expected: frames }, encoder, buf: Vec::new() })
    }
}

impl<E: FrameEncoder> FrameSink for FrameDirSink<E> {
    fn write_frame(&mut self, positions: &[f32]) -> io::Result<()> {
        self.count.next(positions)?;
        self.buf.clear();
        self.encoder.encode(positions, &mut self.buf);
        // Inside the temporary directory: plain writes, made durable by the directory commit.
        let path = self.dir.dir().join(frame_name(self.count.written - 1, E::EXTENSION));
        let mut file = std::fs::File::create(&path).map_err(|e| with_path(&path, e))?;
        file.write_all(&self.buf).and_then(|()| file.sync_all()).map_err(|e| with_path(&path, e))
    }

    fn finish(self: Box<Self>) -> io::Result<()> {
        self.count.finish()?;
        let path = self.dir.path().to_path_buf();
        self.dir.commit().map_err(|e| with_path(&path, e))
    }
}

/// Binary little-endian `.ply` frames; header and faces are encoded once.
struct PlyFrames {
    colors: Option<Vec<[u8; 3]>>,
    header: Vec<u8>,
    /// The face element's bytes, the same in every frame.
    faces: Vec<u8>,
}

impl PlyFrames {
    fn new(nodes: usize, faces: Option<&[[u32; 3]]>, colors: Option<&[[u8; 3]]>) -> PlyFrames {
        let mut header = format!("ply\nformat binary_little_endian 1.0\ncomment written by crb\nelement vertex {nodes}\n");
        header += "property float x\nproperty float y\nproperty float z\n";
        if colors.is_some() {
            header += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
        }
        let mut face_bytes = Vec::new();
        if let Some(faces) = faces {
            header +=
                &format!("element face {}\nproperty list uchar uint vertex_indices\n", faces.len());
            for t in faces {
                face_bytes.push(3);
                face_bytes.extend(t.iter().flat_map(|v| v.to_le_bytes()));
            }
        }
        header += "end_header\n";
        PlyFrames { colors: colors.map(<[_]>::to_vec), header: header.into_bytes(), faces: face_bytes }
    }
}

impl FrameEncoder for PlyFrames {
    const EXTENSION: &'static str = "ply";

    fn encode(&self, positions: &[f32], out: &mut Vec<u8>) {
        out.extend_from_slice(&self.header);
        match &self.colors {
            Some(colors) => {
                for (p, c) in positions.chunks_exact(3).zip(colors) {
                    extend_f32_le(out, p);
                    out.extend_from_slice(c);
                }
            }
            None => extend_f32_le(out, positions),
        }
        out.extend_from_slice(&self.faces);
    }
}

/// XML PolyData (`.vtp`) frames, arrays inline as base64 with UInt64 size headers; everything
/// after the points (cells, colours) is encoded once.
struct VtpFrames {
    /// Up to and including the points array's opening tag.
    head: String,
    /// From the points array's closing tag to the end of the file.
    tail: String,
}

/// A `<DataArray>` element holding `bytes` of `ty` values, base64 with its size header.
fn vtp_array(ty: &str, name: &str, components: usize, bytes: &[u8]) -> String {
    format!(
        "        <DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{components}\" format=\"binary\">{}</DataArray>\n",
        base64_with_size(bytes)
    )
}

/// VTK's inline binary encoding: the byte count (UInt64, little-endian) and the bytes, base64.
fn base64_with_size(bytes: &[u8]) -> String {
    use base64::Engine as _;
    let mut data = (bytes.len() as u64).to_le_bytes().to_vec();
    data.extend_from_slice(bytes);
    base64::engine::general_purpose::STANDARD.encode(data)
}

impl VtpFrames {
    fn new(nodes: usize, faces: Option<&[[u32; 3]]>, colors: Option<&[[u8; 3]]>) -> VtpFrames {
        let int64 = |values: &mut dyn Iterator<Item = u64>| values.flat_map(u64::to_le_bytes).collect::<Vec<u8>>();
        // Triangles when there are faces, else one vertex cell per node (ParaView draws those).
        let (element, cells, connectivity, offsets) = match faces {
            Some(faces) => (
                "Polys",
                faces.len(),
                int64(&mut faces.iter().flatten().map(|&v| u64::from(v))),
                int64(&mut (1..=faces.len() as u64).map(|i| 3 * i)),
            ),
            None => ("Verts", nodes, int64(&mut (0..nodes as u64)), int64(&mut (1..=nodes as u64))),
        };
        let count_attr = if faces.is_some() { "NumberOfPolys" } else { "NumberOfVerts" };
        let mut head = String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <PolyData>\n");
        head += &format!("    <Piece NumberOfPoints=\"{nodes}\" {count_attr}=\"{cells}\">\n");
        if let Some(colors) = colors {
            head += "      <PointData Scalars=\"colors\">\n";
            head += &vtp_array("UInt8", "colors", 3, colors.as_flattened());
            head += "      </PointData>\n";
        }
        head += "      <Points>\n        <DataArray type=\"Float32\" Name=\"Points\" NumberOfComponents=\"3\" format=\"binary\">";
        let mut tail = String::from("</DataArray>\n      </Points>\n");
        tail += &format!("      <{element}>\n");
        tail += &vtp_array("Int64", "connectivity", 1, &connectivity);
        tail += &vtp_array("Int64", "offsets", 1, &offsets);
        tail += &format!("      </{element}>\n    </Piece>\n  </PolyData>\n</VTKFile>\n");
        VtpFrames { head, tail }
    }
}

impl FrameEncoder for VtpFrames {
    const EXTENSION: &'static str = "vtp";

    fn encode(&self, positions: &[f32], out: &mut Vec<u8>) {
        let mut points = Vec::with_capacity(positions.len() * 4);
        extend_f32_le(&mut points, positions);
        out.extend_from_slice(self.head.as_bytes());
        out.extend_from_slice(base64_with_size(&points).as_bytes());
        out.extend_from_slice(self.tail.as_bytes());
    }
}

/// A `.pvd` collection and the directory of `.vtp` frames it lists (`out.pvd` and `out/`):
/// the directory is moved into place first, then the `.pvd`.
struct PvdSink {
    frames: FrameDirSink<VtpFrames>,
    index: AtomicFile,
}

impl PvdSink {
    fn create(
        path: &Path,
        frames: usize,
        nodes: usize,
        faces: Option<&[[u32; 3]]>,
        colors: Option<&[[u8; 3]]>,
        replace_unnamed: bool,
    ) -> Result<PvdSink, OutputError> {
        let dir = pvd_frame_dir(path);
        refuse_full_dir(&dir, path, replace_unnamed)?;
        let dir_name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let text = pvd::collection((0..frames).map(|f| format!("{dir_name}/{}", frame_name(f, VtpFrames::EXTENSION))));
        let frames = FrameDirSink::create(&dir, frames, nodes, VtpFrames::new(nodes, faces, colors))?;
        let index = prepared(path, text.as_bytes())?;
        Ok(PvdSink { frames, index })
    }
}

/// Where a `.pvd`'s frames go: the directory named after it, without the extension.
fn pvd_frame_dir(path: &Path) -> PathBuf {
    path.with_extension("")
}

impl FrameSink for PvdSink {
    fn write_frame(&mut self, positions: &[f32]) -> io::Result<()> {
        self.frames.write_frame(positions)
    }

    fn finish(self: Box<Self>) -> io::Result<()> {
        Box::new(self.frames).finish()?;
        let path = self.index.path().to_path_buf();
        self.index.commit().map_err(|e| with_path(&path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::tests::temp_dir;
    use crate::input::{load, InputOptions};
    use crate::scene::Scene;

    fn scene() -> Scene {
        let (frames, nodes) = (3, 4);
        Scene {
            frames,
            nodes,
            positions: (0..frames * nodes * 3).map(|i| i as f32 * 0.25 - 1.0).collect(),
            faces: Some(vec![[0, 1, 2], [2, 3, 0]]),
            colors: Some(vec![[1, 2, 3], [4, 5, 6], [7, 8, 9], [10, 11, 12]]),
            frame_rate: 30.0,
            ..Scene::default()
        }
    }

    fn write(scene: &Scene, path: &Path) {
        let mut sink = create_sink(
            path,
            scene.frames,
            scene.nodes,
            scene.faces.as_deref(),
            scene.colors.as_deref(),
        )
        .unwrap();
        for f in 0..scene.frames {
            sink.write_frame(scene.frame(f)).unwrap();
        }
        sink.finish().unwrap();
    }

    #[test]
    fn npy_round_trips_with_faces_and_colors() {
        let (dir, s) = (temp_dir("out-npy"), scene());
        write(&s, &dir.join("decoded.npy"));
        let back = load(&dir.join("decoded.npy"), &InputOptions::default()).unwrap();
        assert_eq!((back.frames, back.nodes, &back.positions), (s.frames, s.nodes, &s.positions));
        assert_eq!((back.faces, back.colors), (s.faces, s.colors));
    }

    #[test]
    fn pc2_round_trips() {
        let (dir, s) = (temp_dir("out-pc2"), scene());
        write(&s, &dir.join("decoded.pc2"));
        let back = load(&dir.join("decoded.pc2"), &InputOptions::default()).unwrap();
        assert_eq!((back.frames, back.nodes, &back.positions), (s.frames, s.nodes, &s.positions));
    }

    #[test]
    fn mdd_round_trips_byte_for_byte() {
        let (dir, s) = (temp_dir("out-mdd"), scene());
        let original = dir.join("original.mdd");
        std::fs::write(&original, crate::input::mdd::tests::mdd(s.nodes, s.frames, &s.positions)).unwrap();
        let back = load(&original, &InputOptions::default()).unwrap();
        assert_eq!((back.frames, back.nodes, &back.positions), (s.frames, s.nodes, &s.positions));
        write(&back, &dir.join("decoded.mdd"));
        assert_eq!(std::fs::read(dir.join("decoded.mdd")).unwrap(), std::fs::read(&original).unwrap());
    }

    #[test]
    fn ply_directory_round_trips_with_faces_and_colors() {
        let (dir, s) = (temp_dir("out-ply"), scene());
        let frames = dir.join("frames");
        write(&s, &frames);
        assert!(frames.join("frame_00002.ply").is_file());
        let back = load(&frames, &InputOptions::default()).unwrap();
        assert_eq!((back.frames, back.nodes, &back.positions), (s.frames, s.nodes, &s.positions));
        assert_eq!((&back.faces, &back.colors), (&s.faces, &s.colors));
        let mut plain = s.clone();
        (plain.faces, plain.colors) = (None, None);
        write(&plain, &dir.join("plain"));
        let back = load(&dir.join("plain/*.ply"), &InputOptions::default()).unwrap();
        assert_eq!((&back.positions, back.faces, back.colors), (&s.positions, None, None));
    }

    #[test]
    fn pvd_round_trips_through_scene_and_back() {
        let (dir, s) = (temp_dir("out-pvd"), scene());
        write(&s, &dir.join("a.pvd"));
        assert!(dir.join("a/frame_00002.vtp").is_file());
        let back = load(&dir.join("a.pvd"), &InputOptions::default()).unwrap();
        assert_eq!((back.frames, back.nodes, &back.positions), (s.frames, s.nodes, &s.positions));
        assert_eq!((&back.faces, &back.colors), (&s.faces, &s.colors));
        write(&back, &dir.join("b.pvd"));
        let again = load(&dir.join("b.pvd"), &InputOptions::default()).unwrap();
        let fields = |s: &Scene| (s.frames, s.nodes, s.positions.clone(), s.faces.clone(), s.colors.clone());
        assert_eq!(fields(&again), fields(&back));
        // Without faces the frames hold one vertex per node, and read back as points only.
        let mut plain = s.clone();
        (plain.faces, plain.colors) = (None, None);
        write(&plain, &dir.join("plain.pvd"));
        let back = load(&dir.join("plain.pvd"), &InputOptions::default()).unwrap();
        assert_eq!((&back.positions, back.faces, back.colors), (&s.positions, None, None));
        // A non-empty frame directory is not replaced unless asked.
        let err = create_sink_with(&dir.join("a.pvd"), 1, 4, None, None, false).err().unwrap();
        assert!(matches!(err, OutputError::WouldReplace { .. }), "{err}");
    }

    #[test]
    fn unfinished_pvd_leaves_nothing() {
        let dir = temp_dir("out-pvd-unfinished");
        let mut sink = create_sink(&dir.join("a.pvd"), 2, 4, None, None).unwrap();
        sink.write_frame(&[0.0; 12]).unwrap();
        assert!(sink.finish().is_err());
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert!(left.is_empty(), "{left:?}");
    }

    #[test]
    fn wrong_frame_length_and_count_are_refused() {
        let dir = temp_dir("out-count");
        let mut sink = create_sink(&dir.join("a.npy"), 2, 4, None, None).unwrap();
        assert_eq!(sink.write_frame(&[0.0; 11]).unwrap_err().kind(), io::ErrorKind::InvalidInput);
        sink.write_frame(&[0.0; 12]).unwrap();
        let message = sink.finish().unwrap_err().to_string();
        assert!(message.contains("1 frames written, 2 announced"), "{message}");
        let mut sink = create_sink(&dir.join("a.pc2"), 1, 4, None, None).unwrap();
        sink.write_frame(&[0.0; 12]).unwrap();
        assert!(sink.write_frame(&[0.0; 12]).is_err());
        let mut sink = create_sink(&dir.join("a.mdd"), 2, 4, None, None).unwrap();
        sink.write_frame(&[0.0; 12]).unwrap();
        assert!(sink.finish().unwrap_err().to_string().contains("1 frames written, 2 announced"));
    }

    #[test]
    fn unknown_output_extension_is_refused() {
        let dir = temp_dir("out-unknown");
        let err = create_sink(&dir.join("a.obj"), 1, 1, None, None).err().unwrap();
        assert!(err.to_string().contains("a.obj: unknown output format"), "{err}");
    }
}
