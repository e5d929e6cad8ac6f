//! Format constants shared by the encoder and the decoder, named after `format-spec/SPEC.md`.
//!
//! Everything a writer and a reader must agree on byte for byte lives here, so that the two
//! sides cannot drift apart.

/// File signature (SPEC §2): `\x89 C R B \r \n \x1a \n`, the PNG trick for catching text-mode
/// transfers and truncated downloads early.
pub const SIGNATURE: [u8; 8] = [0x89, b'C', b'R', b'B', 0x0D, 0x0A, 0x1A, 0x0A];
/// Major version this decoder reads (SPEC §2). A different major is refused.
pub const VERSION_MAJOR: u16 = 8;
/// Minor version this crate writes. Readers accept any minor of their major.
pub const VERSION_MINOR: u16 = 0;

/// Bytes before the first section: signature + major + minor.
pub const PREAMBLE_BYTES: usize = 8 + 2 + 2;
/// Bytes of framing around each section payload: length, type, CRC-32.
pub const SECTION_OVERHEAD_BYTES: usize = 4 + 4 + 4;

/// Section types (SPEC §3). A type whose first letter is lower case is ancillary: a reader
/// that does not know it skips it. Upper case is critical: an unknown one is an error.
pub mod tag {
    /// Header: counts, ε, bounding box, quantisation steps (SPEC §4).
    pub const HEAD: [u8; 4] = *b"HEAD";
    /// Reference (frame-0) node positions (SPEC §5).
    pub const NODE: [u8; 4] = *b"NODE";
    /// Per-node colours, RGB8 (SPEC §6).
    pub const COLR: [u8; 4] = *b"COLR";
    /// Triangle connectivity (SPEC §7).
    pub const FACE: [u8; 4] = *b"FACE";
    /// Rigid bodies and their nodes (SPEC §8).
    pub const RBOD: [u8; 4] = *b"RBOD";
    /// Composite rigid body tree (SPEC §9).
    pub const CRBT: [u8; 4] = *b"CRBT";
    /// Unassigned nodes: CRB path, rigid end frame, predictor (SPEC §10).
    pub const UNOD: [u8; 4] = *b"UNOD";
    /// One block of frames: CRB transforms and UN positions (SPEC §11).
    pub const FRAM: [u8; 4] = *b"FRAM";
    /// End of file (SPEC §3).
    pub const END: [u8; 4] = *b"END_";
}

/// How a section body is stored (SPEC §3.1).
pub mod codec {
    /// Body stored as is.
    pub const STORED: u8 = 0;
    /// Body compressed with raw deflate (RFC 1951).
    pub const DEFLATE: u8 = 1;
}

/// Deflate cannot expand data by more than about 1032:1; a section whose declared body is
/// larger than this many times its compressed size is hostile (SPEC §3.1).
pub const DEFLATE_MAX_RATIO: u64 = 1032;

/// Most triangles a file may have per node (SPEC §7): copies make triangles cheap in bytes, so
/// the count is bounded by the nodes, which the `NODE` section pays for.
pub const MAX_FACES_PER_NODE: u64 = 8;

/// Encoding profile (SPEC §4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Profile {
    /// Quantised, predicted and range coded: the product's default.
    Default = 0,
    /// What Ma et al. 2014 store: raw float transforms, raw float UN and initial positions.
    Paper = 1,
}

impl Profile {
    /// The profile with this header code, if any.
    pub fn from_code(code: u8) -> Option<Profile> {
        match code {
            0 => Some(Profile::Default),
            1 => Some(Profile::Paper),
            _ => None,
        }
    }

    /// Lower-case name, as used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Profile::Default => "default",
            Profile::Paper => "paper",
        }
    }
}

/// Header flag bits (SPEC §4).
pub mod flags {
    /// The file has a `FACE` section.
    pub const HAS_FACES: u8 = 1 << 0;
    /// The file has a `COLR` section.
    pub const HAS_COLORS: u8 = 1 << 1;
}

/// How an unassigned node's stored positions are predicted (SPEC §10.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Predictor {
    /// Raw little-endian f32 triples (paper profile only).
    RawFloat = 0,
    /// Previous position.
    Order1 = 1,
    /// Linear extrapolation from the two previous positions.
    Order2 = 2,
    /// Previous position plus the reference node's displacement at this frame.
    NeighborVelocity = 3,
}

impl Predictor {
    /// The `UNOD` symbol of a default-profile predictor (SPEC §10): 0 for order 1, 1 for
    /// order 2, `2 + distance` for the neighbour velocity whose reference is `distance + 1`
    /// UNs back in coding order.
    pub fn symbol(self, distance: u32) -> i64 {
        match self {
            Predictor::RawFloat | Predictor::Order1 => 0,
            Predictor::Order2 => 1,
            Predictor::NeighborVelocity => 2 + i64::from(distance),
        }
    }

    /// The inverse of [`Predictor::symbol`]: the predictor and the reference distance (0 for
    /// the predictors without a reference), or `None` for a negative symbol.
    pub fn from_symbol(symbol: i64) -> Option<(Predictor, u64)> {
        match symbol {
            0 => Some((Predictor::Order1, 0)),
            1 => Some((Predictor::Order2, 0)),
            s => u64::try_from(s).ok().map(|s| (Predictor::NeighborVelocity, s - 2)),
        }
    }

    /// Whether this predictor names a reference node.
    pub fn has_reference(self) -> bool {
        self == Predictor::NeighborVelocity
    }

    /// The position model (SPEC §11) that codes `axis` (x, y, z = 0, 1, 2) of a UN with this
    /// predictor: `3 × (code − 1) + axis`, below [`POSITION_MODELS`]. `None` for
    /// [`Predictor::RawFloat`], whose positions are not range coded.
    pub fn position_model(self, axis: usize) -> Option<usize> {
        (self as usize).checked_sub(1).map(|k| 3 * k + axis)
    }
}

/// Position models per frame block (SPEC §11): three axes for each range-coded predictor.
pub const POSITION_MODELS: usize = 3 * 3;

/// Most UN groups a file may have (SPEC §10): each group's positions are one range-coded
/// stream per frame block, decoded independently of the others (in parallel where there are
/// threads).
pub const MAX_UN_GROUPS: u32 = 64;

/// The UNs (coding-order indices) of group `g` of `groups` over `uns` UNs (SPEC §10):
/// `⌊g U / S⌋ .. ⌊(g + 1) U / S⌋`.
pub fn un_group_range(uns: usize, groups: u32, g: u32) -> std::ops::Range<usize> {
    let at = |g: u32| (uns as u64 * u64::from(g) / u64::from(groups.max(1))) as usize;
    at(g)..at(g + 1)
}

/// The group of UN `u` (a coding-order index below `uns`) among `groups` groups (SPEC §10):
/// the last whose [`un_group_range`] starts at or before it.
pub fn un_group_of(uns: usize, groups: u32, u: usize) -> u32 {
    ((u as u64 + 1) * u64::from(groups.max(1))).saturating_sub(1).checked_div(uns as u64).unwrap_or(0) as u32
}

/// Longest unit string in the header, in bytes (SPEC §4).
pub const MAX_UNITS_BYTES: usize = 32;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn predictor_symbols_round_trip() {
        for (predictor, distance) in [(Predictor::Order1, 0), (Predictor::Order2, 0), (Predictor::NeighborVelocity, 0), (Predictor::NeighborVelocity, 15), (Predictor::NeighborVelocity, u32::MAX)] {
            assert_eq!(Predictor::from_symbol(predictor.symbol(distance)), Some((predictor, u64::from(distance))));
        }
        assert_eq!(Predictor::from_symbol(-1), None);
        assert_eq!(Predictor::from_symbol(i64::MIN), None);
    }

    #[test]
    fn un_groups_partition_the_uns() {
        for (uns, groups) in [(1, 1), (10, 3), (7, 7), (1000, 64), (5, 1), (100_003, 8)] {
            let mut next = 0;
            for g in 0..groups {
                let r = un_group_range(uns, groups, g);
                assert_eq!(r.start, next, "{uns} UNs in {groups}: group {g} starts where the one before ends");
                assert!(!r.is_empty(), "{uns} UNs in {groups}: group {g} is empty");
                for u in r.clone() {
                    assert_eq!(un_group_of(uns, groups, u), g, "{uns} UNs in {groups}: UN {u}");
                }
                next = r.end;
            }
            assert_eq!(next, uns);
        }
    }
}
