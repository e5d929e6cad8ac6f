//! Beyond the paper: how the stored positions of unassigned nodes are coded (default profile).
//! Positions go on a grid of step 2ε/√3 (so rounding alone stays within ε), and each grid
//! position is stored as its difference from a prediction (SPEC §10.1). Per node, the encoder
//! picks the predictor that makes the residuals smallest: the node's own motion (previous
//! position, or linear extrapolation), or the motion of a nearby node coded before it, which
//! captures the coherent flow of a fluid or a deforming sheet. Then, rather than rounding, it
//! stores the grid point within ε that is cheapest against that prediction (the prediction
//! itself where it is close enough), which removes most of the rounding noise from the
//! residuals. Since snapping changes which predictor is cheapest, the choice snaps the track
//! toward each of the few best candidates of a cheap proxy and keeps the cheapest result.
//! The grid itself may be finer than rounding needs (it is in the header): where motion is
//! smooth against ε, several grid points lie in each ε ball and snapping lands on the
//! prediction more often. A sample of the UNs coded on a few steps decides it per scene.

use crb_decoder::format::{un_group_of, un_group_range, Predictor, MAX_UN_GROUPS};
use crb_decoder::tables::un_coding_order;
use crb_decoder::transform::PositionGrid;
use rayon::prelude::*;

use crate::context::Context;
use crate::error::EncodeError;
use crate::model::{Body, CrbTree, UnPlan};

/// Earlier nodes (in coding order) tried as the reference of a neighbour predictor.
const REFERENCE_WINDOW: usize = 16;
/// Predictors, the cheapest by [`track_cost`], whose tracks are snapped to choose among them:
/// the proxy sees the residuals before snapping, which can take most of a predictor's noise.
const SNAPPED_CANDIDATES: usize = 2;

/// UNs per group at least (SPEC §10): each group's stream learns its statistics on its own in
/// every block, which costs about 100 bytes a group and block (sph_dragon at 10 mm: +0.04 % in
/// one group, +0.43 % in four, +0.9 % in eight), so small scenes keep one.
const UNS_PER_GROUP: usize = 8192;
/// Groups at most: what a browser's pool of four decoding workers, or a phone's cores, use.
const MOST_GROUPS: u32 = 4;

/// How many groups the `uns` UNs of a file are coded in (SPEC §10): `chosen` if given, else
/// enough to decode in parallel and few enough that each stream learns its statistics; at most
/// one group per UN either way.
pub fn group_count(uns: usize, chosen: Option<u32>) -> u32 {
    let groups = chosen.unwrap_or(((uns / UNS_PER_GROUP) as u32).clamp(1, MOST_GROUPS));
    groups.clamp(1, MAX_UN_GROUPS.min(uns.max(1) as u32))
}

/// A UN ready to write: its plan, predictor and reference.
pub struct CodedUn {
    /// Where it follows the tree.
    pub plan: UnPlan,
    /// How its stored positions are predicted.
    pub predictor: Predictor,
    /// Index (in coding order) of the reference UN, for the neighbour predictors.
    pub reference: u32,
}

/// UN-frames whose predictors are chosen together: the grid tracks of a chunk of UNs, and
/// those of the [`REFERENCE_WINDOW`] UNs before it, are made for the choice and dropped after
/// it. A chunk's first UNs read their references before the chunk as rounded, not as stored,
/// so longer chunks choose better: sph_dragon (81 frames) at 100 mm is 0.45 % smaller with
/// 1,213 UNs a chunk than with 256. A budget in UN-frames holds the memory of long scenes
/// where it was (fem_bunny, 381 frames: 258 UNs).
const CHOICE_CHUNK_UN_FRAMES: usize = 98_304;
/// The fewest UNs in a chunk, however many frames.
const CHOICE_CHUNK_MIN: usize = 256;

/// The UN's grid position at frame `g ≥ -1` before snapping, as the decoder derives the rigid
/// frames (SPEC §10.1): the rounded reference position at −1, the rounded reconstruction
/// through the tree before the rigid end, the rounded trajectory from it on.
fn grid_position(ctx: &Context, grid: &PositionGrid, rbs: &[Body], tree: &CrbTree, plan: &UnPlan, g: i64) -> crate::error::Result<[i32; 3]> {
    let n = plan.node;
    let p = ctx.reference[n as usize];
    let x = if g < 0 {
        p
    } else if (g as u32) < plan.rigid_end {
        let c = *plan.path.iter().rev().find(|&&c| tree.crbs[c as usize].ts <= g as u32).expect("the path covers the rigid frames");
        rbs[tree.crbs[c as usize].seed as usize].motion.transforms(&ctx.transform_grid).at(g as usize).apply(p)
    } else {
        ctx.trajectory(n)[g as usize]
    };
    grid.nearest(x).ok_or_else(|| EncodeError::Verification(format!("node {n} leaves the position grid")))
}

/// The grid positions of `plan`'s node at frames −1..frames (index `g + 1`), unsnapped.
fn grid_track(ctx: &Context, grid: &PositionGrid, rbs: &[Body], tree: &CrbTree, plan: &UnPlan) -> crate::error::Result<Vec<[i32; 3]>> {
    (-1..ctx.frames as i64).map(|g| grid_position(ctx, grid, rbs, tree, plan, g)).collect()
}
/// Bits a residual roughly costs after adaptive range coding (SPEC §3.3.2), in half bits: a
/// nonzero one pays zero flag, sign, unary length and mantissa, about twice its bit length; a
/// zero is charged two bits, not the half bit a run of zeros costs: on the shared datasets
/// that choice of weights gave the smallest files.
fn residual_cost(v: i64) -> u32 {
    if v == 0 {
        4
    } else {
        4 * (64 - v.unsigned_abs().leading_zeros()) + 2
    }
}

/// The prediction of axis `a` of `track` at index `i` under `predictor`, with `reference` the
/// reference UN's track over the same frames. Indices `i - 1` and `i - 2` are the two frames
/// before; where `track` starts at frame −1 (index `g + 1` is frame `g`), index 1 is frame 0,
/// and where it starts at frame −2, that frame repeats frame −1, so that either way Order2 at
/// frame 0 predicts frame −1. A direct transcription of `predict_position`: this runs in every
/// snap (each candidate's and the stored track's, every node-frame), so it avoids the
/// decoder's general closures; the file itself is written with `predict_position`.
#[inline(always)]
fn predicted(predictor: Predictor, i: usize, a: usize, track: &[[i32; 3]], reference: &[[i32; 3]]) -> i64 {
    let p = |k: usize| i64::from(track[k][a]);
    let r = |k: usize| i64::from(reference[k][a]);
    match predictor {
        Predictor::RawFloat | Predictor::Order1 => p(i - 1),
        Predictor::Order2 if i >= 2 => 2 * p(i - 1) - p(i - 2),
        Predictor::Order2 => p(i - 1),
        Predictor::NeighborVelocity => p(i - 1) + r(i) - r(i - 1),
    }
}

/// Per-axis first differences of a grid track: entry `3 (i − 1) + a` is axis `a` of
/// `track[i] − track[i − 1]`. Every predictor's residual is a difference of two such
/// velocities (or a velocity itself), which makes the proxy a flat loop over `i32`s.
fn velocities(track: &[[i32; 3]]) -> Vec<i32> {
    track.windows(2).flat_map(|w| [0, 1, 2].map(|a| w[1][a].wrapping_sub(w[0][a]))).collect()
}

/// [`residual_cost`] summed over `residuals`.
#[inline(always)]
fn summed_cost(residuals: impl Iterator<Item = i32>) -> u64 {
    residuals.map(|v| u64::from(magnitude_cost(v))).sum()
}

/// `a[k] − b[k]`, wrapped to `i32`. Grid indices take 30 bits, so a velocity fits 31 and a
/// difference of two is at most 2³¹ in magnitude, which [`magnitude_cost`] reads back exactly.
fn differences<'s>(a: &'s [i32], b: &'s [i32]) -> impl Iterator<Item = i32> + 's {
    a.iter().zip(b).map(|(&x, &y)| x.wrapping_sub(y))
}

/// [`residual_cost`] of `v`, a residual wrapped to `i32`, read back exactly: `f64` holds any
/// `i32`, and the magnitude of `i32::MIN` is the 2³¹ it wrapped from. The bit length comes
/// from the float's exponent, which vectorises where `leading_zeros` does not (baseline
/// x86-64 has no vector count of leading zeros).
#[inline(always)]
fn magnitude_cost(v: i32) -> u32 {
    // Biased exponent: 1022 + the bit length of |v|.
    let exponent = (f64::from(v).abs().to_bits() >> 52) as u32;
    if v == 0 { 4 } else { 4 * exponent - 4086 }
}

/// Sum of [`residual_cost`] over the stored frames (from `rigid_end` on) of a track with
/// velocities `own` under `predictor`, `reference` the reference UN's velocities.
fn track_cost(predictor: Predictor, rigid_end: u32, own: &[i32], reference: &[i32]) -> u64 {
    let from = 3 * rigid_end as usize;
    match predictor {
        Predictor::RawFloat | Predictor::Order1 => summed_cost(own[from..].iter().copied()),
        // At frame 0 Order2 predicts frame −1, as Order1 does.
        Predictor::Order2 if from == 0 => summed_cost(own[..3].iter().copied()) + summed_cost(differences(&own[3..], &own[..own.len() - 3])),
        Predictor::Order2 => summed_cost(differences(&own[from..], &own[from - 3..own.len() - 3])),
        Predictor::NeighborVelocity => summed_cost(differences(&own[from..], &reference[from..])),
    }
}

/// Steps of the UN grid tried, as fractions of the largest that rounding alone keeps within ε
/// (2ε/√3). A finer grid holds several points of the ε ball around each position, so snapping
/// finds the prediction itself more often and velocities resolve finer, while each nonzero
/// residual takes more steps: on the shared datasets 1.0 is best for a splashing fluid at
/// 10 mm, 0.6–0.8 where motion is smooth against ε (sph_dragon −4 % at 50 mm, −12 % at 100 mm;
/// fem_bunny −6 % at 10 mm). 0.9 was never the best there.
const GRID_STEP_FRACTIONS: [f64; 4] = [1.0, 0.8, 0.7, 0.6];
/// One chunk of UNs in this many (of the largest grid's coding order) is coded on each grid
/// tried, the same UNs on every grid. Whole chunks: a chunk's first UNs read references
/// before it as rounded, not as stored, a bias toward coarse grids that smaller samples (a
/// quarter chunk) turned into wrong choices.
const GRID_SAMPLE_EVERY: usize = 16;
/// The fewest chunks in the sample where there are that many.
const GRID_SAMPLE_MIN_CHUNKS: usize = 4;
/// A finer grid is tried only where at least this share of the sample's residuals are zero
/// on the grid before: it pays through predictions that land within ε, and where fewer do,
/// the extra steps of the nonzero ones cost more (sph_dragon at 10 and 20 mm, 57 % and 68 %
/// zeros on the largest grid, against 78–88 % for the scenes that gain).
const GRID_FINER_ZERO_SHARE: f64 = 0.7;
/// Candidates snapped per UN of the sample: the proxy's best alone, for half the cost.
const GRID_SAMPLE_SNAPPED: usize = 1;

/// A chunk's choices: predictor and reference of each UN.
type ChunkChoice = Vec<(Predictor, u32)>;

/// Chooses the UN grid, orders the UNs for coding and picks each one's predictor (default
/// profile).
/// - Grid: for the steps of [`GRID_STEP_FRACTIONS`] in turn, a sample of the UNs
///   ([`GRID_SAMPLE_EVERY`]) is coded, until a grid's residuals cost more by
///   [`ResidualCounts::bits`] than the best so far, or too few of them are zero to try a finer
///   one ([`GRID_FINER_ZERO_SHARE`]); the best is kept.
/// - Predictors: a proxy (the cost of the residuals before snapping) ranks the candidates, and
///   the few best are snapped and compared by the cost of what would be stored.
///
/// The grid tracks this needs are made a chunk of UNs at a time, so they are never all held
/// at once. Returns the grid (the step in `ctx` is the largest, where the search starts).
pub fn plan_coding(ctx: &Context, rbs: &[Body], tree: &CrbTree, plans: Vec<UnPlan>, groups: u32) -> crate::error::Result<(PositionGrid, Vec<CodedUn>)> {
    let chunk = (CHOICE_CHUNK_UN_FRAMES / ctx.frames.max(1)).max(CHOICE_CHUNK_MIN);
    let on = Planning { ctx, rbs, tree, plans: &plans, groups };
    let largest = ctx.un_grid;
    // The sample: every GRID_SAMPLE_EVERY-th chunk of the largest grid's coding order, the same
    // UNs on every grid (each grid orders them its own way), so that the grids are compared on
    // the same particles.
    let mut in_sample = vec![false; plans.len()];
    let mut base_order = coding_order(ctx, &largest, &plans)?;
    let every = GRID_SAMPLE_EVERY.min(base_order.len().div_ceil(chunk) / GRID_SAMPLE_MIN_CHUNKS).max(1);
    for first in (0..base_order.len()).step_by(chunk * every) {
        base_order[first..(first + chunk).min(base_order.len())].iter().for_each(|&u| in_sample[u] = true);
    }
    // Finer and finer until a grid costs more than the best so far: on the shared datasets the
    // cost falls to one minimum and rises after it, so a splashing fluid at 10 mm, best on the
    // largest step, pays for two grids' samples instead of four.
    let mut best: Option<(f64, PositionGrid, Vec<usize>)> = None;
    for fraction in GRID_STEP_FRACTIONS {
        let grid = PositionGrid { step: largest.step * fraction, ..largest };
        let order = if grid == largest { std::mem::take(&mut base_order) } else { coding_order(ctx, &grid, &plans)? };
        let sample: Vec<usize> = order.iter().copied().filter(|&u| in_sample[u]).collect();
        let counted: Vec<ResidualCounts> = (0..sample.len())
            .step_by(chunk)
            .collect::<Vec<_>>()
            .into_par_iter()
            .map(|first| {
                let mut counts = ResidualCounts::default();
                choose_chunk(on, &grid, &sample, first..(first + chunk).min(sample.len()), GRID_SAMPLE_SNAPPED, Some(&mut counts))?;
                Ok(counts)
            })
            .collect::<crate::error::Result<_>>()?;
        let mut counts = ResidualCounts::default();
        counted.iter().for_each(|c| counts.merge(c));
        let cost = counts.bits();
        if best.as_ref().is_some_and(|b| cost >= b.0) {
            break;
        }
        best = Some((cost, grid, order));
        if counts.zero_share() < GRID_FINER_ZERO_SHARE {
            break;
        }
    }
    // The chosen grid's coding order, made once above.
    let (_, grid, order) = best.expect("a grid is tried");
    let chunks: Vec<ChunkChoice> = (0..order.len())
        .step_by(chunk)
        .collect::<Vec<_>>()
        .into_par_iter()
        .map(|first| choose_chunk(on, &grid, &order, first..(first + chunk).min(order.len()), SNAPPED_CANDIDATES, None))
        .collect::<crate::error::Result<_>>()?;
    let mut plans: Vec<Option<UnPlan>> = plans.into_iter().map(Some).collect();
    let uns = order
        .iter()
        .zip(chunks.into_iter().flatten())
        .map(|(&u, (predictor, reference))| CodedUn { plan: plans[u].take().expect("each UN once"), predictor, reference })
        .collect();
    Ok((grid, uns))
}

/// What the predictor choice reads: the encoder state, the bodies and tree the rigid frames
/// come from, and the UN plans (in node order).
#[derive(Clone, Copy)]
struct Planning<'a> {
    ctx: &'a Context,
    rbs: &'a [Body],
    tree: &'a CrbTree,
    plans: &'a [UnPlan],
    /// UN groups (SPEC §10): a reference must be in its UN's group.
    groups: u32,
}

/// Indices into `plans` (in node order) in the coding order on `grid` (SPEC §10): Morton order
/// of the reference positions, which the decoder derives.
fn coding_order(ctx: &Context, grid: &PositionGrid, plans: &[UnPlan]) -> crate::error::Result<Vec<usize>> {
    let nodes: Vec<u32> = plans.iter().map(|p| p.node).collect();
    let coding = un_coding_order(ctx.profile, grid, ctx.reference.as_flattened(), &nodes).ok_or_else(|| EncodeError::Verification("a UN leaves the position grid".into()))?;
    Ok(coding.iter().map(|n| nodes.binary_search(n).expect("the order permutes the UNs")).collect())
}

/// The predictor and reference of the UNs at `range` of the coding `order` (indices into the
/// plans), on `grid`, snapping the proxy's `snapped_candidates` best of each; the residuals
/// stored are added to `counts` if given.
fn choose_chunk(on: Planning<'_>, grid: &PositionGrid, order: &[usize], range: std::ops::Range<usize>, snapped_candidates: usize, mut counts: Option<&mut ResidualCounts>) -> crate::error::Result<ChunkChoice> {
    let Planning { ctx, rbs, tree, plans, groups } = on;
    let (first, end) = (range.start, range.end);
    // The sample's subset of the order is grouped as the whole order would be.
    let group_start = |pos: usize| un_group_range(order.len(), groups, un_group_of(order.len(), groups, pos)).start;
    let lead = first.saturating_sub(REFERENCE_WINDOW);
    let rounded: Vec<Vec<[i32; 3]>> = order[lead..end].iter().map(|&u| grid_track(ctx, grid, rbs, tree, &plans[u])).collect::<crate::error::Result<_>>()?;
    // The tracks as stored, and their velocities: each UN's is snapped once its predictor is
    // chosen, so that the UNs after it are costed against the reference the decoder will see.
    // Those of the UNs before the chunk stay rounded (another thread chooses them), which
    // costs a little precision at chunk starts only.
    let mut stored = rounded.clone();
    let mut stored_velocities: Vec<Vec<i32>> = rounded.iter().map(|t| velocities(t)).collect();
    let mut chosen = Vec::with_capacity(end - first);
    for pos in first..end {
        let plan = &plans[order[pos]];
        let own = &stored_velocities[pos - lead];
        let mut candidates = vec![(Predictor::Order1, pos), (Predictor::Order2, pos)];
        candidates.extend((pos.saturating_sub(REFERENCE_WINDOW).max(group_start(pos))..pos).map(|r| (Predictor::NeighborVelocity, r)));
        // The SNAPPED_CANDIDATES cheapest by proxy, cheapest first (the earlier of equals).
        let mut by_proxy: Vec<(u64, Predictor, usize)> = candidates.into_iter().map(|(p, r)| (track_cost(p, plan.rigid_end, own, &stored_velocities[r - lead]), p, r)).collect();
        by_proxy.sort_by_key(|c| c.0);
        by_proxy.truncate(snapped_candidates);
        // The proxy's best few, tried as they will be stored: snapped toward each.
        let snapped = |&(_, p, r): &(u64, Predictor, usize)| {
            let mut track = rounded[pos - lead].clone();
            let reference = p.has_reference().then(|| stored[r - lead].as_slice());
            (snap_stored(SnapTarget { ctx, grid, node: plan.node }, p, &mut track, reference, plan.rigid_end as usize + 1, -1), p, r as u32, track)
        };
        let (_, predictor, reference, track) = by_proxy.iter().map(snapped).min_by_key(|c| c.0).expect("Order1 is always a candidate");
        if let Some(counts) = counts.as_deref_mut() {
            let reference_track = if predictor.has_reference() { &stored[reference as usize - lead] } else { &track };
            counts.add(predictor, &track, reference_track, plan.rigid_end as usize + 1);
        }
        stored_velocities[pos - lead] = velocities(&track);
        stored[pos - lead] = track;
        chosen.push((predictor, reference));
    }
    Ok(chosen)
}

/// Residuals counted by the class of the one before on the same track (SPEC §3.3.2's context,
/// in four classes) and by value, for an estimate of their coded size that sees what
/// [`residual_cost`] does not: an adaptive coder codes a zero in a run of zeros in well under
/// a bit, which is most of what a finer UN grid gains.
#[derive(Clone, Default)]
struct ResidualCounts {
    /// `[class][value + 8]`, values −8 ..= 8; index 17 counts larger magnitudes.
    counts: [[u64; 18]; 4],
    /// Bits of the larger magnitudes beyond their bin (twice their bit length).
    escape_bits: u64,
}

impl ResidualCounts {
    /// Counts the residuals of `track` from index `from` on under `predictor`.
    fn add(&mut self, predictor: Predictor, track: &[[i32; 3]], reference: &[[i32; 3]], from: usize) {
        for a in 0..3 {
            let mut class = 0usize;
            for i in from..track.len() {
                let r = i64::from(track[i][a]) - predicted(predictor, i, a, track, reference);
                let bin = if r.abs() <= 8 {
                    (r + 8) as usize
                } else {
                    self.escape_bits += 2 * u64::from(64 - r.unsigned_abs().leading_zeros());
                    17
                };
                self.counts[class][bin] += 1;
                class = (64 - r.unsigned_abs().leading_zeros()).min(3) as usize;
            }
        }
    }

    fn merge(&mut self, other: &ResidualCounts) {
        for (mine, theirs) in self.counts.iter_mut().zip(&other.counts) {
            mine.iter_mut().zip(theirs).for_each(|(m, t)| *m += t);
        }
        self.escape_bits += other.escape_bits;
    }

    /// The share of the residuals counted that are zero.
    fn zero_share(&self) -> f64 {
        let zeros: u64 = self.counts.iter().map(|row| row[8]).sum();
        let all: u64 = self.counts.iter().flatten().sum();
        zeros as f64 / all.max(1) as f64
    }

    /// The counts' empirical entropy in bits, plus the escapes' extra bits.
    fn bits(&self) -> f64 {
        let entropy = |row: &[u64; 18]| {
            let total: u64 = row.iter().sum();
            row.iter().filter(|&&c| c > 0).map(|&c| c as f64 * (total as f64 / c as f64).log2()).sum::<f64>()
        };
        self.counts.iter().map(entropy).sum::<f64>() + self.escape_bits as f64
    }
}

/// The stored grid positions of every UN over a range of frames, and at the two frames before
/// it: all the history a prediction reads (SPEC §10.1).
pub struct TrackWindow {
    /// First frame held: the range's first frame less two (frame −2 repeats frame −1).
    start: i64,
    /// Frames held per UN.
    len: usize,
    /// UN-major, in coding order: UN `u` at frame `g` is `q[u * len + (g - start)]`.
    q: Vec<[i32; 3]>,
}

impl TrackWindow {
    /// UN `u`'s grid positions, from frame `start`.
    fn track(&self, u: usize) -> &[[i32; 3]] {
        &self.q[u * self.len..(u + 1) * self.len]
    }

    /// UN `u`'s grid position at frame `g`, which the window must hold.
    pub fn at(&self, u: usize, g: i64) -> [i32; 3] {
        self.q[u * self.len + (g - self.start) as usize]
    }
}

/// Makes the [`TrackWindow`]s of a file in frame order: each stored grid position, within ε of
/// the node, is moved toward its prediction.
///
/// Rounding to the nearest grid point is one choice among up to eight: every corner of the
/// grid cell around the node that lies within ε of it keeps the bound. Taking the one whose
/// residual is cheapest turns most of the rounding noise a predictor would see into zeros:
/// where the motion is smooth to within ε, the stored track follows the prediction exactly.
/// A UN's prediction reads its own snapped past and its reference's snapped track, so the
/// UNs go in waves: those predicted from their own motion first, then those whose reference is
/// done, each wave in parallel (references come earlier in coding order). A window at a time,
/// the tracks never take the memory of all frames at once.
pub struct TrackSnapper<'a> {
    ctx: &'a Context,
    rbs: &'a [Body],
    tree: &'a CrbTree,
    uns: &'a [CodedUn],
    /// The UNs of each wave after the first (the first is every UN without a reference).
    waves: Vec<Vec<usize>>,
}

impl<'a> TrackSnapper<'a> {
    /// Snaps the tracks of `uns` (in coding order).
    pub fn new(ctx: &'a Context, rbs: &'a [Body], tree: &'a CrbTree, uns: &'a [CodedUn]) -> TrackSnapper<'a> {
        let mut wave = vec![0usize; uns.len()];
        for u in 0..uns.len() {
            if uns[u].predictor.has_reference() {
                wave[u] = wave[uns[u].reference as usize] + 1;
            }
        }
        let mut waves: Vec<Vec<usize>> = vec![Vec::new(); wave.iter().max().copied().unwrap_or(0)];
        for (u, &w) in wave.iter().enumerate() {
            if w > 0 {
                waves[w - 1].push(u);
            }
        }
        TrackSnapper { ctx, rbs, tree, uns, waves }
    }

    /// The window of `frames`, which follow those of `before` (the window before, `None` for
    /// frames from 0). Only the last two frames of `before` are kept while this one is made.
    pub fn window(&self, before: Option<TrackWindow>, frames: std::ops::Range<u32>) -> crate::error::Result<TrackWindow> {
        let start = i64::from(frames.start) - 2;
        debug_assert!(before.as_ref().map_or(start == -2, |w| w.start + w.len as i64 == start + 2));
        let carried: Option<Vec<[i32; 3]>> = before.map(|w| (0..self.uns.len()).flat_map(|u| [w.at(u, start), w.at(u, start + 1)]).collect());
        let len = frames.len() + 2;
        let mut window = TrackWindow { start, len, q: vec![[0; 3]; self.uns.len() * len] };
        window.q.par_chunks_mut(len).enumerate().try_for_each(|(u, track)| {
            for (k, g) in (start..start + 2).enumerate() {
                track[k] = match &carried {
                    Some(c) => c[u * 2 + k],
                    None => grid_position(self.ctx, &self.ctx.un_grid, self.rbs, self.tree, &self.uns[u].plan, g.max(-1))?,
                };
            }
            if !self.uns[u].predictor.has_reference() {
                self.snap(u, track, None, start)?;
            }
            Ok::<_, EncodeError>(())
        })?;
        for members in &self.waves {
            let done: Vec<(usize, Vec<[i32; 3]>)> = members
                .par_iter()
                .map(|&u| {
                    let mut track = window.track(u).to_vec();
                    self.snap(u, &mut track, Some(window.track(self.uns[u].reference as usize)), start)?;
                    Ok((u, track))
                })
                .collect::<crate::error::Result<_>>()?;
            for (u, track) in done {
                window.q[u * len..(u + 1) * len].copy_from_slice(&track);
            }
        }
        Ok(window)
    }

    /// Fills `track` (UN `u` from frame `start`, its first two frames given) with the stored
    /// grid positions, reading the reference UN's track in the same window where it has one.
    fn snap(&self, u: usize, track: &mut [[i32; 3]], reference: Option<&[[i32; 3]]>, start: i64) -> crate::error::Result<()> {
        let (ctx, un) = (self.ctx, &self.uns[u]);
        // Frames before the rigid end come first: the rounded rigid reconstruction.
        let stored_from = (i64::from(un.plan.rigid_end) - start).clamp(2, track.len() as i64) as usize;
        for (i, q) in track.iter_mut().enumerate().take(stored_from).skip(2) {
            *q = grid_position(ctx, &ctx.un_grid, self.rbs, self.tree, &un.plan, start + i as i64)?;
        }
        snap_stored(SnapTarget { ctx, grid: &ctx.un_grid, node: un.plan.node }, un.predictor, track, reference, stored_from, start);
        Ok(())
    }
}

/// The node a track is snapped for, and the grid it is stored on.
#[derive(Clone, Copy)]
struct SnapTarget<'a> {
    ctx: &'a Context,
    grid: &'a PositionGrid,
    node: u32,
}

/// Snaps `track[i]` for `i` from `from` on, in order, each toward its prediction under
/// `predictor` from the entries before it (`reference`: the reference UN's track over the
/// same frames). Index `i` is frame `i + start` of the target's node. Returns the
/// [`residual_cost`] of the snapped residuals.
fn snap_stored(target: SnapTarget<'_>, predictor: Predictor, track: &mut [[i32; 3]], reference: Option<&[[i32; 3]]>, from: usize, start: i64) -> u64 {
    // One loop per predictor, so that none decides the predictor per axis and frame.
    match (predictor, reference) {
        (Predictor::NeighborVelocity, Some(r)) => snap_each(target, track, from, start, |t, i, a| predicted(Predictor::NeighborVelocity, i, a, t, r)),
        (Predictor::Order2, _) => snap_each(target, track, from, start, |t, i, a| predicted(Predictor::Order2, i, a, t, t)),
        _ => snap_each(target, track, from, start, |t, i, a| predicted(Predictor::Order1, i, a, t, t)),
    }
}

/// [`snap_stored`] with the prediction of axis `a` at index `i` given by `predict`.
#[inline(always)]
fn snap_each(SnapTarget { ctx, grid, node }: SnapTarget<'_>, track: &mut [[i32; 3]], from: usize, start: i64, predict: impl Fn(&[[i32; 3]], usize, usize) -> i64) -> u64 {
    // Radius of the ε ball in grid steps, a hair inside it for the rounding of this
    // arithmetic (verification is the final check).
    let radius2 = (ctx.eps / grid.step).powi(2) * (1.0 - 1e-9);
    let inverse_step = 1.0 / grid.step;
    let traj = ctx.trajectory(node);
    let mut cost = 0u64;
    for i in from..track.len() {
        let pred: [i64; 3] = std::array::from_fn(|a| predict(track, i, a));
        let x = std::array::from_fn(|a| (f64::from(traj[(start + i as i64) as usize][a]) - grid.origin[a]) * inverse_step);
        track[i] = snap(x, pred, radius2);
        cost += (0..3).map(|a| u64::from(residual_cost(i64::from(track[i][a]) - pred[a]))).sum::<u64>();
    }
    cost
}

/// The grid point within `radius2` (squared, in grid steps) of `x` whose residual against
/// `pred` costs least, the nearer of equals; the nearest grid point if none is that close.
#[inline]
fn snap(x: [f64; 3], pred: [i64; 3], radius2: f64) -> [i32; 3] {
    // The prediction itself, when close enough, is the cheapest (all residuals zero): the
    // common case on smooth motion, so tested first.
    let to_pred: f64 = (0..3).map(|a| (pred[a] as f64 - x[a]).powi(2)).sum();
    if to_pred <= radius2 {
        return pred.map(|v| v as i32);
    }
    // floor without a libm call (baseline x86-64 has no rounding instruction); grid
    // coordinates fit i64 by far.
    let lo: [f64; 3] = std::array::from_fn(|a| {
        let t = x[a] as i64 as f64;
        if t > x[a] { t - 1.0 } else { t }
    });
    // Per axis, the lower and the upper neighbour: squared distance, cost, grid index.
    let side = |a: usize, up: usize| {
        let q = lo[a] as i64 + up as i64;
        let d = x[a] - lo[a] - up as f64;
        (d * d, residual_cost(q - pred[a]), q as i32)
    };
    let sides: [[(f64, u32, i32); 2]; 3] = std::array::from_fn(|a| [side(a, 0), side(a, 1)]);
    let pick = |c: [usize; 3]| {
        let d2: f64 = (0..3).map(|a| sides[a][c[a]].0).sum();
        let cost: u32 = (0..3).map(|a| sides[a][c[a]].1).sum();
        (cost, d2, c)
    };
    // The cost is a sum over axes, so the cheapest side of each axis (the nearer of equals)
    // is the cheapest point, and the answer when it lies in the ball.
    let cheapest = pick(std::array::from_fn(|a| usize::from((sides[a][1].1, sides[a][1].0) < (sides[a][0].1, sides[a][0].0))));
    if cheapest.1 <= radius2 {
        return std::array::from_fn(|a| sides[a][cheapest.2[a]].2);
    }
    let mut best = pick(std::array::from_fn(|a| usize::from(sides[a][1].0 < sides[a][0].0)));
    for corner in 0..8 {
        let c = [corner & 1, corner >> 1 & 1, corner >> 2 & 1];
        let candidate = pick(c);
        if candidate.1 <= radius2 && (candidate.0, candidate.1) < (best.0, best.1) {
            best = candidate;
        }
    }
    std::array::from_fn(|a| sides[a][best.2[a]].2)
}

#[cfg(test)]
mod tests {
    use super::*;

    const RADIUS2: f64 = 0.75 * (1.0 - 1e-9);

    fn distance2(q: [i32; 3], x: [f64; 3]) -> f64 {
        (0..3).map(|a| (f64::from(q[a]) - x[a]).powi(2)).sum()
    }

    fn residual_cost_3(q: [i32; 3], pred: [i64; 3]) -> u32 {
        (0..3).map(|a| residual_cost(i64::from(q[a]) - pred[a])).sum()
    }

    #[test]
    fn snap_takes_the_prediction_when_it_is_within_the_ball() {
        // Nearest is (1, 0, 0); the prediction (0, 0, 0) is 0.6 away, inside √0.75.
        assert_eq!(snap([0.6, 0.0, 0.0], [0, 0, 0], RADIUS2), [0, 0, 0]);
        // Two axes at 0.6: 0.72 < 0.75, still inside.
        assert_eq!(snap([0.6, 0.6, 0.0], [0, 0, 0], RADIUS2), [0, 0, 0]);
        // Three axes at 0.6: 1.08, outside; one axis at 0 and two at 1 is 0.36 + 2 · 0.16 =
        // 0.68, inside, and one zero residual cheaper than the nearest point (1, 1, 1).
        let q = snap([0.6, 0.6, 0.6], [0, 0, 0], RADIUS2);
        assert_eq!((q.iter().sum::<i32>(), q.iter().filter(|&&v| v == 0).count()), (2, 1), "{q:?}");
        // Far from the prediction, the nearest point.
        assert_eq!(snap([0.9, 0.1, 0.2], [5, 5, 5], RADIUS2), [1, 0, 0]);
    }

    #[test]
    fn snap_never_leaves_the_ball() {
        let mut rng = crb_decoder::rng::SplitMix64::new(12345);
        let mut next = || rng.next_f64();
        for _ in 0..10000 {
            let x = [next() * 20.0 - 10.0, next() * 20.0 - 10.0, next() * 20.0 - 10.0];
            let pred = [0, 1, 2].map(|a| (x[a] + next() * 4.0 - 2.0).round() as i64);
            let q = snap(x, pred, RADIUS2);
            let nearest = x.map(|v| v.round() as i32);
            assert!(distance2(q, x) <= RADIUS2 || q == nearest, "{x:?} {pred:?} → {q:?}");
            assert!(residual_cost_3(q, pred) <= residual_cost_3(nearest, pred));
        }
    }
}

#[cfg(test)]
mod cost_tests {
    use super::*;
    use crb_decoder::frames::predict_position;

    #[test]
    fn magnitude_cost_is_residual_cost() {
        for v in [0i64, 1, -1, 2, 3, -4, 1000, -65537, i64::from(i32::MAX), 1 << 31, -(1 << 31)] {
            assert_eq!(magnitude_cost(v as i32), residual_cost(v), "{v}");
        }
    }

    /// The proxy and the snapping loop predict exactly what the file's predictor does.
    #[test]
    fn track_cost_matches_the_decoder_predictions() {
        let track: Vec<[i32; 3]> = (0..20).map(|g| [g * g, 3 * g - 7, (g * 37) % 11]).collect();
        let reference: Vec<[i32; 3]> = (0..20).map(|g| [g * g + 1, 2 * g, (g * 13) % 5]).collect();
        for p in [Predictor::Order1, Predictor::Order2, Predictor::NeighborVelocity] {
            // Frame −2 repeats frame −1 (SPEC §10.1).
            let at = |t: &[[i32; 3]], g: i64| Ok(t[(g.max(-1) + 1) as usize].map(i64::from));
            for rigid_end in [0, 2] {
                let mut expected = 0u64;
                for f in rigid_end..19u32 {
                    let pred = predict_position(p, f, |g| at(&track, g), |g| at(&reference, g)).unwrap().0;
                    for a in 0..3 {
                        expected += u64::from(residual_cost(i64::from(track[f as usize + 1][a]) - pred[a]));
                    }
                }
                assert_eq!(track_cost(p, rigid_end, &velocities(&track), &velocities(&reference)), expected, "{p:?} from {rigid_end}");
            }
            // The snapping loop's predictions, from frame 0 on.
            for f in 0..19u32 {
                let pred = predict_position(p, f, |g| at(&track, g), |g| at(&reference, g)).unwrap().0;
                let snapping: [i64; 3] = std::array::from_fn(|a| predicted(p, f as usize + 1, a, &track, &reference));
                assert_eq!(snapping, pred, "{p:?} at frame {f}");
            }
        }
    }
}

