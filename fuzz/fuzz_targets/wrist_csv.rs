//! Fuzz target `wrist_csv`: runs `leap_fuzz_checks::dataset::wrist_csv` (the property is documented there)
//! on every input, with the allocation-bounding allocator installed.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[global_allocator]
static ALLOC: leap_fuzz_checks::alloc::PeakAlloc = leap_fuzz_checks::alloc::PeakAlloc;

fuzz_target!(|data: &[u8]| leap_fuzz_checks::dataset::wrist_csv(data));
