//! `ibps mdp`: inspect an `ibps-mdp/1` file, or write a generated grid world as one.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use ibps::GridWorld;
use ibps::mdp::{Features, Mdp, MdpFile, load_mdp};

/// `ibps mdp` subcommands.
#[derive(Subcommand, Debug)]
pub enum MdpCommand {
    /// Print what an ibps-mdp/1 file holds (states, actions, reachable states, D, one-hot or
    /// not, terminal states), or its first error.
    Check {
        /// The file.
        file: PathBuf,
        /// Particles the learner would use (for the dimension warning).
        #[arg(long, default_value_t = ibps::Settings::default().posterior.particles)]
        particles: usize,
    },
    /// Write the built-in grid world (N x N, the paper's dynamics, start in the centre, goal in
    /// the upper-right corner) as an ibps-mdp/1 file, with its true utility beside it.
    Grid(GridArgs),
    /// Write the 500-state Taxi world with its five hand-written features (delivered, in taxi,
    /// ...) as an ibps-mdp/1 file, with its true utility beside it.
    Taxi {
        /// The MDP file to write.
        #[arg(long)]
        out: PathBuf,
        /// Also write the true utility as an ibps-utility/1 file.
        #[arg(long)]
        utility_out: Option<PathBuf>,
    },
}

/// Flags of `ibps mdp grid`.
#[derive(Args, Debug)]
pub struct GridArgs {
    /// Side N of the N x N grid.
    #[arg(long, default_value_t = 5)]
    pub grid: usize,
    /// Describe the cells by a K x K tiling (D = K^2) instead of one-hot cells.
    #[arg(long)]
    pub tiles: Option<usize>,
    /// The MDP file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the true utility (w* ~ 2^-d per cell, or per tile) as an ibps-utility/1 file.
    #[arg(long)]
    pub utility_out: Option<PathBuf>,
}

/// Runs `ibps mdp ...`.
pub fn run(cmd: MdpCommand) -> Result<()> {
    match cmd {
        MdpCommand::Check { file, particles } => {
            let mdp = load_mdp(&file)?;
            crate::print_stdout(&describe(&mdp, particles))?;
            Ok(())
        }
        MdpCommand::Grid(args) => {
            let g = GridWorld::square(args.grid);
            let mdp = g.build_tiled(args.tiles)?;
            let w = g.true_utility_tiled(args.tiles)?;
            write(&mdp, &args.out, &w, args.utility_out.as_ref())
        }
        MdpCommand::Taxi { out, utility_out } => write(
            &ibps::env::taxi::taxi()?,
            &out,
            &ibps::env::taxi::true_utility(),
            utility_out.as_ref(),
        ),
    }
}

/// Writes an MDP file and, when asked, its utility file.
fn write(mdp: &Mdp, out: &Path, w: &[f64], utility_out: Option<&PathBuf>) -> Result<()> {
    let text = serde_json::to_string(&MdpFile::from_mdp(mdp))?;
    std::fs::write(out, text + "\n").with_context(|| format!("cannot write {}", out.display()))?;
    eprintln!(
        "wrote {} ({} states, {} actions, D = {})",
        out.display(),
        mdp.n_states(),
        mdp.n_actions(),
        mdp.dim()
    );
    if let Some(u) = utility_out {
        let text = serde_json::json!({"format": "ibps-utility/1", "weights": w});
        std::fs::write(u, text.to_string() + "\n")
            .with_context(|| format!("cannot write {}", u.display()))?;
        eprintln!("wrote {}", u.display());
    }
    Ok(())
}

/// The report of `ibps mdp check`.
fn describe(mdp: &Mdp, particles: usize) -> String {
    let n = mdp.n_states();
    let terminal = mdp.terminal_states();
    let features = match mdp.features() {
        Features::OneHot => "one-hot (one dimension per state)".to_string(),
        Features::Dense { .. } if mdp.features_are_indicators() => {
            "one-hot per row: an aggregation of the states into D groups".to_string()
        }
        Features::Dense { .. } => "general (not one-hot)".to_string(),
    };
    let shown: Vec<String> = terminal.iter().take(10).map(|&s| name(mdp, s)).collect();
    let more = if terminal.len() > 10 { ", ..." } else { "" };
    let mut out = format!(
        "name: {}\nstates: {n}\nactions: {}\nreachable states: {} of {n}\nfeature dimension D: {}\nfeatures: {features}\nterminal states: {}{}\n",
        if mdp.name().is_empty() {
            "(none)"
        } else {
            mdp.name()
        },
        mdp.n_actions(),
        mdp.reachable_states(),
        mdp.dim(),
        terminal.len(),
        if shown.is_empty() {
            String::new()
        } else {
            format!(" ({}{more})", shown.join(", "))
        },
    );
    if let Some(w) = ibps::dimension_warning(mdp.dim(), particles) {
        out.push_str(&format!("warning: {w}\n"));
    }
    out
}

fn name(mdp: &Mdp, s: usize) -> String {
    mdp.state_names()
        .map_or_else(|| s.to_string(), |names| format!("{s} {}", names[s]))
}
