//! The WebAssembly boundary: an opaque [`CrbDecoder`] handle for JavaScript.
//!
//! Compiled only for `wasm32` (see `lib.rs`), so native builds carry no wasm-bindgen. The
//! JavaScript side never sees a Rust type: it gets one handle, plain numbers, typed-array copies
//! of the static tables, and for per-frame data a pointer + length into wasm memory that the
//! wrapper (`web-viewer/src/crb-decoder.js`) turns into a `Float32Array` view and copies into
//! the caller's buffer. That avoids wasm-bindgen's `&mut [f32]` marshalling, which copies the
//! caller's array *into* wasm memory before the call only to overwrite it.
//!
//! Every method that can fail returns `Result<_, JsValue>` whose error is a JavaScript `Error`
//! with the decoder's lower-case message (`"truncated file: …"`), prefixed `crb-decoder: `, and
//! a `kind` property naming the [`crate::ErrorKind`] ([`crate::ErrorKind::code`]: `"truncated"`,
//! `"unsupported-version"`, …), so JavaScript sorts errors by data, not by their wording.
//!
//! Trust: every entry point is safe for untrusted input; a hostile file gives an error, never a
//! panic or an out-of-bounds read (all reads are bounds-checked in the decoder proper).

use wasm_bindgen::prelude::*;

use crate::header_json::header_json;
use crate::{CrbFile, Error, Limits, StreamDecoder};

// `JsError` can carry only a message; setting `kind` on it would need js-sys.
#[wasm_bindgen(inline_js = "export function crbError(message, kind) { const e = new Error(message); e.kind = kind; return e; }")]
extern "C" {
    #[wasm_bindgen(js_name = crbError)]
    fn crb_error(message: &str, kind: &str) -> JsValue;
}

/// Turns a decoder error into a JavaScript `Error` with its `kind`.
fn js_error(e: &Error) -> JsValue {
    crb_error(&format!("crb-decoder: {e}"), e.kind().code())
}

/// The error of a call made in the wrong state.
fn bad_request(message: &str) -> JsValue {
    js_error(&Error::bad_request(message))
}

enum State {
    /// Bytes still arriving.
    Streaming(StreamDecoder),
    /// A push failed (corrupt or malformed data). The frames parsed before the failure stay
    /// readable: the decoder only counts a frame ready once all of it is in, and a block's
    /// CRC is checked before any of it is parsed. Pushing and finishing give the error.
    Broken(StreamDecoder, Error),
    /// The whole file is in and checked.
    Complete(CrbFile),
    /// A push or finish failed: the handle only answers with that error from now on.
    Failed(Error),
}

/// An open `.crb` file, whole or still streaming in.
///
/// Per-frame outputs live in buffers owned by the handle; `*_ptr()` gives their address in
/// wasm memory, valid until the next call on this handle (or any call that may grow memory).
#[wasm_bindgen]
pub struct CrbDecoder {
    state: State,
    positions: Vec<f32>,
    transforms: Vec<f32>,
    un_positions: Vec<f32>,
    rb_crb: Vec<u32>,
}

#[wasm_bindgen]
impl CrbDecoder {
    /// A streaming decoder with nothing pushed yet. `max_memory_bytes` overrides the default
    /// budget of [`Limits::default`] (2 GiB) when given. `frame_memory_bytes`: when the
    /// file's positions would take more, frames are decoded on demand into a window of that
    /// many bytes ([`StreamDecoder::with_frame_memory`]); without it every frame is kept.
    #[wasm_bindgen(constructor)]
    pub fn new(max_memory_bytes: Option<f64>, frame_memory_bytes: Option<f64>) -> CrbDecoder {
        let bytes = |v: Option<f64>| v.filter(|m| m.is_finite() && *m >= 0.0).map(|m| m as u64);
        let mut limits = Limits::default();
        if let Some(m) = bytes(max_memory_bytes) {
            limits.max_memory_bytes = m;
        }
        let stream = match bytes(frame_memory_bytes) {
            Some(m) => StreamDecoder::with_frame_memory(limits, m),
            None => StreamDecoder::new(limits),
        };
        CrbDecoder::with_state(State::Streaming(stream))
    }

    /// Opens a complete file held in `bytes` (copied into wasm memory by the binding).
    #[wasm_bindgen(js_name = fromBytes)]
    pub fn from_bytes(bytes: &[u8]) -> Result<CrbDecoder, JsValue> {
        Ok(CrbDecoder::with_state(State::Complete(CrbFile::parse(bytes).map_err(|e| js_error(&e))?)))
    }

    fn with_state(state: State) -> CrbDecoder {
        CrbDecoder { state, positions: Vec::new(), transforms: Vec::new(), un_positions: Vec::new(), rb_crb: Vec::new() }
    }

    /// Feeds the next bytes of a stream; parses every section that is complete so far.
    /// After an error, pushing and finishing give the same error again, while the frames that
    /// were ready before it stay decodable (a viewer can keep showing them).
    pub fn push(&mut self, chunk: &[u8]) -> Result<(), JsValue> {
        match &mut self.state {
            State::Streaming(s) => {
                if let Err(e) = s.push(chunk) {
                    let error = js_error(&e);
                    let State::Streaming(s) = std::mem::replace(&mut self.state, State::Failed(e.clone())) else {
                        unreachable!()
                    };
                    self.state = State::Broken(s, e);
                    return Err(error);
                }
                Ok(())
            }
            State::Complete(_) => Err(bad_request("push after the file was complete")),
            State::Broken(_, e) | State::Failed(e) => Err(js_error(e)),
        }
    }

    /// Ends the stream: checks that the whole file arrived (the `END_` section and nothing
    /// after it). Fails with a "truncated file" error otherwise; the frames that did arrive
    /// stay decodable then, so a viewer can keep showing them beside its message.
    /// Idempotent once complete.
    pub fn finish(&mut self) -> Result<(), JsValue> {
        if let State::Streaming(s) = &self.state {
            if !s.is_complete() {
                return Err(js_error(&Error::truncated("the stream ended before the END_ section (SPEC §3)")));
            }
        }
        let state = std::mem::replace(&mut self.state, State::Failed(Error::bad_request(String::new())));
        self.state = match state {
            // Decoded on demand: the stream keeps the blocks.
            State::Streaming(s) if s.window_frames().is_some() => State::Streaming(s),
            State::Streaming(s) => match s.into_file() {
                Ok(file) => State::Complete(file),
                Err(e) => State::Failed(e),
            },
            other => other,
        };
        match &self.state {
            State::Broken(_, e) | State::Failed(e) => Err(js_error(e)),
            _ => Ok(()),
        }
    }

    /// Whether the header and static tables are in (frame data may still be missing).
    #[wasm_bindgen(js_name = hasHeader)]
    pub fn has_header(&self) -> bool {
        self.file().is_ok()
    }

    /// Whether every section up to `END_` has been parsed.
    #[wasm_bindgen(js_name = isComplete)]
    pub fn is_complete(&self) -> bool {
        match &self.state {
            State::Streaming(s) => s.is_complete(),
            State::Complete(_) => true,
            State::Broken(..) | State::Failed(_) => false,
        }
    }

    /// Frames decodable now: `0..framesReady()` (grows as `FRAM` blocks stream in).
    #[wasm_bindgen(js_name = framesReady)]
    pub fn frames_ready(&self) -> u32 {
        match &self.state {
            State::Streaming(s) | State::Broken(s, _) => s.frames_ready(),
            State::Complete(f) => f.frames_ready(),
            State::Failed(_) => 0,
        }
    }

    /// Frames of positions held at most when the file is decoded on demand (the window),
    /// or `undefined` when every frame is kept.
    #[wasm_bindgen(js_name = windowFrames)]
    pub fn window_frames(&self) -> Option<u32> {
        self.stream().and_then(StreamDecoder::window_frames)
    }

    /// First frame whose positions are held now.
    #[wasm_bindgen(js_name = residentFrom)]
    pub fn resident_from(&self) -> u32 {
        self.resident().start
    }

    /// One past the last frame whose positions are held now.
    #[wasm_bindgen(js_name = residentTo)]
    pub fn resident_to(&self) -> u32 {
        self.resident().end
    }

    /// Decodes the next block ahead of the frame last asked for, when the file is decoded on
    /// demand and the block has arrived and fits the window; returns whether it did.
    #[wasm_bindgen(js_name = decodeAhead)]
    pub fn decode_ahead(&mut self) -> Result<bool, JsValue> {
        match &mut self.state {
            State::Streaming(s) | State::Broken(s, _) => s.decode_ahead().map_err(|e| js_error(&e)),
            State::Complete(_) => Ok(false),
            State::Failed(e) => Err(js_error(e)),
        }
    }

    /// The header as JSON text ([`header_json`]; its keys are `CrbHeader` of
    /// `web-viewer/src/crb-decoder.d.ts`). JSON keeps the boundary free of js-sys.
    #[wasm_bindgen(js_name = headerJson)]
    pub fn header_json(&self) -> Result<String, JsValue> {
        Ok(header_json(self.file()?))
    }

    /// RB index of every node (`0xFFFFFFFF` for an unassigned node), a copy.
    #[wasm_bindgen(js_name = nodeRb)]
    pub fn node_rb(&self) -> Result<Vec<u32>, JsValue> {
        Ok(self.file()?.node_rb().to_vec())
    }

    /// Node index of every unassigned node, in UN order, a copy.
    #[wasm_bindgen(js_name = unNodes)]
    pub fn un_nodes(&self) -> Result<Vec<u32>, JsValue> {
        Ok(self.file()?.un_nodes().to_vec())
    }

    /// Frame-0 positions the RB transforms apply to, `nodes × 3` floats, a copy.
    #[wasm_bindgen(js_name = referencePositions)]
    pub fn reference_positions(&self) -> Result<Vec<f32>, JsValue> {
        Ok(self.file()?.reference_positions().to_vec())
    }

    /// Triangles as `faces × 3` node indices, or `undefined` for a point scene.
    pub fn faces(&self) -> Result<Option<Vec<u32>>, JsValue> {
        Ok(self.file()?.faces().map(|f| f.iter().flatten().copied().collect()))
    }

    /// Per-node RGB8 colours, `nodes × 3` bytes, or `undefined` when the file has none.
    pub fn colors(&self) -> Result<Option<Vec<u8>>, JsValue> {
        Ok(self.file()?.colors().map(|c| c.iter().flatten().copied().collect()))
    }

    /// Reconstructs frame `f` into the handle's position buffer (`nodes × 3` floats);
    /// read it at [`CrbDecoder::positions_ptr`]. Bit-identical to the native decoder.
    #[wasm_bindgen(js_name = decodeFrame)]
    pub fn decode_frame(&mut self, f: u32) -> Result<(), JsValue> {
        let file = load(&mut self.state, f)?;
        let n = file.header().nodes as usize * 3;
        self.positions.resize(n, 0.0);
        file.frame_into(f, &mut self.positions).map_err(|e| js_error(&e))
    }

    /// Address of the position buffer in wasm memory (`f32` units are `ptr / 4`).
    #[wasm_bindgen(js_name = positionsPtr)]
    pub fn positions_ptr(&self) -> *const f32 {
        self.positions.as_ptr()
    }

    /// Evaluates frame `f`'s RB transforms into the handle's transform buffer: 12 floats per
    /// RB, row-major 3×4 `[m00 m01 m02 tx m10 … tz]`; read at [`CrbDecoder::transforms_ptr`].
    #[wasm_bindgen(js_name = decodeTransforms)]
    pub fn decode_transforms(&mut self, f: u32) -> Result<(), JsValue> {
        let file = load(&mut self.state, f)?;
        self.transforms.resize(file.header().rb_count as usize * 12, 0.0);
        file.rb_transforms_into(f, &mut self.transforms).map_err(|e| js_error(&e))
    }

    /// Address of the transform buffer in wasm memory.
    #[wasm_bindgen(js_name = transformsPtr)]
    pub fn transforms_ptr(&self) -> *const f32 {
        self.transforms.as_ptr()
    }

    /// Decodes frame `f`'s unassigned-node positions (3 floats per UN) into the handle's
    /// UN buffer; read at [`CrbDecoder::un_positions_ptr`].
    #[wasm_bindgen(js_name = decodeUnPositions)]
    pub fn decode_un_positions(&mut self, f: u32) -> Result<(), JsValue> {
        let file = load(&mut self.state, f)?;
        self.un_positions.resize(file.header().un_count as usize * 3, 0.0);
        file.un_positions_into(f, &mut self.un_positions).map_err(|e| js_error(&e))
    }

    /// Address of the UN position buffer in wasm memory.
    #[wasm_bindgen(js_name = unPositionsPtr)]
    pub fn un_positions_ptr(&self) -> *const f32 {
        self.un_positions.as_ptr()
    }

    /// Computes the live CRB index of every RB at frame `f` (for colour-by-CRB) into the
    /// handle's buffer; read at [`CrbDecoder::rb_crb_ptr`]. Returns the live CRB count.
    #[wasm_bindgen(js_name = decodeRbCrb)]
    pub fn decode_rb_crb(&mut self, f: u32) -> Result<u32, JsValue> {
        let file = load(&mut self.state, f)?;
        self.rb_crb.resize(file.header().rb_count as usize, 0);
        file.rb_crb_into(f, &mut self.rb_crb).map_err(|e| js_error(&e))?;
        Ok(file.live_crb_count(f))
    }

    /// Address of the RB → live CRB buffer in wasm memory (`u32` units are `ptr / 4`).
    #[wasm_bindgen(js_name = rbCrbPtr)]
    pub fn rb_crb_ptr(&self) -> *const u32 {
        self.rb_crb.as_ptr()
    }
}

impl CrbDecoder {
    fn file(&self) -> Result<&CrbFile, JsValue> {
        file_of(&self.state)
    }

    fn stream(&self) -> Option<&StreamDecoder> {
        match &self.state {
            State::Streaming(s) | State::Broken(s, _) => Some(s),
            State::Complete(_) | State::Failed(_) => None,
        }
    }

    fn resident(&self) -> std::ops::Range<u32> {
        match &self.state {
            State::Streaming(s) | State::Broken(s, _) => s.resident_frames(),
            State::Complete(f) => 0..f.frames_ready(),
            State::Failed(_) => 0..0,
        }
    }
}

/// The file, with frame `f` decoded when the stream decodes on demand.
fn load(state: &mut State, f: u32) -> Result<&CrbFile, JsValue> {
    if let State::Streaming(s) | State::Broken(s, _) = state {
        if s.window_frames().is_some() {
            s.load_frame(f).map_err(|e| js_error(&e))?;
        }
    }
    file_of(state)
}

fn file_of(state: &State) -> Result<&CrbFile, JsValue> {
    match state {
        State::Streaming(s) => s.file().ok_or_else(|| bad_request("the header has not arrived yet")),
        State::Broken(s, e) => s.file().ok_or_else(|| js_error(e)),
        State::Complete(f) => Ok(f),
        State::Failed(e) => Err(js_error(e)),
    }
}
