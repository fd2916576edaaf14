//! How `ibps sweep` and `ibps run` show a sweep's progress: bars on a terminal (one overall bar
//! with the time left, one per setting), one line per finished run elsewhere; with `--quiet`,
//! only the warnings.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use ibps_lab::config::Plan;
use ibps_lab::records::Row;
use ibps_lab::sweep::Progress;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Prints a setting's warning on standard error.
fn warn(label: &str, text: &str) {
    eprintln!("warning: setting `{label}`: {text}");
}

/// Warnings only (`--quiet`).
pub struct Quiet;

impl Progress for Quiet {
    fn warning(&self, label: &str, text: &str) {
        warn(label, text);
    }
}

/// The bars, made when the sweep starts.
struct Drawn {
    overall: ProgressBar,
    settings: Vec<ProgressBar>,
    labels: Vec<String>,
    jobs: usize,
    interactions: u64,
}

/// Progress bars on standard error, or a line per finished run where it is not a terminal.
pub struct Bars {
    multi: MultiProgress,
    drawn: OnceLock<Drawn>,
    started: Instant,
    finished: AtomicUsize,
}

impl Bars {
    /// Bars drawn on standard error (hidden, with a line per run instead, off a terminal).
    pub fn new() -> Bars {
        Bars {
            multi: MultiProgress::with_draw_target(ProgressDrawTarget::stderr()),
            drawn: OnceLock::new(),
            started: Instant::now(),
            finished: AtomicUsize::new(0),
        }
    }
}

fn style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template).expect("valid progress template")
}

impl Progress for Bars {
    fn warning(&self, label: &str, text: &str) {
        self.multi.suspend(|| warn(label, text));
    }

    fn note(&self, text: &str) {
        self.multi.suspend(|| eprintln!("{text}"));
    }

    fn start(&self, plan: &Plan, todo: &[(usize, usize)]) {
        let t = plan.interactions as u64;
        let overall = self.multi.add(ProgressBar::new(todo.len() as u64 * t));
        overall.set_style(style(
            "{prefix:>24} {bar:30} {pos}/{len} interactions {elapsed_precise} eta {eta_precise}",
        ));
        overall.set_prefix("all settings");
        let settings = plan
            .settings
            .iter()
            .enumerate()
            .map(|(s, set)| {
                let n = todo.iter().filter(|j| j.0 == s).count() as u64;
                let b = self.multi.add(ProgressBar::new(n * t));
                b.set_style(style("{prefix:>24} {bar:30} {pos}/{len} {msg}"));
                b.set_prefix(set.label.clone());
                b
            })
            .collect();
        let labels = plan.settings.iter().map(|s| s.label.clone()).collect();
        self.drawn
            .set(Drawn {
                overall,
                settings,
                labels,
                jobs: todo.len(),
                interactions: t,
            })
            .ok();
    }

    fn interaction(&self, setting: usize) {
        if let Some(d) = self.drawn.get() {
            d.settings[setting].inc(1);
            d.overall.inc(1);
        }
    }

    fn run_done(&self, setting: usize, run: usize, outcome: Result<&Row, &str>) {
        let Some(d) = self.drawn.get() else {
            return;
        };
        let k = self.finished.fetch_add(1, Ordering::SeqCst) + 1;
        match outcome {
            Ok(last) => {
                if self.multi.is_hidden() {
                    eprintln!(
                        "[{k}/{}] {} run {run}: true utility {:.4} of the best {:.4} after {} interactions ({:.0} s elapsed)",
                        d.jobs,
                        d.labels[setting],
                        last.record.true_utility,
                        last.record.optimal_true_utility,
                        last.record.interaction,
                        self.started.elapsed().as_secs_f64()
                    );
                } else {
                    d.settings[setting].set_message(format!("last: run {run}"));
                }
            }
            Err(_) => {
                // The run's remaining interactions will not come: fill its part of the bars.
                d.settings[setting].inc(d.interactions);
                d.overall.inc(d.interactions);
            }
        }
    }

    fn finish(&self) {
        self.multi.clear().ok();
    }
}
