//! One legacy VTK frame (`.vtk`, ascii or binary, versions up to 5.1).
#![no_main]

#[global_allocator]
static BUDGET: crb_fuzz::Budgeted = crb_fuzz::Budgeted;

libfuzzer_sys::fuzz_target!(|data: &[u8]| crb_fuzz::read_as("frame.vtk", data, &[]));
