//! The teach study of docs/teach.md ("Teach in ten: the study"): scripted persons (careful,
//! naive, mistaken) teach the 5 x 5 grid world each of its 25 cells as the goal, under the web
//! page's quick preset and candidate defaults for people; prints the markdown table (median and
//! quartiles of the demonstrations watched until the learner's answer leads to the goal, and
//! the sessions stuck) and draws the share of goals taught against the demonstrations watched.
//!
//! ```sh
//! cargo run --release --example teach_study -- --repeats 2 --max-shown 60 --figure docs/teach-study.png
//! ```
//!
//! With `--stuck-study default` (or `page`), the settings are the learner's default on the grid
//! (or the page's Quick preset) as it is, with feature candidates, with the noise parameter `M`
//! learnt and with `M = 3/8` and `1/2` (docs/teach.md, "Why sessions get stuck"), the
//! differences taken against the first. With `--stuck-study default-lapse` (or `page-lapse`),
//! the base as it is and with a lapse rate of 0.02, 0.05 and 0.1 in the learner's answer model.
//!
//! Every setting pins resample-move's `ellipses = "fitted"`, as when the study ran; `--ellipses
//! mixed` runs them all with the current default instead, and `--ellipses-study` compares the
//! learner's default on the grid with `fitted` and with `mixed` ellipses, session by session.
//!
//! With `--page-study`, the sessions are the web page's own (each the page's session with that
//! seed, its demonstrations drawn as the page draws them) under the page's defaults, which learn
//! the noise parameter `M`; with `mixed` ellipses; with 10 moves instead of 5; and with `M` fixed
//! at 1/4 (docs/teach.md, "The page's sessions").
//!
//! With `--graded-study`, the persons grade their verdicts ("much" or "slightly": the careful
//! and the mistaken person by the gap between the careful scores, the naive person not at all)
//! and the learner's default on the grid reads the grades with the ratio `much` of
//! docs/algorithm.md §2 or ignores them (docs/teach.md, "Graded answers").
//!
//! With `--pointing-study`, the persons also point at where a demonstration went wrong, read by
//! the learner as the demonstration held there (with and without a lapse rate) or as the wrong
//! move (docs/teach.md, "Pointing"), against verdicts alone.
//!
//! With `--features-study default` (or `page`, `page-variants`), the learner's features are one
//! per cell against the grid's nearness features (docs/teach.md, "The grid's features").
//!
//! With `--ties-study default` (or `default-nearness`, `page`), the best so far is kept on
//! "can't tell" against the newer demonstration made the best (docs/teach.md, "Ties"); with
//! `--lapse-study BASE` the newer row at lapse rates 0, 0.02 and 0.05. `--lapse EPS` gives every
//! setting's answer model that lapse rate.
//!
//! With `--choice`, the settings are instead the choice study's: pairwise verdicts against the
//! choice of the best of 2 and of 3 new demonstrations (docs/teach.md, "Choosing the best of
//! several"), the differences taken against pairwise.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use ibps::{Ellipses, Pointing, Settings};
use ibps_lab::plot::taught_figure;
use ibps_lab::stats::bootstrap_mean;
use ibps_lab::teach_study::{Draws, Person, StudySetting, run_study, summarize};

/// The web page's quick preset on the grid world as it was when the study ran: 1,000
/// particles, 20 restarts, thin 50, the grid's 60-step horizon, 10 sampled trajectories,
/// "can't tell" uninformative, the paper's selection and `gamma = 0.95`; the rest the defaults,
/// but resample-move's ellipses `fitted`, as every setting of the study had them when it ran,
/// and the best so far kept on "can't tell" (`cant_tell_newer` off: the ties study turns it on).
fn quick() -> Settings {
    let mut s = Settings::default();
    s.posterior.particles = 1000;
    s.select.restarts = 20;
    s.posterior.thin = 50;
    s.select.horizon = 60;
    s.select.samples = 10;
    s.posterior.cant_tell = 0.0;
    s.select.no_dead_ends = false;
    s.select.cant_tell_newer = false;
    s.select.gamma = 0.95;
    s.posterior.ellipses = Ellipses::Fitted;
    s
}

/// What the web page's setup sent when nothing on it was changed, before the features study
/// (its `settings()`, the Quick preset's values, a discount of 0.95 and "let the robot learn how
/// reliable I am" ticked), or with that box unticked (`M = 1/4`, the noise field's value: the
/// page's default since the features study, on nearness features), completed by the server as
/// it completes them; the best so far kept on "can't tell", as the page did before the ties
/// study.
fn page_defaults(learn: bool) -> Result<Settings> {
    let noise = if learn {
        r#""ridge-integrated:learn""#
    } else {
        r#"{"model": "ridge-integrated", "param": 0.25}"#
    };
    let sent = format!(
        r#"{{"agent_noise": {noise}, "particles": 1000, "restarts": 20, "thin": 50,
        "horizon": 60, "samples": 10, "gamma": 0.95, "rejuvenation": "resample-move",
        "no_dead_ends": true, "cant_tell": 0.5, "cant_tell_newer": false}}"#
    );
    let given: ibps::PartialSettings = serde_json::from_str(&sent)?;
    Ok(*given.complete(true)?)
}

/// The page study (`--page-study`): the page's own sessions ([`Draws::Page`]: each session is
/// the page's with that seed) under its defaults, which learn the noise parameter `M` (with
/// resample-move's 5 moves, their ellipses `fitted` as the default is when `M` is learnt); with
/// 5 `mixed` moves; with 10 `fitted` moves, which the rejuvenation study measured as accurate as
/// the joint chain on the joint posterior (docs/reproduction.md); and with `M` fixed at 1/4 (the
/// box unticked, the ellipses then the default `mixed`).
fn page_settings() -> Result<Vec<StudySetting>> {
    let page = page_defaults(true)?;
    let mut mixed = page;
    mixed.posterior.ellipses = Ellipses::Mixed;
    let mut ten = page;
    ten.posterior.moves = 10;
    Ok(vec![
        StudySetting::page("the page's defaults (M learnt, 5 fitted moves)", page),
        StudySetting::page("the page, 5 mixed moves", mixed),
        StudySetting::page("the page, 10 fitted moves", ten),
        StudySetting::page("the page, M = 1/4 fixed", page_defaults(false)?),
    ])
}

/// The settings compared.
fn settings() -> Vec<StudySetting> {
    let quick = quick();
    let h = quick.select.horizon as f64;
    let people = |gamma: f64| {
        let mut s = quick;
        s.posterior.particles = 500;
        s.posterior.cant_tell = 0.5;
        s.select.no_dead_ends = true;
        s.select.gamma = gamma;
        s
    };
    vec![
        StudySetting::pairwise("quick (the web preset)", quick),
        StudySetting::pairwise("quick, no dead ends", {
            let mut s = quick;
            s.select.no_dead_ends = true;
            s
        }),
        StudySetting::pairwise("quick, no dead ends, c = 1/2", {
            let mut s = quick;
            s.select.no_dead_ends = true;
            s.posterior.cant_tell = 0.5;
            s
        }),
        StudySetting::pairwise(
            "people: 500 particles, no dead ends, c = 1/2, gamma = 1 - 2/H",
            people(1.0 - 2.0 / h),
        ),
        StudySetting::pairwise("people, gamma = 1 - 1/H", people(1.0 - 1.0 / h)),
        StudySetting::pairwise("people, gamma = 1 - 2/H, 1,000 particles", {
            let mut s = people(1.0 - 2.0 / h);
            s.posterior.particles = 1000;
            s
        }),
    ]
}

/// The choice study (`--choice`): "quick, no dead ends, c = 1/2" with pairwise verdicts, and the
/// same with the person choosing the best of 2 and of 3 new demonstrations and the best so far
/// (docs/algorithm.md §11).
fn choice_settings() -> Vec<StudySetting> {
    let mut base = quick();
    base.select.no_dead_ends = true;
    base.posterior.cant_tell = 0.5;
    let mut out = vec![StudySetting::pairwise(
        "quick, no dead ends, c = 1/2: pairwise",
        base,
    )];
    for k in [2, 3] {
        out.push(StudySetting {
            label: format!("the same, choice of the best of {k} new"),
            settings: base,
            choose: k,
            draws: Draws::Session,
            grading: None,
            pointing: None,
            nearness: None,
        });
    }
    out
}

/// The stuck study (`--stuck-study BASE`): the learner's default on the grid (`default`: the
/// main table's "people, gamma = 1 - 2/H, 1,000 particles") or the page's Quick preset (`page`:
/// "quick, no dead ends, c = 1/2", `gamma = 0.95`) as it is; with feature candidates
/// (docs/algorithm.md §5); with the agent's noise parameter `M` learnt
/// (`ridge-integrated:learn`); with `M = 3/8` and with `M = 1/2` instead of 1/4. With the suffix
/// `-lapse` (`default-lapse`, `page-lapse`) the base as it is and with a lapse rate of 0.02, 0.05
/// and 0.1 in the learner's answer model (docs/algorithm.md §2).
fn stuck_settings(base: &str) -> Result<Vec<StudySetting>> {
    let quick = quick();
    let (base, lapse) = match base.strip_suffix("-lapse") {
        Some(b) => (b, true),
        None => (base, false),
    };
    let (label, settings) = match base {
        "default" => {
            let mut s = {
                let mut s = Settings::DEFAULT;
                s.select.horizon = quick.select.horizon;
                s.select.samples = quick.select.samples;
                s.posterior.ellipses = quick.posterior.ellipses;
                s.select.cant_tell_newer = false;
                s
            };
            // the discount the default fitted to the horizon when the study ran, 1 - 2/H
            s.select.gamma = (1.0 - 2.0 / s.select.horizon as f64).max(0.95);
            s.select.feature_candidates = false;
            ("the default (gamma = 1 - 2/H)", s)
        }
        "page" => ("the page's Quick (gamma = 0.95)", {
            let mut s = quick;
            s.select.no_dead_ends = true;
            s.posterior.cant_tell = 0.5;
            s.select.feature_candidates = false;
            s
        }),
        other => bail!("--stuck-study: `{other}` (default, page, default-lapse or page-lapse)"),
    };
    if lapse {
        let mut out = vec![StudySetting::pairwise(
            format!("{label}, as it is"),
            settings,
        )];
        for eps in [0.02, 0.05, 0.1] {
            out.push(StudySetting::pairwise(format!("{label}, lapse = {eps}"), {
                let mut s = settings;
                s.posterior.lapse = eps;
                s
            }));
        }
        return Ok(out);
    }
    Ok(vec![
        StudySetting::pairwise(format!("{label}, as it is"), settings),
        StudySetting::pairwise(format!("{label}, with feature candidates"), {
            let mut s = settings;
            s.select.feature_candidates = true;
            s
        }),
        StudySetting::pairwise(format!("{label}, M learnt"), {
            let mut s = settings;
            s.posterior.competence_prior = Some(ibps::noise::DEFAULT_COMPETENCE_PRIOR);
            s
        }),
        StudySetting::pairwise(
            format!("{label}, M = 3/8"),
            Settings {
                agent_noise: ibps::Noise::RidgeIntegrated(0.375),
                ..settings
            },
        ),
        StudySetting::pairwise(
            format!("{label}, M = 1/2"),
            Settings {
                agent_noise: ibps::Noise::RidgeIntegrated(0.5),
                ..settings
            },
        ),
    ])
}

/// The graded study (`--graded-study`): the default on the grid (the stuck study's first row,
/// with the default's `mixed` ellipses: the "mixed" row of `--ellipses-study`), the persons
/// grading every "better" and "worse" ("much" when the careful scores differ by at least the
/// gap), read by the learner with the ratio `much` of docs/algorithm.md §2 or not read at all.
fn graded_settings() -> Result<Vec<StudySetting>> {
    let mut base = stuck_settings("default")?.remove(0).settings;
    base.posterior.ellipses = Ellipses::Mixed;
    let graded = |label: String, much: f64, gap: f64| {
        let mut s = base;
        s.posterior.much = much;
        StudySetting {
            grading: Some(gap),
            ..StudySetting::pairwise(label, s)
        }
    };
    let mut out = vec![graded(
        "the default (gamma = 1 - 2/H), grades not read".into(),
        0.0,
        0.1,
    )];
    for gap in [0.1, 0.2] {
        for much in [1.0, 2.0] {
            out.push(graded(
                format!("graded at a gap of {gap}, much = {much}"),
                much,
                gap,
            ));
        }
    }
    Ok(out)
}

/// The pointing study (`--pointing-study`): the default on the grid as in the graded study,
/// with pairwise verdicts alone and with the persons also pointing at where a demonstration went
/// wrong ([`ibps_lab::teach_study::ScriptedPerson::point`]): read as the demonstration held
/// there, the same with a lapse rate of 0.02, and read as the wrong move.
fn pointing_settings() -> Result<Vec<StudySetting>> {
    let mut base = stuck_settings("default")?.remove(0).settings;
    base.posterior.ellipses = Ellipses::Mixed;
    Ok(vec![
        StudySetting::pairwise("the default (gamma = 1 - 2/H), verdicts only", base),
        StudySetting {
            pointing: Some(Pointing::Held),
            ..StudySetting::pairwise("the same, pointing where it went wrong", base)
        },
        StudySetting {
            pointing: Some(Pointing::Held),
            ..StudySetting::pairwise("pointing, lapse = 0.02", {
                let mut s = base;
                s.posterior.lapse = 0.02;
                s
            })
        },
        StudySetting {
            pointing: Some(Pointing::Step),
            ..StudySetting::pairwise("pointing, read as the wrong move", base)
        },
    ])
}

/// The features study (`--features-study BASE`): the default on the grid as in the graded
/// study (`default`), or the page's own sessions under its defaults (`page`, as the first row of
/// `--page-study`), with one feature per cell and with the grid's nearness features
/// ([`ibps::env::GridWorld::build_nearness`]) at a decay of 1/4, 1/2 (the careful person's own
/// `2^-d`) and 0.7.
fn features_settings(base: &str) -> Result<Vec<StudySetting>> {
    let (label, first) = match base {
        "default" => {
            let mut s = stuck_settings("default")?.remove(0).settings;
            s.posterior.ellipses = Ellipses::Mixed;
            (
                "the default (gamma = 1 - 2/H)",
                StudySetting::pairwise("", s),
            )
        }
        "page" => ("the page's defaults", page_settings()?.remove(0)),
        "page-variants" => {
            // the page's defaults with nearness features at 1/2, the discount or the noise
            // parameter changed to the learner's default on the grid
            let page = page_settings()?.remove(0);
            let near = |label: &str, s: Settings| StudySetting {
                label: format!("the page, nearness 0.5, {label}"),
                nearness: Some(0.5),
                settings: s,
                ..page.clone()
            };
            let mut gamma = page.settings;
            gamma.select.gamma = 1.0 - 2.0 / gamma.select.horizon as f64;
            let fixed = page_settings()?.remove(3).settings;
            let mut both = fixed;
            both.select.gamma = gamma.select.gamma;
            return Ok(vec![
                StudySetting {
                    label: "the page's defaults, one feature per cell".into(),
                    ..page.clone()
                },
                near("as the page", page.settings),
                near("gamma = 1 - 2/H", gamma),
                near("M = 1/4 fixed", fixed),
                near("M = 1/4 fixed, gamma = 1 - 2/H", both),
            ]);
        }
        other => bail!("--features-study: `{other}` (default, page or page-variants)"),
    };
    let mut out = vec![StudySetting {
        label: format!("{label}, one feature per cell"),
        ..first.clone()
    }];
    for decay in [0.25, 0.5, 0.7] {
        out.push(StudySetting {
            label: format!("{label}, nearness features, decay {decay}"),
            nearness: Some(decay),
            ..first.clone()
        });
    }
    Ok(out)
}

/// The ties study (`--ties-study BASE`): after "can't tell", the best so far kept (the paper's
/// loop, and these settings as the studies above ran them) against the newer demonstration made
/// the best (`cant_tell_newer`, docs/algorithm.md §6, "Ties"), on the learner's default on the
/// grid with one feature per cell (`default`) or nearness features at 1/2 (`default-nearness`),
/// or on the page's own sessions under its defaults (`page`: nearness at 1/2, `M = 1/4`).
fn ties_settings(base: &str) -> Result<Vec<StudySetting>> {
    let (label, kept) = match base {
        "default" | "default-nearness" => {
            let mut s = stuck_settings("default")?.remove(0).settings;
            s.posterior.ellipses = Ellipses::Mixed;
            let (label, nearness) = if base == "default" {
                ("the default (gamma = 1 - 2/H), one feature per cell", None)
            } else {
                ("the default (gamma = 1 - 2/H), nearness 0.5", Some(0.5))
            };
            (
                label,
                StudySetting {
                    nearness,
                    ..StudySetting::pairwise("", s)
                },
            )
        }
        "page" => (
            "the page's defaults (nearness 0.5, M = 1/4)",
            StudySetting {
                nearness: Some(0.5),
                ..StudySetting::page("", page_defaults(false)?)
            },
        ),
        other => bail!("--ties-study: `{other}` (default, default-nearness or page)"),
    };
    let mut newer = kept.clone();
    newer.settings.select.cant_tell_newer = true;
    Ok(vec![
        StudySetting {
            label: format!("{label}, the best kept on can't tell"),
            ..kept
        },
        StudySetting {
            label: format!("{label}, the newer made the best"),
            ..newer
        },
    ])
}

/// The lapse study (`--lapse-study BASE`): the ties study's "newer made the best" row of `BASE`
/// with the answer model's lapse rate at 0, 0.02 and 0.05 (docs/algorithm.md §2).
fn lapse_settings(base: &str) -> Result<Vec<StudySetting>> {
    let newer = ties_settings(base)?.remove(1);
    Ok([0.0, 0.02, 0.05]
        .into_iter()
        .map(|eps| {
            let mut s = newer.clone();
            s.settings.posterior.lapse = eps;
            s.label = format!("{}, lapse {eps}", newer.label);
            s
        })
        .collect())
}

/// The discount study (`--gamma-study BASE`): the ties study's "newer made the best" row of
/// `BASE` (the defaults, with the discount fitted to the horizon, `1 - 2/H`) against the discount
/// `1 - 1/H`.
fn gamma_settings(base: &str) -> Result<Vec<StudySetting>> {
    let fitted = ties_settings(base)?.remove(1);
    let mut longer = fitted.clone();
    longer.settings.select.gamma = 1.0 - 1.0 / longer.settings.select.horizon as f64;
    longer.label = format!("{}, gamma = 1 - 1/H", fitted.label);
    Ok(vec![fitted, longer])
}

struct Args {
    seed: u64,
    repeats: usize,
    max_shown: usize,
    figure: Option<PathBuf>,
    choice: bool,
    stuck_study: Option<String>,
    /// `--ellipses NAME`: every setting's resample-move ellipses (the study pins `fitted`).
    ellipses: Option<Ellipses>,
    /// `--lapse EPS`: every setting's answer model with a lapse rate (docs/algorithm.md §2).
    lapse: Option<f64>,
    /// `--ellipses-study`: the default with `fitted` against `mixed` ellipses.
    ellipses_study: bool,
    /// `--page-study`: the page's own sessions under its defaults and two variants.
    page_study: bool,
    /// `--graded-study`: graded verdicts read and not read.
    graded_study: bool,
    /// `--pointing-study`: verdicts with and without pointing.
    pointing_study: bool,
    /// `--features-study BASE`: one feature per cell against nearness features.
    features_study: Option<String>,
    /// `--ties-study BASE`: the best so far kept on "can't tell" against the newer made best.
    ties_study: Option<String>,
    /// `--lapse-study BASE`: the ties study's newer row at three lapse rates.
    lapse_study: Option<String>,
    /// `--gamma-study BASE`: the ties study's newer row at two discounts.
    gamma_study: Option<String>,
}

fn parse() -> Result<Args> {
    let mut a = Args {
        seed: 0,
        repeats: 2,
        max_shown: 60,
        figure: None,
        choice: false,
        stuck_study: None,
        ellipses: None,
        lapse: None,
        ellipses_study: false,
        page_study: false,
        graded_study: false,
        pointing_study: false,
        features_study: None,
        ties_study: None,
        lapse_study: None,
        gamma_study: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--seed" => a.seed = value()?.parse().context("--seed: not an integer")?,
            "--repeats" => a.repeats = value()?.parse().context("--repeats: not an integer")?,
            "--max-shown" => {
                a.max_shown = value()?.parse().context("--max-shown: not an integer")?
            }
            "--figure" => a.figure = Some(value()?.into()),
            "--choice" => a.choice = true,
            "--stuck-study" => a.stuck_study = Some(value()?),
            "--ellipses" => a.ellipses = Some(value()?.parse()?),
            "--lapse" => a.lapse = Some(value()?.parse().context("--lapse: not a number")?),
            "--ellipses-study" => a.ellipses_study = true,
            "--page-study" => a.page_study = true,
            "--graded-study" => a.graded_study = true,
            "--pointing-study" => a.pointing_study = true,
            "--features-study" => a.features_study = Some(value()?),
            "--ties-study" => a.ties_study = Some(value()?),
            "--lapse-study" => a.lapse_study = Some(value()?),
            "--gamma-study" => a.gamma_study = Some(value()?),
            other => bail!(
                "unknown flag `{other}` (flags: --seed S, --repeats N, --max-shown M, --figure FILE.png, --choice, --stuck-study default|page|default-lapse|page-lapse, --ellipses fitted|mixed, --lapse EPS, --ellipses-study, --page-study, --graded-study, --pointing-study, --features-study default|page|page-variants, --ties-study default|default-nearness|page, --lapse-study default|default-nearness|page, --gamma-study default|default-nearness)"
            ),
        }
    }
    if a.repeats == 0 || a.max_shown < 2 {
        bail!("--repeats must be at least 1 and --max-shown at least 2");
    }
    Ok(a)
}

fn run() -> Result<()> {
    let args = parse()?;
    let (mut settings, baseline) = if let Some(base) = &args.gamma_study {
        (gamma_settings(base)?, "1 - 2/H")
    } else if let Some(base) = &args.lapse_study {
        (lapse_settings(base)?, "no lapse")
    } else if let Some(base) = &args.ties_study {
        (ties_settings(base)?, "the best kept")
    } else if let Some(base) = &args.features_study {
        (features_settings(base)?, "one feature per cell")
    } else if args.pointing_study {
        (pointing_settings()?, "verdicts only")
    } else if args.graded_study {
        (graded_settings()?, "grades not read")
    } else if args.page_study {
        (page_settings()?, "the page's")
    } else if let Some(base) = &args.stuck_study {
        (stuck_settings(base)?, "the first row's")
    } else if args.choice {
        (choice_settings(), "pairwise's")
    } else {
        (settings(), "the web preset's")
    };
    if let Some(e) = args.ellipses {
        settings
            .iter_mut()
            .for_each(|s| s.settings.posterior.ellipses = e);
    }
    if let Some(eps) = args.lapse {
        for s in &mut settings {
            s.settings.posterior.lapse = eps;
            s.label = format!("{}, lapse {eps}", s.label);
        }
    }
    let baseline = if args.ellipses_study {
        // The default on the grid (the stuck study's first row) with each kind of ellipses.
        let default = stuck_settings("default")?.remove(0).settings;
        settings = [Ellipses::Fitted, Ellipses::Mixed]
            .into_iter()
            .map(|ellipses| {
                StudySetting::pairwise(
                    format!("the default (gamma = 1 - 2/H), ellipses = {ellipses}"),
                    {
                        let mut s = default;
                        s.posterior.ellipses = ellipses;
                        s
                    },
                )
            })
            .collect();
        "fitted's"
    } else {
        baseline
    };
    let clock = std::time::Instant::now();
    let outcomes = run_study(&settings, args.seed, args.repeats, args.max_shown);
    eprintln!(
        "{} sessions in {:.0} s",
        outcomes.len(),
        clock.elapsed().as_secs_f64()
    );
    let fmt = |q: Option<f64>| q.map_or(format!("> {}", args.max_shown), |x| format!("{x:.1}"));
    println!(
        "| setting | person | sessions | median | quartiles | stuck (> {} watched) |",
        args.max_shown
    );
    println!("|---|---|---|---|---|---|");
    for (s, setting) in settings.iter().enumerate() {
        for person in Person::ALL {
            let these: Vec<_> = outcomes
                .iter()
                .filter(|o| o.setting == s && o.person == person)
                .collect();
            let sum = summarize(&these);
            let errors = if sum.errors > 0 {
                format!(" ({} on an error)", sum.errors)
            } else {
                String::new()
            };
            println!(
                "| {} | {} | {} | {} | {} to {} | {}{errors} |",
                setting.label,
                person.name(),
                sum.n,
                fmt(sum.quartiles[1]),
                fmt(sum.quartiles[0]),
                fmt(sum.quartiles[2]),
                sum.stuck,
            );
        }
    }
    // Paired differences against the first setting: the sessions of two settings share their
    // goal and seed (the same first demonstration and prior particles).
    let capped = |o: &&ibps_lab::teach_study::Outcome| {
        o.shown.map_or(args.max_shown as f64 + 1.0, |k| k as f64)
    };
    println!();
    println!(
        "| setting | person | mean watched | minus {baseline}: mean [95% percentile bootstrap] |"
    );
    println!("|---|---|---|---|");
    for (s, setting) in settings.iter().enumerate() {
        for person in Person::ALL {
            let of = |k: usize| -> Vec<f64> {
                outcomes
                    .iter()
                    .filter(|o| o.setting == k && o.person == person)
                    .map(|o| capped(&o))
                    .collect()
            };
            let (a, b) = (of(s), of(0));
            let mean = a.iter().sum::<f64>() / a.len() as f64;
            if s == 0 {
                println!("| {} | {} | {mean:.1} | |", setting.label, person.name());
                continue;
            }
            let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
            let i = bootstrap_mean(&d);
            let reading = if i.lo > 0.0 {
                "more"
            } else if i.hi < 0.0 {
                "fewer"
            } else {
                "not shown to differ"
            };
            println!(
                "| {} | {} | {:.1} | {:+.1} [{:+.1}, {:+.1}]: {reading} |",
                setting.label,
                person.name(),
                mean,
                i.mean,
                i.lo,
                i.hi
            );
        }
    }
    for o in outcomes
        .iter()
        .filter(|o| o.shown.is_none() && o.error.is_none())
    {
        eprintln!(
            "stuck: {} / {} / goal (row {}, col {}) / repeat {}",
            settings[o.setting].label,
            o.person.name(),
            o.goal.0,
            o.goal.1,
            o.repeat
        );
    }
    for o in outcomes.iter().filter(|o| o.error.is_some()) {
        eprintln!(
            "{} / {} / goal {:?}: {}",
            settings[o.setting].label,
            o.person.name(),
            o.goal,
            o.error.as_deref().unwrap_or("")
        );
    }
    if let Some(path) = &args.figure {
        let panels: Vec<_> = Person::ALL
            .iter()
            .map(|&person| {
                let curves = settings
                    .iter()
                    .enumerate()
                    .map(|(s, setting)| {
                        let shown = outcomes
                            .iter()
                            .filter(|o| o.setting == s && o.person == person)
                            .map(|o| o.shown)
                            .collect();
                        (setting.label.clone(), shown)
                    })
                    .collect();
                (format!("{} person", person.name()), curves)
            })
            .collect();
        taught_figure(path, &panels, args.max_shown)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("teach_study: {e:#}");
            ExitCode::FAILURE
        }
    }
}
