//! Memory limits: every allocation the decoder makes on behalf of a file is charged here first.

use crate::error::{ErrorKind, Result};

/// What a decoder may spend on one file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Most bytes of decoded tables, transforms and stored positions held at once.
    pub max_memory_bytes: u64,
}

impl Default for Limits {
    /// 2 GiB: more than any scene that fits a phone, less than a 32-bit address space.
    fn default() -> Limits {
        Limits { max_memory_bytes: 2 << 30 }
    }
}

/// A running total against [`Limits::max_memory_bytes`].
#[derive(Clone, Debug)]
pub struct Budget {
    used: u64,
    limit: u64,
}

impl Budget {
    /// A budget of `limits.max_memory_bytes`.
    pub fn new(limits: &Limits) -> Budget {
        Budget { used: 0, limit: limits.max_memory_bytes }
    }

    /// Charges `bytes`, failing when the total would pass the limit.
    pub fn reserve(&mut self, bytes: u64) -> Result<()> {
        let needed = self.used.saturating_add(bytes);
        if needed > self.limit {
            return Err(ErrorKind::LimitExceeded { needed, limit: self.limit }.into());
        }
        self.used = needed;
        Ok(())
    }

    /// Returns `bytes` to the budget (a temporary buffer was dropped).
    pub fn release(&mut self, bytes: u64) {
        self.used = self.used.saturating_sub(bytes);
    }

    /// Charges `count` items of type `T`, overflow-safe.
    pub fn reserve_items<T>(&mut self, count: u64) -> Result<()> {
        self.reserve(count.saturating_mul(std::mem::size_of::<T>() as u64))
    }
}
