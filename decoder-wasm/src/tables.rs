//! The static tables between the header and the first frame block (SPEC §5–§10): reference
//! positions, colours, faces, rigid bodies, the CRB tree and the unassigned nodes.

use std::ops::Range;

use crate::bytes::Reader;
use crate::error::{Error, Result};
use crate::face_connectivity::{canonical, FaceState, EXPLICIT_CORNER, EXPLICIT_TRIANGLE, NEXT_CORNER};
use crate::format::{un_group_of, un_group_range, Predictor, Profile, MAX_FACES_PER_NODE, MAX_UN_GROUPS};
use crate::header::Header;
use crate::limits::Budget;
use crate::node_prediction::NodePredictor;
use crate::range_coder::{Previous, RangeDecoder, ResidualContext, ResidualModel};
use crate::transform::PositionGrid;

/// Marks a node that belongs to no rigid body (an unassigned node) in [`Tables::node_rb`].
pub const NO_RB: u32 = u32::MAX;

/// One composite rigid body (SPEC §9).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Crb {
    /// The CRB this one was divided from; `None` for a root.
    pub parent: Option<u32>,
    /// First frame it is live.
    pub ts: u32,
    /// Last frame it is live.
    pub te: u32,
    /// Its rigid bodies: a range into [`Tables::crb_rbs`].
    pub rbs: Range<u32>,
}

/// One unassigned node (SPEC §10).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Un {
    /// Node index.
    pub node: u32,
    /// CRBs it follows, root first: a range into [`Tables::un_paths`].
    pub path: Range<u32>,
    /// Frames `0..rigid_end` follow the path; frames `rigid_end..` are stored.
    pub rigid_end: u32,
    /// How the stored positions are predicted.
    pub predictor: Predictor,
    /// Index of the reference UN for the neighbour predictors (earlier in UN order).
    pub reference: u32,
}

/// Everything before the frame blocks, decoded and cross-checked.
#[derive(Clone, Debug, Default)]
pub struct Tables {
    /// Reference (frame-0) positions, nodes × 3.
    pub reference: Vec<f32>,
    /// Per-node colours.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Triangles.
    pub faces: Option<Vec<[u32; 3]>>,
    /// Rigid body of each node, or [`NO_RB`].
    pub node_rb: Vec<u32>,
    /// Start of each RB's node list in [`Tables::rb_members`]; one extra entry at the end.
    pub rb_offsets: Vec<u32>,
    /// Node indices of all RBs, each RB's list increasing.
    pub rb_members: Vec<u32>,
    /// The CRB tree, ordered by start frame.
    pub crbs: Vec<Crb>,
    /// RB lists of all CRBs.
    pub crb_rbs: Vec<u32>,
    /// Unassigned nodes.
    pub uns: Vec<Un>,
    /// CRB paths of all UNs.
    pub un_paths: Vec<u32>,
    /// UN groups (SPEC §10): 1 in the paper profile and without UNs.
    pub un_groups: u32,
}

impl Tables {
    /// Nodes of rigid body `rb`.
    pub fn rb_nodes(&self, rb: u32) -> &[u32] {
        let (a, b) = (self.rb_offsets[rb as usize], self.rb_offsets[rb as usize + 1]);
        &self.rb_members[a as usize..b as usize]
    }

    /// RBs of CRB `c`.
    pub fn crb_rb_list(&self, c: u32) -> &[u32] {
        let r = &self.crbs[c as usize].rbs;
        &self.crb_rbs[r.start as usize..r.end as usize]
    }

    /// The CRB path of UN `u`.
    pub fn un_path(&self, u: usize) -> &[u32] {
        let r = &self.uns[u].path;
        &self.un_paths[r.start as usize..r.end as usize]
    }

    /// The UNs of group `g` (SPEC §10), as coding-order indices.
    pub fn un_group(&self, g: u32) -> Range<usize> {
        un_group_range(self.uns.len(), self.un_groups, g)
    }

    /// The CRB on UN `u`'s path that is live at frame `f` (which must be `< rigid_end`).
    pub fn un_crb_at(&self, u: usize, f: u32) -> u32 {
        let path = self.un_path(u);
        // Paths are short (the depth of the CRB tree); the live one is the last started.
        *path.iter().rev().find(|&&c| self.crbs[c as usize].ts <= f).unwrap_or(&path[0])
    }
}

/// The end of a table that [`Crb::rbs`] or [`Un::path`] ranges index, as a u32 (each earlier
/// start fits too). Only a memory limit over 16 GiB lets a file get past 2^32 entries.
fn table_end(len: usize, what: &str) -> Result<u32> {
    u32::try_from(len).map_err(|_| Error::malformed(format!("{what} hold more than 2^32 entries")))
}

/// SPEC §5: reference positions.
pub fn parse_nodes(body: &[u8], h: &Header, budget: &mut Budget, t: &mut Tables) -> Result<()> {
    let n = h.nodes as usize;
    let min_bytes = if h.profile == Profile::Paper { 12 * n } else { 3 * n };
    if body.len() < min_bytes {
        return Err(Error::truncated(format!("NODE section holds {} bytes, {n} nodes need at least {min_bytes} (SPEC §5)", body.len())));
    }
    budget.reserve_items::<[f32; 3]>(n as u64)?;
    let mut r = Reader::new(body, "NODE section");
    t.reference = Vec::with_capacity(n * 3);
    match h.profile {
        Profile::Paper => {
            for _ in 0..n * 3 {
                let v = r.f32()?;
                if !v.is_finite() {
                    return Err(Error::malformed("NODE: reference position is not finite (SPEC §5)"));
                }
                t.reference.push(v);
            }
        }
        Profile::Default => {
            let faces = t.faces.as_deref().unwrap_or_default();
            let temporary = NodePredictor::table_bytes(n, faces.len()) + std::mem::size_of::<[i32; 3]>() as u64 * n as u64;
            budget.reserve(temporary)?;
            let predictor = NodePredictor::new(n, faces);
            let mut q: Vec<[i32; 3]> = Vec::with_capacity(n);
            for i in 0..n {
                let prediction = predictor.predict(i, &q);
                let mut g = [0i32; 3];
                for a in 0..3 {
                    let v = r.svarint_delta(prediction[a], "grid coordinate (SPEC §5)")?;
                    g[a] = i32::try_from(v).map_err(|_| Error::malformed("NODE: grid coordinate outside 32 bits (SPEC §5)"))?;
                }
                q.push(g);
                t.reference.extend_from_slice(&h.node_grid.position(g));
            }
            budget.release(temporary);
        }
    }
    r.finish()
}

/// SPEC §6: colours, three bytes per node.
pub fn parse_colors(body: &[u8], h: &Header, budget: &mut Budget, t: &mut Tables) -> Result<()> {
    let n = h.nodes as usize;
    if body.len() != 3 * n {
        return Err(Error::malformed(format!("COLR holds {} bytes, {n} nodes need {} (SPEC §6)", body.len(), 3 * n)));
    }
    budget.reserve_items::<[u8; 3]>(n as u64)?;
    t.colors = Some(body.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect());
    Ok(())
}

/// SPEC §7: triangles as runs of literal triangles, coded against the connectivity of those
/// before (§7.1), and copies of earlier triangles plus an index offset, for a scene of `nodes`.
#[inline(never)]
pub fn parse_faces(body: &[u8], nodes: u32, budget: &mut Budget, t: &mut Tables) -> Result<()> {
    let mut r = Reader::new(body, "FACE section");
    let count = r.count(u64::from(nodes) * MAX_FACES_PER_NODE, "triangle count")? as usize;
    let control_len = r.uvarint()?;
    let rest = r.bytes(r.remaining())?;
    let Some((control, indices)) = usize::try_from(control_len).ok().and_then(|n| rest.split_at_checked(n)) else {
        return Err(Error::malformed(format!("FACE: a control part of {control_len} bytes, {} follow (SPEC §7)", rest.len())));
    };
    let (mut control, mut indices) = (Reader::new(control, "FACE control"), Reader::new(indices, "FACE indices"));
    budget.reserve_items::<[u32; 3]>(count as u64)?;
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(count);
    if count > 0 {
        budget.reserve(FaceState::table_bytes(u64::from(nodes)))?;
    }
    let mut state = FaceState::new(if count > 0 { nodes as usize } else { 0 });
    let nodes = i64::from(nodes);
    let node = |v: Option<i64>| match v {
        Some(v) if (0..nodes).contains(&v) => Ok(v as u32),
        _ => Err(Error::malformed(format!("FACE: vertex index {} outside 0..{nodes} (SPEC §7)", v.map_or("past i64".into(), |v| v.to_string())))),
    };
    let mut explicit = |state: &mut FaceState| -> Result<u32> {
        state.last = indices.svarint_delta(state.last, "vertex index (SPEC §7.1)")?;
        node(Some(state.last))
    };
    while faces.len() < count {
        let literals = control.count((count - faces.len()) as u64, "literal triangles of a run")?;
        for _ in 0..literals {
            let code = control.u8()?;
            let tri = if code == EXPLICIT_TRIANGLE {
                [explicit(&mut state)?, explicit(&mut state)?, explicit(&mut state)?]
            } else {
                let (e, k) = (usize::from(code >> 4), code & 15);
                let (u, v) = state.edge(e).ok_or_else(|| Error::malformed("FACE: a triangle across a recent edge, while fewer edges are recent (SPEC §7.1)"))?;
                let w = match k {
                    NEXT_CORNER => node(Some(i64::from(state.next)))?,
                    EXPLICIT_CORNER => explicit(&mut state)?,
                    _ => state.candidate(u, v, usize::from(k) - 1).ok_or_else(|| Error::malformed("FACE: a neighbour of an edge with fewer (SPEC §7.1)"))?,
                };
                [v, u, w]
            };
            let tri = canonical(tri);
            state.push(tri);
            faces.push(tri);
        }
        let copied = control.count((count - faces.len()) as u64, "copied triangles of a run")? as usize;
        if literals == 0 && copied == 0 {
            return Err(Error::malformed("FACE: a run with no triangles (SPEC §7)"));
        }
        if copied > 0 {
            let distance = control.count(faces.len() as u64, "copy distance")? as usize;
            if distance == 0 {
                return Err(Error::malformed("FACE: copy distance 0 (SPEC §7)"));
            }
            let offset = control.svarint()?;
            // One triangle at a time: a copy may overlap the triangles it produces.
            for _ in 0..copied {
                let mut tri = [0u32; 3];
                for (v, source) in tri.iter_mut().zip(faces[faces.len() - distance]) {
                    *v = node(i64::from(source).checked_add(offset))?;
                }
                state.push(tri);
                faces.push(tri);
            }
        }
    }
    control.finish()?;
    indices.finish()?;
    t.faces = Some(faces);
    Ok(())
}

/// Reads an increasing list (SPEC §3.2) of `count` indices below `bound`: the first as is, then
/// each gap to the previous minus one.
fn increasing_list(r: &mut Reader<'_>, count: u32, bound: u32, what: &str, out: &mut Vec<u32>) -> Result<()> {
    // The smallest value the next index may take: 0, then the previous index + 1.
    let mut next = 0u64;
    for _ in 0..count {
        let v = r
            .uvarint()?
            .checked_add(next)
            .filter(|&v| v < u64::from(bound))
            .ok_or_else(|| Error::malformed(format!("{what}: index past {bound}")))?;
        out.push(v as u32); // v < bound, a u32
        next = v + 1;
    }
    Ok(())
}

/// SPEC §8: rigid bodies, each a node count and an increasing node list.
pub fn parse_rigid_bodies(body: &[u8], h: &Header, budget: &mut Budget, t: &mut Tables) -> Result<()> {
    let mut r = Reader::new(body, "RBOD section");
    budget.reserve_items::<u32>(u64::from(h.nodes))?;
    t.node_rb = vec![NO_RB; h.nodes as usize];
    budget.reserve_items::<u32>(u64::from(h.rb_count) + 1)?;
    t.rb_offsets = Vec::with_capacity(h.rb_count as usize + 1);
    t.rb_offsets.push(0);
    for rb in 0..h.rb_count {
        let n = r.count(u64::from(h.nodes), "rigid body size")?;
        if n == 0 || n as usize > r.remaining() {
            return Err(Error::malformed(format!("RBOD: rigid body {rb} has {n} nodes (SPEC §8)")));
        }
        budget.reserve_items::<u32>(u64::from(n))?;
        let start = t.rb_members.len();
        increasing_list(&mut r, n, h.nodes, "RBOD node list (SPEC §8)", &mut t.rb_members)?;
        for &node in &t.rb_members[start..] {
            if t.node_rb[node as usize] != NO_RB {
                return Err(Error::malformed(format!("RBOD: node {node} is in two rigid bodies (SPEC §8)")));
            }
            t.node_rb[node as usize] = rb;
        }
        // At most N members in all (no node is in two RBs), so the length fits u32.
        t.rb_offsets.push(t.rb_members.len() as u32);
    }
    r.finish()
}

/// SPEC §9: the CRB tree. Checks that at every frame each RB is in exactly one live CRB.
pub fn parse_crb_tree(body: &[u8], h: &Header, budget: &mut Budget, t: &mut Tables) -> Result<()> {
    let mut r = Reader::new(body, "CRBT section");
    let crb_count = h.crb_count;
    // Each CRB takes at least four bytes, so the count is bounded by the data before allocating.
    if u64::from(crb_count) * 4 > body.len() as u64 {
        return Err(Error::truncated(format!("CRBT holds {} bytes for {crb_count} CRBs (SPEC §9)", body.len())));
    }
    // The CRBs and per-CRB child counts; per RB its holder.
    budget.reserve_items::<(Crb, u64)>(u64::from(crb_count))?;
    budget.reserve_items::<u32>(u64::from(h.rb_count))?;
    // holder[rb]: the deepest CRB seen so far that contains rb.
    let mut holder = vec![u32::MAX; h.rb_count as usize];
    let mut children_rbs = vec![0u64; crb_count as usize];
    let mut root_rbs = 0u64;
    let last = h.frames - 1;
    for c in 0..crb_count {
        let parent_plus1 = r.count(u64::from(c), "CRB parent")?;
        let parent = parent_plus1.checked_sub(1);
        let ts = r.count(u64::from(last), "CRB start frame")?;
        let te = r.count(u64::from(last), "CRB end frame")?;
        if te < ts {
            return Err(Error::malformed(format!("CRBT: CRB {c} ends at {te} before it starts at {ts} (SPEC §9)")));
        }
        if let Some(prev) = t.crbs.last() {
            if prev.ts > ts {
                return Err(Error::malformed(format!("CRBT: CRB {c} is out of start-frame order (SPEC §9)")));
            }
        }
        match parent {
            None if ts != 0 => return Err(Error::malformed(format!("CRBT: root CRB {c} starts at frame {ts}, not 0 (SPEC §9)"))),
            Some(p) if ts != t.crbs[p as usize].te + 1 => {
                return Err(Error::malformed(format!("CRBT: CRB {c} does not start right after its parent {p} ends (SPEC §9)")))
            }
            _ => {}
        }
        let m = r.count(u64::from(h.rb_count), "CRB size")?;
        if m == 0 || m as usize > r.remaining() {
            return Err(Error::malformed(format!("CRBT: CRB {c} has {m} rigid bodies (SPEC §9)")));
        }
        budget.reserve_items::<u32>(u64::from(m))?;
        let start = t.crb_rbs.len();
        increasing_list(&mut r, m, h.rb_count, "CRBT rigid body list (SPEC §9)", &mut t.crb_rbs)?;
        let expected_holder = parent.unwrap_or(u32::MAX);
        for &rb in &t.crb_rbs[start..] {
            if holder[rb as usize] != expected_holder {
                return Err(Error::malformed(format!(
                    "CRBT: rigid body {rb} of CRB {c} is not in its parent or is in two siblings (SPEC §9)"
                )));
            }
            holder[rb as usize] = c;
        }
        match parent {
            Some(p) => children_rbs[p as usize] += u64::from(m),
            None => root_rbs += u64::from(m),
        }
        t.crbs.push(Crb { parent, ts, te, rbs: start as u32..table_end(t.crb_rbs.len(), "CRBT: CRB rigid-body lists")? });
    }
    r.finish()?;
    if root_rbs != u64::from(h.rb_count) {
        return Err(Error::malformed("CRBT: the root CRBs do not hold every rigid body (SPEC §9)"));
    }
    for (c, crb) in t.crbs.iter().enumerate() {
        let size = u64::from(crb.rbs.end - crb.rbs.start);
        let expected = if crb.te < last { size } else { 0 };
        if children_rbs[c] != expected {
            return Err(Error::malformed(format!("CRBT: the children of CRB {c} do not partition it (SPEC §9)")));
        }
    }
    Ok(())
}

/// SPEC §10: the coding order of the unassigned nodes `nodes` (increasing node indices),
/// which UNOD's records follow. Paper profile: as given. Default profile: by the Morton code
/// of their reference positions on the UN grid, relative to the smallest and coarsened by 4,
/// then by node index; neighbours in space come close in the stream, which the neighbour
/// predictor and the adaptive models use. `None` if a position is outside the UN grid.
pub fn un_coding_order(profile: Profile, grid: &PositionGrid, reference: &[f32], nodes: &[u32]) -> Option<Vec<u32>> {
    if profile == Profile::Paper {
        return Some(nodes.to_vec());
    }
    let q: Vec<[i32; 3]> = nodes.iter().map(|&n| grid.nearest(std::array::from_fn(|a| reference[n as usize * 3 + a]))).collect::<Option<_>>()?;
    let lo = q.iter().fold([i32::MAX; 3], |m, p| std::array::from_fn(|a| m[a].min(p[a])));
    let keyed: Vec<(u64, u32)> =
        q.iter().zip(nodes).map(|(p, &n)| (morton(std::array::from_fn(|a| ((i64::from(p[a]) - i64::from(lo[a])) >> 2).min(0x1f_ffff) as u32)), n)).collect();
    // `nodes` are increasing, so a stable sort by key alone breaks ties by node.
    Some(radix_sort_by_key(keyed).into_iter().map(|(_, n)| n).collect())
}

/// Stable LSD radix sort by the 64-bit key, a byte per pass: linear time, and a few hundred
/// bytes of WebAssembly where the standard library's sorts would cost kilobytes of the
/// decoder's size budget.
fn radix_sort_by_key(mut items: Vec<(u64, u32)>) -> Vec<(u64, u32)> {
    let mut spare = items.clone();
    for shift in (0..64).step_by(8) {
        let mut starts = [0usize; 257];
        for &(key, _) in &items {
            starts[((key >> shift) & 0xFF) as usize + 1] += 1;
        }
        if starts[1..].contains(&items.len()) {
            continue; // every key has the same byte here
        }
        for b in 0..256 {
            starts[b + 1] += starts[b];
        }
        for &item in &items {
            let b = ((item.0 >> shift) & 0xFF) as usize;
            spare[starts[b]] = item;
            starts[b] += 1;
        }
        std::mem::swap(&mut items, &mut spare);
    }
    items
}

/// Interleaves the bits of three 21-bit coordinates: bit `b` of `k[a]` goes to bit `3b + a`.
fn morton(k: [u32; 3]) -> u64 {
    let spread = |v: u32| {
        let mut x = u64::from(v) & 0x1f_ffff;
        x = (x | x << 32) & 0x1f00000000ffff;
        x = (x | x << 16) & 0x1f0000ff0000ff;
        x = (x | x << 8) & 0x100f00f00f00f00f;
        x = (x | x << 4) & 0x10c30c30c30c30c3;
        (x | x << 2) & 0x1249249249249249
    };
    spread(k[0]) | spread(k[1]) << 1 | spread(k[2]) << 2
}

/// SPEC §10: unassigned nodes. Checks that every node is in exactly one RB or is a UN.
pub fn parse_uns(body: &[u8], h: &Header, budget: &mut Budget, t: &mut Tables) -> Result<()> {
    let mut r = Reader::new(body, "UNOD section");
    let un_count = h.un_count as usize;
    // Each record takes at least two bytes, three in the paper profile with its predictor.
    let record_bytes = if h.profile == Profile::Paper { 3 } else { 2 };
    if un_count * record_bytes > body.len() {
        return Err(Error::truncated(format!("UNOD holds {} bytes for {un_count} UNs (SPEC §10)", body.len())));
    }
    // The UNs are the nodes in no RB, in the coding order the decoder derives (SPEC §10).
    let unassigned = t.node_rb.iter().filter(|&&rb| rb == NO_RB).count();
    if unassigned != un_count {
        return Err(Error::malformed(format!("{unassigned} nodes are in no rigid body, but the header counts {un_count} UNs (SPEC §10)")));
    }
    budget.reserve_items::<(Un, u32, [i32; 3], [(u64, u32); 2], u32)>(un_count as u64)?;
    let nodes: Vec<u32> = (0..h.nodes).filter(|&n| t.node_rb[n as usize] == NO_RB).collect();
    let order = un_coding_order(h.profile, &h.un_grid, &t.reference, &nodes)
        .ok_or_else(|| Error::malformed("UNOD: a UN's reference position is outside the UN grid (SPEC §10)"))?;
    // Default profile: the UN groups first (SPEC §10).
    t.un_groups = 1;
    if h.profile == Profile::Default && un_count > 0 {
        t.un_groups = r.count(u64::from(MAX_UN_GROUPS.min(h.un_count)), "UN group count")?;
        if t.un_groups == 0 {
            return Err(Error::malformed("UNOD: zero UN groups (SPEC §10)"));
        }
    }
    t.uns = Vec::with_capacity(un_count);
    for (u, &n) in order.iter().enumerate() {
        let len = r.count(u64::from(h.crb_count), "CRB path length")?;
        if len as usize > r.remaining() {
            return Err(Error::truncated(format!("UNOD: UN {u} path of {len} CRBs (SPEC §10)")));
        }
        budget.reserve_items::<u32>(u64::from(len))?;
        let start = t.un_paths.len();
        for i in 0..len {
            let c = r.count(u64::from(h.crb_count.saturating_sub(1)), "CRB index")?;
            if h.crb_count == 0 {
                return Err(Error::malformed("UNOD: path names a CRB but the file has none (SPEC §10)"));
            }
            let parent = t.crbs[c as usize].parent;
            let ok = if i == 0 { parent.is_none() } else { parent == Some(t.un_paths[start + i as usize - 1]) };
            if !ok {
                return Err(Error::malformed(format!("UNOD: UN {u} path does not descend the CRB tree (SPEC §10)")));
            }
            t.un_paths.push(c);
        }
        let rigid_end = r.count(u64::from(h.frames), "rigid end frame")?;
        let covered = match t.un_paths[start..].last() {
            None => rigid_end == 0,
            Some(&c) => {
                let crb = &t.crbs[c as usize];
                rigid_end > crb.ts && rigid_end <= crb.te + 1
            }
        };
        if !covered {
            return Err(Error::malformed(format!("UNOD: UN {u} rigid end {rigid_end} does not match its CRB path (SPEC §10)")));
        }
        let predictor = match h.profile {
            Profile::Paper => match r.u8()? {
                0 => Predictor::RawFloat,
                code => return Err(Error::malformed(format!("UNOD: predictor {code} is not allowed in the paper profile (SPEC §10.1)"))),
            },
            // Read from the symbol stream after the records.
            Profile::Default => Predictor::Order1,
        };
        t.uns.push(Un { node: n, path: start as u32..table_end(t.un_paths.len(), "UNOD: UN paths")?, rigid_end, predictor, reference: 0 });
    }
    match h.profile {
        Profile::Default if un_count > 0 => {
            budget.reserve(ResidualModel::HEAP_BYTES)?;
            parse_predictors(r.bytes(r.remaining())?, &mut t.uns, t.un_groups)?;
            budget.release(ResidualModel::HEAP_BYTES);
            Ok(())
        }
        _ => r.finish(),
    }
}

/// The range-coded predictor symbols that end a default-profile `UNOD` body (SPEC §10), one
/// per UN in coding order, each in the class of the symbol before it.
fn parse_predictors(stream: &[u8], uns: &mut [Un], groups: u32) -> Result<()> {
    let mut dec = RangeDecoder::new(stream)?;
    let mut model = ResidualModel::new();
    let mut prev = 0;
    let count = uns.len();
    for (u, un) in uns.iter_mut().enumerate() {
        let group = un_group_range(count, groups, un_group_of(count, groups, u));
        let symbol = dec.residual(&mut model, ResidualContext::new(Previous::of(prev), 0))?;
        prev = symbol;
        let Some((predictor, distance)) = Predictor::from_symbol(symbol) else {
            return Err(Error::malformed(format!("UNOD: UN {u} has the negative predictor symbol {symbol} (SPEC §10)")));
        };
        let reference = if predictor.has_reference() {
            if u == group.start {
                return Err(Error::malformed(format!("UNOD: UN {u}, the first of its group, cannot have a reference (SPEC §10)")));
            }
            // Stored as the distance back: references are near in coding order.
            if distance >= (u - group.start) as u64 {
                return Err(Error::malformed(format!("UNOD: UN {u} reference UN distance {distance} reaches before the first UN of its group (SPEC §10)")));
            }
            (u as u64 - 1 - distance) as u32
        } else {
            0
        };
        un.predictor = predictor;
        un.reference = reference;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morton_interleaves_axes() {
        assert_eq!(morton([1, 0, 0]), 1);
        assert_eq!(morton([0, 1, 0]), 2);
        assert_eq!(morton([0, 0, 1]), 4);
        assert_eq!(morton([3, 0, 0]), 0b1001);
        assert_eq!(morton([0x1f_ffff, 0, 0]), 0x1249_2492_4924_9249);
    }

    #[test]
    fn radix_sort_is_a_stable_sort_by_key() {
        let mut rng = crate::rng::SplitMix64::new(1);
        let items: Vec<(u64, u32)> = (0..2000u32).map(|i| (rng.below(50) << (i % 3 * 20), i)).collect();
        let mut expected = items.clone();
        expected.sort_by_key(|&(k, _)| k);
        assert_eq!(radix_sort_by_key(items), expected);
    }

    #[test]
    fn un_coding_order_is_morton_then_node() {
        let grid = PositionGrid { origin: [0.0; 3], step: 1.0 };
        // Nodes 0..4 at x = 8, 0, 4, 0 (coarsened by 4: 2, 0, 1, 0); node 1 and 3 tie.
        let reference = [8.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(un_coding_order(Profile::Default, &grid, &reference, &[0, 1, 2, 3]).unwrap(), [1, 3, 2, 0]);
        assert_eq!(un_coding_order(Profile::Paper, &grid, &reference, &[0, 1, 2, 3]).unwrap(), [0, 1, 2, 3]);
        assert!(un_coding_order(Profile::Default, &grid, &[1e30, 0.0, 0.0], &[0]).is_none());
    }
}
