//! Fuzzes what a user can hand the command line as a file: `.npy` and
//! `.png` masks (then validated and, when small, propagated) and spectrum
//! CSV tables. The first byte picks the format. Any panic is a bug: bad
//! input must come back as an error value.
//!
//! Run (bounded): `RUSTC_BOOTSTRAP=1 cargo fuzz run mask_file --sanitizer none -- -max_total_time=60`
//! from the repository root; the corpus is `fuzz/corpus/mask_file/`.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "mask_file_check.rs"]
mod mask_file_check;

fuzz_target!(|data: &[u8]| mask_file_check::check(data));
