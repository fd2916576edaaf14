//! `ibps run`: seeded sessions against a simulated expert, written as JSON Lines (SPEC 9).

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use ibps::rng::{derive, role, stream};
use ibps::{
    GridWorld, InteractionRecord, Learner, Mdp, Noise, Settings, SimulatedExpert, run_simulated,
};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::Serialize;

use crate::learn_args::LearnArgs;

/// Flags of `ibps run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// An ibps-mdp/1 file (default: the paper's built-in 5 x 5 grid world).
    #[arg(long, requires = "utility")]
    pub mdp: Option<PathBuf>,
    /// The expert's true utility, an ibps-utility/1 file (required with --mdp).
    #[arg(long)]
    pub utility: Option<PathBuf>,
    /// Independent runs.
    #[arg(long, default_value_t = 1)]
    pub runs: usize,
    /// Interactions (judgments) per run.
    #[arg(long, default_value_t = 60)]
    pub interactions: usize,
    /// Master seed; run r uses a seed derived from (seed, r).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write JSON Lines here (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The simulated expert's noise model, MODEL or MODEL:PARAM.
    #[arg(long, default_value = "ridge-integrated:0.25")]
    pub expert_noise: Noise,
    /// A label for this setting in the records.
    #[arg(long)]
    pub setting: Option<String>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Learner settings.
    #[command(flatten)]
    pub learn: LearnArgs,
}

/// The first line of a results file: everything needed to reproduce any row.
#[derive(Serialize)]
struct Header<'a> {
    format: &'static str,
    command: &'static str,
    environment: String,
    seed: u64,
    runs: usize,
    interactions: usize,
    expert_noise: String,
    settings: &'a Settings,
    true_utility: &'a [f64],
}

/// One row: a run's interaction.
#[derive(Serialize)]
struct Row<'a> {
    setting: &'a str,
    run: usize,
    seed: u64,
    #[serde(flatten)]
    record: &'a InteractionRecord,
}

fn environment(args: &RunArgs) -> Result<(Mdp, Vec<f64>, String)> {
    match (&args.mdp, &args.utility) {
        (Some(m), Some(u)) => {
            let mdp = ibps::mdp::load_mdp(m).context("cannot load --mdp")?;
            let w = ibps::mdp::load_utility(u, mdp.dim()).context("cannot load --utility")?;
            Ok((mdp, w, m.display().to_string()))
        }
        (None, Some(_)) => anyhow::bail!("--utility needs --mdp"),
        _ => {
            let g = GridWorld::paper();
            Ok((
                g.build()?,
                g.true_utility(),
                "gridworld-5x5 (built in)".into(),
            ))
        }
    }
}

/// Runs `ibps run`.
pub fn run(args: RunArgs) -> Result<()> {
    let settings = Settings::try_from(&args.learn)?;
    anyhow::ensure!(args.runs > 0, "--runs must be at least 1");
    let expert_noise = args.expert_noise.checked()?;
    let (mdp, w_star, env_name) = environment(&args)?;
    let label = args
        .setting
        .clone()
        .unwrap_or_else(|| format!("ME={} MA={}", expert_noise, settings.agent_noise));
    eprintln!(
        "ibps run: {env_name}, {} run(s) x {} interactions, seed {}, expert {expert_noise}, agent {}",
        args.runs, args.interactions, args.seed, settings.agent_noise
    );
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new((args.runs * args.interactions) as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:40} {pos}/{len} interactions  {elapsed} (eta {eta})  {msg}",
        )
        .expect("valid template"),
    );
    let results: Vec<(u64, Vec<InteractionRecord>)> = (0..args.runs)
        .into_par_iter()
        .map(|r| -> Result<(u64, Vec<InteractionRecord>)> {
            let run_seed = derive(args.seed, &[role::RUN, r as u64]);
            let mut learner = Learner::new(mdp.clone(), settings, run_seed)?;
            let mut expert =
                SimulatedExpert::new(&w_star, expert_noise, stream(run_seed, &[role::EXPERT]))?;
            let mut world = stream(run_seed, &[role::WORLD]);
            let mut observer = |_: &Learner, rec: &InteractionRecord| {
                bar.inc(1);
                bar.set_message(format!("run {r}: utility {:.4}", rec.true_utility));
            };
            let recs = run_simulated(
                &mdp,
                &mut learner,
                &mut expert,
                args.interactions,
                &mut world,
                &mut observer,
            )
            .with_context(|| format!("run {r} (seed {run_seed})"))?;
            Ok((run_seed, recs))
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();

    let mut out: Box<dyn Write> = match &args.out {
        Some(p) => Box::new(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?,
        )),
        None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
    };
    let header = Header {
        format: "ibps-results/1",
        command: "run",
        environment: env_name,
        seed: args.seed,
        runs: args.runs,
        interactions: args.interactions,
        expert_noise: expert_noise.to_string(),
        settings: &settings,
        true_utility: &w_star,
    };
    writeln!(out, "{}", serde_json::json!({ "header": header }))?;
    for (r, (seed, recs)) in results.iter().enumerate() {
        for rec in recs {
            writeln!(
                out,
                "{}",
                serde_json::to_string(&Row {
                    setting: &label,
                    run: r,
                    seed: *seed,
                    record: rec
                })?
            )?;
        }
    }
    out.flush()?;
    // A short summary for a person at the terminal.
    for (r, (_, recs)) in results.iter().enumerate() {
        if let Some(last) = recs.last() {
            let errors = recs.iter().filter(|x| x.expert_error).count();
            let ms: f64 = recs.iter().map(|x| x.select_ms).sum::<f64>() / recs.len() as f64;
            eprintln!(
                "run {r}: true utility {:.4} of optimal {:.4} ({:.1}%) after {} interactions; {errors} expert errors; {ms:.1} ms per selection",
                last.true_utility,
                last.optimal_true_utility,
                100.0 * last.true_utility / last.optimal_true_utility,
                last.interaction
            );
        }
    }
    if let Some(p) = &args.out {
        eprintln!("results written to {}", p.display());
    }
    Ok(())
}
