//! A slow reference decoder for `.crb` files, written from `format-spec/SPEC.md` alone.
//!
//! It shares no code with `crb_decoder` (only the CRC-32 and inflate libraries), holds the
//! whole file in memory, keeps every frame of every track, and follows the spec's wording
//! step by step, section numbers in the comments, so that it can be checked by reading it
//! beside the spec. The tests compare it bit for bit with `crb_decoder`: where the two
//! disagree, either the fast decoder or the spec is wrong.
//!
//! Errors are plain strings: this decoder is for agreement on valid files, and checks the
//! rules it needs to decode (lengths, ranges, order) rather than every rule of the spec.

use std::io::Read;

/// Every node at every frame: `positions[(f * nodes + i) * 3 + axis]`.
pub struct Decoded {
    pub frames: usize,
    pub nodes: usize,
    pub positions: Vec<f32>,
    /// §7 triangles, empty without `FACE`.
    pub faces: Vec<[u32; 3]>,
}

type Res<T> = Result<T, String>;

fn bad<T>(msg: impl Into<String>) -> Res<T> {
    Err(msg.into())
}

/// A cursor over bytes; every read checks the length first.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn new(bytes: &'a [u8]) -> Cursor<'a> {
        Cursor { bytes, at: 0 }
    }

    fn left(&self) -> usize {
        self.bytes.len() - self.at
    }

    fn take(&mut self, n: usize) -> Res<&'a [u8]> {
        if n > self.left() {
            return bad(format!("truncated: {n} bytes wanted at {}, {} left", self.at, self.left()));
        }
        self.at += n;
        Ok(&self.bytes[self.at - n..self.at])
    }

    fn u8(&mut self) -> Res<u8> {
        Ok(self.take(1)?[0])
    }

    // §3.2: little-endian integers and IEEE-754 floats.
    fn u16(&mut self) -> Res<u16> {
        Ok(u16::from_le_bytes(self.take(2)?.try_into().unwrap()))
    }

    fn u32(&mut self) -> Res<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }

    fn f32(&mut self) -> Res<f32> {
        Ok(f32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }

    fn f64(&mut self) -> Res<f64> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }

    /// §3.2 `varint`: unsigned LEB128, at most 10 bytes, value below 2^64.
    fn varint(&mut self) -> Res<u64> {
        let mut value: u128 = 0;
        for i in 0..10 {
            let byte = self.u8()?;
            value |= u128::from(byte & 0x7f) << (7 * i);
            if byte & 0x80 == 0 {
                return u64::try_from(value).or_else(|_| bad("varint of 2^64 or more"));
            }
        }
        bad("varint longer than 10 bytes")
    }

    /// §3.2 `svarint`: `u` decodes to `(u >> 1) XOR -(u AND 1)`.
    fn svarint(&mut self) -> Res<i64> {
        let u = self.varint()?;
        Ok(((u >> 1) as i64) ^ -((u & 1) as i64))
    }

    /// A varint that must lie in `0..=max` (§3.2: counts and indices fit u32).
    fn index(&mut self, max: u64) -> Res<u64> {
        let v = self.varint()?;
        if v > max || v > u64::from(u32::MAX) {
            return bad(format!("value {v} over {max}"));
        }
        Ok(v)
    }

    /// §3.2 increasing list of `n` values below `bound`.
    fn increasing_list(&mut self, n: u64, bound: u64) -> Res<Vec<u64>> {
        let mut out: Vec<u64> = Vec::new();
        for k in 0..n {
            let d = u128::from(self.varint()?);
            let v = if k == 0 { d } else { d + u128::from(out[k as usize - 1]) + 1 };
            if v >= u128::from(bound) {
                return bad(format!("list value {v} not below {bound}"));
            }
            out.push(v as u64);
        }
        Ok(out)
    }

    fn finish(&self, what: &str) -> Res<()> {
        if self.left() != 0 {
            return bad(format!("{what}: {} bytes left over", self.left()));
        }
        Ok(())
    }
}

/// §4 `HEAD`, the fields this decoder uses.
struct Head {
    paper: bool,
    flags: u8,
    frames: usize,
    nodes: usize,
    node_grid: ([f64; 3], f64),
    un_grid: ([f64; 3], f64),
    rotation_step: f64,
    translation_step: f64,
    pivot: [f64; 3],
    rbs: usize,
    crbs: usize,
    uns: usize,
    block_frames: usize,
}

fn parse_head(p: &[u8]) -> Res<Head> {
    let mut c = Cursor::new(p);
    let profile = c.u8()?;
    if profile > 1 {
        return bad("unknown profile");
    }
    let flags = c.u8()?;
    if flags & !3 != 0 {
        return bad("unknown flag bits");
    }
    let frames = c.u32()?;
    let nodes = c.u32()?;
    if !(1..=1 << 24).contains(&frames) || !(1..=1 << 28).contains(&nodes) {
        return bad("frame or node count out of range");
    }
    let eps = c.f64()?;
    let frame_rate = c.f32()?;
    if !(eps > 0.0 && eps.is_finite() && frame_rate > 0.0 && frame_rate.is_finite()) {
        return bad("bad eps or frame rate");
    }
    let units_len = c.u8()? as usize;
    if units_len > 32 || std::str::from_utf8(c.take(units_len)?).is_err() {
        return bad("bad units");
    }
    for _ in 0..6 {
        c.f32()?; // bounding box: not needed to decode
    }
    let grid = |c: &mut Cursor<'_>| -> Res<([f64; 3], f64)> { Ok(([c.f64()?, c.f64()?, c.f64()?], c.f64()?)) };
    let node_grid = grid(&mut c)?;
    let un_grid = grid(&mut c)?;
    let rotation_step = c.f64()?;
    let translation_step = c.f64()?;
    let pivot = [c.f64()?, c.f64()?, c.f64()?];
    let (rbs, crbs, uns, block_frames) = (c.u32()?, c.u32()?, c.u32()?, c.u32()?);
    c.finish("HEAD")?;
    let paper = profile == 1;
    let positive = |s: f64| s > 0.0 && s.is_finite();
    let steps_ok = positive(node_grid.1) && positive(un_grid.1) && positive(rotation_step) && positive(translation_step) && rotation_step <= 1.0;
    if !paper && !steps_ok {
        return bad("bad steps");
    }
    if !paper && (1.0 / rotation_step).round() > f64::from(i32::MAX) {
        return bad("the identity round(1 / rotation step) does not fit i32");
    }
    if rbs > nodes || uns > nodes || (rbs == 0) != (crbs == 0) || block_frames == 0 {
        return bad("bad counts");
    }
    let z = |v: u32| v as usize;
    Ok(Head {
        paper,
        flags,
        frames: z(frames),
        nodes: z(nodes),
        node_grid,
        un_grid,
        rotation_step,
        translation_step,
        pivot,
        rbs: z(rbs),
        crbs: z(crbs),
        uns: z(uns),
        block_frames: z(block_frames),
    })
}

/// §3.1: a section body, decoded.
fn body(payload: &[u8]) -> Res<Vec<u8>> {
    let mut c = Cursor::new(payload);
    let codec = c.u8()?;
    let raw_length = c.varint()?;
    let data = &payload[c.at..];
    match codec {
        0 if raw_length == data.len() as u64 => Ok(data.to_vec()),
        1 if u128::from(raw_length) <= 1032 * data.len() as u128 + 64 => {
            let mut out = Vec::new();
            flate2::read::DeflateDecoder::new(data).take(raw_length + 1).read_to_end(&mut out).map_err(|e| e.to_string())?;
            if out.len() as u64 != raw_length {
                return bad("deflate output length differs from raw_length");
            }
            Ok(out)
        }
        _ => bad("bad codec or raw_length"),
    }
}

/// §12.3: grid point `q` at `o_a + q_a × s`, in binary64, rounded once to binary32.
fn grid_point((o, s): ([f64; 3], f64), q: [i64; 3]) -> [f32; 3] {
    [0, 1, 2].map(|a| (o[a] + q[a] as f64 * s) as f32)
}

/// §12.3 `nearest(x)`: `round((x_a - o_a) / s)` in binary64, halves away from zero; outside
/// the i32 range is an error (§10.1).
fn nearest((o, s): ([f64; 3], f64), x: [f32; 3]) -> Res<[i64; 3]> {
    let mut q = [0i64; 3];
    for a in 0..3 {
        let v = ((f64::from(x[a]) - o[a]) / s).round();
        if !(v >= f64::from(i32::MIN) && v <= f64::from(i32::MAX)) {
            return bad("nearest grid point outside i32");
        }
        q[a] = v as i64;
    }
    Ok(q)
}

/// An affine transform in binary32: row-major `m`, translation `t`.
#[derive(Clone, Copy)]
struct Affine {
    m: [[f32; 3]; 3],
    t: [f32; 3],
}

const IDENTITY: Affine = Affine { m: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], t: [0.0; 3] };

impl Affine {
    /// §12.2: in binary32, no fused multiply-add, `((M_r0 x + M_r1 y) + M_r2 z) + T_r`.
    fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        [0, 1, 2].map(|r| ((self.m[r][0] * p[0] + self.m[r][1] * p[1]) + self.m[r][2] * p[2]) + self.t[r])
    }
}

/// §12.1: grid transform `(qw, qx, qy, qz, tx, ty, tz)` → affine.
fn grid_affine(h: &Head, g: [i64; 7]) -> Res<Affine> {
    let s = h.rotation_step;
    let (w, x, y, z) = (g[0] as f64 * s, g[1] as f64 * s, g[2] as f64 * s, g[3] as f64 * s);
    let n = (((w * w + x * x) + y * y) + z * z).sqrt();
    if n == 0.0 {
        return bad("all-zero quaternion (§11.2)");
    }
    let (w, x, y, z) = (w / n, x / n, y / n, z / n);
    let r = [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ];
    let t = h.translation_step;
    let d = [g[4] as f64 * t, g[5] as f64 * t, g[6] as f64 * t];
    let c = h.pivot;
    let tr = [0, 1, 2].map(|row| (c[row] + d[row]) - ((r[row][0] * c[0] + r[row][1] * c[1]) + r[row][2] * c[2]));
    Ok(Affine { m: r.map(|row| row.map(|v| v as f32)), t: tr.map(|v| v as f32) })
}

/// §3.3.1: LZMA's binary range decoder.
struct RangeDecoder<'a> {
    bytes: Cursor<'a>,
    range: u32,
    code: u32,
}

impl<'a> RangeDecoder<'a> {
    fn new(stream: &'a [u8]) -> Res<RangeDecoder<'a>> {
        let mut bytes = Cursor::new(stream);
        if bytes.u8()? != 0 {
            return bad("range-coded stream does not start with 0");
        }
        let code = u32::from_be_bytes(bytes.take(4)?.try_into().unwrap());
        Ok(RangeDecoder { bytes, range: 0xFFFF_FFFF, code })
    }

    fn bit(&mut self, prob: &mut u16) -> Res<u32> {
        let bound = (self.range >> 11) * u32::from(*prob);
        let bit = if self.code < bound {
            self.range = bound;
            *prob += (2048 - *prob) >> 5;
            0
        } else {
            self.range -= bound;
            self.code -= bound;
            *prob -= *prob >> 5;
            1
        };
        if self.range < 1 << 24 {
            self.range <<= 8;
            self.code = (self.code << 8) | u32::from(self.bytes.u8()?);
        }
        Ok(bit)
    }

    /// A bit with a fixed probability `p` of a zero, which is not adapted (§3.3.3).
    fn fixed(&mut self, p: u32) -> Res<u32> {
        self.bit(&mut (p as u16))
    }
}

/// §3.3.2: a model, 20 context classes of `Z`, `S[0..9)`, `U[0..41)`, `M[len][i]` (len ≤ 8),
/// and the shared `W[len][i]` (len 9..=40); all at 1024.
struct Model {
    z: [u16; 20],
    s: [[u16; 9]; 20],
    u: [[u16; 41]; 20],
    m: Vec<[[u16; 8]; 9]>, // m[class][len][i], len 2..=8 (indices 0 and 1 unused)
    w: [[u16; 40]; 41],    // w[len][i], len 9..=40
}

impl Model {
    fn new() -> Model {
        Model { z: [1024; 20], s: [[1024; 9]; 20], u: [[1024; 41]; 20], m: vec![[[1024; 8]; 9]; 20], w: [[1024; 40]; 41] }
    }

    /// §3.3.2 steps 1–5, in context `(k, s)`.
    fn residual(&mut self, rc: &mut RangeDecoder<'_>, (k, s): (usize, usize)) -> Res<i64> {
        if rc.bit(&mut self.z[k])? == 0 {
            return Ok(0);
        }
        self.nonzero(rc, (k, s))
    }

    /// §3.3.2 steps 2–5: a residual known not to be zero.
    fn nonzero(&mut self, rc: &mut RangeDecoder<'_>, (k, s): (usize, usize)) -> Res<i64> {
        let negative = rc.bit(&mut self.s[k][s])? == 1;
        let mut len = 1;
        while rc.bit(&mut self.u[k][len - 1])? == 1 {
            len += 1;
            if len > 40 {
                return bad("residual length over 40");
            }
        }
        let mut m: i64 = 1;
        for i in 0..len - 1 {
            let slot = if len <= 8 { &mut self.m[k][len][i] } else { &mut self.w[len][i] };
            m = 2 * m + i64::from(rc.bit(slot)?);
        }
        Ok(if negative { -m } else { m })
    }
}

/// §3.3.2: the context after previous residual `r` with motion `d`: class
/// `min(bitlength(|r|), 3) + 4 × min(bitlength(|d|), 4)`, sign context
/// `3 (sgn r + 1) + (sgn d + 1)`.
fn context(r: i64, d: i64) -> (usize, usize) {
    let bitlength = |v: i64| 64 - v.unsigned_abs().leading_zeros() as usize;
    (bitlength(r).min(3) + 4 * bitlength(d).min(4), (3 * (r.signum() + 1) + d.signum() + 1) as usize)
}

/// §9: one CRB record.
struct Crb {
    parent: Option<usize>,
    ts: usize,
    te: usize,
    rbs: Vec<usize>,
}

/// §10: one UN record.
struct Un {
    node: usize,
    path: Vec<usize>,
    rigid_end: usize,
    predictor: u8,
    reference: usize,
}

/// Fits i32 or is an error (§10.1, §11.2).
fn fit_i32(v: i64, what: &str) -> Res<i64> {
    if v < i64::from(i32::MIN) || v > i64::from(i32::MAX) {
        return bad(format!("{what} outside i32"));
    }
    Ok(v)
}

/// §5.1: the prediction of node `i`'s grid coordinates from `q` (nodes `0..i`).
fn predict_node(i: usize, triangles: &[[u32; 3]], triangles_of: &[Vec<usize>], q: &[[i64; 3]]) -> [i64; 3] {
    for &t in &triangles_of[i] {
        let tri = triangles[t].map(|v| v as usize);
        for c in 0..3 {
            let (j, k) = (tri[(c + 1) % 3], tri[(c + 2) % 3]);
            if tri[c] != i || j >= i || k >= i || j == k {
                continue;
            }
            let search = if triangles_of[k].len() < triangles_of[j].len() { &triangles_of[k] } else { &triangles_of[j] };
            for &s in search.iter().take(16) {
                let e = triangles[s].map(|v| v as usize);
                for (a, b, l) in [(e[0], e[1], e[2]), (e[1], e[2], e[0]), (e[2], e[0], e[1])] {
                    if ((a, b) == (j, k) || (a, b) == (k, j)) && l < i {
                        return [0, 1, 2].map(|x| q[j][x] + q[k][x] - q[l][x]);
                    }
                }
            }
        }
    }
    for &t in &triangles_of[i] {
        if let Some(&v) = triangles[t].iter().filter(|&&v| (v as usize) < i).max() {
            return q[v as usize];
        }
    }
    if i == 0 {
        [0; 3]
    } else {
        q[i - 1]
    }
}

/// Decodes a whole `.crb` file.
pub fn decode(file: &[u8]) -> Res<Decoded> {
    // §2 preamble.
    let mut c = Cursor::new(file);
    if c.take(8)? != b"\x89CRB\r\n\x1a\n" {
        return bad("bad signature");
    }
    if c.u16()? != 8 {
        return bad("major version is not 8");
    }
    c.u16()?; // any minor

    // §3 sections, ancillary ones dropped, until END_.
    let mut sections: Vec<([u8; 4], &[u8])> = Vec::new();
    loop {
        let length = c.u32()?;
        if length > 1 << 30 {
            return bad("section over 2^30 bytes");
        }
        let tag: [u8; 4] = c.take(4)?.try_into().unwrap();
        if !tag.iter().all(|&b| b.is_ascii_alphabetic() || b == b'_') {
            return bad("section type is not four letters");
        }
        let payload = c.take(length as usize)?;
        let mut crc = crc32fast::Hasher::new();
        crc.update(&tag);
        crc.update(payload);
        if crc.finalize() != c.u32()? {
            return bad("CRC mismatch");
        }
        if &tag == b"END_" {
            if !payload.is_empty() {
                return bad("END_ not empty");
            }
            break;
        }
        if !tag[0].is_ascii_lowercase() {
            sections.push((tag, payload));
        }
    }
    c.finish("file after END_")?;

    // §3: the critical sections, in their order.
    let (head_tag, head_payload) = *sections.first().ok_or("no sections")?;
    if &head_tag != b"HEAD" {
        return bad("first section is not HEAD");
    }
    let h = parse_head(head_payload)?;
    let mut expected: Vec<&[u8; 4]> = vec![b"HEAD"];
    if h.flags & 1 != 0 {
        expected.push(b"FACE");
    }
    expected.push(b"NODE");
    if h.flags & 2 != 0 {
        expected.push(b"COLR");
    }
    expected.extend([b"RBOD", b"CRBT", b"UNOD"]);
    // Then FRAM blocks until they cover every frame (checked as they are read).
    if sections.len() < expected.len() || sections.iter().zip(&expected).any(|((t, _), e)| t != *e) {
        return bad("critical sections out of order or missing");
    }
    let blocks = sections.len() - expected.len();
    if sections[expected.len()..].iter().any(|(t, _)| t != b"FRAM") {
        return bad("a critical section after the FRAM blocks");
    }
    let mut bodies = sections[1..].iter().map(|(tag, p)| body(p).map(|b| (*tag, b)));
    let mut next = |want: &[u8; 4]| -> Res<Vec<u8>> {
        let (tag, b) = bodies.next().unwrap()?;
        assert_eq!(&tag, want);
        Ok(b)
    };
    let (n, r_count, c_count, u_count, f_count) = (h.nodes, h.rbs, h.crbs, h.uns, h.frames);

    let mut triangles = Vec::new();
    if h.flags & 1 != 0 {
        let face_body = next(b"FACE")?;
        let mut c = Cursor::new(&face_body);
        let t = c.index(8 * n as u64)? as usize;
        let control_len = c.index(c.left() as u64)? as usize;
        let control_bytes = c.take(control_len)?;
        let index_bytes = c.take(c.left())?;
        let (mut c, mut ix) = (Cursor::new(control_bytes), Cursor::new(index_bytes));
        let mut faces: Vec<[i64; 3]> = Vec::new();
        let in_range = |v: i64| if (0..n as i64).contains(&v) { Ok(v) } else { bad("FACE: index out of range") };
        // §7.1 state: recent edges (latest last), neighbour lists, next, last.
        let mut edges: Vec<(i64, i64)> = Vec::new();
        let mut nb: Vec<Vec<i64>> = vec![Vec::new(); n];
        let (mut next_index, mut last) = (0i64, 0i64);
        let produce = |tri: [i64; 3], faces: &mut Vec<[i64; 3]>, edges: &mut Vec<(i64, i64)>, nb: &mut Vec<Vec<i64>>, next_index: &mut i64| -> Res<()> {
            for v in tri {
                in_range(v)?;
            }
            let [a, b, cc] = tri;
            for (x, y) in [(a, b), (b, cc), (cc, a)] {
                edges.push((x, y));
                if edges.len() > 15 {
                    edges.remove(0);
                }
                for (p, q) in [(x, y), (y, x)] {
                    let list = &mut nb[p as usize];
                    if p != q && !list.contains(&q) && list.len() < 8 {
                        list.push(q);
                    }
                }
            }
            *next_index = (*next_index).max(a.max(b).max(cc) + 1);
            faces.push(tri);
            Ok(())
        };
        while faces.len() < t {
            let literals = c.index((t - faces.len()) as u64)?;
            for _ in 0..literals {
                let code = c.u8()?;
                let mut explicit = || -> Res<i64> {
                    last = last.checked_add(ix.svarint()?).ok_or("FACE: overflow")?;
                    Ok(last)
                };
                let tri = if code == 0xFF {
                    [explicit()?, explicit()?, explicit()?]
                } else {
                    let (e, k) = ((code >> 4) as usize, code & 15);
                    if edges.len() <= e {
                        return bad("FACE: edge past the recent ones");
                    }
                    let (u, v) = edges[edges.len() - 1 - e];
                    let w = match k {
                        0 => next_index,
                        15 => explicit()?,
                        _ => {
                            let mut candidates: Vec<i64> = nb[in_range(u)? as usize].iter().copied().filter(|&x| x != v).collect();
                            candidates.extend(nb[in_range(v)? as usize].iter().copied().filter(|&x| x != u));
                            *candidates.get(k as usize - 1).ok_or("FACE: too few candidates")?
                        }
                    };
                    [v, u, w]
                };
                let [x, y, z] = tri;
                let turned = if x <= y && x <= z { [x, y, z] } else if y <= z { [y, z, x] } else { [z, x, y] };
                produce(turned, &mut faces, &mut edges, &mut nb, &mut next_index)?;
            }
            let copied = c.index((t - faces.len()) as u64)? as usize;
            if literals == 0 && copied == 0 {
                return bad("FACE: empty run");
            }
            if copied > 0 {
                let distance = c.index(faces.len() as u64)? as usize;
                if distance == 0 {
                    return bad("FACE: copy distance 0");
                }
                let offset = c.svarint()?;
                for _ in 0..copied {
                    let source = faces[faces.len() - distance];
                    let mut tri = [0i64; 3];
                    for (v, s) in tri.iter_mut().zip(source) {
                        *v = s.checked_add(offset).ok_or("FACE: overflow")?;
                    }
                    produce(tri, &mut faces, &mut edges, &mut nb, &mut next_index)?;
                }
            }
        }
        c.finish("FACE control")?;
        ix.finish("FACE indices")?;
        triangles = faces.iter().map(|t| t.map(|v| v as u32)).collect();
    }

    // §5 NODE: reference positions p_i, each default-profile q_i the prediction of §5.1 plus
    // the stored differences.
    let node_body = next(b"NODE")?;
    let mut c = Cursor::new(&node_body);
    let mut p: Vec<[f32; 3]> = Vec::new();
    let mut q: Vec<[i64; 3]> = Vec::new();
    // The triangles of each node, in FACE order, each once.
    let mut triangles_of: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (t, tri) in triangles.iter().enumerate() {
        for &v in tri {
            if triangles_of[v as usize].last() != Some(&t) {
                triangles_of[v as usize].push(t);
            }
        }
    }
    for i in 0..n {
        if h.paper {
            let v = [c.f32()?, c.f32()?, c.f32()?];
            if !v.iter().all(|x| x.is_finite()) {
                return bad("NODE: not finite");
            }
            p.push(v);
            continue;
        }
        let pred = predict_node(i, &triangles, &triangles_of, &q);
        let mut qi = [0i64; 3];
        for a in 0..3 {
            qi[a] = fit_i32(pred[a].checked_add(c.svarint()?).ok_or("NODE: overflow")?, "NODE coordinate")?;
        }
        q.push(qi);
        p.push(grid_point(h.node_grid, qi));
    }
    c.finish("NODE")?;

    // §6 COLR carries nothing positions depend on: check its length only.
    if h.flags & 2 != 0 && next(b"COLR")?.len() != 3 * n {
        return bad("COLR length");
    }
    // §8 RBOD.
    let rbod_body = next(b"RBOD")?;
    let mut c = Cursor::new(&rbod_body);
    let mut rb_nodes: Vec<Vec<usize>> = Vec::new();
    let mut rb_of_node: Vec<Option<usize>> = vec![None; n];
    for rb in 0..r_count {
        let count = c.index(n as u64)?;
        if count == 0 {
            return bad("RBOD: empty rigid body");
        }
        let list: Vec<usize> = c.increasing_list(count, n as u64)?.into_iter().map(|v| v as usize).collect();
        for &i in &list {
            if rb_of_node[i].replace(rb).is_some() {
                return bad("RBOD: node in two rigid bodies");
            }
        }
        rb_nodes.push(list);
    }
    c.finish("RBOD")?;

    // §9 CRBT.
    let crbt_body = next(b"CRBT")?;
    let mut c = Cursor::new(&crbt_body);
    let mut crbs: Vec<Crb> = Vec::new();
    for k in 0..c_count {
        let parent = c.index(k as u64)?.checked_sub(1).map(|v| v as usize);
        let ts = c.index(f_count as u64 - 1)? as usize;
        let te = c.index(f_count as u64 - 1)? as usize;
        let m = c.index(r_count as u64)?;
        let rbs: Vec<usize> = c.increasing_list(m, r_count as u64)?.into_iter().map(|v| v as usize).collect();
        let ts_ok = match parent {
            None => ts == 0,
            Some(pa) => ts == crbs[pa].te + 1,
        };
        if !ts_ok || te < ts || m == 0 || crbs.last().is_some_and(|prev| prev.ts > ts) {
            return bad(format!("CRBT: record {k} breaks §9"));
        }
        crbs.push(Crb { parent, ts, te, rbs });
    }
    c.finish("CRBT")?;
    // §1: at every frame every RB is in exactly one live CRB; this is that CRB.
    let mut live_crb_of_rb = vec![vec![0usize; r_count]; f_count];
    for (f, row) in live_crb_of_rb.iter_mut().enumerate() {
        for (rb, slot) in row.iter_mut().enumerate() {
            let holders: Vec<usize> = (0..c_count).filter(|&k| crbs[k].ts <= f && f <= crbs[k].te && crbs[k].rbs.contains(&rb)).collect();
            if holders.len() != 1 {
                return bad(format!("RB {rb} is in {} live CRBs at frame {f}", holders.len()));
            }
            *slot = holders[0];
        }
    }

    // §10 UNOD. The UNs are the nodes in no RB; their coding order is derived: node order
    // (paper), else by (Morton code of the coarsened UN-grid reference position, node).
    let un_nodes: Vec<usize> = (0..n).filter(|&i| rb_of_node[i].is_none()).collect();
    if un_nodes.len() != u_count {
        return bad("UN count does not match the nodes in no RB");
    }
    let mut coding: Vec<usize> = un_nodes.clone();
    if !h.paper {
        let q: Vec<[i64; 3]> = un_nodes.iter().map(|&i| nearest(h.un_grid, p[i])).collect::<Res<_>>()?;
        let lo: Vec<i64> = (0..3).map(|a| q.iter().map(|v| v[a]).min().unwrap_or(0)).collect();
        let key = |v: &[i64; 3]| -> u64 {
            let mut key = 0u64;
            for a in 0..3 {
                let k = ((v[a] - lo[a]) >> 2).min((1 << 21) - 1) as u64;
                for b in 0..21 {
                    key |= ((k >> b) & 1) << (3 * b + a);
                }
            }
            key
        };
        let mut keyed: Vec<(u64, usize)> = q.iter().zip(&un_nodes).map(|(v, &i)| (key(v), i)).collect();
        keyed.sort();
        coding = keyed.into_iter().map(|(_, i)| i).collect();
    }
    let unod_body = next(b"UNOD")?;
    let mut c = Cursor::new(&unod_body);
    // §10: default profile with UNs: the group count S first; group g holds the UNs
    // ⌊g U / S⌋ .. ⌊(g + 1) U / S⌋ of the coding order.
    let groups = if !h.paper && u_count > 0 { c.index(64.min(u_count as u64))? as usize } else { 1 };
    if groups == 0 {
        return bad("UNOD: zero groups");
    }
    let group_start = |g: usize| g * u_count / groups;
    let group_of = |u: usize| (0..groups).rev().find(|&g| group_start(g) <= u).unwrap();
    let mut uns: Vec<Un> = Vec::new();
    for (u, &node) in coding.iter().enumerate() {
        let len = c.index(c_count as u64)?;
        let mut path = Vec::new();
        for i in 0..len {
            let k = c.index((c_count as u64).saturating_sub(1))? as usize;
            let ok = if i == 0 { crbs.get(k).is_some_and(|x| x.parent.is_none()) } else { crbs.get(k).is_some_and(|x| x.parent == path.last().copied()) };
            if !ok {
                return bad("UNOD: path does not descend the tree");
            }
            path.push(k);
        }
        let rigid_end = c.index(f_count as u64)? as usize;
        let ok = match path.last() {
            None => rigid_end == 0,
            Some(&k) => crbs[k].ts < rigid_end && rigid_end <= crbs[k].te + 1,
        };
        // Paper: the predictor byte (0). Default: read from the symbols after the records.
        let predictor = if h.paper { c.u8()? } else { 1 };
        if !ok || (h.paper && predictor != 0) {
            return bad(format!("UNOD: record {u} breaks §10"));
        }
        uns.push(Un { node, path, rigid_end, predictor, reference: 0 });
    }
    // Default profile with UNs: one range-coded symbol per UN, in the context of the one before.
    if !h.paper && !uns.is_empty() {
        let mut rc = RangeDecoder::new(&unod_body[c.at..])?;
        let mut model = Model::new();
        let mut prev = 0;
        for (u, un) in uns.iter_mut().enumerate() {
            let s = model.residual(&mut rc, context(prev, 0))?;
            prev = s;
            match s {
                0 | 1 => un.predictor = s as u8 + 1,
                _ if s >= 2 && ((s - 2) as u64) < (u - group_start(group_of(u))) as u64 => {
                    un.predictor = 3;
                    un.reference = u - 1 - (s - 2) as usize;
                }
                _ => return bad(format!("UNOD: symbol {s} of UN {u} breaks §10")),
            }
        }
        c.at = unod_body.len();
    }
    c.finish("UNOD")?;

    // §11 FRAM blocks. Per CRB and frame: its grid transform (default) and affine; per UN and
    // frame: its stored grid coordinates (default) or position (paper).
    let mut grid_tf: Vec<Vec<Option<[i64; 7]>>> = vec![vec![None; f_count]; c_count];
    let mut affine: Vec<Vec<Option<Affine>>> = vec![vec![None; f_count]; c_count];
    let mut stored_grid: Vec<Vec<Option<[i64; 3]>>> = vec![vec![None; f_count]; u_count];
    let mut stored_f32: Vec<Vec<Option<[f32; 3]>>> = vec![vec![None; f_count]; u_count];
    // §11.2: roots at frame 0 hold the identity; round halves away from zero (f64::round).
    let identity = [(1.0 / h.rotation_step).round() as i64, 0, 0, 0, 0, 0, 0];
    for k in 0..c_count {
        if crbs[k].parent.is_none() {
            grid_tf[k][0] = Some(identity);
            affine[k][0] = Some(IDENTITY);
        }
    }
    // §10: the path CRB of UN u at g < rigid_end: the last path CRB with ts ≤ g.
    let path_crb = |un: &Un, g: usize| -> usize { *un.path.iter().rev().find(|&&k| crbs[k].ts <= g).unwrap() };
    // §11.2 L(c, g): c's grid transform if ts(c) ≤ g, else its ancestor's live at g.
    let lineage = |grid_tf: &Vec<Vec<Option<[i64; 7]>>>, mut k: usize, g: usize| -> [i64; 7] {
        while crbs[k].ts > g {
            k = crbs[k].parent.unwrap();
        }
        grid_tf[k][g].unwrap()
    };
    // §10.1 the grid track P_u(g), g ≥ -1.
    let track = |stored_grid: &Vec<Vec<Option<[i64; 3]>>>, affine: &Vec<Vec<Option<Affine>>>, u: usize, g: i64| -> Res<[i64; 3]> {
        let un = &uns[u];
        if g >= un.rigid_end as i64 {
            Ok(stored_grid[u][g as usize].unwrap())
        } else if g >= 0 {
            let k = path_crb(un, g as usize);
            nearest(h.un_grid, affine[k][g as usize].unwrap().apply(p[un.node]))
        } else {
            nearest(h.un_grid, p[un.node])
        }
    };

    let mut next_first = 0;
    for _ in 0..blocks {
        let fram_body = next(b"FRAM")?;
        let mut c = Cursor::new(&fram_body);
        let first = c.varint()? as usize;
        let count = c.varint()? as usize;
        if first != next_first || count == 0 || count > h.block_frames.min(f_count - first) {
            return bad("FRAM: wrong first frame or count");
        }
        next_first = first + count;
        if h.paper {
            // §11.1: per frame, the live CRBs' matrices, then the stored UN positions.
            for f in first..first + count {
                for k in (0..c_count).filter(|&k| f >= 1 && crbs[k].ts <= f && f <= crbs[k].te) {
                    // The row-major 3×4 matrix [m00 m01 m02 tx m10 … tz].
                    let mut v = [0f32; 12];
                    for x in &mut v {
                        *x = c.f32()?;
                        if !x.is_finite() {
                            return bad("FRAM: transform not finite");
                        }
                    }
                    let m = [[v[0], v[1], v[2]], [v[4], v[5], v[6]], [v[8], v[9], v[10]]];
                    affine[k][f] = Some(Affine { m, t: [v[3], v[7], v[11]] });
                }
                for u in (0..u_count).filter(|&u| uns[u].rigid_end <= f) {
                    let v = [c.f32()?, c.f32()?, c.f32()?];
                    if !v.iter().all(|x| x.is_finite()) {
                        return bad("FRAM: UN position not finite");
                    }
                    stored_f32[u][f] = Some(v);
                }
            }
            c.finish("FRAM")?;
            continue;
        }
        // §11 default profile: S + 1 stream lengths, the transform stream, then a stream per
        // UN group; a stream holding no value is empty.
        let mut lengths = Vec::new();
        for _ in 0..=groups {
            lengths.push(c.varint()? as usize);
        }
        let streams: Vec<&[u8]> = lengths.iter().map(|&l| c.take(l)).collect::<Res<_>>()?;
        c.finish("FRAM")?;
        // §11.2: the transforms of the CRBs live at each frame f ≥ 1, fresh models.
        let mut rc: Option<RangeDecoder<'_>> = None;
        let mut models: Vec<Model> = (0..7).map(|_| Model::new()).collect();
        let mut prev = vec![[0i64; 7]; c_count];
        for f in first..first + count {
            for k in (0..c_count).filter(|&k| f >= 1 && crbs[k].ts <= f && f <= crbs[k].te) {
                if rc.is_none() {
                    rc = Some(RangeDecoder::new(streams[0])?);
                }
                let rc = rc.as_mut().unwrap();
                // The motion L(f-1) - L(f-2), and the prediction L(f-1) + motion.
                let l1 = lineage(&grid_tf, k, f - 1);
                let motion: [i64; 7] = if f >= 2 {
                    let l2 = lineage(&grid_tf, k, f - 2);
                    [0, 1, 2, 3, 4, 5, 6].map(|i| l1[i] - l2[i])
                } else {
                    [0; 7]
                };
                let mut value = [0i64; 7];
                for i in 0..7 {
                    let res = models[i].residual(rc, context(prev[k][i], motion[i]))?;
                    prev[k][i] = res;
                    value[i] = fit_i32(l1[i] + motion[i] + res, "transform component")?;
                }
                grid_tf[k][f] = Some(value);
                affine[k][f] = Some(grid_affine(&h, value)?);
            }
        }
        if rc.is_none() && !streams[0].is_empty() {
            return bad("FRAM: transform stream holds bytes but no value");
        }
        // §11.3: each group's UNs with rigid_end ≤ f, frame by frame, fresh models: per
        // predictor a model per axis.
        for group in 0..groups {
            let mut rc: Option<RangeDecoder<'_>> = None;
            let mut models: Vec<Model> = (0..9).map(|_| Model::new()).collect();
            let mut prev = vec![[0i64; 3]; u_count];
            for f in first..first + count {
                for u in (group_start(group)..group_start(group + 1)).filter(|&u| uns[u].rigid_end <= f) {
                    if rc.is_none() {
                        rc = Some(RangeDecoder::new(streams[1 + group])?);
                    }
                    let rc = rc.as_mut().unwrap();
                    let un = &uns[u];
                    let g = f as i64;
                    let own = |g| track(&stored_grid, &affine, u, g);
                    let p1 = own(g - 1)?;
                    // §10.1: the motion of the predictor; the prediction is P(f-1) + motion.
                    let motion: [i64; 3] = match un.predictor {
                        1 => [0; 3],
                        2 if f >= 1 => {
                            let p2 = own(g - 2)?;
                            [0, 1, 2].map(|a| p1[a] - p2[a])
                        }
                        2 => [0; 3],
                        _ => {
                            let (r0, r1) = (track(&stored_grid, &affine, un.reference, g)?, track(&stored_grid, &affine, un.reference, g - 1)?);
                            [0, 1, 2].map(|a| r0[a] - r1[a])
                        }
                    };
                    // §3.3.3: the three zero flags Z of the axes' models in their classes,
                    // as one decision when all three are zero, each slot then adapting to its
                    // own bit.
                    let m = 3 * (un.predictor as usize - 1);
                    let at: Vec<(usize, usize)> = (0..3).map(|a| context(prev[u][a], motion[a])).collect();
                    let z: Vec<u32> = (0..3).map(|a| u32::from(models[m + a].z[at[a].0])).collect();
                    let both = |p: u32, q: u32| ((p * q) >> 11).max(31);
                    let unless = |p: u32, all: u32| ((p.saturating_sub(all) << 11) / (2048 - all)).clamp(31, 2017);
                    let all = both(both(z[0], z[1]), z[2]);
                    let mut set = [false; 3];
                    if all < 512 {
                        for a in 0..3 {
                            set[a] = rc.fixed(z[a])? == 1;
                        }
                    } else if rc.fixed(all)? == 1 {
                        set[0] = rc.fixed(unless(z[0], all))? == 1;
                        if set[0] {
                            set[1] = rc.fixed(z[1])? == 1;
                            set[2] = rc.fixed(z[2])? == 1;
                        } else {
                            set[1] = rc.fixed(unless(z[1], both(z[1], z[2])))? == 1;
                            set[2] = !set[1] || rc.fixed(z[2])? == 1;
                        }
                    }
                    let mut res = [0i64; 3];
                    for a in 0..3 {
                        let slot = &mut models[m + a].z[at[a].0];
                        *slot = if set[a] { *slot - (*slot >> 5) } else { *slot + ((2048 - *slot) >> 5) };
                    }
                    for a in 0..3 {
                        if set[a] {
                            res[a] = models[m + a].nonzero(rc, at[a])?;
                        }
                    }
                    let mut value = [0i64; 3];
                    for a in 0..3 {
                        prev[u][a] = res[a];
                        value[a] = fit_i32(p1[a] + motion[a] + res[a], "UN grid coordinate")?;
                    }
                    stored_grid[u][f] = Some(value);
                }
            }
            if rc.is_none() && !streams[1 + group].is_empty() {
                return bad("FRAM: UN group stream holds bytes but no value");
            }
        }
    }
    if next_first != f_count {
        return bad("FRAM blocks end before the last frame");
    }

    // §13: reconstruct every frame.
    let mut positions = vec![0f32; f_count * n * 3];
    for f in 0..f_count {
        let out = &mut positions[f * n * 3..(f + 1) * n * 3];
        for (rb, nodes) in rb_nodes.iter().enumerate() {
            let a = affine[live_crb_of_rb[f][rb]][f].unwrap();
            for &i in nodes {
                out[i * 3..i * 3 + 3].copy_from_slice(&a.apply(p[i]));
            }
        }
        for (u, un) in uns.iter().enumerate() {
            let x = if f >= un.rigid_end {
                if h.paper {
                    stored_f32[u][f].unwrap()
                } else {
                    grid_point(h.un_grid, stored_grid[u][f].unwrap())
                }
            } else {
                affine[path_crb(un, f)][f].unwrap().apply(p[un.node])
            };
            out[un.node * 3..un.node * 3 + 3].copy_from_slice(&x);
        }
    }
    Ok(Decoded { frames: f_count, nodes: n, positions, faces: triangles })
}
