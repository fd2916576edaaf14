//! `ibps.Learner`: the ask / tell engine.

use ibps::Verdict;
use numpy::{AllowTypeChange, PyArray1, PyArrayLike1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::conversions::{
    behaviour_to_py, floats_to_py, indices, json_load, policy_from, policy_to_py, setting_shapes,
    settings_from,
};
use crate::errors::{core_error, value_error};
use crate::mdp::Mdp;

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
