// SRB construction on the GPU (paper Section 4.1.1, one thread per leaf in the paper's CUDA
// code; here finer: one invocation per node pair or per body-frame). Three entry points:
//   pairs:        the seed test of Section 3.2 for node pairs of a KD-tree leaf: a frame
//                 (probed coarse to fine) at which | |a_f - b_f| - |a_0 - b_0| | is not
//                 surely within eps (0xffffffff if none). A filter: the host re-tests
//                 reported pairs exactly.
//   fit_sums:     per body and frame, the centred sums a least-squares rigid fit needs:
//                 sum x', sum p', sum x' p'^T (x' = x - c, p' = p - c, c the body's frame-0
//                 mean), accumulated over the nodes of the bound trajectory chunk.
//   fit_rotation: per body, frame after frame, the rotation nearest to the cross-covariance
//                 (Mueller et al. 2016, warm-started from the previous frame) and the mean.
// CPU twins: `srb_kernel::pairs_cpu`, `srb_kernel::fit_cpu`.

// Must be kept in sync with `SrbParams` in srb_kernel.rs.
struct SrbParams {
    frames: u32,    // frames per trajectory
    count: u32,     // invocations that do work in this dispatch
    first_a: u32,   // first node of the chunk bound as traj_a
    first_b: u32,   // first node of the chunk bound as traj_b (pairs only)
    x_groups: u32,  // workgroups per row of the dispatch grid
    lo: f32,        // pairs: distance change at or below which a frame surely passes
    _pad0: u32,
    _pad1: u32,
}

// Must be kept in sync with `FitItem` in srb_kernel.rs.
struct FitItem {
    body: u32,   // body index (row of sums / out)
    start: u32,  // first entry of this body's nodes (in the bound chunk) in `nodes`
    len: u32,    // how many
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: SrbParams;
@group(0) @binding(1) var<storage, read> traj_a: array<f32>;
@group(0) @binding(2) var<storage, read> traj_b: array<f32>;
// pairs: (a, b) node pairs.   fit_sums: node lists.   fit_rotation: unused.
@group(0) @binding(3) var<storage, read> nodes: array<u32>;
// pairs: unused.   fit_sums: FitItems.   fit_rotation: node count per body.
@group(0) @binding(4) var<storage, read> items: array<FitItem>;
// fit_sums, fit_rotation: body centres c (xyz) and, in w, the node count.
@group(0) @binding(5) var<storage, read> centres: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> reference: array<f32>;
// fit_sums: 16 floats per (body, frame).
// fit_rotation: reads sums from here.
@group(0) @binding(7) var<storage, read_write> sums: array<f32>;
// pairs: first reported frame per pair.  fit_rotation: 8 binary32 bit patterns per (body,
// frame): quaternion (x, y, z, w), mean (x, y, z), 0. (u32 so no driver canonicalises a NaN.)
@group(0) @binding(8) var<storage, read_write> out: array<u32>;
// pairs: frames 1.. in Context::probe_order (coarse to fine, so a non-rigid pair fails early).
@group(0) @binding(9) var<storage, read> order: array<u32>;

// WG_SIZE (and MAX_ITERATIONS) come from Rust: `device::shader` prepends them.
// Stop refining below this correction angle (radians): binary32 noise is about 1e-7.
const MIN_STEP: f32 = 1e-6;

fn item_index(wg: vec3<u32>, lid: u32) -> u32 {
    return (wg.y * params.x_groups + wg.x) * WG_SIZE + lid;
}

fn pos_a(node: u32, f: u32) -> vec3<f32> {
    let t = ((node - params.first_a) * params.frames + f) * 3u;
    return vec3<f32>(traj_a[t], traj_a[t + 1u], traj_a[t + 2u]);
}

fn pos_b(node: u32, f: u32) -> vec3<f32> {
    let t = ((node - params.first_b) * params.frames + f) * 3u;
    return vec3<f32>(traj_b[t], traj_b[t + 1u], traj_b[t + 2u]);
}

@compute @workgroup_size(WG_SIZE)
fn pairs(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = item_index(wg, lid);
    if idx >= params.count {
        return;
    }
    let a = nodes[2u * idx];
    let b = nodes[2u * idx + 1u];
    let d0 = length(pos_a(a, 0u) - pos_b(b, 0u));
    var found = 0xffffffffu;
    for (var k = 0u; k + 1u < params.frames; k++) {
        let f = order[k];
        let d = length(pos_a(a, f) - pos_b(b, f));
        if !(abs(d - d0) <= params.lo) {
            found = f;
            break;
        }
    }
    out[idx] = found;
}

@compute @workgroup_size(WG_SIZE)
fn fit_sums(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = item_index(wg, lid);
    if idx >= params.count {
        return;
    }
    let it = items[idx / params.frames];
    let f = idx % params.frames;
    let c = centres[it.body].xyz;
    var sx = vec3<f32>(0.0);
    var sp = vec3<f32>(0.0);
    var sxp = mat3x3<f32>(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));
    for (var k = 0u; k < it.len; k++) {
        let n = nodes[it.start + k];
        let x = pos_a(n, f) - c;
        let p = vec3<f32>(reference[3u * n], reference[3u * n + 1u], reference[3u * n + 2u]) - c;
        sx += x;
        sp += p;
        // Column j of sum x p^T is sum x * p_j (as glam's from_cols in rigid_fit.rs).
        sxp += mat3x3<f32>(x * p.x, x * p.y, x * p.z);
    }
    // Chunks are dispatched one after another into the same rows: add to what is there.
    let o = (it.body * params.frames + f) * 16u;
    sums[o] += sx.x; sums[o + 1u] += sx.y; sums[o + 2u] += sx.z;
    sums[o + 3u] += sp.x; sums[o + 4u] += sp.y; sums[o + 5u] += sp.z;
    for (var j = 0u; j < 3u; j++) {
        sums[o + 6u + 3u * j] += sxp[j].x;
        sums[o + 7u + 3u * j] += sxp[j].y;
        sums[o + 8u + 3u * j] += sxp[j].z;
    }
}

// glam's Mat3::from_quat, q = (x, y, z, w).
fn quat_to_mat(q: vec4<f32>) -> mat3x3<f32> {
    let x2 = q.x + q.x;
    let y2 = q.y + q.y;
    let z2 = q.z + q.z;
    let xx = q.x * x2; let xy = q.x * y2; let xz = q.x * z2;
    let yy = q.y * y2; let yz = q.y * z2; let zz = q.z * z2;
    let wx = q.w * x2; let wy = q.w * y2; let wz = q.w * z2;
    return mat3x3<f32>(
        vec3<f32>(1.0 - (yy + zz), xy + wz, xz - wy),
        vec3<f32>(xy - wz, 1.0 - (xx + zz), yz + wx),
        vec3<f32>(xz + wy, yz - wx, 1.0 - (xx + yy)),
    );
}

// Hamilton product a * b, (x, y, z, w).
fn quat_mul(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(
        a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
        a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
        a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
        a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
    );
}

// rigid_fit.rs `extract_rotation`, in binary32, with Müller's step only: the Newton step's
// damping there (1e-6) is sized for binary64: binary32 rounding in the gradient (about 1e-7
// of it) divided by it would turn a collinear body about its free axis by some 0.1 rad a step.
fn extract_rotation(a: mat3x3<f32>, q0: vec4<f32>) -> vec4<f32> {
    var q = q0;
    for (var i = 0u; i < MAX_ITERATIONS; i++) {
        let r = quat_to_mat(q);
        let num = cross(r[0], a[0]) + cross(r[1], a[1]) + cross(r[2], a[2]);
        let den = abs(dot(r[0], a[0]) + dot(r[1], a[1]) + dot(r[2], a[2])) + 1e-12;
        let omega = num / den;
        let w = length(omega);
        if !(w > MIN_STEP) {
            break;
        }
        // As rigid_fit.rs: small steps take the first-order quaternion, normalised (exact to
        // O(w^3)), which also spares sin/cos, that WGSL (via Vulkan) only promises to an
        // absolute 2^-11.
        var turn: vec4<f32>;
        if w < 1e-2 {
            turn = normalize(vec4<f32>(omega * 0.5, 1.0));
        } else {
            turn = vec4<f32>(omega / w * sin(0.5 * w), cos(0.5 * w));
        }
        q = normalize(quat_mul(turn, q));
    }
    return q;
}

fn put(o: u32, q: vec4<f32>, mean: vec3<f32>) {
    out[o] = bitcast<u32>(q.x);
    out[o + 1u] = bitcast<u32>(q.y);
    out[o + 2u] = bitcast<u32>(q.z);
    out[o + 3u] = bitcast<u32>(q.w);
    out[o + 4u] = bitcast<u32>(mean.x);
    out[o + 5u] = bitcast<u32>(mean.y);
    out[o + 6u] = bitcast<u32>(mean.z);
    out[o + 7u] = 0u;
}

@compute @workgroup_size(WG_SIZE)
fn fit_rotation(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let body = item_index(wg, lid);
    if body >= params.count {
        return;
    }
    let c = centres[body];
    let n = c.w;
    var q = vec4<f32>(0.0, 0.0, 0.0, 1.0);
    let o0 = body * params.frames * 8u;
    put(o0, vec4<f32>(0.0, 0.0, 0.0, 1.0), c.xyz);
    for (var f = 1u; f < params.frames; f++) {
        let s = (body * params.frames + f) * 16u;
        let xm = vec3<f32>(sums[s], sums[s + 1u], sums[s + 2u]) / n;
        let pm = vec3<f32>(sums[s + 3u], sums[s + 4u], sums[s + 5u]) / n;
        // sum (x' - xm)(p' - pm)^T = sum x' p'^T - n xm pm^T.
        var a = mat3x3<f32>(
            vec3<f32>(sums[s + 6u], sums[s + 7u], sums[s + 8u]),
            vec3<f32>(sums[s + 9u], sums[s + 10u], sums[s + 11u]),
            vec3<f32>(sums[s + 12u], sums[s + 13u], sums[s + 14u]),
        );
        a -= mat3x3<f32>(xm * (n * pm.x), xm * (n * pm.y), xm * (n * pm.z));
        q = extract_rotation(a, q);
        let o = (body * params.frames + f) * 8u;
        put(o, q, c.xyz + xm);
    }
}
