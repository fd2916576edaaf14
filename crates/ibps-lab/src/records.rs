//! Results files (docs/algorithm.md §9): JSON Lines, one header line `{"header": {...}}` that
//! records every parameter, then one [`Row`] per run and interaction.
//!
//! `ibps run` and `ibps sweep` write this one format. A file is *canonical* when its rows are in
//! the order (setting index in the header, run, interaction); a finished sweep and `ibps merge`
//! both leave canonical files, so a sharded sweep merged equals the unsharded one byte for byte.
//!
//! A run that stops with an error (for example a noiseless agent facing contradictory answers) is
//! recorded by one [`Failure`] line `{"failed": {...}}` in place of its rows, so a results file is
//! the whole truth of its sweep; it counts as done when the sweep resumes (its seed would fail
//! again).
//!
//! Reading is forgiving in exactly one place: a last line without its newline (a writer killed
//! mid-line) is never taken for data; [`ResultsFile::read`] reports it so the caller can cut it
//! away. Every other malformed line is an error naming the file and the line.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::io::Write;
use std::path::Path;
use std::str::FromStr;

use anyhow::{Context, Result, bail, ensure};
use ibps::mdp::Layout;
use ibps::{InteractionRecord, TeacherSpec, ValidSettings};
use serde::{Deserialize, Serialize};

use crate::config::{PosteriorRecording, RecordOptions};
use crate::world::EnvSpec;

/// The `format` of every results file this crate writes.
pub const FORMAT: &str = "ibps-results/1";

/// One setting of a sweep, as recorded in the header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SettingHeader {
    /// The setting's unique label (rows refer to it).
    pub label: String,
    /// The environment, as configured.
    pub environment: EnvSpec,
    /// A human-readable name of the environment.
    pub environment_name: String,
    /// The simulated teacher.
    pub teacher: TeacherSpec,
    /// Every learner setting, the strategy included.
    pub learner: ValidSettings,
    /// New demonstrations shown at once for a choice (docs/algorithm.md §11); left out when 1,
    /// pairwise verdicts, and read as 1 when absent.
    #[serde(
        default = "crate::config::one",
        skip_serializing_if = "crate::config::is_one"
    )]
    pub choose: usize,
    /// The teacher's true utility `w*`, unit-normalised.
    pub true_utility: Vec<f64>,
    /// The true utility of a uniformly random behaviour, where it is known (for a pool, the
    /// mean of `<w*, u_c>` over its candidates; for a tabular world, when `[record]` asks for
    /// `random_baseline`, the uniformly random stochastic policy's `<w*, u_bar>`): with
    /// `optimal_true_utility` it normalises a curve, `(u - random) / (optimal - random)`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random_true_utility: Option<f64>,
    /// How to draw the states, when the environment has a layout.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layout: Option<Layout>,
    /// The model's state names, when it has them (features are one per state).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_names: Option<Vec<String>>,
    /// Why this setting may learn little ([`ibps::dimension_warning`]: `D` large for the
    /// number of particles), when it may.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warning: Option<String>,
}

/// The first line of a results file: everything needed to reproduce any row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Always [`FORMAT`].
    pub format: String,
    /// The command that wrote the file (`run` or `sweep`; merged files keep `sweep`).
    pub command: String,
    /// The version of the ibps crates that wrote it.
    pub ibps_version: String,
    /// The master seed; run `r` uses `derive(seed, [RUN, r])` for every setting.
    pub seed: u64,
    /// Runs per setting.
    pub runs: usize,
    /// Interactions per run.
    pub interactions: usize,
    /// Whether `select_ms` / `update_ms` hold wall times (false: zeroed, `--no-timing`).
    pub timing: bool,
    /// Which runs carry `posterior_mean`.
    pub posterior: PosteriorRecording,
    /// The optional metrics the sweep asked for (left out when none is).
    #[serde(default, skip_serializing_if = "RecordOptions::is_default")]
    pub record: RecordOptions,
    /// The shard this file holds, `None` for a whole sweep.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
    /// The settings, in canonical order.
    pub settings: Vec<SettingHeader>,
}

impl Header {
    /// The index of the setting labelled `label`.
    pub fn setting_index(&self, label: &str) -> Option<usize> {
        self.settings.iter().position(|s| s.label == label)
    }

    /// The header line, newline included.
    ///
    /// # Errors
    /// Serialisation errors (none expected for finite parameters).
    pub fn to_line(&self) -> Result<String> {
        #[derive(Serialize)]
        struct Line<'a> {
            header: &'a Header,
        }
        Ok(serde_json::to_string(&Line { header: self })? + "\n")
    }
}

/// `I/N`: the `I`-th of `N` shards (1-based), holding the jobs `k` with `k % N == I - 1`, jobs
/// numbered `setting * runs + run`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 1-based shard index.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// Whether job `k` belongs to this shard.
    pub fn holds(&self, k: usize) -> bool {
        k % self.count == self.index - 1
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let bad = || format!("`{s}` is not a shard I/N with 1 <= I <= N");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if index == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

/// One row: interaction `record.interaction` of run `run` of setting `setting`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// The setting's label.
    pub setting: String,
    /// The run (0-based).
    pub run: usize,
    /// The run's seed.
    pub seed: u64,
    /// The core's metrics.
    #[serde(flatten)]
    pub record: InteractionRecord,
    /// The posterior mean utility after this interaction (when recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub posterior_mean: Option<Vec<f64>>,
    /// Goal visits of the current answer (environments with a goal-visits metric).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_visits: Option<f64>,
    /// The cosine between the posterior mean and the teacher's `w*` after this interaction
    /// (when the sweep's `[record]` asks for it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alignment: Option<f64>,
}

impl Row {
    /// The row as one line, newline included.
    ///
    /// # Errors
    /// Serialisation errors (non-finite numbers).
    pub fn to_line(&self) -> Result<String> {
        Ok(serde_json::to_string(self)? + "\n")
    }
}

/// Where a row sorts in a canonical file: (setting index, run, interaction).
pub type Key = (usize, usize, usize);

/// One data line of a results file, kept verbatim next to its parsed form.
#[derive(Debug, Clone)]
pub struct Line {
    /// The canonical position.
    pub key: Key,
    /// The exact text, newline included.
    pub text: String,
    /// The parsed row.
    pub row: Row,
}

/// A results file as read.
#[derive(Debug, Clone)]
pub struct ResultsFile {
    /// The header.
    pub header: Header,
    /// The data lines, in file order.
    pub lines: Vec<Line>,
    /// The failed runs, in file order.
    pub failures: Vec<FailureLine>,
    /// Bytes of the file that are whole lines (everything before a half-written last line).
    pub valid_len: u64,
    /// Whether a half-written last line was found (and ignored).
    pub partial_tail: bool,
}

impl ResultsFile {
    /// Reads and checks a results file.
    ///
    /// # Errors
    /// Unreadable file; no header; a line that is not a row, or names an unknown setting, a run
    /// or interaction out of range; each naming the file and line.
    pub fn read(path: &Path) -> Result<ResultsFile> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        Self::parse(&text, path)
    }

    /// Parses the text of a results file (`path` names it in errors).
    ///
    /// # Errors
    /// As [`ResultsFile::read`].
    pub fn parse(text: &str, path: &Path) -> Result<ResultsFile> {
        let (whole, partial_tail) = match text.rfind('\n') {
            Some(i) => (&text[..=i], i + 1 < text.len()),
            None => ("", !text.is_empty()),
        };
        let mut pieces = whole.split_inclusive('\n');
        let Some(first) = pieces.next() else {
            bail!("{}: no header line", path.display());
        };
        #[derive(Deserialize)]
        struct HeaderLine {
            header: Header,
        }
        let header = serde_json::from_str::<HeaderLine>(first)
            .with_context(|| format!("{}:1: not an ibps results header", path.display()))?
            .header;
        ensure!(
            header.format == FORMAT,
            "{}:1: unknown format `{}` (expected `{FORMAT}`)",
            path.display(),
            header.format
        );
        let mut lines = Vec::new();
        let mut failures = Vec::new();
        for (i, piece) in pieces.enumerate() {
            let n = i + 2;
            if piece.trim().is_empty() {
                continue;
            }
            if piece.starts_with("{\"failed\"") {
                #[derive(Deserialize)]
                struct FailedLine {
                    failed: Failure,
                }
                let failed = serde_json::from_str::<FailedLine>(piece)
                    .with_context(|| format!("{}:{n}: not a failure record", path.display()))?
                    .failed;
                let s = header.setting_index(&failed.setting).with_context(|| {
                    format!(
                        "{}:{n}: setting `{}` is not in the header",
                        path.display(),
                        failed.setting
                    )
                })?;
                failures.push(FailureLine {
                    key: (s, failed.run),
                    text: piece.to_string(),
                    failure: failed,
                });
                continue;
            }
            let row: Row = serde_json::from_str(piece)
                .with_context(|| format!("{}:{n}: not a results row", path.display()))?;
            let s = header.setting_index(&row.setting).with_context(|| {
                format!(
                    "{}:{n}: setting `{}` is not in the header",
                    path.display(),
                    row.setting
                )
            })?;
            let t = row.record.interaction;
            ensure!(
                row.run < header.runs && (1..=header.interactions).contains(&t),
                "{}:{n}: run {} interaction {t} is outside the header's {} runs x {} interactions",
                path.display(),
                row.run,
                header.runs,
                header.interactions
            );
            lines.push(Line {
                key: (s, row.run, t),
                text: piece.to_string(),
                row,
            });
        }
        Ok(ResultsFile {
            header,
            lines,
            failures,
            valid_len: whole.len() as u64,
            partial_tail,
        })
    }

    /// The runs `(setting index, run)` whose every interaction is present.
    pub fn complete_runs(&self) -> BTreeSet<(usize, usize)> {
        complete_runs(&self.lines, self.header.interactions)
    }

    /// The runs that are done: complete, or recorded as failed.
    pub fn done_runs(&self) -> BTreeSet<(usize, usize)> {
        let mut done = self.complete_runs();
        done.extend(self.failures.iter().map(|f| f.key));
        done
    }
}

/// A run that stopped with an error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    /// The setting's label.
    pub setting: String,
    /// Run number.
    pub run: usize,
    /// The run's seed.
    pub seed: u64,
    /// The error, with its causes.
    pub error: String,
}

impl Failure {
    /// The JSON line `{"failed": {...}}`, newline included.
    ///
    /// # Errors
    /// Serialisation errors (none expected).
    pub fn to_line(&self) -> Result<String> {
        #[derive(Serialize)]
        struct Line<'a> {
            failed: &'a Failure,
        }
        Ok(serde_json::to_string(&Line { failed: self })? + "\n")
    }
}

/// A [`Failure`] as read: its key `(setting index, run)` and its text.
#[derive(Debug, Clone, PartialEq)]
pub struct FailureLine {
    /// `(setting index, run)`.
    pub key: (usize, usize),
    /// The line, newline included.
    pub text: String,
    /// The record.
    pub failure: Failure,
}

/// Failure lines sorted by key, one per run.
pub fn canonical_failures(mut f: Vec<FailureLine>) -> Vec<FailureLine> {
    f.sort_by_key(|l| l.key);
    f.dedup_by_key(|l| l.key);
    f
}

/// The runs whose every interaction `1..=interactions` is among `lines`.
pub fn complete_runs(lines: &[Line], interactions: usize) -> BTreeSet<(usize, usize)> {
    let mut seen: BTreeMap<(usize, usize), BTreeSet<usize>> = BTreeMap::new();
    for l in lines {
        seen.entry((l.key.0, l.key.1)).or_default().insert(l.key.2);
    }
    seen.into_iter()
        .filter(|(_, ts)| ts.len() == interactions)
        .map(|(k, _)| k)
        .collect()
}

/// Writes `header` and `lines` (in the order given) to `path` through a temporary file in the
/// same directory and a rename, so a reader never sees a half-written file.
///
/// # Errors
/// I/O errors, naming the file.
pub fn write_atomically<'a>(
    path: &Path,
    header: &Header,
    lines: impl IntoIterator<Item = &'a str>,
) -> Result<()> {
    let tmp = path.with_extension("jsonl.tmp");
    {
        let file = std::fs::File::create(&tmp)
            .with_context(|| format!("cannot create {}", tmp.display()))?;
        let mut w = std::io::BufWriter::new(file);
        w.write_all(header.to_line()?.as_bytes())?;
        for l in lines {
            w.write_all(l.as_bytes())?;
        }
        w.flush()
            .with_context(|| format!("cannot write {}", tmp.display()))?;
    }
    std::fs::rename(&tmp, path)
        .with_context(|| format!("cannot move {} to {}", tmp.display(), path.display()))
}

/// Sorts lines canonically and drops exact duplicates of a key (the first one read wins).
pub fn canonical(mut lines: Vec<Line>) -> Vec<Line> {
    lines.sort_by_key(|l| l.key);
    lines.dedup_by_key(|l| l.key);
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_parses_and_partitions_jobs() {
        let s: Shard = "2/3".parse().expect("valid shard");
        assert_eq!(s, Shard { index: 2, count: 3 });
        assert_eq!(s.to_string(), "2/3");
        assert!(s.holds(1) && s.holds(4) && !s.holds(0));
        assert!("0/3".parse::<Shard>().is_err());
        assert!("4/3".parse::<Shard>().is_err());
        assert!("x".parse::<Shard>().is_err());
    }

    #[test]
    fn missing_header_is_an_error_naming_the_file() {
        let e = ResultsFile::parse("{\"x\": 1}\n", Path::new("r.jsonl")).unwrap_err();
        assert!(format!("{e:#}").contains("r.jsonl:1"), "{e:#}");
    }
}
