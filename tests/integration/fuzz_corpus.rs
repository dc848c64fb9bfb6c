//! Every input of the fuzz corpora of `fuzz/` (the config parser, `vgyro listen`'s UDP
//! datagram decoder, the CSV and MCAP importers; kept in the repository: the seeds and
//! what the fuzzer found, see `fuzz/README.md`), replayed through the targets' own checks (`fuzz/checks.rs`) on
//! stable, so an input that once failed stays fixed. The protocol decoder's corpus has the
//! same test in the protocol crate.

use crate::fuzz_checks as checks;

fn replay(target: &str, check: fn(&[u8]), min: usize) {
    let dir = format!("{}/fuzz/corpus/{target}", env!("CARGO_MANIFEST_DIR"));
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{dir}: {e}")) {
        let p = e.unwrap().path();
        let data = std::fs::read(&p).unwrap();
        let r = std::panic::catch_unwind(|| check(&data));
        assert!(r.is_ok(), "{} fails the {target} check", p.display());
        n += 1;
    }
    assert!(n >= min, "only {n} inputs in {dir}");
}

#[test]
fn config_corpus_replays_clean() {
    replay("config", checks::config, 8);
}

#[test]
fn udp_datagram_corpus_replays_clean() {
    replay("udp_datagram", checks::udp_datagram, 8);
}

#[test]
fn import_csv_corpus_replays_clean() {
    replay("import_csv", checks::import_csv, 4);
}

#[test]
fn import_mcap_corpus_replays_clean() {
    replay("import_mcap", checks::import_mcap, 2);
}
