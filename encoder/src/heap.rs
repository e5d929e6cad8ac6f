//! Freed heap memory handed back to the system between stages.
//!
//! glibc's allocator keeps freed memory for reuse and returns only what lies at the top of
//! its heaps. The body stages free tens of thousands of small motions (most bodies are
//! dissolved or merged), scattered over the heaps where the next stages' large buffers, which
//! are mapped afresh, cannot reuse them: on a 527k-node deforming scene that held a third of
//! the input's size again until the end of the encode. `malloc_trim` releases the free pages
//! wherever they lie. Other allocators are left to themselves.
#![allow(unsafe_code)]

/// Returns the free pages of every heap to the system (glibc only; a no-op elsewhere).
pub fn release_free_pages() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only gives back pages that hold no live allocation; it is
    // thread-safe and may be called at any time.
    unsafe {
        libc::malloc_trim(0);
    }
}
