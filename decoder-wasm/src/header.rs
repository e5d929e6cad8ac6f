//! The `HEAD` section (SPEC §4): everything a reader must know before the tables.

use crate::bytes::Reader;
use crate::error::{Error, Result};
use crate::format::{flags, Profile, MAX_UNITS_BYTES};
use crate::transform::{PositionGrid, TransformGrid};

/// Largest frame count a file may declare (SPEC §4).
pub const MAX_FRAMES: u32 = 1 << 24;
/// Largest node count a file may declare (SPEC §4).
pub const MAX_NODES: u32 = 1 << 28;

/// The file header.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    /// Minor format version of the file.
    pub version_minor: u16,
    /// How the file was encoded.
    pub profile: Profile,
    /// Number of time steps.
    pub frames: u32,
    /// Number of nodes (vertices or particles).
    pub nodes: u32,
    /// The promised bound: every decoded position is within `eps` of the input, scene units.
    pub eps: f64,
    /// Playback rate, frames per second.
    pub frame_rate: f32,
    /// Name of the scene unit ("m" unless the input said otherwise).
    pub units: String,
    /// Bounding box of the input over all frames: min corner.
    pub bbox_min: [f32; 3],
    /// Bounding box of the input over all frames: max corner.
    pub bbox_max: [f32; 3],
    /// Grid of the reference positions (default profile).
    pub node_grid: PositionGrid,
    /// Grid of the stored unassigned-node positions (default profile).
    pub un_grid: PositionGrid,
    /// Grid of the CRB transforms (default profile).
    pub transform_grid: TransformGrid,
    /// Number of rigid bodies.
    pub rb_count: u32,
    /// Number of composite rigid bodies.
    pub crb_count: u32,
    /// Number of unassigned nodes.
    pub un_count: u32,
    /// The most frames a `FRAM` block holds (blocks may be shorter, SPEC §11).
    pub block_frames: u32,
    /// Bit set of [`flags`].
    pub flags: u8,
}

impl Header {
    /// Whether a `FACE` section follows.
    pub fn has_faces(&self) -> bool {
        self.flags & flags::HAS_FACES != 0
    }

    /// Whether a `COLR` section follows.
    pub fn has_colors(&self) -> bool {
        self.flags & flags::HAS_COLORS != 0
    }

    /// Raw size of the scene as float32 triples: `frames × nodes × 12`.
    pub fn raw_bytes(&self) -> u64 {
        u64::from(self.frames) * u64::from(self.nodes) * 12
    }

    /// Serialises the header body (the encoder's half of [`Header::parse`]).
    pub fn write(&self, out: &mut Vec<u8>) {
        out.push(self.profile as u8);
        out.push(self.flags);
        out.extend_from_slice(&self.frames.to_le_bytes());
        out.extend_from_slice(&self.nodes.to_le_bytes());
        out.extend_from_slice(&self.eps.to_le_bytes());
        out.extend_from_slice(&self.frame_rate.to_le_bytes());
        out.push(self.units.len() as u8);
        out.extend_from_slice(self.units.as_bytes());
        for v in self.bbox_min.iter().chain(&self.bbox_max) {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for grid in [&self.node_grid, &self.un_grid] {
            for v in grid.origin {
                out.extend_from_slice(&v.to_le_bytes());
            }
            out.extend_from_slice(&grid.step.to_le_bytes());
        }
        let t = &self.transform_grid;
        for v in [t.rotation_step, t.translation_step, t.pivot[0], t.pivot[1], t.pivot[2]] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for v in [self.rb_count, self.crb_count, self.un_count, self.block_frames] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }

    /// Parses and validates a `HEAD` body: each field as it is read (so the first bad field is
    /// the one named), then the grids and the counts, which only mean something together.
    pub fn parse(body: &[u8], version_minor: u16) -> Result<Header> {
        let mut r = Reader::new(body, "HEAD section");
        let (profile, flags) = read_profile_and_flags(&mut r)?;
        let (frames, nodes) = read_shape(&mut r)?;
        let (eps, frame_rate) = read_rates(&mut r)?;
        let units = read_units(&mut r)?;
        let (bbox_min, bbox_max) = read_bbox(&mut r)?;
        let node_grid = read_position_grid(&mut r)?;
        let un_grid = read_position_grid(&mut r)?;
        let transform_grid = TransformGrid { rotation_step: r.f64()?, translation_step: r.f64()?, pivot: [r.f64()?, r.f64()?, r.f64()?] };
        // Fields are read in the order written.
        let header = Header {
            version_minor,
            profile,
            frames,
            nodes,
            eps,
            frame_rate,
            units,
            bbox_min,
            bbox_max,
            node_grid,
            un_grid,
            transform_grid,
            rb_count: r.u32()?,
            crb_count: r.u32()?,
            un_count: r.u32()?,
            block_frames: r.u32()?,
            flags,
        };
        r.finish()?;
        header.check_grids()?;
        header.check_counts()?;
        Ok(header)
    }

    /// The quantisation grids of the default profile: positive finite steps, an identity the
    /// rotation grid can hold, finite origins and pivot.
    fn check_grids(&self) -> Result<()> {
        let (node_grid, un_grid, transform_grid) = (&self.node_grid, &self.un_grid, &self.transform_grid);
        let finite = |v: f64| v.is_finite();
        let steps_ok = |s: f64| s > 0.0 && s.is_finite();
        if self.profile == Profile::Default
            && !(steps_ok(node_grid.step)
                && steps_ok(un_grid.step)
                && steps_ok(transform_grid.rotation_step)
                && steps_ok(transform_grid.translation_step)
                && transform_grid.rotation_step <= 1.0)
        {
            return Err(Error::malformed("quantisation steps must be positive and finite (SPEC §4)"));
        }
        // The roots' frame-0 transform has w = round(1 / rotation step) (SPEC §11.2): it must be
        // a grid value like every other, not a float-to-int cast that saturates.
        if self.profile == Profile::Default && (1.0 / transform_grid.rotation_step).round() > f64::from(i32::MAX) {
            return Err(Error::malformed(format!(
                "rotation step {} is too small: the identity round(1 / step) does not fit 32 bits (SPEC §4)",
                transform_grid.rotation_step
            )));
        }
        if !node_grid.origin.iter().chain(&un_grid.origin).chain(&transform_grid.pivot).all(|&v| finite(v)) {
            return Err(Error::malformed("grid origin or pivot is not finite (SPEC §4)"));
        }
        Ok(())
    }

    /// The table sizes against the node count and each other, and the block length.
    fn check_counts(&self) -> Result<()> {
        let (nodes, rb_count, crb_count, un_count) = (self.nodes, self.rb_count, self.crb_count, self.un_count);
        if rb_count > nodes || un_count > nodes {
            return Err(Error::malformed(format!(
                "{rb_count} rigid bodies and {un_count} unassigned nodes for {nodes} nodes (SPEC §4)"
            )));
        }
        if (rb_count == 0) != (crb_count == 0) {
            return Err(Error::malformed("rigid bodies without composite rigid bodies or the reverse (SPEC §4)"));
        }
        if self.block_frames == 0 {
            return Err(Error::malformed("block of zero frames (SPEC §4)"));
        }
        Ok(())
    }
}

/// The profile byte and the flags byte, each a value the spec defines.
fn read_profile_and_flags(r: &mut Reader<'_>) -> Result<(Profile, u8)> {
    let profile_code = r.u8()?;
    let profile = Profile::from_code(profile_code)
        .ok_or_else(|| Error::malformed(format!("unknown profile {profile_code} (SPEC §4)")))?;
    let flags = r.u8()?;
    if flags & !(flags::HAS_FACES | flags::HAS_COLORS) != 0 {
        return Err(Error::malformed(format!("unknown header flags {flags:#04x} (SPEC §4)")));
    }
    Ok((profile, flags))
}

/// Frames and nodes, each within the format's limits.
fn read_shape(r: &mut Reader<'_>) -> Result<(u32, u32)> {
    let frames = r.u32()?;
    let nodes = r.u32()?;
    if frames == 0 || frames > MAX_FRAMES {
        return Err(Error::malformed(format!("frame count {frames} outside 1..={MAX_FRAMES} (SPEC §4)")));
    }
    if nodes == 0 || nodes > MAX_NODES {
        return Err(Error::malformed(format!("node count {nodes} outside 1..={MAX_NODES} (SPEC §4)")));
    }
    Ok((frames, nodes))
}

/// The error bound and the frame rate, both positive and finite.
fn read_rates(r: &mut Reader<'_>) -> Result<(f64, f32)> {
    let eps = r.f64()?;
    if !(eps > 0.0 && eps.is_finite()) {
        return Err(Error::malformed(format!("error bound {eps} is not a positive number (SPEC §4)")));
    }
    let frame_rate = r.f32()?;
    if !(frame_rate > 0.0 && frame_rate.is_finite()) {
        return Err(Error::malformed(format!("frame rate {frame_rate} is not positive (SPEC §4)")));
    }
    Ok((eps, frame_rate))
}

/// The unit name: a length byte, then at most [`MAX_UNITS_BYTES`] of UTF-8.
fn read_units(r: &mut Reader<'_>) -> Result<String> {
    let units_len = usize::from(r.u8()?);
    if units_len > MAX_UNITS_BYTES {
        return Err(Error::malformed(format!("unit name of {units_len} bytes, over {MAX_UNITS_BYTES} (SPEC §4)")));
    }
    Ok(std::str::from_utf8(r.bytes(units_len)?).map_err(|_| Error::malformed("unit name is not UTF-8 (SPEC §4)"))?.to_string())
}

/// The bounding box, min then max corner, every coordinate finite.
fn read_bbox(r: &mut Reader<'_>) -> Result<([f32; 3], [f32; 3])> {
    let mut bbox = [0f32; 6];
    for v in &mut bbox {
        *v = r.f32()?;
        if !v.is_finite() {
            return Err(Error::malformed("bounding box is not finite (SPEC §4)"));
        }
    }
    Ok(([bbox[0], bbox[1], bbox[2]], [bbox[3], bbox[4], bbox[5]]))
}

/// A position grid: origin, then step (checked with the others in `check_grids`).
fn read_position_grid(r: &mut Reader<'_>) -> Result<PositionGrid> {
    let origin = [r.f64()?, r.f64()?, r.f64()?];
    let step = r.f64()?;
    Ok(PositionGrid { origin, step })
}
