//! `.mdd` point caches (LightWave, Blender's MDD add-on) in: positions only; and the header
//! writer for `.mdd` out.
//!
//! Layout, all big-endian: i32 frame count, i32 point count, `frames` f32 times (seconds), then
//! `frames × points` f32 xyz triples, frame-major. There is no signature, so the extension is the
//! only thing that says a file is one; the counts are checked against the file size instead.

use std::io::{BufReader, Read};
use std::path::Path;

use super::{read_f32s, InputError, InputErrorKind, Result, DEFAULT_FRAME_RATE};
use crate::scene::Scene;

/// Frame count and point count.
const COUNTS_BYTES: usize = 8;
/// One f32 time per frame.
const TIME_BYTES: u64 = 4;
/// One xyz triple of f32.
const POINT_BYTES: u64 = 12;

/// The header of a cache of `frames` frames of `points` points: the counts, then frame `f` at
/// `f / DEFAULT_FRAME_RATE` seconds (a sink is not told the scene's rate; Blender's importer
/// reads the frame count, not the times). `None` when a count does not fit the format's i32.
pub(crate) fn header(points: usize, frames: usize) -> Option<Vec<u8>> {
    let (points_i32, frames_i32) = (i32::try_from(points).ok()?, i32::try_from(frames).ok()?);
    let mut out = Vec::with_capacity(COUNTS_BYTES + frames * TIME_BYTES as usize);
    out.extend_from_slice(&frames_i32.to_be_bytes());
    out.extend_from_slice(&points_i32.to_be_bytes());
    out.extend((0..frames).flat_map(|f| (f as f32 / DEFAULT_FRAME_RATE).to_be_bytes()));
    Some(out)
}

/// Reads the cache at `path` into `scene` (positions, frames, nodes). The times are skipped: a
/// scene's frames are numbered from 0 at a fixed rate (`InputOptions::frame_rate`).
pub(super) fn read(path: &Path, scene: &mut Scene) -> Result<()> {
    let (file, file_len) = super::open(path)?;
    let fail = |kind| InputError::new(path, kind);
    if file_len < COUNTS_BYTES as u64 {
        let message = format!("{file_len} bytes, shorter than the {COUNTS_BYTES}-byte header");
        return Err(fail(InputErrorKind::Truncated(message)));
    }
    let mut reader = BufReader::new(file);
    let mut head = [0u8; COUNTS_BYTES];
    reader.read_exact(&mut head).map_err(|e| fail(e.into()))?;
    let frames = i32::from_be_bytes([head[0], head[1], head[2], head[3]]);
    let points = i32::from_be_bytes([head[4], head[5], head[6], head[7]]);
    let (Ok(frames), Ok(points)) = (u64::try_from(frames), u64::try_from(points)) else {
        let message = format!("negative count ({frames} frames, {points} points)");
        return Err(fail(InputErrorKind::Malformed(message)));
    };
    // Both counts are below 2^31, so neither product overflows u128 (both can overflow u64).
    let times_len = u128::from(frames) * u128::from(TIME_BYTES);
    let data_len = u128::from(frames) * u128::from(points) * u128::from(POINT_BYTES);
    let available = u128::from(file_len - COUNTS_BYTES as u64);
    if times_len + data_len > available {
        let message = format!(
            "header declares {frames} frames of {points} points ({} bytes), the file has {available}",
            times_len + data_len
        );
        return Err(fail(InputErrorKind::Truncated(message)));
    }
    if times_len + data_len < available {
        return Err(fail(InputErrorKind::TrailingBytes((available - times_len - data_len) as u64)));
    }
    // Both lengths are checked against the file size above: they fit in memory's address space.
    reader.seek_relative(times_len as i64).map_err(|e| fail(e.into()))?;
    scene.positions = read_f32s(&mut reader, data_len as usize, f32::from_be_bytes).map_err(|e| fail(e.into()))?.into();
    (scene.frames, scene.nodes) = (frames as usize, points as usize);
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::super::tests::{assert_err, temp_dir};
    use super::super::{load, InputOptions};
    use super::*;

    /// An `.mdd` of `frames` frames of `points` points holding `data`, as the sink writes it.
    pub(crate) fn mdd(points: usize, frames: usize, data: &[f32]) -> Vec<u8> {
        let mut out = header(points, frames).unwrap();
        out.extend(data.iter().flat_map(|x| x.to_be_bytes()));
        out
    }

    #[test]
    fn cache_loads_frame_major_big_endian() {
        let dir = temp_dir("mdd-read");
        let path = dir.join("anim.mdd");
        let data: Vec<f32> = (0..3 * 2 * 3).map(|i| i as f32 - 4.5).collect();
        std::fs::write(&path, mdd(2, 3, &data)).unwrap();
        let scene = load(&path, &InputOptions::default()).unwrap();
        assert_eq!((scene.frames, scene.nodes), (3, 2));
        assert_eq!(scene.positions, data);
        assert_eq!(scene.position(2, 1), [10.5, 11.5, 12.5]);
        assert_eq!(scene.faces, None);
    }

    #[test]
    fn header_writes_counts_and_times_big_endian() {
        let head = header(5, 2).unwrap();
        assert_eq!(&head[..8], &[0, 0, 0, 2, 0, 0, 0, 5]);
        assert_eq!(&head[8..], [0f32.to_be_bytes(), (1.0 / DEFAULT_FRAME_RATE).to_be_bytes()].concat());
        assert_eq!(header(1 << 31, 1), None);
    }

    #[test]
    fn lying_counts_are_truncated_not_allocated() {
        let dir = temp_dir("mdd-truncated");
        let path = dir.join("a.mdd");
        let mut bytes = mdd(1, 1, &[0.0; 3]);
        bytes[..8].copy_from_slice(&[0x7f, 0xff, 0xff, 0xff, 0x7f, 0xff, 0xff, 0xff]);
        std::fs::write(&path, &bytes).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["a.mdd", "truncated", "2147483647 frames"]);
        // A frame count that fits the file only if the points are left out.
        let mut bytes = mdd(1, 1, &[0.0; 3]);
        bytes[3] = 4;
        std::fs::write(&path, &bytes).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["a.mdd", "truncated", "4 frames of 1 points"]);
    }

    #[test]
    fn every_prefix_and_a_trailing_byte_are_errors() {
        let dir = temp_dir("mdd-prefix");
        let path = dir.join("a.mdd");
        let full = mdd(2, 2, &[1.0; 12]);
        for len in 0..full.len() {
            std::fs::write(&path, &full[..len]).unwrap();
            assert!(load(&path, &InputOptions::default()).is_err(), "prefix of {len} bytes loaded");
        }
        std::fs::write(&path, [&full[..], &[0]].concat()).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["a.mdd", "1 trailing bytes"]);
    }

    #[test]
    fn negative_counts_empty_caches_and_nan_are_named() {
        let dir = temp_dir("mdd-header");
        let path = dir.join("a.mdd");
        let mut bytes = mdd(1, 1, &[0.0; 3]);
        bytes[4..8].copy_from_slice(&(-5i32).to_be_bytes());
        std::fs::write(&path, &bytes).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["a.mdd", "negative count", "-5 points"]);
        std::fs::write(&path, mdd(0, 4, &[])).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["a.mdd", "no nodes"]);
        std::fs::write(&path, mdd(4, 0, &[])).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["a.mdd", "no frames"]);
        let mut data = [0.0; 9];
        data[7] = f32::INFINITY;
        std::fs::write(&path, mdd(1, 3, &data)).unwrap();
        assert_err(load(&path, &InputOptions::default()), &["a.mdd", "frame 2, node 0", "inf"]);
    }
}
