//! # ibps-lab — experiments for ibps
//!
//! A sweep file ([`config`]) names a grid of settings (environment ([`world`]), simulated
//! teacher, learner settings); [`sweep`](mod@sweep) runs every setting x run in parallel with derived seeds, resumably and
//! shardably, into a JSON Lines results file ([`records`]); [`merge`] joins shards; [`stats`]
//! turns results into curves with confidence intervals, [`plot`] into the paper's figures and
//! [`table`] into a markdown comparison table.
//!
//! ```
//! use ibps_lab::config::Plan;
//!
//! let plan = Plan::parse(
//!     "runs = 2\ninteractions = 3\n[learner]\npreset = \"paper\"\n[[setting]]\nlabel = \"paper\"\n",
//!     "inline.toml",
//!     ".".into(),
//!     &[],
//! )?;
//! assert_eq!(plan.settings[0].label, "paper");
//! assert_eq!(plan.settings[0].learner, ibps::Settings::PAPER);
//! # Ok::<(), anyhow::Error>(())
//! ```

pub mod config;
pub mod merge;
#[cfg(feature = "plot")]
pub mod plot;
pub mod records;
pub mod stats;
pub mod sweep;
pub mod table;
pub mod teach_study;
pub mod world;

pub use config::Plan;
pub use records::{Header, ResultsFile, Row};
pub use sweep::{SweepOptions, sweep};
pub use world::{EnvSpec, World};
