// Err(i, Q) as a filter (paper eqs. 2-3): for each query (node, motion, frames f0..f1), the
// first frame at which the node's transformed reference position is NOT surely within eps of
// its input, or 0xffffffff when every frame surely is. In probe mode (a yes/no question) the
// frames are walked coarse to fine, as the CPU's node_fits does, so a misfit shows early. "Surely" means d^2 <= lo2, where the
// host sets lo2 = (eps - margin)^2 with a margin that covers binary32 rounding here against the
// CPU's binary64 distance (see `GpuScene::margin`); the host re-checks every reported frame
// with the decoder's exact arithmetic, so this kernel only ever saves work, never decides.
// CPU twin: `error_kernel::first_suspicious_cpu`.

// Must be kept in sync with `ErrorParams` in error_kernel.rs.
struct ErrorParams {
    frames: u32,      // frames per trajectory and per motion
    count: u32,       // queries in this dispatch
    first_node: u32,  // first node of the bound trajectory chunk
    x_groups: u32,    // workgroups per row of the dispatch grid
    lo2: f32,         // squared distance below which a frame surely fits
    probe: u32,       // 1: walk frames in `order` (coarse to fine) and report any frame
                      //    not surely within eps; 0: walk f0..f1 and report the first
    _pad1: u32,
    _pad2: u32,
}

// Must be kept in sync with `Query` in error_kernel.rs.
struct Query {
    node: u32,    // scene node index (inside the bound chunk)
    motion: u32,  // motion slot inside the bound motion range
    f0: u32,      // first frame tested
    f1: u32,      // one past the last frame tested
}

@group(0) @binding(0) var<uniform> params: ErrorParams;
// Node-major trajectories of the chunk: node first_node + i at frame f is at (i*frames + f)*3.
@group(0) @binding(1) var<storage, read> traj: array<f32>;
// Reference positions, three floats per node.
@group(0) @binding(2) var<storage, read> reference: array<f32>;
// Transforms: three rows [m0 m1 m2 t] per (motion, frame), as Affine::to_rows.
@group(0) @binding(3) var<storage, read> motions: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> queries: array<Query>;
@group(0) @binding(5) var<storage, read_write> result: array<u32>;
// Frame 0, then Context::probe_order.
@group(0) @binding(6) var<storage, read> order: array<u32>;

// One query per invocation: each loops over its frames, so work per invocation is a
// trajectory walk, and WG_SIZE queries per workgroup keep a SIMD group busy. WG_SIZE comes
// from Rust: `device::shader` prepends it.

@compute @workgroup_size(WG_SIZE)
fn main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = (wg.y * params.x_groups + wg.x) * WG_SIZE + lid;
    if idx >= params.count {
        return;
    }
    let q = queries[idx];
    let p = vec3<f32>(reference[q.node * 3u], reference[q.node * 3u + 1u], reference[q.node * 3u + 2u]);
    let base = (q.node - params.first_node) * params.frames;
    var found = 0xffffffffu;
    for (var k = q.f0; k < q.f1; k++) {
        let f = select(k, order[k], params.probe != 0u);
        let m = (q.motion * params.frames + f) * 3u;
        let r0 = motions[m];
        let r1 = motions[m + 1u];
        let r2 = motions[m + 2u];
        // The decoder's order: ((m0*x + m1*y) + m2*z) + t.
        let y = vec3<f32>(
            r0.x * p.x + r0.y * p.y + r0.z * p.z + r0.w,
            r1.x * p.x + r1.y * p.y + r1.z * p.z + r1.w,
            r2.x * p.x + r2.y * p.y + r2.z * p.z + r2.w,
        );
        let t = (base + f) * 3u;
        let d = y - vec3<f32>(traj[t], traj[t + 1u], traj[t + 2u]);
        let d2 = dot(d, d);
        // NaN compares false, so it is reported too.
        if !(d2 <= params.lo2) {
            found = f;
            break;
        }
    }
    result[idx] = found;
}
