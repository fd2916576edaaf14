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

/// Fills the setup form's `fields` (id, value) and presses Start.
async fn start_with(c: &Client, fields: &[(&str, &str)]) {
    for &(id, v) in fields {
        set(c, id, v).await;
    }
    click(c, "start").await;
}

/// Clicks the element with the id `id`.
async fn click(c: &Client, id: &str) {
    c.find(Locator::Id(id))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
}

async fn set(c: &Client, id: &str, value: &str) {
    // The settings live in the "advanced" section: open it first.
    c.execute("document.getElementById('advanced').open = true;", vec![])
        .await
        .unwrap();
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
    start_with(
        &c,
        &[
            ("particles", "300"),
            ("restarts", "5"),
            ("thin", "5"),
            ("horizon", "50"),
            ("seed", "7"),
        ],
    )
    .await;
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
        click(&c, id).await;
        let want = format!("recorded: demonstration #{}", k + 1);
        wait_until(&want, async || text(&c, "#status").await.starts_with(&want)).await;
    }
    assert_eq!(text(&c, "#n-judgments").await, "5");
    let after_five = heatmap(&c).await;
    assert_ne!(after_five, initial, "five judgments change the heat map");
    tokio::time::sleep(Duration::from_millis(1200)).await; // let the animation run for the picture
    std::fs::write(screenshot_path("teach.png"), c.screenshot().await.unwrap()).unwrap();

    click(&c, "undo").await;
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
    // gamma = 0.95 over 50 steps: nothing to warn of.
    let warnings = c.find(Locator::Id("warnings")).await.unwrap();
    assert!(!warnings.is_displayed().await.unwrap());

    // The same discount over 300 steps is warned of, beside the demonstrations.
    c.goto(&url).await.unwrap();
    start_with(
        &c,
        &[
            ("particles", "300"),
            ("restarts", "5"),
            ("horizon", "300"),
            ("seed", "7"),
        ],
    )
    .await;
    let warnings = c.wait().for_element(Locator::Id("warnings")).await.unwrap();
    wait_until("the discount warning", async || {
        warnings.is_displayed().await.unwrap_or(false)
    })
    .await;
    let said = text(&c, "#warnings").await;
    assert!(
        said.contains("gamma = 0.95") && said.contains("300-step"),
        "{said}"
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
    start_with(
        &c,
        &[
            ("particles", "300"),
            ("restarts", "5"),
            ("thin", "5"),
            ("horizon", "40"),
            ("seed", "3"),
        ],
    )
    .await;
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

async fn serve_speculating() -> String {
    let state = AppState::new(
        Store::open_in_memory().unwrap(),
        Config {
            port: 0,
            speculate: true,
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
    url
}

async fn js(c: &Client, code: &str) -> Value {
    c.execute(code, vec![]).await.unwrap()
}

async fn ready_to_judge(c: &Client) {
    let better = c.wait().for_element(Locator::Id("better")).await.unwrap();
    wait_until("a demonstration to judge", async || {
        better.is_displayed().await.unwrap_or(false) && better.is_enabled().await.unwrap_or(false)
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn held_keys_exact_seeds_and_stale_turns_in_chromium() {
    let url = serve_speculating().await;
    let (_driver, webdriver) = start_driver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(&webdriver, profile.path()).await;
    c.goto(&url).await.unwrap();
    let seed = "14216159246494085689";
    start_with(
        &c,
        &[
            ("particles", "300"),
            ("restarts", "5"),
            ("thin", "5"),
            ("seed", seed),
        ],
    )
    .await;
    ready_to_judge(&c).await;
    let label = text(&c, "#session-label").await;
    assert!(label.ends_with(&format!("seed {seed}")), "{label}");

    // A held key: one press, then thirty repeats. One judgment.
    js(
        &c,
        "document.dispatchEvent(new KeyboardEvent('keydown', { key: 'w' })); \
         for (let i = 0; i < 30; i++) document.dispatchEvent(new KeyboardEvent('keydown', { key: 'w', repeat: true }));",
    )
    .await;
    wait_until("the verdict", async || {
        text(&c, "#status")
            .await
            .starts_with("recorded: demonstration #1")
    })
    .await;
    tokio::time::sleep(Duration::from_millis(800)).await;
    assert_eq!(text(&c, "#n-judgments").await, "1");
    assert_eq!(js(&c, "return S.view.step;").await, json!(2));

    // The slider used, the keys still work.
    let slider = c.find(Locator::Id("speed")).await.unwrap();
    slider.click().await.unwrap();
    js(
        &c,
        "document.getElementById('speed').dispatchEvent(new Event('change'));",
    )
    .await;
    c.find(Locator::Css("body")).await.unwrap();
    js(&c, "document.activeElement.dispatchEvent(new KeyboardEvent('keydown', { key: 'b', bubbles: true }));").await;
    wait_until("the verdict after the slider", async || {
        text(&c, "#status")
            .await
            .starts_with("recorded: demonstration #2")
    })
    .await;

    // Another tab judges this demonstration first: the page's own verdict is out of turn, and the
    // page shows the session as it is now, without an error.
    js(
        &c,
        "fetch(`/api/sessions/${S.id}/demonstrations`, { method: 'POST', \
           headers: { 'Content-Type': 'application/json', 'X-Session-Secret': S.secret }, \
           body: JSON.stringify({ step: S.view.next.step, verdict: 'better' }) });",
    )
    .await;
    tokio::time::sleep(Duration::from_millis(1500)).await;
    click(&c, "worse").await;
    wait_until("the refresh", async || {
        text(&c, "#status").await.contains("moved on")
    })
    .await;
    assert_eq!(text(&c, "#n-judgments").await, "3");
    assert_eq!(js(&c, "return S.view.step;").await, json!(4));
    assert_eq!(
        js(&c, "return document.getElementById('error').style.display;").await,
        json!("none")
    );
    c.close().await.unwrap();
}

/// Follows the robot's best policy from the grid world's start (cell C3) for ten moves.
/// Whether the page's answer leads to the goal E1 as the teach study reads it
/// (`ibps_lab::teach_study::leads_to_goal`): following its arrows' intended moves from the start
/// C3 reaches E1, and the arrow there keeps the robot in E1.
const LEADS_TO_GOAL: &str = "const v = S.view, moves = { up: [-1, 0], down: [1, 0], left: [0, -1], right: [0, 1], stay: [0, 0] }; \
    const go = (s) => { const [dr, dc] = moves[v.action_names[v.belief.best_policy[s]]]; \
      return Math.min(4, Math.max(0, Math.floor(s / 5) + dr)) * 5 + Math.min(4, Math.max(0, s % 5 + dc)); }; \
    let s = 12; \
    for (let t = 0; t < 25 && s !== 4; t++) s = go(s); \
    return s === 4 && go(4) === 4;";

/// The teach study's careful person (`ibps_lab::teach_study`, `Person::Careful`) on the page, goal
/// E1: the key for the verdict on the demonstration on screen, by the mean over its steps of
/// `2^-d`, `d` the Manhattan distance to E1; "can't tell" when the two are equal.
const CAREFUL_KEY: &str = "const u = (xs) => xs.reduce((t, s) => t + Math.pow(0.5, Math.floor(s / 5) + Math.abs(4 - s % 5)), 0) / Math.max(1, xs.length); \
    const a = u(S.view.next.states), b = u(S.view.best.states); \
    return Math.abs(a - b) <= 1e-12 ? 'c' : a > b ? 'b' : 'w';";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_newcomer_teaches_the_grid_robot_its_goal_from_the_first_screen() {
    let url = serve_speculating().await;
    let (_driver, webdriver) = start_driver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(&webdriver, profile.path()).await;
    c.goto(&url).await.unwrap();
    // The first screen: pick the goal, the top right cell E1, on the little map; keep the quick preset.
    js(
        &c,
        "const c = document.getElementById('goal-pick'), r = c.getBoundingClientRect(); \
         c.dispatchEvent(new MouseEvent('click', { clientX: r.left + r.width * 0.9, clientY: r.top + r.height * 0.1 }));",
    )
    .await;
    assert!(text(&c, "#goal-note").await.contains("E1"));
    tokio::time::sleep(Duration::from_millis(300)).await;
    std::fs::write(
        screenshot_path("teach-first-screen.png"),
        c.screenshot().await.unwrap(),
    )
    .unwrap();
    click(&c, "preset-quick").await;
    set(&c, "seed", "2").await;
    click(&c, "start").await;
    ready_to_judge(&c).await;
    tokio::time::sleep(Duration::from_millis(1500)).await;
    std::fs::write(
        screenshot_path("teach-0-judgments.png"),
        c.screenshot().await.unwrap(),
    )
    .unwrap();
    let strength = |c: Client| async move {
        js(
            &c,
            "return Number(document.getElementById('heatmap').dataset.strength);",
        )
        .await
        .as_f64()
        .unwrap()
    };
    assert!(
        strength(c.clone()).await < 0.2,
        "a pale heat map before any judgment"
    );
    // The study's careful person, from the first screen with the page's defaults: the count
    // of demonstrations watched (the first included) when the answer first leads to the goal,
    // 60 at most, as the teach study counts them.
    const MAX_SHOWN: usize = 60;
    let mut taught = (js(&c, LEADS_TO_GOAL).await == json!(true)).then_some(1);
    for k in 1..MAX_SHOWN {
        if taught.is_some_and(|shown| shown <= k && k > 15) {
            break;
        }
        let key = js(&c, CAREFUL_KEY).await;
        let key = key.as_str().unwrap();
        js(
            &c,
            &format!("document.dispatchEvent(new KeyboardEvent('keydown', {{ key: '{key}' }}));"),
        )
        .await;
        let want = format!("recorded: demonstration #{k}");
        wait_until(&want, async || text(&c, "#status").await.starts_with(&want)).await;
        if k == 15 {
            tokio::time::sleep(Duration::from_millis(1500)).await;
            std::fs::write(
                screenshot_path("teach-15-judgments.png"),
                c.screenshot().await.unwrap(),
            )
            .unwrap();
        }
        if taught.is_none() && js(&c, LEADS_TO_GOAL).await == json!(true) {
            taught = Some(k + 1);
        }
    }
    // The same session headless: the page's settings as the server stored them, its seed, the
    // study's person and its demonstrations drawn as the page draws them. The page must teach
    // exactly as the study's code does.
    let stored = js(&c, "return S.view.settings;").await;
    let settings: ibps::Settings = serde_json::from_value(stored.clone()).expect("the settings");
    // the page's defaults for people (docs/teach.md, "Ties"): after "can't tell" the newer is
    // the best so far, and the answer model has a lapse rate of 0.05
    assert!(settings.select.cant_tell_newer, "{stored}");
    assert_eq!(settings.posterior.lapse, 0.05, "{stored}");
    // the page's default grid: nearness features at 1/2, D = 25 as one per cell
    let nearness = js(
        &c,
        "return document.getElementById('grid-nearness').checked;",
    )
    .await;
    assert_eq!(
        nearness,
        json!(true),
        "the page's grid defaults to nearness features"
    );
    let study = ibps_lab::teach_study::teach_as_the_page(
        ibps_lab::teach_study::Person::Careful,
        (0, 4),
        (settings, Some(0.5)),
        2,
        MAX_SHOWN,
    )
    .expect("the study's session runs");
    println!(
        "the page taught after {taught:?} demonstrations watched, the study's session after {study:?}"
    );
    assert_eq!(
        taught, study,
        "the page and the study's session differ ({stored})"
    );
    // The aim for the careful person is a median of at most 10 over the study's
    // sessions (docs/teach.md, "The page's sessions"); this one session must at least be
    // taught.
    assert!(
        taught.is_some(),
        "the careful person never taught the page in {MAX_SHOWN}"
    );
    c.close().await.unwrap();
}

/// Presses `key` on whatever has the focus, as a keyboard does.
async fn press(c: &Client, key: &str) {
    c.active_element()
        .await
        .unwrap()
        .send_keys(key)
        .await
        .unwrap();
}

async fn focused_id(c: &Client) -> String {
    js(
        c,
        "return document.activeElement ? document.activeElement.id : '';",
    )
    .await
    .as_str()
    .unwrap_or("")
    .to_string()
}

/// Presses Tab until the element `id` has the focus (at most 40 times).
async fn tab_to(c: &Client, id: &str) {
    let tab = char::from(fantoccini::key::Key::Tab).to_string();
    for _ in 0..40 {
        if focused_id(c).await == id {
            return;
        }
        press(c, &tab).await;
    }
    panic!("#{id} cannot be reached with the Tab key");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn keyboard_only_teaching_from_the_first_screen_to_a_judgment_on_a_narrow_screen() {
    use fantoccini::key::Key;
    let url = serve_speculating().await;
    let (_driver, webdriver) = start_driver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(&webdriver, profile.path()).await;
    c.set_window_size(400, 800).await.unwrap();
    c.goto(&url).await.unwrap();
    let key = |k: Key| char::from(k).to_string();
    // The goal picker takes the focus and the arrow keys: from C3, two right and two up is E1.
    tab_to(&c, "goal-pick").await;
    assert_eq!(
        js(
            &c,
            "return document.getElementById('goal-pick').getAttribute('role');"
        )
        .await,
        json!("application")
    );
    for k in [Key::Right, Key::Right, Key::Up, Key::Up, Key::Enter] {
        press(&c, &key(k)).await;
    }
    assert!(text(&c, "#goal-note").await.contains("E1"));
    tab_to(&c, "preset-quick").await;
    press(&c, &key(Key::Enter)).await;
    tab_to(&c, "start").await;
    press(&c, &key(Key::Enter)).await;
    ready_to_judge(&c).await;
    // The focus went on to the verdicts, which sit right below the new demonstration.
    assert_eq!(focused_id(&c).await, "better");
    let gap = js(
        &c,
        "return document.getElementById('better').getBoundingClientRect().bottom \
              - document.getElementById('new-canvas').getBoundingClientRect().top;",
    )
    .await
    .as_f64()
    .unwrap();
    assert!(
        gap < 800.0,
        "the verdicts end {gap} px below the demonstration's top"
    );
    // Labels for screen readers: the canvases say what they show, the slider what it sets, the
    // status line is announced.
    let label = |id: &str| {
        format!("return document.getElementById('{id}').getAttribute('aria-label') || '';")
    };
    let new_label = js(&c, &label("new-canvas")).await;
    assert!(
        new_label.as_str().unwrap().contains("steps, from cell C3"),
        "{new_label}"
    );
    assert!(!js(&c, &label("heatmap")).await.as_str().unwrap().is_empty());
    assert!(!js(&c, &label("speed")).await.as_str().unwrap().is_empty());
    assert_eq!(
        js(
            &c,
            "return document.getElementById('status').getAttribute('aria-live');"
        )
        .await,
        json!("polite")
    );
    // A judgment by the keyboard alone: Enter on the focused "Better"; the focus stays on it.
    press(&c, &key(Key::Enter)).await;
    wait_until("the verdict", async || {
        text(&c, "#status")
            .await
            .starts_with("recorded: demonstration #1")
    })
    .await;
    ready_to_judge(&c).await;
    assert_eq!(focused_id(&c).await, "better");
    // Another tab undoes that judgment; this tab's Undo is then stale and shows the session as
    // it is, without an error.
    js(
        &c,
        "fetch(`/api/sessions/${S.id}/undo`, { method: 'POST', \
           headers: { 'Content-Type': 'application/json', 'X-Session-Secret': S.secret }, \
           body: JSON.stringify({ step: 1 }) });",
    )
    .await;
    wait_until("the other tab's undo", async || {
        js(
            &c,
            "return fetch(`/api/sessions/${S.id}`, { headers: { 'X-Session-Secret': S.secret } }) \
               .then((r) => r.json()).then((v) => v.step);",
        )
        .await
            == json!(1)
    })
    .await;
    press(&c, "u").await;
    wait_until("the refresh", async || {
        text(&c, "#status").await.contains("had changed")
    })
    .await;
    assert_eq!(js(&c, "return S.view.step;").await, json!(1));
    assert_eq!(
        js(&c, "return document.getElementById('error').style.display;").await,
        json!("none")
    );
    c.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_person_teaches_over_an_uploaded_pool_seeing_each_candidate_from_its_media() {
    let url = serve_speculating().await;
    let (_driver, webdriver) = start_driver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(&webdriver, profile.path()).await;
    c.goto(&url).await.unwrap();
    // The page's choice of how to show a candidate.
    let kinds = js(
        &c,
        "return [mediaKind('clips/a.mp4'), mediaKind('https://x.example/b.WEBM?t=3'), mediaKind('c.gif'), \
         mediaKind('d.png'), mediaKind([[0, 0], [1, 1]]), mediaKind(undefined), mediaKind([])];",
    )
    .await;
    assert_eq!(
        kinds,
        json!(["video", "video", "image", "image", "path", "none", "none"])
    );
    // A pool of 8 candidates: a picture, a clip and paths (data: URLs, so nothing leaves the
    // machine).
    let svg = "data:image/svg+xml,%3Csvg xmlns='http://www.w3.org/2000/svg' viewBox='0 0 10 10'%3E%3Ccircle cx='5' cy='5' r='4' fill='%232f6fde'/%3E%3C/svg%3E";
    let media: Vec<Value> = (0..8)
        .map(|k| match k {
            0 => json!(svg),
            1 => json!("data:video/webm;base64,AAAA#clip.webm"),
            _ => {
                let r = k as f64 / 8.0;
                let path: Vec<[f64; 2]> = (0..40)
                    .map(|i| {
                        let a = i as f64 / 39.0 * std::f64::consts::PI * r * 2.0;
                        [a.cos() * (1.0 + r), a.sin() * (1.0 + r) + i as f64 / 40.0]
                    })
                    .collect();
                json!(path)
            }
        })
        .collect();
    let features: Vec<Value> = (0..8)
        .map(|k| json!([k as f64 / 8.0, 1.0 - k as f64 / 8.0, (k % 2) as f64]))
        .collect();
    let pool = json!({ "format": "ibps-pool/1", "features": features, "media": media,
                       "feature_names": ["height", "speed", "crashed"] });
    for (id, v) in [
        ("particles", "300"),
        ("restarts", "5"),
        ("thin", "5"),
        ("seed", "3"),
    ] {
        set(&c, id, v).await;
    }
    // Choose the pool world and upload the file (a File put into the input, as a person's pick).
    c.execute(
        "const env = document.getElementById('env'); env.value = 'pool'; env.dispatchEvent(new Event('change'));
         const dt = new DataTransfer();
         dt.items.add(new File([JSON.stringify(arguments[0])], 'pool.json', { type: 'application/json' }));
         document.getElementById('pool-file').files = dt.files;",
        vec![pool],
    )
    .await
    .unwrap();
    assert!(
        c.find(Locator::Css("label[for=pool-file]")).await.is_ok(),
        "the pool file's input is labelled"
    );
    click(&c, "start").await;
    ready_to_judge(&c).await;
    // Each panel shows its candidate as its media says.
    for which in ["new", "best"] {
        let shown = js(
            &c,
            &format!(
                "const v = S.view, cand = '{which}' === 'new' ? v.next.candidate : v.best.candidate;
                 const box = document.getElementById('{which}-media');
                 const el = box.firstElementChild;
                 return [mediaKind(cand.media), box.dataset.kind, el ? el.tagName : null,
                         el && el.tagName === 'VIDEO' ? [el.autoplay, el.loop, el.muted] : null,
                         document.getElementById('{which}-canvas').style.display,
                         (el && (el.alt || el.getAttribute('aria-label'))) || document.getElementById('{which}-canvas').getAttribute('aria-label')];"
            ),
        )
        .await;
        let kind = shown[0].as_str().unwrap();
        assert_eq!(shown[1], kind, "{which}: {shown}");
        match kind {
            "image" => assert_eq!(shown[2], "IMG", "{which}: {shown}"),
            "video" => {
                assert_eq!(shown[2], "VIDEO", "{which}: {shown}");
                assert_eq!(shown[3], json!([true, true, true]), "{which}: {shown}");
            }
            _ => {
                assert_eq!(shown[2], Value::Null, "{which}: {shown}");
                assert_eq!(shown[4], "", "{which}: the canvas is shown");
            }
        }
        let label = shown[5].as_str().unwrap();
        assert!(
            label.contains("candidate") && label.contains("height"),
            "{label}"
        );
    }
    // The belief: one named bar per feature.
    let names = js(
        &c,
        "return [...document.querySelectorAll('#weights li .wn')].map((e) => e.textContent);",
    )
    .await;
    assert_eq!(names, json!(["height", "speed", "crashed"]));
    let weights = |c: &Client| {
        let c = c.clone();
        async move {
            js(
                &c,
                "return document.getElementById('weights').dataset.weights;",
            )
            .await
        }
    };
    let before = weights(&c).await;
    // Judge from the keyboard: each verdict names the candidate on screen.
    for k in 0..3 {
        ready_to_judge(&c).await;
        press(&c, if k == 1 { "w" } else { "b" }).await;
        wait_until("the verdict to be recorded", async || {
            text(&c, "#n-judgments").await == (k + 1).to_string()
        })
        .await;
    }
    assert_ne!(weights(&c).await, before, "the belief moved");
    let answer = text(&c, "#pool-answer").await;
    assert!(answer.starts_with("Its answer now: candidate"), "{answer}");
    assert_eq!(
        js(
            &c,
            "return document.getElementById('heatmap').style.display;"
        )
        .await,
        "none"
    );
    // Every kind of media, whichever candidates the learner chose: an <img> with its text, a
    // looping muted <video>, and the canvas for a path or for the features as bars.
    let drawn = js(
        &c,
        "const out = [];
         for (const media of ['pics/a.gif', 'clips/b.mp4', [[0, 0], [1, 2]], undefined]) {
           const cand = { index: 9, id: 'x', features: [0.5, -0.25, 1], media };
           showCandidate('new', S.view, cand, poolScale([cand]), 'test');
           const el = document.getElementById('new-media').firstElementChild;
           out.push([el ? el.tagName : null, el ? (el.alt || el.getAttribute('aria-label')).startsWith('test: candidate 9 (x)') : null,
                     el && el.tagName === 'VIDEO' ? el.autoplay && el.loop && el.muted : null,
                     document.getElementById('new-canvas').style.display]);
         }
         render(S.view);
         return out;",
    )
    .await;
    assert_eq!(
        drawn,
        json!([
            ["IMG", true, null, "none"],
            ["VIDEO", true, true, "none"],
            [null, null, null, ""],
            [null, null, null, ""]
        ])
    );
    std::fs::write(
        screenshot_path("teach-pool.png"),
        c.screenshot().await.unwrap(),
    )
    .unwrap();
    c.close().await.unwrap();
}

async fn ready_to_choose(c: &Client) {
    let pick = c.wait().for_element(Locator::Id("c0-pick")).await.unwrap();
    wait_until("demonstrations to choose among", async || {
        pick.is_displayed().await.unwrap_or(false) && pick.is_enabled().await.unwrap_or(false)
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_person_picks_the_best_of_two_and_a_double_click_or_a_held_key_chooses_once() {
    let url = serve_speculating().await;
    let (_driver, webdriver) = start_driver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(&webdriver, profile.path()).await;
    c.goto(&url).await.unwrap();
    for (id, v) in [("particles", "300"), ("restarts", "5"), ("thin", "5")] {
        set(&c, id, v).await;
    }
    js(&c, "document.getElementById('choose-k').value = '2';").await;
    click(&c, "start").await;
    ready_to_choose(&c).await;
    // The best so far and the two new demonstrations side by side, each with its button; the
    // pairwise buttons are hidden, and what each answer means is on the page.
    assert_eq!(
        js(
            &c,
            "return [...document.querySelectorAll('#choice-panels .pick')].map((b) => b.id);"
        )
        .await,
        json!(["cbest-pick", "c0-pick", "c1-pick"])
    );
    assert!(
        !c.find(Locator::Id("better"))
            .await
            .unwrap()
            .is_displayed()
            .await
            .unwrap()
    );
    assert!(
        text(&c, "#choice-help")
            .await
            .contains("The best so far is still best")
    );
    assert_eq!(
        js(&c, "return S.set.demonstrations.length;").await,
        json!(2)
    );
    let chosen_states = js(&c, "return S.set.demonstrations[1].states;").await;

    // A double click on "this one is best": one choice.
    js(
        &c,
        "const b = document.getElementById('c1-pick'); b.click(); b.click();",
    )
    .await;
    wait_until("the choice", async || {
        text(&c, "#status")
            .await
            .starts_with("recorded: new demonstration 2 of #1")
    })
    .await;
    tokio::time::sleep(Duration::from_millis(800)).await;
    assert_eq!(js(&c, "return S.view.step;").await, json!(3));
    assert_eq!(text(&c, "#n-judgments").await, "2");
    assert_eq!(js(&c, "return S.view.best.states;").await, chosen_states);
    ready_to_choose(&c).await;

    // A held key 0 (the best so far is still best): one press, then repeats. One choice.
    js(
        &c,
        "document.dispatchEvent(new KeyboardEvent('keydown', { key: '0' })); \
         for (let i = 0; i < 30; i++) document.dispatchEvent(new KeyboardEvent('keydown', { key: '0', repeat: true }));",
    )
    .await;
    wait_until("the second choice", async || {
        text(&c, "#status")
            .await
            .starts_with("recorded: the best so far is still best")
    })
    .await;
    tokio::time::sleep(Duration::from_millis(800)).await;
    let step = js(&c, "return S.view.step;").await.as_u64().unwrap();
    assert!(
        (4..=5).contains(&step),
        "one choice of at most two: step {step}"
    );
    assert_eq!(js(&c, "return S.view.best.states;").await, chosen_states);

    // Undo removes the whole choice.
    ready_to_choose(&c).await;
    js(
        &c,
        "document.dispatchEvent(new KeyboardEvent('keydown', { key: 'u' }));",
    )
    .await;
    wait_until("the undo", async || {
        text(&c, "#status")
            .await
            .starts_with("undone: the choice at #3")
    })
    .await;
    assert_eq!(js(&c, "return S.view.step;").await, json!(3));
    ready_to_choose(&c).await;
    assert_eq!(
        js(&c, "return document.getElementById('error').style.display;").await,
        json!("none")
    );
    js(
        &c,
        "window.scrollTo(0, 0); players.cbest.t = 1e9; players.c0.t = 1e9; players.c1.t = 1e9;",
    )
    .await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    std::fs::write(
        screenshot_path("teach-choice.png"),
        c.screenshot().await.unwrap(),
    )
    .unwrap();
    c.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_person_picks_the_best_of_three_candidates_of_a_pool_from_their_media() {
    let url = serve_speculating().await;
    let (_driver, webdriver) = start_driver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(&webdriver, profile.path()).await;
    c.goto(&url).await.unwrap();
    // Twelve candidates: paths of positions, and one without media (its features as bars).
    let media: Vec<Value> = (0..12)
        .map(|k| {
            let r = k as f64 / 12.0;
            json!(
                (0..20)
                    .map(|i| [i as f64 * r, (i as f64 * 0.3).sin() + r])
                    .collect::<Vec<_>>()
            )
        })
        .collect();
    let features: Vec<Value> = (0..12)
        .map(|k| json!([k as f64 / 12.0, 1.0 - k as f64 / 12.0, (k % 3) as f64 / 3.0]))
        .collect();
    let pool = json!({ "format": "ibps-pool/1", "features": features, "media": media });
    for (id, v) in [("particles", "300"), ("restarts", "5"), ("thin", "5")] {
        set(&c, id, v).await;
    }
    c.execute(
        "const env = document.getElementById('env'); env.value = 'pool'; env.dispatchEvent(new Event('change'));
         const dt = new DataTransfer();
         dt.items.add(new File([JSON.stringify(arguments[0])], 'pool.json', { type: 'application/json' }));
         document.getElementById('pool-file').files = dt.files;
         document.getElementById('choose-k').value = '3';",
        vec![pool],
    )
    .await
    .unwrap();
    click(&c, "start").await;
    ready_to_choose(&c).await;
    let shown = js(&c, "return S.set.candidates.map((c) => c.index);").await;
    assert_eq!(shown.as_array().unwrap().len(), 3, "{shown}");
    // Each new candidate is drawn from its path, as the best so far is.
    for which in ["cbest", "c0", "c1", "c2"] {
        assert_eq!(
            js(&c, &format!("return players['{which}'].pool.kind;")).await,
            json!("path"),
            "{which}"
        );
    }
    click(&c, "c2-pick").await;
    wait_until("the choice", async || {
        text(&c, "#status")
            .await
            .starts_with("recorded: new demonstration 3 of #1")
    })
    .await;
    assert_eq!(js(&c, "return S.view.step;").await, json!(4));
    assert_eq!(
        js(&c, "return S.view.best.candidate.index;").await,
        shown[2]
    );
    // "Can't tell" from the keyboard: every new candidate is recorded as can't tell.
    ready_to_choose(&c).await;
    let n = js(&c, "return S.set.candidates.length;")
        .await
        .as_u64()
        .unwrap();
    js(
        &c,
        "document.dispatchEvent(new KeyboardEvent('keydown', { key: 'c' }));",
    )
    .await;
    wait_until("the can't tell", async || {
        text(&c, "#status")
            .await
            .starts_with("recorded: can't tell")
    })
    .await;
    assert_eq!(text(&c, "#n-cant").await, n.to_string());
    c.close().await.unwrap();
}
