//! A ParaView collection (`.pvd`) beside one valid frame, `frame.vtu`, that it may list.
#![no_main]

/// A frame the collection may list: one triangle.
const FRAME: &[u8] = include_bytes!("../corpus/read_vtu/triangle.vtu");

#[global_allocator]
static BUDGET: crb_fuzz::Budgeted = crb_fuzz::Budgeted;

libfuzzer_sys::fuzz_target!(|data: &[u8]| crb_fuzz::read_as("scene.pvd", data, &[("frame.vtu", FRAME)]));
