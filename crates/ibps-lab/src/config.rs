//! Sweep files: a grid of settings x runs, in TOML.
//!
//! ```toml
//! seed = 0
//! runs = 21
//! interactions = 60
//! posterior = "first-run"          # which runs record the posterior mean: none | first-run | all
//!
//! [record]                         # optional metrics, all off by default (RecordOptions)
//! alignment = true                 # rows carry `alignment`, cos(posterior mean, w*)
//! random_baseline = true           # the header carries `random_true_utility` for tabular worlds
//!
//! [environment]                    # shared by every setting unless a setting overrides it
//! kind = "gridworld"
//! utility = "distance"             # w*(s) ~ 2^-d(s) (default) or "goal-only"
//!
//! [learner]                        # ibps::Settings, shared; name only what changes
//! particles = 10000
//!
//! [teacher]                        # ibps::TeacherSpec, shared
//! kind = "noisy"
//! noise = "ridge-integrated:1/4"
//!
//! [[setting]]
//! label = "ME=1 MA=1"
//! teacher = { noise = "ridge-integrated:1" }
//! learner = { agent_noise = "ridge-integrated:1" }
//! # choose = 3                     # the teacher chooses the best of 3 new demonstrations and
//!                                  # the best so far (docs/algorithm.md §11); 1, pairwise, if absent
//! ```
//!
//! A setting's `learner`, `teacher` and `environment` tables are merged key by key over the shared
//! ones (a table whose `kind` or `model` differs replaces the shared one). Noise models may be
//! written as strings `MODEL[:PARAM]`. `--set KEY=VALUE` overrides apply last, to the top level
//! (`runs=3`) or to every setting (`learner.particles=200`). Because the learner's and teacher's
//! settings are the core's own serde types, new strategies and teachers appear here unchanged.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail, ensure};
use ibps::{AgentNoise, Noise, PartialSettings, TeacherSpec, ValidSettings};

use crate::world::EnvSpec;
use serde::{Deserialize, Serialize};
use toml::{Table, Value};

/// Which runs record the posterior mean after every interaction (for Fig. 1.c).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PosteriorRecording {
    /// None.
    None,
    /// Run 0 of every setting (small files, enough for the figure).
    #[default]
    FirstRun,
    /// Every run.
    All,
}

impl PosteriorRecording {
    /// Whether run `run` records it.
    pub fn records(&self, run: usize) -> bool {
        match self {
            PosteriorRecording::None => false,
            PosteriorRecording::FirstRun => run == 0,
            PosteriorRecording::All => true,
        }
    }
}

/// Optional metrics, each off by default, so that a sweep file that names none writes the file it
/// always wrote, byte for byte. The header records the options when any is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordOptions {
    /// Every row carries `alignment`: the cosine between the posterior mean and the teacher's
    /// `w*` (the peers' metric; 1 when the direction is learnt exactly).
    #[serde(default)]
    pub alignment: bool,
    /// The header carries `random_true_utility` for tabular worlds too: the true utility of the
    /// uniformly random stochastic policy (the first demonstration's behaviour), with the
    /// setting's horizon, discount and normalisation. Pools always carry it (their mean).
    #[serde(default)]
    pub random_baseline: bool,
}

impl RecordOptions {
    /// Whether every option is off (the header then leaves them out).
    pub fn is_default(&self) -> bool {
        *self == RecordOptions::default()
    }
}

/// One fully resolved setting of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Setting {
    /// Unique label.
    pub label: String,
    /// The environment.
    pub environment: EnvSpec,
    /// The simulated teacher.
    pub teacher: TeacherSpec,
    /// The learner's settings.
    pub learner: ValidSettings,
    /// New demonstrations the teacher is shown at once, choosing the best of them and the best
    /// so far (docs/algorithm.md §11); 1 (the default, left out of files): pairwise verdicts.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub choose: usize,
    /// A warning for a discount given explicitly that makes late steps count for little
    /// ([`ibps::PartialSettings::discount_warning`]): printed when the sweep starts, never
    /// written to the records (it is a property of the file, not of the runs).
    #[serde(skip)]
    pub discount_warning: Option<String>,
}

/// The default of [`Setting::choose`].
pub(crate) fn one() -> usize {
    1
}

/// Whether `k` is 1, the pairwise default of [`Setting::choose`].
pub(crate) fn is_one(k: &usize) -> bool {
    *k == 1
}

/// A validated sweep: every setting resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Master seed.
    pub seed: u64,
    /// Runs per setting.
    pub runs: usize,
    /// Interactions per run.
    pub interactions: usize,
    /// Which runs record the posterior mean.
    pub posterior: PosteriorRecording,
    /// Optional metrics.
    pub record: RecordOptions,
    /// The settings, in file order.
    pub settings: Vec<Setting>,
    /// Where relative paths in the file are taken from.
    pub base_dir: PathBuf,
}

/// The top level of a sweep file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    #[serde(default)]
    seed: u64,
    #[serde(default = "default_runs")]
    runs: usize,
    #[serde(default = "default_interactions")]
    interactions: usize,
    #[serde(default)]
    posterior: PosteriorRecording,
    #[serde(default)]
    record: RecordOptions,
    #[serde(default)]
    environment: Table,
    #[serde(default)]
    learner: Table,
    #[serde(default)]
    teacher: Table,
    #[serde(default)]
    setting: Vec<RawSetting>,
}

fn default_runs() -> usize {
    21
}
fn default_interactions() -> usize {
    60
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSetting {
    label: String,
    #[serde(default)]
    environment: Table,
    #[serde(default)]
    learner: Table,
    #[serde(default)]
    teacher: Table,
    #[serde(default = "one")]
    choose: usize,
}

/// An override `KEY=VALUE` from the command line.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// Dotted path, e.g. `learner.particles`.
    pub path: Vec<String>,
    /// The value, parsed as TOML (a bare word is a string).
    pub value: Value,
}

impl std::str::FromStr for Override {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let (k, v) = s
            .split_once('=')
            .ok_or_else(|| format!("`{s}` is not KEY=VALUE"))?;
        let path: Vec<String> = k.trim().split('.').map(|p| p.trim().to_string()).collect();
        if path.iter().any(String::is_empty) {
            return Err(format!("`{k}` is not a dotted key"));
        }
        let v = v.trim();
        let value = toml::from_str::<Table>(&format!("v = {v}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| Value::String(v.to_string()));
        Ok(Override { path, value })
    }
}

/// Merges `over` into `base`, key by key; a sub-table whose `kind` or `model` differs replaces.
fn merge(base: &mut Table, over: Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(Value::Table(b)), Value::Table(o)) if !tag_differs(b, &o) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

fn tag_differs(a: &Table, b: &Table) -> bool {
    ["kind", "model"]
        .iter()
        .any(|t| matches!((a.get(*t), b.get(*t)), (Some(x), Some(y)) if x != y))
}

/// Rewrites noise models written as `"MODEL[:PARAM]"` strings into the core's table form.
/// `agent_noise = "MODEL:learn"` becomes the model and `competence_prior` (the default range,
/// unless the table sets one).
fn expand_noise(t: &mut Table) -> Result<()> {
    let mut learn = false;
    for (k, v) in t.iter_mut() {
        match v {
            Value::String(s) if k == "agent_noise" => {
                let spec: AgentNoise = s.parse().with_context(|| format!("{k} = \"{s}\""))?;
                learn = spec.learn;
                *v = Value::try_from(spec.noise)?;
            }
            Value::String(s) if k == "noise" => {
                let noise: Noise = s.parse().with_context(|| format!("{k} = \"{s}\""))?;
                *v = Value::try_from(noise)?;
            }
            Value::Table(sub) => expand_noise(sub)?,
            _ => {}
        }
    }
    if learn && !t.contains_key("competence_prior") {
        t.insert(
            "competence_prior".into(),
            Value::try_from(ibps::noise::DEFAULT_COMPETENCE_PRIOR)?,
        );
    }
    Ok(())
}

fn set_path(t: &mut Table, path: &[String], value: Value) -> Result<()> {
    match path {
        [] => bail!("empty key"),
        [last] => {
            t.insert(last.clone(), value);
            Ok(())
        }
        [first, rest @ ..] => {
            let sub = t
                .entry(first.clone())
                .or_insert_with(|| Value::Table(Table::new()));
            match sub {
                Value::Table(s) => set_path(s, rest, value),
                _ => bail!("`{first}` is not a table"),
            }
        }
    }
}

/// 1-based line of byte offset `at` in `text`.
fn line_of(text: &str, at: usize) -> usize {
    text[..at.min(text.len())].matches('\n').count() + 1
}

/// The line of the `k`-th `[[setting]]` header (1-based), for error messages.
fn setting_line(text: &str, k: usize) -> Option<usize> {
    let mut seen = 0;
    let mut offset = 0;
    for l in text.split_inclusive('\n') {
        if l.trim() == "[[setting]]" {
            if seen == k {
                return Some(line_of(text, offset));
            }
            seen += 1;
        }
        offset += l.len();
    }
    None
}

impl Plan {
    /// The one-setting plan of `ibps run` (and of `ibps.run` in Python): `runs` runs of
    /// `interactions` interactions of `learner` in `environment` against the simulated expert of
    /// `expert_noise`, labelled `label` or, by default, `ME=<expert noise> MA=<agent noise>`;
    /// the posterior mean recorded for run 0, or for every run with `posterior_all`. Relative
    /// paths are taken from the working directory.
    #[allow(clippy::too_many_arguments)]
    pub fn single_run(
        seed: u64,
        runs: usize,
        interactions: usize,
        posterior_all: bool,
        label: Option<String>,
        environment: EnvSpec,
        expert_noise: Noise,
        learner: ValidSettings,
    ) -> Plan {
        let label = label
            .unwrap_or_else(|| format!("ME={} MA={}", expert_noise, learner.agent_noise_spec()));
        Plan {
            seed,
            runs,
            interactions,
            posterior: if posterior_all {
                PosteriorRecording::All
            } else {
                PosteriorRecording::FirstRun
            },
            record: RecordOptions::default(),
            settings: vec![Setting {
                label,
                environment,
                teacher: TeacherSpec::Noisy {
                    noise: expert_noise,
                },
                learner,
                choose: 1,
                discount_warning: None,
            }],
            base_dir: PathBuf::from("."),
        }
    }

    /// Reads a sweep file and applies `overrides`.
    ///
    /// # Errors
    /// Unreadable or invalid TOML, unknown keys, invalid settings, duplicate labels; each naming
    /// the file and, where it has one, the line.
    pub fn load(path: &Path, overrides: &[Override]) -> Result<Plan> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read the sweep file {}", path.display()))?;
        let base_dir = path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from("."));
        Plan::parse(&text, &path.display().to_string(), base_dir, overrides)
    }

    /// Parses a sweep file's text; `name` stands for the file in errors.
    ///
    /// # Errors
    /// As [`Plan::load`].
    pub fn parse(
        text: &str,
        name: &str,
        base_dir: PathBuf,
        overrides: &[Override],
    ) -> Result<Plan> {
        let mut doc: Table = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| line_of(text, s.start));
            anyhow!(
                "{name}{}: {}",
                line.map(|l| format!(":{l}")).unwrap_or_default(),
                e.message()
            )
        })?;
        // Top-level overrides first; setting-level ones (learner.*, teacher.*, environment.*)
        // apply to every merged setting below.
        let scoped = |o: &Override| {
            matches!(
                o.path.first().map(String::as_str),
                Some("learner" | "teacher" | "environment")
            )
        };
        for o in overrides.iter().filter(|o| !scoped(o)) {
            set_path(&mut doc, &o.path, o.value.clone())
                .with_context(|| format!("--set {}", o.path.join(".")))?;
        }
        let raw: RawFile = Value::Table(doc)
            .try_into()
            .map_err(|e: toml::de::Error| anyhow!("{name}: {}", e.message()))?;
        ensure!(raw.runs > 0, "{name}: runs must be at least 1");
        ensure!(
            raw.interactions > 0,
            "{name}: interactions must be at least 1"
        );
        ensure!(
            !raw.setting.is_empty(),
            "{name}: no [[setting]]: a sweep needs at least one"
        );
        let mut settings: Vec<Setting> = Vec::new();
        for (k, s) in raw.setting.into_iter().enumerate() {
            let place = format!(
                "{name}{}: setting `{}`",
                setting_line(text, k)
                    .map(|l| format!(":{l}"))
                    .unwrap_or_default(),
                s.label
            );
            ensure!(
                !settings.iter().any(|x| x.label == s.label),
                "{place}: the label is used twice"
            );
            let mut parts = [
                ("environment", raw.environment.clone(), s.environment),
                ("learner", raw.learner.clone(), s.learner),
                ("teacher", raw.teacher.clone(), s.teacher),
            ];
            for (part, base, over) in parts.iter_mut() {
                merge(base, std::mem::take(over));
                for o in overrides.iter().filter(|o| o.path[0] == *part) {
                    set_path(base, &o.path[1..], o.value.clone())
                        .with_context(|| format!("--set {}", o.path.join(".")))?;
                }
                // The learner's `agent_noise` string is read by `PartialSettings`, which also
                // checks it against `competence_prior`.
                if *part != "learner" {
                    expand_noise(base).with_context(|| format!("{place}: {part}"))?;
                }
            }
            let [(_, env, _), (_, learner, _), (_, teacher, _)] = parts;
            let environment: EnvSpec = if env.is_empty() {
                EnvSpec::default()
            } else {
                Value::Table(env).try_into().map_err(|e: toml::de::Error| {
                    anyhow!("{place}: environment: {}", e.message())
                })?
            };
            // A sweep file's missing keys take the preset's values (`preset = "paper"`, or the
            // learner's defaults without one), as on the command line; a results header read
            // back keeps its fields' serde defaults (the paper's values) instead.
            let learner: PartialSettings = Value::Table(learner)
                .try_into()
                .map_err(|e: toml::de::Error| anyhow!("{place}: learner: {}", e.message()))?;
            let teacher: TeacherSpec = if teacher.is_empty() {
                TeacherSpec::default()
            } else {
                Value::Table(teacher)
                    .try_into()
                    .map_err(|e: toml::de::Error| anyhow!("{place}: teacher: {}", e.message()))?
            };
            ibps::select::check_choice(s.choose).with_context(|| format!("{place}: choose"))?;
            let given = learner;
            let learner = given
                .complete(teacher.abstains())
                .with_context(|| format!("{place}: learner"))?;
            settings.push(Setting {
                label: s.label,
                environment,
                teacher,
                learner,
                choose: s.choose,
                discount_warning: given.discount_warning(&learner),
            });
        }
        Ok(Plan {
            seed: raw.seed,
            runs: raw.runs,
            interactions: raw.interactions,
            posterior: raw.posterior,
            record: raw.record,
            settings,
            base_dir,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::GridUtility;
    use ibps::{Rejuvenation, Settings};

    const FILE: &str = r#"
runs = 3
interactions = 4

[learner]
particles = 200
thin = 5

[teacher]
kind = "noisy"
noise = "ridge-integrated:1/4"

[[setting]]
label = "a"

[[setting]]
label = "b"
teacher = { noise = "ridge-integrated:1" }
learner = { agent_noise = { model = "ridge-integrated", param = 1.0 }, restarts = 7 }
"#;

    fn parse(text: &str, o: &[&str]) -> Result<Plan> {
        let o: Vec<Override> = o.iter().map(|s| s.parse().expect("override")).collect();
        Plan::parse(text, "x.toml", PathBuf::from("."), &o)
    }

    #[test]
    fn a_sweep_file_gets_the_default_rejuvenation_or_its_presets() {
        let p = parse(FILE, &[]).expect("valid");
        assert_eq!(
            p.settings[0].learner.posterior.rejuvenation,
            Settings::DEFAULT.posterior.rejuvenation
        );
        let paper = FILE.replace("thin = 5", "thin = 5\npreset = \"paper\"");
        let p = parse(&paper, &[]).expect("valid");
        assert_eq!(
            p.settings[0].learner.posterior.rejuvenation,
            Rejuvenation::Paper
        );
        assert_eq!(
            p.settings[0].learner.posterior.thin, 5,
            "the file's keys override the preset"
        );
        let pinned = paper.replace(
            "preset = \"paper\"",
            "preset = \"paper\"\nrejuvenation = \"resample-move\"",
        );
        let p = parse(&pinned, &[]).expect("valid");
        assert_eq!(
            p.settings[0].learner.posterior.rejuvenation,
            Rejuvenation::ResampleMove
        );
        let bad = FILE.replace("thin = 5", "thin = 5\npreset = \"fast\"");
        let e = format!("{:#}", parse(&bad, &[]).unwrap_err());
        assert!(
            e.contains("x.toml") && e.contains("unknown preset `fast`"),
            "{e}"
        );
    }

    #[test]
    fn a_preset_fills_every_missing_key_and_cant_tell_is_fitted_to_the_teacher() {
        let paper = FILE.replace("thin = 5", "thin = 5\npreset = \"paper\"");
        let p = parse(&paper, &[]).expect("valid");
        let mut expected = Settings::PAPER;
        expected.posterior.particles = 200;
        expected.posterior.thin = 5;
        assert_eq!(
            p.settings[0].learner, expected,
            "the paper's settings, keys over them"
        );
        let people = parse(FILE, &[]).expect("valid");
        let l = &people.settings[0].learner;
        assert_eq!(l.select.restarts, Settings::DEFAULT.select.restarts);
        assert!(l.select.no_dead_ends);
        assert_eq!(
            l.posterior.cant_tell, 0.0,
            "a noisy teacher never says can't tell"
        );
        let abstains = FILE.replace("kind = \"noisy\"", "kind = \"abstain\"\nequal = 0.05");
        let p = parse(&abstains, &[]).expect("valid");
        assert_eq!(
            p.settings[0].learner.posterior.cant_tell,
            Settings::DEFAULT.posterior.cant_tell
        );
        let given = FILE.replace("thin = 5", "thin = 5\ncant_tell = 0.25");
        let p = parse(&given, &[]).expect("valid");
        assert_eq!(
            p.settings[0].learner.posterior.cant_tell, 0.25,
            "a given value is kept"
        );
        assert_eq!(
            p.settings[0].learner.posterior.lapse, 0.0,
            "no lapse unless given"
        );
        let lapse = FILE.replace("thin = 5", "thin = 5\nlapse = 0.05");
        let p = parse(&lapse, &[]).expect("valid");
        assert_eq!(p.settings[0].learner.posterior.lapse, 0.05);
        let bad = FILE.replace("thin = 5", "thin = 5\nlapse = 1.0");
        let e = format!("{:#}", parse(&bad, &[]).unwrap_err());
        assert!(e.contains("x.toml") && e.contains("lapse"), "{e}");
    }

    #[test]
    fn settings_merge_over_the_shared_tables() {
        let p = parse(FILE, &[]).expect("valid");
        assert_eq!((p.runs, p.interactions), (3, 4));
        let (a, b) = (&p.settings[0], &p.settings[1]);
        assert_eq!(a.learner.posterior.particles, 200);
        assert_eq!(b.learner.posterior.particles, 200);
        assert_eq!(b.learner.select.restarts, 7);
        assert_eq!(
            a.learner.select.restarts,
            Settings::default().select.restarts
        );
        assert_eq!(b.learner.agent_noise, Noise::RidgeIntegrated(1.0));
        assert_eq!(
            b.teacher,
            TeacherSpec::Noisy {
                noise: Noise::RidgeIntegrated(1.0)
            }
        );
        assert_eq!(
            a.teacher,
            TeacherSpec::Noisy {
                noise: Noise::RidgeIntegrated(0.25)
            }
        );
        assert_eq!(a.environment, EnvSpec::default());
    }

    #[test]
    fn overrides_apply_to_every_setting_and_the_top_level() {
        let p = parse(FILE, &["runs=2", "learner.restarts=3", "seed=9"]).expect("valid");
        assert_eq!((p.runs, p.seed), (2, 9));
        assert!(p.settings.iter().all(|s| s.learner.select.restarts == 3));
    }

    #[test]
    fn errors_name_the_file_and_line() {
        let bad = FILE.replace(
            "label = \"a\"",
            "label = \"a\"\nlearner = { particels = 3 }",
        );
        let e = format!("{:#}", parse(&bad, &[]).unwrap_err());
        assert!(e.contains("x.toml:13") && e.contains("particels"), "{e}");
        let e = format!("{:#}", parse("runs = = 3", &[]).unwrap_err());
        assert!(e.contains("x.toml:1"), "{e}");
        let dup = FILE.replace("label = \"b\"", "label = \"a\"");
        assert!(format!("{:#}", parse(&dup, &[]).unwrap_err()).contains("twice"));
    }

    #[test]
    fn goal_only_environment_parses() {
        let text = FILE.replace(
            "[learner]",
            "[environment]\nkind = \"gridworld\"\nutility = \"goal-only\"\n\n[learner]",
        );
        let p = parse(&text, &[]).expect("valid");
        assert_eq!(
            p.settings[0].environment,
            EnvSpec::Gridworld {
                utility: GridUtility::GoalOnly,
                size: None,
                tiles: None,
                nearness: None,
            }
        );
        let text = FILE.replace(
            "[learner]",
            "[environment]\nkind = \"gridworld\"\nsize = 20\ntiles = 4\n\n[learner]",
        );
        let p = parse(&text, &[]).expect("valid");
        let world = p.settings[0].environment.build(Path::new(".")).unwrap();
        assert_eq!(
            (world.env.model().unwrap().n_states(), world.env.dim()),
            (400, 16)
        );
        assert_eq!(world.name, "gridworld 20x20, 4x4 tiles, w* ~ 2^-d");
        // nearness features: the teacher's w* gives each cell the one-hot teacher's utility
        let text = FILE.replace(
            "[learner]",
            "[environment]\nkind = \"gridworld\"\nnearness = 0.5\n\n[learner]",
        );
        let p = parse(&text, &[]).expect("valid");
        let world = p.settings[0].environment.build(Path::new(".")).unwrap();
        assert_eq!(world.name, "gridworld 5x5, nearness 0.5, w* ~ 2^-d");
        let w = world.w_star.clone();
        let top = (0..w.len()).max_by(|&a, &b| w[a].total_cmp(&w[b])).unwrap();
        assert_eq!(top, 4);
        assert!((w[4] - 1.0).abs() < 1e-12 && w.iter().filter(|x| x.abs() > 1e-12).count() == 1);
    }
}
