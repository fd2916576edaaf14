//! From results rows to per-run series and to means with 95% confidence intervals.
//!
//! - Every interval is a 95% percentile bootstrap over runs (10,000 resamples, fixed seed: the
//!   tables and figures are reproducible): curves (a mean at every interaction), fractions of
//!   the optimum, error rates, and the interactions to reach 90%. A percentile interval stays
//!   inside the range of the data, so a bounded quantity (a fraction at most 1, a rate in
//!   `[0, 1]`) never gets an interval outside its bounds, as Student's t-interval can.
//! - "Interactions to reach 90% of the optimal true utility" (t90) is the first interaction
//!   after which the true utility stays at or above 90% of the optimum until the last
//!   interaction; a run that does not end there counts as `T + 1` (censored). Paired differences
//!   between two settings use the same bootstrap over runs, pairing run `r` with run `r` (the
//!   runs share their seeds, so they share prior particles, first demonstration and the expert's
//!   random numbers).

use std::collections::BTreeMap;

use anyhow::Result;
use ibps::rng::stream;
use rand::RngExt;

use crate::records::{Header, ResultsFile};

/// One complete run, as series over interactions `1..=T`.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSeries {
    /// Index of the setting in the header.
    pub setting: usize,
    /// Run number.
    pub run: usize,
    /// `<w*, u_bar(pi_EU)>` after each interaction.
    pub true_utility: Vec<f64>,
    /// `<w*, u_bar(pi*)>`.
    pub optimal: f64,
    /// The true utility of a uniformly random behaviour, when the header gives it (a pool's
    /// mean): fractions are then measured from it, `(u - random) / (optimal - random)`.
    pub random: Option<f64>,
    /// Whether the expert erred at each interaction.
    pub errors: Vec<bool>,
    /// The posterior mean after each interaction, when recorded.
    pub posterior_mean: Option<Vec<Vec<f64>>>,
    /// Goal visits after each interaction, when recorded.
    pub goal_visits: Option<Vec<f64>>,
    /// The posterior mean of the learnt noise parameter after each interaction, when learnt.
    pub competence: Option<Vec<f64>>,
}

impl RunSeries {
    /// True utility as a fraction of the optimal one: `(u - random) / (optimal - random)` when
    /// the random behaviour's utility is known and below the optimum, else `u / optimal`.
    pub fn fraction(&self) -> Vec<f64> {
        self.true_utility
            .iter()
            .map(|&u| self.fraction_of(u))
            .collect()
    }

    fn fraction_of(&self, u: f64) -> f64 {
        match self.random {
            Some(r) if self.optimal > r => (u - r) / (self.optimal - r),
            _ => u / self.optimal,
        }
    }

    /// The cumulative expert error rate: errors among the first `k` interactions over `k`.
    pub fn cumulative_error_rate(&self) -> Vec<f64> {
        let mut n = 0usize;
        self.errors
            .iter()
            .enumerate()
            .map(|(i, &e)| {
                n += usize::from(e);
                n as f64 / (i + 1) as f64
            })
            .collect()
    }

    /// The first interaction from which the true utility stays at least `level` of the optimal
    /// up to the last interaction (`None` when the last one is below).
    pub fn first_reaching(&self, level: f64) -> Option<usize> {
        let below = |u: &f64| match self.random {
            Some(r) if self.optimal > r => *u < r + level * (self.optimal - r) - 1e-12,
            _ => *u < level * self.optimal - 1e-12,
        };
        match self.true_utility.iter().rposition(below) {
            None if self.true_utility.is_empty() => None,
            None => Some(1),
            Some(i) if i + 1 == self.true_utility.len() => None,
            Some(i) => Some(i + 2),
        }
    }
}

/// A results file as complete runs.
#[derive(Debug, Clone)]
pub struct Study {
    /// The header.
    pub header: Header,
    /// Complete runs, ordered by (setting, run).
    pub runs: Vec<RunSeries>,
    /// Runs that stopped with an error: `(setting index, run, error)`.
    pub failures: Vec<(usize, usize, String)>,
}

impl Study {
    /// Groups a results file's rows into complete runs (incomplete ones are left out).
    pub fn from_file(file: &ResultsFile) -> Study {
        let t = file.header.interactions;
        let mut by_run: BTreeMap<(usize, usize), Vec<&crate::records::Line>> = BTreeMap::new();
        for l in &file.lines {
            by_run.entry((l.key.0, l.key.1)).or_default().push(l);
        }
        let runs = by_run
            .into_iter()
            .filter_map(|((s, r), mut ls)| {
                ls.sort_by_key(|l| l.key.2);
                ls.dedup_by_key(|l| l.key.2);
                if ls.len() != t {
                    return None;
                }
                let rows: Vec<_> = ls.iter().map(|l| &l.row).collect();
                let all = |f: &dyn Fn(&crate::records::Row) -> bool| rows.iter().all(|r| f(r));
                Some(RunSeries {
                    setting: s,
                    run: r,
                    true_utility: rows.iter().map(|x| x.record.true_utility).collect(),
                    optimal: rows[0].record.optimal_true_utility,
                    random: file
                        .header
                        .settings
                        .get(s)
                        .and_then(|h| h.random_true_utility),
                    errors: rows.iter().map(|x| x.record.expert_error).collect(),
                    posterior_mean: all(&|x| x.posterior_mean.is_some()).then(|| {
                        rows.iter()
                            .map(|x| x.posterior_mean.clone().unwrap_or_default())
                            .collect()
                    }),
                    goal_visits: all(&|x| x.goal_visits.is_some()).then(|| {
                        rows.iter()
                            .map(|x| x.goal_visits.unwrap_or_default())
                            .collect()
                    }),
                    competence: all(&|x| x.record.competence.is_some()).then(|| {
                        rows.iter()
                            .map(|x| x.record.competence.map_or(f64::NAN, |c| c.mean))
                            .collect()
                    }),
                })
            })
            .collect();
        Study {
            header: file.header.clone(),
            runs,
            failures: file
                .failures
                .iter()
                .map(|f| (f.key.0, f.key.1, f.failure.error.clone()))
                .collect(),
        }
    }

    /// Reads a results file.
    ///
    /// # Errors
    /// Errors of [`ResultsFile::read`].
    pub fn read(path: &std::path::Path) -> Result<Study> {
        Ok(Study::from_file(&ResultsFile::read(path)?))
    }

    /// The complete runs of setting `s`.
    pub fn runs_of(&self, s: usize) -> Vec<&RunSeries> {
        self.runs.iter().filter(|r| r.setting == s).collect()
    }

    /// A per-interaction curve of setting `s`: the mean over runs of `metric`'s series with its
    /// percentile-bootstrap interval.
    pub fn curve(&self, s: usize, metric: impl Fn(&RunSeries) -> Vec<f64>) -> Vec<Interval> {
        let series: Vec<Vec<f64>> = self.runs_of(s).into_iter().map(metric).collect();
        let t = series.iter().map(Vec::len).min().unwrap_or(0);
        (0..t)
            .map(|i| bootstrap_mean(&series.iter().map(|x| x[i]).collect::<Vec<_>>()))
            .collect()
    }
}

/// A mean and its 95% confidence interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// The sample mean.
    pub mean: f64,
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// Sample size.
    pub n: usize,
}

/// The 0.975 quantile of Student's t with `df` degrees of freedom.
pub fn t_975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::INFINITY,
        1..=30 => T[df - 1],
        // Cornish-Fisher expansion around the normal quantile: within 1e-3 beyond 30 df.
        _ => {
            let (z, n) = (1.959_964f64, df as f64);
            z + (z.powi(3) + z) / (4.0 * n)
                + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * n * n)
        }
    }
}

/// The mean of `xs` with Student's t 95% interval (a single value has an infinite interval; no
/// values give NaN).
pub fn t_interval(xs: &[f64]) -> Interval {
    let n = xs.len();
    let mean = xs.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return Interval {
            mean,
            lo: f64::NEG_INFINITY,
            hi: f64::INFINITY,
            n,
        };
    }
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let h = t_975(n - 1) * (var / n as f64).sqrt();
    Interval {
        mean,
        lo: mean - h,
        hi: mean + h,
        n,
    }
}

/// Resamples of the percentile bootstrap.
pub const BOOTSTRAP_RESAMPLES: usize = 10_000;

/// The mean of `xs` with a 95% percentile-bootstrap interval over `xs` (seeded: reproducible).
pub fn bootstrap_mean(xs: &[f64]) -> Interval {
    let n = xs.len();
    let mean = xs.iter().sum::<f64>() / n as f64;
    if n == 0 {
        return Interval {
            mean,
            lo: f64::NAN,
            hi: f64::NAN,
            n,
        };
    }
    let mut rng = stream(0x1b05, &[n as u64]);
    let mut means: Vec<f64> = (0..BOOTSTRAP_RESAMPLES)
        .map(|_| (0..n).map(|_| xs[rng.random_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    let at =
        |q: f64| means[((q * BOOTSTRAP_RESAMPLES as f64) as usize).min(BOOTSTRAP_RESAMPLES - 1)];
    Interval {
        mean,
        lo: at(0.025),
        hi: at(0.975),
        n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_interval_matches_a_hand_computation() {
        let i = t_interval(&[1.0, 2.0, 3.0]);
        assert!((i.mean - 2.0).abs() < 1e-12);
        // s = 1, t_{.975,2} = 4.303, half-width 4.303 / sqrt(3).
        assert!((i.hi - 2.0 - 4.303 / 3f64.sqrt()).abs() < 1e-9);
        assert!(t_975(40) > 2.02 && t_975(40) < 2.022);
    }

    #[test]
    fn bootstrap_intervals_respect_the_bounds_of_the_data() {
        // a rate near 0 with one outlier: Student's t goes below 0, the bootstrap does not
        let mut xs = vec![0.0; 20];
        xs.push(0.6);
        assert!(t_interval(&xs).lo < 0.0);
        let b = bootstrap_mean(&xs);
        assert!(b.lo >= 0.0 && b.hi <= 0.6 && b.lo <= b.mean && b.mean <= b.hi);
    }

    #[test]
    fn bootstrap_interval_is_reproducible_and_brackets_the_mean() {
        let xs: Vec<f64> = (0..21).map(|i| (i % 7) as f64).collect();
        let (a, b) = (bootstrap_mean(&xs), bootstrap_mean(&xs));
        assert_eq!(a, b);
        assert!(a.lo < a.mean && a.mean < a.hi);
    }

    #[test]
    fn run_series_metrics() {
        let r = RunSeries {
            setting: 0,
            run: 0,
            true_utility: vec![0.1, 0.95, 0.5, 1.0],
            optimal: 1.0,
            random: None,
            errors: vec![true, false, true, false],
            posterior_mean: None,
            goal_visits: None,
            competence: None,
        };
        // 0.95 at t = 2 is not counted: the curve falls back to 0.5 at t = 3
        assert_eq!(r.first_reaching(0.9), Some(4));
        assert_eq!(r.first_reaching(0.99), Some(4));
        assert_eq!(r.first_reaching(0.05), Some(1));
        let never = RunSeries {
            true_utility: vec![1.0, 0.2],
            ..r.clone()
        };
        assert_eq!(never.first_reaching(0.9), None);
        assert_eq!(r.cumulative_error_rate(), vec![1.0, 0.5, 2.0 / 3.0, 0.5]);
    }

    /// Negative utilities: `u / optimal` would read 2 for an answer twice as bad as the best;
    /// measured from the random behaviour's utility the fraction reads right.
    #[test]
    fn fractions_are_measured_from_the_random_utility_when_it_is_known() {
        let r = RunSeries {
            setting: 0,
            run: 0,
            true_utility: vec![-2.0, -1.5, -1.0],
            optimal: -1.0,
            random: Some(-3.0),
            errors: vec![false; 3],
            posterior_mean: None,
            goal_visits: None,
            competence: None,
        };
        assert_eq!(r.fraction(), vec![0.5, 0.75, 1.0]);
        assert_eq!(r.first_reaching(0.7), Some(2));
        assert_eq!(r.first_reaching(0.8), Some(3));
        let plain = RunSeries { random: None, ..r };
        assert_eq!(plain.fraction(), vec![2.0, 1.5, 1.0]);
    }
}
