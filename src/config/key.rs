//! What every configuration section shares: the error a section's validation returns
//! ([`KeyError`]: the full dotted key and why) and the lookup that turns a key into the
//! line of the file where it is set. A leaf: it imports nothing of the crate, so each
//! module can own its section (raw serde struct, validated type, `validate`) without
//! depending on the assembler in [`crate::config`].

/// A key that failed validation: its full dotted path (`serial[1].baud`,
/// `udp.destinations[0]`) and why, with the value as the user wrote it.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("key `{key}`: {message}")]
pub struct KeyError {
    pub key: String,
    pub message: String,
}

impl KeyError {
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        KeyError {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// 1-based line of byte offset `pos` in `text`.
pub fn line_of(text: &str, pos: usize) -> usize {
    text.as_bytes()[..pos.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// 1-based line where a dotted key path (`serial[1].baud`, `board.gyro[0].mounting`,
/// `simulator.motion.kind`) is set; falls back to the line of its table header, then 0.
///
/// A line-based scan of TOML: it tracks `[table]` and `[[array]]` headers (counting
/// array entries) and matches `key =` lines inside the current table. Inline tables and
/// dotted keys on one line are matched by their first key only.
pub fn locate_key(text: &str, path: &str) -> usize {
    // Split "a.b[1].c" into the table part and the leaf key.
    let norm: Vec<(String, Option<usize>)> = path
        .split('.')
        .map(|seg| match seg.find('[') {
            Some(p) => (
                seg[..p].to_string(),
                seg[p + 1..].trim_end_matches(']').parse().ok(),
            ),
            None => (seg.to_string(), None),
        })
        .collect();
    let Some(((leaf, _), tables)) = norm.split_last() else {
        return 0;
    };
    let table_name: Vec<&str> = tables.iter().map(|(s, _)| s.as_str()).collect();
    let want_index: Vec<Option<usize>> = tables.iter().map(|(_, i)| *i).collect();
    let mut counters: std::collections::HashMap<String, usize> = Default::default();
    let mut current: Vec<String> = Vec::new();
    let mut current_idx: Vec<Option<usize>> = Vec::new();
    let mut header_line = 0;
    for (ln, line) in text.lines().enumerate() {
        let t = line.trim();
        if let Some(h) = t.strip_prefix("[[").and_then(|r| r.split("]]").next()) {
            let name = h.trim().to_string();
            let c = counters.entry(name.clone()).or_insert(0);
            let idx = *c;
            *c += 1;
            current = name.split('.').map(|s| s.trim().to_string()).collect();
            current_idx = vec![None; current.len()];
            if let Some(last) = current_idx.last_mut() {
                *last = Some(idx);
            }
        } else if let Some(h) = t.strip_prefix('[').and_then(|r| r.split(']').next()) {
            current = h.split('.').map(|s| s.trim().to_string()).collect();
            current_idx = vec![None; current.len()];
        } else {
            let in_table = current.len() == table_name.len()
                && current.iter().zip(&table_name).all(|(a, b)| a == b)
                && current_idx
                    .iter()
                    .zip(&want_index)
                    .all(|(have, want)| want.is_none() || have == want);
            if in_table {
                if let Some((k, _)) = t.split_once('=') {
                    if k.trim().trim_matches('"') == leaf.as_str() {
                        return ln + 1;
                    }
                }
            }
            continue;
        }
        let header_match = current.len() == table_name.len()
            && current.iter().zip(&table_name).all(|(a, b)| a == b)
            && current_idx
                .iter()
                .zip(&want_index)
                .all(|(have, want)| want.is_none() || have == want);
        if header_match && header_line == 0 {
            header_line = ln + 1;
        }
        // A leaf that is itself a table header ("board.gyro" pointing at [[board.gyro]]).
        let mut full: Vec<&str> = table_name.clone();
        full.push(leaf);
        if current.iter().map(String::as_str).eq(full.iter().copied()) && header_line == 0 {
            header_line = ln + 1;
        }
    }
    header_line
}
