//! Frame blocks (SPEC §11): per frame, the transforms of the live CRBs, then the stored
//! positions of the unassigned nodes, each as a residual against a prediction that only
//! looks back in time, so blocks decode in order as they stream in.

use crate::bytes::Reader;
use crate::error::{Error, ErrorKind, Result};
use crate::format::{Predictor, Profile};
use crate::header::Header;
use crate::limits::Budget;
use crate::range_coder::{BlockModels, Previous, RangeDecoder, ResidualContext};
use crate::tables::Tables;
use crate::transform::{Affine, QuantTransform};

/// Transforms and stored positions decoded so far.
#[derive(Clone, Debug, Default)]
pub struct FrameData {
    /// Per CRB, its transform at frames `ts..` (as far as decoded).
    pub crb_affine: Vec<Vec<Affine>>,
    /// Per CRB, the same transforms on their integer grid (default profile).
    pub crb_quant: Vec<Vec<QuantTransform>>,
    /// Stored UN positions, frame by frame: at frame `f`, the UNs with `rigid_end ≤ f` in
    /// coding order, from index `un_frame_start[f]`.
    pub un_stored: Vec<[f32; 3]>,
    /// Start of each decoded frame's positions in `un_stored`, plus one entry past the end.
    pub un_frame_start: Vec<usize>,
    /// Grid positions of each UN at its last three stored frames, slot `g mod 3` (default
    /// profile): all the history the predictors read.
    recent: Vec<[i32; 3]>,
    /// Frames `0..frames_ready` can be reconstructed.
    pub frames_ready: u32,
    /// CRBs live at the last decoded frame, in index order.
    live: Vec<u32>,
    /// First CRB (in start order) not yet live.
    next_crb: usize,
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

/// SPEC §10.1: the grid position of UN `u` at frame `g ≥ -1`: stored from its rigid end on,
/// the rounded rigid reconstruction before it, the rounded reference position at −1.
#[inline(always)]
pub fn grid_position_at(h: &Header, t: &Tables, d: &FrameData, u: usize, g: i64) -> Result<[i64; 3]> {
    if g >= i64::from(t.uns[u].rigid_end) {
        // Predictors look back at most two frames, which the ring still holds.
        return Ok(d.recent[u * 3 + (g % 3) as usize].map(i64::from));
    }
    rigid_grid_position(h, t, d, u, g)
}

/// [`grid_position_at`] before the UN's rigid end: a few times per UN, so kept out of the loop.
#[cold]
#[inline(never)]
fn rigid_grid_position(h: &Header, t: &Tables, d: &FrameData, u: usize, g: i64) -> Result<[i64; 3]> {
    let n = t.uns[u].node as usize;
    let p = [t.reference[n * 3], t.reference[n * 3 + 1], t.reference[n * 3 + 2]];
    let x = if g >= 0 {
        let c = t.un_crb_at(u, g as u32) as usize;
        d.crb_affine[c][(g as u32 - t.crbs[c].ts) as usize].apply(p)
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

    /// Empty state: root CRBs hold the identity at frame 0 (SPEC §11.2).
    pub fn new(h: &Header, t: &Tables, budget: &mut Budget) -> Result<FrameData> {
        budget.reserve_items::<(Vec<Affine>, Vec<QuantTransform>)>(t.crbs.len() as u64)?;
        if h.profile == Profile::Default {
            budget.reserve_items::<[[i32; 3]; 3]>(t.uns.len() as u64)?;
        }
        // Every stored position the file holds, allocated once: no growth, no slack.
        let stored: u64 = t.uns.iter().map(|u| u64::from(h.frames - u.rigid_end)).sum();
        budget.reserve_items::<[f32; 3]>(stored)?;
        let mut un_stored = Vec::new();
        let over = || Error::from(ErrorKind::LimitExceeded { needed: stored.saturating_mul(std::mem::size_of::<[f32; 3]>() as u64), limit: usize::MAX as u64 });
        un_stored.try_reserve_exact(usize::try_from(stored).map_err(|_| over())?).map_err(|_| over())?;
        let mut d = FrameData {
            crb_affine: vec![Vec::new(); t.crbs.len()],
            crb_quant: vec![Vec::new(); t.crbs.len()],
            un_stored,
            un_frame_start: vec![0],
            recent: if h.profile == Profile::Default { vec![[0; 3]; t.uns.len() * 3] } else { Vec::new() },
            ..FrameData::default()
        };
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
        let first = r.count(u64::from(h.frames), "block first frame")?;
        if first != self.frames_ready {
            return Err(Error::malformed(format!("FRAM: block starts at frame {first}, expected {} (SPEC §11)", self.frames_ready)));
        }
        let count = r.count(u64::from(h.frames), "block frame count")?;
        let longest = h.block_frames.min(h.frames - first);
        if count == 0 || count > longest {
            return Err(Error::malformed(format!("FRAM: block of {count} frames, expected 1 to {longest} (SPEC §11)")));
        }
        // Default profile: the rest of the body is one range-coded stream (SPEC §11, §3.3).
        let model_bytes = BlockModels::heap_bytes(t.crbs.len() as u64, t.uns.len() as u64);
        let mut coded = match h.profile {
            Profile::Default => {
                budget.reserve(model_bytes)?;
                Some((RangeDecoder::new(&body[r.position()..])?, BlockModels::new(t.crbs.len(), t.uns.len())))
            }
            Profile::Paper => None,
        };
        for f in first..first + count {
            self.advance_live(t, f);
            if f >= 1 {
                for i in 0..self.live.len() {
                    let c = self.live[i] as usize;
                    self.read_transform(&mut r, coded.as_mut(), h, t, budget, c, f)?;
                }
            }
            self.read_positions(&mut r, coded.as_mut(), h, t, f)?;
            budget.reserve_items::<usize>(1)?;
            self.un_frame_start.push(self.un_stored.len());
            self.frames_ready = f + 1;
        }
        match coded {
            // The decoder already failed on any read past the end; bytes left over are the
            // coder's flush padding (SPEC §11).
            Some(_) => {
                budget.release(model_bytes);
                Ok(())
            }
            None => r.finish(),
        }
    }

    /// Updates the live CRB list for frame `f` (CRBs are stored in start order).
    fn advance_live(&mut self, t: &Tables, f: u32) {
        self.live.retain(|&c| t.crbs[c as usize].te >= f);
        while self.next_crb < t.crbs.len() && t.crbs[self.next_crb].ts == f {
            self.live.push(self.next_crb as u32);
            self.next_crb += 1;
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn read_transform(&mut self, r: &mut Reader<'_>, coded: Option<&mut (RangeDecoder<'_>, BlockModels)>, h: &Header, t: &Tables, budget: &mut Budget, c: usize, f: u32) -> Result<()> {
        budget.reserve_items::<Affine>(1)?;
        let affine = match h.profile {
            Profile::Paper => {
                let mut rows = [0f32; 12];
                for v in &mut rows {
                    *v = r.f32()?;
                    if !v.is_finite() {
                        return Err(Error::malformed(format!("FRAM: CRB {c} transform at frame {f} is not finite (SPEC §11.1)")));
                    }
                }
                Affine::from_rows(&rows)
            }
            Profile::Default => {
                let (dec, models) = coded.expect("the default profile is range coded");
                budget.reserve_items::<QuantTransform>(1)?;
                let (pred, motion) = predict_transform(t, self, c, f);
                let mut v = [0i32; QuantTransform::COMPONENTS];
                for k in 0..QuantTransform::COMPONENTS {
                    let prev = &mut models.prev_transform[c][k];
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
                affine
            }
        };
        self.crb_affine[c].push(affine);
        Ok(())
    }

    /// Reads the stored positions of frame `f`: the UNs with `rigid_end ≤ f`, in coding order.
    fn read_positions(&mut self, r: &mut Reader<'_>, coded: Option<&mut (RangeDecoder<'_>, BlockModels)>, h: &Header, t: &Tables, f: u32) -> Result<()> {
        let Some((dec, models)) = coded else {
            for u in (0..t.uns.len()).filter(|&u| t.uns[u].rigid_end <= f) {
                let p = [r.f32()?, r.f32()?, r.f32()?];
                if !p.iter().all(|v| v.is_finite()) {
                    return Err(Error::malformed(format!("FRAM: UN {u} position at frame {f} is not finite (SPEC §11.1)")));
                }
                self.un_stored.push(p);
            }
            return Ok(());
        };
        for u in 0..t.uns.len() {
            let un = &t.uns[u];
            if un.rigid_end > f {
                continue;
            }
            let reference = un.reference as usize;
            // Predictions read the UN at f - 1 and f - 2 and its reference at f and f - 1: past
            // the rigid ends those are all in the rings, and only the frames just after a
            // rigid end need the general lookup.
            let in_rings = f > un.rigid_end + 1 && (!un.predictor.has_reference() || f > t.uns[reference].rigid_end);
            let (pred, motion) = if in_rings {
                let ring = |v: usize, g: i64| {
                    let q = self.recent[v * 3 + (g % 3) as usize];
                    Ok([i64::from(q[0]), i64::from(q[1]), i64::from(q[2])])
                };
                predict_position(un.predictor, f, |g| ring(u, g), |g| ring(reference, g))?
            } else {
                predict_position(un.predictor, f, |g| grid_position_at(h, t, self, u, g), |g| grid_position_at(h, t, self, reference, g))?
            };
            let first_model = un.predictor.position_model(0).expect("parse_uns allows only range-coded predictors here");
            let (position, prev) = (&mut models.position[first_model..first_model + 3], &mut models.prev_position[u]);
            let mut q = [0i64; 3];
            for a in 0..3 {
                let res = dec.residual_unchecked(&mut position[a], ResidualContext::new(prev[a], motion[a]));
                prev[a] = Previous::of(res);
                q[a] = pred[a] + res;
            }
            // One check for the three: the stream first, then the sums.
            dec.check()?;
            let what = "UN grid position (SPEC §10.1)";
            let q = [to_i32(q[0], what)?, to_i32(q[1], what)?, to_i32(q[2], what)?];
            self.recent[u * 3 + (f % 3) as usize] = q;
            self.un_stored.push(h.un_grid.position(q));
        }
        Ok(())
    }
}
