//! The paper's figures from a results file, as PNG and SVG (plotters with embedded DejaVu Sans,
//! so no system fonts are needed).
//!
//! | file | paper | what |
//! | --- | --- | --- |
//! | `true-utility` | Fig. 1.e | true utility of the EU-optimal policy vs interactions, per setting: mean over runs and 95% percentile-bootstrap band; the optimum dashed; more than six settings as small multiples |
//! | `expert-error` | Fig. 1.f | the expert's error rate during the first k interactions, per setting: mean and 95% percentile-bootstrap band |
//! | `posterior-mean` | Fig. 1.c | the posterior mean utility of every state over the interactions of one run |
//! | `posterior-heatmap` | Fig. 1.d | for grid layouts: the true utility and the final posterior mean of that run on the grid |
//! | `competence` | | the posterior mean of the learnt noise parameter `M` vs interactions, per setting that learns it: mean over runs and 95% band |
//! | `goal-visits` | Fig. 1.b | goal visits vs interactions, when the rows carry `goal_visits` |

use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::stats::{Interval, RunSeries, Study};

/// Figure size in pixels.
const SIZE: (u32, u32) = (1000, 650);
/// A colour-blind-safe palette (Okabe and Ito), then darker repeats.
const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
    RGBColor(160, 140, 20),
];
const FONT: &str = "sans-serif";

fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Registers the embedded font once per process.
fn fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType font shipped by the `dejavu` crate.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
        let _ = plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold());
    });
}

/// Which run the per-run figures show.
#[derive(Debug, Clone, Default)]
pub struct PlotOptions {
    /// The setting (default: the last one whose runs recorded the posterior mean).
    pub setting: Option<String>,
    /// The run (default: the first with a recorded posterior mean).
    pub run: Option<usize>,
}

/// Writes every figure the file supports into `dir` (`NAME.png` and `NAME.svg`); returns the
/// paths written.
///
/// # Errors
/// A results file without complete runs; an unknown `--setting`; drawing or I/O errors.
pub fn plot_all(study: &Study, dir: &Path, opts: &PlotOptions) -> Result<Vec<PathBuf>> {
    fonts();
    anyhow::ensure!(
        !study.runs.is_empty(),
        "the results have no complete run to plot"
    );
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut written = Vec::new();
    let mut both = |name: &str, f: &dyn Fn(Area<'_>) -> Result<()>| -> Result<()> {
        let png = dir.join(format!("{name}.png"));
        let svg = dir.join(format!("{name}.svg"));
        {
            let root = BitMapBackend::new(&png, SIZE).into_drawing_area();
            f(Area::Png(root.clone()))?;
            root.present()
                .map_err(|e| anyhow!("{}: {e}", png.display()))?;
        }
        {
            let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
            f(Area::Svg(root.clone()))?;
            root.present()
                .map_err(|e| anyhow!("{}: {e}", svg.display()))?;
        }
        written.push(png);
        written.push(svg);
        Ok(())
    };
    let t = study.header.interactions;
    let n_runs = |s| study.runs_of(s).len();
    let settings: Vec<usize> = (0..study.header.settings.len())
        .filter(|&s| n_runs(s) > 0)
        .collect();
    let label = |s: usize| format!("{} ({} runs)", study.header.settings[s].label, n_runs(s));

    // Fig. 1.e: true utility of the EU-optimal policy.
    let curves: Vec<(String, Vec<Interval>)> = settings
        .iter()
        .map(|&s| (label(s), study.curve(s, |r| r.true_utility.clone())))
        .collect();
    let optimal = study.runs[0].optimal;
    both("true-utility", &|a| {
        curve_chart(
            a,
            &CurveChart {
                title: "True utility of the EU-optimal policy (mean, 95% CI over runs)",
                y_desc: "true utility <w*, u(pi_EU)>",
                t,
                curves: &curves,
                reference: Some((optimal, "optimal policy")),
                y_range: None,
                nonnegative: false,
                max: None,
                legend: SeriesLabelPosition::LowerRight,
            },
        )
    })?;

    // Fig. 1.f: expert error rate during the first k interactions.
    let curves: Vec<(String, Vec<Interval>)> = settings
        .iter()
        .map(|&s| (label(s), study.curve(s, RunSeries::cumulative_error_rate)))
        .collect();
    both("expert-error", &|a| {
        curve_chart(
            a,
            &CurveChart {
                title: "Expert error rate during the first k interactions (mean, 95% CI)",
                y_desc: "fraction of wrong answers",
                t,
                curves: &curves,
                reference: None,
                y_range: None,
                nonnegative: true,
                max: Some(1.0),
                legend: SeriesLabelPosition::UpperRight,
            },
        )
    })?;

    // The learnt competence: the posterior mean of the noise parameter, when recorded.
    let with_m: Vec<usize> = settings
        .iter()
        .copied()
        .filter(|&s| study.runs_of(s).iter().all(|r| r.competence.is_some()))
        .collect();
    if !with_m.is_empty() {
        let curves: Vec<(String, Vec<Interval>)> = with_m
            .iter()
            .map(|&s| {
                (
                    label(s),
                    study.curve(s, |r| r.competence.clone().unwrap_or_default()),
                )
            })
            .collect();
        both("competence", &|a| {
            curve_chart(
                a,
                &CurveChart {
                    title: "Learnt competence: posterior mean of M (mean over runs, 95% CI)",
                    y_desc: "posterior mean of the teacher's M",
                    t,
                    curves: &curves,
                    reference: None,
                    y_range: None,
                    nonnegative: true,
                    max: None,
                    legend: SeriesLabelPosition::UpperRight,
                },
            )
        })?;
    }

    // Fig. 1.b: goal visits, when recorded.
    let with_goal: Vec<usize> = settings
        .iter()
        .copied()
        .filter(|&s| study.runs_of(s).iter().all(|r| r.goal_visits.is_some()))
        .collect();
    if !with_goal.is_empty() {
        let curves: Vec<(String, Vec<Interval>)> = with_goal
            .iter()
            .map(|&s| {
                (
                    label(s),
                    study.curve(s, |r| r.goal_visits.clone().unwrap_or_default()),
                )
            })
            .collect();
        both("goal-visits", &|a| {
            curve_chart(
                a,
                &CurveChart {
                    title: "Goal visits of the EU-optimal policy (mean, 95% CI over runs)",
                    y_desc: "fraction of time steps in the goal state",
                    t,
                    curves: &curves,
                    reference: None,
                    y_range: Some((0.0, 1.04)),
                    nonnegative: true,
                    max: None,
                    // Goal visits rise from 0: the upper left stays empty longest.
                    legend: SeriesLabelPosition::UpperLeft,
                },
            )
        })?;
    }

    // Fig. 1.c and the grid heat map: one run's posterior mean.
    let chosen = match &opts.setting {
        Some(l) => Some(
            study
                .header
                .setting_index(l)
                .with_context(|| format!("no setting `{l}` in the results"))?,
        ),
        None => settings
            .iter()
            .rev()
            .copied()
            .find(|&s| study.runs_of(s).iter().any(|r| r.posterior_mean.is_some())),
    };
    if let Some(s) = chosen {
        let run = study
            .runs_of(s)
            .into_iter()
            .filter(|r| opts.run.is_none_or(|n| r.run == n))
            .find(|r| r.posterior_mean.is_some());
        if let Some(run) = run {
            let means = run.posterior_mean.as_ref().expect("filtered on it");
            let h = &study.header.settings[s];
            let title = format!(
                "Posterior mean utility per state, {} run {}",
                h.label, run.run
            );
            let names: Vec<String> = (0..h.true_utility.len())
                .map(|i| match (&h.state_names, &h.layout) {
                    (Some(n), _) if n.len() == h.true_utility.len() => {
                        format!("state {i}: {}", n[i])
                    }
                    (_, Some(l)) if l.cells.len() == h.true_utility.len() => {
                        format!("state {i} (row {}, col {})", l.cells[i].0, l.cells[i].1)
                    }
                    _ => format!("feature {i}"),
                })
                .collect();
            both("posterior-mean", &|a| {
                posterior_chart(a, &title, means, &names)
            })?;
            if let Some(layout) = &h.layout
                && layout.cells.len() == h.true_utility.len()
            {
                let last = means.last().expect("a complete run has rows");
                let right = format!(
                    "Posterior mean after {t} interactions ({}, run {})",
                    h.label, run.run
                );
                both("posterior-heatmap", &|a| {
                    heatmaps(
                        a,
                        layout,
                        &[
                            ("True utility w* (unit norm)", &h.true_utility),
                            (right.as_str(), last),
                        ],
                    )
                })?;
            }
        }
    }
    Ok(written)
}

/// A drawing area of either backend.
pub enum Area<'a> {
    /// A PNG bitmap.
    Png(DrawingArea<BitMapBackend<'a>, Shift>),
    /// An SVG document.
    Svg(DrawingArea<SVGBackend<'a>, Shift>),
}

/// A y tick label: two decimals, never "-0.00".
fn tick(y: &f64) -> String {
    let y = if y.abs() < 5e-3 { 0.0 } else { *y };
    format!("{y:.2}")
}

struct CurveChart<'a> {
    title: &'a str,
    y_desc: &'a str,
    t: usize,
    curves: &'a [(String, Vec<Interval>)],
    reference: Option<(f64, &'a str)>,
    y_range: Option<(f64, f64)>,
    nonnegative: bool,
    /// Largest value the quantity can take (rates: 1).
    max: Option<f64>,
    legend: SeriesLabelPosition,
}

fn curve_chart(area: Area<'_>, c: &CurveChart<'_>) -> Result<()> {
    match area {
        Area::Png(a) => draw_curves(&a, c),
        Area::Svg(a) => draw_curves(&a, c),
    }
}

/// More curves than this are drawn as small multiples, one panel per setting with its band, the
/// other settings' means in grey (overlapping bands are unreadable).
const MAX_CURVES_IN_ONE_PANEL: usize = 6;

fn draw_curves<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, c: &CurveChart<'_>) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    if c.curves.len() <= MAX_CURVES_IN_ONE_PANEL {
        return draw_panel(root, c, None);
    }
    let rest = root.titled(c.title, (FONT, 26))?;
    let rows = c.curves.len().div_ceil(2);
    for (i, panel) in rest.split_evenly((rows, 2)).iter().enumerate() {
        if i < c.curves.len() {
            draw_panel(panel, c, Some(i))?;
        }
    }
    Ok(())
}

/// One chart; with `highlight`, a small multiple showing that curve with its band.
fn draw_panel<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    c: &CurveChart<'_>,
    highlight: Option<usize>,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let small = highlight.is_some();
    let finite = |x: f64| x.is_finite();
    let (lo, hi) = c.y_range.unwrap_or_else(|| {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for (_, v) in c.curves {
            for i in v {
                for x in [i.lo, i.hi, i.mean] {
                    if finite(x) {
                        lo = lo.min(x);
                        hi = hi.max(x);
                    }
                }
            }
        }
        if let Some((r, _)) = c.reference {
            lo = lo.min(r);
            hi = hi.max(r);
        }
        if !(lo.is_finite() && hi.is_finite()) {
            (0.0, 1.0)
        } else {
            // A flat curve still gets a readable axis.
            let pad = ((hi - lo) * 0.05).max(0.02 * hi.abs().max(lo.abs()).max(1.0));
            (
                if c.nonnegative { 0.0 } else { lo.min(0.0) },
                c.max.map_or(hi + pad, |m| (hi + pad).min(m)),
            )
        }
    });
    let caption = match highlight {
        Some(i) => c.curves[i].0.as_str(),
        None => c.title,
    };
    let mut chart = ChartBuilder::on(root)
        .caption(caption, (FONT, if small { 15 } else { 26 }))
        .margin(if small { 6 } else { 20 })
        .x_label_area_size(if small { 22 } else { 55 })
        .y_label_area_size(if small { 48 } else { 80 })
        .build_cartesian_2d(0f64..c.t as f64, lo..hi)?;
    chart
        .configure_mesh()
        .x_desc(if small {
            ""
        } else {
            "interactions (expert's answers)"
        })
        .y_desc(if small { "" } else { c.y_desc })
        .label_style((FONT, if small { 11 } else { 16 }))
        .axis_desc_style((FONT, 18))
        .light_line_style(RGBColor(246, 246, 246))
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&tick)
        .draw()?;
    let clamp = |x: f64| {
        if finite(x) {
            x.clamp(lo, hi)
        } else if x > 0.0 {
            hi
        } else {
            lo
        }
    };
    if let Some(h) = highlight {
        let grey = RGBColor(190, 190, 190);
        for (i, (_, v)) in c.curves.iter().enumerate().filter(|(i, _)| *i != h) {
            let _ = i;
            chart.draw_series(LineSeries::new(
                v.iter().enumerate().map(|(k, x)| ((k + 1) as f64, x.mean)),
                grey.stroke_width(1),
            ))?;
        }
    }
    for (i, (name, v)) in c.curves.iter().enumerate() {
        if highlight.is_some_and(|h| h != i) {
            continue;
        }
        let col = colour(i);
        let mut band: Vec<(f64, f64)> = v
            .iter()
            .enumerate()
            .map(|(k, x)| ((k + 1) as f64, clamp(x.hi)))
            .collect();
        band.extend(
            v.iter()
                .enumerate()
                .rev()
                .map(|(k, x)| ((k + 1) as f64, clamp(x.lo))),
        );
        chart.draw_series(std::iter::once(Polygon::new(band, col.mix(0.12).filled())))?;
        chart
            .draw_series(LineSeries::new(
                v.iter().enumerate().map(|(k, x)| ((k + 1) as f64, x.mean)),
                col.stroke_width(3),
            ))?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], col.stroke_width(3)));
    }
    if let Some((r, name)) = c.reference {
        let grey = RGBColor(90, 90, 90);
        let dashes: Vec<PathElement<(f64, f64)>> = (0..(2 * c.t))
            .step_by(2)
            .map(|k| {
                let a = k as f64 / 2.0;
                PathElement::new(
                    vec![(a, r), ((a + 0.6).min(c.t as f64), r)],
                    grey.stroke_width(2),
                )
            })
            .collect();
        chart
            .draw_series(dashes)?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], grey.stroke_width(2))
            });
    }
    if small {
        return Ok(());
    }
    chart
        .configure_series_labels()
        .position(c.legend.clone())
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font((FONT, 16))
        .draw()?;
    Ok(())
}

fn posterior_chart(
    area: Area<'_>,
    title: &str,
    means: &[Vec<f64>],
    names: &[String],
) -> Result<()> {
    match area {
        Area::Png(a) => draw_posterior(&a, title, means, names),
        Area::Svg(a) => draw_posterior(&a, title, means, names),
    }
}

/// Fig. 1.c: one line per state; the five largest at the end coloured and named, the rest grey.
fn draw_posterior<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    means: &[Vec<f64>],
    names: &[String],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let t = means.len();
    let d = names.len();
    let (mut lo, mut hi) = (0f64, 0f64);
    for m in means {
        for &x in m {
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    let pad = ((hi - lo) * 0.05).max(1e-3);
    // Headroom above the curves for the legend (six entries in the upper right corner).
    let headroom = 0.45 * (hi - lo) + pad;
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT, 26))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(80)
        .build_cartesian_2d(0f64..t as f64, (lo - pad)..(hi + headroom))?;
    chart
        .configure_mesh()
        .x_desc("interactions (expert's answers)")
        .y_desc("posterior mean utility weight")
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .light_line_style(RGBColor(246, 246, 246))
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&tick)
        .draw()?;
    let last = means.last().cloned().unwrap_or_default();
    let mut order: Vec<usize> = (0..d).collect();
    order.sort_by(|&a, &b| last[b].total_cmp(&last[a]));
    let top: Vec<usize> = order.iter().copied().take(5).collect();
    let grey = RGBColor(175, 175, 175);
    let line = |j: usize| -> Vec<(f64, f64)> {
        means
            .iter()
            .enumerate()
            .map(|(k, m)| ((k + 1) as f64, m[j]))
            .collect()
    };
    let mut first_grey = true;
    for j in (0..d).filter(|j| !top.contains(j)) {
        let s = chart.draw_series(LineSeries::new(line(j), grey.stroke_width(1)))?;
        if first_grey {
            s.label(format!("the other {} states", d - top.len()))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], grey.stroke_width(2))
                });
            first_grey = false;
        }
    }
    for (i, &j) in top.iter().enumerate() {
        let col = colour(i);
        chart
            .draw_series(LineSeries::new(line(j), col.stroke_width(3)))?
            .label(names[j].as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], col.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font((FONT, 16))
        .draw()?;
    Ok(())
}

fn heatmaps(area: Area<'_>, layout: &ibps::mdp::Layout, panels: &[(&str, &[f64])]) -> Result<()> {
    match area {
        Area::Png(a) => draw_heatmaps(&a, layout, panels),
        Area::Svg(a) => draw_heatmaps(&a, layout, panels),
    }
}

/// White at 0, red for positive, blue for negative weights, scaled by the panel's largest |w|.
fn heat(x: f64, max: f64) -> RGBColor {
    let v = (x / max).clamp(-1.0, 1.0);
    let mix = |a: f64| (255.0 * (1.0 - a)).round() as u8;
    if v >= 0.0 {
        RGBColor(255, mix(0.8 * v), mix(0.8 * v))
    } else {
        RGBColor(mix(-0.8 * v), mix(-0.8 * v), 255)
    }
}

fn draw_heatmaps<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    layout: &ibps::mdp::Layout,
    panels: &[(&str, &[f64])],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let parts = root.split_evenly((1, panels.len()));
    let (rows, cols) = (layout.rows as f64, layout.cols as f64);
    for (area, (title, w)) in parts.iter().zip(panels) {
        let max = w.iter().fold(0f64, |m, x| m.max(x.abs())).max(1e-12);
        let mut chart = ChartBuilder::on(area)
            .caption(*title, (FONT, 18))
            .margin(25)
            .x_label_area_size(30)
            .y_label_area_size(30)
            .build_cartesian_2d(0f64..cols, 0f64..rows)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(0)
            .y_labels(0)
            .x_desc("column")
            .y_desc("row (0 at the top)")
            .axis_desc_style((FONT, 15))
            .draw()?;
        let text = (FONT, 20)
            .into_font()
            .color(&BLACK)
            .pos(Pos::new(HPos::Center, VPos::Center));
        for (s, &(r, c)) in layout.cells.iter().enumerate() {
            let (x, y) = (c as f64, rows - 1.0 - r as f64);
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x, y), (x + 1.0, y + 1.0)],
                heat(w[s], max).filled(),
            )))?;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x, y), (x + 1.0, y + 1.0)],
                RGBColor(120, 120, 120).stroke_width(1),
            )))?;
            chart.draw_series(std::iter::once(Text::new(
                format!("{:.2}", w[s]),
                (x + 0.5, y + 0.5),
                text.clone(),
            )))?;
        }
    }
    Ok(())
}

/// One panel of [`taught_figure`]: a title and, per setting, the demonstrations each session
/// watched until it was taught (`None`: stuck).
pub type TaughtPanel = (String, Vec<(String, Vec<Option<usize>>)>);

/// The share of sessions taught by `n` demonstrations watched, `n = 1 ... max_shown`, one
/// curve per setting and one panel per person, side by side, as a PNG at `path`.
///
/// # Errors
/// Drawing or I/O errors.
pub fn taught_figure(path: &Path, panels: &[TaughtPanel], max_shown: usize) -> Result<()> {
    fonts();
    let n_panels = panels.len().max(1);
    let n_curves = panels.iter().map(|p| p.1.len()).max().unwrap_or(0);
    let legend_rows = n_curves.div_ceil(2) as u32;
    let width = 520 * n_panels as u32;
    let root = BitMapBackend::new(path, (width, 480 + 26 * legend_rows + 20)).into_drawing_area();
    root.fill(&WHITE)?;
    let (charts, legend) = root.split_vertically(480);
    for (area, (title, curves)) in charts.split_evenly((1, n_panels)).iter().zip(panels) {
        let mut chart = ChartBuilder::on(area)
            .caption(title, (FONT, 22))
            .margin(14)
            .x_label_area_size(50)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..max_shown as f64, 0f64..1.0)?;
        chart
            .configure_mesh()
            .x_desc("demonstrations watched")
            .y_desc("share of goals taught")
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .light_line_style(RGBColor(246, 246, 246))
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&tick)
            .draw()?;
        for (i, (_, shown)) in curves.iter().enumerate() {
            let n = shown.len().max(1) as f64;
            let points = (1..=max_shown).map(|k| {
                let taught = shown.iter().filter(|s| s.is_some_and(|s| s <= k)).count();
                (k as f64, taught as f64 / n)
            });
            chart.draw_series(LineSeries::new(points, colour(i).stroke_width(3)))?;
        }
    }
    // One legend for every panel, below them, in two columns.
    if let Some((_, curves)) = panels.first() {
        let column = width as i32 / 2;
        for (i, (name, _)) in curves.iter().enumerate() {
            let (x, y) = (40 + column * (i % 2) as i32, 14 + 26 * (i / 2) as i32);
            legend.draw(&PathElement::new(
                vec![(x, y), (x + 30, y)],
                colour(i).stroke_width(3),
            ))?;
            legend.draw(&Text::new(
                name.as_str(),
                (x + 40, y - 8),
                (FONT, 16).into_font(),
            ))?;
        }
    }
    root.present()
        .map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}
