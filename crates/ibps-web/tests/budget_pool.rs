//! The memory budget of a pool session against what it really takes: the peak resident memory
//! of its creation, judgments and selections, read from Linux's `/proc/self/status` (`VmHWM`,
//! reset through `/proc/self/clear_refs`), is at most the server's estimate
//! ([`ibps_web::pool::pool_bytes`]).
//!
//! Its own test binary, with one test, so that no other test allocates in the process meanwhile,
//! and nothing freed before the measurement is there for the session to reuse (the pool's
//! document is made in place, as the server reads a request's pool straight into its rows).

use ibps::pool::PoolFile;
use ibps::pool::file::Rows;
use ibps::{Settings, Verdict};
use ibps_web::session::{EnvironmentSpec, Limits, Posted, Session};
use ibps_web::store::SessionRow;

fn status_kib(field: &str) -> usize {
    std::fs::read_to_string("/proc/self/status")
        .unwrap()
        .lines()
        .find_map(|l| l.strip_prefix(field))
        .and_then(|rest| rest.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or_else(|| panic!("no {field} in /proc/self/status"))
}

/// Runs `f` and returns the growth of the peak resident memory above the memory resident
/// before, in bytes.
fn peak_growth(f: impl FnOnce()) -> usize {
    std::fs::write("/proc/self/clear_refs", "5").expect("the peak can be reset (Linux)");
    let before = status_kib("VmRSS:");
    f();
    status_kib("VmHWM:").saturating_sub(before) * 1024
}

#[test]
fn the_pool_budget_bounds_the_measured_peak() {
    let mut settings = Settings::default();
    settings.posterior.particles = 40_000;
    settings.posterior.thin = 2;
    settings.select.restarts = 100;
    // 50,000 candidates of D = 20: 8 MB of features.
    let (n, dim) = (50_000, 20);
    let data: Vec<f64> = (0..n * dim)
        .map(|k| ((k * 31 + k / dim * 7) % 97) as f64 / 97.0)
        .collect();
    let spec = EnvironmentSpec::Pool {
        pool: PoolFile {
            format: ibps::pool::POOL_FORMAT.into(),
            features: Rows { dim, data },
            ids: None,
            media: None,
            feature_names: None,
        },
    };
    let row = SessionRow {
        id: "p".into(),
        secret: "s".into(),
        name: String::new(),
        created_ms: 0,
        seed: 6,
        environment: String::new(),
        settings: String::new(),
    };
    let mut estimate = 0;
    let measured = peak_growth(|| {
        let mut s = Session::create_pool(row, spec, settings, &Limits::default(), |bytes| {
            estimate = bytes;
            Ok(())
        })
        .unwrap();
        s.tell(Posted {
            step: 0,
            ..Posted::default()
        })
        .unwrap();
        for (step, verdict) in (1..6).zip([
            Verdict::Better,
            Verdict::Worse,
            Verdict::Better,
            Verdict::Better,
            Verdict::Worse,
        ]) {
            s.pool_pending().unwrap();
            s.tell(Posted {
                step,
                verdict: Some(verdict),
                ..Posted::default()
            })
            .unwrap();
        }
        s.pool_pending().unwrap();
    });
    eprintln!(
        "pool session: measured peak growth {:.1} MiB; estimate {:.1} MiB",
        measured as f64 / 1048576.0,
        estimate as f64 / 1048576.0
    );
    assert!(
        measured <= estimate,
        "the pool session's requests peaked at {measured} bytes above the estimate {estimate}"
    );
    // The measurement sees the session: the pool's rows (the copy the learner holds) and their
    // blocked copy are 2 x 50,000 x 20 numbers, the posterior 40,000 x 21.
    assert!(
        measured >= (2 * n * dim + 40_000 * 21) * 8,
        "measured only {measured} bytes"
    );
}
