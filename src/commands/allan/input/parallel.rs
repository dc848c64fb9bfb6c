//! The parallel reader of a plain one-column f64le file (the common case of a long
//! recording): see [`read_f64le_parallel`]. Values are decoded exactly as by the
//! sequential reader (`f64::from_le_bytes`, then `* scale`), so the data are identical.

use std::fs::File;
use std::path::Path;

use super::{io_err, ColumnSpec, InputError};

/// Files below this size are read by the sequential reader.
const PARALLEL_MIN_BYTES: u64 = 8 << 20;

/// Fast path for a plain one-column f64le file of `len` bytes: `spec.threads` threads
/// each read (positioned reads, about 1 MiB at a time) and decode their own contiguous
/// part of the file straight into their part of the output, so the copies and the first
/// touches of the 80 MB of a 10^7-sample file are shared out. `None` (nothing decided)
/// when the file is small, not a whole number of values, changes size while read, or has
/// a non-finite value: the sequential reader then handles it (and its warnings).
pub(super) fn read_f64le_parallel(
    path: &Path,
    len: u64,
    spec: &ColumnSpec,
) -> Result<Option<Vec<f64>>, InputError> {
    use std::os::unix::fs::FileExt;
    if spec.threads <= 1 || len < PARALLEL_MIN_BYTES || !len.is_multiple_of(8) {
        return Ok(None);
    }
    let Ok(rows) = usize::try_from(len / 8) else {
        return Ok(None);
    };
    let file = File::open(path).map_err(io_err(path))?;
    let mut out = vec![0.0f64; rows];
    let part = rows.div_ceil(spec.threads);
    let scale = spec.scale;
    let results: Vec<std::io::Result<bool>> = std::thread::scope(|s| {
        let handles: Vec<_> = out
            .chunks_mut(part)
            .enumerate()
            .map(|(i, dst)| {
                let file = &file;
                s.spawn(move || -> std::io::Result<bool> {
                    let mut buf = vec![0u8; 1 << 20];
                    let mut offset = (i * part * 8) as u64;
                    for block in dst.chunks_mut(buf.len() / 8) {
                        let bytes = &mut buf[..block.len() * 8];
                        file.read_exact_at(bytes, offset)?;
                        offset += bytes.len() as u64;
                        let mut finite = true;
                        for (o, b) in block.iter_mut().zip(bytes.chunks_exact(8)) {
                            let v = b
                                .first_chunk::<8>()
                                .map_or(f64::NAN, |a| f64::from_le_bytes(*a));
                            finite &= v.is_finite();
                            *o = v * scale;
                        }
                        if !finite {
                            return Ok(false);
                        }
                    }
                    Ok(true)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    });
    for r in results {
        match r {
            Ok(true) => {}
            Ok(false) => return Ok(None),
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(None),
            Err(e) => return Err(io_err(path)(e)),
        }
    }
    // A file that grew while read is left to the sequential reader too.
    if file.metadata().map(|m| m.len()).ok() != Some(len) {
        return Ok(None);
    }
    Ok(Some(out))
}
