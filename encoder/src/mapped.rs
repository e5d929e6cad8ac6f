//! Float32 arrays read in place from a memory-mapped file, so that a scene as large as memory
//! is not copied into it. One of the few places the encoder uses `unsafe` (the workspace
//! lints list them).

#![allow(unsafe_code)]

use std::fs::File;
use std::ops::Range;

use memmap2::Mmap;

/// Little-endian float32 values of a file, mapped read-only.
pub struct MappedFloats {
    map: Mmap,
}

impl MappedFloats {
    /// Maps `len` floats at byte `offset` of `file`. `None` where they cannot be read in place
    /// (a big-endian machine, an offset off a 4-byte boundary, nothing to map, or a mapping
    /// the system refuses): the caller then reads the file instead.
    pub fn map(file: &File, offset: u64, len: usize) -> Option<MappedFloats> {
        if cfg!(target_endian = "big") || !offset.is_multiple_of(4) || len == 0 {
            return None;
        }
        let bytes = len.checked_mul(4)?;
        // SAFETY: the mapping is read-only and private to this process. What no mapping can
        // rule out is another process changing or truncating the file meanwhile: changed
        // values then fail verification (which reads the map again), and a truncation ends the
        // process with SIGBUS, as for any program that reads a file in place.
        let map = unsafe { memmap2::MmapOptions::new().offset(offset).len(bytes).map(file) }.ok()?;
        // The mapping starts `offset` into a page-aligned one, so a 4-byte-aligned offset
        // gives aligned floats; checked all the same.
        bytemuck::try_cast_slice::<u8, f32>(&map).ok()?;
        Some(MappedFloats { map })
    }

    /// The values.
    pub fn as_slice(&self) -> &[f32] {
        bytemuck::cast_slice(&self.map)
    }

    /// Tells the system that values `range` are not needed soon: their pages leave this
    /// process's resident memory and are read from the file again if touched.
    pub fn release(&self, range: Range<usize>) {
        let end = range.end.min(self.map.len() / 4);
        if range.start >= end {
            return;
        }
        #[cfg(unix)]
        // SAFETY: DONTNEED on a read-only file mapping only drops pages from this process;
        // touching them again reads the same bytes from the file.
        let _ = unsafe { self.map.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, range.start * 4, (end - range.start) * 4) };
    }
}
