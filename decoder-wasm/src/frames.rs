//! Frame blocks (SPEC §11): per frame, the transforms of the live CRBs, then the stored
//! positions of the unassigned nodes, each as a residual against a prediction that only
//! looks back in time, so blocks decode in order as they stream in. In the default profile a
//! block holds the transforms in one range-coded stream and the UN positions in one stream
//! per UN group; groups depend on nothing but the transforms and themselves, so they decode
//! in parallel (rayon, with the `parallel` feature).

use std::ops::Range;

use crate::bytes::Reader;
use crate::error::{Error, ErrorKind, Result};
use crate::format::{Predictor, Profile};
use crate::header::Header;
use crate::limits::Budget;
use crate::range_coder::{Previous, RangeDecoder, ResidualContext, TransformModels, UnModels};
use crate::tables::Tables;
use crate::transform::{Affine, QuantTransform};

/// Transforms and stored positions decoded so far.
#[derive(Clone, Debug, Default)]
pub struct FrameData {
    /// Per CRB, its transform at frames `ts..` (as far as decoded).
    pub crb_affine: Vec<Vec<Affine>>,
    /// Per CRB, the same transforms on their integer grid (default profile).
    pub crb_quant: Vec<Vec<QuantTransform>>,
    /// Stored UN positions, one entry per UN group (SPEC §10; one group in the paper profile).
    pub groups: Vec<GroupFrames>,
    /// Frames `0..frames_ready` have been decoded.
    pub frames_ready: u32,
    /// Frames before this one have been released ([`FrameData::release_before`]).
    pub frames_released: u32,
    /// The CRB transforms of frames `0..transforms_ready` are decoded. They are kept when
    /// positions are released and not decoded again when a block is parsed a second time
    /// ([`FrameData::restore`]): they are small, and serial to decode.
    pub transforms_ready: u32,
    /// Whether stored positions are allocated block by block, to be released as they are used,
    /// rather than for the whole file at once.
    windowed: bool,
    /// CRBs live at the last decoded frame, in index order.
    live: Vec<u32>,
    /// First CRB (in start order) not yet live.
    next_crb: usize,
}

/// The stored positions of one UN group.
#[derive(Clone, Debug, Default)]
pub struct GroupFrames {
    /// The group's UNs, as coding-order indices.
    pub uns: Range<usize>,
    /// Stored positions, frame by frame from the first frame not released (`r`): at frame
    /// `f`, the group's UNs with `rigid_end ≤ f` in coding order, from index
    /// `frame_start[f - r]`.
    pub stored: Vec<[f32; 3]>,
    /// Start of each held frame's positions in `stored`, plus one entry past the end.
    pub frame_start: Vec<usize>,
    /// Grid positions of each of the group's UNs at its last three stored frames, slot
    /// `g mod 3` (default profile): all the history the predictors read.
    recent: Vec<[i32; 3]>,
}

/// What decoding needs to restart at the start of a block, frame `frame`: the two ring slots
/// of every UN that the predictors read at `frame` (`frame - 1` and `frame - 2`), per group.
/// Everything else a block reads is the tables, the kept transforms, or its own bytes.
#[derive(Clone, Debug)]
pub struct Checkpoint {
    /// The block's first frame.
    pub frame: u32,
    /// Per group, per UN, the grid positions at `frame - 1` and `frame - 2`.
    rings: Vec<Vec<[[i32; 3]; 2]>>,
}

impl Checkpoint {
    /// Bytes a checkpoint of `uns` unassigned nodes holds.
    pub fn bytes_for(uns: usize) -> u64 {
        (uns * std::mem::size_of::<[[i32; 3]; 2]>()) as u64
    }
}

/// SPEC §10.1: the prediction of an unassigned node's grid position at frame `f`, and the
/// motion it predicts (the prediction less the position at `f - 1`), a context of the
/// residual's coding (§11). `own(g)` and `reference(g)` give the grid positions of the node
/// and of its reference node at frame `g ≥ f - 2` (frame −1 is the reference position; see
/// [`grid_position_at`]).
#[inline]
pub fn predict_position(
    predictor: Predictor,
    f: u32,
    own: impl Fn(i64) -> Result<[i64; 3]>,
    reference: impl Fn(i64) -> Result<[i64; 3]>,
) -> Result<([i64; 3], [i64; 3])> {
    let f = i64::from(f);
    let p1 = own(f - 1)?;
    let motion = match predictor {
        Predictor::Order2 if f >= 1 => {
            let p2 = own(f - 2)?;
            std::array::from_fn(|a| p1[a] - p2[a])
        }
        Predictor::NeighborVelocity => {
            let (r0, r1) = (reference(f)?, reference(f - 1)?);
            std::array::from_fn(|a| r0[a] - r1[a])
        }
        Predictor::RawFloat | Predictor::Order1 | Predictor::Order2 => [0; 3],
    };
    Ok((std::array::from_fn(|a| p1[a] + motion[a]), motion))
}

/// SPEC §10.1: the grid position of UN `u` (of the group holding `recent`, whose first UN is
/// `first`) at frame `g ≥ -1`: stored from its rigid end on, the rounded rigid reconstruction
/// before it, the rounded reference position at −1.
#[inline(always)]
fn grid_position_at(h: &Header, t: &Tables, crb_affine: &[Vec<Affine>], recent: &[[i32; 3]], first: usize, u: usize, g: i64) -> Result<[i64; 3]> {
    if g >= i64::from(t.uns[u].rigid_end) {
        // Predictors look back at most two frames, which the ring still holds.
        return Ok(recent[(u - first) * 3 + (g % 3) as usize].map(i64::from));
    }
    rigid_grid_position(h, t, crb_affine, u, g)
}

/// [`grid_position_at`] before the UN's rigid end: a few times per UN, so kept out of the loop.
#[cold]
#[inline(never)]
fn rigid_grid_position(h: &Header, t: &Tables, crb_affine: &[Vec<Affine>], u: usize, g: i64) -> Result<[i64; 3]> {
    let n = t.uns[u].node as usize;
    let p = [t.reference[n * 3], t.reference[n * 3 + 1], t.reference[n * 3 + 2]];
    let x = if g >= 0 {
        let c = t.un_crb_at(u, g as u32) as usize;
        crb_affine[c][(g as u32 - t.crbs[c].ts) as usize].apply(p)
    } else {
        p
    };
    h.un_grid
        .nearest(x)
        .map(|q| q.map(i64::from))
        .ok_or_else(|| Error::malformed(format!("UN {u}: position outside the UN grid (SPEC §12.3)")))
}

/// The grid transform of CRB `c` or of its ancestor live at frame `g` (SPEC §11.2).
pub fn lineage_quant(t: &Tables, d: &FrameData, mut c: usize, g: u32) -> QuantTransform {
    while t.crbs[c].ts > g {
        c = t.crbs[c].parent.expect("a CRB starting after frame 0 has a parent") as usize;
    }
    d.crb_quant[c][(g - t.crbs[c].ts) as usize]
}

/// SPEC §11.2: second-order prediction of CRB `c`'s grid transform at frame `f ≥ 1`, in
/// [`QuantTransform::components`] order, and the motion it predicts from `f - 1` (§11).
pub fn predict_transform(t: &Tables, d: &FrameData, c: usize, f: u32) -> ([i64; QuantTransform::COMPONENTS], [i64; QuantTransform::COMPONENTS]) {
    let flat = |q: QuantTransform| q.components().map(i64::from);
    let p1 = flat(lineage_quant(t, d, c, f - 1));
    let motion = if f < 2 {
        [0; QuantTransform::COMPONENTS]
    } else {
        let p2 = flat(lineage_quant(t, d, c, f - 2));
        // Components fit i32, so this cannot overflow i64.
        std::array::from_fn(|k| p1[k] - p2[k])
    };
    (std::array::from_fn(|k| p1[k] + motion[k]), motion)
}

/// Prediction + residual as the i32 the spec requires; `what` names the value and its section.
fn to_i32(v: i64, what: &str) -> Result<i32> {
    i32::try_from(v).map_err(|_| Error::malformed(format!("FRAM: {what} outside 32 bits")))
}

impl FrameData {
    /// State holding complete CRB tracks, as an encoder has them before writing: per CRB its
    /// grid transforms from `ts` on, with their affine forms. [`predict_transform`] then gives
    /// what a decoder will.
    pub fn from_tracks(crb_affine: Vec<Vec<Affine>>, crb_quant: Vec<Vec<QuantTransform>>, frames: u32) -> FrameData {
        FrameData { crb_affine, crb_quant, frames_ready: frames, ..FrameData::default() }
    }

    /// Empty state: root CRBs hold the identity at frame 0 (SPEC §11.2). `windowed`: stored
    /// positions are allocated (and charged to `budget`) block by block, for a reader that
    /// releases frames once used, instead of for the whole file up front.
    pub fn new(h: &Header, t: &Tables, budget: &mut Budget, windowed: bool) -> Result<FrameData> {
        budget.reserve_items::<(Vec<Affine>, Vec<QuantTransform>)>(t.crbs.len() as u64)?;
        if h.profile == Profile::Default {
            budget.reserve_items::<[[i32; 3]; 3]>(t.uns.len() as u64)?;
        }
        budget.reserve_items::<GroupFrames>(u64::from(t.un_groups))?;
        let mut groups = Vec::with_capacity(t.un_groups as usize);
        for g in 0..t.un_groups {
            let uns = t.un_group(g);
            // Every stored position the file holds, allocated once: no growth, no slack.
            let stored: u64 = if windowed { 0 } else { t.uns[uns.clone()].iter().map(|u| u64::from(h.frames - u.rigid_end)).sum() };
            budget.reserve_items::<[f32; 3]>(stored)?;
            let over = || Error::from(ErrorKind::LimitExceeded { needed: stored.saturating_mul(std::mem::size_of::<[f32; 3]>() as u64), limit: usize::MAX as u64 });
            let mut positions = Vec::new();
            positions.try_reserve_exact(usize::try_from(stored).map_err(|_| over())?).map_err(|_| over())?;
            let recent = if h.profile == Profile::Default { vec![[0; 3]; uns.len() * 3] } else { Vec::new() };
            groups.push(GroupFrames { uns, stored: positions, frame_start: vec![0], recent });
        }
        let mut d = FrameData { crb_affine: vec![Vec::new(); t.crbs.len()], crb_quant: vec![Vec::new(); t.crbs.len()], groups, windowed, ..FrameData::default() };
        for (c, crb) in t.crbs.iter().enumerate() {
            if crb.parent.is_none() {
                d.crb_affine[c].push(Affine::IDENTITY);
                d.crb_quant[c].push(h.transform_grid.identity());
            }
        }
        Ok(d)
    }

    /// Decodes one `FRAM` body, which must start at frame [`FrameData::frames_ready`].
    pub fn parse_block(&mut self, body: &[u8], h: &Header, t: &Tables, budget: &mut Budget) -> Result<()> {
        let mut r = Reader::new(body, "FRAM section");
        let frames = block_frames(&mut r, h, self.frames_ready)?;
        let (first, count) = (frames.start, frames.end - frames.start);
        // Each decoded frame adds one entry to every group's frame starts.
        budget.reserve_items::<usize>(u64::from(count) * u64::from(t.un_groups))?;
        if self.windowed {
            let stored: u64 = t.uns.iter().map(|u| u64::from(frames.end.saturating_sub(u.rigid_end.max(first)))).sum();
            budget.reserve_items::<[f32; 3]>(stored)?;
        }
        match h.profile {
            Profile::Paper => self.parse_paper_block(&mut r, t, budget, frames),
            Profile::Default => self.parse_coded_block(&mut r, h, t, budget, frames),
        }
    }

    /// SPEC §11.1: per frame, raw float transforms, then raw float positions.
    fn parse_paper_block(&mut self, r: &mut Reader<'_>, t: &Tables, budget: &mut Budget, frames: Range<u32>) -> Result<()> {
        for f in frames {
            if f < self.transforms_ready {
                // Decoded before this block was restored: skip the floats (SPEC §11.1 order).
                let live = t.crbs.iter().filter(|c| c.ts <= f && f <= c.te).count();
                if f >= 1 {
                    r.bytes(live * 12 * 4)?;
                }
            } else {
                self.parse_paper_transforms(r, t, budget, f)?;
            }
            for group in &mut self.groups {
                for u in group.uns.clone().filter(|&u| t.uns[u].rigid_end <= f) {
                    let p = [r.f32()?, r.f32()?, r.f32()?];
                    if !p.iter().all(|v| v.is_finite()) {
                        return Err(Error::malformed(format!("FRAM: UN {u} position at frame {f} is not finite (SPEC §11.1)")));
                    }
                    group.stored.push(p);
                }
                group.frame_start.push(group.stored.len());
            }
            self.frames_ready = f + 1;
        }
        r.finish()
    }

    /// SPEC §11.1: the raw float transforms of the CRBs live at frame `f`.
    fn parse_paper_transforms(&mut self, r: &mut Reader<'_>, t: &Tables, budget: &mut Budget, f: u32) -> Result<()> {
        self.advance_live(t, f);
        if f >= 1 {
            budget.reserve_items::<Affine>(self.live.len() as u64)?;
            for &c in &self.live {
                let mut rows = [0f32; 12];
                for v in &mut rows {
                    *v = r.f32()?;
                    if !v.is_finite() {
                        return Err(Error::malformed(format!("FRAM: CRB {c} transform at frame {f} is not finite (SPEC §11.1)")));
                    }
                }
                self.crb_affine[c as usize].push(Affine::from_rows(&rows));
            }
        }
        self.transforms_ready = f + 1;
        Ok(())
    }

    /// SPEC §11: the stream lengths, the transform stream, then one stream per UN group.
    fn parse_coded_block(&mut self, r: &mut Reader<'_>, h: &Header, t: &Tables, budget: &mut Budget, frames: Range<u32>) -> Result<()> {
        let mut lengths = Vec::with_capacity(t.un_groups as usize + 1);
        for _ in 0..=t.un_groups {
            lengths.push(r.count(r.remaining() as u64, "stream length")? as usize);
        }
        let mut streams = Vec::with_capacity(lengths.len());
        for &len in &lengths {
            streams.push(r.bytes(len)?);
        }
        r.finish()?;
        // Transforms decoded before the block was restored are kept (blocks never overlap).
        if frames.start >= self.transforms_ready {
            let transforms = TransformModels::heap_bytes(t.crbs.len() as u64);
            budget.reserve(transforms)?;
            self.parse_transforms(streams[0], h, t, budget, frames.clone())?;
            budget.release(transforms);
            self.transforms_ready = frames.end;
        }
        let models: u64 = self.groups.iter().map(|g| UnModels::heap_bytes(g.uns.len() as u64)).sum();
        budget.reserve(models)?;
        let crb_affine = &self.crb_affine;
        let decode = |(group, stream): (&mut GroupFrames, &&[u8])| group.parse_stream(stream, h, t, crb_affine, frames.clone());
        #[cfg(feature = "parallel")]
        {
            use rayon::prelude::*;
            self.groups.par_iter_mut().zip(&streams[1..]).try_for_each(decode)?;
        }
        #[cfg(not(feature = "parallel"))]
        self.groups.iter_mut().zip(&streams[1..]).try_for_each(decode)?;
        budget.release(models);
        self.frames_ready = frames.end;
        Ok(())
    }

    /// SPEC §11.2: the transforms of the CRBs live at each frame `f ≥ 1` of the block, from
    /// the block's transform stream.
    fn parse_transforms(&mut self, stream: &[u8], h: &Header, t: &Tables, budget: &mut Budget, frames: Range<u32>) -> Result<()> {
        let mut coded: Option<(RangeDecoder<'_>, TransformModels)> = None;
        for f in frames {
            self.advance_live(t, f);
            if f == 0 || self.live.is_empty() {
                continue;
            }
            budget.reserve_items::<(Affine, QuantTransform)>(self.live.len() as u64)?;
            if coded.is_none() {
                coded = Some((RangeDecoder::new(stream)?, TransformModels::new(t.crbs.len())));
            }
            let (dec, models) = coded.as_mut().expect("made above");
            for i in 0..self.live.len() {
                let c = self.live[i] as usize;
                let (pred, motion) = predict_transform(t, self, c, f);
                let mut v = [0i32; QuantTransform::COMPONENTS];
                for k in 0..QuantTransform::COMPONENTS {
                    let prev = &mut models.prev[c][k];
                    let res = dec.residual(&mut models.transform[k], ResidualContext::new(*prev, motion[k]))?;
                    *prev = Previous::of(res);
                    v[k] = to_i32(pred[k] + res, "transform component (SPEC §11.2)")?;
                }
                let q = QuantTransform::from_components(v);
                let affine = h
                    .transform_grid
                    .affine(&q)
                    .ok_or_else(|| Error::malformed(format!("FRAM: CRB {c} has a zero rotation at frame {f} (SPEC §11.2)")))?;
                self.crb_quant[c].push(q);
                self.crb_affine[c].push(affine);
            }
        }
        no_stray_stream(coded.is_some(), stream, "transform")
    }

    /// Drops the stored positions of the frames before `f` (at most [`FrameData::frames_ready`]);
    /// returns the bytes freed. Those frames cannot be reconstructed afterwards.
    pub fn release_before(&mut self, f: u32) -> u64 {
        let f = f.min(self.frames_ready);
        if f <= self.frames_released {
            return 0;
        }
        let drop_frames = (f - self.frames_released) as usize;
        let mut freed = 0u64;
        for group in &mut self.groups {
            let k = group.frame_start[drop_frames];
            group.stored.drain(..k);
            group.frame_start.drain(..drop_frames);
            group.frame_start.iter_mut().for_each(|s| *s -= k);
            freed += (k * std::mem::size_of::<[f32; 3]>() + drop_frames * std::mem::size_of::<usize>()) as u64;
        }
        self.frames_released = f;
        freed
    }

    /// The state to restart decoding at the next block, frame [`FrameData::frames_ready`]
    /// ([`FrameData::restore`]).
    pub fn checkpoint(&self) -> Checkpoint {
        let f = self.frames_ready as usize;
        let slot = |back: usize| (f + 3 - back) % 3;
        let rings = self
            .groups
            .iter()
            .map(|g| g.recent.chunks_exact(3).map(|r| [r[slot(1)], r[slot(2)]]).collect())
            .collect();
        Checkpoint { frame: self.frames_ready, rings }
    }

    /// Goes back (or forward) to the start of the block `c` was taken at: every stored position
    /// is dropped and the next block to parse is the one starting at `c.frame`, which must not
    /// be past the transforms decoded. Returns the bytes of stored positions freed.
    pub fn restore(&mut self, c: &Checkpoint) -> u64 {
        debug_assert!(c.frame <= self.transforms_ready);
        let f = c.frame as usize;
        let slot = |back: usize| (f + 3 - back) % 3;
        let mut freed = 0;
        for (group, rings) in self.groups.iter_mut().zip(&c.rings) {
            freed += (group.stored.len() * std::mem::size_of::<[f32; 3]>() + (group.frame_start.len() - 1) * std::mem::size_of::<usize>()) as u64;
            group.stored.clear();
            group.frame_start.truncate(1);
            for (r, saved) in group.recent.chunks_exact_mut(3).zip(rings) {
                r[slot(1)] = saved[0];
                r[slot(2)] = saved[1];
            }
        }
        self.frames_ready = c.frame;
        self.frames_released = c.frame;
        freed
    }

    /// Updates the live CRB list for frame `f` (CRBs are stored in start order).
    fn advance_live(&mut self, t: &Tables, f: u32) {
        self.live.retain(|&c| t.crbs[c as usize].te >= f);
        while self.next_crb < t.crbs.len() && t.crbs[self.next_crb].ts == f {
            self.live.push(self.next_crb as u32);
            self.next_crb += 1;
        }
    }
}

/// SPEC §11: reads a block's first frame and frame count, checks that it starts at `expected`
/// and is as long as the header allows; returns its frames.
pub fn block_frames(r: &mut Reader<'_>, h: &Header, expected: u32) -> Result<Range<u32>> {
    let first = r.count(u64::from(h.frames), "block first frame")?;
    if first != expected {
        return Err(Error::malformed(format!("FRAM: block starts at frame {first}, expected {expected} (SPEC §11)")));
    }
    let count = r.count(u64::from(h.frames), "block frame count")?;
    let longest = h.block_frames.min(h.frames - first);
    if count == 0 || count > longest {
        return Err(Error::malformed(format!("FRAM: block of {count} frames, expected 1 to {longest} (SPEC §11)")));
    }
    Ok(first..first + count)
}

/// SPEC §11: a stream that holds no value is empty.
fn no_stray_stream(used: bool, stream: &[u8], what: &str) -> Result<()> {
    if !used && !stream.is_empty() {
        return Err(Error::malformed(format!("FRAM: the {what} stream holds {} bytes but no value (SPEC §11)", stream.len())));
    }
    Ok(())
}

impl GroupFrames {
    /// SPEC §11.3: the stored positions of the group's UNs at `frames`, from the group's
    /// stream of the block; `crb_affine` holds the transforms of every frame of the block.
    fn parse_stream(&mut self, stream: &[u8], h: &Header, t: &Tables, crb_affine: &[Vec<Affine>], frames: Range<u32>) -> Result<()> {
        let first = self.uns.start;
        let mut coded: Option<(RangeDecoder<'_>, UnModels)> = None;
        for f in frames {
            for u in self.uns.clone() {
                let un = &t.uns[u];
                if un.rigid_end > f {
                    continue;
                }
                if coded.is_none() {
                    coded = Some((RangeDecoder::new(stream)?, UnModels::new(self.uns.len())));
                }
                let (dec, models) = coded.as_mut().expect("made above");
                let reference = un.reference as usize;
                // Predictions read the UN at f - 1 and f - 2 and its reference at f and f - 1: past
                // the rigid ends those are all in the rings, and only the frames just after a
                // rigid end need the general lookup.
                let in_rings = f > un.rigid_end + 1 && (!un.predictor.has_reference() || f > t.uns[reference].rigid_end);
                let recent = &self.recent;
                let (pred, motion) = if in_rings {
                    let ring = |v: usize, g: i64| {
                        let q = recent[(v - first) * 3 + (g % 3) as usize];
                        Ok([i64::from(q[0]), i64::from(q[1]), i64::from(q[2])])
                    };
                    predict_position(un.predictor, f, |g| ring(u, g), |g| ring(reference, g))?
                } else {
                    let at = |v: usize, g: i64| grid_position_at(h, t, crb_affine, recent, first, v, g);
                    predict_position(un.predictor, f, |g| at(u, g), |g| at(reference, g))?
                };
                let model = un.predictor.position_model(0).expect("parse_uns allows only range-coded predictors here");
                let res = dec.un_residuals_unchecked(models, model, u - first, motion);
                // One check for the three: the stream first, then the sums.
                dec.check()?;
                let what = "UN grid position (SPEC §10.1)";
                let q = [to_i32(pred[0] + res[0], what)?, to_i32(pred[1] + res[1], what)?, to_i32(pred[2] + res[2], what)?];
                self.recent[(u - first) * 3 + (f % 3) as usize] = q;
                self.stored.push(h.un_grid.position(q));
            }
            self.frame_start.push(self.stored.len());
        }
        no_stray_stream(coded.is_some(), stream, "UN group")
    }
}
