//! `ibps sweep` and `ibps merge`.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use ibps_lab::config::{Override, Plan};
use ibps_lab::records::Shard;
use ibps_lab::{SweepOptions, merge::merge, sweep};

use crate::progress::{Bars, Quiet};

/// Flags of `ibps sweep`.
#[derive(Args, Debug)]
pub struct SweepArgs {
    /// The sweep file (TOML; see experiments/).
    pub file: PathBuf,
    /// The results file; an existing one of the same sweep is resumed.
    #[arg(long, default_value = "results.jsonl")]
    pub out: PathBuf,
    /// Run only shard I of N (1-based): the jobs k = setting * runs + run with k % N == I - 1.
    #[arg(long)]
    pub shard: Option<Shard>,
    /// Master seed (overrides the file's `seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Runs per setting (overrides the file's `runs`).
    #[arg(long)]
    pub runs: Option<usize>,
    /// Interactions per run (overrides the file's `interactions`).
    #[arg(long)]
    pub interactions: Option<usize>,
    /// Override any key, as KEY=VALUE in TOML: `learner.particles=200`, `teacher.noise="noiseless"`.
    /// `learner.*`, `teacher.*` and `environment.*` apply to every setting. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<Override>,
    /// Worker threads (default: one per core). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Zero the wall-time fields, so that files compare byte for byte.
    #[arg(long)]
    pub no_timing: bool,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Runs `ibps sweep`.
pub fn run(args: SweepArgs) -> Result<()> {
    let mut overrides = args.set.clone();
    let mut top = |k: &str, v: Option<i64>| {
        if let Some(v) = v {
            overrides.push(Override {
                path: vec![k.into()],
                value: toml::Value::Integer(v),
            });
        }
    };
    let as_i64 = |x: u64| i64::try_from(x).map_err(|_| anyhow::anyhow!("{x} is too large"));
    top("seed", args.seed.map(as_i64).transpose()?);
    top("runs", args.runs.map(|x| x as i64));
    top("interactions", args.interactions.map(|x| x as i64));
    let plan = Plan::load(&args.file, &overrides)?;
    if !args.quiet {
        eprintln!(
            "ibps sweep {}: {} setting(s) x {} run(s) x {} interactions, seed {}{} -> {}",
            args.file.display(),
            plan.settings.len(),
            plan.runs,
            plan.interactions,
            plan.seed,
            args.shard
                .map(|s| format!(", shard {s}"))
                .unwrap_or_default(),
            args.out.display()
        );
    }
    let clock = Instant::now();
    let opts = SweepOptions {
        out: args.out.clone(),
        shard: args.shard,
        threads: args.threads,
        timing: !args.no_timing,
        command: "sweep",
    };
    let summary = if args.quiet {
        sweep(&plan, &opts, &Quiet)
    } else {
        sweep(&plan, &opts, &Bars::new())
    }?;
    if !args.quiet {
        eprintln!(
            "done: {} run(s) now, {} resumed, in {:.1} s wall; results in {}",
            summary.ran,
            summary.skipped,
            clock.elapsed().as_secs_f64(),
            args.out.display()
        );
    }
    Ok(())
}

/// Flags of `ibps merge`.
#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The shards' results files.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// The merged results file.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `ibps merge`.
pub fn run_merge(args: MergeArgs) -> Result<()> {
    let s = merge(&args.inputs, &args.out)?;
    eprintln!(
        "merged {} file(s): {} complete run(s){}{} -> {}",
        args.inputs.len(),
        s.runs,
        if s.missing > 0 {
            format!(", {} run(s) still missing", s.missing)
        } else {
            String::new()
        },
        if s.dropped_rows > 0 {
            format!(", {} row(s) of incomplete runs dropped", s.dropped_rows)
        } else {
            String::new()
        },
        args.out.display()
    );
    Ok(())
}
