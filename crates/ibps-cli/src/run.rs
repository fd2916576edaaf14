//! `ibps run`: seeded sessions of one setting against a simulated expert, written as JSON Lines
//! (docs/algorithm.md §9) in the format of `ibps sweep` (it is a one-setting sweep: same
//! header, same rows, same seeds, same resume).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use ibps::Noise;
use ibps_lab::config::Plan;
use ibps_lab::world::{EnvSpec, GridUtility};
use ibps_lab::{ResultsFile, SweepOptions};

use crate::learn_args::LearnArgs;
use crate::progress::{Bars, Quiet};

/// Flags of `ibps run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// An ibps-mdp/1 file (default: the paper's built-in 5 x 5 grid world).
    #[arg(long, requires = "utility")]
    pub mdp: Option<PathBuf>,
    /// A pool of candidate behaviours: an ibps-pool/1 file or a .npy array of shape [N, D]
    /// (one row of D features per candidate); the learner asks about candidates of the pool.
    #[arg(long, requires = "utility", conflicts_with_all = ["mdp", "grid", "tiles", "nearness"])]
    pub pool: Option<PathBuf>,
    /// The built-in grid world's side N (N x N cells, start in the centre, goal in the
    /// upper-right corner; default 5, the paper's).
    #[arg(long, conflicts_with = "mdp")]
    pub grid: Option<usize>,
    /// Describe the grid's cells by a K x K tiling (D = K^2) instead of one-hot cells.
    #[arg(long, conflicts_with = "mdp")]
    pub tiles: Option<usize>,
    /// Describe each of the grid's cells by its nearness to every cell, DECAY^d (0 < DECAY < 1,
    /// at most 20 x 20 cells; the web page's grid uses 0.5); the expert's utility of each cell
    /// is unchanged.
    #[arg(long, value_name = "DECAY", conflicts_with_all = ["mdp", "tiles"])]
    pub nearness: Option<f64>,
    /// The expert's true utility, an ibps-utility/1 file (required with --mdp and --pool).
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
    /// Write JSON Lines here (default: standard output). An existing file of the same run is resumed.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Show K new demonstrations at once (1 to 8) and let the simulated expert choose the best of
    /// them and the best so far, by a tournament of its pairwise judgments (docs/algorithm.md
    /// §11); 1: pairwise verdicts. Interactions still count the demonstrations judged (one row
    /// each). Tabular models only.
    #[arg(long, default_value_t = 1, conflicts_with = "pool")]
    pub choose: usize,
    /// The simulated expert's noise model, MODEL or MODEL:PARAM.
    #[arg(long, default_value_t = Noise::DEFAULT)]
    pub expert_noise: Noise,
    /// A label for this setting in the records.
    #[arg(long)]
    pub setting: Option<String>,
    /// Record the posterior mean after each interaction of every run (default: run 0 only).
    #[arg(long)]
    pub posterior_all: bool,
    /// Zero the wall-time fields, so that two runs' files compare byte for byte.
    #[arg(long)]
    pub no_timing: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Learner settings.
    #[command(flatten)]
    pub learn: LearnArgs,
}

/// Runs `ibps run`.
pub fn run(args: RunArgs) -> Result<()> {
    // The simulated expert never says "can't tell": a default "can't tell" is fitted to it.
    let settings = args.learn.settings_for(false)?;
    anyhow::ensure!(args.runs > 0, "--runs must be at least 1");
    let expert_noise = args.expert_noise.checked()?;
    let environment = match (&args.mdp, &args.pool, &args.utility) {
        (Some(m), _, Some(u)) => EnvSpec::File {
            mdp: m.clone(),
            utility: u.clone(),
        },
        (None, Some(p), Some(u)) => EnvSpec::Pool {
            pool: p.clone(),
            utility: u.clone(),
        },
        (None, None, Some(_)) => anyhow::bail!("--utility needs --mdp or --pool"),
        _ => EnvSpec::Gridworld {
            utility: GridUtility::Distance,
            size: args.grid,
            tiles: args.tiles,
            nearness: args.nearness,
        },
    };
    ibps::select::check_choice(args.choose)?;
    let mut plan = Plan::single_run(
        args.seed,
        args.runs,
        args.interactions,
        args.posterior_all,
        args.setting.clone(),
        environment,
        expert_noise,
        settings,
    );
    plan.settings[0].choose = args.choose;
    if args.choose > 1 && args.setting.is_none() {
        plan.settings[0].label += &format!(" choose={}", args.choose);
    }
    eprintln!(
        "ibps run: {} run(s) x {} interactions, seed {}, expert {expert_noise}, agent {}",
        args.runs,
        args.interactions,
        args.seed,
        settings.agent_noise_spec()
    );
    // Without --out, write to a private temporary file and copy it to standard output.
    let (out, temporary) = match &args.out {
        Some(p) => (p.clone(), false),
        None => (
            std::env::temp_dir().join(format!("ibps-run-{}.jsonl", std::process::id())),
            true,
        ),
    };
    let opts = SweepOptions {
        out: out.clone(),
        shard: None,
        threads: None,
        timing: !args.no_timing,
        command: "run",
    };
    let result = if args.quiet {
        ibps_lab::sweep(&plan, &opts, &Quiet)
    } else {
        ibps_lab::sweep(&plan, &opts, &Bars::new())
    };
    if temporary {
        if result.is_ok() {
            let text = std::fs::read_to_string(&out)
                .with_context(|| format!("cannot read {}", out.display()))?;
            crate::print_stdout(&text)?;
        }
        std::fs::remove_file(&out).ok();
    }
    result?;
    if !temporary {
        // A short summary for a person at the terminal.
        let file = ResultsFile::read(&out)?;
        let random = file
            .header
            .settings
            .first()
            .and_then(|s| s.random_true_utility);
        for r in 0..args.runs {
            let recs: Vec<_> = file
                .lines
                .iter()
                .filter(|l| l.row.run == r)
                .map(|l| &l.row.record)
                .collect();
            if let Some(last) = recs.last() {
                let errors = recs.iter().filter(|x| x.expert_error).count();
                let ms: f64 = recs.iter().map(|x| x.select_ms).sum::<f64>() / recs.len() as f64;
                if let Some(random) = random {
                    let span = last.optimal_true_utility - random;
                    let normalised = if span > 0.0 {
                        format!(
                            "{:.1}% of the way from the mean to the best",
                            100.0 * (last.true_utility - random) / span
                        )
                    } else {
                        "every candidate is equally good".into()
                    };
                    eprintln!(
                        "run {r}: true utility {:.4}, pool mean {random:.4}, best {:.4}: {normalised} after {} interactions; {errors} expert errors; {ms:.1} ms per selection",
                        last.true_utility, last.optimal_true_utility, last.interaction
                    );
                    continue;
                }
                eprintln!(
                    "run {r}: true utility {:.4} of optimal {:.4} ({:.1}%) after {} interactions; {errors} expert errors; {ms:.1} ms per selection",
                    last.true_utility,
                    last.optimal_true_utility,
                    100.0 * last.true_utility / last.optimal_true_utility,
                    last.interaction
                );
            }
        }
        eprintln!("results written to {}", out.display());
    }
    Ok(())
}
