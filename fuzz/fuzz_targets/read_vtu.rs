//! One XML VTK frame (`.vtu`): inline, base64 or raw appended arrays, compressed or not.
#![no_main]

#[global_allocator]
static BUDGET: crb_fuzz::Budgeted = crb_fuzz::Budgeted;

libfuzzer_sys::fuzz_target!(|data: &[u8]| crb_fuzz::read_as("frame.vtu", data, &[]));
