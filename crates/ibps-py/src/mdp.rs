//! `ibps.Mdp` and `ibps.gridworld_utility`.

use std::path::PathBuf;

use ibps::rng::{role, stream};
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLike1};
use pyo3::prelude::*;

use crate::conversions::{behaviour_from, floats_to_py, json_load, policy_from, policy_to_py};
use crate::errors::{core_error, os_error, value_error};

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
    pub(crate) inner: ibps::Mdp,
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
