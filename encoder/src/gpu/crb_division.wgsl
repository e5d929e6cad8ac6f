// The CRB division test (paper Section 4.2, Algorithm 5) as a search over frames: for every
// live CRB, the first frame at which some node of one of its RBs (other than the leading one)
// is not surely within eps under the leading RB's transform. That is the earliest frame at
// which Algorithm 5 could split the CRB into more than one group; the host re-tests the
// reported frame exactly and, if the CRB holds together there after all, asks again from the
// next frame. One invocation per (CRB, node), reduced per CRB with atomicMin.
// CPU twin: `crb_division::division_frames_cpu`.

// Must be kept in sync with `DivisionParams` in crb_division.rs.
struct DivisionParams {
    frames: u32,     // frames per trajectory and per motion; searches end at the last frame
    count: u32,      // queries in this dispatch
    first_node: u32, // first node of the bound trajectory chunk
    x_groups: u32,   // workgroups per row of the dispatch grid
    lo2: f32,        // squared distance at or below which a frame surely fits
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// Must be kept in sync with `DivisionQuery` in crb_division.rs.
struct DivisionQuery {
    node: u32,    // a node of a non-leading RB of the CRB
    motion: u32,  // the leading RB's motion slot
    f0: u32,      // first frame searched
    slot: u32,    // the CRB's result slot
}

@group(0) @binding(0) var<uniform> params: DivisionParams;
@group(0) @binding(1) var<storage, read> traj: array<f32>;
@group(0) @binding(2) var<storage, read> reference: array<f32>;
@group(0) @binding(3) var<storage, read> motions: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> queries: array<DivisionQuery>;
// Per CRB slot: earliest reported frame, initialised to 0xffffffff by the host.
@group(0) @binding(5) var<storage, read_write> earliest: array<atomic<u32>>;

// WG_SIZE (and MAX_ITERATIONS) come from Rust: `device::shader` prepends them.

@compute @workgroup_size(WG_SIZE)
fn main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = (wg.y * params.x_groups + wg.x) * WG_SIZE + lid;
    if idx >= params.count {
        return;
    }
    let q = queries[idx];
    let p = vec3<f32>(reference[q.node * 3u], reference[q.node * 3u + 1u], reference[q.node * 3u + 2u]);
    let base = (q.node - params.first_node) * params.frames;
    for (var f = q.f0; f < params.frames; f++) {
        // Another node of this CRB already failed earlier: nothing later can matter.
        if f >= atomicLoad(&earliest[q.slot]) {
            return;
        }
        let m = (q.motion * params.frames + f) * 3u;
        let r0 = motions[m];
        let r1 = motions[m + 1u];
        let r2 = motions[m + 2u];
        let y = vec3<f32>(
            r0.x * p.x + r0.y * p.y + r0.z * p.z + r0.w,
            r1.x * p.x + r1.y * p.y + r1.z * p.z + r1.w,
            r2.x * p.x + r2.y * p.y + r2.z * p.z + r2.w,
        );
        let t = (base + f) * 3u;
        let d = y - vec3<f32>(traj[t], traj[t + 1u], traj[t + 2u]);
        if !(dot(d, d) <= params.lo2) {
            atomicMin(&earliest[q.slot], f);
            return;
        }
    }
}
