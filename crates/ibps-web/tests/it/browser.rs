//! The page in a real headless Chromium, driven over WebDriver (fantoccini + Debian's
//! chromedriver). Missing chromium or chromedriver is a failure, not a skip: CI installs them
//! (`.ci/install-browser.sh`).
//!
//! `IBPS_UPDATE_SCREENSHOTS=1` writes the screenshots into `docs/` (otherwise into the temp dir).

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::{Client, ClientBuilder, Locator};
use hyper_util::client::legacy::connect::HttpConnector;
use ibps_web::{AppState, Config, store::Store};
use serde_json::{Value, json};

/// Kills the child on drop, so a failing test leaves no chromedriver behind.
struct Driver(Child);
impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn executable(name: &str) -> PathBuf {
    let found = std::env::var_os("PATH")
        .into_iter()
        .flat_map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .map(|d| d.join(name))
        .find(|p| p.is_file());
    found.unwrap_or_else(|| {
        panic!("`{name}` is not installed: run `bash .ci/install-browser.sh` (apt-get install -y chromium chromium-driver)")
    })
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

async fn start_driver() -> (Driver, String) {
    let port = free_port();
    let child = Command::new(executable("chromedriver"))
        .arg(format!("--port={port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("chromedriver starts");
    let driver = Driver(child);
    let deadline = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            Instant::now() < deadline,
            "chromedriver did not listen on port {port} within 20 s"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    (driver, format!("http://127.0.0.1:{port}"))
}

async fn browser(webdriver: &str, profile: &std::path::Path) -> Client {
    let chromium = executable("chromium");
    let args = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--disable-quic",
        "--hide-scrollbars",
        "--window-size=1440,1000",
        &format!("--user-data-dir={}", profile.display()),
    ];
    let caps = json!({
        "browserName": "chrome",
        "goog:chromeOptions": { "binary": chromium, "args": args }
    });
    let Value::Object(caps) = caps else {
        unreachable!()
    };
    ClientBuilder::new(HttpConnector::new())
        .capabilities(caps)
        .connect(webdriver)
        .await
        .expect("a Chromium session")
}

async fn text(c: &Client, css: &str) -> String {
    c.find(Locator::Css(css))
        .await
        .unwrap()
        .text()
        .await
        .unwrap()
}

async fn wait_until<F: AsyncFn() -> bool>(what: &str, f: F) {
    let deadline = Instant::now() + Duration::from_secs(30);
    while !f().await {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn heatmap(c: &Client) -> Vec<f64> {
    let s = c
        .find(Locator::Css("#heatmap"))
        .await
        .unwrap()
        .attr("data-utility")
        .await
        .unwrap()
        .unwrap();
    serde_json::from_str(&s).unwrap()
}

async fn set(c: &Client, id: &str, value: &str) {
    let e = c.find(Locator::Id(id)).await.unwrap();
    e.clear().await.unwrap();
    e.send_keys(value).await.unwrap();
}

fn screenshot_path(name: &str) -> PathBuf {
    if std::env::var_os("IBPS_UPDATE_SCREENSHOTS").is_some() {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../docs")
            .join(name)
    } else {
        std::env::temp_dir().join(name)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_person_judges_five_demonstrations_in_chromium_and_undoes_one() {
    let state = AppState::new(
        Store::open_in_memory().unwrap(),
        Config {
            port: 0,
            speculate: true, // as `ibps teach` runs
            ..Config::default()
        },
    )
    .unwrap();
    let (listener, url) = ibps_web::bind(&Config {
        port: 0,
        ..Config::default()
    })
    .await
    .unwrap();
    tokio::spawn(ibps_web::serve(listener, state, std::future::pending()));
    let (_driver, webdriver) = start_driver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(&webdriver, profile.path()).await;

    c.goto(&url).await.unwrap();
    for (id, v) in [
        ("particles", "300"),
        ("restarts", "5"),
        ("thin", "5"),
        ("horizon", "50"),
        ("seed", "7"),
    ] {
        set(&c, id, v).await;
    }
    c.find(Locator::Id("start"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let better = c.wait().for_element(Locator::Id("better")).await.unwrap();
    wait_until("the first comparison", async || {
        better.is_displayed().await.unwrap_or(false) && better.is_enabled().await.unwrap_or(false)
    })
    .await;
    assert_eq!(text(&c, "#n-judgments").await, "0");
    let initial = heatmap(&c).await;
    assert_eq!(initial.len(), 25);

    // A scripted person who prefers demonstrations that spend their time near the goal (cell 4).
    for k in 0..5 {
        let closeness = "const near = (xs) => xs.reduce((a, s) => a + Math.pow(0.5, Math.floor(s / 5) + Math.abs(4 - s % 5)), 0); \
                         return near(S.view.next.states) > near(S.view.best.states);";
        let better = c
            .execute(closeness, vec![])
            .await
            .unwrap()
            .as_bool()
            .unwrap();
        let id = if better { "better" } else { "worse" };
        c.find(Locator::Id(id))
            .await
            .unwrap()
            .click()
            .await
            .unwrap();
        let want = format!("recorded: demonstration #{}", k + 1);
        wait_until(&want, async || text(&c, "#status").await.starts_with(&want)).await;
    }
    assert_eq!(text(&c, "#n-judgments").await, "5");
    let after_five = heatmap(&c).await;
    assert_ne!(after_five, initial, "five judgments change the heat map");
    tokio::time::sleep(Duration::from_millis(1200)).await; // let the animation run for the picture
    std::fs::write(screenshot_path("teach.png"), c.screenshot().await.unwrap()).unwrap();

    c.find(Locator::Id("undo"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_until("the undo", async || {
        text(&c, "#status").await.starts_with("undone")
    })
    .await;
    assert_eq!(text(&c, "#n-judgments").await, "4");
    assert_ne!(
        heatmap(&c).await,
        after_five,
        "undo changes the heat map back"
    );

    c.goto(&url).await.unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    std::fs::write(
        screenshot_path("teach-setup.png"),
        c.screenshot().await.unwrap(),
    )
    .unwrap();

    // the reaching robot: top-down animation with the camera image
    let env = c.find(Locator::Id("env")).await.unwrap();
    env.select_by_value("reaching").await.unwrap();
    for (id, v) in [
        ("particles", "300"),
        ("restarts", "5"),
        ("thin", "5"),
        ("horizon", "40"),
        ("seed", "3"),
    ] {
        set(&c, id, v).await;
    }
    c.find(Locator::Id("start"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let better = c.wait().for_element(Locator::Id("better")).await.unwrap();
    wait_until("the reaching session", async || {
        better.is_displayed().await.unwrap_or(false) && better.is_enabled().await.unwrap_or(false)
    })
    .await;
    better.click().await.unwrap();
    wait_until("a reaching judgment", async || {
        text(&c, "#status").await.starts_with("recorded")
    })
    .await;
    assert_eq!(text(&c, "#n-judgments").await, "1");
    tokio::time::sleep(Duration::from_millis(1500)).await;
    std::fs::write(
        screenshot_path("teach-reaching.png"),
        c.screenshot().await.unwrap(),
    )
    .unwrap();
    c.close().await.unwrap();
}
