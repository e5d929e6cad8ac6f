//! The whole encoder: input scene → stages → verified file bytes.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use crb_decoder::format::{Predictor, MAX_FACES_PER_NODE, MAX_UNITS_BYTES, MAX_UN_GROUPS};
use crb_decoder::header::{MAX_FRAMES, MAX_NODES};
use crb_decoder::container::pack_body;
use crb_decoder::{CrbFile, Profile};
use serde::{Deserialize, Serialize};

use crate::backend::{Backend, BackendChoice, CpuBackend, AUTO_MIN_NODE_FRAMES};
use crate::context::Context;
use crate::error::EncodeError;
use crate::file_writer::{block_layout, write_file, FileParts};
use crate::kd_tree::{build_leaves, DEFAULT_LEAF_SIZE};
use crate::model::{Body, CrbTree};
use crate::reference_coding::node_section;
use crate::scene::Scene;
use crate::srb_combination::DEFAULT_GRID;
use crate::face_coding::CodedFaces;
use crate::model::UnPlan;
use crate::un_prediction::CodedUn;
use crate::verify::{measure_reporting, ErrorStats};
use crb_decoder::transform::PositionGrid;
use crate::{crb_generation, face_coding, heap, reference_coding, srb_combination, srb_construction, un_compression1, un_compression2, un_prediction};

/// Default frames per `FRAM` block: small enough that playback starts after a fraction of a
/// second of data, large enough that the block's fresh models learn the residuals.
pub const DEFAULT_BLOCK_FRAMES: u32 = 16;

/// Default frames of the first `FRAM` block. The blocks after it double up to
/// [`EncodeOptions::block_frames`], so a viewer shows frame 0 after decoding one frame, and each
/// block decodes in less time than the frames before it take to play.
pub const DEFAULT_FIRST_BLOCK_FRAMES: u32 = 1;

/// Called with the name of a stage and the fraction of it done: 0 as it starts, then, for the
/// stages that run long (SRB construction, entropy coding, verification), after each further
/// percent. May be
/// called from several threads at once, so fractions of one stage can arrive out of order.
pub type StageCallback = std::sync::Arc<dyn Fn(&str, f64) + Send + Sync>;

/// How to encode.
#[derive(Clone)]
pub struct EncodeOptions {
    /// Maximum Euclidean error of any decoded node at any frame, scene units.
    pub eps: f64,
    /// Default (quantised, entropy coded) or paper (what the paper stores).
    pub profile: Profile,
    /// KD-tree leaf size k.
    pub leaf_size: usize,
    /// Cells per axis of the SRB-combination grid.
    pub grid: usize,
    /// Frames of the longest `FRAM` block.
    pub block_frames: u32,
    /// Frames of the first `FRAM` block; each block after it is twice as long as the one before,
    /// up to `block_frames` (see [`crate::file_writer::block_layout`]).
    pub first_block_frames: u32,
    /// Name of the scene unit written to the header.
    pub units: String,
    /// Called as each stage starts and as long stages progress.
    pub on_stage: Option<StageCallback>,
    /// CPU, GPU or auto (see [`select_backend`]).
    pub backend: BackendChoice,
    /// Whether to trade some encode time for memory: motions held compact through the body
    /// stages and freed heap pages handed back between stages. `None`: on for scenes of at
    /// least [`LOW_MEMORY_AUTO_BYTES`] of positions. The file is the same either way.
    pub low_memory: Option<bool>,
    /// How many groups the unassigned nodes are coded in (SPEC §10), each group's positions a
    /// stream of every block that a decoder can decode in parallel with the others. `None`: by
    /// the number of UNs ([`crate::un_prediction::group_count`]). At most 64, and at most one
    /// group per UN.
    pub un_groups: Option<u32>,
    /// Which decomposition the file holds (default profile; the paper profile always keeps
    /// the rigid bodies it finds).
    pub decomposition: Decomposition,
}

/// Which decomposition of the scene a default-profile file holds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Decomposition {
    /// The smaller file of two: the rigid bodies found, or every node unassigned. Rigid bodies
    /// can cost more than they save (many small, short-lived CRBs at a coarse ε); the
    /// alternative is costed on a sample of the scene first (runs of nodes, every frame) and coded
    /// in full only where the sample says it may be smaller, so the choice is by coded bytes.
    #[default]
    Smallest,
    /// The rigid bodies found, whatever they cost.
    RigidBodies,
    /// No rigid bodies: every node unassigned (the benchmark's reference line).
    Unassigned,
}

/// Size of the input positions (binary32) from which [`EncodeOptions::low_memory`] is on by
/// default. Below it the memory saved is small, and remaking transforms costs 3–10 % of the
/// encode on scenes of many small bodies.
pub const LOW_MEMORY_AUTO_BYTES: u64 = 256 << 20;

impl Default for EncodeOptions {
    fn default() -> EncodeOptions {
        EncodeOptions {
            eps: 0.01,
            profile: Profile::Default,
            leaf_size: DEFAULT_LEAF_SIZE,
            grid: DEFAULT_GRID,
            block_frames: DEFAULT_BLOCK_FRAMES,
            first_block_frames: DEFAULT_FIRST_BLOCK_FRAMES,
            units: "m".to_string(),
            on_stage: None,
            backend: BackendChoice::default(),
            low_memory: None,
            un_groups: None,
            decomposition: Decomposition::default(),
        }
    }
}

/// Names of the timed stages, in order.
pub const STAGES: [&str; 7] =
    ["srb_construction", "srb_combination", "un_compression_1", "crb_construction", "un_compression_2", "entropy_coding", "verification"];

/// What an encode did. Its serde form is what every front end shows: `crb encode --json`, a
/// service job's `report`, the Python `EncodeReport`'s attributes (the error statistics at the
/// top level, `total_seconds` as `seconds`). Fields missing when read take their defaults, so
/// reports stored by an older crb still read.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EncodeReport {
    /// Nodes of the scene.
    pub nodes: usize,
    /// Frames of the scene.
    pub frames: usize,
    /// Rigid bodies.
    pub rbs: usize,
    /// Composite rigid bodies.
    pub crbs: usize,
    /// Unassigned nodes.
    pub uns: usize,
    /// Node-frames stored as UN positions.
    pub un_stored_node_frames: u64,
    /// SRBs built from the KD-tree leaves.
    pub srbs: usize,
    /// File size.
    pub bytes: usize,
    /// frames × nodes × 12 over the file size.
    pub compression_factor: f64,
    /// The error bound the file was encoded with, scene units (`eps_rel` resolved).
    pub eps: f64,
    /// Measured by decoding the file.
    #[serde(flatten)]
    pub errors: ErrorStats,
    /// Seconds per stage, in [`STAGES`] order.
    pub stage_seconds: Vec<(String, f64)>,
    /// Wall time of the whole encode.
    #[serde(rename = "seconds")]
    pub total_seconds: f64,
    /// Live CRBs at each frame.
    pub live_crbs_per_frame: Vec<u32>,
    /// Backend that ran the heavy stages: "cpu" or "gpu: <adapter>".
    pub backend: String,
    /// The decomposition written: `rigid_bodies` or `unassigned` ([`Decomposition`]).
    pub decomposition: Decomposition,
    /// Bytes of the file with every node unassigned, where the encoder costed that
    /// alternative to the rigid bodies it found: estimated from a sample, or exact where it
    /// then coded it in full.
    pub unassigned_bytes: Option<UnassignedCost>,
}

/// What the file with every node unassigned would take ([`EncodeReport::unassigned_bytes`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", content = "bytes")]
pub enum UnassignedCost {
    /// Estimated from a sample of the scene ([`Decomposition::Smallest`]).
    Estimated(usize),
    /// Coded in full.
    Exact(usize),
}

/// A finished encode.
pub struct Encoded {
    /// The `.crb` file.
    pub bytes: Vec<u8>,
    /// What happened.
    pub report: EncodeReport,
}

/// Radius of UN compression 1's searches: the median diagonal of the KD-tree leaves, i.e. the
/// size of the neighbourhood an SRB would have come from.
fn search_radius(ctx: &Context, leaves: &[Vec<u32>]) -> f32 {
    let mut diagonals: Vec<f32> = leaves
        .iter()
        .filter(|l| l.len() >= 3)
        .map(|leaf| {
            let (lo, hi) = crate::scene::bounding_box(leaf.iter().map(|&n| ctx.reference[n as usize]));
            (0..3).map(|a| (hi[a] - lo[a]).powi(2)).sum::<f32>().sqrt()
        })
        .collect();
    if diagonals.is_empty() {
        return 1.0;
    }
    let mid = diagonals.len() / 2;
    *diagonals.select_nth_unstable_by(mid, f32::total_cmp).1
}

/// Refuses, before any work, what the stages or the format cannot take: each limit is the
/// format's (SPEC §4), so a file that passes here is one the decoder accepts.
fn check_inputs(scene: &Scene, opts: &EncodeOptions) -> Result<(), EncodeError> {
    let invalid_scene = |m: String| Err(EncodeError::InvalidScene(m));
    if scene.frames == 0 || scene.nodes == 0 {
        return invalid_scene(format!("the scene is empty ({} frames, {} nodes)", scene.frames, scene.nodes));
    }
    if scene.frames > MAX_FRAMES as usize {
        return invalid_scene(format!("{} frames, more than the format's {MAX_FRAMES}", scene.frames));
    }
    if scene.nodes > MAX_NODES as usize {
        return invalid_scene(format!("{} nodes, more than the format's {MAX_NODES}", scene.nodes));
    }
    if scene.positions.len() != scene.frames * scene.nodes * 3 {
        return invalid_scene(format!("{} coordinates for {} frames of {} nodes", scene.positions.len(), scene.frames, scene.nodes));
    }
    if let Some(at) = scene.positions.scan(|offset, chunk| chunk.iter().position(|v| !v.is_finite()).map(|i| offset + i)) {
        let (frame, node) = (at / 3 / scene.nodes, at / 3 % scene.nodes);
        return invalid_scene(format!("frame {frame}, node {node}: non-finite coordinate {}", scene.positions[at]));
    }
    if let Some(faces) = &scene.faces {
        if faces.len() as u64 > MAX_FACES_PER_NODE * scene.nodes as u64 {
            return invalid_scene(format!("{} triangles for {} nodes, more than the format's {MAX_FACES_PER_NODE} a node", faces.len(), scene.nodes));
        }
        if let Some(kind) = crate::input::bad_face_index(faces, scene.nodes) {
            return invalid_scene(kind.to_string());
        }
    }
    if !(scene.frame_rate > 0.0 && scene.frame_rate.is_finite()) {
        return invalid_scene(format!("the frame rate must be a positive number, not {}", scene.frame_rate));
    }
    opts.check()
}

impl EncodeOptions {
    /// Refuses options the stages or the format cannot take, whatever the scene
    /// ([`EncodeError::InvalidOptions`]); [`encode`] checks them first, and
    /// [`crate::request::EncodeRequest`] before a scene is read.
    pub fn check(&self) -> Result<(), EncodeError> {
        let invalid = |m: String| Err(EncodeError::InvalidOptions(m));
        if !(self.eps > 0.0 && self.eps.is_finite()) {
            return invalid(format!("the error bound must be a positive number, not {}", self.eps));
        }
        if self.block_frames == 0 || self.first_block_frames == 0 {
            return invalid("blocks must hold at least one frame".into());
        }
        if self.un_groups.is_some_and(|g| g == 0 || g > MAX_UN_GROUPS) {
            return invalid(format!("UN groups must be 1 to {MAX_UN_GROUPS}"));
        }
        if self.first_block_frames > self.block_frames {
            return invalid(format!("the first block ({} frames) cannot be longer than the longest block ({} frames)", self.first_block_frames, self.block_frames));
        }
        if self.units.len() > MAX_UNITS_BYTES {
            return invalid(format!("the unit name is {} bytes long; the format stores at most {MAX_UNITS_BYTES}", self.units.len()));
        }
        if self.leaf_size == 0 || self.grid == 0 {
            return invalid(format!("the leaf size ({}) and the grid ({}) must be at least 1", self.leaf_size, self.grid));
        }
        Ok(())
    }
}

/// Encodes `scene` and verifies the result: the returned bytes decode to within `opts.eps` of
/// the scene at every node and frame, or this returns an error.
pub fn encode(scene: &Scene, opts: &EncodeOptions) -> crate::error::Result<Encoded> {
    let mut backend = select_backend(opts.backend, scene.nodes, scene.frames)?;
    encode_with(scene, opts, &mut *backend)
}

/// The backend for `choice` on a scene of `nodes` × `frames`. Here rather than in `backend`:
/// `gpu` implements [`Backend`], so only a module above both may name both.
pub fn select_backend(choice: BackendChoice, nodes: usize, frames: usize) -> Result<Box<dyn Backend>, EncodeError> {
    match choice {
        BackendChoice::Cpu => Ok(Box::new(CpuBackend)),
        #[cfg(feature = "gpu")]
        BackendChoice::Gpu => Ok(Box::new(crate::gpu::GpuBackend::new()?)),
        #[cfg(not(feature = "gpu"))]
        BackendChoice::Gpu => Err(EncodeError::NoGpuAdapter("this crb was built without the `gpu` feature".to_string())),
        BackendChoice::Auto => {
            if nodes.saturating_mul(frames) < AUTO_MIN_NODE_FRAMES {
                return Ok(Box::new(CpuBackend));
            }
            #[cfg(feature = "gpu")]
            if let Ok(gpu) = crate::gpu::GpuBackend::new() {
                if !gpu.is_software() {
                    return Ok(Box::new(gpu));
                }
            }
            Ok(Box::new(CpuBackend))
        }
    }
}

/// [`encode`] on a given backend (`opts.backend` is not consulted): tests inject a configured
/// GPU backend here, and a caller encoding many scenes keeps one device open.
pub fn encode_with(scene: &Scene, opts: &EncodeOptions, backend: &mut dyn Backend) -> crate::error::Result<Encoded> {
    let start = Instant::now();
    check_inputs(scene, opts)?;
    let mut clock = StageClock::start(opts.on_stage.as_ref());
    let mut ctx = Context::new(scene, opts.eps, opts.profile)?;
    ctx.low_memory = opts.low_memory.unwrap_or(scene.raw_bytes() >= LOW_MEMORY_AUTO_BYTES);
    backend.prepare(&ctx)?;
    let backend = &*backend;
    let decomposition = match opts.profile {
        Profile::Paper => Decomposition::RigidBodies,
        Profile::Default => opts.decomposition,
    };
    let found = decompose(&ctx, backend, opts, decomposition, &mut clock)?;
    let srbs = found.srbs;
    let faces = code_faces(&ctx, scene);
    let blocks = block_layout(scene.frames as u32, opts.first_block_frames, opts.block_frames);
    let initial = (ctx.un_grid, ctx.reference.clone());
    let coded = clock.steps(blocks.len());
    let mut file = write_decomposition(&mut ctx, scene, opts, faces.as_ref(), found, &blocks, &|| coded.step())?;
    let mut unassigned_bytes = None;
    if decomposition == Decomposition::Smallest && file.rbs > 0 {
        // A scene of few nodes is coded in full at once: its sample would be the scene.
        let code_in_full = match sample_nodes(ctx.nodes) {
            Some(sampled) => {
                let estimate = estimate_unassigned(scene, opts, &initial.0, &initial.1, sampled)?;
                unassigned_bytes = Some(UnassignedCost::Estimated(estimate));
                (estimate as f64) < file.bytes.len() as f64 * CONFIRM_ESTIMATE_BELOW
            }
            None => true,
        };
        if code_in_full {
            (ctx.un_grid, ctx.reference) = initial;
            let coded = clock.steps(blocks.len());
            let everything = Decomposed::unassigned(ctx.nodes);
            let all = write_decomposition(&mut ctx, scene, opts, faces.as_ref(), everything, &blocks, &|| coded.step())?;
            unassigned_bytes = Some(UnassignedCost::Exact(all.bytes.len()));
            if all.bytes.len() < file.bytes.len() {
                file = all;
            }
        }
    }
    clock.next();
    // Verification decodes every stored position: free the encoder's working state (the
    // node-major trajectories) first, so they are not held at once.
    drop(ctx);
    let verified = clock.steps(scene.frames);
    let errors = verify(&file.bytes, scene, opts.eps, &|| verified.step())?;
    clock.next();
    let report = EncodeReport {
        nodes: scene.nodes,
        frames: scene.frames,
        rbs: file.rbs,
        crbs: file.crbs,
        uns: file.uns,
        un_stored_node_frames: file.un_stored_node_frames,
        srbs,
        bytes: file.bytes.len(),
        compression_factor: scene.raw_bytes() as f64 / file.bytes.len() as f64,
        errors,
        eps: opts.eps,
        stage_seconds: clock.times.into_iter().map(|(stage, secs)| (stage.to_string(), secs)).collect(),
        total_seconds: start.elapsed().as_secs_f64(),
        live_crbs_per_frame: file.live_crbs_per_frame,
        backend: backend.name(),
        decomposition: if file.rbs > 0 { Decomposition::RigidBodies } else { Decomposition::Unassigned },
        unassigned_bytes,
    };
    Ok(Encoded { bytes: file.bytes, report })
}

/// How much larger than the file of the rigid bodies the estimate of the all-unassigned file
/// may be for the encoder still to code that file in full and compare: the estimate errs
/// high. On fem_bunny at 50 mm it comes under 1.1× and the exact file is 0.85× the rigid one;
/// at 10 mm it is 1.15× (the exact file 1.07×), not confirmed.
const CONFIRM_ESTIMATE_BELOW: f64 = 1.1;

/// A decomposition ready to code: the RBs kept, their CRB tree, and each UN's plan.
struct Decomposed {
    rbs: Vec<Body>,
    tree: CrbTree,
    plans: Vec<UnPlan>,
    /// SRBs built from the KD-tree leaves.
    srbs: usize,
}

impl Decomposed {
    /// Every node unassigned, its positions stored from frame 0.
    fn unassigned(nodes: usize) -> Decomposed {
        let plans = (0..nodes as u32).map(|node| UnPlan { node, path: Vec::new(), rigid_end: 0 }).collect();
        Decomposed { rbs: Vec::new(), tree: CrbTree::default(), plans, srbs: 0 }
    }
}

/// The stages up to UN compression 2 (five stages of the clock), or none of them for
/// [`Decomposition::Unassigned`].
fn decompose(ctx: &Context, backend: &dyn Backend, opts: &EncodeOptions, decomposition: Decomposition, clock: &mut StageClock) -> crate::error::Result<Decomposed> {
    if decomposition == Decomposition::Unassigned {
        (0..5).for_each(|_| clock.next());
        return Ok(Decomposed::unassigned(ctx.nodes));
    }
    let found = rigid_bodies(ctx, backend, opts, clock)?;
    let (rbs, tree, unassigned) = composite_bodies(ctx, backend, found.rbs, found.unassigned)?;
    // The dissolved RBs' motions.
    release_free_pages(ctx);
    clock.next();
    let plans = un_compression2::compress(ctx, backend, &rbs, &tree, &unassigned)?;
    clock.next();
    Ok(Decomposed { rbs, tree, plans, srbs: found.srbs })
}

/// FACE, if the scene has triangles: its order and corners are the encoder's to choose (SPEC
/// §7), and NODE's predictions read the triangles as the decoder will.
fn code_faces(ctx: &Context, scene: &Scene) -> Option<CodedFaces> {
    let node_bytes = |t: &[[u32; 3]]| pack_body(&node_section(ctx.profile, &ctx.node_grid, &ctx.reference, t), ctx.profile == Profile::Default).len();
    scene.faces.as_deref().map(|f| face_coding::code_faces(f, scene.nodes, &node_bytes))
}

/// A decomposition coded, and what the report says of it.
struct CodedFile {
    bytes: Vec<u8>,
    rbs: usize,
    crbs: usize,
    uns: usize,
    un_stored_node_frames: u64,
    live_crbs_per_frame: Vec<u32>,
}

/// Entropy coding of one decomposition: the UNs' grid, coding order and predictors, the
/// reference positions placed, the file written. Sets `ctx.un_grid` and `ctx.reference`,
/// which the search here starts from.
fn write_decomposition(ctx: &mut Context, scene: &Scene, opts: &EncodeOptions, faces: Option<&CodedFaces>, found: Decomposed, blocks: &[std::ops::Range<u32>], on_block: &(dyn Fn() + Sync)) -> crate::error::Result<CodedFile> {
    let Decomposed { rbs, tree, mut plans, .. } = found;
    plans.sort_by_key(|p| p.node);
    let (uns, un_groups): (Vec<CodedUn>, u32) = match opts.profile {
        Profile::Default => {
            let groups = un_prediction::group_count(plans.len(), opts.un_groups);
            let (grid, uns) = un_prediction::plan_coding(ctx, &rbs, &tree, plans, groups)?;
            ctx.un_grid = grid;
            (uns, groups)
        }
        Profile::Paper => (plans.into_iter().map(|plan| CodedUn { plan, predictor: Predictor::RawFloat, reference: 0 }).collect(), 1),
    };
    let triangles = faces.map_or(&[][..], |f| &f.triangles);
    if opts.profile == Profile::Default {
        if let Some(placed) = reference_coding::place_references(ctx, &rbs, &tree, triangles, opts.eps) {
            ctx.reference = placed;
        }
    }
    let un_stored_node_frames = uns.iter().map(|u| (scene.frames as u32 - u.plan.rigid_end) as u64).sum();
    let parts = FileParts { ctx, scene, faces, rbs: &rbs, tree: &tree, uns: &uns, un_groups, block_frames: opts.block_frames, blocks, units: &opts.units, eps: opts.eps };
    let bytes = write_file(&parts, on_block)?;
    Ok(CodedFile { bytes, rbs: rbs.len(), crbs: tree.crbs.len(), uns: uns.len(), un_stored_node_frames, live_crbs_per_frame: tree.live_per_frame(scene.frames) })
}

/// Share of the scene's nodes that [`estimate_unassigned`] codes.
const ESTIMATE_SHARE: f64 = 1.0 / 32.0;

/// Nodes the estimate codes, at least; a scene of no more is coded in full instead.
const ESTIMATE_MIN_NODES: usize = 1024;

/// Runs of nodes the sample is made of: enough to be spread over the scene's regions, whose
/// motions differ.
const ESTIMATE_RUNS: usize = 16;

/// How the sample of [`estimate_unassigned`] takes a scene of `nodes` nodes: runs of `.0` nodes,
/// one every `.1`. `None`: the scene is small enough to code in full.
fn sample_nodes(nodes: usize) -> Option<(usize, usize)> {
    let target = ((nodes as f64 * ESTIMATE_SHARE) as usize).max(ESTIMATE_MIN_NODES);
    (target < nodes).then(|| (target / ESTIMATE_RUNS, nodes / target))
}

/// The size of `scene`'s file with every node unassigned (`un_grid` and `reference`: the
/// context's before any coding), estimated by coding a sample in full: every frame of runs of
/// nodes consecutive in the UN coding order (neighbours in space, so that most have the
/// neighbours they would predict from in the whole scene), `sampled.0` nodes one run in every
/// `sampled.1`. The sample's bytes scale by nodes. On the shared datasets this errs 7–31 % high
/// (a run's edge loses its neighbours), never low.
fn estimate_unassigned(scene: &Scene, opts: &EncodeOptions, un_grid: &PositionGrid, reference: &[[f32; 3]], (run, every): (usize, usize)) -> crate::error::Result<usize> {
    let all: Vec<u32> = (0..scene.nodes as u32).collect();
    let order = crb_decoder::tables::un_coding_order(opts.profile, un_grid, reference.as_flattened(), &all)
        .ok_or_else(|| EncodeError::Verification("a node leaves the position grid".into()))?;
    let mut sampled: Vec<usize> = order.chunks(run).step_by(every).flatten().map(|&n| n as usize).collect();
    sampled.sort_unstable();
    let sample = scene.subset(0..scene.frames, &sampled);
    let mut ctx = Context::new(&sample, opts.eps, opts.profile)?;
    let faces = code_faces(&ctx, &sample);
    let blocks = block_layout(scene.frames as u32, opts.first_block_frames, opts.block_frames);
    let file = write_decomposition(&mut ctx, &sample, opts, faces.as_ref(), Decomposed::unassigned(sample.nodes), &blocks, &|| ())?;
    Ok((file.bytes.len() as f64 * scene.nodes as f64 / sampled.len() as f64).round() as usize)
}

/// Times the stages of [`STAGES`] and tells `on_stage` as each starts.
struct StageClock<'a> {
    on_stage: Option<&'a StageCallback>,
    started: Instant,
    times: Vec<(&'static str, f64)>,
}

impl<'a> StageClock<'a> {
    fn start(on_stage: Option<&'a StageCallback>) -> StageClock<'a> {
        if let Some(cb) = on_stage {
            cb(STAGES[0], 0.0);
        }
        StageClock { on_stage, started: Instant::now(), times: Vec::with_capacity(STAGES.len()) }
    }

    /// Ends the current stage and starts the next, if any.
    fn next(&mut self) {
        self.times.push((STAGES[self.times.len()], self.started.elapsed().as_secs_f64()));
        self.started = Instant::now();
        if let (Some(cb), Some(next)) = (self.on_stage, STAGES.get(self.times.len())) {
            cb(next, 0.0);
        }
    }

    /// Counts `total` steps of the current stage, for its progress reports.
    fn steps(&self, total: usize) -> StageSteps<'a> {
        StageSteps { on_stage: self.on_stage, stage: STAGES[self.times.len()], total: total.max(1), done: AtomicUsize::new(0) }
    }
}

/// The steps of a stage: tells `on_stage` each time another percent of them is done (a
/// hundred calls at most, whatever the step count), whether they are counted one by one from
/// parallel threads ([`step`](Self::step)) or told as a running total ([`reach`](Self::reach)).
struct StageSteps<'a> {
    on_stage: Option<&'a StageCallback>,
    stage: &'static str,
    total: usize,
    done: AtomicUsize,
}

impl StageSteps<'_> {
    /// One more step is done.
    fn step(&self) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        self.report(done - 1, done);
    }

    /// `done` steps are done in all.
    fn reach(&self, done: usize) {
        let before = self.done.fetch_max(done, Ordering::Relaxed);
        self.report(before, done);
    }

    fn report(&self, before: usize, done: usize) {
        if let Some(cb) = self.on_stage {
            if done * 100 / self.total > before * 100 / self.total {
                cb(self.stage, done as f64 / self.total as f64);
            }
        }
    }
}

/// The rigid bodies, largest first, and the nodes of none.
struct RigidBodies {
    rbs: Vec<Body>,
    unassigned: Vec<u32>,
    /// SRBs built from the KD-tree leaves.
    srbs: usize,
}

/// SRB construction, SRB combination and UN compression 1 (three stages of the clock).
fn rigid_bodies(ctx: &Context, backend: &dyn Backend, opts: &EncodeOptions, clock: &mut StageClock) -> crate::error::Result<RigidBodies> {
    let leaves = build_leaves(&ctx.reference, opts.leaf_size);
    let finished = clock.steps(leaves.len());
    let built = srb_construction::build_srbs(ctx, backend, &leaves, &|done| finished.reach(done))?;
    let srbs = built.srbs.len();
    // The bodies that lost to larger ones, and the finished bodies' binary32 transforms.
    release_free_pages(ctx);
    clock.next();
    let radius = search_radius(ctx, &leaves);
    let combined = srb_combination::combine(ctx, backend, built.srbs, opts.grid)?;
    let combined_rbs = srb_combination::union_neighbours(ctx, backend, combined.rbs, radius)?;
    let mut unassigned = built.unassigned;
    unassigned.extend(combined.unassigned);
    clock.next();
    let un1 = un_compression1::compress(ctx, backend, combined_rbs, unassigned, radius)?;
    release_free_pages(ctx);
    let mut rbs = srb_combination::union_neighbours(ctx, backend, un1.rbs, radius)?;
    // Largest first: the first RB of a CRB lends it its transforms.
    rbs.sort_by_key(|b| (std::cmp::Reverse(b.nodes.len()), b.nodes[0]));
    clock.next();
    Ok(RigidBodies { rbs, unassigned: un1.unassigned, srbs })
}

/// Hands freed heap pages back to the system, in low-memory encodes ([`heap`]).
fn release_free_pages(ctx: &Context) {
    if ctx.low_memory {
        heap::release_free_pages();
    }
}

/// CRB generation. The paper keeps every RB; the default profile dissolves the RBs whose
/// transforms cost more than their nodes as UNs ([`crb_generation::costly_rbs`]) and
/// generates the tree again without them. Returns the RBs kept, the tree and the UNs.
fn composite_bodies(ctx: &Context, backend: &dyn Backend, rbs: Vec<Body>, mut unassigned: Vec<u32>) -> crate::error::Result<(Vec<Body>, CrbTree, Vec<u32>)> {
    let tree = crb_generation::generate(ctx, backend, &rbs)?;
    let costly = match ctx.profile {
        Profile::Default => crb_generation::costly_rbs(&rbs, &tree, ctx.frames),
        Profile::Paper => Vec::new(),
    };
    let mut dissolve = vec![false; rbs.len()];
    costly.iter().for_each(|&rb| dissolve[rb as usize] = true);
    let mut kept = Vec::with_capacity(rbs.len() - costly.len());
    for (mut body, gone) in rbs.into_iter().zip(dissolve) {
        if gone {
            unassigned.extend_from_slice(&body.nodes);
        } else {
            // The stages after this one read every kept RB's transforms at every frame.
            body.motion.expand(&ctx.transform_grid);
            kept.push(body);
        }
    }
    if costly.is_empty() {
        return Ok((kept, tree, unassigned));
    }
    let tree = crb_generation::generate(ctx, backend, &kept)?;
    Ok((kept, tree, unassigned))
}

/// Decodes `bytes` with the decoder crate and measures every node-frame against `scene`: the
/// encoder's own check, so a file over ε is never returned.
fn verify(bytes: &[u8], scene: &Scene, eps: f64, on_frame: &(dyn Fn() + Sync)) -> crate::error::Result<ErrorStats> {
    let file = CrbFile::parse(bytes).map_err(|e| EncodeError::Verification(format!("the encoder wrote a file its decoder rejects: {e}")))?;
    let errors = measure_reporting(&file, scene, on_frame)?;
    // `measure` counts a non-finite position as an infinite error.
    if errors.max_error > eps {
        return Err(EncodeError::Verification(format!(
            "verification found an error of {:.6} > ε = {} at frame {}, node {}; no file written",
            errors.max_error, eps, errors.worst.0, errors.worst.1
        )));
    }
    Ok(errors)
}
