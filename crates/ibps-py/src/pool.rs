//! `ibps.Pool` (candidate behaviours given by their features) and the pool side of
//! `ibps.Learner`.
//!
//! A Python `Pool` holds its candidates behind a lock, as an `Arc` that `append` replaces: the
//! learners made from a pool see what is appended to it (each call of a learner first takes the
//! candidates added since its last call; candidates are never removed, so indices keep their
//! meaning).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use ibps::ValidSettings;
use ibps::pool::{Media, PoolDemo};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString, PyTuple};

use crate::conversions::{float_array, float_vector, floats_to_py, type_name};
use crate::errors::{Failure, Kind, core_error, error, os_error, type_error, value_error};
use crate::learner::{report_to_py, verdict_from, verdict_name};
use crate::native;

/// The candidates a Python pool and its learners share.
pub(crate) type Shared = Arc<Mutex<Arc<ibps::Pool>>>;

/// A 2-D array of candidates' features from Python.
fn rows_from(what: &str, v: &Bound<'_, PyAny>) -> PyResult<(Vec<f64>, usize)> {
    let (data, shape) = float_array(what, v, 2).map_err(|e| {
        Python::attach(|py| {
            if e.is_instance_of::<pyo3::exceptions::PyValueError>(py) {
                value_error(format!(
                    "{} (one row of D features per candidate: an array of shape [N, D])",
                    e.value(py)
                ))
            } else {
                e
            }
        })
    })?;
    Ok((data, shape[1]))
}

fn media_from(v: &Bound<'_, PyAny>) -> PyResult<Vec<Media>> {
    let mut out = Vec::new();
    for (c, item) in v.try_iter()?.enumerate() {
        let item = item?;
        if item.is_instance_of::<PyString>() {
            out.push(Media::Url(item.extract::<String>()?));
            continue;
        }
        let (data, shape) = float_array(&format!("media[{c}]"), &item, 2)?;
        if shape[1] != 2 {
            return Err(value_error(format!(
                "media[{c}] must be a URL or file name, or positions of shape [K, 2], got [{}, {}]",
                shape[0], shape[1]
            )));
        }
        out.push(Media::Path(
            data.chunks_exact(2).map(|p| [p[0], p[1]]).collect(),
        ));
    }
    Ok(out)
}

fn strings_from(what: &str, v: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Vec<String>>> {
    v.filter(|v| !v.is_none())
        .map(|v| {
            v.extract::<Vec<String>>().map_err(|_| {
                type_error(format!(
                    "{what} must be a list of strings, got {}",
                    type_name(v)
                ))
            })
        })
        .transpose()
}

fn media_to_py<'py>(py: Python<'py>, m: &Media) -> PyResult<Bound<'py, PyAny>> {
    Ok(match m {
        Media::Url(s) => PyString::new(py, s).into_any(),
        Media::Path(points) => {
            let rows: Vec<Vec<f64>> = points.iter().map(|p| p.to_vec()).collect();
            PyArray2::from_vec2(py, &rows)
                .map_err(|e| value_error(e.to_string()))?
                .into_any()
        }
    })
}

/// Candidate behaviours given by their features, for `Learner(pool)`.
///
/// `Pool(features, *, ids=None, media=None, feature_names=None)`: `features` is an array of shape
/// `[N, D]`, one row per candidate (finite, at most 1e100 in magnitude); `ids` one string per
/// candidate, all different; `media` one per candidate, a URL or file name of a clip or image,
/// or positions of shape `[K, 2]` to animate; `feature_names` one string per feature.
/// `Pool.load(path)` reads an `ibps-pool/1` JSON file or a `.npy` array; `pool.save(path)` writes
/// one. `pool.append(features)` adds candidates, which every learner of the pool then considers.
/// Pools pickle and copy.
#[pyclass(module = "ibps", name = "Pool", frozen)]
pub struct Pool {
    pub(crate) shared: Shared,
}

impl Pool {
    pub(crate) fn new_shared(pool: ibps::Pool) -> Pool {
        Pool {
            shared: Arc::new(Mutex::new(Arc::new(pool))),
        }
    }

    pub(crate) fn current(&self, py: Python<'_>) -> PyResult<Arc<ibps::Pool>> {
        Ok(Arc::clone(&*native::lock(py, &self.shared)?))
    }
}

#[pymethods]
impl Pool {
    #[new]
    #[pyo3(signature = (features, *, ids = None, media = None, feature_names = None))]
    fn new(
        features: &Bound<'_, PyAny>,
        ids: Option<&Bound<'_, PyAny>>,
        media: Option<&Bound<'_, PyAny>>,
        feature_names: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Pool> {
        let (data, dim) = rows_from("features", features)?;
        let mut pool = ibps::Pool::from_flat(data, dim).map_err(core_error)?;
        if let Some(ids) = strings_from("ids", ids)? {
            pool = pool.with_ids(ids).map_err(core_error)?;
        }
        if let Some(m) = media.filter(|m| !m.is_none()) {
            pool = pool.with_media(media_from(m)?).map_err(core_error)?;
        }
        if let Some(names) = strings_from("feature_names", feature_names)? {
            pool = pool.with_feature_names(names).map_err(core_error)?;
        }
        Ok(Pool::new_shared(pool))
    }

    /// Reads an `ibps-pool/1` JSON file or a `.npy` array of shape `[N, D]`; errors name the
    /// file and the place.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Pool> {
        let pool = native::call(py, move |_| Ok(ibps::pool::load_pool(&path)?))?;
        Ok(Pool::new_shared(pool))
    }

    /// The pool of an `ibps-pool/1` JSON document.
    #[staticmethod]
    fn from_json(py: Python<'_>, document: String) -> PyResult<Pool> {
        let pool = native::call(py, move |_| Ok(ibps::pool::file::parse_pool(&document)?))?;
        Ok(Pool::new_shared(pool))
    }

    /// The pool as an `ibps-pool/1` JSON document.
    fn to_json(&self, py: Python<'_>) -> PyResult<String> {
        Ok(self.current(py)?.to_json())
    }

    /// Writes the pool: a `.npy` array of the features when `path` ends in `.npy`, otherwise an
    /// `ibps-pool/1` JSON document (ids, media and feature names included).
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let pool = self.current(py)?;
        let npy = path.extension().is_some_and(|e| e == "npy");
        let bytes = if npy {
            ibps::pool::file::npy_bytes(&pool)
        } else {
            pool.to_json().into_bytes()
        };
        py.detach(|| std::fs::write(&path, bytes))
            .map_err(|e| os_error(&e, &path.display().to_string()))
    }

    /// Adds candidates (an array of shape `[K, D]`, with ids and media when the pool has them);
    /// returns the index of the first new one.
    #[pyo3(signature = (features, *, ids = None, media = None))]
    fn append(
        &self,
        py: Python<'_>,
        features: &Bound<'_, PyAny>,
        ids: Option<&Bound<'_, PyAny>>,
        media: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<usize> {
        let (data, dim) = rows_from("features", features)?;
        let ids = strings_from("ids", ids)?;
        let media = media.filter(|m| !m.is_none()).map(media_from).transpose()?;
        let mut g = native::lock(py, &self.shared)?;
        if dim != g.dim() {
            return Err(value_error(format!(
                "features have {dim} columns, but the pool's candidates have D = {}",
                g.dim()
            )));
        }
        let rows: Vec<Vec<f64>> = data.chunks_exact(dim).map(<[f64]>::to_vec).collect();
        let mut grown = (**g).clone();
        let first = grown.append(&rows, ids, media).map_err(core_error)?;
        *g = Arc::new(grown);
        Ok(first)
    }

    /// The index of the candidate of highest `<w, u_c>` (the lowest index among ties).
    fn argmax(&self, py: Python<'_>, w: &Bound<'_, PyAny>) -> PyResult<usize> {
        let pool = self.current(py)?;
        let w = float_vector("w", w, Some(pool.dim()))?;
        pool.argmax(&w).map_err(core_error)
    }

    /// Candidate `index`'s features.
    fn row<'py>(&self, py: Python<'py>, index: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let pool = self.current(py)?;
        let row = pool.get(index).ok_or_else(|| {
            value_error(format!(
                "{index} is not a candidate (the pool has {})",
                pool.len()
            ))
        })?;
        Ok(floats_to_py(py, row.to_vec()))
    }

    /// Every candidate's features, an array of shape `[N, D]` (a copy).
    #[getter]
    fn features<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let pool = self.current(py)?;
        PyArray1::from_vec(py, pool.features().to_vec()).reshape([pool.len(), pool.dim()])
    }

    /// Features per candidate.
    #[getter]
    fn dim(&self, py: Python<'_>) -> PyResult<usize> {
        Ok(self.current(py)?.dim())
    }

    /// The candidates' ids, or None.
    #[getter]
    fn ids(&self, py: Python<'_>) -> PyResult<Option<Vec<String>>> {
        Ok(self.current(py)?.ids().map(<[String]>::to_vec))
    }

    /// The features' names, or None.
    #[getter]
    fn feature_names(&self, py: Python<'_>) -> PyResult<Option<Vec<String>>> {
        Ok(self.current(py)?.feature_names().map(<[String]>::to_vec))
    }

    /// The candidates' media (a string, or positions of shape `[K, 2]`, each), or None.
    #[getter]
    fn media<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyList>>> {
        let pool = self.current(py)?;
        pool.media()
            .map(|m| {
                let items = m
                    .iter()
                    .map(|x| media_to_py(py, x))
                    .collect::<PyResult<Vec<_>>>()?;
                PyList::new(py, items)
            })
            .transpose()
    }

    fn __len__(&self, py: Python<'_>) -> PyResult<usize> {
        Ok(self.current(py)?.len())
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let restore = py.import("ibps._persist")?.getattr("restore_pool")?;
        (restore, (self.to_json(py)?,)).into_pyobject(py)
    }

    /// A copy with its own candidates (appending to one does not change the other).
    fn __copy__(&self, py: Python<'_>) -> PyResult<Pool> {
        Ok(Pool {
            shared: Arc::new(Mutex::new(self.current(py)?)),
        })
    }

    fn __deepcopy__(&self, py: Python<'_>, _memo: &Bound<'_, PyDict>) -> PyResult<Pool> {
        self.__copy__(py)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let pool = self.current(py)?;
        Ok(format!(
            "Pool(candidates={}, dim={})",
            pool.len(),
            pool.dim()
        ))
    }
}

/// What a Python learner over a pool holds: the core learner and the pool it follows.
#[derive(Clone)]
pub(crate) struct PoolState {
    learner: Arc<ibps::PoolLearner>,
    shared: Shared,
}

/// A history (what `Learner.history()` of a pool learner returns) from Python.
fn history_from(history: &Bound<'_, PyAny>, dim: usize) -> PyResult<Vec<PoolDemo>> {
    let mut demos = Vec::new();
    for (i, item) in history.try_iter()?.enumerate() {
        let item = item?;
        let what = format!("history[{i}]");
        let d = item.cast::<PyDict>().map_err(|_| {
            type_error(format!(
                "{what} must be a dict with \"candidate\", \"features\" and \"verdict\" (as \
                 Learner.history() gives), got {}",
                type_name(&item)
            ))
        })?;
        let features = d
            .get_item("features")?
            .ok_or_else(|| value_error(format!("{what} has no \"features\"")))?;
        let features = float_vector(&format!("{what}[\"features\"]"), &features, Some(dim))?;
        let candidate = match d.get_item("candidate")? {
            Some(c) if !c.is_none() => Some(c.extract::<usize>().map_err(|_| {
                type_error(format!("{what}[\"candidate\"] must be an index or None"))
            })?),
            _ => None,
        };
        let verdict: Option<String> = match d.get_item("verdict")? {
            Some(v) if !v.is_none() => Some(v.extract().map_err(|_| {
                type_error(format!(
                    "{what}: a verdict is \"better\", \"worse\", \"cant_tell\" or None"
                ))
            })?),
            _ => None,
        };
        demos.push(PoolDemo {
            candidate,
            features,
            verdict: verdict_from(verdict.as_deref())?,
        });
    }
    Ok(demos)
}

impl PoolState {
    /// A learner over `pool`, with `history` replayed, off the interpreter's thread.
    pub(crate) fn build(
        py: Python<'_>,
        pool: &Pool,
        settings: ValidSettings,
        seed: u64,
        history: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PoolState> {
        let current = pool.current(py)?;
        let demos = match history {
            Some(h) => history_from(h, current.dim())?,
            None => Vec::new(),
        };
        let candidates = (*current).clone();
        let learner = native::call(py, move |_| {
            ibps::PoolLearner::replay(candidates, settings, seed, &demos).map_err(|e| match e {
                ibps::Error::Config { .. } => Failure::Core(e),
                e => Failure::Raise(Kind::Invalid, e.to_string()),
            })
        })?;
        Ok(PoolState {
            learner: Arc::new(learner),
            shared: Arc::clone(&pool.shared),
        })
    }

    /// The learner, with the candidates appended to its pool since the last call.
    pub(crate) fn synced(&mut self, py: Python<'_>) -> PyResult<Arc<ibps::PoolLearner>> {
        let current = Arc::clone(&*native::lock(py, &self.shared)?);
        let have = self.learner.pool().len();
        if current.len() > have {
            let mut l = (*self.learner).clone();
            let rows: Vec<Vec<f64>> = (have..current.len())
                .map(|c| current.row(c).to_vec())
                .collect();
            let ids = current.ids().map(|ids| ids[have..].to_vec());
            let media = current.media().map(|m| m[have..].to_vec());
            l.append(&rows, ids, media).map_err(core_error)?;
            self.learner = Arc::new(l);
        }
        Ok(Arc::clone(&self.learner))
    }

    pub(crate) fn ask(&mut self, py: Python<'_>) -> PyResult<usize> {
        let l = self.synced(py)?;
        native::call(py, move |_| Ok(l.ask()?))
    }

    pub(crate) fn ask_set(&mut self, py: Python<'_>, k: usize) -> PyResult<Vec<usize>> {
        let l = self.synced(py)?;
        native::call(py, move |_| Ok(l.ask_set(k)?))
    }

    /// `choose(indices, choice)`: the candidates shown together and the choice among them.
    pub(crate) fn tell_choice(
        &mut self,
        py: Python<'_>,
        indices: Vec<usize>,
        choice: ibps::Choice,
    ) -> PyResult<Vec<Option<ibps::posterior::UpdateReport>>> {
        let mut l = (*self.synced(py)?).clone();
        let (l, reports) = native::call(py, move |_| {
            let r = l.tell_choice(&indices, choice)?;
            Ok((l, r))
        })?;
        self.learner = Arc::new(l);
        Ok(reports)
    }

    /// `tell(index, verdict)` or `tell(features, verdict)`.
    pub(crate) fn tell<'py>(
        &mut self,
        py: Python<'py>,
        shown: &Bound<'py, PyAny>,
        verdict: Option<&str>,
    ) -> PyResult<Option<Bound<'py, PyDict>>> {
        let verdict = verdict_from(verdict)?;
        let l = self.synced(py)?;
        let index = if shown.is_instance_of::<pyo3::types::PyBool>() {
            return Err(type_error(
                "tell takes a candidate's index or features, not a bool",
            ));
        } else {
            shown.extract::<i64>().ok()
        };
        let mut l = (*l).clone();
        let (l, report) = match index {
            Some(i) => {
                let i = usize::try_from(i).map_err(|_| {
                    value_error(format!(
                        "index: {i} is not a candidate (indices are from 0)"
                    ))
                })?;
                native::call(py, move |_| {
                    let r = l.tell(i, verdict)?;
                    Ok((l, r))
                })?
            }
            None => {
                let u = float_vector("features", shown, Some(l.pool().dim()))?;
                native::call(py, move |_| {
                    let r = l.tell_features(&u, verdict)?;
                    Ok((l, r))
                })?
            }
        };
        self.learner = Arc::new(l);
        report.map(|r| report_to_py(py, r)).transpose()
    }

    pub(crate) fn undo(&mut self, py: Python<'_>) -> PyResult<()> {
        let l = self.synced(py)?;
        let mut history = l.history();
        if history.len() < 2 {
            return Err(error(
                Kind::OutOfTurn,
                "nothing to undo: the learner has no verdict yet",
            ));
        }
        history.pop();
        let rebuilt = native::call(py, move |_| {
            Ok(ibps::PoolLearner::replay(
                l.pool().clone(),
                *l.settings(),
                l.seed(),
                &history,
            )?)
        })?;
        self.learner = Arc::new(rebuilt);
        Ok(())
    }

    pub(crate) fn history<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let l = self.synced(py)?;
        let items = l
            .history()
            .into_iter()
            .map(|d| {
                let out = PyDict::new(py);
                out.set_item("candidate", d.candidate)?;
                out.set_item("features", floats_to_py(py, d.features))?;
                out.set_item("verdict", d.verdict.map(verdict_name))?;
                Ok(out)
            })
            .collect::<PyResult<Vec<_>>>()?;
        PyList::new(py, items)
    }

    pub(crate) fn best(&mut self, py: Python<'_>) -> PyResult<usize> {
        let l = self.synced(py)?;
        native::call(py, move |_| Ok(l.best()))
    }

    /// The learner's own pool, as a Python pool that shares it.
    pub(crate) fn pool(&self) -> Pool {
        Pool {
            shared: Arc::clone(&self.shared),
        }
    }

    /// What pickling stores: the pool, and the history as plain lists.
    pub(crate) fn reduce_state<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let l = self.synced(py)?;
        let state = PyDict::new(py);
        state.set_item("format", "ibps-learner/1")?;
        state.set_item("pool", l.pool().to_json())?;
        let history = self.history(py)?;
        for item in history.iter() {
            let d = item.cast::<PyDict>()?;
            if let Some(a) = d.get_item("features")? {
                d.set_item("features", a.call_method0("tolist")?)?;
            }
        }
        state.set_item("history", history)?;
        Ok(state)
    }
}
