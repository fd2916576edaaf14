//! `ibps.Mdp` and `ibps.gridworld_utility`.

use std::path::PathBuf;
use std::sync::Arc;

use ibps::rng::{role, stream};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::conversions::{
    behaviour_from, count_from, float_array, float_vector, floats_to_py, horizon_from, json_load,
    policy_from, policy_to_py, seed_from,
};
use crate::errors::{core_error, os_error, value_error};
use crate::native;

/// The most numbers of the dense state-feature table `Mdp.features` returns (800 MB).
const MAX_TABLE_NUMBERS: usize = 100_000_000;

/// The successors of one `(state, action)`: next states and their probabilities.
type Successors<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<f64>>);

/// A validated tabular MDP: states, actions, sparse transitions, a start distribution and state
/// features (one-hot by default). Immutable; it pickles and copies exactly.
///
/// Build one with `Mdp.load(path)` (an `ibps-mdp/1` file), `Mdp.gridworld()` (the paper's 5 x 5
/// grid), `Mdp.from_arrays(P, phi, start)` (numpy arrays), `Mdp.from_gymnasium(env)`
/// (FrozenLake, CliffWalking, Taxi, ...), `Mdp.from_json(text)` or `Mdp.from_dict(d)`.
#[pyclass(module = "ibps", frozen, eq, name = "Mdp")]
#[derive(Clone, PartialEq)]
pub struct Mdp {
    pub(crate) inner: Arc<ibps::Mdp>,
}

impl Mdp {
    pub(crate) fn new(inner: ibps::Mdp) -> Mdp {
        Mdp {
            inner: Arc::new(inner),
        }
    }
}

/// `mdp` with the feature table `features` (shape (S, D)), checked against the model's S states
/// (`states_from` names where they came from in the error).
fn with_feature_array(
    mdp: ibps::Mdp,
    features: &Bound<'_, PyAny>,
    states_from: &str,
) -> PyResult<ibps::Mdp> {
    let s = mdp.n_states();
    let (phi, fshape) = float_array("features", features, 2)?;
    if fshape[0] != s {
        return Err(value_error(format!(
            "features has {} rows, but {states_from} has {s} states",
            fshape[0]
        )));
    }
    let d = fshape[1];
    let table: Vec<Vec<f64>> = if d == 0 {
        vec![Vec::new(); s]
    } else {
        phi.chunks(d).map(<[f64]>::to_vec).collect()
    };
    mdp.with_features(&table).map_err(core_error)
}

/// Checks a utility's size against the horizon: the values Policy Iteration computes reach
/// `max |r(s)|` times the horizon (or `1 / (1 - gamma)`), which must stay a finite number.
fn check_reward_scale(reward: &[f64], gamma: f64, horizon: usize) -> PyResult<()> {
    let top = reward.iter().fold(0.0_f64, |m, r| m.max(r.abs()));
    let steps = if gamma < 1.0 {
        (1.0 / (1.0 - gamma)).min(horizon as f64)
    } else {
        horizon as f64
    };
    if !(top * steps * 1e6).is_finite() {
        return Err(value_error(format!(
            "utility: the state rewards reach {top:e}, too large for values over {horizon} steps \
             to stay finite; scale the utility down (the optimal policy does not depend on its scale)"
        )));
    }
    Ok(())
}

#[pymethods]
impl Mdp {
    /// Reads and validates an `ibps-mdp/1` file.
    ///
    /// Raises FileNotFoundError (an OSError) when the file is missing, ibps.InvalidInputError
    /// (a ValueError) naming the file and the place (state, action, index) when it is not a valid
    /// model.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Mdp> {
        native::call(py, move |_| Ok(ibps::mdp::load_mdp(&path)?)).map(Mdp::new)
    }

    /// Parses and validates an `ibps-mdp/1` JSON document.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Mdp> {
        native::quick(|| Ok(ibps::mdp::parse_mdp(text)?)).map(Mdp::new)
    }

    /// Validates an `ibps-mdp/1` document given as a dict (what `json.load` returns; numpy arrays
    /// and numbers are taken as lists and numbers). NaN or an infinity is reported with its
    /// place, as JSON has neither.
    #[staticmethod]
    fn from_dict(py: Python<'_>, document: &Bound<'_, PyAny>) -> PyResult<Mdp> {
        let text: String = py
            .import("ibps._documents")?
            .getattr("to_json")?
            .call1((document,))?
            .extract()?;
        Self::from_json(&text)
    }

    /// A model from arrays: `transitions[s, a, t]` the probability of `s -> t` under action `a`
    /// (shape `(S, A, S)`), `features` the state features (shape `(S, D)`; None: one-hot), and
    /// `start` the start state or its distribution (shape `(S,)`). Rows must sum to 1. Errors
    /// name the offending index, NaN and infinities included.
    #[staticmethod]
    #[pyo3(signature = (transitions, features = None, start = None, *, name = None, state_names = None, action_names = None))]
    fn from_arrays(
        transitions: &Bound<'_, PyAny>,
        features: Option<&Bound<'_, PyAny>>,
        start: Option<&Bound<'_, PyAny>>,
        name: Option<String>,
        state_names: Option<Vec<String>>,
        action_names: Option<Vec<String>>,
    ) -> PyResult<Mdp> {
        let (p, shape) = float_array("transitions", transitions, 3)?;
        let (s, a, t) = (shape[0], shape[1], shape[2]);
        if s == 0 || a == 0 || t != s {
            return Err(value_error(format!(
                "transitions must have shape (S, A, S), got ({s}, {a}, {t})"
            )));
        }
        if s > ibps::mdp::MAX_STATES {
            return Err(value_error(format!(
                "transitions: {s} states, more than the {} this engine handles",
                ibps::mdp::MAX_STATES
            )));
        }
        if let Some(i) = p.iter().position(|&x| x < 0.0) {
            let (si, ai, ti) = (i / (a * s), (i / s) % a, i % s);
            return Err(value_error(format!(
                "transitions[{si}, {ai}, {ti}]: probability {} is negative",
                p[i]
            )));
        }
        let rows: Vec<Vec<Vec<(usize, f64)>>> = (0..s)
            .map(|si| {
                (0..a)
                    .map(|ai| {
                        let row = &p[(si * a + ai) * s..(si * a + ai + 1) * s];
                        row.iter()
                            .enumerate()
                            .filter(|&(_, &x)| x > 0.0)
                            .map(|(ti, &x)| (ti, x))
                            .collect()
                    })
                    .collect()
            })
            .collect();
        let start: Vec<(usize, f64)> = match start {
            None => vec![(0, 1.0)],
            Some(v) if v.extract::<i64>().is_ok() => {
                let i: i64 = v.extract()?;
                match usize::try_from(i) {
                    Ok(i) if i < s => vec![(i, 1.0)],
                    _ => {
                        return Err(value_error(format!(
                            "start: state {i} out of range (0..{s})"
                        )));
                    }
                }
            }
            Some(v) => {
                let mu = float_vector("start", v, None)?;
                if mu.len() != s {
                    return Err(value_error(format!(
                        "start has length {}, expected {s} (one probability per state)",
                        mu.len()
                    )));
                }
                mu.into_iter()
                    .enumerate()
                    .filter(|&(_, x)| x != 0.0)
                    .collect()
            }
        };
        let mut mdp = ibps::Mdp::new(s, a, &rows, &start).map_err(core_error)?;
        if let Some(f) = features {
            mdp = with_feature_array(mdp, f, "transitions")?;
        }
        if state_names.is_some() || action_names.is_some() {
            mdp = mdp
                .with_names(state_names, action_names)
                .map_err(core_error)?;
        }
        if let Some(n) = name {
            mdp = mdp.with_name(n);
        }
        Ok(Mdp::new(mdp))
    }

    /// A rectangular grid world (the paper's 5 x 5 by default): actions up, down, left, right,
    /// stay; a move succeeds with probability `success`, else the robot stays; one-hot features,
    /// or with `nearness = decay` (in (0, 1), at most 400 cells) each cell described by its
    /// nearness to every cell, `decay ** d` (the web page's grid uses 0.5: docs/teach.md).
    #[staticmethod]
    #[pyo3(signature = (rows = 5, cols = 5, start = (2, 2), goal = (0, 4), success = 0.5, nearness = None))]
    fn gridworld(
        rows: usize,
        cols: usize,
        start: (usize, usize),
        goal: (usize, usize),
        success: f64,
        nearness: Option<f64>,
    ) -> PyResult<Mdp> {
        let g = ibps::GridWorld {
            rows,
            cols,
            start,
            goal,
            success,
        };
        native::quick(|| {
            Ok(match nearness {
                None => g.build()?,
                Some(decay) => g.build_nearness(decay)?,
            })
        })
        .map(Mdp::new)
    }

    /// Converts a gymnasium environment that exposes its model (`env.unwrapped.P`, as the
    /// toy-text ones do: FrozenLake, CliffWalking, Taxi). States reached by a terminating
    /// transition become absorbing, repeated successors are merged, the start distribution is the
    /// environment's `initial_state_distrib`; features are one-hot.
    ///
    /// `features` (shape (S, D), as in `from_arrays`) replaces the one-hot features: features
    /// that describe the task let a learner generalise across states (Taxi's 500 states, say).
    #[staticmethod]
    #[pyo3(signature = (env, features = None))]
    fn from_gymnasium(
        py: Python<'_>,
        env: &Bound<'_, PyAny>,
        features: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Mdp> {
        let text: String = py
            .import("ibps._gymnasium")?
            .getattr("mdp_document")?
            .call1((env,))?
            .extract()?;
        let mdp = Self::from_json(&text)?;
        match features {
            None => Ok(mdp),
            Some(f) => {
                let inner = Arc::unwrap_or_clone(mdp.inner);
                Ok(Mdp::new(with_feature_array(inner, f, "env.unwrapped.P")?))
            }
        }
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
        if s.saturating_mul(d) > MAX_TABLE_NUMBERS {
            return Err(value_error(format!(
                "the features of {s} states x D = {d} are more than the {MAX_TABLE_NUMBERS} \
                 numbers an array returned here may hold; use transitions() and the model's \
                 document (to_dict) instead"
            )));
        }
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
        state: i64,
        action: i64,
    ) -> PyResult<Successors<'py>> {
        let (state, action) = (count_from("state", state)?, count_from("action", action)?);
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
    #[pyo3(signature = (behaviour = None, horizon = 300, seed = None), text_signature = "($self, behaviour=None, horizon=300, seed=0)")]
    fn sample<'py>(
        &self,
        py: Python<'py>,
        behaviour: Option<&Bound<'py, PyAny>>,
        horizon: i64,
        seed: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let horizon = horizon_from("horizon", horizon)?;
        let seed = seed.map(|s| seed_from("seed", s)).transpose()?.unwrap_or(0);
        let b = behaviour_from(&self.inner, behaviour)?;
        let mdp = Arc::clone(&self.inner);
        let states = native::call(py, move |_| {
            let mut rng = stream(seed, &[role::WORLD]);
            Ok(ibps::mdp::sample_trajectory(&mdp, &b, horizon, &mut rng))
        })?;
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
        utility: &Bound<'py, PyAny>,
        gamma: f64,
        horizon: i64,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let w = float_vector("utility", utility, Some(self.inner.dim()))?;
        let horizon = horizon_from("horizon", horizon)?;
        let opts = ibps::SelectOptions {
            gamma,
            horizon,
            ..ibps::SelectOptions::default()
        };
        opts.validate().map_err(core_error)?;
        let reward = self.inner.reward(&w).map_err(core_error)?;
        check_reward_scale(&reward, gamma, horizon)?;
        let mdp = Arc::clone(&self.inner);
        let policy = native::call(py, move |_| {
            Ok(ibps::mdp::policy_iteration(&mdp, &reward, &opts.pi())?)
        })?;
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
        horizon: i64,
        normalize: bool,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let p = policy_from(&self.inner, policy)?;
        let horizon = horizon_from("horizon", horizon)?;
        let opts = ibps::SelectOptions {
            gamma,
            horizon,
            ..ibps::SelectOptions::default()
        };
        opts.validate().map_err(core_error)?;
        let mdp = Arc::clone(&self.inner);
        let u = native::call(py, move |_| {
            Ok(ibps::mdp::expected_features(
                &mdp, &p, gamma, horizon, normalize,
            ))
        })?;
        Ok(floats_to_py(py, u))
    }

    /// Pickling: the model's `ibps-mdp/1` document, which rebuilds it exactly.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let restore = py.import("ibps._persist")?.getattr("restore_mdp")?;
        (restore, (self.to_json()?,)).into_pyobject(py)
    }

    /// An `Mdp` is immutable: a copy shares the model.
    fn __copy__(&self) -> Mdp {
        self.clone()
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyDict>) -> Mdp {
        self.clone()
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
pub(crate) fn gridworld_utility<'py>(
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
    if rows.saturating_mul(cols) > ibps::mdp::MAX_STATES {
        return Err(value_error(format!(
            "a {rows} x {cols} grid has more than the {} states this engine handles",
            ibps::mdp::MAX_STATES
        )));
    }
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
