//! `ibps plot` and `ibps table`: figures and the comparison table from a results file.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use ibps_lab::plot::{PlotOptions, plot_all};
use ibps_lab::stats::Study;

/// Flags of `ibps plot`.
#[derive(Args, Debug)]
pub struct PlotArgs {
    /// A results file (from `ibps run`, `ibps sweep` or `ibps merge`).
    pub results: PathBuf,
    /// Where the PNG and SVG files go.
    #[arg(long, default_value = "figures")]
    pub out_dir: PathBuf,
    /// The setting whose run the posterior-mean figures show (default: the last one that recorded it).
    #[arg(long)]
    pub setting: Option<String>,
    /// The run the posterior-mean figures show (default: the first that recorded it).
    #[arg(long)]
    pub run: Option<usize>,
}

/// Runs `ibps plot`.
pub fn plot(args: PlotArgs) -> Result<()> {
    let study = Study::read(&args.results)?;
    let written = plot_all(
        &study,
        &args.out_dir,
        &PlotOptions {
            setting: args.setting,
            run: args.run,
        },
    )
    .with_context(|| format!("plotting {}", args.results.display()))?;
    for p in written {
        eprintln!("wrote {}", p.display());
    }
    Ok(())
}

/// Flags of `ibps table`.
#[derive(Args, Debug)]
pub struct TableArgs {
    /// A results file.
    pub results: PathBuf,
    /// Add the paired difference A - B, as "A,B" (labels of two settings). Repeatable.
    #[arg(long, value_name = "A,B")]
    pub compare: Vec<String>,
    /// Add columns of the expert's error rate during the first K interactions. Repeatable.
    #[arg(long, value_name = "K")]
    pub error_at: Vec<usize>,
    /// Write the markdown here (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs `ibps table`.
pub fn table(args: TableArgs) -> Result<()> {
    let study = Study::read(&args.results)?;
    let pairs = args
        .compare
        .iter()
        .map(|c| {
            c.split_once(',')
                .map(|(a, b)| (a.trim().to_string(), b.trim().to_string()))
                .with_context(|| format!("--compare `{c}` is not A,B"))
        })
        .collect::<Result<Vec<_>>>()?;
    let md = ibps_lab::table::markdown(&study, &pairs, &args.error_at)?;
    match &args.out {
        Some(p) => {
            std::fs::write(p, &md).with_context(|| format!("cannot write {}", p.display()))?
        }
        None => crate::print_stdout(&md)?,
    }
    Ok(())
}
