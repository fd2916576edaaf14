//! Running a [`Plan`]: every setting x run in parallel, resumable, shardable.
//!
//! - **Seeds.** Run `r` of every setting uses `derive(seed, [RUN, r])` (the same as `ibps run`),
//!   and the core derives its learner, expert and world streams from it. Settings compared on one
//!   run therefore face the same prior particles, first demonstration and expert random numbers
//!   (common random numbers), and results never depend on the thread count or the order in which
//!   rayon schedules the runs.
//! - **Writing.** Each finished run's rows are written in one `write_all` and flushed, so a kill
//!   leaves at most one run half-written, at the end.
//! - **Resume.** Re-running the same sweep on the same output reads it first: a half-written last
//!   line is cut away, rows of incomplete runs are dropped, complete runs are skipped. The header
//!   must match the new one exactly (every parameter), or the sweep refuses to touch the file.
//! - **Shards.** `Shard { index: I, count: N }` runs the jobs `k = setting * runs + run` with
//!   `k % N == I - 1`; `crate::merge` joins shards.
//! - **Finish.** When every job of the file is complete, the file is rewritten in canonical order,
//!   so the result does not depend on which run finished first.
//! - **Progress** goes to a [`Progress`] sink: the command line draws it, a library caller may
//!   ignore it (`&()`).

// `TeacherSpec` and `Settings` are `Copy` today, but new variants may change that: clone them.
#![allow(clippy::clone_on_copy)]

use std::collections::BTreeSet;
use std::fs::OpenOptions;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, Result, bail};
use ibps::pool::{PoolLearner, PoolRecorder, PoolStep, run_pool_simulated};
use ibps::rng::{derive, role, stream};
use ibps::{InteractionRecord, Learner, Recorder, Step, run_simulated, run_simulated_choosing};
use rayon::prelude::*;

use crate::config::{Plan, Setting};
use crate::records::{
    FORMAT, Failure, Header, ResultsFile, Row, SettingHeader, Shard, canonical, canonical_failures,
    complete_runs, write_atomically,
};
use crate::world::{Env, World, uniform_random_features};

/// How to run a sweep.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// The results file (created, or resumed).
    pub out: PathBuf,
    /// Run only this shard.
    pub shard: Option<Shard>,
    /// Worker threads (`None`: rayon's default, one per core).
    pub threads: Option<usize>,
    /// Record wall times (false: `select_ms` and `update_ms` are 0, so files compare byte for byte).
    pub timing: bool,
    /// The command recorded in the header (`sweep` or `run`).
    pub command: &'static str,
}

/// What a sweep did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SweepSummary {
    /// Jobs (runs) this shard holds.
    pub jobs: usize,
    /// Jobs found complete in the output and skipped.
    pub skipped: usize,
    /// Jobs run now.
    pub ran: usize,
}

/// The seed of run `run` under master seed `seed`, shared by all settings.
pub fn run_seed(seed: u64, run: usize) -> u64 {
    derive(seed, &[role::RUN, run as u64])
}

/// The header a plan writes, given its built environments (one per setting).
pub fn header(plan: &Plan, opts: &SweepOptions, worlds: &[World]) -> Header {
    Header {
        format: FORMAT.into(),
        command: opts.command.into(),
        ibps_version: env!("CARGO_PKG_VERSION").into(),
        seed: plan.seed,
        runs: plan.runs,
        interactions: plan.interactions,
        timing: opts.timing,
        posterior: plan.posterior,
        record: plan.record,
        shard: opts.shard,
        settings: plan
            .settings
            .iter()
            .zip(worlds)
            .map(|(s, w)| SettingHeader {
                label: s.label.clone(),
                environment: s.environment.clone(),
                environment_name: w.name.clone(),
                teacher: s.teacher.clone(),
                learner: s.learner,
                choose: s.choose,
                true_utility: w.w_star.clone(),
                random_true_utility: w.random_utility.or_else(|| {
                    let model = w.env.model().filter(|_| plan.record.random_baseline)?;
                    let l = &s.learner;
                    let u = uniform_random_features(
                        model,
                        l.select.horizon,
                        l.select.gamma,
                        l.select.normalize,
                    );
                    Some(ibps::sphere::dot(&w.w_star, &u))
                }),
                layout: w.layout.clone(),
                state_names: w.state_names.clone(),
                warning: ibps::dimension_warning(w.env.dim(), s.learner.posterior.particles),
            })
            .collect(),
    }
}

/// The cosine between `mean` and the unit vector `w_star` (0 for a zero mean).
pub fn alignment(mean: &[f64], w_star: &[f64]) -> f64 {
    let norm = ibps::sphere::dot(mean, mean).sqrt();
    if norm > 0.0 {
        ibps::sphere::dot(mean, w_star) / norm
    } else {
        0.0
    }
}

/// Runs one (setting, run) job and returns its rows.
///
/// # Errors
/// Errors of the learner or the teacher.
pub fn run_one(
    plan: &Plan,
    setting: &Setting,
    world: &World,
    run: usize,
    timing: bool,
    on_interaction: &(dyn Fn(&InteractionRecord) + Sync),
) -> Result<Vec<Row>> {
    let seed = run_seed(plan.seed, run);
    let model = match &world.env {
        Env::Model(env) => &**env,
        Env::Pool(pool) => {
            return run_one_pool(plan, setting, world, pool, run, timing, on_interaction);
        }
    };
    let mut learner = Learner::new(model.model().clone(), setting.learner.clone(), seed)?;
    // The teacher's state utilities come from the model's features (a myopic teacher on tiles
    // or hand-written features weighs `<w*, phi(s)>`, not `w*[s]`).
    let mut expert =
        setting
            .teacher
            .build_for(model.model(), &world.w_star, stream(seed, &[role::EXPERT]))?;
    let mut world_rng = stream(seed, &[role::WORLD]);
    let record_mean = plan.posterior.records(run);
    // The expert's own (normalised) `w*` scores the answers, as the expert judges by it.
    let w_star = expert
        .true_utility()
        .map_or_else(|| world.w_star.clone(), <[f64]>::to_vec);
    let recorder = Recorder::new(&learner, &w_star)?;
    let mut rows = Vec::with_capacity(plan.interactions);
    let mut observer = |l: &Learner, step: &Step<'_>| {
        let mut record = recorder.record(l, step);
        if !timing {
            record.select_ms = 0.0;
            record.update_ms = 0.0;
        }
        on_interaction(&record);
        let mean = (record_mean || plan.record.alignment).then(|| l.posterior_mean());
        rows.push(Row {
            setting: setting.label.clone(),
            run,
            seed,
            alignment: plan
                .record
                .alignment
                .then(|| alignment(mean.as_deref().unwrap_or_default(), &w_star)),
            posterior_mean: mean.filter(|_| record_mean),
            goal_visits: world.goal_visits.as_ref().map(|g| g(l)),
            record,
        });
    };
    if setting.choose > 1 {
        run_simulated_choosing(
            model,
            &mut learner,
            &mut *expert,
            setting.choose,
            plan.interactions,
            &mut world_rng,
            &mut observer,
        )?;
    } else {
        run_simulated(
            model,
            &mut learner,
            &mut *expert,
            plan.interactions,
            &mut world_rng,
            &mut observer,
        )?;
    }
    Ok(rows)
}

/// [`run_one`] for a setting taught over a pool.
fn run_one_pool(
    plan: &Plan,
    setting: &Setting,
    world: &World,
    pool: &ibps::Pool,
    run: usize,
    timing: bool,
    on_interaction: &(dyn Fn(&InteractionRecord) + Sync),
) -> Result<Vec<Row>> {
    if setting.choose > 1 {
        bail!(
            "setting `{}`: a simulated choice among several demonstrations (choose = {}) runs \
             on tabular models only; over a pool, sweeps take pairwise verdicts",
            setting.label,
            setting.choose
        );
    }
    if matches!(setting.teacher, ibps::TeacherSpec::Myopic { .. }) {
        bail!(
            "a myopic teacher weighs the states of a trajectory, and a pool's candidates have none: \
             choose another teacher"
        );
    }
    let seed = run_seed(plan.seed, run);
    let mut learner = PoolLearner::new(pool.clone(), setting.learner.clone(), seed)?;
    let mut expert = setting
        .teacher
        .build(&world.w_star, stream(seed, &[role::EXPERT]))?;
    let record_mean = plan.posterior.records(run);
    let w_star = expert
        .true_utility()
        .map_or_else(|| world.w_star.clone(), <[f64]>::to_vec);
    let recorder = PoolRecorder::new(pool, &w_star)?;
    let mut rows = Vec::with_capacity(plan.interactions);
    let mut observer = |l: &PoolLearner, step: &PoolStep<'_>| {
        let mut record = recorder.record(l, step);
        if !timing {
            record.select_ms = 0.0;
            record.update_ms = 0.0;
        }
        on_interaction(&record);
        let mean = (record_mean || plan.record.alignment).then(|| l.posterior_mean());
        rows.push(Row {
            setting: setting.label.clone(),
            run,
            seed,
            alignment: plan
                .record
                .alignment
                .then(|| alignment(mean.as_deref().unwrap_or_default(), &w_star)),
            posterior_mean: mean.filter(|_| record_mean),
            goal_visits: None,
            record,
        });
    };
    run_pool_simulated(&mut learner, &mut *expert, plan.interactions, &mut observer)?;
    Ok(rows)
}

/// What a sweep tells the person running it, as it goes. Every method does nothing by default,
/// so `&()` runs a sweep silently; the command line draws bars, or prints a line per run.
pub trait Progress: Sync {
    /// A setting's warning (for instance [`ibps::dimension_warning`]).
    fn warning(&self, _label: &str, _text: &str) {}
    /// What a resume found or dropped.
    fn note(&self, _text: &str) {}
    /// The `(setting, run)` jobs about to run.
    fn start(&self, _plan: &Plan, _todo: &[(usize, usize)]) {}
    /// One interaction of a run of `setting` is done.
    fn interaction(&self, _setting: usize) {}
    /// A run is done: its last row, or its error.
    fn run_done(&self, _setting: usize, _run: usize, _outcome: std::result::Result<&Row, &str>) {}
    /// Every job has run.
    fn finish(&self) {}
}

impl Progress for () {}

/// Runs (or resumes) a sweep into `opts.out`, reporting to `progress`.
///
/// # Errors
/// An output file written by a different sweep; unreadable files; failed runs (the other runs
/// still finish and are kept, so re-running resumes).
pub fn sweep(plan: &Plan, opts: &SweepOptions, progress: &dyn Progress) -> Result<SweepSummary> {
    let worlds: Vec<World> = plan
        .settings
        .iter()
        .map(|s| {
            s.environment
                .build(&plan.base_dir)
                .with_context(|| format!("setting `{}`", s.label))
        })
        .collect::<Result<_>>()?;
    let header = header(plan, opts, &worlds);
    for s in &header.settings {
        if let Some(w) = &s.warning {
            progress.warning(&s.label, w);
        }
    }
    for s in plan.settings.iter() {
        if let Some(w) = &s.discount_warning {
            progress.warning(&s.label, w);
        }
    }
    let done = resume(&opts.out, &header, progress)?;
    let jobs = jobs(plan, opts.shard);
    let todo: Vec<(usize, usize)> = jobs.iter().copied().filter(|j| !done.contains(j)).collect();
    let skipped = jobs.len() - todo.len();
    if skipped > 0 {
        progress.note(&format!(
            "resume: {skipped} of {} run(s) already complete",
            jobs.len()
        ));
    }
    let failures = run_jobs(plan, opts, &worlds, &todo, progress)?;
    finish(&opts.out, &header, plan, &jobs)?;
    if !failures.is_empty() {
        bail!(
            "{} run(s) failed (recorded in {} as failure records; the other runs are saved):\n  {}",
            failures.len(),
            opts.out.display(),
            failures.join("\n  ")
        );
    }
    Ok(SweepSummary {
        jobs: jobs.len(),
        skipped,
        ran: todo.len(),
    })
}

/// Opens `out` for this sweep: creates it with `header`, or keeps the complete runs of an
/// existing file written by this very sweep (dropping unfinished runs and a half-written line),
/// and returns those runs.
///
/// # Errors
/// A file of a different sweep (its header differs); unreadable or unwritable files.
fn resume(
    out: &Path,
    header: &Header,
    progress: &dyn Progress,
) -> Result<BTreeSet<(usize, usize)>> {
    let header_line = header.to_line()?;
    // A file without one whole line (killed while the header was written) counts as absent.
    let existing = out.exists()
        && std::fs::read(out)
            .with_context(|| format!("cannot read {}", out.display()))?
            .contains(&b'\n');
    if !existing {
        write_atomically(out, header, std::iter::empty())?;
        return Ok(BTreeSet::new());
    }
    let old = ResultsFile::read(out)?;
    if old.header.to_line()? != header_line {
        bail!(
            "{} holds results of a different sweep (its header differs); choose another --out or remove it",
            out.display()
        );
    }
    let done = old.done_runs();
    let n_lines = old.lines.len();
    let failed_text: String = old.failures.iter().map(|f| f.text.as_str()).collect();
    let kept: Vec<_> = old
        .lines
        .into_iter()
        .filter(|l| done.contains(&(l.key.0, l.key.1)))
        .collect();
    if old.partial_tail || kept.len() != n_lines {
        progress.note(&format!(
            "resume: dropping {} row(s) of unfinished runs{}",
            n_lines - kept.len(),
            if old.partial_tail {
                " and a half-written line"
            } else {
                ""
            }
        ));
        write_atomically(
            out,
            header,
            kept.iter()
                .map(|l| l.text.as_str())
                .chain(std::iter::once(failed_text.as_str())),
        )?;
    }
    Ok(done)
}

/// The `(setting, run)` jobs of `shard`, run-major: taken roughly in order by the workers
/// (`par_bridge`), so a sweep stopped early has its first runs of every setting, not every run
/// of its first settings.
fn jobs(plan: &Plan, shard: Option<Shard>) -> Vec<(usize, usize)> {
    let n_settings = plan.settings.len();
    (0..plan.runs)
        .flat_map(|r| (0..n_settings).map(move |s| (s, r)))
        .filter(|&(s, r)| shard.is_none_or(|sh| sh.holds(s * plan.runs + r)))
        .collect()
}

/// Runs the jobs `todo` in parallel, appending each finished run's rows (or its failure
/// record) to `opts.out`; returns the failures' messages.
///
/// # Errors
/// The output cannot be opened; the worker threads cannot start.
fn run_jobs(
    plan: &Plan,
    opts: &SweepOptions,
    worlds: &[World],
    todo: &[(usize, usize)],
    progress: &dyn Progress,
) -> Result<Vec<String>> {
    let out = &opts.out;
    let file = OpenOptions::new()
        .append(true)
        .open(out)
        .with_context(|| format!("cannot open {}", out.display()))?;
    let writer = Mutex::new(file);
    let append = |text: &str| -> Result<()> {
        let mut f = writer.lock().expect("no writer panicked");
        f.write_all(text.as_bytes())?;
        f.flush()?;
        Ok(())
    };
    let failures: Mutex<Vec<String>> = Mutex::new(Vec::new());
    progress.start(plan, todo);
    let work = || {
        todo.iter().par_bridge().for_each(|&(s, r)| {
            let setting = &plan.settings[s];
            let tick = |_: &InteractionRecord| progress.interaction(s);
            let result = run_one(plan, setting, &worlds[s], r, opts.timing, &tick)
                .with_context(|| format!("setting `{}` run {r}", setting.label))
                .and_then(|rows| {
                    let mut text = String::new();
                    for row in &rows {
                        text.push_str(&row.to_line()?);
                    }
                    append(&text)?;
                    Ok(rows)
                });
            match result {
                Ok(rows) => {
                    if let Some(last) = rows.last() {
                        progress.run_done(s, r, Ok(last));
                    }
                }
                Err(e) => {
                    let message = format!("{e:#}");
                    progress.run_done(s, r, Err(&message));
                    let record = Failure {
                        setting: setting.label.clone(),
                        run: r,
                        seed: run_seed(plan.seed, r),
                        error: message.clone(),
                    };
                    let written = record.to_line().and_then(|line| append(&line));
                    let mut list = failures.lock().expect("no failure writer panicked");
                    list.push(message);
                    if let Err(w) = written {
                        list.push(format!("cannot record the failure: {w:#}"));
                    }
                }
            }
        })
    };
    match opts.threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .context("cannot start the worker threads")?
            .install(work),
        None => work(),
    }
    progress.finish();
    Ok(failures.into_inner().expect("no failure writer panicked"))
}

/// Rewrites `out` in canonical order (rows, then failure records) once every job of this file
/// is done, so the file does not depend on which run finished first.
///
/// # Errors
/// The file cannot be read or rewritten.
fn finish(out: &Path, header: &Header, plan: &Plan, jobs: &[(usize, usize)]) -> Result<()> {
    let file = ResultsFile::read(out)?;
    let failed = canonical_failures(file.failures);
    let lines = canonical(file.lines);
    let mut done = complete_runs(&lines, plan.interactions);
    done.extend(failed.iter().map(|f| f.key));
    if jobs.iter().all(|j| done.contains(j)) {
        write_atomically(
            out,
            header,
            lines
                .iter()
                .map(|l| l.text.as_str())
                .chain(failed.iter().map(|f| f.text.as_str())),
        )?;
    }
    Ok(())
}
