//! Joining the shards of a sweep (`ibps merge`).
//!
//! Every input must carry the same header apart from `shard`; rows are deduplicated by (setting,
//! run, interaction), runs that are not complete in any input are dropped (a resumed shard redoes
//! them), and the output is canonical with `shard` removed: merging the shards of a sweep gives
//! the file the unsharded sweep writes, byte for byte (with `--no-timing`; otherwise the wall
//! times differ, as they do between any two runs of one sweep).

use std::path::{Path, PathBuf};

use anyhow::{Result, bail, ensure};

use crate::records::{ResultsFile, canonical, canonical_failures, complete_runs, write_atomically};

/// What a merge did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MergeSummary {
    /// Complete runs written.
    pub runs: usize,
    /// Runs the header promises that no input completes.
    pub missing: usize,
    /// Rows dropped because their run was incomplete.
    pub dropped_rows: usize,
}

/// Merges `inputs` into `out`.
///
/// # Errors
/// No inputs; unreadable inputs; headers that disagree (naming the first file that differs).
pub fn merge(inputs: &[PathBuf], out: &Path) -> Result<MergeSummary> {
    ensure!(!inputs.is_empty(), "nothing to merge");
    let mut header = None;
    let mut header_line = String::new();
    let mut lines = Vec::new();
    let mut failures = Vec::new();
    for p in inputs {
        let f = ResultsFile::read(p)?;
        let mut h = f.header.clone();
        h.shard = None;
        let line = h.to_line()?;
        match &header {
            None => {
                header = Some(h);
                header_line = line;
            }
            Some(_) if line != header_line => bail!(
                "{}: its header differs from {}'s: these are not shards of one sweep",
                p.display(),
                inputs[0].display()
            ),
            Some(_) => {}
        }
        lines.extend(f.lines);
        failures.extend(f.failures);
    }
    let header = header.expect("at least one input");
    let lines = canonical(lines);
    let complete = complete_runs(&lines, header.interactions);
    let n = lines.len();
    let kept: Vec<_> = lines
        .into_iter()
        .filter(|l| complete.contains(&(l.key.0, l.key.1)))
        .collect();
    let failures = canonical_failures(failures);
    write_atomically(
        out,
        &header,
        kept.iter()
            .map(|l| l.text.as_str())
            .chain(failures.iter().map(|f| f.text.as_str())),
    )?;
    Ok(MergeSummary {
        runs: complete.len(),
        missing: (header.settings.len() * header.runs)
            .saturating_sub(complete.len() + failures.len()),
        dropped_rows: n - kept.len(),
    })
}
