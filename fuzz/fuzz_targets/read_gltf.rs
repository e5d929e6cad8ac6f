//! A JSON glTF (`.gltf`) with its buffers in data URIs.
#![no_main]

#[global_allocator]
static BUDGET: crb_fuzz::Budgeted = crb_fuzz::Budgeted;

libfuzzer_sys::fuzz_target!(|data: &[u8]| crb_fuzz::read_as("scene.gltf", data, &[]));
