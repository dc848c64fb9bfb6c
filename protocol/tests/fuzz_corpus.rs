//! Every input of the `decode` fuzz target's corpus (`fuzz/corpus/decode/`, kept in the
//! repository: the seeds and what the fuzzer found), replayed through the target's own
//! check on stable, so an input that once failed stays fixed.

#[path = "../fuzz/checks.rs"]
mod checks;

#[test]
fn decode_corpus_replays_clean() {
    // The crate's directory as cargo gives it when the test runs (a test binary reused
    // from a build of the same tree at another path still finds the corpus); the
    // compile-time path when run by hand.
    let root = std::env::var("CARGO_MANIFEST_DIR")
        .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_string());
    let dir = format!("{root}/fuzz/corpus/decode");
    let dir = dir.as_str();
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{dir}: {e}")) {
        let p = e.unwrap().path();
        let data = std::fs::read(&p).unwrap();
        let r = std::panic::catch_unwind(|| checks::decode(&data));
        assert!(r.is_ok(), "{} fails the decode check", p.display());
        n += 1;
    }
    assert!(n >= 10, "only {n} corpus inputs in {dir}");
}
