//! Entropy coding: the pipeline's result serialised as a `.crb` file (format-spec/SPEC.md).
//! Default profile: grid positions and transforms as zigzag varint residuals against the
//! decoder's own predictions, deflated per section. Paper profile: the raw floats the paper
//! stores, uncompressed.

use crb_decoder::bytes::put_uvarint;
use crb_decoder::container::{pack_body, write_section};
use crb_decoder::format::{flags, tag, Profile, SIGNATURE, VERSION_MAJOR, VERSION_MINOR};
use crb_decoder::frames::{predict_position, predict_transform, FrameData};
use crb_decoder::range_coder::{Previous, RangeEncoder, ResidualContext, ResidualModel, TransformModels, UnModels};
use crb_decoder::transform::{Affine, QuantTransform};
use crb_decoder::{Crb, Header, Tables, Un};

use std::ops::Range;

use rayon::prelude::*;

use crate::context::Context;
use crate::face_coding::CodedFaces;
use crate::model::{Body, CrbNode, CrbTree};
use crate::reference_coding::node_section;
use crate::scene::Scene;
use crate::un_prediction::{CodedUn, TrackSnapper, TrackWindow};

/// Everything the file is made from.
pub struct FileParts<'a> {
    /// Shared encoder state.
    pub ctx: &'a Context,
    /// The input (colours, frame rate, bounding box).
    pub scene: &'a Scene,
    /// The triangles as FACE holds them, if the scene has any.
    pub faces: Option<&'a CodedFaces>,
    /// Rigid bodies, in file order.
    pub rbs: &'a [Body],
    /// The CRB tree.
    pub tree: &'a CrbTree,
    /// Unassigned nodes in coding order.
    pub uns: &'a [CodedUn],
    /// The groups they are coded in (SPEC §10; 1 in the paper profile).
    pub un_groups: u32,
    /// Frames of the longest `FRAM` block (the header's `block_frames`).
    pub block_frames: u32,
    /// The frames of each `FRAM` block, in order (from [`block_layout`]).
    pub blocks: &'a [Range<u32>],
    /// Name of the scene unit.
    pub units: &'a str,
    /// The bound promised in the header (the requested ε).
    pub eps: f64,
}

/// Appends `values` (increasing) as the first value, then gaps − 1 (SPEC §8).
fn put_increasing(out: &mut Vec<u8>, values: &[u32]) {
    let mut prev: i64 = -1;
    for &v in values {
        put_uvarint(out, (i64::from(v) - prev - 1) as u64);
        prev = i64::from(v);
    }
}

fn put_f32s(out: &mut Vec<u8>, values: &[f32]) {
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// The frames of each `FRAM` block: `first` frames, then each block twice the one before, up
/// to `longest` (SPEC §11 lets every block be as short as the encoder likes). A short first
/// block is ready to show soon after its bytes arrive, and since each block is at most twice
/// the frames before it, it can decode while they play. Each block starts with fresh models:
/// the ramp costs 0.01–0.4 % of the file on the shared datasets (BENCHMARKS.md).
pub fn block_layout(frames: u32, first: u32, longest: u32) -> Vec<Range<u32>> {
    let mut blocks = Vec::new();
    let (mut start, mut len) = (0, first.clamp(1, longest.max(1)));
    while start < frames {
        let end = frames.min(start + len);
        blocks.push(start..end);
        start = end;
        len = longest.min(len.saturating_mul(2));
    }
    blocks
}

/// Serialises the file: signature, HEAD, the static tables, the FRAM blocks, END_.
/// `on_block` is called as each FRAM block is coded (from several threads).
pub fn write_file(parts: &FileParts<'_>, on_block: &(dyn Fn() + Sync)) -> crate::error::Result<Vec<u8>> {
    let ctx = parts.ctx;
    let deflate = ctx.profile == Profile::Default;
    let mut out = Vec::new();
    out.extend_from_slice(&SIGNATURE);
    out.extend_from_slice(&VERSION_MAJOR.to_le_bytes());
    out.extend_from_slice(&VERSION_MINOR.to_le_bytes());
    let mut body = Vec::new();
    header(parts).write(&mut body);
    write_section(&mut out, tag::HEAD, &body);
    let section = |out: &mut Vec<u8>, t: [u8; 4], raw: &[u8]| write_section(out, t, &pack_body(raw, deflate));
    if let Some(faces) = parts.faces {
        section(&mut out, tag::FACE, &faces.body);
    }
    let triangles = parts.faces.map_or(&[][..], |f| &f.triangles);
    section(&mut out, tag::NODE, &node_section(ctx.profile, &ctx.node_grid, &ctx.reference, triangles));
    if let Some(colors) = &parts.scene.colors {
        section(&mut out, tag::COLR, colors.as_flattened());
    }
    section(&mut out, tag::RBOD, &rb_section(parts.rbs));
    // The decoder-side tables the frame predictions read, built beside their sections.
    let mut tables = Tables { reference: ctx.reference.as_flattened().to_vec(), ..Tables::default() };
    section(&mut out, tag::CRBT, &crb_section(parts.tree, &mut tables));
    section(&mut out, tag::UNOD, &un_section(parts.uns, parts.un_groups, ctx.profile, &mut tables));
    let seed_track = |crb: &CrbNode| -> (Vec<Affine>, Vec<_>) {
        let m = &parts.rbs[crb.seed as usize].motion;
        let range = crb.ts as usize..=crb.te as usize;
        let quant = if m.quant().is_empty() { Vec::new() } else { m.quant()[range.clone()].to_vec() };
        (m.transforms(&ctx.transform_grid).all()[range].to_vec(), quant)
    };
    let (crb_affine, crb_quant): (Vec<_>, Vec<_>) = parts.tree.crbs.iter().map(seed_track).unzip();
    let tracks = FrameData::from_tracks(crb_affine, crb_quant, ctx.frames as u32);
    // Blocks are independent (fresh models, predictions from complete tracks): code a group at
    // a time in parallel, each group from one window of UN tracks, so the tracks of all frames
    // are never held at once.
    let snapper = (ctx.profile == Profile::Default).then(|| TrackSnapper::new(ctx, parts.rbs, parts.tree, parts.uns));
    let group = rayon::current_num_threads().min((WINDOW_FRAMES / parts.block_frames).max(1) as usize);
    let mut window: Option<TrackWindow> = None;
    for group in parts.blocks.chunks(group) {
        if let Some(snapper) = &snapper {
            window = Some(snapper.window(window.take(), group[0].start..group[group.len() - 1].end)?);
        }
        let coded: Vec<Vec<u8>> = group
            .par_iter()
            .map(|frames| {
                let block = frame_block(parts, &tables, &tracks, window.as_ref(), frames.clone());
                on_block();
                block
            })
            .collect();
        for block in coded {
            write_section(&mut out, tag::FRAM, &block);
        }
    }
    write_section(&mut out, tag::END, &[]);
    Ok(out)
}

/// Frames of UN tracks made at a time, at most (a group of blocks is at least one block).
const WINDOW_FRAMES: u32 = 64;

/// HEAD (SPEC §4).
fn header(parts: &FileParts<'_>) -> Header {
    let (ctx, scene) = (parts.ctx, parts.scene);
    let (bbox_min, bbox_max) = ctx.bounding_box;
    Header {
        version_minor: VERSION_MINOR,
        profile: ctx.profile,
        frames: ctx.frames as u32,
        nodes: ctx.nodes as u32,
        eps: parts.eps,
        frame_rate: scene.frame_rate,
        units: parts.units.to_string(),
        bbox_min,
        bbox_max,
        node_grid: ctx.node_grid,
        un_grid: ctx.un_grid,
        transform_grid: ctx.transform_grid,
        rb_count: parts.rbs.len() as u32,
        crb_count: parts.tree.crbs.len() as u32,
        un_count: parts.uns.len() as u32,
        block_frames: parts.block_frames,
        flags: if scene.faces.is_some() { flags::HAS_FACES } else { 0 } | if scene.colors.is_some() { flags::HAS_COLORS } else { 0 },
    }
}

/// RBOD (SPEC §8): each RB's sorted nodes.
fn rb_section(rbs: &[Body]) -> Vec<u8> {
    let mut raw = Vec::new();
    for body in rbs {
        let mut nodes = body.nodes.clone();
        nodes.sort_unstable();
        put_uvarint(&mut raw, nodes.len() as u64);
        put_increasing(&mut raw, &nodes);
    }
    raw
}

/// CRBT (SPEC §9); adds the CRBs to `tables`.
fn crb_section(tree: &CrbTree, tables: &mut Tables) -> Vec<u8> {
    let mut raw = Vec::new();
    for crb in &tree.crbs {
        let mut rbs = crb.rbs.clone();
        rbs.sort_unstable();
        put_uvarint(&mut raw, crb.parent.map_or(0, |p| u64::from(p) + 1));
        put_uvarint(&mut raw, u64::from(crb.ts));
        put_uvarint(&mut raw, u64::from(crb.te));
        put_uvarint(&mut raw, rbs.len() as u64);
        put_increasing(&mut raw, &rbs);
        let start = tables.crb_rbs.len() as u32;
        tables.crb_rbs.extend_from_slice(&rbs);
        tables.crbs.push(Crb { parent: crb.parent, ts: crb.ts, te: crb.te, rbs: start..tables.crb_rbs.len() as u32 });
    }
    raw
}

/// UNOD (SPEC §10), in the coding order the decoder derives, with the UN groups first in the
/// default profile; adds the UNs to `tables`.
fn un_section(uns: &[CodedUn], groups: u32, profile: Profile, tables: &mut Tables) -> Vec<u8> {
    let mut raw = Vec::new();
    tables.un_groups = groups;
    if profile == Profile::Default && !uns.is_empty() {
        put_uvarint(&mut raw, u64::from(groups));
    }
    // Default profile: the predictors follow the records as range-coded symbols, each in the
    // class of the one before (neighbours in coding order tend to choose alike).
    let mut symbols = (profile == Profile::Default && !uns.is_empty()).then(|| (RangeEncoder::new(), ResidualModel::new(), 0));
    for (u, un) in uns.iter().enumerate() {
        let p = &un.plan;
        put_uvarint(&mut raw, p.path.len() as u64);
        for &c in &p.path {
            put_uvarint(&mut raw, u64::from(c));
        }
        put_uvarint(&mut raw, u64::from(p.rigid_end));
        match &mut symbols {
            None => raw.push(un.predictor as u8),
            Some((enc, model, prev)) => {
                let distance = if un.predictor.has_reference() { u as u32 - 1 - un.reference } else { 0 };
                let symbol = un.predictor.symbol(distance);
                enc.residual(model, ResidualContext::new(Previous::of(*prev), 0), symbol);
                *prev = symbol;
            }
        }
        let start = tables.un_paths.len() as u32;
        tables.un_paths.extend_from_slice(&p.path);
        tables.uns.push(Un { node: p.node, path: start..tables.un_paths.len() as u32, rigid_end: p.rigid_end, predictor: un.predictor, reference: un.reference });
    }
    if let Some((enc, _, _)) = symbols {
        raw.extend_from_slice(&enc.finish());
    }
    raw
}

/// The FRAM block of `frames` (SPEC §11): per frame, the live CRBs' transforms, then the stored UN
/// positions; raw floats (paper), or residuals against the decoder's predictions (default):
/// the transforms in one range-coded stream and each UN group's positions in one of its own,
/// each with fresh models, after their lengths (SPEC §11 and §3.3).
fn frame_block(parts: &FileParts<'_>, tables: &Tables, tracks: &FrameData, window: Option<&TrackWindow>, frames: Range<u32>) -> Vec<u8> {
    let mut raw = Vec::new();
    put_uvarint(&mut raw, u64::from(frames.start));
    put_uvarint(&mut raw, u64::from(frames.len() as u32));
    match window {
        None => paper_values(parts, tables, tracks, frames, &mut raw),
        Some(window) => {
            let mut streams = vec![transform_stream(tables, tracks, frames.clone())];
            streams.extend((0..parts.un_groups).map(|g| un_stream(parts, tables, window, frames.clone(), g)));
            for stream in &streams {
                put_uvarint(&mut raw, stream.len() as u64);
            }
            streams.iter().for_each(|s| raw.extend_from_slice(s));
        }
    }
    pack_body(&raw, false)
}

/// SPEC §11.1: per frame, the live CRBs' transforms and the stored UN positions as raw floats.
fn paper_values(parts: &FileParts<'_>, tables: &Tables, tracks: &FrameData, frames: Range<u32>, raw: &mut Vec<u8>) {
    for f in frames {
        if f >= 1 {
            for (c, crb) in tables.crbs.iter().enumerate().filter(|(_, crb)| crb.ts <= f && f <= crb.te) {
                put_f32s(raw, &tracks.crb_affine[c][(f - crb.ts) as usize].to_rows());
            }
        }
        for un in parts.uns.iter().filter(|u| u.plan.rigid_end <= f) {
            put_f32s(raw, &parts.ctx.trajectory(un.plan.node)[f as usize]);
        }
    }
}

/// A range-coded stream, or nothing where it would hold no value (SPEC §11).
fn finish_stream(coder: Option<RangeEncoder>) -> Vec<u8> {
    coder.map_or_else(Vec::new, RangeEncoder::finish)
}

/// SPEC §11.2: the transforms of the CRBs live at each frame `f ≥ 1` of `frames`.
fn transform_stream(tables: &Tables, tracks: &FrameData, frames: Range<u32>) -> Vec<u8> {
    let mut coder: Option<(RangeEncoder, TransformModels)> = None;
    for f in frames.filter(|&f| f >= 1) {
        for (c, crb) in tables.crbs.iter().enumerate().filter(|(_, crb)| crb.ts <= f && f <= crb.te) {
            let (enc, models) = coder.get_or_insert_with(|| (RangeEncoder::new(), TransformModels::new(tables.crbs.len())));
            let (pred, motion) = predict_transform(tables, tracks, c, f);
            let actual = tracks.crb_quant[c][(f - crb.ts) as usize].components();
            for i in 0..QuantTransform::COMPONENTS {
                let res = i64::from(actual[i]) - pred[i];
                let prev = &mut models.prev[c][i];
                enc.residual(&mut models.transform[i], ResidualContext::new(*prev, motion[i]), res);
                *prev = Previous::of(res);
            }
        }
    }
    finish_stream(coder.map(|(enc, _)| enc))
}

/// SPEC §11.3: the stored positions of UN group `g` at `frames`.
fn un_stream(parts: &FileParts<'_>, tables: &Tables, window: &TrackWindow, frames: Range<u32>, g: u32) -> Vec<u8> {
    let group = tables.un_group(g);
    let mut coder: Option<(RangeEncoder, UnModels)> = None;
    for f in frames {
        for u in group.clone().filter(|&u| parts.uns[u].plan.rigid_end <= f) {
            let un = &parts.uns[u];
            let (enc, models) = coder.get_or_insert_with(|| (RangeEncoder::new(), UnModels::new(group.len())));
            let at = |v: usize, g: i64| Ok(window.at(v, g).map(i64::from));
            let (pred, motion) = predict_position(un.predictor, f, |g| at(u, g), |g| at(un.reference as usize, g)).expect("the window holds the frames a prediction reads");
            let q = window.at(u, i64::from(f));
            let residuals = std::array::from_fn(|a| i64::from(q[a]) - pred[a]);
            enc.un_residuals(models, un.predictor.position_model(0).expect("default-profile UNs are range coded"), u - group.start, motion, residuals);
        }
    }
    finish_stream(coder.map(|(enc, _)| enc))
}
