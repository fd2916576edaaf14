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

// `TeacherSpec` and `Settings` are `Copy` today, but new variants may change that: clone them.
#![allow(clippy::clone_on_copy)]

use std::fs::OpenOptions;
use std::io::Write;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use ibps::rng::{derive, role, stream};
use ibps::{InteractionRecord, Learner, run_simulated};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;

use crate::config::{Plan, Setting, World};
use crate::records::{
    FORMAT, Failure, Header, ResultsFile, Row, SettingHeader, Shard, canonical, canonical_failures,
    complete_runs, write_atomically,
};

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
    /// Show progress bars (only drawn on a terminal) or, elsewhere, one line per finished run.
    pub progress: bool,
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
                learner: s.learner.clone(),
                true_utility: w.w_star.clone(),
                layout: w.layout.clone(),
                state_names: w.state_names.clone(),
                warning: ibps::dimension_warning(w.env.model().dim(), s.learner.particles),
            })
            .collect(),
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
    let mut learner = Learner::new(world.env.model().clone(), setting.learner.clone(), seed)?;
    let mut expert = setting
        .teacher
        .build(&world.w_star, stream(seed, &[role::EXPERT]))?;
    let mut world_rng = stream(seed, &[role::WORLD]);
    let record_mean = plan.posterior.records(run);
    let mut extras: Vec<(Option<Vec<f64>>, Option<f64>)> = Vec::with_capacity(plan.interactions);
    let mut observer = |l: &Learner, rec: &InteractionRecord| {
        extras.push((
            record_mean.then(|| l.posterior_mean()),
            world.goal_visits.as_ref().map(|g| g(l)),
        ));
        on_interaction(rec);
    };
    let records = run_simulated(
        &*world.env,
        &mut learner,
        &mut *expert,
        plan.interactions,
        &mut world_rng,
        &mut observer,
    )?;
    Ok(records
        .into_iter()
        .zip(extras)
        .map(|(mut record, (posterior_mean, goal_visits))| {
            if !timing {
                record.select_ms = 0.0;
                record.update_ms = 0.0;
            }
            Row {
                setting: setting.label.clone(),
                run,
                seed,
                record,
                posterior_mean,
                goal_visits,
            }
        })
        .collect())
}

/// Runs (or resumes) a sweep into `opts.out`.
///
/// # Errors
/// An output file written by a different sweep; unreadable files; failed runs (the other runs
/// still finish and are kept, so re-running resumes).
pub fn sweep(plan: &Plan, opts: &SweepOptions) -> Result<SweepSummary> {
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
            eprintln!("warning: setting `{}`: {w}", s.label);
        }
    }
    let header_line = header.to_line()?;
    let out = &opts.out;

    // Resume: keep the complete runs of an existing file written by this very sweep.
    let mut done = std::collections::BTreeSet::new();
    // A file without one whole line (killed while the header was written) counts as absent.
    let existing = out.exists()
        && std::fs::read(out)
            .with_context(|| format!("cannot read {}", out.display()))?
            .contains(&b'\n');
    if existing {
        let old = ResultsFile::read(out)?;
        if old.header.to_line()? != header_line {
            bail!(
                "{} holds results of a different sweep (its header differs); choose another --out or remove it",
                out.display()
            );
        }
        done = old.done_runs();
        let n_lines = old.lines.len();
        let failed_text: String = old.failures.iter().map(|f| f.text.as_str()).collect();
        let kept: Vec<_> = old
            .lines
            .into_iter()
            .filter(|l| done.contains(&(l.key.0, l.key.1)))
            .collect();
        if old.partial_tail || kept.len() != n_lines {
            if opts.progress {
                eprintln!(
                    "resume: dropping {} row(s) of unfinished runs{}",
                    n_lines - kept.len(),
                    if old.partial_tail {
                        " and a half-written line"
                    } else {
                        ""
                    }
                );
            }
            write_atomically(
                out,
                &header,
                kept.iter()
                    .map(|l| l.text.as_str())
                    .chain(std::iter::once(failed_text.as_str())),
            )?;
        }
    } else {
        write_atomically(out, &header, std::iter::empty())?;
    }

    // Run-major order, taken roughly in order by the workers (`par_bridge`): a sweep stopped
    // early has its first runs of every setting, not every run of its first settings.
    let n_settings = plan.settings.len();
    let jobs: Vec<(usize, usize)> = (0..plan.runs)
        .flat_map(|r| (0..n_settings).map(move |s| (s, r)))
        .filter(|&(s, r)| opts.shard.is_none_or(|sh| sh.holds(s * plan.runs + r)))
        .collect();
    let todo: Vec<(usize, usize)> = jobs.iter().copied().filter(|j| !done.contains(j)).collect();
    let skipped = jobs.len() - todo.len();
    if opts.progress && skipped > 0 {
        eprintln!(
            "resume: {skipped} of {} run(s) already complete",
            jobs.len()
        );
    }

    // Progress: one overall bar (interactions, with ETA), one per setting.
    let multi = MultiProgress::with_draw_target(if opts.progress {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    });
    let style = |t: &str| ProgressStyle::with_template(t).expect("valid progress template");
    let t = plan.interactions as u64;
    let overall = multi.add(ProgressBar::new(todo.len() as u64 * t));
    overall.set_style(style(
        "{prefix:>24} {bar:30} {pos}/{len} interactions {elapsed_precise} eta {eta_precise}",
    ));
    overall.set_prefix("all settings");
    let bars: Vec<ProgressBar> = plan
        .settings
        .iter()
        .enumerate()
        .map(|(s, set)| {
            let n = todo.iter().filter(|j| j.0 == s).count() as u64;
            let b = multi.add(ProgressBar::new(n * t));
            b.set_style(style("{prefix:>24} {bar:30} {pos}/{len} {msg}"));
            b.set_prefix(set.label.clone());
            b
        })
        .collect();

    let file = OpenOptions::new()
        .append(true)
        .open(out)
        .with_context(|| format!("cannot open {}", out.display()))?;
    let writer = Mutex::new(file);
    let started = Instant::now();
    let finished = std::sync::atomic::AtomicUsize::new(0);
    let failures: Mutex<Vec<String>> = Mutex::new(Vec::new());
    let work = || {
        todo.iter().par_bridge().for_each(|&(s, r)| {
            let setting = &plan.settings[s];
            let bar = &bars[s];
            let tick = |_: &InteractionRecord| {
                bar.inc(1);
                overall.inc(1);
            };
            let result = run_one(plan, setting, &worlds[s], r, opts.timing, &tick)
                .with_context(|| format!("setting `{}` run {r}", setting.label))
                .and_then(|rows| {
                    let mut text = String::new();
                    for row in &rows {
                        text.push_str(&row.to_line()?);
                    }
                    let mut f = writer.lock().expect("no writer panicked");
                    f.write_all(text.as_bytes())?;
                    f.flush()?;
                    Ok(rows)
                });
            let k = finished.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
            match result {
                Ok(rows) => {
                    if let Some(last) = rows.last() {
                        let msg = format!(
                            "[{k}/{}] {} run {r}: {:.1}% of optimal after {} interactions ({:.0} s elapsed)",
                            todo.len(),
                            setting.label,
                            100.0 * last.record.true_utility / last.record.optimal_true_utility,
                            last.record.interaction,
                            started.elapsed().as_secs_f64()
                        );
                        if opts.progress && multi.is_hidden() {
                            eprintln!("{msg}");
                        } else {
                            bar.set_message(format!("last: run {r}"));
                        }
                    }
                }
                Err(e) => {
                    bar.inc(t);
                    overall.inc(t);
                    let message = format!("{e:#}");
                    let record = Failure {
                        setting: setting.label.clone(),
                        run: r,
                        seed: run_seed(plan.seed, r),
                        error: message.clone(),
                    };
                    let written = record.to_line().and_then(|line| {
                        let mut f = writer.lock().expect("no writer panicked");
                        f.write_all(line.as_bytes())?;
                        f.flush()?;
                        Ok(())
                    });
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
    multi.clear().ok();
    drop(writer);
    let failures = failures.into_inner().expect("no failure writer panicked");

    // Finish: canonical order (rows, then failure records) once every job of this file is done.
    let file = ResultsFile::read(out)?;
    let failed = canonical_failures(file.failures);
    let lines = canonical(file.lines);
    let mut done = complete_runs(&lines, plan.interactions);
    done.extend(failed.iter().map(|f| f.key));
    if jobs.iter().all(|j| done.contains(j)) {
        write_atomically(
            out,
            &header,
            lines
                .iter()
                .map(|l| l.text.as_str())
                .chain(failed.iter().map(|f| f.text.as_str())),
        )?;
    }
    if !failures.is_empty() {
        bail!(
            "{} run(s) failed (recorded in {} as failure records; the other runs are saved):\n  {}",
            failures.len(),
            out.display(),
            failures.join("\n  ")
        );
    }
    Ok(SweepSummary {
        jobs: jobs.len(),
        skipped,
        ran: todo.len(),
    })
}
