//! `ibps teach`: the web app and the robot API (the crate `ibps-web`), on a SQLite file.

use std::io::Write;
use std::net::IpAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Args;
use ibps_web::conn::ConnLimits;
use ibps_web::registry::Budget;
use ibps_web::{AppState, Config, store::Store};

/// Flags of `ibps teach`.
#[derive(Debug, Args)]
pub struct TeachArgs {
    /// Port to listen on (0 picks a free one).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
    /// Address to bind; anything but a loopback address requires --token.
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: IpAddr,
    /// The SQLite database holding every session (created if missing).
    #[arg(long, default_value = "ibps-teach.db")]
    pub db: PathBuf,
    /// Access token required on every API request (`Authorization: Bearer <token>`), at least 8 characters.
    #[arg(long)]
    pub token: Option<String>,
    /// A host name the server answers to (repeatable), besides its IP addresses and `localhost`:
    /// requests naming any other host are refused (this defeats DNS rebinding).
    #[arg(long = "allow-host", value_name = "NAME")]
    pub allow_host: Vec<String>,
    /// Most sessions kept in memory at once (idle ones are evicted and rebuilt on demand).
    #[arg(long, default_value_t = Budget::default().max_live)]
    pub max_live_sessions: usize,
    /// Most memory the live sessions may take together, in MiB (estimated from their models,
    /// particles and policy searches); a session that needs more is refused.
    #[arg(long, value_name = "MIB", default_value_t = Budget::default().max_bytes >> 20)]
    pub memory_budget: usize,
    /// Do not precompute the learner after each possible verdict while the person watches.
    #[arg(long)]
    pub no_speculation: bool,
    /// Most seconds a connection may take to send a request's headers (also while idle between
    /// two requests); a slower one is closed.
    #[arg(long, value_name = "SECS", default_value_t = ConnLimits::default().header_timeout.as_secs())]
    pub header_timeout: u64,
    /// Most seconds a request may take to send its body (408 after).
    #[arg(long, value_name = "SECS", default_value_t = ConnLimits::default().body_timeout.as_secs())]
    pub body_timeout: u64,
    /// Most connections open at once (and at most the open-file limit less 64); one more is
    /// answered with a 503 and closed.
    #[arg(long, value_name = "N", default_value_t = ConnLimits::default().max_connections)]
    pub max_connections: usize,
    /// Most sessions stored in the database; creating one more is refused (507).
    #[arg(long, value_name = "N", default_value_t = Config::default().max_sessions)]
    pub max_sessions: usize,
    /// Most size of the database file, in MiB; a write beyond is refused (507) and records
    /// nothing.
    #[arg(long, value_name = "MIB", default_value_t = Config::default().max_db_bytes >> 20)]
    pub max_db_mib: u64,
}

impl TryFrom<&TeachArgs> for Config {
    type Error = anyhow::Error;
    fn try_from(a: &TeachArgs) -> Result<Config> {
        let config = Config {
            bind: a.bind,
            port: a.port,
            token: a.token.clone(),
            allowed_hosts: a.allow_host.clone(),
            budget: Budget {
                max_live: a.max_live_sessions,
                max_bytes: a.memory_budget.saturating_mul(1 << 20),
            },
            speculate: !a.no_speculation,
            conn: ConnLimits {
                header_timeout: Duration::from_secs(a.header_timeout.max(1)),
                body_timeout: Duration::from_secs(a.body_timeout.max(1)),
                max_connections: a.max_connections.max(1),
            },
            max_sessions: a.max_sessions,
            max_db_bytes: a.max_db_mib.max(1).saturating_mul(1 << 20),
            ..Config::default()
        };
        config.check().context("--bind / --token")?;
        Ok(config)
    }
}

/// Runs the server until Ctrl-C.
pub fn run(args: TeachArgs) -> Result<()> {
    let config = Config::try_from(&args)?;
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    runtime.block_on(async move {
        // Bind first: a server that cannot listen creates no database file.
        let (listener, url) = ibps_web::bind(&config).await.context("--bind / --port")?;
        let store = Store::open(&args.db)
            .with_context(|| format!("opening the database {}", args.db.display()))?;
        let state = AppState::new(store, config.clone())
            .with_context(|| format!("reading the sessions stored in {}", args.db.display()))?;
        let (n, _) = state.registry().counts()?;
        let damaged = state.damaged()?;
        // A closed stdout must not stop the server: write errors are ignored.
        let mut out = std::io::stdout().lock();
        let api = url.split('#').next().unwrap_or(&url);
        let _ = writeln!(out, "ibps teach: serving {url}");
        let _ = writeln!(
            out,
            "  database {} ({n} session{} stored, each rebuilt when first used)",
            args.db.display(),
            if n == 1 { "" } else { "s" }
        );
        for (id, problem) in &damaged {
            let _ = writeln!(
                out,
                "  session {id} is damaged and answers with an error: {problem}"
            );
        }
        let _ = writeln!(out, "  robot API: {api}api/openapi.json; stop with Ctrl-C");
        let _ = out.flush();
        drop(out);
        let shutdown = async {
            let _ = tokio::signal::ctrl_c().await;
        };
        ibps_web::serve(listener, state, shutdown).await?;
        Ok(())
    })
}
