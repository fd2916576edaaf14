//! `ibps teach`: the web app and the robot API (the crate `ibps-web`), on a SQLite file.

use std::io::Write;
use std::net::IpAddr;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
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
}

impl TryFrom<&TeachArgs> for Config {
    type Error = anyhow::Error;
    fn try_from(a: &TeachArgs) -> Result<Config> {
        let config = Config {
            bind: a.bind,
            port: a.port,
            token: a.token.clone(),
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
        let store = Store::open(&args.db)
            .with_context(|| format!("opening the database {}", args.db.display()))?;
        let state = AppState::new(store, config.clone())
            .with_context(|| format!("restoring the sessions stored in {}", args.db.display()))?;
        let n = state.sessions()?.len();
        let (listener, url) = ibps_web::bind(&config).await.context("--bind / --port")?;
        // A closed stdout must not stop the server: write errors are ignored.
        let mut out = std::io::stdout().lock();
        let api = url.split('#').next().unwrap_or(&url);
        let _ = writeln!(out, "ibps teach: serving {url}");
        let _ = writeln!(
            out,
            "  database {} ({n} session{} restored)",
            args.db.display(),
            if n == 1 { "" } else { "s" }
        );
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
