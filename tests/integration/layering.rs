//! The tree's layering, checked on the source (`src/lib.rs` draws it): every `crate::`
//! path in the library's non-test code is resolved to the module file that defines it,
//! and
//!
//! - the module graph has no cycle (a cycle is printed module by module);
//! - `estimation/` (the pure core) imports nothing of the crate outside itself, and
//!   neither it nor the simulator's model (`sim/` except `sim/board.rs`) names an I/O,
//!   thread or clock API; the one exception is `estimation/allan/parallel.rs`, which runs
//!   independent Allan tasks on scoped threads (`std::thread::scope`, joined before it
//!   returns, results identical for any thread count);
//! - `plot/` imports nothing of the crate; `import/` only `estimation/` and itself;
//!   `config/key.rs` nothing (every section's module depends on it);
//! - the assembler `config` (`config/mod.rs`) is used only by `daemon::pipeline` and
//!   `eval/` (and the binary); every other module reaches only `config::key`. The
//!   assembler defines one serde struct, `RawConfig`: each section's raw struct lives
//!   with the module that uses it (`[fusion]` and `[attitude]` in
//!   `daemon::estimators::config`, since `estimation/` imports nothing outside itself);
//! - only the daemon's own modules and the binary use `daemon::pipeline` (it is the top).
//!
//! Test code (everything from a module's first column-0 `#[cfg(test)]` on) may reach
//! further, e.g. a unit test of the core drawing noise from `sim::rng`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let p = e.unwrap().path();
        if p.is_dir() {
            files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// `src/daemon/source/serial.rs` -> `daemon::source::serial`; `mod.rs` names its folder.
fn module_of(path: &Path) -> String {
    let rel = path.strip_prefix(src()).unwrap().with_extension("");
    let mut parts: Vec<String> = rel
        .iter()
        .map(|s| s.to_string_lossy().into_owned())
        .collect();
    if parts.last().is_some_and(|p| p == "mod") {
        parts.pop();
    }
    parts.join("::")
}

/// The non-test code of a file, without comment lines.
fn code(text: &str) -> String {
    let end = text.find("\n#[cfg(test)]").unwrap_or(text.len());
    text[..end]
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The `a::b::c` of every `crate::a::b::c` in `code`.
fn crate_paths(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        let tail = &rest[i + "crate::".len()..];
        let path: String = tail
            .chars()
            .take_while(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || *c == '_' || *c == ':')
            .collect();
        out.push(path.trim_end_matches(':').to_string());
        rest = tail;
    }
    out
}

struct Tree {
    /// Module -> its non-test code.
    code: BTreeMap<String, String>,
    /// Module -> the modules it uses (other than its own ancestors and descendants).
    uses: BTreeMap<String, BTreeSet<String>>,
}

fn tree() -> Tree {
    let mut paths = Vec::new();
    files(&src(), &mut paths);
    let mut code_of = BTreeMap::new();
    for p in paths {
        let m = module_of(&p);
        // The binary (main.rs, commands/) is above every layer.
        if m == "main" || m == "lib" || m.starts_with("commands") {
            continue;
        }
        let text = std::fs::read_to_string(&p).unwrap();
        code_of.insert(m, code(&text));
    }
    let resolve = |path: &str| -> Option<String> {
        let segs: Vec<&str> = path.split("::").collect();
        (1..=segs.len())
            .rev()
            .map(|k| segs[..k].join("::"))
            .find(|m| code_of.contains_key(m))
    };
    let mut uses = BTreeMap::new();
    for (m, c) in &code_of {
        let set: BTreeSet<String> = crate_paths(c)
            .iter()
            .filter_map(|p| resolve(p))
            .filter(|r| {
                r != m && !r.starts_with(&format!("{m}::")) && !m.starts_with(&format!("{r}::"))
            })
            .collect();
        uses.insert(m.clone(), set);
    }
    Tree {
        code: code_of,
        uses,
    }
}

fn in_layer(m: &str, layer: &str) -> bool {
    m == layer || m.starts_with(&format!("{layer}::"))
}

#[test]
fn the_module_graph_has_no_cycle() {
    let t = tree();
    // Depth-first search with colours; a grey module met again closes a cycle.
    fn visit<'a>(
        m: &'a str,
        uses: &'a BTreeMap<String, BTreeSet<String>>,
        colour: &mut BTreeMap<&'a str, u8>,
        stack: &mut Vec<&'a str>,
    ) -> Option<Vec<String>> {
        colour.insert(m, 1);
        stack.push(m);
        for u in uses.get(m).into_iter().flatten() {
            match colour.get(u.as_str()) {
                Some(1) => {
                    let from = stack.iter().position(|s| s == u).unwrap();
                    let mut cycle: Vec<String> =
                        stack[from..].iter().map(|s| s.to_string()).collect();
                    cycle.push(u.clone());
                    return Some(cycle);
                }
                Some(_) => {}
                None => {
                    if let Some(c) = visit(u, uses, colour, stack) {
                        return Some(c);
                    }
                }
            }
        }
        stack.pop();
        colour.insert(m, 2);
        None
    }
    let mut colour = BTreeMap::new();
    for m in t.uses.keys() {
        if !colour.contains_key(m.as_str()) {
            let mut stack = Vec::new();
            if let Some(c) = visit(m, &t.uses, &mut colour, &mut stack) {
                panic!("module cycle: {}", c.join(" -> "));
            }
        }
    }
    // The graph is not trivially empty: the daemon does use the core.
    assert!(t.uses["daemon::estimators"]
        .iter()
        .any(|u| in_layer(u, "estimation")));
}

#[test]
fn each_layer_imports_only_the_layers_below_it() {
    let t = tree();
    let mut bad = Vec::new();
    for (m, used) in &t.uses {
        for u in used {
            let allowed = if in_layer(m, "estimation") {
                in_layer(u, "estimation")
            } else if in_layer(m, "sim") {
                in_layer(u, "sim") || in_layer(u, "estimation")
            } else if in_layer(m, "plot") || m == "config::key" {
                false
            } else if in_layer(m, "import") {
                in_layer(u, "import") || in_layer(u, "estimation")
            } else {
                !in_layer(u, "daemon::pipeline") || in_layer(m, "daemon")
            };
            let assembler_ok = u != "config" || m == "daemon::pipeline" || in_layer(m, "eval");
            if !allowed || !assembler_ok {
                bad.push(format!("{m} uses {u}"));
            }
        }
    }
    assert!(bad.is_empty(), "layering broken:\n{}", bad.join("\n"));
}

#[test]
fn the_config_assembler_owns_no_section() {
    let t = tree();
    let derives = t.code["config"].matches("Deserialize)]").count()
        + t.code["config"].matches("Deserialize, ").count();
    assert_eq!(
        derives, 1,
        "config/mod.rs derives Deserialize {derives} times: only `RawConfig` belongs there, \
         each section's raw struct beside its user"
    );
    assert!(t.code["config"].contains("struct RawConfig"));
    // The sections moved out of it are where their users are.
    for (m, raw) in [
        ("daemon::run_config", "struct RunRaw"),
        ("daemon::ring", "struct RingRaw"),
        ("daemon::filter_thread", "struct FilterThreadRaw"),
        ("daemon::capture", "struct CaptureRaw"),
        ("daemon::estimators::config", "struct FusionRaw"),
        ("daemon::estimators::config", "struct AttitudeRaw"),
    ] {
        assert!(t.code[m].contains(raw), "{m} does not define `{raw}`");
        assert!(
            t.uses[m].contains("config::key"),
            "{m} owns a section but does not use config::key"
        );
    }
}

#[test]
fn the_core_and_the_simulator_model_do_no_io() {
    const IO: [&str; 12] = [
        "std::fs",
        "std::net",
        "std::thread",
        "std::process",
        "std::io::stdout",
        "std::time::Instant",
        "SystemTime",
        "tokio",
        "crossbeam",
        "rerun",
        "serialport",
        "tracing::",
    ];
    let t = tree();
    let mut bad = Vec::new();
    let mut checked = 0;
    for (m, c) in &t.code {
        if !(in_layer(m, "estimation") || (in_layer(m, "sim") && m != "sim::board")) {
            continue;
        }
        checked += 1;
        for api in IO {
            if m == "estimation::allan::parallel" && api == "std::thread" {
                assert!(c.contains("std::thread::scope"), "{m}: scoped threads only");
                continue;
            }
            if c.contains(api) {
                bad.push(format!("{m} names {api}"));
            }
        }
    }
    assert!(
        checked > 40,
        "only {checked} modules found under estimation/ and sim/"
    );
    assert!(
        bad.is_empty(),
        "I/O in the pure layers:\n{}",
        bad.join("\n")
    );
}
