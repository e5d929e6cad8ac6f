//! Input readers: a file, a directory or a glob of per-frame files in, a validated [`Scene`] out.
//!
//! Formats, chosen by [`load`] from the path:
//! - `.npy`: float32 or float64 `[frames, nodes, 3]`, with `faces.npy` and `colors.npy` picked up
//!   from the same directory;
//! - `.pc2`: Blender / 3ds Max point caches, faces and colours from an optional `.obj` topology;
//!   `.mdd` (LightWave / Blender) point caches likewise;
//! - `.glb` / `.gltf`: the animated meshes of a glTF 2.0 scene, sampled at the frame rate
//!   (skinning and morph targets evaluated in world space, [`gltf`](self::gltf) module);
//! - a directory or a glob pattern of per-frame `.ply` or `.obj` files, in natural order
//!   (`frame2` before `frame10`), faces and colours taken from the first frame;
//! - a `.zip` of per-frame `.ply` or `.obj` files, likewise ([`zip`](self::zip) module);
//! - VTK frames likewise: a directory or glob of legacy `.vtk` or XML `.vtu` / `.vtp` files, one
//!   such file, or a `.pvd` collection listing them by timestep (see [`vtk`] and [`pvd`]).
//!
//! Every reader is safe for untrusted input: bad files give an [`InputError`] naming the file
//! (and the frame and node where that applies), never a panic, and no buffer is sized from a
//! header count before that count has been checked against the file's size.
//!
//! The checks every format shares live here, written once: node counts equal across frames,
//! finite coordinates, face indices in range, one colour per node.

mod gltf;
mod gltf_codecs;
pub(crate) mod mdd;
pub(crate) mod npy;
mod obj;
pub(crate) mod pc2;
mod ply;
pub(crate) mod pvd;
mod vtk;
mod vtk_appended;
mod vtk_legacy;
mod zip;

use std::cmp::Ordering;
use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};

use crate::scene::Scene;

/// Frame rate given to scenes whose files do not store one (none of the formats read here do).
pub const DEFAULT_FRAME_RATE: f32 = 30.0;

/// Options for [`load`]. `Default` gives no overrides and [`DEFAULT_FRAME_RATE`].
#[derive(Clone, Debug, Default)]
pub struct InputOptions {
    /// An int32 or int64 `[F, 3]` `.npy` of triangles, replacing any faces the input has (for
    /// `.npy` input, `faces.npy` beside it is used when this and `topology` are `None`).
    pub faces: Option<PathBuf>,
    /// A uint8 `[nodes, 3]` `.npy` of RGB colours, replacing any colours the input has (for
    /// `.npy` input, `colors.npy` beside it is used when this and `topology` are `None`).
    pub colors: Option<PathBuf>,
    /// An `.obj` whose faces (and `v x y z r g b` colours) are given to the scene; its vertex
    /// count must equal the node count. Meant for `.pc2` caches, which hold positions only.
    /// `faces` and `colors`, when also given, win over it.
    pub topology: Option<PathBuf>,
    /// Playback rate in frames per second; [`DEFAULT_FRAME_RATE`] when `None`. A `.pc2` header's
    /// `sampleRate` is the step between samples in frames, not a rate, so it is not used.
    pub frame_rate: Option<f32>,
    /// Which animations of a `.glb` / `.gltf` play; the first by default. Other formats hold
    /// one motion, and refuse any other choice.
    pub animation: AnimationChoice,
    /// Refuse what a file names outside itself (a glTF buffer's relative uri): set by a server,
    /// whose uploads sit beside other people's files.
    pub self_contained: bool,
}

/// Which animations of a glTF file play (glTF files often hold several clips that drive the
/// same joints, such as walk and run, which only make sense one at a time).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum AnimationChoice {
    /// The file's first animation; none, and so one still frame, when it has none.
    #[default]
    First,
    /// Every animation at once from time 0, each holding its last key after it ends, sampled
    /// over the longest; where two drive the same target, the later in the file wins.
    All,
    /// The animation of this name or, when none has the name and it is a number, of this index
    /// (from 0, in file order).
    Named(String),
}

impl std::str::FromStr for AnimationChoice {
    type Err = std::convert::Infallible;

    /// `all` is [`AnimationChoice::All`]; anything else a name or index.
    fn from_str(s: &str) -> std::result::Result<AnimationChoice, Self::Err> {
        Ok(if s == "all" { AnimationChoice::All } else { AnimationChoice::Named(s.to_owned()) })
    }
}

/// One animation of a glTF file, as [`animations`] lists it.
#[derive(Clone, Debug, PartialEq)]
pub struct AnimationInfo {
    /// Its index in the file, from 0.
    pub index: usize,
    /// Its name, when the file gives one.
    pub name: Option<String>,
    /// Its last key time, seconds.
    pub duration: f64,
}

impl std::fmt::Display for AnimationInfo {
    /// `0 "Walk" (1.25 s)`, or `0 (unnamed, 1.25 s)`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Key times are float32: their shortest form is the one the file's author wrote.
        let duration = self.duration as f32;
        match &self.name {
            Some(name) => write!(f, "{} {name:?} ({duration} s)", self.index),
            None => write!(f, "{} (unnamed, {duration} s)", self.index),
        }
    }
}

/// The animations of the `.glb` or `.gltf` file at `path`, in file order (what
/// [`AnimationChoice`] picks from). Other formats are refused. Safe for untrusted input.
pub fn animations(path: &Path) -> Result<Vec<AnimationInfo>> {
    match extension(path).as_deref() {
        Some("glb" | "gltf") => gltf::animations(path),
        _ => Err(InputError::new(path, InputErrorKind::Unsupported("only .glb and .gltf files hold animations".into()))),
    }
}

/// An error from [`load`]: which file, and what is wrong with it. Match on [`InputError::kind`].
///
/// The message is complete on its own (it includes any I/O error's text), so no `source` is
/// chained that would repeat it.
#[derive(Debug, thiserror::Error)]
#[error("{}: {kind}", path.display())]
pub struct InputError {
    path: PathBuf,
    kind: InputErrorKind,
}

impl InputError {
    pub(crate) fn new(path: impl Into<PathBuf>, kind: InputErrorKind) -> InputError {
        InputError { path: path.into(), kind }
    }

    /// The file (or directory, or pattern) at fault.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// What is wrong with it.
    pub fn kind(&self) -> &InputErrorKind {
        &self.kind
    }
}

/// What went wrong reading an input. Messages are lower case and say where in the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum InputErrorKind {
    /// The file could not be opened or read.
    #[error("cannot read: {0}")]
    Io(io::Error),
    /// The file has no bytes at all.
    #[error("empty file")]
    Empty,
    /// The file ends before the data its header announced (the payload says what was cut).
    #[error("truncated: {0}")]
    Truncated(String),
    /// Bytes follow the data the header announced.
    #[error("{0} trailing bytes after the data the header announces")]
    TrailingBytes(u64),
    /// The file breaks its format (the payload says how and where).
    #[error("{0}")]
    Malformed(String),
    /// The file is valid, but holds a layout or type crb does not read (the payload says which).
    #[error("unsupported: {0}")]
    Unsupported(String),
    /// The scene would have no frames.
    #[error("no frames")]
    NoFrames,
    /// The scene would have no nodes.
    #[error("no nodes")]
    NoNodes,
    /// A frame's node count differs from the first frame's.
    #[error("frame {frame} has {found} nodes, but frame 0 has {expected}")]
    NodeCount {
        /// Frame index, from 0.
        frame: usize,
        /// Nodes in that frame.
        found: usize,
        /// Nodes in frame 0.
        expected: usize,
    },
    /// A mesh file's element count does not match the node count.
    #[error("has {found} {what}, but the scene has {expected} nodes")]
    MeshCount {
        /// What was counted ("colours", "vertices").
        what: &'static str,
        /// How many the file has.
        found: usize,
        /// Nodes in the scene.
        expected: usize,
    },
    /// A coordinate is NaN or infinite (after narrowing to float32).
    #[error("frame {frame}, node {node}: non-finite coordinate {value}")]
    NotFinite {
        /// Frame index, from 0.
        frame: usize,
        /// Node index, from 0.
        node: usize,
        /// The offending value.
        value: f32,
    },
    /// A face refers to a node that does not exist.
    #[error("face {face} refers to node {index}, but there are only {nodes} nodes")]
    FaceIndex {
        /// Triangle index, from 0 (after polygons are split into triangles).
        face: usize,
        /// Node index it holds, from 0.
        index: u32,
        /// Nodes in the scene.
        nodes: usize,
    },
    /// The animation asked for ([`AnimationChoice::Named`]) is not in the file.
    #[error("no animation named {requested:?} ({available})")]
    NoSuchAnimation {
        /// The name or index asked for.
        requested: String,
        /// The animations the file has, listed for the message ("the animations 0 \"Walk\"
        /// (1.25 s), ..." or "no animations").
        available: String,
    },
    /// The path names no format crb reads.
    #[error(
        "unknown input format (expected .npy, .pc2, .mdd, .pvd, .glb, .gltf, a directory, a glob or a .zip of .ply or .obj frames, or a directory or a glob of .vtk, .vtu, .vtp, .pvtu or .pvtp frames)"
    )]
    UnknownFormat,
}

impl From<io::Error> for InputErrorKind {
    fn from(e: io::Error) -> InputErrorKind {
        InputErrorKind::Io(e)
    }
}

/// Short for the result every reader returns.
type Result<T> = std::result::Result<T, InputError>;

/// One frame of a per-frame format (`.ply`, `.obj`), as its reader returns it.
struct Frame {
    /// `[x, y, z, ...]`, one triple per node.
    positions: Vec<f32>,
    faces: Option<Vec<[u32; 3]>>,
    colors: Option<Vec<[u8; 3]>>,
    /// Largest |x - f32(x)| over the coordinates, with x as written in the file.
    narrowing_error: f64,
}

/// Frames and nodes the scene at `path` would be read into, found without reading it whole:
/// what a server checks of an upload before queueing it. A `.npy` or `.pc2` from its header
/// alone (checked against the file's size); a `.zip` of frames from its directory and its first
/// frame's header; a `.glb` or `.gltf` from its document, meshes and animations as `opts`
/// choose them (`animation`, `frame_rate`), without sampling them, within the reader's budget.
/// Other formats need their frames parsed and answer `UnknownFormat`.
pub fn shape(path: &Path, opts: &InputOptions) -> Result<(usize, usize)> {
    match extension(path).as_deref() {
        Some("glb" | "gltf") => gltf::shape(path, opts),
        _ if opts.animation != AnimationChoice::First => Err(animation_outside_gltf(path)),
        Some("npy") => npy::positions_shape(path),
        Some("pc2") => pc2::shape(path),
        Some("zip") => zip::shape(path),
        _ => Err(InputError::new(path, InputErrorKind::UnknownFormat)),
    }
}

/// The node count of a per-frame `.ply` or `.obj` file named `name` (its extension says which),
/// from a reader over its bytes, reading no more than that needs: the PLY header, checked as
/// [`load`] checks it, or the OBJ's `v` lines, unparsed. For checks before the full read (the
/// service's upload check); [`load`] still validates everything.
pub fn frame_nodes(name: &str, text: impl io::BufRead) -> std::result::Result<usize, InputErrorKind> {
    match extension(Path::new(name)).as_deref() {
        Some("ply") => ply::vertex_count(text),
        Some("obj") => Ok(obj::vertex_count(text)?),
        _ => Err(InputErrorKind::UnknownFormat),
    }
}

/// Checks a frame rate a user asked for (`--fps`, `frame_rate=`): a positive, finite number of
/// frames per second. The message leaves out the option's name, which each front end spells
/// its own way.
pub fn check_frame_rate(rate: f32) -> std::result::Result<f32, String> {
    if rate > 0.0 && rate.is_finite() {
        Ok(rate)
    } else {
        Err(format!("must be a positive number of frames per second, not {rate}"))
    }
}

/// The error for a file at `path` that breaks its format's rules in a way `msg` says.
fn malformed(path: &Path, msg: impl Into<String>) -> InputError {
    InputError::new(path, InputErrorKind::Malformed(msg.into()))
}

/// The error for a valid file at `path` holding what crb does not read (`msg` says what).
fn unsupported(path: &Path, msg: impl Into<String>) -> InputError {
    InputError::new(path, InputErrorKind::Unsupported(msg.into()))
}

/// The error for an animation chosen in a file of another format than glTF.
fn animation_outside_gltf(path: &Path) -> InputError {
    unsupported(path, "an animation can only be chosen in .glb and .gltf files")
}

/// Reads the scene at `path`, detecting its format from the path (see the [module docs](self)).
///
/// Returns a scene with at least one frame and one node, finite coordinates, face indices below
/// the node count and exactly one colour per node; faces are `None` rather than empty.
/// Safe for untrusted input: every problem is an [`InputError`] naming the file.
pub fn load(path: &Path, opts: &InputOptions) -> Result<Scene> {
    let mut scene =
        Scene { frame_rate: opts.frame_rate.unwrap_or(DEFAULT_FRAME_RATE), ..Scene::default() };
    let mut faces_path = path.to_path_buf();
    let mut colors_path = path.to_path_buf();
    let mut companion_faces = None;
    let mut companion_colors = None;
    let gltf_input = matches!(extension(path).as_deref(), Some("glb" | "gltf"));
    if opts.animation != AnimationChoice::First && !gltf_input {
        return Err(animation_outside_gltf(path));
    }
    // The file each frame came from, for error messages: one for single-file formats.
    let sources = if path.is_dir() || (!path.exists() && is_glob(path)) {
        let files = frame_files(path)?;
        load_frames(&files, &mut scene)?;
        files
    } else if extension(path).as_deref() == Some("pvd") {
        let files = pvd::read(path)?;
        load_frames(&files, &mut scene)?;
        files
    } else if extension(path).as_deref() == Some("zip") {
        zip::read(path, &mut scene)?
    } else {
        match extension(path).as_deref() {
            Some("npy") => {
                npy::read_positions(path, &mut scene)?;
                // An explicit topology wins over files that merely lie beside the input.
                if opts.topology.is_none() {
                    companion_faces = Some(path.with_file_name("faces.npy"));
                    companion_colors = Some(path.with_file_name("colors.npy"));
                }
            }
            Some("pc2") => pc2::read(path, &mut scene)?,
            Some("mdd") => mdd::read(path, &mut scene)?,
            Some("glb" | "gltf") => gltf::read(path, &mut scene, opts)?,
            Some("ply" | "obj" | "vtk" | "vtu" | "vtp" | "pvtu" | "pvtp") => load_frames(&[path.to_path_buf()], &mut scene)?,
            _ => return Err(unknown_format(path)),
        }
        vec![path.to_path_buf()]
    };
    let source = |f: usize| sources[f.min(sources.len() - 1)].as_path();
    if scene.frames == 0 {
        return Err(InputError::new(source(0), InputErrorKind::NoFrames));
    }
    if scene.nodes == 0 {
        return Err(InputError::new(source(0), InputErrorKind::NoNodes));
    }
    for f in 0..scene.frames {
        check_finite(source(f), f, scene.frame(f))?;
        // Mapped positions: the frame is read again when encoding starts, not soon.
        scene.positions.release(f * scene.nodes * 3..(f + 1) * scene.nodes * 3);
    }
    if let Some(topology) = &opts.topology {
        let mesh = obj::read(topology)?;
        let vertices = mesh.positions.len() / 3;
        if vertices != scene.nodes {
            let kind = mesh_count("vertices", vertices, scene.nodes);
            return Err(InputError::new(topology, kind));
        }
        (scene.faces, scene.colors) = (mesh.faces, mesh.colors);
        faces_path.clone_from(topology);
        colors_path.clone_from(topology);
    }
    // Companions are optional, so a missing one is no error; an override that is missing is.
    let faces_file = opts.faces.clone().or(companion_faces.filter(|p| p.is_file()));
    if let Some(file) = faces_file {
        scene.faces = Some(npy::read_faces(&file)?);
        faces_path = file;
    }
    let colors_file = opts.colors.clone().or(companion_colors.filter(|p| p.is_file()));
    if let Some(file) = colors_file {
        scene.colors = Some(npy::read_colors(&file)?);
        colors_path = file;
    }
    if scene.faces.as_ref().is_some_and(Vec::is_empty) {
        scene.faces = None;
    }
    if let Some(faces) = &scene.faces {
        check_faces(&faces_path, faces, scene.nodes)?;
    }
    if let Some(colors) = &scene.colors {
        if colors.len() != scene.nodes {
            let kind = mesh_count("colours", colors.len(), scene.nodes);
            return Err(InputError::new(colors_path, kind));
        }
    }
    Ok(scene)
}

/// Reads per-frame files in the given order into `scene`; mesh data comes from the first.
fn load_frames(files: &[PathBuf], scene: &mut Scene) -> Result<()> {
    for (f, file) in files.iter().enumerate() {
        let frame = match extension(file).as_deref() {
            Some("ply") => ply::read(file)?,
            Some("obj") => obj::read(file)?,
            Some("vtk" | "vtu" | "vtp") => vtk::read(file, f == 0)?,
            Some("pvtu" | "pvtp") => vtk::read_parallel(file, f == 0)?,
            _ => return Err(unknown_format(file)),
        };
        let nodes = frame.positions.len() / 3;
        if f == 0 {
            scene.nodes = nodes;
            // Sized from the files at hand, not a header; if it cannot be had, the frames
            // still arrive one by one.
            if let Some(n) = files.len().checked_mul(nodes * 3) {
                let _ = scene.positions.to_mut().try_reserve_exact(n);
            }
            scene.faces = frame.faces;
            scene.colors = frame.colors;
        } else if nodes != scene.nodes {
            let kind = InputErrorKind::NodeCount { frame: f, found: nodes, expected: scene.nodes };
            return Err(InputError::new(file, kind));
        }
        scene.positions.to_mut().extend_from_slice(&frame.positions);
        scene.narrowing_error = scene.narrowing_error.max(frame.narrowing_error);
        scene.frames += 1;
    }
    Ok(())
}

/// The frame files of a directory (its `.ply`, `.obj` or VTK files) or of a glob pattern
/// (every match, which must all be of one of these), in natural order.
fn frame_files(path: &Path) -> Result<Vec<PathBuf>> {
    let io_error = |e: io::Error| InputError::new(path, InputErrorKind::Io(e));
    let mut files = Vec::new();
    if path.is_dir() {
        let mut unread = None;
        for entry in std::fs::read_dir(path).map_err(io_error)? {
            let file = entry.map_err(io_error)?.path();
            if !file.is_file() {
                continue;
            }
            match extension(&file).as_deref() {
                Some("ply" | "obj" | "vtk" | "vtu" | "vtp" | "pvtu" | "pvtp") => files.push(file),
                Some(ext) => unread = unread.or_else(|| vtk::unread_type(ext)),
                None => {}
            }
        }
        // The pieces of parallel files lie beside them: the parallel files are the frames.
        if files.iter().any(|f| matches!(extension(f).as_deref(), Some("pvtu" | "pvtp"))) {
            files.retain(|f| matches!(extension(f).as_deref(), Some("pvtu" | "pvtp")));
        }
        if let (true, Some(message)) = (files.is_empty(), unread) {
            return Err(InputError::new(path, InputErrorKind::Unsupported(format!("no frames crb reads: {message}"))));
        }
    } else {
        let pattern = path.to_string_lossy();
        let matches = glob::glob(&pattern).map_err(|e| {
            InputError::new(path, InputErrorKind::Malformed(format!("bad glob pattern: {e}")))
        })?;
        for file in matches {
            let file = file.map_err(|e| {
                let at = e.path().to_path_buf();
                InputError::new(at, InputErrorKind::Io(e.into()))
            })?;
            if file.is_file() {
                files.push(file);
            }
        }
    }
    if files.is_empty() {
        return Err(InputError::new(path, InputErrorKind::NoFrames));
    }
    let first = extension(&files[0]);
    if let Some(other) = files.iter().find(|f| extension(f) != first) {
        let kind = InputErrorKind::Unsupported(format!(
            "frames must all be .ply or all be .obj (or all one VTK format), but {} differs from {}",
            other.display(),
            files[0].display()
        ));
        return Err(InputError::new(path, kind));
    }
    files.sort_by(|a, b| natural_cmp(&a.to_string_lossy(), &b.to_string_lossy()));
    Ok(files)
}

/// The error for a file of a format crb does not read: what it is and what to convert it to,
/// for the VTK types that people try, else [`InputErrorKind::UnknownFormat`].
fn unknown_format(path: &Path) -> InputError {
    let kind = match extension(path).as_deref().and_then(vtk::unread_type) {
        Some(message) => InputErrorKind::Unsupported(message),
        None => InputErrorKind::UnknownFormat,
    };
    InputError::new(path, kind)
}

/// Lower-cased extension of `path`, if it has one.
fn extension(path: &Path) -> Option<String> {
    path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase())
}

/// Whether `path` is a glob pattern rather than a file name.
fn is_glob(path: &Path) -> bool {
    path.to_string_lossy().contains(['*', '?', '['])
}

/// Compares names so that runs of digits compare as numbers: `frame2` < `frame10`. Equal numbers
/// with different zero padding fall back to plain comparison so the order stays total.
fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (mut x, mut y) = (a.as_bytes(), b.as_bytes());
    while let (Some(&cx), Some(&cy)) = (x.first(), y.first()) {
        if cx.is_ascii_digit() && cy.is_ascii_digit() {
            let dx = x.iter().take_while(|c| c.is_ascii_digit()).count();
            let dy = y.iter().take_while(|c| c.is_ascii_digit()).count();
            let trim = |s: &[u8]| s.iter().position(|&c| c != b'0').map_or(0, |p| s.len() - p);
            let (nx, ny) = (&x[dx - trim(&x[..dx])..dx], &y[dy - trim(&y[..dy])..dy]);
            // Without leading zeros, the longer run is the bigger number.
            let order = nx.len().cmp(&ny.len()).then_with(|| nx.cmp(ny));
            if order != Ordering::Equal {
                return order;
            }
            (x, y) = (&x[dx..], &y[dy..]);
        } else {
            if cx != cy {
                return cx.cmp(&cy);
            }
            (x, y) = (&x[1..], &y[1..]);
        }
    }
    x.len().cmp(&y.len()).then_with(|| a.cmp(b))
}

/// Opens `path` for reading and returns it with its length, which is never 0.
fn open(path: &Path) -> Result<(File, u64)> {
    let io_error = |e: io::Error| InputError::new(path, InputErrorKind::Io(e));
    let file = File::open(path).map_err(io_error)?;
    let len = file.metadata().map_err(io_error)?.len();
    if len == 0 {
        return Err(InputError::new(path, InputErrorKind::Empty));
    }
    Ok((file, len))
}

/// Reads all of `path`, which must not be empty.
fn read_all(path: &Path) -> Result<Vec<u8>> {
    let bytes = std::fs::read(path).map_err(|e| InputError::new(path, e.into()))?;
    if bytes.is_empty() {
        return Err(InputError::new(path, InputErrorKind::Empty));
    }
    Ok(bytes)
}

/// Fails on the first NaN or infinite coordinate of frame `frame` (`positions` is that frame).
fn check_finite(path: &Path, frame: usize, positions: &[f32]) -> Result<()> {
    match positions.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => {
            let kind = InputErrorKind::NotFinite { frame, node: i / 3, value: positions[i] };
            Err(InputError::new(path, kind))
        }
    }
}

/// Fails on the first face corner that is not a node index.
fn check_faces(path: &Path, faces: &[[u32; 3]], nodes: usize) -> Result<()> {
    bad_face_index(faces, nodes).map_or(Ok(()), |kind| Err(InputError::new(path, kind)))
}

/// The first face corner that is not a node index, as the error it makes.
pub fn bad_face_index(faces: &[[u32; 3]], nodes: usize) -> Option<InputErrorKind> {
    faces.iter().enumerate().find_map(|(face, t)| t.iter().find(|&&v| v as usize >= nodes).map(|&index| InputErrorKind::FaceIndex { face, index, nodes }))
}

fn mesh_count(what: &'static str, found: usize, expected: usize) -> InputErrorKind {
    InputErrorKind::MeshCount { what, found, expected }
}

/// Narrows `v` to float32, keeping the largest change seen in `error`.
#[inline]
fn narrow(v: f64, error: &mut f64) -> f32 {
    let n = v as f32;
    *error = error.max((v - f64::from(n)).abs());
    n
}

/// Splits each polygon of `corners` into a fan of triangles around its first corner.
fn fan(corners: &[u32], out: &mut Vec<[u32; 3]>) {
    if let Some((&first, rest)) = corners.split_first() {
        out.extend(rest.windows(2).map(|w| [first, w[0], w[1]]));
    }
}

thread_local! {
    /// Set while [`quietly`] runs on this thread: a dependency's panics are expected, and caught.
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f`, which calls a parser crate that trusts its input in places (vtkio, gltf), turning a
/// panic into `None`. A hook, installed once, stays silent for a panic raised inside a
/// dependency's source on a thread inside `quietly`: the reader turns it into an error, and the
/// panic message would only repeat the error in worse words. Every other panic, crb's own
/// included (a bug, caught all the same), goes to the hook that was there before, which prints
/// it, or under a fuzzer reports it.
fn quietly<T>(f: impl FnOnce() -> T) -> Option<T> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            // Dependencies are built from cargo's registry or git checkouts, or a vendor folder.
            let file = info.location().map_or("", |l| l.file());
            let dependency = ["/registry/src/", "/git/checkouts/", "vendor/"].iter().any(|d| file.contains(d));
            if !(dependency && QUIET.with(std::cell::Cell::get)) {
                previous(info);
            }
        }));
    });
    let was = QUIET.with(|q| q.replace(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    QUIET.with(|q| q.set(was));
    result.ok()
}

/// Bytes converted per read, so a big point cache is never held twice in memory.
const CHUNK_BYTES: usize = 1 << 20;

/// Reads `len` bytes (a multiple of 4, at most what the file holds) from `reader` as f32 in the
/// byte order of `from_bytes`, a chunk at a time, into a vector allocated once.
pub(super) fn read_f32s(reader: &mut impl io::Read, len: usize, from_bytes: fn([u8; 4]) -> f32) -> io::Result<Vec<f32>> {
    let mut values = Vec::with_capacity(len / 4);
    let mut buf = vec![0u8; CHUNK_BYTES.min(len)];
    let mut left = len;
    while left > 0 {
        let chunk = &mut buf[..left.min(CHUNK_BYTES)];
        reader.read_exact(chunk)?;
        values.extend(chunk.chunks_exact(4).map(|b| from_bytes([b[0], b[1], b[2], b[3]])));
        left -= chunk.len();
    }
    Ok(values)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A fresh, empty directory under the system temp dir, unique to this test.
    pub(crate) fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("crb-input-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// Asserts that `result` failed with a message containing every one of `parts`.
    pub(crate) fn assert_err<T>(result: Result<T>, parts: &[&str]) {
        let Err(e) = result else { panic!("expected an error mentioning {parts:?}") };
        let message = e.to_string();
        for part in parts {
            assert!(message.contains(part), "{message:?} does not mention {part:?}");
        }
    }

    /// An ascii PLY of `nodes` points at `(i + k, 0, 0)`, with one triangle when `nodes` >= 3.
    fn ascii_ply(nodes: usize, k: f32) -> String {
        let mut s = format!("ply\nformat ascii 1.0\nelement vertex {nodes}\nproperty float x\nproperty float y\nproperty float z\n");
        let faces = usize::from(nodes >= 3);
        s += &format!("element face {faces}\nproperty list uchar int vertex_indices\nend_header\n");
        for i in 0..nodes {
            s += &format!("{} 0 0\n", i as f32 + k);
        }
        if faces == 1 {
            s += "3 0 1 2\n";
        }
        s
    }

    #[test]
    fn frame_nodes_reads_a_ply_header_or_counts_obj_vertices() {
        let ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 251\nproperty float x\nend_header\n\x00\x01";
        assert_eq!(frame_nodes("f.PLY", &ply[..]).unwrap(), 251);
        assert!(frame_nodes("f.ply", &b"ply\nend_header\n"[..]).is_err());
        assert!(frame_nodes("f.ply", &b"ply\nformat ascii 1.0\nelement face 2\nproperty list uchar int vertex_index\nend_header\n"[..]).is_err());
        assert_eq!(frame_nodes("f.obj", &b"# x\nv 0 0 0\nvn 0 0 1\nv\t1 0 0\nf 1 2 3\n"[..]).unwrap(), 2);
        assert!(matches!(frame_nodes("f.vtk", &b""[..]), Err(InputErrorKind::UnknownFormat)));
    }

    #[test]
    fn natural_order_puts_frame2_before_frame10() {
        let mut names = vec!["f10.ply", "f2.ply", "f1.ply", "f002.ply", "g.ply", "f.ply"];
        names.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(names, ["f.ply", "f1.ply", "f002.ply", "f2.ply", "f10.ply", "g.ply"]);
    }

    #[test]
    fn directory_of_ply_frames_loads_in_natural_order() {
        let dir = temp_dir("dir-order");
        for f in [10, 2, 1] {
            std::fs::write(dir.join(format!("frame{f}.ply")), ascii_ply(4, f as f32)).unwrap();
        }
        std::fs::write(dir.join("README.txt"), "not a frame").unwrap();
        let scene = load(&dir, &InputOptions::default()).unwrap();
        assert_eq!((scene.frames, scene.nodes), (3, 4));
        assert_eq!(
            [scene.position(0, 0)[0], scene.position(1, 0)[0], scene.position(2, 0)[0]],
            [1.0, 2.0, 10.0]
        );
        assert_eq!(scene.faces, Some(vec![[0, 1, 2]]));
        assert_eq!(scene.frame_rate, DEFAULT_FRAME_RATE);
    }

    #[test]
    fn glob_of_obj_frames_loads() {
        let dir = temp_dir("glob-obj");
        for f in 0..3 {
            let text = format!("v {f} 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n");
            std::fs::write(dir.join(format!("t{f}.obj")), text).unwrap();
        }
        let opts = InputOptions { frame_rate: Some(24.0), ..Default::default() };
        let scene = load(&dir.join("t*.obj"), &opts).unwrap();
        assert_eq!((scene.frames, scene.nodes, scene.frame_rate), (3, 3, 24.0));
        assert_eq!(scene.position(2, 0), [2.0, 0.0, 0.0]);
    }

    #[test]
    fn frame_with_different_node_count_names_file_and_frame() {
        let dir = temp_dir("node-count");
        std::fs::write(dir.join("a1.ply"), ascii_ply(4, 0.0)).unwrap();
        std::fs::write(dir.join("a2.ply"), ascii_ply(5, 0.0)).unwrap();
        assert_err(
            load(&dir, &InputOptions::default()),
            &["a2.ply", "frame 1 has 5 nodes", "frame 0 has 4"],
        );
    }

    #[test]
    fn nan_coordinate_names_file_frame_and_node() {
        let dir = temp_dir("nan");
        std::fs::write(dir.join("a1.ply"), ascii_ply(4, 0.0)).unwrap();
        std::fs::write(dir.join("a2.ply"), ascii_ply(4, 0.0).replace("\n2 0 0\n", "\n2 nan 0\n"))
            .unwrap();
        assert_err(
            load(&dir, &InputOptions::default()),
            &["a2.ply", "frame 1, node 2", "non-finite"],
        );
    }

    #[test]
    fn mixed_ply_and_obj_glob_is_rejected() {
        let dir = temp_dir("mixed");
        std::fs::write(dir.join("a.ply"), ascii_ply(3, 0.0)).unwrap();
        std::fs::write(dir.join("b.obj"), "v 0 0 0\n").unwrap();
        assert_err(load(&dir.join("*"), &InputOptions::default()), &["b.obj", "all be .ply"]);
    }

    #[test]
    fn empty_directory_and_unmatched_glob_have_no_frames() {
        let dir = temp_dir("no-frames");
        assert_err(load(&dir, &InputOptions::default()), &["no-frames", "no frames"]);
        assert_err(load(&dir.join("*.ply"), &InputOptions::default()), &["*.ply", "no frames"]);
    }

    #[test]
    fn unknown_extension_and_missing_file_are_named() {
        let dir = temp_dir("unknown");
        let file = dir.join("scene.abc");
        std::fs::write(&file, "x").unwrap();
        assert_err(load(&file, &InputOptions::default()), &["scene.abc", "unknown input format"]);
        assert_err(
            load(&dir.join("gone.npy"), &InputOptions::default()),
            &["gone.npy", "cannot read"],
        );
    }

    #[test]
    fn face_index_out_of_range_names_file_and_face() {
        let dir = temp_dir("face-range");
        let file = dir.join("a.ply");
        std::fs::write(&file, ascii_ply(4, 0.0).replace("3 0 1 2", "3 0 1 7")).unwrap();
        assert_err(
            load(&file, &InputOptions::default()),
            &["a.ply", "face 0 refers to node 7", "only 4 nodes"],
        );
    }

    #[test]
    fn fan_splits_polygons_around_first_corner() {
        let mut out = Vec::new();
        fan(&[0, 1, 2, 3, 4], &mut out);
        fan(&[5, 6], &mut out);
        assert_eq!(out, [[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
    }
}
