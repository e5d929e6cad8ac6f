//! `.npy` positions (float32 or float64 `[frames, nodes, 3]`), as uploaded to the service.
#![no_main]

#[global_allocator]
static BUDGET: crb_fuzz::Budgeted = crb_fuzz::Budgeted;

libfuzzer_sys::fuzz_target!(|data: &[u8]| crb_fuzz::read_as("scene.npy", data, &[]));
