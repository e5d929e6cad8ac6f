//! # Brief overview
//!
//! `crb-decoder` reads `.crb` files, the compressed time-varying 3D scenes written by the crb
//! encoder (composite rigid body construction, Ma et al. 2014), and rebuilds node positions
//! at any frame. It is pure Rust with no OS dependencies, so the same code runs natively (the
//! encoder verifies its output with it) and in the browser as WebAssembly.
//!
//! A file is a chunked container (`format-spec/SPEC.md`): a header, static tables (reference
//! positions, rigid bodies, the CRB tree, unassigned nodes), then blocks of frames. All data is
//! checked while parsing: after [`CrbFile::parse`] succeeds, reconstruction cannot fail for
//! frames in range. Hostile input gives an [`Error`], never a panic, and every allocation is
//! charged to a [`Limits`] budget first.
//!
//! Cost: parsing decodes every block once (linear in the file). Afterwards
//! [`CrbFile::frame_into`] reconstructs any frame in O(nodes + CRBs), with no dependence on
//! the frame index, so seeking is as cheap as playing.
//!
//! # Example
//!
//! ```no_run
//! let bytes = std::fs::read("scene.crb").unwrap();
//! let file = crb_decoder::CrbFile::parse(&bytes).unwrap();
//! let mut positions = vec![0f32; file.header().nodes as usize * 3];
//! file.frame_into(10, &mut positions).unwrap();
//! ```
#![deny(missing_docs)]

pub mod bytes;
pub mod container;
pub mod error;
pub mod face_connectivity;
pub mod format;
pub mod frame_window;
pub mod frames;
pub mod header;
#[cfg(any(target_arch = "wasm32", test))]
mod header_json;
pub mod limits;
pub mod node_prediction;
pub mod range_coder;
pub mod rng;
pub mod tables;
pub mod transform;
/// The wasm-bindgen boundary for the browser (wasm32 only; `web-viewer/build-wasm.sh`).
#[cfg(target_arch = "wasm32")]
pub mod wasm;

pub use error::{Error, ErrorKind, Result};
pub use format::Profile;
pub use header::Header;
pub use limits::Limits;
pub use tables::{Crb, Tables, Un, NO_RB};

use container::{next_section, parse_preamble, unpack_body, Section};
use format::{tag, PREAMBLE_BYTES};
use frame_window::FrameWindow;
use frames::FrameData;
use limits::Budget;
use transform::Affine;

/// A parsed `.crb` file (or the part of a stream parsed so far).
#[derive(Clone, Debug)]
pub struct CrbFile {
    header: Header,
    tables: Tables,
    frames: FrameData,
    un_nodes: Vec<u32>,
    section_sizes: Vec<(String, u64)>,
}

/// Where the parser is in the fixed section order (SPEC §3).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stage {
    Preamble,
    Header,
    Faces,
    Nodes,
    Colors,
    RigidBodies,
    CrbTree,
    Uns,
    Frames,
    End,
    Done,
}

/// Incremental reader: feed it the file in chunks as they arrive; frames become available
/// block by block. Safe for untrusted input.
#[derive(Debug)]
pub struct StreamDecoder {
    pending: Vec<u8>,
    state: ParseState,
}

#[derive(Debug)]
struct ParseState {
    stage: Stage,
    version_minor: u16,
    budget: Budget,
    header: Option<Header>,
    tables: Tables,
    file: Option<CrbFile>,
    sizes: Vec<(String, u64)>,
    /// Stored positions allocated block by block, for a reader that releases them.
    windowed: bool,
    /// With [`StreamDecoder::with_frame_memory`]: the most bytes of positions to hold.
    frame_memory: Option<u64>,
    /// The kept blocks, when the file's positions do not fit `frame_memory`.
    window: Option<FrameWindow>,
}

impl ParseState {
    fn new(limits: &Limits, windowed: bool) -> ParseState {
        ParseState {
            stage: Stage::Preamble,
            version_minor: 0,
            budget: Budget::new(limits),
            header: None,
            tables: Tables::default(),
            file: None,
            sizes: Vec::new(),
            windowed,
            frame_memory: None,
            window: None,
        }
    }

    /// A window when the positions of every frame take more than `frame_memory`: then blocks
    /// are kept and decoded on demand into a window of as many frames as fit.
    fn window_for(frame_memory: Option<u64>, h: &Header, t: &Tables) -> Option<FrameWindow> {
        let memory = frame_memory?;
        let per_un = std::mem::size_of::<[f32; 3]>() as u64;
        let all: u64 = t.uns.iter().map(|u| u64::from(h.frames - u.rigid_end) * per_un).sum();
        if all <= memory {
            return None;
        }
        let per_frame = (t.uns.len() as u64 * per_un).max(1);
        Some(FrameWindow::new(h, u32::try_from(memory / per_frame).unwrap_or(u32::MAX)))
    }

    /// Parses every complete section at the front of `data`; returns the bytes consumed.
    fn consume(&mut self, data: &[u8]) -> Result<usize> {
        let mut pos = 0;
        if self.stage == Stage::Preamble {
            match parse_preamble(data)? {
                None => return Ok(0),
                Some(minor) => {
                    self.version_minor = minor;
                    self.stage = Stage::Header;
                    pos = PREAMBLE_BYTES;
                }
            }
        }
        while self.stage != Stage::Done {
            let Some((section, len)) = next_section(&data[pos..])? else { break };
            self.section(&section)?;
            pos += len;
        }
        if self.stage == Stage::Done && pos < data.len() {
            return Err(ErrorKind::TrailingBytes(data.len() - pos).into());
        }
        Ok(pos)
    }

    /// Takes one section: counted, skipped if ancillary and unknown, checked to be the one the
    /// stage expects, then parsed into the tables or frames.
    fn section(&mut self, s: &Section<'_>) -> Result<()> {
        self.count_size(s);
        // Skip what we do not know but may ignore (SPEC §3).
        let known = [tag::HEAD, tag::NODE, tag::COLR, tag::FACE, tag::RBOD, tag::CRBT, tag::UNOD, tag::FRAM, tag::END];
        if !known.contains(&s.tag) {
            if s.is_ancillary() {
                return Ok(());
            }
            return Err(Error::malformed(format!("unknown critical section {} (SPEC §3)", s.name())));
        }
        if self.stage == Stage::Header {
            if s.tag != tag::HEAD {
                return Err(Error::malformed(format!("section {} before HEAD (SPEC §3)", s.name())));
            }
            self.header = Some(Header::parse(s.payload, self.version_minor)?);
            self.stage = Stage::Faces;
            return Ok(());
        }
        let h = self.header.clone().expect("header parsed in an earlier stage");
        self.expect(s, &h)?;
        if s.tag == tag::END {
            if !s.payload.is_empty() {
                return Err(Error::malformed("END_ section is not empty (SPEC §3)"));
            }
            self.stage = Stage::Done;
            return Ok(());
        }
        let body = unpack_body(s, &mut self.budget)?;
        let body_bytes = body.len() as u64;
        if self.stage == Stage::Frames {
            if let Some(window) = &mut self.window {
                // Kept, and still charged: decoded when asked for.
                window.add_block(body, &h)?;
                if window.arrived() == h.frames {
                    self.stage = Stage::End;
                }
                return Ok(());
            }
        }
        self.parse_body(&body, &h)?;
        // The inflated body was temporary: what it decoded into is charged separately.
        self.budget.release(body_bytes);
        Ok(())
    }

    /// Adds the section's bytes to its tag's total in the section sizes.
    fn count_size(&mut self, s: &Section<'_>) {
        let size = (s.payload.len() + format::SECTION_OVERHEAD_BYTES) as u64;
        match self.sizes.iter_mut().find(|(name, _)| *name == s.name()) {
            Some((_, total)) => *total += size,
            None => self.sizes.push((s.name(), size)),
        }
        if let Some(file) = &mut self.file {
            file.section_sizes = self.sizes.clone();
        }
    }

    /// Fails unless `s` is the section the stage expects, after the stages of optional
    /// sections the header says are absent.
    fn expect(&mut self, s: &Section<'_>, h: &Header) -> Result<()> {
        if self.stage == Stage::Faces && !h.has_faces() {
            self.stage = Stage::Nodes;
        }
        if self.stage == Stage::Colors && !h.has_colors() {
            self.stage = Stage::RigidBodies;
        }
        let expected = match self.stage {
            Stage::Nodes => tag::NODE,
            Stage::Colors => tag::COLR,
            Stage::Faces => tag::FACE,
            Stage::RigidBodies => tag::RBOD,
            Stage::CrbTree => tag::CRBT,
            Stage::Uns => tag::UNOD,
            Stage::Frames => tag::FRAM,
            Stage::End => tag::END,
            Stage::Preamble | Stage::Header | Stage::Done => unreachable!("handled by the caller"),
        };
        if s.tag != expected {
            return Err(Error::malformed(format!(
                "section {} where {} was expected (SPEC §3)",
                s.name(),
                container::tag_name(expected)
            )));
        }
        Ok(())
    }

    /// Parses the inflated `body` of the stage's section and moves to the next stage; after
    /// `UNOD`, the file is made, ready for its frames.
    fn parse_body(&mut self, body: &[u8], h: &Header) -> Result<()> {
        let t = &mut self.tables;
        let b = &mut self.budget;
        match self.stage {
            Stage::Faces => {
                tables::parse_faces(body, h.nodes, b, t)?;
                self.stage = Stage::Nodes;
            }
            Stage::Nodes => {
                tables::parse_nodes(body, h, b, t)?;
                self.stage = Stage::Colors;
            }
            Stage::Colors => {
                tables::parse_colors(body, h, b, t)?;
                self.stage = Stage::RigidBodies;
            }
            Stage::RigidBodies => {
                tables::parse_rigid_bodies(body, h, b, t)?;
                self.stage = Stage::CrbTree;
            }
            Stage::CrbTree => {
                tables::parse_crb_tree(body, h, b, t)?;
                self.stage = Stage::Uns;
            }
            Stage::Uns => {
                tables::parse_uns(body, h, b, t)?;
                let tables = std::mem::take(t);
                self.window = ParseState::window_for(self.frame_memory, h, &tables);
                let frames = FrameData::new(h, &tables, b, self.windowed || self.window.is_some())?;
                let un_nodes = tables.uns.iter().map(|u| u.node).collect();
                self.file = Some(CrbFile { header: h.clone(), tables, frames, un_nodes, section_sizes: self.sizes.clone() });
                self.stage = Stage::Frames;
            }
            Stage::Frames => {
                let file = self.file.as_mut().expect("tables parsed before frames");
                file.frames.parse_block(body, &file.header, &file.tables, b)?;
                if file.frames.frames_ready == file.header.frames {
                    self.stage = Stage::End;
                }
            }
            _ => unreachable!("handled by the caller"),
        }
        Ok(())
    }
}

impl StreamDecoder {
    /// A decoder that has seen no bytes yet.
    pub fn new(limits: Limits) -> StreamDecoder {
        StreamDecoder { pending: Vec::new(), state: ParseState::new(&limits, false) }
    }

    /// A decoder for reading frames once, in order, in bounded memory: the positions of each
    /// block are allocated as it is decoded, and [`StreamDecoder::release_frames_before`] frees
    /// those of the frames already used. Memory then holds the tables, the CRB transforms and
    /// about one block of positions, however long the file.
    pub fn windowed(limits: Limits) -> StreamDecoder {
        StreamDecoder { pending: Vec::new(), state: ParseState::new(&limits, true) }
    }

    /// A decoder for playing and seeking in bounded memory: when the positions of every frame
    /// would take more than `frame_memory` bytes, the frame blocks are kept as they arrive and
    /// decoded when asked for ([`StreamDecoder::load_frame`], [`StreamDecoder::decode_ahead`])
    /// into a window of as many frames as fit (at least one block); frames behind the window
    /// are dropped and decoded again from a checkpoint when asked for again. A file whose
    /// positions fit is decoded as it arrives, as by [`StreamDecoder::new`].
    pub fn with_frame_memory(limits: Limits, frame_memory: u64) -> StreamDecoder {
        let mut state = ParseState::new(&limits, false);
        state.frame_memory = Some(frame_memory);
        StreamDecoder { pending: Vec::new(), state }
    }

    /// Frames that can be asked for: `0..frames_ready()` (those whose blocks have arrived).
    pub fn frames_ready(&self) -> u32 {
        match (&self.state.window, &self.state.file) {
            (Some(w), _) => w.arrived(),
            (None, Some(file)) => file.frames_ready(),
            (None, None) => 0,
        }
    }

    /// The window's length in frames, when the file is decoded on demand
    /// ([`StreamDecoder::with_frame_memory`]).
    pub fn window_frames(&self) -> Option<u32> {
        self.state.window.as_ref().map(FrameWindow::window)
    }

    /// The frames whose positions are held now.
    pub fn resident_frames(&self) -> std::ops::Range<u32> {
        self.file().map_or(0..0, |f| f.frames.frames_released..f.frames.frames_ready)
    }

    /// Makes frame `f` reconstructible through [`StreamDecoder::file`], decoding its block
    /// (from a checkpoint when it is behind the window) if needed; later calls to
    /// [`StreamDecoder::decode_ahead`] keep it. Without a window, only checks that `f` is ready.
    pub fn load_frame(&mut self, f: u32) -> Result<()> {
        let s = &mut self.state;
        let (Some(window), Some(file)) = (&mut s.window, &mut s.file) else {
            return match self.frames_ready() {
                ready if f < ready => Ok(()),
                ready => Err(Error::bad_request(format!("frame {f} is not available ({ready} frames ready)"))),
            };
        };
        window.load(f, &mut file.frames, &file.header, &file.tables, &mut s.budget)
    }

    /// Decodes the next block into the window if it has arrived and fits without dropping the
    /// frame last loaded; returns whether it did (always `false` without a window).
    pub fn decode_ahead(&mut self) -> Result<bool> {
        let s = &mut self.state;
        match (&mut s.window, &mut s.file) {
            (Some(window), Some(file)) => window.decode_ahead(&mut file.frames, &file.header, &file.tables, &mut s.budget),
            _ => Ok(false),
        }
    }

    /// Drops the stored positions of the frames before `f` (those decoded so far at most):
    /// they cannot be reconstructed afterwards ([`CrbFile::frames_released`]).
    pub fn release_frames_before(&mut self, f: u32) {
        if let Some(file) = &mut self.state.file {
            let freed = file.frames.release_before(f);
            self.state.budget.release(freed);
        }
    }

    /// Feeds the next bytes of the file and parses every section they complete.
    /// After an error the decoder is unusable.
    pub fn push(&mut self, chunk: &[u8]) -> Result<()> {
        if self.pending.is_empty() {
            // Fast path: parse straight from the caller's chunk, keep only the incomplete tail.
            let used = self.state.consume(chunk)?;
            self.pending.extend_from_slice(&chunk[used..]);
        } else {
            self.pending.extend_from_slice(chunk);
            let used = self.state.consume(&self.pending)?;
            self.pending.drain(..used);
        }
        if self.state.stage == Stage::Done && !self.pending.is_empty() {
            return Err(ErrorKind::TrailingBytes(self.pending.len()).into());
        }
        Ok(())
    }

    /// The file as parsed so far: `Some` once every table before the first frame block is in.
    pub fn file(&self) -> Option<&CrbFile> {
        self.state.file.as_ref()
    }

    /// Whether the `END_` section has been read.
    pub fn is_complete(&self) -> bool {
        self.state.stage == Stage::Done
    }

    /// The whole file; an error if the stream stopped early, or if it is decoded on demand
    /// ([`StreamDecoder::with_frame_memory`]: read it through the decoder then).
    pub fn into_file(self) -> Result<CrbFile> {
        if self.state.window.is_some() {
            return Err(Error::bad_request("a decoder with a frame window keeps its blocks: read frames through load_frame"));
        }
        self.finish()?;
        Ok(self.state.file.expect("a complete file has its tables"))
    }

    /// Checks that the whole file has arrived (up to its `END_` section): a "truncated file"
    /// error naming where it stopped otherwise.
    pub fn finish(&self) -> Result<()> {
        if !self.is_complete() {
            return Err(Error::truncated(format!("file ends inside or before the {:?} stage", self.state.stage)));
        }
        Ok(())
    }
}

impl CrbFile {
    /// Parses a whole file held in memory with the default [`Limits`].
    ///
    /// Safe for untrusted input: returns an error for any byte sequence that is not a valid
    /// file (truncated, corrupt, hostile counts), never panics, and allocates at most the
    /// limit. Trailing bytes after `END_` are an error.
    pub fn parse(bytes: &[u8]) -> Result<CrbFile> {
        CrbFile::parse_with_limits(bytes, &Limits::default())
    }

    /// [`CrbFile::parse`] with explicit limits.
    pub fn parse_with_limits(bytes: &[u8], limits: &Limits) -> Result<CrbFile> {
        let mut state = ParseState::new(limits, false);
        let used = state.consume(bytes)?;
        if state.stage != Stage::Done {
            return Err(Error::truncated(format!("file ends after {used} of its bytes, inside or before the {:?} stage", state.stage)));
        }
        Ok(state.file.expect("a complete file has its tables"))
    }

    /// The header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// The decoded tables (rigid bodies, CRB tree, unassigned nodes).
    pub fn tables(&self) -> &Tables {
        &self.tables
    }

    /// Frames `0..frames_ready()` can be reconstructed (all of them for a whole file).
    pub fn frames_ready(&self) -> u32 {
        self.frames.frames_ready
    }

    /// Bytes per section type, framing included, in file order.
    pub fn section_sizes(&self) -> &[(String, u64)] {
        &self.section_sizes
    }

    /// Triangles, if the file has them.
    pub fn faces(&self) -> Option<&[[u32; 3]]> {
        self.tables.faces.as_deref()
    }

    /// Per-node colours, if the file has them.
    pub fn colors(&self) -> Option<&[[u8; 3]]> {
        self.tables.colors.as_deref()
    }

    /// The rigid body of each node; [`NO_RB`] for an unassigned node.
    pub fn node_rb(&self) -> &[u32] {
        &self.tables.node_rb
    }

    /// Frame-0 positions that the rigid transforms apply to, nodes × 3.
    pub fn reference_positions(&self) -> &[f32] {
        &self.tables.reference
    }

    /// Node index of each unassigned node.
    pub fn un_nodes(&self) -> &[u32] {
        &self.un_nodes
    }

    /// Frames before this one were released ([`StreamDecoder::release_frames_before`]); 0 for
    /// a file parsed whole.
    pub fn frames_released(&self) -> u32 {
        self.frames.frames_released
    }

    fn check_frame(&self, f: u32) -> Result<()> {
        if f < self.frames.frames_released {
            return Err(Error::bad_request(format!("frame {f} was released (frames from {} are held)", self.frames.frames_released)));
        }
        if f >= self.frames.frames_ready {
            return Err(Error::bad_request(format!(
                "frame {f} is not available ({} of {} frames decoded)",
                self.frames.frames_ready, self.header.frames
            )));
        }
        Ok(())
    }

    fn check_len(what: &str, got: usize, want: usize) -> Result<()> {
        if got != want {
            return Err(Error::bad_request(format!("{what} buffer holds {got} values, {want} needed")));
        }
        Ok(())
    }

    /// Calls `visit(crb, transform)` for every CRB live at frame `f`.
    fn for_live_crbs(&self, f: u32, mut visit: impl FnMut(usize, &Affine)) {
        for (c, crb) in self.tables.crbs.iter().enumerate() {
            if crb.ts <= f && f <= crb.te {
                visit(c, &self.frames.crb_affine[c][(f - crb.ts) as usize]);
            }
        }
    }

    /// Number of CRBs live at frame `f` (0 when the frame is not decoded yet).
    pub fn live_crb_count(&self, f: u32) -> u32 {
        let mut n = 0;
        if f < self.frames.frames_ready {
            self.for_live_crbs(f, |_, _| n += 1);
        }
        n
    }

    /// The transform of every RB at frame `f`, 12 floats each: the row-major 3×4 matrix
    /// `[m00 m01 m02 tx m10 m11 m12 ty m20 m21 m22 tz]`; a node at reference position `p` is
    /// at `M p + t` (evaluated as [`Affine::apply`]).
    pub fn rb_transforms_into(&self, f: u32, out: &mut [f32]) -> Result<()> {
        self.check_frame(f)?;
        CrbFile::check_len("RB transform", out.len(), self.header.rb_count as usize * 12)?;
        self.for_live_crbs(f, |c, a| {
            let rows = a.to_rows();
            for &rb in self.tables.crb_rb_list(c as u32) {
                out[rb as usize * 12..][..12].copy_from_slice(&rows);
            }
        });
        Ok(())
    }

    /// The live CRB of every RB at frame `f`.
    pub fn rb_crb_into(&self, f: u32, out: &mut [u32]) -> Result<()> {
        self.check_frame(f)?;
        CrbFile::check_len("RB CRB", out.len(), self.header.rb_count as usize)?;
        self.for_live_crbs(f, |c, _| {
            for &rb in self.tables.crb_rb_list(c as u32) {
                out[rb as usize] = c as u32;
            }
        });
        Ok(())
    }

    fn reference(&self, node: usize) -> [f32; 3] {
        let r = &self.tables.reference;
        [r[node * 3], r[node * 3 + 1], r[node * 3 + 2]]
    }

    /// Calls `visit(u, position)` for every unassigned node at decoded frame `f`, in coding
    /// order. Stored positions are read in sequence, so this is O(UNs).
    fn for_un_positions(&self, f: u32, mut visit: impl FnMut(usize, [f32; 3])) {
        for group in &self.frames.groups {
            let mut k = group.frame_start[(f - self.frames.frames_released) as usize];
            for u in group.uns.clone() {
                let un = &self.tables.uns[u];
                if f >= un.rigid_end {
                    visit(u, group.stored[k]);
                    k += 1;
                } else {
                    let c = self.tables.un_crb_at(u, f) as usize;
                    visit(u, self.frames.crb_affine[c][(f - self.tables.crbs[c].ts) as usize].apply(self.reference(un.node as usize)));
                }
            }
        }
    }

    /// Positions of all unassigned nodes at frame `f`, 3 floats each, in [`CrbFile::un_nodes`] order.
    pub fn un_positions_into(&self, f: u32, out: &mut [f32]) -> Result<()> {
        self.check_frame(f)?;
        CrbFile::check_len("UN position", out.len(), self.tables.uns.len() * 3)?;
        self.for_un_positions(f, |u, p| out[u * 3..][..3].copy_from_slice(&p));
        Ok(())
    }

    /// Reconstructs every node at frame `f` into `out` (nodes × 3 floats), in
    /// O(nodes + CRBs) whatever `f` is.
    pub fn frame_into(&self, f: u32, out: &mut [f32]) -> Result<()> {
        self.check_frame(f)?;
        CrbFile::check_len("frame", out.len(), self.header.nodes as usize * 3)?;
        let reference = &self.tables.reference;
        self.for_live_crbs(f, |c, a| {
            for &rb in self.tables.crb_rb_list(c as u32) {
                for &node in self.tables.rb_nodes(rb) {
                    let n = node as usize * 3;
                    let p = a.apply([reference[n], reference[n + 1], reference[n + 2]]);
                    out[n..n + 3].copy_from_slice(&p);
                }
            }
        });
        let nodes = &self.un_nodes;
        self.for_un_positions(f, |u, p| out[nodes[u] as usize * 3..][..3].copy_from_slice(&p));
        Ok(())
    }
}
