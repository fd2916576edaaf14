//! `ibps.Learner`: the ask / tell engine.
//!
//! The core learner sits behind a mutex, as an `Arc` that every call reads and a successful
//! `tell` replaces: a learner used from several threads serialises its calls (and is never "Already
//! borrowed"), a long call runs on a snapshot off the interpreter's thread (so Ctrl-C returns at
//! once and leaves the learner as it was), and a copy shares the snapshot until one of them is
//! told something.

use std::sync::{Arc, Mutex};

use ibps::{Settings, ValidSettings, Verdict};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use crate::conversions::{
    behaviour_to_py, float_vector, floats_to_py, indices, policy_from, policy_to_py, seed_from,
    setting_shapes, settings_from, settings_to_py, type_name,
};
use crate::errors::{Failure, Kind, error, type_error, value_error};
use crate::mdp::Mdp;
use crate::native;
use crate::pool::{Pool, PoolState};

/// The model of a learner's first argument, or a `TypeError` that says what it takes.
fn mdp_of<'py>(world: &Bound<'py, PyAny>) -> PyResult<Bound<'py, Mdp>> {
    world.cast::<Mdp>().cloned().map_err(|_| {
        type_error(format!(
            "a learner is taught over an ibps.Mdp or an ibps.Pool, got {}",
            type_name(world)
        ))
    })
}

/// A verdict's name in Python.
pub(crate) fn verdict_name(v: Verdict) -> &'static str {
    match v {
        Verdict::Better => "better",
        Verdict::Worse => "worse",
        Verdict::CantTell => "cant_tell",
    }
}

/// What a posterior update did, as `tell` returns it: `{"ess", "rejuvenated", "degenerate"}`.
pub(crate) fn report_to_py(
    py: Python<'_>,
    r: ibps::posterior::UpdateReport,
) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("ess", r.ess)?;
    d.set_item("rejuvenated", r.rejuvenated)?;
    d.set_item("degenerate", r.degenerate)?;
    Ok(d)
}

pub(crate) fn verdict_from(v: Option<&str>) -> PyResult<Option<Verdict>> {
    v.map(|v| v.parse::<Verdict>().map_err(value_error))
        .transpose()
}

/// A choice from Python: the 0-based index of a new demonstration, `"kept"` or `"cant_tell"`.
fn choice_from(choice: &Bound<'_, PyAny>) -> PyResult<ibps::Choice> {
    if let Ok(s) = choice.extract::<String>() {
        return match s.as_str() {
            "kept" => Ok(ibps::Choice::Kept),
            "cant_tell" => Ok(ibps::Choice::CantTell),
            other => Err(value_error(format!(
                "unknown choice {other:?}; expected the 0-based index of a new demonstration, \
                 \"kept\" or \"cant_tell\""
            ))),
        };
    }
    if choice.is_instance_of::<pyo3::types::PyBool>() {
        return Err(type_error("choice: a bool is not an index"));
    }
    match choice.extract::<i64>() {
        Ok(j) if j >= 0 => Ok(ibps::Choice::New(j as usize)),
        Ok(j) => Err(value_error(format!(
            "choice {j}: the index of a new demonstration is 0 or more"
        ))),
        Err(_) => Err(type_error(format!(
            "choice must be the 0-based index of a new demonstration, \"kept\" or \"cant_tell\", got {}",
            type_name(choice)
        ))),
    }
}

/// What a Python learner holds.
#[derive(Clone)]
struct State {
    learner: Arc<ibps::Learner>,
    /// The states of each demonstration, when they are known (given to `features` just before
    /// its `tell`, or in the history a learner was replayed from).
    states: Vec<Option<Vec<usize>>>,
    /// The last `features(states)` call: its states and result.
    last_features: Option<(Vec<usize>, Vec<f64>)>,
}

/// One demonstration of a history: its features, the verdict on it, its states if known.
type Demo = (Vec<f64>, Option<Verdict>, Option<Vec<usize>>);

/// A history (what `Learner.history()` returns, or pairs `(features, verdict)`) from Python.
fn history_from(history: &Bound<'_, PyAny>, dim: usize) -> PyResult<Vec<Demo>> {
    let mut demos = Vec::new();
    for (i, item) in history.try_iter()?.enumerate() {
        let item = item?;
        let what = format!("history[{i}]");
        let (u, v, s) = if let Ok(d) = item.cast::<PyDict>() {
            let u = d
                .get_item("features")?
                .ok_or_else(|| value_error(format!("{what} has no \"features\"")))?;
            (u, d.get_item("verdict")?, d.get_item("states")?)
        } else if let Ok(t) = item.extract::<(Bound<'_, PyAny>, Bound<'_, PyAny>)>() {
            (t.0, Some(t.1), None)
        } else {
            return Err(type_error(format!(
                "{what} must be a dict with \"features\" and \"verdict\" (as Learner.history() \
                 gives) or a pair (features, verdict), got {}",
                type_name(&item)
            )));
        };
        let u = float_vector(&format!("{what}[\"features\"]"), &u, Some(dim))?;
        let v: Option<String> = match v {
            Some(v) if !v.is_none() => Some(v.extract().map_err(|_| {
                type_error(format!(
                    "{what}: a verdict is \"better\", \"worse\", \"cant_tell\" or None"
                ))
            })?),
            _ => None,
        };
        let v = verdict_from(v.as_deref())?;
        let s = match s {
            Some(s) if !s.is_none() => Some(indices(
                &format!("{what}[\"states\"]"),
                s.extract::<Vec<i64>>()?,
            )?),
            _ => None,
        };
        demos.push((u, v, s));
    }
    Ok(demos)
}

/// The IBPS learner for one tabular model: it says what to demonstrate (`ask`), takes the
/// demonstration's features and the expert's verdict (`tell`), and answers with the policy that
/// maximises the posterior expected utility (`best_policy`).
///
/// `Learner(mdp, seed=0, **settings)`: every setting of the command line is a keyword, named as
/// in `ibps run --help` with underscores (`agent_noise="ridge-integrated:0.25"` or `"MODEL:learn"`, `strategy="eus"`,
/// `particles=1000`, `ess_ratio=5.0`, `thin=50`, `d_min=0.4`, `d_max=3.0`, `chains=1`,
/// `rejuvenate=True`, `competence_prior=None`, `cant_tell=0.5`, `lapse=0.0`, `restarts=20`, `k_max=20`, `samples=10`, `no_dead_ends=True`, `cant_tell_newer=True`, `feature_candidates=False`, `horizon=300`, `gamma` (fitted to the horizon when not given: `max(0.95, 1 - 1/H)`),
/// `normalize=True`); the defaults are made for people, and `preset="paper"` gives the paper's. The same seed and the same verdicts give the
/// same learner: `Learner.replay(mdp, learner.history(), seed=learner.seed, **learner.settings)`
/// rebuilds it bit for bit, and so do pickling and `copy.deepcopy`.
///
/// Calls from several threads are serialised by a lock. Ctrl-C interrupts every long call
/// (`KeyboardInterrupt`), leaving the learner as it was.
#[pyclass(module = "ibps", name = "Learner", frozen)]
pub struct Learner {
    side: Side,
}

/// What a learner is taught over.
enum Side {
    /// A tabular model.
    Mdp(Mutex<State>),
    /// A pool of candidate behaviours.
    Pool(Mutex<PoolState>),
}

impl Learner {
    fn from_state(state: State) -> Learner {
        Learner {
            side: Side::Mdp(Mutex::new(state)),
        }
    }

    fn from_pool(state: PoolState) -> Learner {
        Learner {
            side: Side::Pool(Mutex::new(state)),
        }
    }

    /// The tabular side, or a `TypeError` naming `what` for a learner over a pool.
    fn mdp_state(&self, what: &str) -> PyResult<&Mutex<State>> {
        match &self.side {
            Side::Mdp(s) => Ok(s),
            Side::Pool(_) => Err(type_error(format!(
                "{what} is for a learner over a tabular model; this learner is over a pool \
                 (its answer is best(), a candidate's index)"
            ))),
        }
    }

    fn pool_state(&self) -> Option<&Mutex<PoolState>> {
        match &self.side {
            Side::Pool(p) => Some(p),
            Side::Mdp(_) => None,
        }
    }

    fn snapshot(&self, py: Python<'_>) -> PyResult<Arc<ibps::Learner>> {
        Ok(Arc::clone(
            &native::lock(py, self.mdp_state("this call")?)?.learner,
        ))
    }

    /// `f` of what the learner believes and its settings, for either kind of learner.
    fn belief<T>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&ibps::belief::Belief, &Settings) -> T,
    ) -> PyResult<T> {
        match &self.side {
            Side::Mdp(s) => {
                let l = Arc::clone(&native::lock(py, s)?.learner);
                Ok(f(l.belief(), l.settings()))
            }
            Side::Pool(p) => {
                let l = native::lock(py, p)?.synced(py)?;
                Ok(f(l.belief(), l.settings()))
            }
        }
    }

    /// Builds a learner and replays `demos` into it, off the interpreter's thread.
    fn build(
        py: Python<'_>,
        mdp: &Mdp,
        settings: ValidSettings,
        seed: u64,
        demos: Vec<Demo>,
    ) -> PyResult<Learner> {
        let model = Arc::clone(&mdp.inner);
        let (learner, states) = native::call(py, move |cancel| {
            let mut l = ibps::Learner::new((*model).clone(), settings, seed)?;
            let mut states = Vec::with_capacity(demos.len());
            for (i, (u, v, s)) in demos.into_iter().enumerate() {
                cancel.check();
                l.tell(&u, v)
                    .map_err(|e| Failure::Raise(kind_of(&e), format!("history[{i}]: {e}")))?;
                states.push(s);
            }
            Ok((l, states))
        })?;
        Ok(Learner::from_state(State {
            learner: Arc::new(learner),
            states,
            last_features: None,
        }))
    }
}

/// The exception kind of a core error (for messages rewritten with a place in front).
fn kind_of(e: &ibps::Error) -> Kind {
    match e {
        ibps::Error::Config { .. } => Kind::Settings,
        ibps::Error::Inconsistent { .. } => Kind::Inconsistent,
        ibps::Error::OutOfTurn(_) => Kind::OutOfTurn,
        _ => Kind::Invalid,
    }
}

#[pymethods]
impl Learner {
    #[new]
    #[pyo3(signature = (world, *, seed = None, **settings), text_signature = "(world, *, seed=0, **settings)")]
    fn new(
        py: Python<'_>,
        world: &Bound<'_, PyAny>,
        seed: Option<&Bound<'_, PyAny>>,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Learner> {
        let seed = seed.map(|s| seed_from("seed", s)).transpose()?.unwrap_or(0);
        let settings = settings_from(settings, true)?;
        if let Ok(pool) = world.cast::<Pool>() {
            let learner =
                Learner::from_pool(PoolState::build(py, pool.get(), settings, seed, None)?);
            let dim: usize = pool.getattr("dim")?.extract()?;
            warn_dimension(py, dim, &settings)?;
            return Ok(learner);
        }
        let mdp = mdp_of(world)?;
        let dim = mdp.borrow().inner.dim();
        let learner = Learner::build(py, &mdp.borrow(), settings, seed, Vec::new())?;
        warn_dimension(py, dim, &settings)?;
        Ok(learner)
    }

    /// The learner that `history` (what `Learner.history()` returns, or `(features, verdict)`
    /// pairs) leads to from a fresh `Learner(mdp, seed=seed, **settings)`: with the same model,
    /// seed and settings, the very same learner (posterior, next ask and best policy bit for
    /// bit). Errors name the demonstration (`history[3]: ...`).
    #[staticmethod]
    #[pyo3(signature = (world, history, *, seed = None, **settings), text_signature = "(world, history, *, seed=0, **settings)")]
    fn replay(
        py: Python<'_>,
        world: &Bound<'_, PyAny>,
        history: &Bound<'_, PyAny>,
        seed: Option<&Bound<'_, PyAny>>,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Learner> {
        let seed = seed.map(|s| seed_from("seed", s)).transpose()?.unwrap_or(0);
        let settings = settings_from(settings, true)?;
        if let Ok(pool) = world.cast::<Pool>() {
            return Ok(Learner::from_pool(PoolState::build(
                py,
                pool.get(),
                settings,
                seed,
                Some(history),
            )?));
        }
        let mdp = mdp_of(world)?;
        let mdp = mdp.borrow();
        let demos = history_from(history, mdp.inner.dim())?;
        Learner::build(py, &mdp, settings, seed, demos)
    }

    /// What to demonstrate next: `"random"` (a uniformly random behaviour) for the first
    /// demonstration, then a policy (an integer array, one action per state). Changes nothing:
    /// asking twice gives the same answer.
    ///
    /// `ask(k=K)` (1 <= K <= 8) asks for `K` behaviours to show together, for the expert to
    /// name the best of them and the best so far (`choose`): a list of at most `K` policies
    /// chosen greedily on their set EUS (docs/algorithm.md §11; fewer when there are not `K`
    /// distinct behaviours to show), `["random"]` before the first demonstration (told alone
    /// with `tell`). `ask(k=1)` is `[ask()]`. Over a pool, a list of candidates' indices (the
    /// first demonstration's uniform draw alone before it is told).
    #[pyo3(signature = (k = None))]
    fn ask<'py>(&self, py: Python<'py>, k: Option<usize>) -> PyResult<Bound<'py, PyAny>> {
        if let Some(k) = k {
            if let Some(p) = self.pool_state() {
                let indices = native::lock(py, p)?.ask_set(py, k)?;
                return Ok(PyList::new(py, indices)?.into_any());
            }
            let l = self.snapshot(py)?;
            let bs = native::call(py, move |_| Ok(l.ask_set(k)?))?;
            let items = bs
                .into_iter()
                .map(|b| behaviour_to_py(py, b))
                .collect::<PyResult<Vec<_>>>()?;
            return Ok(PyList::new(py, items)?.into_any());
        }
        if let Some(p) = self.pool_state() {
            let i = native::lock(py, p)?.ask(py)?;
            return Ok(i.into_pyobject(py)?.into_any());
        }
        let l = self.snapshot(py)?;
        let b = native::call(py, move |_| Ok(l.ask()?))?;
        behaviour_to_py(py, b)
    }

    /// The feature vector `u` of a trajectory of model states (with the session's gamma and
    /// normalisation). The states are remembered with the demonstration when the next `tell`
    /// is given these features (see `history`).
    fn features<'py>(
        &self,
        py: Python<'py>,
        states: Vec<i64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let states = indices("states", states)?;
        let mut g = native::lock(py, self.mdp_state("features(states)")?)?;
        let u = native::quick(|| Ok(g.learner.features(&states)?))?;
        g.last_features = Some((states, u.clone()));
        Ok(floats_to_py(py, u))
    }

    /// Records a demonstration's features and the verdict on it against the best so far: None
    /// for the first demonstration, then "better", "worse" or "cant_tell". Returns None for the
    /// first demonstration and for "cant_tell", otherwise what the posterior update did
    /// (`{"ess", "rejuvenated", "degenerate"}`). On an error (or Ctrl-C) the learner is unchanged.
    #[pyo3(signature = (features, verdict = None))]
    fn tell<'py>(
        &self,
        py: Python<'py>,
        features: &Bound<'py, PyAny>,
        verdict: Option<&str>,
    ) -> PyResult<Option<Bound<'py, PyDict>>> {
        if let Some(p) = self.pool_state() {
            return native::lock(py, p)?.tell(py, features, verdict);
        }
        let verdict = verdict_from(verdict)?;
        let mut g = native::lock(py, self.mdp_state("tell")?)?;
        let u = float_vector("features", features, Some(g.learner.mdp().dim()))?;
        let mut l = (*g.learner).clone();
        let (l, report) = {
            let u = u.clone();
            native::call(py, move |_| {
                let r = l.tell(&u, verdict)?;
                Ok((l, r))
            })?
        };
        let states = match g.last_features.take() {
            Some((s, known)) if known == u => Some(s),
            _ => None,
        };
        g.learner = Arc::new(l);
        g.states.push(states);
        report.map(|r| report_to_py(py, r)).transpose()
    }

    /// Records the demonstrations shown together (`features`: one feature vector for each
    /// behaviour `ask(k=K)` gave, in its order; over a pool, the candidates' indices) and the expert's choice among them and the best
    /// so far: the 0-based index of the new demonstration named best, `"kept"` (the best so far
    /// stays best) or `"cant_tell"`. The choice is told as pairwise verdicts, one per
    /// demonstration (docs/algorithm.md §11): the chosen one "better" than the best so far, then
    /// every other one "worse" than it; or every one "worse" (`"kept"`) or "cant_tell". Returns
    /// each of those tells' updates (a dict, or None), in that order; `history()` lists the
    /// demonstrations in that order too. On an error (or Ctrl-C) the learner is unchanged.
    fn choose<'py>(
        &self,
        py: Python<'py>,
        features: &Bound<'py, PyAny>,
        choice: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyList>> {
        let choice = choice_from(choice)?;
        if let Some(p) = self.pool_state() {
            let indices = features
                .try_iter()
                .and_then(|it| {
                    it.map(|i| {
                        let i = i?;
                        if i.is_instance_of::<pyo3::types::PyBool>() {
                            return Err(type_error("a candidate's index is not a bool"));
                        }
                        i.extract::<i64>()
                    })
                    .collect::<PyResult<Vec<i64>>>()
                })
                .map_err(|_| {
                    type_error(format!(
                        "over a pool, choose takes the indices of the candidates shown, got {}",
                        type_name(features)
                    ))
                })?;
            let indices = indices
                .into_iter()
                .enumerate()
                .map(|(j, i)| {
                    usize::try_from(i).map_err(|_| {
                        value_error(format!(
                            "indices[{j}]: {i} is not a candidate (indices are from 0)"
                        ))
                    })
                })
                .collect::<PyResult<Vec<_>>>()?;
            let reports = native::lock(py, p)?.tell_choice(py, indices, choice)?;
            let items = reports
                .into_iter()
                .map(|r| r.map(|r| report_to_py(py, r)).transpose())
                .collect::<PyResult<Vec<_>>>()?;
            return PyList::new(py, items);
        }
        let mut g = native::lock(py, self.mdp_state("choose")?)?;
        let dim = g.learner.mdp().dim();
        let us = features
            .try_iter()
            .map_err(|_| {
                type_error(format!(
                    "features must be a sequence of feature vectors, got {}",
                    type_name(features)
                ))
            })?
            .enumerate()
            .map(|(i, u)| float_vector(&format!("features[{i}]"), &u?, Some(dim)))
            .collect::<PyResult<Vec<_>>>()?;
        let n = us.len();
        let mut l = (*g.learner).clone();
        let (l, reports) = native::call(py, move |_| {
            let r = l.tell_choice(&us, choice)?;
            Ok((l, r))
        })?;
        g.learner = Arc::new(l);
        g.states.extend(std::iter::repeat_n(None, n));
        g.last_features = None;
        let items = reports
            .into_iter()
            .map(|r| r.map(|r| report_to_py(py, r)).transpose())
            .collect::<PyResult<Vec<_>>>()?;
        PyList::new(py, items)
    }

    /// Removes the last verdict and its demonstration: the learner becomes exactly the one it
    /// was before that `tell` (it is rebuilt by replaying the earlier ones).
    /// ibps.OutOfTurnError (a ValueError) when there is no verdict to undo.
    fn undo(&self, py: Python<'_>) -> PyResult<()> {
        if let Some(p) = self.pool_state() {
            return native::lock(py, p)?.undo(py);
        }
        let mut g = native::lock(py, self.mdp_state("undo")?)?;
        let mut history = g.learner.history();
        if history.len() < 2 {
            return Err(error(
                Kind::OutOfTurn,
                "nothing to undo: the learner has no verdict yet",
            ));
        }
        history.pop();
        let l = Arc::clone(&g.learner);
        let rebuilt = native::call(py, move |cancel| {
            let mut r = ibps::Learner::new(l.mdp().clone(), *l.settings(), l.seed())?;
            for (u, v) in &history {
                cancel.check();
                r.tell(u, *v)?;
            }
            Ok(r)
        })?;
        g.learner = Arc::new(rebuilt);
        g.states.pop();
        g.last_features = None;
        Ok(())
    }

    /// Every demonstration so far, in order, as dicts: `features` (the float array told),
    /// `verdict` (None for the first, then "better", "worse" or "cant_tell") and `states` (an
    /// integer array when the features came from `features(states)`, else None).
    /// `Learner.replay` takes it back.
    fn history<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        if let Some(p) = self.pool_state() {
            return native::lock(py, p)?.history(py);
        }
        let g = native::lock(py, self.mdp_state("history")?)?;
        let items = g
            .learner
            .history()
            .into_iter()
            .zip(g.states.iter())
            .map(|((u, v), s)| {
                let d = PyDict::new(py);
                d.set_item("features", floats_to_py(py, u))?;
                d.set_item("verdict", v.map(verdict_name))?;
                d.set_item(
                    "states",
                    s.as_ref()
                        .map(|s| PyArray1::from_vec(py, s.iter().map(|&x| x as i64).collect())),
                )?;
                Ok(d)
            })
            .collect::<PyResult<Vec<_>>>()?;
        PyList::new(py, items)
    }

    /// The current answer: the policy maximising the posterior expected utility, as an integer
    /// array (one action per state).
    fn best_policy<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let l = self.snapshot(py)?;
        let p = native::call(py, move |_| Ok(l.best_policy()))?;
        Ok(policy_to_py(py, &p))
    }

    /// The posterior mean utility `w_bar` (a float array of length `dim`).
    fn posterior_mean<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let mean = self.belief(py, |b, _| native::quick(|| Ok(b.posterior().mean())))??;
        Ok(floats_to_py(py, mean))
    }

    /// The answer of a learner over a pool: the index of the candidate of highest posterior
    /// expected utility `<w_bar, u_c>` (the lowest index among ties). A learner over a tabular
    /// model answers with `best_policy()`.
    fn best(&self, py: Python<'_>) -> PyResult<usize> {
        match self.pool_state() {
            Some(p) => native::lock(py, p)?.best(py),
            None => Err(type_error(
                "best() is the answer of a learner over a pool; a learner over a tabular model \
                 answers with best_policy()",
            )),
        }
    }

    /// The pool a learner over a pool asks about (appending to it adds candidates the learner
    /// then considers). None for a learner over a tabular model.
    #[getter]
    fn pool(&self, py: Python<'_>) -> PyResult<Option<Pool>> {
        self.pool_state()
            .map(|p| Ok(native::lock(py, p)?.pool()))
            .transpose()
    }

    /// The expected feature vector `u_bar` of a policy under the session's horizon, gamma and
    /// normalisation.
    fn expected_features<'py>(
        &self,
        py: Python<'py>,
        policy: Vec<i64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let l = self.snapshot(py)?;
        let p = policy_from(l.mdp(), policy)?;
        let u = native::call(py, move |_| Ok(l.expected_features(&p)))?;
        Ok(floats_to_py(py, u))
    }

    /// The effective sample size of the particles, `1 / sum w_i^2`.
    #[getter]
    fn ess(&self, py: Python<'_>) -> PyResult<f64> {
        self.belief(py, |b, _| b.posterior().ess())
    }

    /// Judgments so far ("better" or "worse" verdicts; "cant_tell" adds none).
    #[getter]
    fn n_judgments(&self, py: Python<'_>) -> PyResult<usize> {
        self.belief(py, |b, _| b.archive().judgments.len())
    }

    /// Demonstrations told so far, the first included.
    #[getter]
    fn n_demonstrations(&self, py: Python<'_>) -> PyResult<usize> {
        self.belief(py, |b, _| b.n_demonstrations())
    }

    /// The verdicts so far, in order ("better", "worse", "cant_tell").
    #[getter]
    fn verdicts(&self, py: Python<'_>) -> PyResult<Vec<&'static str>> {
        self.belief(py, |b, _| {
            b.archive()
                .verdicts
                .iter()
                .map(|&v| verdict_name(v))
                .collect()
        })
    }

    /// The best-so-far demonstration's features, once there is one.
    #[getter]
    fn u_best<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray1<f64>>>> {
        let u = self.belief(py, |b, _| b.u_best().map(<[f64]>::to_vec))?;
        Ok(u.map(|u| floats_to_py(py, u)))
    }

    /// The seed.
    #[getter]
    fn seed(&self, py: Python<'_>) -> PyResult<u64> {
        self.belief(py, |b, _| b.seed())
    }

    /// Every setting, as a dict of the keywords the constructor takes:
    /// `Learner(mdp, seed=l.seed, **l.settings)` is a fresh learner with the same settings.
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let s = self.belief(py, |_, s| *s)?;
        settings_to_py(py, &s)
    }

    /// The model the learner plans with.
    #[getter]
    fn mdp(&self, py: Python<'_>) -> PyResult<Option<Mdp>> {
        match &self.side {
            Side::Mdp(_) => Ok(Some(Mdp::new(self.snapshot(py)?.mdp().clone()))),
            Side::Pool(_) => Ok(None),
        }
    }

    /// The names of the learner settings that `Learner(...)` and `ibps.run(...)` take as keywords.
    #[staticmethod]
    fn setting_names() -> Vec<String> {
        setting_shapes().keys().cloned().collect()
    }

    /// Pickling: the model, seed, settings and history (format `ibps-learner/1`); unpickling
    /// replays the history, which rebuilds the learner bit for bit.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        if let Some(p) = self.pool_state() {
            let state = native::lock(py, p)?.reduce_state(py)?;
            let (seed, settings) = self.belief(py, |b, s| (b.seed(), *s))?;
            state.set_item("seed", seed)?;
            state.set_item("settings", settings_to_py(py, &settings)?)?;
            let restore = py.import("ibps._persist")?.getattr("restore_learner")?;
            return (restore, (state,)).into_pyobject(py);
        }
        let l = self.snapshot(py)?;
        let state = PyDict::new(py);
        state.set_item("format", "ibps-learner/1")?;
        let mdp = Mdp::new(l.mdp().clone());
        state.set_item("mdp", mdp.into_pyobject(py)?.call_method0("to_json")?)?;
        state.set_item("seed", l.seed())?;
        state.set_item("settings", settings_to_py(py, l.settings())?)?;
        let history = self.history(py)?;
        // Plain lists: the state does not depend on numpy's pickle format.
        for item in history.iter() {
            let d = item.cast::<PyDict>()?;
            for key in ["features", "states"] {
                if let Some(a) = d.get_item(key)?
                    && !a.is_none()
                {
                    d.set_item(key, a.call_method0("tolist")?)?;
                }
            }
        }
        state.set_item("history", history)?;
        let restore = py.import("ibps._persist")?.getattr("restore_learner")?;
        (restore, (state,)).into_pyobject(py)
    }

    /// A copy that shares nothing mutable with this one (the core learner is shared until one of
    /// them is told something, then copied).
    fn __copy__(&self, py: Python<'_>) -> PyResult<Learner> {
        match &self.side {
            Side::Mdp(s) => Ok(Learner::from_state(native::lock(py, s)?.clone())),
            Side::Pool(p) => Ok(Learner::from_pool(native::lock(py, p)?.clone())),
        }
    }

    fn __deepcopy__(&self, py: Python<'_>, _memo: &Bound<'_, PyDict>) -> PyResult<Learner> {
        self.__copy__(py)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        if let Some(p) = self.pool_state() {
            let mut g = native::lock(py, p)?;
            let l = g.synced(py)?;
            return Ok(format!(
                "Learner(pool=Pool(candidates={}, dim={}), seed={}, n_demonstrations={}, n_judgments={}, ess={:.1})",
                l.pool().len(),
                l.pool().dim(),
                l.seed(),
                l.n_demonstrations(),
                l.belief().archive().judgments.len(),
                l.posterior().ess()
            ));
        }
        let l = self.snapshot(py)?;
        Ok(format!(
            "Learner(mdp={:?}, seed={}, n_demonstrations={}, n_judgments={}, ess={:.1})",
            l.mdp().name(),
            l.seed(),
            l.n_demonstrations(),
            l.archive().judgments.len(),
            l.posterior().ess()
        ))
    }
}

/// A `UserWarning` when the particles are few for the dimension ([`ibps::dimension_warning`]),
/// as the command line and the web app warn.
fn warn_dimension(py: Python<'_>, dim: usize, settings: &Settings) -> PyResult<()> {
    let Some(text) = ibps::dimension_warning(dim, settings.posterior.particles) else {
        return Ok(());
    };
    let message = std::ffi::CString::new(text).map_err(|e| value_error(e.to_string()))?;
    let category = py.get_type::<pyo3::exceptions::PyUserWarning>();
    PyErr::warn(py, category.as_any(), &message, 1)
}
