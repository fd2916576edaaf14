//! Simulated sessions (`ibps.run`) and results files (`ibps.read_results`).

use std::path::{Path, PathBuf};

use ibps::Noise;
use ibps_lab::config::{PosteriorRecording, Setting};
use ibps_lab::world::World;
use ibps_lab::{EnvSpec, Plan};
use numpy::{AllowTypeChange, PyArrayLike1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::prelude::*;

use crate::conversions::{json_load, json_loads, settings_from};
use crate::errors::{core_error, lab_error, value_error};
use crate::mdp::Mdp;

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
pub(crate) fn run<'py>(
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
pub(crate) fn read_results<'py>(
    py: Python<'py>,
    path: PathBuf,
    header: bool,
) -> PyResult<Bound<'py, PyAny>> {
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
pub(crate) fn lemma1_constant(m: f64) -> PyResult<f64> {
    if !(m.is_finite() && m > 0.0) {
        return Err(value_error(format!(
            "M must be finite and positive, got {m}"
        )));
    }
    Ok(ibps::lemma1_constant(m))
}
