//! Playback in bounded memory: a reader's choice, not the format's. The frame blocks are kept
//! as they arrived and decoded on demand into a window of frames; what falls behind the window
//! is dropped, and a frame behind it (a seek back, a loop) is decoded again from the nearest
//! checkpoint: the decoder's state at a block's start ([`Checkpoint`]).
//!
//! Memory then holds the tables, the CRB transforms, the file's frame blocks as they came, the
//! checkpoints (no more bytes than the blocks between them: see [`FrameWindow::parse`]) and
//! `window` frames of positions, however long the scene.

use std::ops::Range;

use crate::bytes::Reader;
use crate::error::{Error, Result};
use crate::frames::{block_frames, Checkpoint, FrameData};
use crate::header::Header;
use crate::limits::Budget;
use crate::tables::Tables;

/// One arrived `FRAM` block: its frames and its unpacked body (SPEC §11).
#[derive(Debug)]
struct StoredBlock {
    frames: Range<u32>,
    body: Vec<u8>,
}

/// The frame blocks of a file and the window of them decoded ([`crate::StreamDecoder::with_frame_memory`]).
#[derive(Debug)]
pub struct FrameWindow {
    blocks: Vec<StoredBlock>,
    /// Per block, the state at its start, where one was taken.
    checkpoints: Vec<Option<Checkpoint>>,
    /// Blocks `0..parsed` have been decoded at least once (checkpoints are taken the first time).
    parsed: usize,
    /// Body bytes of the blocks decoded for the first time since the last checkpoint.
    since_checkpoint: u64,
    /// Most frames of positions held at once (at least the longest block).
    window: u32,
    /// The frame last asked for: decoding ahead never drops it.
    play_head: u32,
    /// A block that failed to decode makes every later call fail the same way.
    failed: Option<Error>,
}

impl FrameWindow {
    /// An empty window of `window` frames (raised to the header's longest block).
    pub fn new(h: &Header, window: u32) -> FrameWindow {
        FrameWindow {
            blocks: Vec::new(),
            checkpoints: Vec::new(),
            parsed: 0,
            since_checkpoint: 0,
            window: window.max(h.block_frames),
            play_head: 0,
            failed: None,
        }
    }

    /// Most frames of positions held at once.
    pub fn window(&self) -> u32 {
        self.window
    }

    /// Frames whose blocks have arrived: `0..arrived()` can be asked for.
    pub fn arrived(&self) -> u32 {
        self.blocks.last().map_or(0, |b| b.frames.end)
    }

    /// Keeps the next block's unpacked body (its budget charge stays), after checking its
    /// frame range (SPEC §11); the rest of it is checked when it is decoded.
    pub fn add_block(&mut self, body: Vec<u8>, h: &Header) -> Result<()> {
        let frames = block_frames(&mut Reader::new(&body, "FRAM section"), h, self.arrived())?;
        self.blocks.push(StoredBlock { frames, body });
        self.checkpoints.push(None);
        Ok(())
    }

    /// Makes frame `f` decoded, going back to a checkpoint when it is behind the window, and
    /// makes it the play head.
    pub fn load(&mut self, f: u32, d: &mut FrameData, h: &Header, t: &Tables, budget: &mut Budget) -> Result<()> {
        if f >= self.arrived() {
            return Err(Error::bad_request(format!("frame {f} has not arrived ({} of {} frames)", self.arrived(), h.frames)));
        }
        self.check()?;
        self.play_head = f;
        if (d.frames_released..d.frames_ready).contains(&f) {
            return Ok(());
        }
        let target = self.block_of(f);
        let mut next = self.block_of(d.frames_ready);
        // Behind the window, block 0's checkpoint at least is there (it was decoded first).
        let checkpoint = (0..=target).rev().find(|&b| self.checkpoints[b].is_some());
        if let Some(b) = checkpoint.filter(|&b| f < d.frames_released || b > next) {
            budget.release(d.restore(self.checkpoints[b].as_ref().expect("found above")));
            next = b;
        }
        for b in next..=target {
            self.parse(b, d, h, t, budget)?;
        }
        Ok(())
    }

    /// Decodes the next block if it has arrived and fits in the window beside the play head;
    /// returns whether it did. Call it while idle, so frames are ready before they are asked for.
    pub fn decode_ahead(&mut self, d: &mut FrameData, h: &Header, t: &Tables, budget: &mut Budget) -> Result<bool> {
        self.check()?;
        let b = self.block_of(d.frames_ready);
        let Some(block) = self.blocks.get(b) else { return Ok(false) };
        let keep_from = (block.frames.end.saturating_sub(self.window)).max(d.frames_released);
        if keep_from > self.play_head {
            return Ok(false);
        }
        self.parse(b, d, h, t, budget)?;
        Ok(true)
    }

    fn check(&self) -> Result<()> {
        self.failed.clone().map_or(Ok(()), Err)
    }

    /// The block holding frame `f`, or the number of blocks when `f` is past them.
    fn block_of(&self, f: u32) -> usize {
        self.blocks.partition_point(|b| b.frames.end <= f)
    }

    /// Decodes block `b`, the next after the decoded frames, dropping the oldest frames so that
    /// the window holds it. The first time a block is decoded it gets a checkpoint when the
    /// blocks since the last one hold at least as many bytes as a checkpoint: checkpoints never
    /// take more memory than the file's frames, and a seek decodes few blocks.
    fn parse(&mut self, b: usize, d: &mut FrameData, h: &Header, t: &Tables, budget: &mut Budget) -> Result<()> {
        let block = &self.blocks[b];
        budget.release(d.release_before(block.frames.end.saturating_sub(self.window)));
        if b == self.parsed {
            let size = Checkpoint::bytes_for(t.uns.len());
            if b == 0 || self.since_checkpoint >= size {
                budget.reserve(size)?;
                self.checkpoints[b] = Some(d.checkpoint());
                self.since_checkpoint = 0;
            }
            self.since_checkpoint += block.body.len() as u64;
            self.parsed += 1;
        }
        d.parse_block(&block.body, h, t, budget).inspect_err(|e| self.failed = Some(e.clone()))
    }
}
