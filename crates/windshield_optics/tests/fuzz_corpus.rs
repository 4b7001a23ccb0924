//! Replays the fuzz corpus (`fuzz/corpus/mask_file/`) through the fuzz
//! target's own check, so that every input the fuzzer kept, including the
//! ones that once found bugs, stays checked without nightly or libFuzzer.
#![cfg(feature = "io")]

#[path = "../../../fuzz/fuzz_targets/mask_file_check.rs"]
mod mask_file_check;

#[test]
fn every_corpus_input_is_handled_without_a_panic() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/mask_file");
    let mut inputs: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .flatten()
        .map(|e| e.path())
        .collect();
    inputs.sort();
    assert!(inputs.len() > 100, "the corpus has {} inputs", inputs.len());
    for path in &inputs {
        let data = std::fs::read(path).unwrap();
        let result = std::panic::catch_unwind(|| mask_file_check::check(&data));
        assert!(result.is_ok(), "{} made the check panic", path.display());
    }
}
