//! Simulated sessions (`ibps.run`) and results files (`ibps.read_results`).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use ibps::Noise;
use ibps_lab::world::World;
use ibps_lab::{EnvSpec, Plan};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::prelude::*;

use crate::conversions::{
    count_from, float_vector, json_load, json_loads, seed_from, settings_from,
};
use crate::errors::{Failure, Kind, core_error, os_error, value_error};
use crate::mdp::Mdp;
use crate::native;
use crate::pool::Pool;

/// The most runs of one call.
const MAX_RUNS: usize = 100_000;
/// The most interactions of one run (each one is a row held in memory).
const MAX_INTERACTIONS: usize = 1_000_000;

/// Runs seeded IBPS sessions against a simulated expert and returns the records: one dict per
/// run and interaction, with the fields of the JSON Lines rows that `ibps run` writes (`setting`,
/// `run`, `seed`, `interaction`, `true_utility`, `optimal_true_utility`, `expert_error`,
/// `verdict`, `ess`, `rejuvenated`, `select_ms`, `update_ms`, `shown` (the demonstrations watched
/// so far, the first included), and `posterior_mean` for the runs that record it), in the order (run, interaction); `pandas.DataFrame(rows)` takes them as they
/// are.
///
/// With `mdp=None` (and no `pool`) the environment is the paper's grid world and its true
/// utility; otherwise `utility` (the expert's true utility, a vector of length `dim`, normalised
/// here) is required. With `pool=` the learner asks about the pool's candidates (as
/// `ibps run --pool`); rows then score the candidate it would answer with. Run `r` uses the seed `ibps run --seed SEED` gives it, so the same arguments give the
/// same rows as the command with the same flags (`timing=False` is `--no-timing`). Runs go in
/// parallel on `threads` threads (default: one per core) with the GIL released; the results do
/// not depend on the number of threads. The learner settings are keywords, as for `Learner`.
///
/// Ctrl-C raises KeyboardInterrupt at once; the runs stop after their current interaction.
#[pyfunction]
#[pyo3(signature = (
    mdp = None, utility = None, *, pool = None, runs = 1, interactions = 60, seed = None,
    expert_noise = "ridge-integrated:0.25", setting = None, posterior_all = false,
    timing = true, threads = None, **settings
), text_signature = "(mdp=None, utility=None, *, pool=None, runs=1, interactions=60, seed=0, expert_noise='ridge-integrated:0.25', setting=None, posterior_all=False, timing=True, threads=None, **settings)")]
#[allow(clippy::too_many_arguments)]
pub(crate) fn run<'py>(
    py: Python<'py>,
    mdp: Option<&Mdp>,
    utility: Option<&Bound<'py, PyAny>>,
    pool: Option<&Pool>,
    runs: i64,
    interactions: i64,
    seed: Option<&Bound<'py, PyAny>>,
    expert_noise: &str,
    setting: Option<String>,
    posterior_all: bool,
    timing: bool,
    threads: Option<i64>,
    settings: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyList>> {
    let seed = seed.map(|s| seed_from("seed", s)).transpose()?.unwrap_or(0);
    let learner = settings_from(settings, false)?;
    let runs = usize::try_from(runs)
        .ok()
        .filter(|r| (1..=MAX_RUNS).contains(r))
        .ok_or_else(|| value_error(format!("runs must be from 1 to {MAX_RUNS}, got {runs}")))?;
    let interactions = count_from("interactions", interactions)?;
    let threads = threads.map(|n| count_from("threads", n)).transpose()?;
    if interactions > MAX_INTERACTIONS {
        return Err(value_error(format!(
            "interactions must be at most {MAX_INTERACTIONS}, got {interactions}"
        )));
    }
    if threads == Some(0) {
        return Err(value_error("threads must be at least 1"));
    }
    let expert_noise: Noise = expert_noise
        .parse()
        .and_then(Noise::checked)
        .map_err(core_error)?;
    let world = match (mdp, utility) {
        (Some(_), _) if pool.is_some() => {
            return Err(value_error("give mdp or pool, not both"));
        }
        (None, Some(u)) if pool.is_some() => {
            let candidates = (*pool.expect("checked").current(py)?).clone();
            let u = float_vector("utility", u, Some(candidates.dim()))?;
            let u = ibps::sphere::unit(&u, candidates.dim(), "utility").map_err(core_error)?;
            let name = format!(
                "pool ({} candidates, D = {})",
                candidates.len(),
                candidates.dim()
            );
            World::from_pool(candidates, u, name).map_err(|e| Failure::Lab(e).into_py())?
        }
        (None, None) if pool.is_some() => {
            return Err(value_error(
                "a simulated run on a pool needs the expert's true utility",
            ));
        }
        (None, None) => EnvSpec::default()
            .build(Path::new("."))
            .map_err(|e| Failure::Lab(e).into_py())?,
        (None, Some(_)) => return Err(value_error("utility needs mdp")),
        (Some(_), None) => {
            return Err(value_error(
                "a simulated run on an mdp needs the expert's true utility",
            ));
        }
        (Some(m), Some(u)) => {
            let model = (*m.inner).clone();
            let u = float_vector("utility", u, Some(model.dim()))?;
            let w_star = ibps::sphere::unit(&u, model.dim(), "utility").map_err(core_error)?;
            let name = model.name().to_string();
            World::from_model(model, w_star, name).map_err(|e| Failure::Lab(e).into_py())?
        }
    };
    // The environment is given as `world`; the plan's is not read.
    let plan = Arc::new(Plan::single_run(
        seed,
        runs,
        interactions,
        posterior_all,
        setting,
        EnvSpec::default(),
        expert_noise,
        learner,
    ));
    let lines = native::call(py, move |cancel| {
        let work = || {
            (0..runs)
                .into_par_iter()
                .map(|r| {
                    cancel.check();
                    ibps_lab::sweep::run_one(&plan, &plan.settings[0], &world, r, timing, &|_| {
                        cancel.check()
                    })
                    .map_err(|e| e.context(format!("run {r}")))
                })
                .collect::<anyhow::Result<Vec<_>>>()
        };
        let per_run = match threads {
            Some(n) => rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| Failure::Raise(Kind::Internal, format!("cannot start threads: {e}")))?
                .install(work)?,
            None => work()?,
        };
        let lines = per_run
            .into_iter()
            .flatten()
            .map(|row| row.to_line())
            .collect::<anyhow::Result<Vec<String>>>()?;
        Ok(lines)
    })?;
    with_shown(json_loads(py, &lines)?)
}

/// Gives every row its `shown` (demonstrations watched so far), which results files leave out
/// when it is `interaction + 1`.
fn with_shown(rows: Bound<'_, PyList>) -> PyResult<Bound<'_, PyList>> {
    for row in rows.iter() {
        let row = row.cast::<PyDict>()?;
        if !row.contains("shown")?
            && let Some(t) = row.get_item("interaction")?
        {
            let t: usize = t.extract()?;
            row.set_item("shown", t + 1)?;
        }
    }
    Ok(rows)
}

/// Reads a results file (`ibps-results/1` JSON Lines, as `ibps run` and `ibps sweep` write) and
/// returns its rows as dicts, in file order. With `header=True`, returns `(header, rows)`.
#[pyfunction]
#[pyo3(signature = (path, *, header = false))]
pub(crate) fn read_results<'py>(
    py: Python<'py>,
    path: PathBuf,
    header: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let text = py
        .detach(|| std::fs::read_to_string(&path))
        .map_err(|e| os_error(&e, &path.display().to_string()))?;
    let file = native::call(py, move |_| Ok(ibps_lab::ResultsFile::parse(&text, &path)?))?;
    let texts: Vec<String> = file.lines.into_iter().map(|l| l.text).collect();
    let rows = with_shown(json_loads(py, &texts)?)?;
    if header {
        let h = serde_json::to_string(&file.header).map_err(|e| value_error(e.to_string()))?;
        Ok((json_load(py, &h)?, rows).into_pyobject(py)?.into_any())
    } else {
        Ok(rows.into_any())
    }
}

/// Lemma 1's constant `L_N(M) = M / 19.6433` of the ridge-integrated noise model.
#[pyfunction]
pub(crate) fn lemma1_constant(m: f64) -> PyResult<f64> {
    if !(m.is_finite() && m > 0.0) {
        return Err(value_error(format!(
            "M must be finite and positive, got {m}"
        )));
    }
    Ok(ibps::lemma1_constant(m))
}
