//! The memory budget against what a session really takes: the peak resident memory of a
//! session's creation, judgments and policy searches, read from Linux's `/proc/self/status`
//! (`VmHWM`, reset through `/proc/self/clear_refs`), is at most the server's estimate.
//!
//! Its own test binary, with one test, so that no other test allocates in the process meanwhile.

use ibps::{Settings, Verdict};
use ibps_web::registry::{estimate_bytes, selection_bytes};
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
fn the_budget_bounds_the_measured_peak() {
    // Particles and restarts large enough that the posterior and the policy search, not the
    // program, dominate what is measured.
    let mut settings = Settings::default();
    settings.posterior.particles = 40_000;
    settings.posterior.thin = 2;
    settings.select.restarts = 100;
    settings.select.samples = 2;
    settings.select.horizon = 60;
    let row = SessionRow {
        id: "m".into(),
        secret: "s".into(),
        name: String::new(),
        created_ms: 0,
        seed: 5,
        environment: "{\"kind\":\"gridworld\"}".into(),
        settings: String::new(),
    };
    let spec = EnvironmentSpec::Gridworld {
        size: None,
        tiles: None,
        nearness: None,
    };
    let mut estimate = 0;
    let mut search = 0;
    let measured = peak_growth(|| {
        let mut s = Session::create(row, spec, settings, &Limits::default(), |st, mdp| {
            estimate = estimate_bytes(st, mdp, 6, false);
            search = selection_bytes(st, mdp);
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
            s.pending().unwrap();
            s.tell(Posted {
                step,
                verdict: Some(verdict),
                ..Posted::default()
            })
            .unwrap();
        }
        s.pending().unwrap();
    });
    eprintln!(
        "measured peak growth {:.1} MiB; estimate {:.1} MiB, of which the policy search {:.1} MiB",
        measured as f64 / 1048576.0,
        estimate as f64 / 1048576.0,
        search as f64 / 1048576.0
    );
    assert!(
        measured <= estimate,
        "the session's requests peaked at {measured} bytes above the estimate {estimate}"
    );
    // The measurement sees the session at all: its posterior alone is 40,000 x 26 numbers.
    assert!(
        measured >= 40_000 * 26 * 8,
        "measured only {measured} bytes"
    );
}
