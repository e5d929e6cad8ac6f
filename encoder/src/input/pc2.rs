//! `.pc2` point caches (Blender, 3ds Max) in: positions only; and the header writer for `.pc2` out.
//!
//! Layout, all little-endian: 12-byte signature `POINTCACHE2\0`, i32 version (1), i32 point
//! count, f32 start frame, f32 sample rate (the step between samples, in frames), i32 sample
//! count, then `samples × points` f32 xyz triples, sample-major.

use std::io::{BufReader, Read};
use std::path::Path;

use super::{InputError, InputErrorKind, Result};
use crate::scene::Scene;

/// Every `.pc2` file starts with these 12 bytes.
pub(crate) const SIGNATURE: &[u8; 12] = b"POINTCACHE2\0";
/// The only version in use.
pub(crate) const VERSION: i32 = 1;
/// Signature, version, points, start frame, sample rate, samples.
pub(crate) const HEADER_BYTES: usize = 32;
/// One xyz triple of f32.
const POINT_BYTES: u64 = 12;

/// The header of a cache of `samples` frames of `points` points, starting at frame 0 with one
/// frame per sample. `None` when a count does not fit the format's i32.
pub(crate) fn header(points: usize, samples: usize) -> Option<[u8; HEADER_BYTES]> {
    let (points, samples) = (i32::try_from(points).ok()?, i32::try_from(samples).ok()?);
    let mut out = [0u8; HEADER_BYTES];
    out[..12].copy_from_slice(SIGNATURE);
    out[12..16].copy_from_slice(&VERSION.to_le_bytes());
    out[16..20].copy_from_slice(&points.to_le_bytes());
    out[20..24].copy_from_slice(&0f32.to_le_bytes());
    out[24..28].copy_from_slice(&1f32.to_le_bytes());
    out[28..32].copy_from_slice(&samples.to_le_bytes());
    Some(out)
}

/// Reads the cache at `path` into `scene` (positions, frames, nodes). The start frame and
/// sample rate are not kept: a scene's frames are numbered from 0 at a fixed rate.
pub(super) fn read(path: &Path, scene: &mut Scene) -> Result<()> {
    let (mut reader, points, samples) = open_cache(path)?;
    let fail = |kind| InputError::new(path, kind);
    let data_len = (points * samples * POINT_BYTES) as usize;
    // Checked against the file size by `open_cache`, so this allocates no more than the file holds.
    let positions = super::read_f32s(&mut reader, data_len, f32::from_le_bytes).map_err(|e| fail(e.into()))?;
    (scene.frames, scene.nodes) = (samples as usize, points as usize);
    scene.positions = positions.into();
    Ok(())
}

/// Samples (frames) and points (nodes) of the cache at `path`, from its header alone (checked
/// against the file size, so the data is all there).
pub(super) fn shape(path: &Path) -> Result<(usize, usize)> {
    open_cache(path).map(|(_, points, samples)| (samples as usize, points as usize))
}

/// Opens the cache: a reader at its data, its points and samples, checked to fill the file.
fn open_cache(path: &Path) -> Result<(BufReader<std::fs::File>, u64, u64)> {
    let (file, file_len) = super::open(path)?;
    let fail = |kind| InputError::new(path, kind);
    let mut reader = BufReader::new(file);
    let mut head = [0u8; HEADER_BYTES];
    if file_len < HEADER_BYTES as u64 {
        let message = format!("{file_len} bytes, shorter than the {HEADER_BYTES}-byte header");
        return Err(fail(InputErrorKind::Truncated(message)));
    }
    reader.read_exact(&mut head).map_err(|e| fail(e.into()))?;
    if &head[..12] != SIGNATURE {
        return Err(fail(InputErrorKind::Malformed("not a .pc2 file (bad signature)".into())));
    }
    let i32_at = |o: usize| i32::from_le_bytes([head[o], head[o + 1], head[o + 2], head[o + 3]]);
    let (version, points, samples) = (i32_at(12), i32_at(16), i32_at(28));
    if version != VERSION {
        return Err(fail(InputErrorKind::Unsupported(format!(".pc2 version {version}"))));
    }
    let (Ok(points), Ok(samples)) = (u64::try_from(points), u64::try_from(samples)) else {
        let message = format!("negative count ({points} points, {samples} samples)");
        return Err(fail(InputErrorKind::Malformed(message)));
    };
    // Both counts are below 2^31, so this cannot overflow u128 (it can overflow u64).
    let data_len = u128::from(points) * u128::from(samples) * u128::from(POINT_BYTES);
    let available = u128::from(file_len - HEADER_BYTES as u64);
    if data_len > available {
        let message = format!("header declares {samples} samples of {points} points ({data_len} bytes), the file has {available}");
        return Err(fail(InputErrorKind::Truncated(message)));
    }
    if data_len < available {
        return Err(fail(InputErrorKind::TrailingBytes((available - data_len) as u64)));
    }
    Ok((reader, points, samples))
}

#[cfg(test)]
mod tests {
    use super::super::tests::{assert_err, temp_dir};
    use super::super::{load, InputOptions};
    use super::*;

    fn pc2(points: usize, samples: usize, data: &[f32]) -> Vec<u8> {
        let mut out = header(points, samples).unwrap().to_vec();
        out.extend(data.iter().flat_map(|x| x.to_le_bytes()));
        out
    }

    #[test]
    fn cache_loads_sample_major() {
        let dir = temp_dir("pc2-read");
        let path = dir.join("anim.pc2");
        let data: Vec<f32> = (0..3 * 2 * 3).map(|i| i as f32).collect();
        std::fs::write(&path, pc2(2, 3, &data)).unwrap();
        let scene = load(&path, &InputOptions::default()).unwrap();
        assert_eq!((scene.frames, scene.nodes), (3, 2));
        assert_eq!(scene.position(2, 1), [15.0, 16.0, 17.0]);
        assert_eq!(scene.faces, None);
    }

    #[test]
    fn topology_obj_gives_faces_and_colours() {
        let dir = temp_dir("pc2-topology");
        let path = dir.join("anim.pc2");
        std::fs::write(&path, pc2(3, 1, &[0.0; 9])).unwrap();
        let obj = dir.join("mesh.obj");
        std::fs::write(&obj, "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nf 1 2 3\n").unwrap();
        let opts = InputOptions { topology: Some(obj.clone()), ..Default::default() };
        let scene = load(&path, &opts).unwrap();
        assert_eq!(scene.faces, Some(vec![[0, 1, 2]]));
        assert_eq!(scene.colors, Some(vec![[255, 0, 0], [0, 255, 0], [0, 0, 255]]));
        std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nf 1 2 2\n").unwrap();
        assert_err(load(&path, &opts), &["mesh.obj", "has 2 vertices", "3 nodes"]);
    }

    #[test]
    fn declared_size_past_end_is_truncated_not_allocated() {
        let dir = temp_dir("pc2-truncated");
        let path = dir.join("a.pc2");
        std::fs::write(&path, pc2(i32::MAX as usize, i32::MAX as usize, &[0.0; 3])).unwrap();
        assert_err(
            load(&path, &InputOptions::default()),
            &["a.pc2", "truncated", "2147483647 samples"],
        );
        let full = pc2(2, 2, &[1.0; 12]);
        for len in 0..full.len() {
            std::fs::write(&path, &full[..len]).unwrap();
            assert!(load(&path, &InputOptions::default()).is_err(), "prefix of {len} bytes loaded");
        }
        std::fs::write(&path, [&full[..], &[0]].concat()).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["a.pc2", "1 trailing bytes"]);
    }

    #[test]
    fn bad_signature_version_and_counts_are_named() {
        let dir = temp_dir("pc2-header");
        let path = dir.join("a.pc2");
        let mut bytes = pc2(1, 1, &[0.0; 3]);
        bytes[0] = b'Q';
        std::fs::write(&path, &bytes).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["a.pc2", "bad signature"]);
        let mut bytes = pc2(1, 1, &[0.0; 3]);
        bytes[12] = 2;
        std::fs::write(&path, &bytes).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["a.pc2", "version 2"]);
        let mut bytes = pc2(1, 1, &[0.0; 3]);
        bytes[16..20].copy_from_slice(&(-5i32).to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["a.pc2", "negative count"]);
        std::fs::write(&path, pc2(0, 4, &[])).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["a.pc2", "no nodes"]);
        std::fs::write(&path, pc2(3, 1, &[0.0, f32::NAN, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
            .unwrap();
        assert_err(load(&path, &InputOptions::default()), &["a.pc2", "frame 0, node 0", "NaN"]);
    }
}
