//! The `ibps-mdp/1` and `ibps-utility/1` JSON formats (docs/algorithm.md §9).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{Features, Layout, Mdp};
use crate::error::{Error, Result};

/// The format tag of MDP files.
pub const MDP_FORMAT: &str = "ibps-mdp/1";
/// The format tag of utility files.
pub const UTILITY_FORMAT: &str = "ibps-utility/1";

/// The most states an MDP file may declare. Beyond it, one-hot utilities alone (`D = S`) would
/// not fit a particle cloud in memory, and a selection step would take minutes.
pub const MAX_STATES: usize = 200_000;
/// The most state-action pairs (`num_states * num_actions`) an MDP file may declare.
pub const MAX_STATE_ACTIONS: usize = 2_000_000;
/// The largest MDP file read, in bytes (parsed, a file takes several times its size in memory).
pub const MAX_FILE_BYTES: u64 = 512 * 1024 * 1024;

/// The counts of an `ibps-mdp/1` document, read without building its arrays.
#[derive(Deserialize)]
struct Header {
    num_states: Option<i64>,
    num_actions: Option<i64>,
}

/// Checks the declared counts against [`MAX_STATES`] and [`MAX_STATE_ACTIONS`] before the
/// document's arrays are built (skipping them allocates nothing).
fn check_counts(text: &str) -> Result<()> {
    let Ok(h) = serde_json::from_str::<Header>(text) else {
        // malformed: the full parse reports where
        return Ok(());
    };
    let states = h.num_states.unwrap_or(0);
    if states > MAX_STATES as i64 {
        return Err(Error::invalid(
            "num_states",
            format!(
                "{states} states: more than the {MAX_STATES} this engine handles within memory \
                 (aggregate states, or describe them by features in a smaller model)"
            ),
        ));
    }
    let pairs = states
        .max(0)
        .saturating_mul(h.num_actions.unwrap_or(0).max(0));
    if pairs > MAX_STATE_ACTIONS as i64 {
        return Err(Error::invalid(
            "num_actions",
            format!(
                "{states} states x {} actions = {pairs} state-action pairs: more than the \
                 {MAX_STATE_ACTIONS} this engine handles within memory",
                h.num_actions.unwrap_or(0)
            ),
        ));
    }
    Ok(())
}

/// The JSON shape of an `ibps-mdp/1` file, before validation.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MdpFile {
    /// Must be `ibps-mdp/1`.
    pub format: String,
    /// A name for the MDP.
    #[serde(default)]
    pub name: String,
    /// `S`.
    pub num_states: i64,
    /// `A`.
    pub num_actions: i64,
    /// Optional state names.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_names: Option<Vec<String>>,
    /// Optional action names.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_names: Option<Vec<String>>,
    /// Sparse start distribution: `[state, probability]` pairs.
    pub start: Vec<(i64, f64)>,
    /// `transitions[s][a]`: `[next_state, probability]` pairs.
    pub transitions: Vec<Vec<Vec<(i64, f64)>>>,
    /// Optional features, one row of `D` numbers per state (default one-hot).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub features: Option<Vec<Vec<f64>>>,
    /// Optional layout for drawing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layout: Option<Layout>,
}

pub(crate) fn json_error(e: &serde_json::Error) -> Error {
    // serde_json's message ends with the place, which `Error::Json` prints first.
    let text = e.to_string();
    let place = format!(" at line {} column {}", e.line(), e.column());
    Error::Json {
        line: e.line(),
        column: e.column(),
        message: text.strip_suffix(&place).unwrap_or(&text).to_string(),
    }
}

fn index(place: String, i: i64, n: usize) -> Result<usize> {
    usize::try_from(i)
        .ok()
        .filter(|&i| i < n)
        .ok_or_else(|| Error::invalid(place, format!("state {i} out of range (0..{n})")))
}

fn sparse(place: &str, entries: &[(i64, f64)], n: usize) -> Result<Vec<(usize, f64)>> {
    entries
        .iter()
        .enumerate()
        .map(|(k, &(s, p))| Ok((index(format!("{place}[{k}]"), s, n)?, p)))
        .collect()
}

impl MdpFile {
    /// Validates the document and builds the [`Mdp`].
    ///
    /// # Errors
    /// Every rule of docs/algorithm.md §9, each an error naming the place.
    pub fn into_mdp(self) -> Result<Mdp> {
        if self.format != MDP_FORMAT {
            return Err(Error::invalid(
                "format",
                format!("unknown format `{}`, expected `{MDP_FORMAT}`", self.format),
            ));
        }
        let n_states = usize::try_from(self.num_states)
            .ok()
            .filter(|&n| n > 0)
            .ok_or_else(|| {
                Error::invalid(
                    "num_states",
                    format!("{} states: an MDP needs at least one", self.num_states),
                )
            })?;
        let n_actions = usize::try_from(self.num_actions)
            .ok()
            .filter(|&n| n > 0)
            .ok_or_else(|| {
                Error::invalid(
                    "num_actions",
                    format!("{} actions: an MDP needs at least one", self.num_actions),
                )
            })?;
        if self.transitions.len() != n_states {
            return Err(Error::invalid(
                "transitions",
                format!(
                    "{} entries, but num_states is {n_states}",
                    self.transitions.len()
                ),
            ));
        }
        let transitions = self
            .transitions
            .iter()
            .enumerate()
            .map(|(s, rows)| {
                if rows.len() != n_actions {
                    return Err(Error::invalid(
                        format!("transitions[{s}]"),
                        format!(
                            "{} actions listed, but num_actions is {n_actions}",
                            rows.len()
                        ),
                    ));
                }
                rows.iter()
                    .enumerate()
                    .map(|(a, row)| sparse(&format!("transitions[{s}][{a}]"), row, n_states))
                    .collect::<Result<Vec<_>>>()
            })
            .collect::<Result<Vec<_>>>()?;
        let start = sparse("start", &self.start, n_states)?;
        let mut mdp = Mdp::new(n_states, n_actions, &transitions, &start)?
            .with_name(self.name)
            .with_names(self.state_names, self.action_names)?;
        if let Some(f) = &self.features {
            mdp = mdp.with_features(f)?;
        }
        if let Some(l) = self.layout {
            mdp = mdp.with_layout(l)?;
        }
        Ok(mdp)
    }

    /// The file form of an MDP.
    pub fn from_mdp(mdp: &Mdp) -> MdpFile {
        let n = mdp.n_states();
        MdpFile {
            format: MDP_FORMAT.into(),
            name: mdp.name().into(),
            num_states: n as i64,
            num_actions: mdp.n_actions() as i64,
            state_names: mdp.state_names().map(<[_]>::to_vec),
            action_names: mdp.action_names().map(<[_]>::to_vec),
            start: mdp.start().iter().map(|&(s, p)| (s as i64, p)).collect(),
            transitions: (0..n)
                .map(|s| {
                    (0..mdp.n_actions())
                        .map(|a| {
                            let (next, prob) = mdp.transitions(s, a);
                            next.iter()
                                .zip(prob)
                                .map(|(&t, &p)| (t as i64, p))
                                .collect()
                        })
                        .collect()
                })
                .collect(),
            features: match mdp.features() {
                Features::OneHot => None,
                Features::Dense { dim, data } => {
                    Some(data.chunks_exact(*dim).map(<[f64]>::to_vec).collect())
                }
            },
            layout: mdp.layout().cloned(),
        }
    }
}

/// Parses and validates an `ibps-mdp/1` document.
///
/// # Errors
/// [`Error::Json`] for malformed JSON, otherwise the validation errors of [`MdpFile::into_mdp`].
pub fn parse_mdp(text: &str) -> Result<Mdp> {
    check_counts(text)?;
    serde_json::from_str::<MdpFile>(text)
        .map_err(|e| json_error(&e))?
        .into_mdp()
}

/// Reads an MDP file's text, refusing one larger than [`MAX_FILE_BYTES`] before it is read.
fn read_mdp_text(path: &Path) -> Result<String> {
    let m = std::fs::metadata(path)?;
    if m.len() > MAX_FILE_BYTES {
        return Err(Error::invalid(
            "file",
            format!(
                "{} bytes: larger than the {MAX_FILE_BYTES} bytes an MDP file may have",
                m.len()
            ),
        ));
    }
    Ok(std::fs::read_to_string(path)?)
}

/// Reads, parses and validates an `ibps-mdp/1` file; errors name the file.
///
/// # Errors
/// [`Error::File`] wrapping an I/O, JSON or validation error, or a file larger than
/// [`MAX_FILE_BYTES`] (checked before it is read).
pub fn load_mdp(path: impl AsRef<Path>) -> Result<Mdp> {
    let path = path.as_ref();
    read_mdp_text(path)
        .and_then(|t| parse_mdp(&t))
        .map_err(|e| e.in_file(path.display().to_string()))
}

/// Reads an `ibps-mdp/1` file as the document it is, to be validated when its world is built
/// ([`crate::WorldSpec::Mdp`]); errors name the file.
///
/// # Errors
/// [`Error::File`] wrapping an I/O or JSON error, a file larger than [`MAX_FILE_BYTES`]
/// (checked before it is read) or declared counts beyond [`MAX_STATES`] and
/// [`MAX_STATE_ACTIONS`] (checked before its arrays are read).
pub fn read_mdp_document(path: impl AsRef<Path>) -> Result<serde_json::Value> {
    let path = path.as_ref();
    read_mdp_text(path)
        .and_then(|t| {
            check_counts(&t)?;
            serde_json::from_str(&t).map_err(|e| json_error(&e))
        })
        .map_err(|e| e.in_file(path.display().to_string()))
}

#[derive(Deserialize)]
struct UtilityFile {
    format: String,
    weights: Vec<f64>,
}

/// Parses an `ibps-utility/1` document for an MDP of feature dimension `dim`; the weights are
/// normalised to unit length.
///
/// # Errors
/// Unknown format, a length other than `dim`, a non-finite number, or a zero vector.
pub fn parse_utility(text: &str, dim: usize) -> Result<Vec<f64>> {
    let f: UtilityFile = serde_json::from_str(text).map_err(|e| json_error(&e))?;
    if f.format != UTILITY_FORMAT {
        return Err(Error::invalid(
            "format",
            format!("unknown format `{}`, expected `{UTILITY_FORMAT}`", f.format),
        ));
    }
    crate::sphere::unit(&f.weights, dim, "weights")
}

/// Reads an `ibps-utility/1` file; errors name the file.
///
/// # Errors
/// [`Error::File`] wrapping the errors of [`parse_utility`] or an I/O error.
pub fn load_utility(path: impl AsRef<Path>, dim: usize) -> Result<Vec<f64>> {
    let path = path.as_ref();
    std::fs::read_to_string(path)
        .map_err(Error::from)
        .and_then(|t| parse_utility(&t, dim))
        .map_err(|e| e.in_file(path.display().to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{
      "format": "ibps-mdp/1", "name": "two", "num_states": 2, "num_actions": 2,
      "start": [[0, 1.0]],
      "transitions": [ [ [[0, 1.0]], [[1, 0.5], [0, 0.5]] ], [ [[1, 1.0]], [[1, 1.0]] ] ]
    }"#;

    fn with(from: &str, to: &str) -> String {
        assert!(GOOD.contains(from), "{from}");
        GOOD.replacen(from, to, 1)
    }

    fn err(text: &str) -> String {
        parse_mdp(text).expect_err("must be rejected").to_string()
    }

    #[test]
    fn good_file_parses_and_round_trips() {
        let m = parse_mdp(GOOD).unwrap();
        assert_eq!((m.n_states(), m.n_actions(), m.dim()), (2, 2, 2));
        let text = serde_json::to_string(&MdpFile::from_mdp(&m)).unwrap();
        assert_eq!(parse_mdp(&text).unwrap(), m);
    }

    #[test]
    fn every_validation_rule_names_the_place() {
        let cases: Vec<(String, &str)> = vec![
            (with("ibps-mdp/1", "ibps-mdp/9"), "format"),
            (
                with("\"num_states\": 2", "\"num_states\": 3"),
                "transitions",
            ),
            (
                with("\"num_actions\": 2", "\"num_actions\": 3"),
                "transitions[0]",
            ),
            (with("\"num_states\": 2", "\"num_states\": 0"), "num_states"),
            (
                with("\"num_actions\": 2", "\"num_actions\": 0"),
                "num_actions",
            ),
            (
                with("[[1, 0.5], [0, 0.5]]", "[[2, 0.5], [0, 0.5]]"),
                "transitions[0][1][0]",
            ),
            (
                with("[[1, 0.5], [0, 0.5]]", "[[-1, 0.5], [0, 0.5]]"),
                "transitions[0][1][0]",
            ),
            (
                with("[[1, 0.5], [0, 0.5]]", "[[1, -0.5], [0, 1.5]]"),
                "transitions[0][1][0]",
            ),
            (
                with("[[1, 0.5], [0, 0.5]]", "[[1, 0.5], [0, 1.5]]"),
                "transitions[0][1][1]",
            ),
            (
                with("[[1, 0.5], [0, 0.5]]", "[[1, 0.5], [0, 0.4]]"),
                "transitions[0][1]",
            ),
            (with("[[1, 0.5], [0, 0.5]]", "[]"), "transitions[0][1]"),
            (
                with("\"start\": [[0, 1.0]]", "\"start\": [[0, 0.9]]"),
                "start",
            ),
            (
                with("\"start\": [[0, 1.0]]", "\"start\": [[5, 1.0]]"),
                "start[0]",
            ),
            (with("\"start\": [[0, 1.0]]", "\"start\": []"), "start"),
            (
                with("\"start\"", "\"features\": [[1.0, 2.0], [1.0]], \"start\""),
                "features[1]",
            ),
            (
                with("\"start\"", "\"features\": [[1.0]], \"start\""),
                "features",
            ),
            (
                with(
                    "\"start\"",
                    "\"features\": [[1.0, 0.0], [1e308, 1.0]], \"start\"",
                ),
                "features[1][0]",
            ),
            (
                with("\"start\"", "\"state_names\": [\"a\"], \"start\""),
                "state_names",
            ),
            (
                with("\"start\"", "\"action_names\": [\"a\"], \"start\""),
                "action_names",
            ),
            (
                with(
                    "\"start\"",
                    "\"layout\": {\"rows\": 1, \"cols\": 1, \"cells\": [[0, 0], [0, 1]]}, \"start\"",
                ),
                "layout.cells[1]",
            ),
        ];
        for (text, place) in cases {
            let e = err(&text);
            assert!(
                e.starts_with(&format!("{place}:")),
                "expected the place `{place}` in: {e}"
            );
        }
        // Malformed JSON and wrong types give line and column.
        let eof = err("{\"format\": ");
        assert!(eof.starts_with("line 1"), "{eof}");
        assert!(!eof.contains(" at line"), "the place is named once: {eof}");
        assert!(err(&with("\"num_states\": 2", "\"num_states\": \"two\"")).starts_with("line"));
        assert!(err(&with("[[1, 0.5], [0, 0.5]]", "[[1, 1e999]]")).starts_with("line"));
    }

    #[test]
    fn counts_too_large_for_memory_are_refused_before_the_arrays_are_built() {
        // a million states, and arrays that would not even parse: the counts are read first
        let huge = with(r#""num_states": 2"#, r#""num_states": 1000000"#);
        let e = err(&huge);
        assert!(
            e.contains("num_states") && e.contains("1000000 states"),
            "{e}"
        );
        let wide = with(
            r#""num_states": 2, "num_actions": 2"#,
            r#""num_states": 100000, "num_actions": 100"#,
        );
        let e = err(&wide);
        assert!(
            e.contains("num_actions") && e.contains("state-action pairs"),
            "{e}"
        );
        // a declared million states with a transitions array of a million entries, as text
        let mut text = String::from(
            r#"{"format": "ibps-mdp/1", "num_states": 1000000, "num_actions": 1, "start": [[0, 1.0]], "transitions": ["#,
        );
        for s in 0..1_000_000 {
            if s > 0 {
                text.push(',');
            }
            text.push_str("[[[0, 1.0]]]");
        }
        text.push_str("]}");
        let e = err(&text);
        assert!(e.contains("1000000 states"), "{e}");
        // a file larger than the limit is refused from its size, unread
        let dir = std::env::temp_dir().join(format!("ibps-big-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("big.json");
        let f = std::fs::File::create(&path).unwrap();
        f.set_len(MAX_FILE_BYTES + 1).unwrap();
        let e = load_mdp(&path).unwrap_err().to_string();
        assert!(e.contains("big.json") && e.contains("larger than"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn file_errors_name_the_file() {
        let dir = std::env::temp_dir().join(format!("ibps-file-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bad.json");
        std::fs::write(&path, with("ibps-mdp/1", "nope")).unwrap();
        let e = load_mdp(&path).unwrap_err().to_string();
        assert!(e.contains("bad.json") && e.contains("format"), "{e}");
        let e = load_mdp(dir.join("missing.json")).unwrap_err().to_string();
        assert!(e.contains("missing.json"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn utility_files_are_checked_and_normalised() {
        let w = parse_utility(r#"{"format": "ibps-utility/1", "weights": [3, 4]}"#, 2).unwrap();
        assert_eq!(w, vec![0.6, 0.8]);
        for (bad, what) in [
            (r#"{"format": "x", "weights": [3, 4]}"#, "format"),
            (
                r#"{"format": "ibps-utility/1", "weights": [0, 0]}"#,
                "weights",
            ),
            (
                r#"{"format": "ibps-utility/1", "weights": [1, 2, 3]}"#,
                "weights",
            ),
        ] {
            let e = parse_utility(bad, 2).unwrap_err().to_string();
            assert!(e.contains(what), "{e}");
        }
    }
}
