//! The comparison table (markdown): interactions needed to reach 90% of the optimal true utility,
//! per setting, with 95% confidence intervals over runs, plus the numbers the paper's claims rest
//! on, and paired differences between chosen settings.

// `TeacherSpec` is `Copy` today but new variants may change that: keep borrowing it.
#![allow(clippy::needless_borrows_for_generic_args)]

use std::fmt::Write;

use anyhow::{Context, Result};

use crate::stats::{Interval, RunSeries, Study, bootstrap_mean};

/// The level of "reaching" the optimum.
pub const LEVEL: f64 = 0.9;

/// Per-run summaries of one setting.
struct Summary {
    /// Interactions to reach the level (`T + 1` for a run that never does).
    reach: Vec<f64>,
    /// How many runs reached it.
    reached: usize,
    /// Fraction of optimal at the last interaction.
    last: Vec<f64>,
    /// Mean fraction of optimal over all interactions (area under the curve / T).
    auc: Vec<f64>,
    /// Expert error rate over all interactions.
    errors: Vec<f64>,
    /// Expert error rate during the first `k` interactions, for each requested `k`.
    errors_at: Vec<Vec<f64>>,
}

fn summarise(runs: &[&RunSeries], t: usize, error_at: &[usize]) -> Summary {
    let reach_of = |r: &RunSeries| r.first_reaching(LEVEL);
    Summary {
        reach: runs
            .iter()
            .map(|r| reach_of(r).unwrap_or(t + 1) as f64)
            .collect(),
        reached: runs.iter().filter(|r| reach_of(r).is_some()).count(),
        last: runs
            .iter()
            .map(|r| r.fraction().last().copied().unwrap_or(f64::NAN))
            .collect(),
        auc: runs
            .iter()
            .map(|r| r.fraction().iter().sum::<f64>() / t as f64)
            .collect(),
        errors: runs
            .iter()
            .map(|r| r.errors.iter().filter(|&&e| e).count() as f64 / t as f64)
            .collect(),
        errors_at: error_at
            .iter()
            .map(|&k| {
                runs.iter()
                    .map(|r| r.cumulative_error_rate()[k.clamp(1, t) - 1])
                    .collect()
            })
            .collect(),
    }
}

fn fmt(i: Interval, digits: usize) -> String {
    let num = |x: f64| {
        let s = format!("{x:.digits$}");
        // Never "-0.0": a tiny negative rounds to zero.
        match s.strip_prefix('-') {
            Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
            _ => s,
        }
    };
    format!("{} [{}, {}]", num(i.mean), num(i.lo), num(i.hi))
}

/// The markdown table of `study`; `pairs` adds paired differences `A - B` between settings;
/// `error_at` adds columns of the expert's error rate during the first `k` interactions.
///
/// # Errors
/// A label in `pairs` that is not in the results.
pub fn markdown(study: &Study, pairs: &[(String, String)], error_at: &[usize]) -> Result<String> {
    let h = &study.header;
    let t = h.interactions;
    let mut out = String::new();
    let extra: String = error_at
        .iter()
        .map(|k| format!(" expert error rate, t = 1..{k} |"))
        .collect();
    let extra_rule = "---|".repeat(error_at.len());
    let cells = |m: &Summary| -> String {
        m.errors_at
            .iter()
            .map(|e| format!(" {} |", fmt(bootstrap_mean(e), 3)))
            .collect()
    };
    let _ = writeln!(
        out,
        "| setting | teacher | agent noise | strategy | runs | reached 90% | interactions to 90% of optimal | fraction of optimal at t = {t} | mean fraction of optimal, t = 1..{t} | expert error rate, t = 1..{t} |{extra}"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|{extra_rule}");
    for (s, set) in h.settings.iter().enumerate() {
        let runs = study.runs_of(s);
        if runs.is_empty() {
            continue;
        }
        let m = summarise(&runs, t, error_at);
        let teacher = serde_json::to_value(&set.teacher)
            .map(|v| compact(&v))
            .unwrap_or_default();
        let censored = if m.reached < runs.len() { "≥ " } else { "" };
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {}/{} | {censored}{} | {} | {} | {} |{}",
            set.label,
            teacher,
            set.learner.agent_noise_spec(),
            serde_json::to_value(set.learner.strategy)
                .map(|v| compact(&v))
                .unwrap_or_default(),
            runs.len(),
            m.reached,
            runs.len(),
            fmt(bootstrap_mean(&m.reach), 1),
            fmt(bootstrap_mean(&m.last), 3),
            fmt(bootstrap_mean(&m.auc), 3),
            fmt(bootstrap_mean(&m.errors), 3),
            cells(&m),
        );
    }
    let _ = writeln!(
        out,
        "\nMeans over runs with 95% percentile-bootstrap intervals over runs (10,000 resamples; they stay \
         within the range of the data). Interactions to 90%: the first interaction after which the fraction \
         of optimal stays at or above 0.9; a run that does not end there within {t} interactions counts as {}, \
         marked ≥. Fraction of optimal = <w*, u(pi_EU)> / <w*, u(pi*)>, or, where the header gives the true \
         utility of a uniformly random behaviour (a pool's mean), (u - random) / (optimal - random).",
        t + 1
    );
    if !study.failures.is_empty() {
        let _ = writeln!(
            out,
            "\nRuns that stopped with an error (recorded in the results file, left out of the table):\n"
        );
        for (s, r, e) in &study.failures {
            let _ = writeln!(out, "- {} run {r}: {e}", h.settings[*s].label);
        }
    }
    if !pairs.is_empty() {
        let _ = writeln!(
            out,
            "\n| A − B (paired by run) | runs | interactions to 90% | mean fraction of optimal | expert error rate, t = 1..{t} |{extra}\n|---|---|---|---|---|{extra_rule}"
        );
        for (a, b) in pairs {
            let ia = h
                .setting_index(a)
                .with_context(|| format!("no setting `{a}` in the results"))?;
            let ib = h
                .setting_index(b)
                .with_context(|| format!("no setting `{b}` in the results"))?;
            let ra = study.runs_of(ia);
            let rb = study.runs_of(ib);
            let both: Vec<(&RunSeries, &RunSeries)> = ra
                .iter()
                .filter_map(|x| rb.iter().find(|y| y.run == x.run).map(|y| (*x, *y)))
                .collect();
            let (sa, sb) = (
                summarise(&both.iter().map(|p| p.0).collect::<Vec<_>>(), t, error_at),
                summarise(&both.iter().map(|p| p.1).collect::<Vec<_>>(), t, error_at),
            );
            let diff = |x: &[f64], y: &[f64]| -> Vec<f64> {
                x.iter().zip(y).map(|(p, q)| p - q).collect()
            };
            let at: String = sa
                .errors_at
                .iter()
                .zip(&sb.errors_at)
                .map(|(x, y)| format!(" {} |", fmt(bootstrap_mean(&diff(x, y)), 3)))
                .collect();
            let _ = writeln!(
                out,
                "| {a} − {b} | {} | {} | {} | {} |{at}",
                both.len(),
                fmt(bootstrap_mean(&diff(&sa.reach, &sb.reach)), 1),
                fmt(bootstrap_mean(&diff(&sa.auc, &sb.auc)), 3),
                fmt(bootstrap_mean(&diff(&sa.errors, &sb.errors)), 3),
            );
        }
        let _ = writeln!(
            out,
            "\nPaired differences: run r of A against run r of B (same seed), mean with a 95% percentile-bootstrap interval over runs."
        );
    }
    Ok(out)
}

/// A JSON value as a short string: `noisy ridge-integrated:1` for `{"kind":"noisy","noise":{...}}`.
fn compact(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(s) => s.clone(),
        serde_json::Value::Object(m) => {
            if let Ok(noise) = serde_json::from_value::<ibps::Noise>(v.clone()) {
                return noise.to_string();
            }
            if let (Some(model), param) = (m.get("model"), m.get("param")) {
                let model = compact(model);
                return match param {
                    Some(p) => format!("{model}:{p}"),
                    None => model,
                };
            }
            m.iter()
                .map(|(k, x)| {
                    if k == "kind" {
                        compact(x)
                    } else {
                        format!("{k}={}", compact(x))
                    }
                })
                .collect::<Vec<_>>()
                .join(" ")
        }
        other => other.to_string(),
    }
}
