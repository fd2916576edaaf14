//! # ibps-py — the engine as a native Python module
//!
//! This crate is the extension module `ibps._ibps` of the Python package `ibps` (built by maturin
//! from `python/pyproject.toml`; the package re-exports everything here). It is a thin layer:
//!
//! - [`Mdp`] wraps [`ibps::Mdp`]: `ibps-mdp/1` files, the paper's grid world, conversion from
//!   gymnasium's toy-text environments (in Python, `ibps/_gymnasium.py`), sampling.
//! - [`Learner`] wraps [`ibps::Learner`]: `ask` / `features` / `tell`, the answer, `undo`. Every
//!   learner setting is a keyword named after the field of [`ibps::Settings`]; the conversion is
//!   generic over the settings' serde form, so a new setting needs no change here.
//! - `run` runs simulated sessions with the lab's own per-run code
//!   ([`ibps_lab::sweep::run_one`], the seeds of `ibps run`) and returns the rows of the JSON Lines
//!   records as Python dicts; `read_results` reads a results file.
//!
//! Long calls release the GIL (`Python::detach`). Errors become Python exceptions: I/O errors
//! `OSError` (a missing file `FileNotFoundError`, with the file named), invalid models,
//! settings or calls `ValueError` with the core's message (the one the CLI prints), wrong
//! argument types `TypeError`. Nothing here panics on user input.

use std::path::{Path, PathBuf};

use ibps::rng::{role, stream};
use ibps::{AgentNoise, Behaviour, Noise, Policy, Settings, Strategy, Verdict};
use ibps_lab::config::{PosteriorRecording, Setting};
use ibps_lab::world::World;
use ibps_lab::{EnvSpec, Plan};
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLike1};
use pyo3::exceptions::{PyOSError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};
use rayon::prelude::*;

/// The behaviour `ask()` returns for the first demonstration: act uniformly at random.
const UNIFORM_RANDOM: &str = "random";

// ---------------------------------------------------------------------------------------------
// Errors

/// An `OSError` built like Python's own, `OSError(errno, strerror, filename)`, which Python turns
/// into the matching subclass (`FileNotFoundError` for ENOENT, `PermissionError`, ...).
fn os_error(e: &std::io::Error, file: &str) -> PyErr {
    let text = e.to_string();
    match e.raw_os_error() {
        Some(errno) => {
            // Rust appends " (os error N)"; Python prints the number itself.
            let suffix = format!(" (os error {errno})");
            let strerror = text.strip_suffix(&suffix).unwrap_or(&text).to_string();
            PyOSError::new_err((errno, strerror, file.to_string()))
        }
        None => PyOSError::new_err(format!("{file}: {text}")),
    }
}

/// A core error as a Python exception: `OSError` for I/O, otherwise `ValueError` with the
/// message the CLI prints.
fn core_error(e: ibps::Error) -> PyErr {
    match &e {
        ibps::Error::File { file, source } => match &**source {
            ibps::Error::Io(io) => os_error(io, file),
            _ => PyValueError::new_err(e.to_string()),
        },
        ibps::Error::Io(io) => os_error(io, ""),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// A lab (anyhow) error: `OSError` when an I/O error is at its root, else `ValueError` with the
/// whole chain, as the CLI prints it on one line.
fn lab_error(e: anyhow::Error, file: &Path) -> PyErr {
    let io = e
        .chain()
        .find_map(|c| c.downcast_ref::<std::io::Error>())
        .map(|io| os_error(io, &file.display().to_string()));
    io.unwrap_or_else(|| PyValueError::new_err(format!("{e:#}")))
}

fn value_error(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

// ---------------------------------------------------------------------------------------------
// Conversions

/// A Python integer sequence (list, tuple, numpy integer array) as indices.
fn indices(what: &str, values: Vec<i64>) -> PyResult<Vec<usize>> {
    values
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            usize::try_from(v).map_err(|_| value_error(format!("{what}[{i}]: {v} is negative")))
        })
        .collect()
}

/// A policy given from Python, checked against the model.
fn policy_from(mdp: &ibps::Mdp, actions: Vec<i64>) -> PyResult<Policy> {
    let p = Policy(indices("policy", actions)?);
    p.check(mdp).map_err(core_error)?;
    Ok(p)
}

/// A behaviour given from Python: `None` or `"random"` for the uniformly random one, otherwise a
/// policy (one action per state).
fn behaviour_from(mdp: &ibps::Mdp, b: Option<&Bound<'_, PyAny>>) -> PyResult<Behaviour> {
    let Some(b) = b else {
        return Ok(Behaviour::UniformRandom);
    };
    if let Ok(s) = b.cast::<PyString>() {
        let s = s.to_cow()?;
        return if s == UNIFORM_RANDOM {
            Ok(Behaviour::UniformRandom)
        } else {
            Err(value_error(format!(
                "unknown behaviour `{s}`; expected \"{UNIFORM_RANDOM}\", None or a policy (one action per state)"
            )))
        };
    }
    let actions: Vec<i64> = b.extract().map_err(|_| {
        PyTypeError::new_err(
            "a behaviour is \"random\", None or a policy: a sequence of integer actions, one per state",
        )
    })?;
    Ok(Behaviour::Policy(policy_from(mdp, actions)?))
}

fn behaviour_to_py<'py>(py: Python<'py>, b: Behaviour) -> PyResult<Bound<'py, PyAny>> {
    Ok(match b {
        Behaviour::UniformRandom => PyString::new(py, UNIFORM_RANDOM).into_any(),
        Behaviour::Policy(p) => policy_to_py(py, &p).into_any(),
    })
}

fn policy_to_py<'py>(py: Python<'py>, p: &Policy) -> Bound<'py, PyArray1<i64>> {
    PyArray1::from_vec(py, p.0.iter().map(|&a| a as i64).collect())
}

fn floats_to_py<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_vec(py, v)
}

/// A Python scalar as JSON, for a setting whose default has the JSON type `like`.
fn json_setting(
    name: &str,
    v: &Bound<'_, PyAny>,
    like: &serde_json::Value,
) -> PyResult<serde_json::Value> {
    use serde_json::Value;
    let wrong = |want: &str| {
        PyTypeError::new_err(format!(
            "setting `{name}` must be {want}, got {}",
            v.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_else(|_| "another type".into())
        ))
    };
    if v.is_none() && matches!(like, Value::Array(_)) {
        return Ok(Value::Null);
    }
    Ok(match like {
        Value::Array(_) => {
            let xs: Vec<f64> = v
                .extract()
                .map_err(|_| wrong("None or a sequence of numbers"))?;
            if let Some(x) = xs.iter().find(|x| !x.is_finite()) {
                return Err(value_error(format!(
                    "invalid setting `{name}`: {x} is not finite"
                )));
            }
            Value::from(xs)
        }
        Value::Bool(_) => Value::Bool(v.extract::<bool>().map_err(|_| wrong("a bool"))?),
        Value::Number(n) if n.is_u64() => {
            if v.extract::<bool>().is_ok() && v.is_instance_of::<pyo3::types::PyBool>() {
                return Err(wrong("an integer"));
            }
            let x: i64 = v.extract().map_err(|_| wrong("an integer"))?;
            let x = u64::try_from(x)
                .map_err(|_| value_error(format!("invalid setting `{name}`: {x} is negative")))?;
            Value::from(x)
        }
        Value::Number(_) => {
            let x: f64 = v.extract().map_err(|_| wrong("a number"))?;
            serde_json::Number::from_f64(x)
                .map(Value::Number)
                .ok_or_else(|| {
                    value_error(format!("invalid setting `{name}`: {x} is not finite"))
                })?
        }
        _ => Value::String(v.extract::<String>().map_err(|_| wrong("a string"))?),
    })
}

/// Every setting's serde form, optional ones included (they are left out of a default
/// serialisation): the names the keywords may take, and the JSON type each expects.
fn setting_shapes() -> serde_json::Map<String, serde_json::Value> {
    let full = Settings {
        competence_prior: Some(ibps::noise::DEFAULT_COMPETENCE_PRIOR),
        cant_tell: 0.5,
        sampler: ibps::Sampler::Lanes,
        proposal: ibps::Proposal::Adaptive,
        ..Settings::default()
    };
    match serde_json::to_value(full).expect("settings serialise") {
        serde_json::Value::Object(m) => m,
        _ => unreachable!("Settings serialises as an object"),
    }
}

/// The learner settings named by keyword arguments, over the paper's defaults, validated.
///
/// The keywords are the fields of [`ibps::Settings`]: `agent_noise` (`"MODEL[:PARAM]"` or
/// `"MODEL:learn"`, as on the command line), `strategy` (its command-line name), the numbers,
/// `competence_prior` (`None` or `[lo, hi]`), and `rejuvenate` / `normalize` (the CLI's
/// `--no-rejuvenate` / `--no-normalize`).
fn settings_from(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Settings> {
    let defaults = serde_json::to_value(Settings::default()).expect("settings serialise");
    let serde_json::Value::Object(mut fields) = defaults else {
        unreachable!("Settings serialises as an object")
    };
    let shapes = setting_shapes();
    let mut agent_noise: Option<AgentNoise> = None;
    if let Some(kwargs) = kwargs {
        for (k, v) in kwargs.iter() {
            let name: String = k.extract()?;
            let Some(like) = shapes.get(&name) else {
                let known: Vec<&str> = shapes.keys().map(String::as_str).collect();
                return Err(PyTypeError::new_err(format!(
                    "unexpected keyword argument `{name}`; the learner settings are {}",
                    known.join(", ")
                )));
            };
            let value = match name.as_str() {
                "agent_noise" => {
                    let s: String = v.extract().map_err(|_| {
                        PyTypeError::new_err("agent_noise is a string MODEL, MODEL:PARAM or MODEL:learn, as in \"ridge-integrated:0.25\"")
                    })?;
                    let spec: AgentNoise = s.parse().map_err(core_error)?;
                    agent_noise = Some(spec);
                    serde_json::to_value(spec.noise).expect("noise serialises")
                }
                "strategy" => {
                    let s: String = v.extract().map_err(|_| {
                        PyTypeError::new_err("strategy is a string, as in \"eus\" or \"thompson\"")
                    })?;
                    let strategy: Strategy = s.parse().map_err(core_error)?;
                    serde_json::to_value(strategy).expect("strategy serialises")
                }
                _ => json_setting(&name, &v, like)?,
            };
            fields.insert(name, value);
        }
    }
    let mut settings: Settings = serde_json::from_value(serde_json::Value::Object(fields))
        .map_err(|e| value_error(format!("invalid settings: {e}")))?;
    if let Some(spec) = agent_noise
        && spec.learn
    {
        // As on the command line: `MODEL:learn` learns the parameter (an explicit prior range kept).
        settings.set_agent_noise(spec);
    }
    settings.validate().map_err(core_error)?;
    Ok(settings)
}

/// `json.loads` of each text.
fn json_loads<'py>(py: Python<'py>, texts: &[String]) -> PyResult<Bound<'py, PyList>> {
    let loads = py.import("json")?.getattr("loads")?;
    let items = texts
        .iter()
        .map(|t| loads.call1((t.as_str(),)))
        .collect::<PyResult<Vec<_>>>()?;
    PyList::new(py, items)
}

fn json_load<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.getattr("loads")?.call1((text,))
}

// ---------------------------------------------------------------------------------------------
// Mdp

/// The successors of one `(state, action)`: next states and their probabilities.
type Successors<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<f64>>);

/// A validated tabular MDP: states, actions, sparse transitions, a start distribution and state
/// features (one-hot by default).
///
/// Build one with `Mdp.load(path)` (an `ibps-mdp/1` file), `Mdp.gridworld()` (the paper's 5 x 5
/// grid), `Mdp.from_gymnasium(env)` (FrozenLake, CliffWalking, Taxi, ...), `Mdp.from_json(text)`
/// or `Mdp.from_dict(d)`.
#[pyclass(module = "ibps", frozen, eq, name = "Mdp")]
#[derive(Clone, PartialEq)]
pub struct Mdp {
    inner: ibps::Mdp,
}

#[pymethods]
impl Mdp {
    /// Reads and validates an `ibps-mdp/1` file.
    ///
    /// Raises FileNotFoundError (an OSError) when the file is missing, ValueError naming the
    /// file and the place (state, action, index) when it is not a valid model.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Mdp> {
        let inner = py
            .detach(|| ibps::mdp::load_mdp(&path))
            .map_err(core_error)?;
        Ok(Mdp { inner })
    }

    /// Parses and validates an `ibps-mdp/1` JSON document.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Mdp> {
        let inner = ibps::mdp::parse_mdp(text).map_err(core_error)?;
        Ok(Mdp { inner })
    }

    /// Validates an `ibps-mdp/1` document given as a dict (what `json.load` returns).
    #[staticmethod]
    fn from_dict(py: Python<'_>, document: &Bound<'_, PyAny>) -> PyResult<Mdp> {
        let text: String = py
            .import("json")?
            .getattr("dumps")?
            .call1((document,))?
            .extract()?;
        Self::from_json(&text)
    }

    /// A rectangular grid world (the paper's 5 x 5 by default): actions up, down, left, right,
    /// stay; a move succeeds with probability `success`, else the robot stays; one-hot features.
    #[staticmethod]
    #[pyo3(signature = (rows = 5, cols = 5, start = (2, 2), goal = (0, 4), success = 0.5))]
    fn gridworld(
        rows: usize,
        cols: usize,
        start: (usize, usize),
        goal: (usize, usize),
        success: f64,
    ) -> PyResult<Mdp> {
        let g = ibps::GridWorld {
            rows,
            cols,
            start,
            goal,
            success,
        };
        Ok(Mdp {
            inner: g.build().map_err(core_error)?,
        })
    }

    /// Converts a gymnasium environment that exposes its model (`env.unwrapped.P`, as the
    /// toy-text ones do: FrozenLake, CliffWalking, Taxi). States reached by a terminating
    /// transition become absorbing, repeated successors are merged, the start distribution is the
    /// environment's `initial_state_distrib`; features are one-hot.
    #[staticmethod]
    fn from_gymnasium(py: Python<'_>, env: &Bound<'_, PyAny>) -> PyResult<Mdp> {
        let text: String = py
            .import("ibps._gymnasium")?
            .getattr("mdp_document")?
            .call1((env,))?
            .extract()?;
        Self::from_json(&text)
    }

    /// The model as an `ibps-mdp/1` JSON document.
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string(&ibps::mdp::MdpFile::from_mdp(&self.inner))
            .map_err(|e| value_error(e.to_string()))
    }

    /// The model as an `ibps-mdp/1` document (a dict).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_load(py, &self.to_json()?)
    }

    /// Writes the model as an `ibps-mdp/1` file (which `Mdp.load` and `ibps run --mdp` read).
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let text = self.to_json()? + "\n";
        py.detach(|| std::fs::write(&path, text))
            .map_err(|e| os_error(&e, &path.display().to_string()))
    }

    /// Number of states.
    #[getter]
    fn num_states(&self) -> usize {
        self.inner.n_states()
    }

    /// Number of actions.
    #[getter]
    fn num_actions(&self) -> usize {
        self.inner.n_actions()
    }

    /// Feature dimension `D` (the number of states for one-hot features).
    #[getter]
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    /// The model's name (may be empty).
    #[getter]
    fn name(&self) -> &str {
        self.inner.name()
    }

    /// State names, if the model has them.
    #[getter]
    fn state_names(&self) -> Option<Vec<String>> {
        self.inner.state_names().map(<[String]>::to_vec)
    }

    /// Action names, if the model has them.
    #[getter]
    fn action_names(&self) -> Option<Vec<String>> {
        self.inner.action_names().map(<[String]>::to_vec)
    }

    /// The start distribution, as `(state, probability)` pairs.
    #[getter]
    fn start(&self) -> Vec<(usize, f64)> {
        self.inner.start().to_vec()
    }

    /// The state features as a `num_states x dim` array.
    #[getter]
    fn features<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (s, d) = (self.inner.n_states(), self.inner.dim());
        let mut data = Vec::with_capacity(s * d);
        for state in 0..s {
            let mut visit = vec![0.0; s];
            visit[state] = 1.0;
            data.extend(self.inner.features_of_visits(&visit, false));
        }
        let array = numpy::ndarray::Array2::from_shape_vec((s, d), data)
            .expect("one row of dim numbers per state");
        Ok(PyArray2::from_owned_array(py, array))
    }

    /// The successors of `(state, action)`: `(next_states, probabilities)` as arrays.
    fn transitions<'py>(
        &self,
        py: Python<'py>,
        state: usize,
        action: usize,
    ) -> PyResult<Successors<'py>> {
        let (s, a) = (self.inner.n_states(), self.inner.n_actions());
        if state >= s || action >= a {
            return Err(value_error(format!(
                "({state}, {action}) is outside the model's {s} states x {a} actions"
            )));
        }
        let (next, prob) = self.inner.transitions(state, action);
        Ok((
            PyArray1::from_vec(py, next.iter().map(|&x| x as i64).collect()),
            PyArray1::from_vec(py, prob.to_vec()),
        ))
    }

    /// A trajectory of `horizon` states `s_0 ... s_{H-1}` of `behaviour` (None or "random": a
    /// fresh uniform action at every step; otherwise a policy, one action per state), as an
    /// integer array. `seed` names the world's random stream, as in a session with that seed.
    #[pyo3(signature = (behaviour = None, horizon = 300, seed = 0))]
    fn sample<'py>(
        &self,
        py: Python<'py>,
        behaviour: Option<&Bound<'py, PyAny>>,
        horizon: usize,
        seed: u64,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        if horizon == 0 {
            return Err(value_error("horizon must be at least 1"));
        }
        let b = behaviour_from(&self.inner, behaviour)?;
        let states = py.detach(|| {
            let mut rng = stream(seed, &[role::WORLD]);
            ibps::mdp::sample_trajectory(&self.inner, &b, horizon, &mut rng)
        });
        Ok(PyArray1::from_vec(
            py,
            states.into_iter().map(|s| s as i64).collect(),
        ))
    }

    /// The optimal policy for the state reward `<utility, phi(s)>` (Policy Iteration), as an
    /// integer array.
    #[pyo3(signature = (utility, gamma = 0.95, horizon = 300))]
    fn optimal_policy<'py>(
        &self,
        py: Python<'py>,
        utility: PyArrayLike1<'py, f64, AllowTypeChange>,
        gamma: f64,
        horizon: usize,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let w = utility.as_array().to_vec();
        let opts = ibps::SelectOptions {
            gamma,
            horizon,
            ..ibps::SelectOptions::default()
        };
        opts.validate().map_err(core_error)?;
        let policy = py
            .detach(|| {
                let reward = self.inner.reward(&w)?;
                ibps::mdp::policy_iteration(&self.inner, &reward, &opts.pi())
            })
            .map_err(core_error)?;
        Ok(policy_to_py(py, &policy))
    }

    /// The expected (normalised) feature vector `u_bar` of a policy from the start distribution
    /// over `horizon` steps; `<w, u_bar>` is the policy's utility under `w`.
    #[pyo3(signature = (policy, gamma = 0.95, horizon = 300, normalize = true))]
    fn expected_features<'py>(
        &self,
        py: Python<'py>,
        policy: Vec<i64>,
        gamma: f64,
        horizon: usize,
        normalize: bool,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let p = policy_from(&self.inner, policy)?;
        let opts = ibps::SelectOptions {
            gamma,
            horizon,
            ..ibps::SelectOptions::default()
        };
        opts.validate().map_err(core_error)?;
        let u =
            py.detach(|| ibps::mdp::expected_features(&self.inner, &p, gamma, horizon, normalize));
        Ok(floats_to_py(py, u))
    }

    fn __repr__(&self) -> String {
        format!(
            "Mdp(name={:?}, num_states={}, num_actions={}, dim={})",
            self.inner.name(),
            self.inner.n_states(),
            self.inner.n_actions(),
            self.inner.dim()
        )
    }
}

/// The paper's grid-world utility `w*(s) ~ 2^-d(s)`, `d` the Manhattan distance to the goal,
/// unit-normalised (or, with `goal_only`, the unit vector on the goal cell).
#[pyfunction]
#[pyo3(signature = (rows = 5, cols = 5, goal = (0, 4), goal_only = false))]
fn gridworld_utility<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    goal: (usize, usize),
    goal_only: bool,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let g = ibps::GridWorld {
        rows,
        cols,
        goal,
        ..ibps::GridWorld::paper()
    };
    if rows == 0 || cols == 0 || goal.0 >= rows || goal.1 >= cols {
        return Err(value_error(format!(
            "the goal {goal:?} is outside a {rows} x {cols} grid"
        )));
    }
    Ok(floats_to_py(
        py,
        if goal_only {
            g.goal_only_utility()
        } else {
            g.true_utility()
        },
    ))
}

// ---------------------------------------------------------------------------------------------
// Learner

/// The IBPS learner for one tabular model: it says what to demonstrate (`ask`), takes the
/// demonstration's features and the expert's verdict (`tell`), and answers with the policy that
/// maximises the posterior expected utility (`best_policy`).
///
/// `Learner(mdp, seed=0, **settings)`: every setting of the command line is a keyword, named as
/// in `ibps run --help` with underscores (`agent_noise="ridge-integrated:0.25"` or `"MODEL:learn"`, `strategy="eus"`,
/// `particles=10000`, `ess_ratio=5.0`, `thin=500`, `d_min=0.4`, `d_max=3.0`, `chains=1`,
/// `rejuvenate=True`, `competence_prior=None`, `cant_tell=0.0`, `restarts=50`, `k_max=20`, `samples=10`, `horizon=300`, `gamma=0.95`,
/// `normalize=True`); the defaults are the paper's. The same seed and the same verdicts give the
/// same learner.
#[pyclass(module = "ibps", name = "Learner")]
pub struct Learner {
    inner: ibps::Learner,
}

#[pymethods]
impl Learner {
    #[new]
    #[pyo3(signature = (mdp, *, seed = 0, **settings))]
    fn new(mdp: &Mdp, seed: u64, settings: Option<&Bound<'_, PyDict>>) -> PyResult<Learner> {
        let settings = settings_from(settings)?;
        let inner = ibps::Learner::new(mdp.inner.clone(), settings, seed).map_err(core_error)?;
        Ok(Learner { inner })
    }

    /// What to demonstrate next: `"random"` (a uniformly random behaviour) for the first
    /// demonstration, then a policy (an integer array, one action per state). Changes nothing:
    /// asking twice gives the same answer.
    fn ask<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let b = py.detach(|| self.inner.ask()).map_err(core_error)?;
        behaviour_to_py(py, b)
    }

    /// The feature vector `u` of a trajectory of model states (with the session's gamma and
    /// normalisation).
    fn features<'py>(
        &self,
        py: Python<'py>,
        states: Vec<i64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let states = indices("states", states)?;
        let u = self.inner.features(&states).map_err(core_error)?;
        Ok(floats_to_py(py, u))
    }

    /// Records a demonstration's features and the verdict on it against the best so far: None
    /// for the first demonstration, then "better", "worse" or "cant_tell". Returns None for the
    /// first demonstration and for "cant_tell", otherwise what the posterior update did
    /// (`{"ess", "rejuvenated", "degenerate"}`). On an error the learner is unchanged.
    #[pyo3(signature = (features, verdict = None))]
    fn tell<'py>(
        &mut self,
        py: Python<'py>,
        features: PyArrayLike1<'py, f64, AllowTypeChange>,
        verdict: Option<&str>,
    ) -> PyResult<Option<Bound<'py, PyDict>>> {
        let verdict = verdict
            .map(|v| v.parse::<Verdict>().map_err(value_error))
            .transpose()?;
        let u = features.as_array().to_vec();
        let inner = &mut self.inner;
        let report = py.detach(|| inner.tell(&u, verdict)).map_err(core_error)?;
        report
            .map(|r| {
                let d = PyDict::new(py);
                d.set_item("ess", r.ess)?;
                d.set_item("rejuvenated", r.rejuvenated)?;
                d.set_item("degenerate", r.degenerate)?;
                Ok(d)
            })
            .transpose()
    }

    /// Removes the last verdict and its demonstration: the learner becomes exactly the one it
    /// was before that `tell` (it is rebuilt by replaying the earlier ones). ValueError when there
    /// is no verdict to undo.
    fn undo(&mut self, py: Python<'_>) -> PyResult<()> {
        let mut history = self.inner.history();
        if history.len() < 2 {
            return Err(value_error(
                "nothing to undo: the learner has no verdict yet",
            ));
        }
        history.pop();
        let l = &self.inner;
        let rebuilt = py
            .detach(|| ibps::Learner::replay(l.mdp().clone(), *l.settings(), l.seed(), &history))
            .map_err(core_error)?;
        self.inner = rebuilt;
        Ok(())
    }

    /// The current answer: the policy maximising the posterior expected utility, as an integer
    /// array (one action per state).
    fn best_policy<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let p = py.detach(|| self.inner.best_policy());
        policy_to_py(py, &p)
    }

    /// The posterior mean utility `w_bar` (a float array of length `dim`).
    fn posterior_mean<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        floats_to_py(py, self.inner.posterior_mean())
    }

    /// The expected feature vector `u_bar` of a policy under the session's horizon, gamma and
    /// normalisation.
    fn expected_features<'py>(
        &self,
        py: Python<'py>,
        policy: Vec<i64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let p = policy_from(self.inner.mdp(), policy)?;
        Ok(floats_to_py(py, self.inner.expected_features(&p)))
    }

    /// The effective sample size of the particles, `1 / sum w_i^2`.
    #[getter]
    fn ess(&self) -> f64 {
        self.inner.posterior().ess()
    }

    /// Judgments so far ("better" or "worse" verdicts; "cant_tell" adds none).
    #[getter]
    fn n_judgments(&self) -> usize {
        self.inner.archive().judgments.len()
    }

    /// Demonstrations told so far, the first included.
    #[getter]
    fn n_demonstrations(&self) -> usize {
        self.inner.n_demonstrations()
    }

    /// The verdicts so far, in order ("better", "worse", "cant_tell").
    #[getter]
    fn verdicts(&self) -> Vec<&'static str> {
        self.inner
            .archive()
            .verdicts
            .iter()
            .map(|v| match v {
                Verdict::Better => "better",
                Verdict::Worse => "worse",
                Verdict::CantTell => "cant_tell",
            })
            .collect()
    }

    /// The best-so-far demonstration's features, once there is one.
    #[getter]
    fn u_best<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.inner.u_best().map(|u| floats_to_py(py, u.to_vec()))
    }

    /// The seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed()
    }

    /// Every setting, as a dict (the form of the results header's `learner`).
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text = serde_json::to_string(self.inner.settings()).expect("settings serialise");
        json_load(py, &text)
    }

    /// The model the learner plans with.
    #[getter]
    fn mdp(&self) -> Mdp {
        Mdp {
            inner: self.inner.mdp().clone(),
        }
    }

    /// The names of the learner settings that `Learner(...)` and `ibps.run(...)` take as keywords.
    #[staticmethod]
    fn setting_names() -> Vec<String> {
        setting_shapes().keys().cloned().collect()
    }

    fn __repr__(&self) -> String {
        format!(
            "Learner(mdp={:?}, seed={}, n_demonstrations={}, n_judgments={}, ess={:.1})",
            self.inner.mdp().name(),
            self.inner.seed(),
            self.inner.n_demonstrations(),
            self.inner.archive().judgments.len(),
            self.inner.posterior().ess()
        )
    }
}

// ---------------------------------------------------------------------------------------------
// Simulated sessions and results files

/// Runs seeded IBPS sessions against a simulated expert and returns the records: one dict per
/// run and interaction, with the fields of the JSON Lines rows that `ibps run` writes (`setting`,
/// `run`, `seed`, `interaction`, `true_utility`, `optimal_true_utility`, `expert_error`,
/// `verdict`, `ess`, `rejuvenated`, `select_ms`, `update_ms`, and `posterior_mean` for the runs
/// that record it), in the order (run, interaction); `pandas.DataFrame(rows)` takes them as they
/// are.
///
/// With `mdp=None` the environment is the paper's grid world and its true utility; otherwise
/// `utility` (the expert's true utility, a vector of length `mdp.dim`, normalised here) is
/// required. Run `r` uses the seed `ibps run --seed SEED` gives it, so the same arguments give the
/// same rows as the command with the same flags (`timing=False` is `--no-timing`). Runs go in
/// parallel on `threads` threads (default: one per core) with the GIL released; the results do
/// not depend on the number of threads. The learner settings are keywords, as for `Learner`.
#[pyfunction]
#[pyo3(signature = (
    mdp = None, utility = None, *, runs = 1, interactions = 60, seed = 0,
    expert_noise = "ridge-integrated:0.25", setting = None, posterior_all = false,
    timing = true, threads = None, **settings
))]
#[allow(clippy::too_many_arguments)]
fn run<'py>(
    py: Python<'py>,
    mdp: Option<&Mdp>,
    utility: Option<PyArrayLike1<'py, f64, AllowTypeChange>>,
    runs: usize,
    interactions: usize,
    seed: u64,
    expert_noise: &str,
    setting: Option<String>,
    posterior_all: bool,
    timing: bool,
    threads: Option<usize>,
    settings: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyList>> {
    let learner = settings_from(settings)?;
    if runs == 0 {
        return Err(value_error("runs must be at least 1"));
    }
    if threads == Some(0) {
        return Err(value_error("threads must be at least 1"));
    }
    let expert_noise: Noise = expert_noise.parse().map_err(core_error)?;
    let world = match (mdp, utility) {
        (None, None) => EnvSpec::default()
            .build(Path::new("."))
            .map_err(|e| value_error(format!("{e:#}")))?,
        (None, Some(_)) => return Err(value_error("utility needs mdp")),
        (Some(_), None) => {
            return Err(value_error(
                "a simulated run on an mdp needs the expert's true utility",
            ));
        }
        (Some(m), Some(u)) => {
            let model = m.inner.clone();
            let w_star = ibps::sphere::unit(&u.as_array().to_vec(), model.dim(), "utility")
                .map_err(core_error)?;
            let name = model.name().to_string();
            World::from_model(model, w_star, name)
                .map_err(|e| PyValueError::new_err(format!("{e:#}")))?
        }
    };
    let label =
        setting.unwrap_or_else(|| format!("ME={} MA={}", expert_noise, learner.agent_noise_spec()));
    let plan = Plan {
        seed,
        runs,
        interactions,
        posterior: if posterior_all {
            PosteriorRecording::All
        } else {
            PosteriorRecording::FirstRun
        },
        record: Default::default(),
        settings: vec![Setting {
            label,
            environment: EnvSpec::default(),
            teacher: ibps::TeacherSpec::Noisy {
                noise: expert_noise,
            },
            learner,
        }],
        base_dir: PathBuf::from("."),
    };
    let lines = py
        .detach(|| -> anyhow::Result<Vec<String>> {
            let work = || {
                (0..runs)
                    .into_par_iter()
                    .map(|r| {
                        ibps_lab::sweep::run_one(
                            &plan,
                            &plan.settings[0],
                            &world,
                            r,
                            timing,
                            &|_| {},
                        )
                        .map_err(|e| e.context(format!("run {r}")))
                    })
                    .collect::<anyhow::Result<Vec<_>>>()
            };
            let per_run = match threads {
                Some(n) => rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()?
                    .install(work)?,
                None => work()?,
            };
            per_run
                .into_iter()
                .flatten()
                .map(|row| row.to_line())
                .collect()
        })
        .map_err(|e| value_error(format!("{e:#}")))?;
    json_loads(py, &lines)
}

/// Reads a results file (`ibps-results/1` JSON Lines, as `ibps run` and `ibps sweep` write) and
/// returns its rows as dicts, in file order. With `header=True`, returns `(header, rows)`.
#[pyfunction]
#[pyo3(signature = (path, *, header = false))]
fn read_results<'py>(py: Python<'py>, path: PathBuf, header: bool) -> PyResult<Bound<'py, PyAny>> {
    let file = py
        .detach(|| ibps_lab::ResultsFile::read(&path))
        .map_err(|e| lab_error(e, &path))?;
    let texts: Vec<String> = file.lines.into_iter().map(|l| l.text).collect();
    let rows = json_loads(py, &texts)?;
    if header {
        let h = serde_json::to_string(&file.header).map_err(|e| value_error(e.to_string()))?;
        Ok((json_load(py, &h)?, rows).into_pyobject(py)?.into_any())
    } else {
        Ok(rows.into_any())
    }
}

/// Lemma 1's constant `L_N(M) = M / 19.6433` of the ridge-integrated noise model.
#[pyfunction]
fn lemma1_constant(m: f64) -> PyResult<f64> {
    if !(m.is_finite() && m > 0.0) {
        return Err(value_error(format!(
            "M must be finite and positive, got {m}"
        )));
    }
    Ok(ibps::lemma1_constant(m))
}

/// The native part of the `ibps` package.
#[pymodule]
fn _ibps(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Mdp>()?;
    m.add_class::<Learner>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(read_results, m)?)?;
    m.add_function(wrap_pyfunction!(gridworld_utility, m)?)?;
    m.add_function(wrap_pyfunction!(lemma1_constant, m)?)?;
    m.add("UNIFORM_RANDOM", UNIFORM_RANDOM)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
