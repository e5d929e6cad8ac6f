//! # Brief overview
//!
//! `crb._crb`, the compiled core of the `crb` Python package: NumPy arrays in, `.crb` bytes out
//! ([`encode`], [`encode_report`]), and `.crb` bytes or files back to arrays ([`decode`],
//! [`open`]). The work is the `crb-encoder` and `crb-decoder` crates'; this module only converts
//! arguments, releases the GIL around the long calls and turns Rust errors into the exceptions of
//! `crb/_errors.py`. The encoder runs on the CPU: the wheel is built without its `gpu` feature.
//!
//! # Example
//!
//! ```python
//! import numpy as np, crb
//! positions = np.random.default_rng(0).random((10, 500, 3), dtype=np.float32)
//! data = crb.encode(positions, eps=0.01)
//! assert np.abs(crb.decode(data) - positions).max() <= 0.01
//! ```
#![deny(missing_docs)]

use std::any::Any;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

use crb_decoder::{CrbFile, Limits, StreamDecoder};
use crb_encoder::input::{AnimationChoice, InputErrorKind, InputOptions};
use crb_encoder::pipeline::{StageCallback, STAGES};
use crb_encoder::{EncodeError, EncodeOptions, EncodeRequest, Encoded, RequestError, Scene};
use numpy::ndarray::{Array2, Array3};
use numpy::{Element, IntoPyArray, PyArray2, PyArray3, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyAttributeError, PyIndexError, PyMemoryError, PyOSError, PyRuntimeError, PyTypeError};
use pyo3::prelude::*;
use pyo3::PyErrArguments;
use pyo3::types::{PyBytes, PyDict, PyInt, PyList, PyTuple, PyType};
use rayon::prelude::*;

/// How often a waiting [`encode`] takes the GIL back to look for Ctrl-C (and for an exception
/// from `progress`): rarely enough to cost nothing, often enough to feel immediate.
const SIGNAL_POLL: Duration = Duration::from_millis(100);

/// The exception `crb.<class>` (defined in `crb/_errors.py`, so that a class can derive from both
/// `CrbError` and `ValueError`), raised with constructor arguments `args`.
fn crb_error(py: Python<'_>, class: &str, args: impl PyErrArguments + 'static) -> PyErr {
    let ty = py.import("crb._errors").and_then(|m| m.getattr(class)).and_then(|t| Ok(t.cast_into::<PyType>()?));
    match ty {
        Ok(ty) => PyErr::from_type(ty, args),
        Err(e) => e,
    }
}

/// `crb.InputError`: the caller's arrays or options are unusable.
fn input_error(py: Python<'_>, message: String) -> PyErr {
    crb_error(py, "InputError", (message,))
}

/// `crb.InternalError`: a bug in crb.
fn internal_error(py: Python<'_>, message: String) -> PyErr {
    crb_error(py, "InternalError", (message,))
}

/// The exception for each way the encoder fails, grouped as [`EncodeError`] groups them.
fn encode_error(py: Python<'_>, e: EncodeError) -> PyErr {
    match e {
        EncodeError::EpsilonTooSmall { min_eps, .. } => crb_error(py, "EpsilonTooSmallError", (e.to_string(), min_eps)),
        // `backend="gpu"` asks for what the CPU-only wheel does not have: the caller's choice.
        EncodeError::InvalidScene(_) | EncodeError::InvalidOptions(_) | EncodeError::Input(_) | EncodeError::EpsilonTooLarge { .. } | EncodeError::NoGpuAdapter(_) => {
            input_error(py, e.to_string())
        }
        // No other GPU variant can happen in a CPU-only build; anything else is crb's fault.
        _ => internal_error(py, e.to_string()),
    }
}

/// `crb.FormatError` for a file the decoder rejects, naming `path` when there is one.
fn format_error(py: Python<'_>, e: crb_decoder::Error, path: Option<&Path>) -> PyErr {
    let message = match path {
        Some(path) => format!("{}: {e}", path.display()),
        None => e.to_string(),
    };
    crb_error(py, "FormatError", (message,))
}

/// The text of a caught panic.
fn panic_message(payload: &(dyn Any + Send)) -> &str {
    payload.downcast_ref::<&str>().copied().or_else(|| payload.downcast_ref::<String>().map(String::as_str)).unwrap_or("unknown panic")
}

/// `obj` as a NumPy array of `dims` dimensions whose last is `last` (for messages, `what` names
/// the argument and `layout` its expected shape).
fn array_of_shape<'py>(obj: &Bound<'py, PyAny>, what: &str, layout: &str, dims: usize, last: usize) -> Result<Bound<'py, PyUntypedArray>, String> {
    let array = obj.cast::<PyUntypedArray>().map_err(|_| format!("{what} must be a numpy array of shape {layout}, not {}", type_name(obj)))?;
    if array.ndim() != dims || array.shape()[dims - 1] != last {
        return Err(format!("{what} must have shape {layout}, not {:?}", array.shape()));
    }
    Ok(array.clone())
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type().name().map_or_else(|_| "an unknown type".into(), |n| n.to_string())
}

/// Copies `[frames, nodes, 3]` positions of any strides into a scene, narrowing float64 to
/// float32 the way the file readers do (the change is taken off ε) and refusing NaN and ±inf.
fn scene_positions(obj: &Bound<'_, PyAny>) -> Result<Scene, String> {
    let array = array_of_shape(obj, "positions", "[frames, nodes, 3]", 3, 3)?;
    let (frames, nodes) = (array.shape()[0], array.shape()[1]);
    let mut narrowing_error = 0f64;
    // Copied with the GIL held: the encoder then runs on values no other thread can change.
    let positions: Vec<f32> = if let Ok(a) = obj.cast::<PyArray3<f32>>() {
        a.readonly().as_array().iter().copied().collect()
    } else if let Ok(a) = obj.cast::<PyArray3<f64>>() {
        let narrow = |&v: &f64| {
            let n = v as f32;
            narrowing_error = narrowing_error.max((v - f64::from(n)).abs());
            n
        };
        a.readonly().as_array().iter().map(narrow).collect()
    } else {
        return Err(format!("positions must be float32 or float64, not {}", array.dtype()));
    };
    if let Some(i) = positions.iter().position(|v| !v.is_finite()) {
        let kind = InputErrorKind::NotFinite { frame: i / (nodes * 3), node: i / 3 % nodes, value: positions[i] };
        return Err(format!("positions: {kind}"));
    }
    Ok(Scene { frames, nodes, positions: positions.into(), narrowing_error, ..Scene::default() })
}

/// Triangles from an int32, int64 or uint32 `[F, 3]` array, each corner below `nodes`.
fn scene_faces(obj: &Bound<'_, PyAny>, nodes: usize) -> Result<Vec<[u32; 3]>, String> {
    fn corners<T: Element + Copy + Into<i64>>(a: &Bound<'_, PyArray2<T>>, nodes: usize) -> Result<Vec<[u32; 3]>, String> {
        let view = a.readonly();
        let mut faces = Vec::with_capacity(view.as_array().nrows());
        for (face, row) in view.as_array().rows().into_iter().enumerate() {
            let mut t = [0u32; 3];
            for (corner, &v) in t.iter_mut().zip(&row) {
                let v: i64 = v.into();
                let index = u32::try_from(v).map_err(|_| format!("faces: face {face} refers to node {v}, which does not exist"))?;
                if index as usize >= nodes {
                    return Err(format!("faces: {}", InputErrorKind::FaceIndex { face, index, nodes }));
                }
                *corner = index;
            }
            faces.push(t);
        }
        Ok(faces)
    }
    let array = array_of_shape(obj, "faces", "[faces, 3]", 2, 3)?;
    if let Ok(a) = obj.cast::<PyArray2<i32>>() {
        corners(a, nodes)
    } else if let Ok(a) = obj.cast::<PyArray2<i64>>() {
        corners(a, nodes)
    } else if let Ok(a) = obj.cast::<PyArray2<u32>>() {
        corners(a, nodes)
    } else {
        Err(format!("faces must be int32, int64 or uint32, not {}", array.dtype()))
    }
}

/// Per-node RGB colours from a uint8 `[nodes, 3]` array.
fn scene_colors(obj: &Bound<'_, PyAny>, nodes: usize) -> Result<Vec<[u8; 3]>, String> {
    let layout = format!("[nodes, 3] = [{nodes}, 3]");
    let array = array_of_shape(obj, "colors", &layout, 2, 3)?;
    let Ok(a) = obj.cast::<PyArray2<u8>>() else {
        return Err(format!("colors must be uint8, not {}", array.dtype()));
    };
    if array.shape()[0] != nodes {
        return Err(format!("colors must have shape {layout}, not {:?}", array.shape()));
    }
    Ok(a.readonly().as_array().rows().into_iter().map(|c| [c[0], c[1], c[2]]).collect())
}

/// What a `progress` callable needs while the encoder calls it from another thread.
struct Progress {
    callback: Py<PyAny>,
    /// The first exception `callback` raised; no further calls are made after one.
    failure: Mutex<Option<PyErr>>,
    /// Set when the caller stopped waiting: from then on Python is not entered (it may be
    /// shutting down).
    abandoned: AtomicBool,
}

impl Progress {
    /// Calls `callback(stage, percent)` with the GIL held, keeping the first exception.
    fn report(&self, py: Python<'_>, stage: &str, percent: f64) {
        // The lock is never held across the call: Python may hand the GIL to the waiting
        // thread mid-call, and that thread takes the lock with the GIL held.
        if self.lock().is_some() {
            return;
        }
        if let Err(e) = self.callback.call1(py, (stage, percent)) {
            self.lock().get_or_insert(e);
        }
    }

    fn take_failure(&self) -> Option<PyErr> {
        self.lock().take()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Option<PyErr>> {
        // A panic while holding the lock leaves a valid Option behind.
        self.failure.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The encoder's stage callback: percent is the share of [`STAGES`] done, each stage
    /// counting as one share. Only stage starts are reported, so the percent never goes back
    /// (reports within a stage can arrive out of order from the encoder's threads).
    fn stage_callback(self: &Arc<Progress>) -> StageCallback {
        let progress = Arc::clone(self);
        Arc::new(move |stage: &str, done: f64| {
            if done > 0.0 || progress.abandoned.load(Ordering::Acquire) {
                return;
            }
            let before = STAGES.iter().position(|s| *s == stage).unwrap_or(STAGES.len());
            Python::attach(|py| progress.report(py, stage, 100.0 * before as f64 / STAGES.len() as f64));
        })
    }
}

/// Runs the encoder on its own thread with the GIL released, so other Python threads run and
/// Ctrl-C (or an exception from `progress`) ends the call at once; an encode abandoned that way
/// finishes in the background and its result is dropped.
fn run_encode(py: Python<'_>, scene: Scene, mut opts: EncodeOptions, progress: Option<Arc<Progress>>) -> PyResult<Encoded> {
    opts.on_stage = progress.as_ref().map(Progress::stage_callback);
    let (tx, mut rx) = mpsc::channel();
    std::thread::Builder::new()
        .name("crb-encode".into())
        .spawn(move || {
            let result = catch_unwind(AssertUnwindSafe(|| crb_encoder::encode(&scene, &opts)));
            // The receiver is gone when the caller stopped waiting; the result is not wanted.
            let _ = tx.send(result);
        })
        .map_err(|e| PyRuntimeError::new_err(format!("cannot start the encoder thread: {e}")))?;
    let outcome = loop {
        let interrupted = py.check_signals().err().or_else(|| progress.as_ref().and_then(|p| p.take_failure()));
        if let Some(e) = interrupted {
            break Err(e);
        }
        // The receiver is Send but not Sync, so it moves into the detached closure and back.
        let (received, back) = py.detach(move || (rx.recv_timeout(SIGNAL_POLL), rx));
        rx = back;
        match received {
            Ok(Ok(result)) => break result.map_err(|e| encode_error(py, e)),
            Ok(Err(panic)) => break Err(internal_error(py, format!("the encoder panicked: {}; please report it", panic_message(&*panic)))),
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => break Err(internal_error(py, "the encoder thread ended without a result".into())),
        }
    };
    if let Some(p) = &progress {
        p.abandoned.store(true, Ordering::Release);
        // A failure in the last stage's call arrives with the result.
        if let Some(e) = p.take_failure() {
            return Err(e);
        }
        if outcome.is_ok() {
            p.report(py, "done", 100.0);
            p.take_failure().map_or(Ok(()), Err)?;
        }
    }
    outcome
}

/// What an encode did: the encoder's report (`crb_encoder::EncodeReport`), its fields as
/// attributes, named and valued as `crb encode --json` prints them and the service's jobs show
/// them (counts, size, compression factor, `eps`, the errors measured by decoding the output,
/// seconds, the backend, seconds per stage).
#[pyclass(frozen, module = "crb")]
struct EncodeReport {
    fields: Py<PyDict>,
}

impl EncodeReport {
    /// The report as the dict `json.loads` makes of its serde form.
    fn new(py: Python<'_>, report: &crb_encoder::EncodeReport) -> PyResult<EncodeReport> {
        let text = serde_json::to_string(report).map_err(|e| internal_error(py, format!("the report does not serialise: {e}")))?;
        let fields = py.import("json")?.call_method1("loads", (text,))?.cast_into::<PyDict>()?;
        Ok(EncodeReport { fields: fields.unbind() })
    }
}

#[pymethods]
impl EncodeReport {
    fn __getattr__(&self, py: Python<'_>, name: &str) -> PyResult<Py<PyAny>> {
        let value = self.fields.bind(py).get_item(name)?;
        value.map(Bound::unbind).ok_or_else(|| PyAttributeError::new_err(format!("'EncodeReport' object has no attribute '{name}'")))
    }

    fn __dir__(&self, py: Python<'_>) -> PyResult<Vec<String>> {
        self.fields.bind(py).keys().extract()
    }

    /// The fields as a new dict.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.fields.bind(py).copy()
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        // The scalars: the lists (seconds per stage, live CRBs per frame) would drown them.
        let mut shown = Vec::new();
        for (name, value) in self.fields.bind(py).iter() {
            if !value.is_instance_of::<PyList>() {
                shown.push(format!("{name}={}", value.repr()?));
            }
        }
        Ok(format!("EncodeReport({})", shown.join(", ")))
    }
}

/// A value of an option keyword as text, to be parsed by the encoder's request as the command
/// line's and the service's values are: a string as given, an int in full, a float (or anything
/// `float()` takes, numpy's scalars too) as Rust writes it, which parses back to the same float.
fn option_text(name: &str, value: &Bound<'_, PyAny>) -> PyResult<String> {
    if let Ok(text) = value.extract::<String>() {
        Ok(text)
    } else if value.is_instance_of::<PyInt>() {
        Ok(value.str()?.to_string())
    } else if let Ok(v) = value.extract::<f64>() {
        Ok(v.to_string())
    } else {
        Err(PyTypeError::new_err(format!("{name} must be a number or a string, not {}", type_name(value))))
    }
}

/// The encode request of `encode`'s option keywords (`None`: the default), checked: an
/// unknown keyword is a `TypeError`, a bad value a `crb.InputError`.
fn encode_request(py: Python<'_>, named: [(&str, Option<&Bound<'_, PyAny>>); 3], options: Option<&Bound<'_, PyDict>>) -> PyResult<EncodeRequest> {
    let mut pairs = Vec::new();
    for (name, value) in named {
        if let Some(value) = value.filter(|v| !v.is_none()) {
            pairs.push((name.to_string(), option_text(name, value)?));
        }
    }
    for (name, value) in options.into_iter().flat_map(|o| o.iter()) {
        let name: String = name.extract()?;
        if !value.is_none() {
            let text = option_text(&name, &value)?;
            pairs.push((name, text));
        }
    }
    let request = EncodeRequest::from_pairs(pairs).and_then(|r| r.validate().map(|()| r));
    request.map_err(|e| request_error(py, e))
}

/// The exception for a refused request.
fn request_error(py: Python<'_>, e: RequestError) -> PyErr {
    match e {
        RequestError::UnknownOption(_) => PyTypeError::new_err(e.to_string()),
        _ => input_error(py, e.to_string()),
    }
}

/// Encodes like `encode` and returns `(data, report)`: the `.crb` bytes and an `EncodeReport`
/// (counts, size, compression factor, the error measured by decoding `data`, seconds).
#[pyfunction]
#[pyo3(signature = (positions, eps=None, eps_rel=None, faces=None, colors=None, profile=None, progress=None, *, frame_rate=30.0, **options))]
#[allow(clippy::too_many_arguments)]
fn encode_report<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
    eps: Option<&Bound<'py, PyAny>>,
    eps_rel: Option<&Bound<'py, PyAny>>,
    faces: Option<&Bound<'py, PyAny>>,
    colors: Option<&Bound<'py, PyAny>>,
    profile: Option<&Bound<'py, PyAny>>,
    progress: Option<Bound<'py, PyAny>>,
    frame_rate: f32,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<(Bound<'py, PyBytes>, EncodeReport)> {
    let bad = |message: String| input_error(py, message);
    let request = encode_request(py, [("eps", eps), ("eps_rel", eps_rel), ("profile", profile)], options)?;
    if progress.as_ref().is_some_and(|p| !p.is_callable()) {
        return Err(PyTypeError::new_err("progress must be a callable taking (stage: str, percent: float)"));
    }
    let mut scene = scene_positions(positions).map_err(bad)?;
    scene.faces = faces.map(|f| scene_faces(f, scene.nodes)).transpose().map_err(bad)?.filter(|f| !f.is_empty());
    scene.colors = colors.map(|c| scene_colors(c, scene.nodes)).transpose().map_err(bad)?;
    scene.frame_rate = frame_rate;
    let opts = request.options(&scene).map_err(|e| request_error(py, e))?;
    let progress = progress.map(|p| Arc::new(Progress { callback: p.unbind(), failure: Mutex::new(None), abandoned: AtomicBool::new(false) }));
    let Encoded { bytes, report } = run_encode(py, scene, opts, progress)?;
    Ok((PyBytes::new(py, &bytes), EncodeReport::new(py, &report)?))
}

/// Encodes `positions` to `.crb` bytes; every decoded node is within `eps` of its input at
/// every frame (the encoder decodes its output to check before returning it).
///
/// `positions` is a numpy array `[frames, nodes, 3]`, float32 or float64 (narrowed to float32,
/// the change taken off `eps`), any strides. Give exactly one of `eps` (scene units) or
/// `eps_rel` (a fraction of the bounding-box diagonal over all frames). `faces` is an int32,
/// int64 or uint32 `[F, 3]` array of node indices, `colors` a uint8 `[nodes, 3]` array.
/// `progress(stage, percent)` is called as each of `crb.STAGES` starts (percent done before
/// it), then with ("done", 100.0). Encoding runs on the CPU with the GIL released, so other
/// threads run meanwhile; Ctrl-C or an exception from `progress` ends the call at once.
///
/// The encode options are keywords named and valued as the service's query string takes them
/// (`crb encode`'s flags without `--`, `_` for `-`), each `None` or left out for its default:
/// `profile` "default" or "paper" (what Ma et al. 2014 store, for comparisons),
/// `block_frames` the longest streamed block of frames (default 16), `first_block_frames` the
/// first (default 1, at most `block_frames`; the blocks between double, and a one-frame first
/// block lets a player show frame 0 soonest), `units`, `leaf_size`, `grid`, `low_memory`
/// ("on", "off", "auto") and `backend` ("cpu" or "auto": the wheel has no GPU backend).
///
/// Raises `crb.InputError` (a `ValueError`) for bad arrays or options, `TypeError` for an
/// unknown option, `crb.EpsilonTooSmallError` when float32 cannot resolve `eps` (see its
/// `min_eps`).
#[pyfunction]
#[pyo3(signature = (positions, eps=None, eps_rel=None, faces=None, colors=None, profile=None, progress=None, *, frame_rate=30.0, **options))]
#[allow(clippy::too_many_arguments)]
fn encode<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
    eps: Option<&Bound<'py, PyAny>>,
    eps_rel: Option<&Bound<'py, PyAny>>,
    faces: Option<&Bound<'py, PyAny>>,
    colors: Option<&Bound<'py, PyAny>>,
    profile: Option<&Bound<'py, PyAny>>,
    progress: Option<Bound<'py, PyAny>>,
    frame_rate: f32,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyBytes>> {
    Ok(encode_report(py, positions, eps, eps_rel, faces, colors, profile, progress, frame_rate, options)?.0)
}

/// Parses a whole `.crb` file with the GIL released. Safe for untrusted bytes: a bad file is a
/// `crb.FormatError`, and the decoder's memory limit caps what a file can make it allocate.
fn parse(py: Python<'_>, data: &[u8], path: Option<&Path>) -> PyResult<CrbFile> {
    py.detach(|| CrbFile::parse(data)).map_err(|e| format_error(py, e, path))
}

/// Every frame of `file` as one float32 `[frames, nodes, 3]` array, frames decoded in parallel
/// with the GIL released. A `MemoryError` when the array cannot be allocated.
fn all_frames<'py>(py: Python<'py>, file: &CrbFile) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let (frames, nodes) = (file.header().frames as usize, file.header().nodes as usize);
    let too_big = || PyMemoryError::new_err(format!("{frames} frames of {nodes} nodes do not fit in memory; read them one at a time with crb.open"));
    let len = frames.checked_mul(nodes * 3).ok_or_else(too_big)?;
    let mut out = Vec::new();
    out.try_reserve_exact(len).map_err(|_| too_big())?;
    out.resize(len, 0f32);
    if len > 0 {
        py.detach(|| out.par_chunks_mut(nodes * 3).enumerate().try_for_each(|(f, frame)| file.frame_into(f as u32, frame)))
            .map_err(|e| internal_error(py, format!("a parsed file failed to decode: {e}")))?;
    }
    let array = Array3::from_shape_vec((frames, nodes, 3), out).map_err(|e| internal_error(py, e.to_string()))?;
    Ok(array.into_pyarray(py))
}

/// Decodes `.crb` bytes to a float32 `[frames, nodes, 3]` array (with the GIL released).
///
/// Safe for untrusted data: a bad file raises `crb.FormatError` (a `ValueError`), and the
/// decoder's memory limit caps what a file can make it allocate; `MemoryError` when the
/// array itself does not fit (read such files frame by frame with `crb.open`).
#[pyfunction]
fn decode<'py>(py: Python<'py>, data: &[u8]) -> PyResult<Bound<'py, PyArray3<f32>>> {
    all_frames(py, &parse(py, data, None)?)
}

/// The scene arrays [`read`] returns: positions, faces, colours, frame rate.
type SceneArrays<'py> = (Bound<'py, PyArray3<f32>>, Option<Bound<'py, PyArray2<i32>>>, Option<Bound<'py, PyArray2<u8>>>, f32);

/// The exception for a scene file that [`input::load`](crb_encoder::input::load) refuses:
/// `OSError` (its subclass for the errno, `FileNotFoundError` and so on) when it cannot be
/// read, else `crb.InputError` with the reader's message, which names the file.
fn read_error(py: Python<'_>, e: &crb_encoder::input::InputError) -> PyErr {
    match e.kind() {
        InputErrorKind::Io(io) => PyOSError::new_err((io.raw_os_error().unwrap_or(0), e.to_string(), e.path().to_path_buf())),
        _ => input_error(py, e.to_string()),
    }
}

/// `animation=` as the readers take it: `None` the first, `"all"` every one, else a name or an
/// index (an `int`, or a `str` that names none).
fn animation_choice(animation: Option<&Bound<'_, PyAny>>) -> PyResult<AnimationChoice> {
    let Some(a) = animation else { return Ok(AnimationChoice::First) };
    if let Ok(index) = a.cast::<PyInt>() {
        let index: u64 = index.extract().map_err(|_| input_error(a.py(), format!("animation must be an index from 0, not {index}")))?;
        return Ok(AnimationChoice::Named(index.to_string()));
    }
    let name: String = a.extract().map_err(|_| PyTypeError::new_err(format!("animation must be a name, an index or \"all\", not {}", type_name(a))))?;
    Ok(name.parse::<AnimationChoice>().unwrap_or_else(|never| match never {}))
}

/// `crb.read`'s core (see `crb/_scene.py`): the scene at `path` in any format `crb encode`
/// reads, as `(positions, faces, colors, frame_rate)`, read with the GIL released.
#[pyfunction]
#[pyo3(signature = (path, animation=None, frame_rate=None, faces=None, colors=None, topology=None))]
fn read_scene<'py>(
    py: Python<'py>,
    path: PathBuf,
    animation: Option<&Bound<'py, PyAny>>,
    frame_rate: Option<f32>,
    faces: Option<PathBuf>,
    colors: Option<PathBuf>,
    topology: Option<PathBuf>,
) -> PyResult<SceneArrays<'py>> {
    if let Some(Err(why)) = frame_rate.map(crb_encoder::input::check_frame_rate) {
        return Err(input_error(py, format!("frame_rate {why}")));
    }
    let opts = InputOptions { faces, colors, topology, frame_rate, animation: animation_choice(animation)?, self_contained: false };
    let scene = py.detach(|| crb_encoder::input::load(&path, &opts)).map_err(|e| read_error(py, &e))?;
    let (frames, nodes) = (scene.frames, scene.nodes);
    let positions = py.detach(|| (0..frames).flat_map(|f| scene.frame(f).iter().copied()).collect::<Vec<f32>>());
    let positions = Array3::from_shape_vec((frames, nodes, 3), positions).map_err(|e| internal_error(py, e.to_string()))?.into_pyarray(py);
    // Node indices are below the node count, which a scene keeps under 2^31.
    let faces = match &scene.faces {
        Some(t) => Some(Array2::from_shape_vec((t.len(), 3), t.iter().flatten().map(|&v| v as i32).collect()).map_err(|e| internal_error(py, e.to_string()))?.into_pyarray(py)),
        None => None,
    };
    let colors = match &scene.colors {
        Some(c) => Some(Array2::from_shape_vec((c.len(), 3), c.iter().flatten().copied().collect()).map_err(|e| internal_error(py, e.to_string()))?.into_pyarray(py)),
        None => None,
    };
    Ok((positions, faces, colors, scene.frame_rate))
}

/// `crb.animations`' core: `(index, name, duration)` of each animation of the `.glb` / `.gltf`
/// at `path`, in file order.
#[pyfunction]
fn list_animations(py: Python<'_>, path: PathBuf) -> PyResult<Vec<(usize, Option<String>, f64)>> {
    let list = py.detach(|| crb_encoder::input::animations(&path)).map_err(|e| read_error(py, &e))?;
    Ok(list.into_iter().map(|a| (a.index, a.name, a.duration)).collect())
}

/// Decoded positions [`open`] holds at most by default: a file whose positions take more is
/// decoded on demand (256 MiB: a laptop's comfort, a quarter of the 184k-particle, 405-frame
/// benchmark scene).
const DEFAULT_FRAME_MEMORY: u64 = 256 << 20;

/// Opens a `.crb` file from a path (`str` or `os.PathLike`) or from `bytes` with the GIL
/// released, and returns a `CrbFile`. A file whose decoded positions take more than
/// `frame_memory` bytes (default 256 MiB; `None`: no limit) is decoded on demand: its frame
/// blocks are kept, reading a frame decodes its block, and only a window of frames is held, so
/// iterating costs what a whole parse does and random access decodes at most a few blocks. A
/// bad file raises `crb.FormatError`, naming the path; a missing one `FileNotFoundError`.
#[pyfunction]
#[pyo3(signature = (source, frame_memory = Some(DEFAULT_FRAME_MEMORY)))]
fn open(py: Python<'_>, source: &Bound<'_, PyAny>, frame_memory: Option<u64>) -> PyResult<File> {
    let read = |data: &[u8], path: Option<&Path>| -> PyResult<File> {
        let Some(memory) = frame_memory else { return Ok(File { decoded: Decoded::Whole(parse(py, data, path)?) }) };
        let stream = py
            .detach(|| {
                let mut s = StreamDecoder::with_frame_memory(Limits::default(), memory);
                s.push(data)?;
                s.finish()?;
                Ok(s)
            })
            .map_err(|e| format_error(py, e, path))?;
        let decoded = match stream.window_frames() {
            Some(_) => Decoded::Window(Mutex::new(stream)),
            None => Decoded::Whole(stream.into_file().map_err(|e| format_error(py, e, path))?),
        };
        Ok(File { decoded })
    };
    if let Ok(bytes) = source.cast::<PyBytes>() {
        return read(bytes.as_bytes(), None);
    }
    let path: PathBuf = source.extract().map_err(|_| PyTypeError::new_err(format!("open() takes a path or bytes, not {}", type_name(source))))?;
    // OSError(errno, text, path) is raised as its subclass: FileNotFoundError for ENOENT, etc.
    let data = py.detach(|| std::fs::read(&path)).map_err(|e| PyOSError::new_err((e.raw_os_error().unwrap_or(0), e.to_string(), path.clone())))?;
    read(&data, Some(&path))
}

/// A parsed `.crb` file: header fields, mesh data, and any frame.
#[pyclass(frozen, module = "crb", name = "CrbFile")]
struct File {
    decoded: Decoded,
}

/// How a [`File`] holds its frames.
enum Decoded {
    /// Every frame decoded: any frame in O(nodes) whatever its index.
    Whole(CrbFile),
    /// Decoded on demand into a window of frames ([`StreamDecoder::with_frame_memory`]).
    Window(Mutex<StreamDecoder>),
}

impl File {
    /// `read(file)` on the parsed file (for a window, with frame `f` decoded first).
    fn with<T>(&self, f: Option<u32>, read: impl FnOnce(&CrbFile) -> T) -> crb_decoder::Result<T> {
        match &self.decoded {
            Decoded::Whole(file) => Ok(read(file)),
            Decoded::Window(stream) => {
                // A panic cannot leave the decoder half-updated in a way later calls trust:
                // a failed block makes every later call fail (FrameWindow).
                let mut s = stream.lock().unwrap_or_else(|e| e.into_inner());
                if let Some(f) = f {
                    s.load_frame(f)?;
                }
                Ok(read(s.file().expect("a complete stream has its tables")))
            }
        }
    }

    /// The header (copied: a window's is behind its lock).
    fn header(&self) -> crb_decoder::Header {
        self.with(None, |f| f.header().clone()).expect("reading the header cannot fail")
    }

    /// Frame `index` (negative counts from the end) as a float32 `[nodes, 3]` array.
    fn frame_at<'py>(&self, py: Python<'py>, index: i64) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let h = self.header();
        let frames = i64::from(h.frames);
        let f = if index < 0 { index + frames } else { index };
        if !(0..frames).contains(&f) {
            return Err(PyIndexError::new_err(format!("frame {index} is out of range: the file has {frames} frames")));
        }
        let nodes = h.nodes as usize;
        let mut out = vec![0f32; nodes * 3];
        py.detach(|| self.with(Some(f as u32), |file| file.frame_into(f as u32, &mut out)).and_then(|r| r))
            .map_err(|e| internal_error(py, format!("a parsed file failed to decode: {e}")))?;
        let array = Array2::from_shape_vec((nodes, 3), out).map_err(|e| internal_error(py, e.to_string()))?;
        Ok(array.into_pyarray(py))
    }
}

#[pymethods]
impl File {
    /// Number of frames.
    #[getter]
    fn frames(&self) -> u32 {
        self.header().frames
    }

    /// Number of nodes per frame.
    #[getter]
    fn nodes(&self) -> u32 {
        self.header().nodes
    }

    /// The bound the file promises: every decoded node is within `eps` of the input.
    #[getter]
    fn eps(&self) -> f64 {
        self.header().eps
    }

    /// Playback rate, frames per second.
    #[getter]
    fn frame_rate(&self) -> f32 {
        self.header().frame_rate
    }

    /// Name of the scene unit.
    #[getter]
    fn units(&self) -> String {
        self.header().units
    }

    /// "default" or "paper".
    #[getter]
    fn profile(&self) -> &'static str {
        self.header().profile.name()
    }

    /// Triangles as an int32 `[faces, 3]` array of node indices, or None.
    #[getter]
    fn faces<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<i32>>> {
        // Node indices are below 2^28 (SPEC §4), so int32 holds them.
        let (count, flat) = self.with(None, |f| f.faces().map(|faces| (faces.len(), faces.iter().flatten().map(|&v| v as i32).collect::<Vec<_>>()))).ok()??;
        Some(Array2::from_shape_vec((count, 3), flat).ok()?.into_pyarray(py))
    }

    /// Per-node RGB colours as a uint8 `[nodes, 3]` array, or None.
    #[getter]
    fn colors<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<u8>>> {
        let (count, flat) = self.with(None, |f| f.colors().map(|colors| (colors.len(), colors.iter().flatten().copied().collect::<Vec<_>>()))).ok()??;
        Some(Array2::from_shape_vec((count, 3), flat).ok()?.into_pyarray(py))
    }

    /// Frame `index` as a float32 `[nodes, 3]` array; IndexError when out of range.
    fn frame<'py>(&self, py: Python<'py>, index: i64) -> PyResult<Bound<'py, PyArray2<f32>>> {
        self.frame_at(py, index)
    }

    fn __getitem__<'py>(&self, py: Python<'py>, index: i64) -> PyResult<Bound<'py, PyArray2<f32>>> {
        self.frame_at(py, index)
    }

    fn __len__(&self) -> usize {
        self.header().frames as usize
    }

    /// Frames of positions held at most when the file is decoded on demand (its positions
    /// take more than `open`'s `frame_memory`), else None: every frame is decoded.
    #[getter]
    fn window_frames(&self) -> Option<u32> {
        match &self.decoded {
            Decoded::Whole(_) => None,
            Decoded::Window(s) => s.lock().unwrap_or_else(|e| e.into_inner()).window_frames(),
        }
    }

    fn __iter__(slf: Py<File>) -> Frames {
        Frames { file: slf, next: 0 }
    }

    fn __repr__(&self) -> String {
        let h = self.header();
        format!("CrbFile(frames={}, nodes={}, eps={}, profile={:?})", h.frames, h.nodes, h.eps, h.profile.name())
    }
}

/// Iterator over the frames of a [`File`], each a float32 `[nodes, 3]` array.
#[pyclass(module = "crb")]
struct Frames {
    file: Py<File>,
    next: u32,
}

#[pymethods]
impl Frames {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f32>>>> {
        let file = self.file.get();
        if self.next >= file.header().frames {
            return Ok(None);
        }
        self.next += 1;
        file.frame_at(py, i64::from(self.next - 1)).map(Some)
    }
}

/// The compiled module `crb._crb`.
#[pymodule]
fn _crb(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(encode, m)?)?;
    m.add_function(wrap_pyfunction!(encode_report, m)?)?;
    m.add_function(wrap_pyfunction!(decode, m)?)?;
    m.add_function(wrap_pyfunction!(open, m)?)?;
    m.add_function(wrap_pyfunction!(read_scene, m)?)?;
    m.add_function(wrap_pyfunction!(list_animations, m)?)?;
    m.add_class::<File>()?;
    m.add_class::<Frames>()?;
    m.add_class::<EncodeReport>()?;
    m.add("STAGES", PyTuple::new(m.py(), STAGES)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
