//! A `.zip` of `.ply` / `.obj` frames, as uploaded to the service: entry names, the unpack budget, then every frame.
#![no_main]

#[global_allocator]
static BUDGET: crb_fuzz::Budgeted = crb_fuzz::Budgeted;

libfuzzer_sys::fuzz_target!(|data: &[u8]| crb_fuzz::read_as("frames.zip", data, &[]));
