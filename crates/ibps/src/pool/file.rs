//! Pool files: the `ibps-pool/1` JSON format and `.npy` arrays (docs/algorithm.md §10).
//!
//! ```json
//! {"format": "ibps-pool/1",
//!  "features": [[0.1, 2.0, 0.0, 1.5], [0.3, 1.0, 1.0, 0.5]],
//!  "ids": ["run-17", "run-18"],
//!  "media": ["clips/17.mp4", [[0.0, 0.0], [0.1, 0.2]]],
//!  "feature_names": ["height", "speed", "energy", "time"]}
//! ```
//! `ids`, `media` (one per candidate: a URL or file name, or a list of 2-D positions to animate)
//! and `feature_names` are optional. A `.npy` file holds the features alone: a little- or
//! big-endian `float64` or `float32` array of shape `[N, D]`, C or Fortran order.
//!
//! Both are validated as MDP files are: every failure names the file and the place, and the
//! limits ([`super::MAX_DIM`], [`super::MAX_NUMBERS`]) are checked before the numbers are
//! stored (while the JSON rows are read; from the `.npy` header before the data is read).

use std::fmt;
use std::io::Read;
use std::path::Path;

use serde::de::{self, DeserializeSeed, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};

use super::{MAX_DIM, MAX_NUMBERS, Media, Pool};
use crate::error::{Error, Result};
use crate::mdp::file::json_error;

/// The format tag of pool files.
pub const POOL_FORMAT: &str = "ibps-pool/1";
/// The largest pool file read, in bytes.
pub const MAX_FILE_BYTES: u64 = 1024 * 1024 * 1024;

/// The JSON shape of an `ibps-pool/1` file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoolFile {
    /// Must be `ibps-pool/1`.
    pub format: String,
    /// The candidates' features, one row of `D` numbers each.
    pub features: Rows,
    /// Optional ids, one per candidate, all different.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ids: Option<Vec<String>>,
    /// Optional media, one per candidate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub media: Option<Vec<Media>>,
    /// Optional names of the `D` features.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feature_names: Option<Vec<String>>,
}

/// `N x D` numbers read row by row, refused as soon as a row is ragged or a limit is passed.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Rows {
    /// Features per row.
    pub dim: usize,
    /// Row-major numbers.
    pub data: Vec<f64>,
}

impl Serialize for Rows {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let rows = self.data.chunks_exact(self.dim.max(1));
        let mut seq = s.serialize_seq(Some(rows.len()))?;
        for row in rows {
            seq.serialize_element(row)?;
        }
        seq.end()
    }
}

impl<'de> Deserialize<'de> for Rows {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Rows, D::Error> {
        d.deserialize_seq(RowsVisitor)
    }
}

struct RowsVisitor;

impl<'de> Visitor<'de> for RowsVisitor {
    type Value = Rows;
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a list of rows of numbers")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<Rows, A::Error> {
        let mut rows = Rows::default();
        let mut n = 0usize;
        while seq
            .next_element_seed(RowSeed {
                rows: &mut rows,
                index: n,
            })?
            .is_some()
        {
            n += 1;
        }
        Ok(rows)
    }
}

/// One row, appended to the numbers read so far.
struct RowSeed<'a> {
    rows: &'a mut Rows,
    index: usize,
}

impl<'de> DeserializeSeed<'de> for RowSeed<'_> {
    type Value = ();
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> std::result::Result<(), D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for RowSeed<'_> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "features[{}] as a list of numbers", self.index)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<(), A::Error> {
        let c = self.index;
        let start = self.rows.data.len();
        while let Some(x) = seq.next_element::<f64>()? {
            let k = self.rows.data.len() - start;
            if k >= MAX_DIM {
                return Err(de::Error::custom(format!(
                    "features[{c}]: more than the {MAX_DIM} features a candidate may have"
                )));
            }
            if self.rows.data.len() >= MAX_NUMBERS {
                return Err(de::Error::custom(format!(
                    "features[{c}]: more than the {MAX_NUMBERS} numbers a pool may hold"
                )));
            }
            if c > 0 && k >= self.rows.dim {
                return Err(de::Error::custom(format!(
                    "features[{c}]: more than the {} features of features[0] (rows must have the same length)",
                    self.rows.dim
                )));
            }
            self.rows.data.push(x);
        }
        let k = self.rows.data.len() - start;
        if c == 0 {
            if k == 0 {
                return Err(de::Error::custom(
                    "features[0]: candidates need at least one feature (D = 0)",
                ));
            }
            self.rows.dim = k;
        } else if k != self.rows.dim {
            return Err(de::Error::custom(format!(
                "features[{c}]: {k} features, but features[0] has {} (rows must have the same length)",
                self.rows.dim
            )));
        }
        Ok(())
    }
}

impl PoolFile {
    /// Validates the document and builds the [`Pool`].
    ///
    /// # Errors
    /// An unknown `format`; the errors of [`Pool::from_flat`], [`Pool::with_ids`],
    /// [`Pool::with_media`] and [`Pool::with_feature_names`], each naming the place.
    pub fn into_pool(self) -> Result<Pool> {
        if self.format != POOL_FORMAT {
            return Err(Error::invalid(
                "format",
                format!("unknown format `{}`, expected `{POOL_FORMAT}`", self.format),
            ));
        }
        if self.features.data.is_empty() {
            return Err(Error::invalid(
                "features",
                "a pool needs at least one candidate (N = 0)",
            ));
        }
        let mut pool = Pool::from_flat(self.features.data, self.features.dim)?;
        if let Some(ids) = self.ids {
            pool = pool.with_ids(ids)?;
        }
        if let Some(media) = self.media {
            pool = pool.with_media(media)?;
        }
        if let Some(names) = self.feature_names {
            pool = pool.with_feature_names(names)?;
        }
        Ok(pool)
    }

    /// The file form of a pool.
    pub fn from_pool(pool: &Pool) -> PoolFile {
        PoolFile {
            format: POOL_FORMAT.into(),
            features: Rows {
                dim: pool.dim(),
                data: pool.features().to_vec(),
            },
            ids: pool.ids().map(<[_]>::to_vec),
            media: pool.media().map(<[_]>::to_vec),
            feature_names: pool.feature_names().map(<[_]>::to_vec),
        }
    }
}

/// Parses and validates an `ibps-pool/1` document.
///
/// # Errors
/// [`Error::Json`] for malformed JSON or a limit passed while reading (with the line and
/// column), otherwise the errors of [`PoolFile::into_pool`].
pub fn parse_pool(text: &str) -> Result<Pool> {
    serde_json::from_str::<PoolFile>(text)
        .map_err(|e| json_error(&e))?
        .into_pool()
}

impl Pool {
    /// The pool as an `ibps-pool/1` document.
    pub fn to_json(&self) -> String {
        serde_json::to_string(&PoolFile::from_pool(self)).expect("a pool serialises")
    }
}

/// The element type of a `.npy` array.
#[derive(Debug, Clone, Copy)]
enum Dtype {
    F64 { big: bool },
    F32 { big: bool },
}

impl Dtype {
    fn size(self) -> usize {
        match self {
            Dtype::F64 { .. } => 8,
            Dtype::F32 { .. } => 4,
        }
    }
    fn read(self, b: &[u8]) -> f64 {
        match self {
            Dtype::F64 { big } => {
                let a: [u8; 8] = b.try_into().expect("8 bytes");
                if big {
                    f64::from_be_bytes(a)
                } else {
                    f64::from_le_bytes(a)
                }
            }
            Dtype::F32 { big } => {
                let a: [u8; 4] = b.try_into().expect("4 bytes");
                f64::from(if big {
                    f32::from_be_bytes(a)
                } else {
                    f32::from_le_bytes(a)
                })
            }
        }
    }
}

/// The parts of a `.npy` header this reader uses.
#[derive(Debug)]
struct NpyHeader {
    dtype: Dtype,
    fortran: bool,
    rows: usize,
    cols: usize,
}

/// The text after `'key':` in a header dictionary.
fn npy_value<'a>(header: &'a str, key: &str) -> Result<&'a str> {
    let pat = format!("'{key}'");
    let at = header
        .find(&pat)
        .ok_or_else(|| Error::invalid("header", format!("no `{key}` in the .npy header")))?;
    let rest = header[at + pat.len()..].trim_start();
    rest.strip_prefix(':')
        .map(str::trim_start)
        .ok_or_else(|| Error::invalid("header", format!("malformed `{key}` in the .npy header")))
}

fn parse_npy_header(header: &str) -> Result<NpyHeader> {
    let descr = npy_value(header, "descr")?;
    let descr = descr
        .strip_prefix('\'')
        .and_then(|s| s.split('\'').next())
        .ok_or_else(|| Error::invalid("descr", "malformed dtype in the .npy header"))?;
    let dtype = match descr {
        "<f8" | "=f8" => Dtype::F64 { big: false },
        ">f8" => Dtype::F64 { big: true },
        "<f4" | "=f4" => Dtype::F32 { big: false },
        ">f4" => Dtype::F32 { big: true },
        other => {
            return Err(Error::invalid(
                "descr",
                format!(
                    "dtype `{other}`: a pool array must be float64 or float32 (numpy: a.astype(np.float64))"
                ),
            ));
        }
    };
    let fortran = npy_value(header, "fortran_order")?.starts_with("True");
    let shape = npy_value(header, "shape")?;
    let inner = shape
        .strip_prefix('(')
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| Error::invalid("shape", "malformed shape in the .npy header"))?;
    let dims: Vec<&str> = inner
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect();
    let parse = |s: &str| {
        s.trim_end_matches('L')
            .parse::<u64>()
            .map_err(|_| Error::invalid("shape", format!("`{s}` is not a size in the .npy header")))
    };
    let [rows, cols] = dims.as_slice() else {
        return Err(Error::invalid(
            "shape",
            format!("({inner}): a pool array has two dimensions, [N candidates, D features]"),
        ));
    };
    let (rows, cols) = (parse(rows)?, parse(cols)?);
    if rows == 0 {
        return Err(Error::invalid(
            "shape",
            "a pool needs at least one candidate (N = 0)",
        ));
    }
    if cols == 0 {
        return Err(Error::invalid(
            "shape",
            "candidates need at least one feature (D = 0)",
        ));
    }
    if cols > MAX_DIM as u64 {
        return Err(Error::invalid(
            "shape",
            format!("D = {cols} features: more than the {MAX_DIM} a pool may have"),
        ));
    }
    if rows
        .checked_mul(cols)
        .is_none_or(|k| k > MAX_NUMBERS as u64)
    {
        return Err(Error::invalid(
            "shape",
            format!(
                "{rows} candidates x D = {cols} is more than the {MAX_NUMBERS} numbers a pool may hold"
            ),
        ));
    }
    Ok(NpyHeader {
        dtype,
        fortran,
        rows: rows as usize,
        cols: cols as usize,
    })
}

/// Reads a `.npy` array of shape `[N, D]` from `r`, whose total length is `len` bytes.
fn read_npy(r: &mut impl Read, len: u64) -> Result<Pool> {
    let mut magic = [0u8; 8];
    r.read_exact(&mut magic)
        .map_err(|_| Error::invalid("header", "too short for a .npy file"))?;
    if &magic[..6] != b"\x93NUMPY" {
        return Err(Error::invalid(
            "header",
            "not a .npy file (no \\x93NUMPY magic)",
        ));
    }
    let (header_len, prefix) = match magic[6] {
        1 => {
            let mut b = [0u8; 2];
            r.read_exact(&mut b)
                .map_err(|_| Error::invalid("header", "truncated .npy header"))?;
            (u64::from(u16::from_le_bytes(b)), 10)
        }
        2 | 3 => {
            let mut b = [0u8; 4];
            r.read_exact(&mut b)
                .map_err(|_| Error::invalid("header", "truncated .npy header"))?;
            (u64::from(u32::from_le_bytes(b)), 12)
        }
        v => {
            return Err(Error::invalid(
                "header",
                format!(".npy format version {v} is not supported (1, 2 or 3)"),
            ));
        }
    };
    if header_len > 1 << 20 || prefix + header_len > len {
        return Err(Error::invalid("header", "truncated .npy header"));
    }
    let mut text = vec![0u8; header_len as usize];
    r.read_exact(&mut text)
        .map_err(|_| Error::invalid("header", "truncated .npy header"))?;
    let text = String::from_utf8_lossy(&text);
    let h = parse_npy_header(&text)?;
    let n = h.rows * h.cols;
    let expected = (n as u64) * h.dtype.size() as u64;
    let data_len = len - prefix - header_len;
    if data_len != expected {
        return Err(Error::invalid(
            "data",
            format!(
                "{data_len} bytes of data, but shape ({}, {}) of {}-byte numbers needs {expected}",
                h.rows,
                h.cols,
                h.dtype.size()
            ),
        ));
    }
    let mut bytes = vec![0u8; expected as usize];
    r.read_exact(&mut bytes)
        .map_err(|_| Error::invalid("data", "the file ended early"))?;
    let values = bytes.chunks_exact(h.dtype.size()).map(|b| h.dtype.read(b));
    let features: Vec<f64> = if h.fortran {
        let column_major: Vec<f64> = values.collect();
        (0..n)
            .map(|i| column_major[(i % h.cols) * h.rows + i / h.cols])
            .collect()
    } else {
        values.collect()
    };
    Pool::from_flat(features, h.cols)
}

/// Reads and validates a pool file: a `.npy` array (recognised by its magic bytes) or an
/// `ibps-pool/1` JSON document; errors name the file.
///
/// # Errors
/// [`Error::File`] wrapping an I/O error, a file larger than [`MAX_FILE_BYTES`] (checked before
/// it is read), or the errors of [`parse_pool`] and the `.npy` reader.
pub fn load_pool(path: impl AsRef<Path>) -> Result<Pool> {
    let path = path.as_ref();
    let load = || -> Result<Pool> {
        let len = std::fs::metadata(path)?.len();
        if len > MAX_FILE_BYTES {
            return Err(Error::invalid(
                "file",
                format!("{len} bytes: larger than the {MAX_FILE_BYTES} bytes a pool file may have"),
            ));
        }
        let mut file = std::fs::File::open(path)?;
        let mut head = [0u8; 6];
        let got = file.read(&mut head)?;
        if got == 6 && &head == b"\x93NUMPY" {
            let mut file = std::fs::File::open(path)?;
            return read_npy(&mut file, len);
        }
        parse_pool(&std::fs::read_to_string(path)?)
    };
    load().map_err(|e| e.in_file(path.display().to_string()))
}

/// Writes `pool`'s features as a little-endian `float64` `.npy` array (C order, version 1.0).
pub fn npy_bytes(pool: &Pool) -> Vec<u8> {
    let mut header = format!(
        "{{'descr': '<f8', 'fortran_order': False, 'shape': ({}, {}), }}",
        pool.len(),
        pool.dim()
    );
    // magic (6) + version (2) + length (2) + header, padded to a multiple of 64 with a newline
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + pool.features().len() * 8);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for x in pool.features() {
        out.extend_from_slice(&x.to_le_bytes());
    }
    out
}
