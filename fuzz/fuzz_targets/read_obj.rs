//! One `.obj` frame (the frames a zip upload holds).
#![no_main]

#[global_allocator]
static BUDGET: crb_fuzz::Budgeted = crb_fuzz::Budgeted;

libfuzzer_sys::fuzz_target!(|data: &[u8]| crb_fuzz::read_as("frame.obj", data, &[]));
