//! The `ibps` command: run IBPS sessions and sweeps against a simulated expert, merge, plot and
//! tabulate their results, teach one in the browser (`ibps teach`), and print Lemma 1's bound.

mod learn_args;
mod mdp_cmd;
mod progress;
mod report;
mod run;
mod sweep;
mod teach;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Interactive Bayesian Policy Search: teach a robot by preference.
#[derive(Parser)]
#[command(name = "ibps", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run seeded IBPS sessions against a simulated expert (built-in grid world by default);
    /// writes one JSON line per interaction.
    Run(Box<run::RunArgs>),
    /// Run every setting x run of a sweep file in parallel (resumable, shardable); JSON Lines.
    Sweep(Box<sweep::SweepArgs>),
    /// Join the results files of a sharded sweep into one canonical file.
    Merge(sweep::MergeArgs),
    /// Draw the paper's figures (PNG and SVG) from a results file.
    Plot(report::PlotArgs),
    /// Print the comparison table (markdown): interactions to reach 90% of the optimum, with CIs.
    Table(report::TableArgs),
    /// Teach a robot in the browser, or serve the robot HTTP API: prints the URL.
    Teach(teach::TeachArgs),
    /// Inspect an ibps-mdp/1 file (`check`), or write a generated grid world as one (`grid`).
    #[command(subcommand)]
    Mdp(mdp_cmd::MdpCommand),
    /// Print Lemma 1's constant L_N(M) = M/19.6433 for the ridge-integrated noise model.
    Bound {
        /// The noise parameter M (a number or a fraction like 1/4).
        #[arg(long, value_parser = parse_positive)]
        m: f64,
    },
}

fn parse_positive(s: &str) -> Result<f64, String> {
    match ibps::noise::parse_number(s) {
        Some(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err(format!("`{s}` is not a positive number")),
    }
}

/// Writes `text` to standard output. A reader that closed the pipe early (`ibps run | head`) is
/// not an error: the command ends quietly, as Unix filters do.
///
/// # Errors
/// Any other write error, such as a full disk.
pub(crate) fn print_stdout(text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(anyhow::Error::new(e).context("cannot write to standard output"))
        }
        _ => Ok(()),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => run::run(*args),
        Command::Sweep(args) => sweep::run(*args),
        Command::Merge(args) => sweep::run_merge(args),
        Command::Plot(args) => report::plot(args),
        Command::Table(args) => report::table(args),
        Command::Teach(args) => teach::run(args),
        Command::Mdp(cmd) => mdp_cmd::run(cmd),
        Command::Bound { m } => print_stdout(&format!("{}\n", ibps::lemma1_constant(m))),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprint!("{}", error_report(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes, a line each. A cause whose text the line above already ends with
/// (an error that prints its source, such as a file's name before what is wrong inside it) is
/// not repeated.
fn error_report(e: &anyhow::Error) -> String {
    let mut out = format!("error: {e}\n");
    let mut last = e.to_string();
    for cause in e.chain().skip(1) {
        let text = cause.to_string();
        if !last.ends_with(&text) {
            out.push_str(&format!("  caused by: {text}\n"));
        }
        last = text;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::error_report;

    #[test]
    fn a_cause_the_line_above_already_shows_is_not_repeated() {
        let inner = ibps::Error::Json {
            line: 1,
            column: 0,
            message: "EOF while parsing a value".into(),
        };
        let e =
            anyhow::Error::new(inner.in_file("/dev/null")).context("cannot load the MDP /dev/null");
        assert_eq!(
            error_report(&e),
            "error: cannot load the MDP /dev/null\n  caused by: /dev/null: line 1, column 0: EOF while parsing a value\n"
        );
    }
}
