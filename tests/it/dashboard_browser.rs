//! The dashboard in a real browser: headless Chromium loads the page from the real server
//! (a listener on a free port), runs its modules and follows runs over SSE.
//!
//! Two ways of looking:
//! - `--dump-dom` with a virtual-time budget, for what the page shows after a deep link
//!   (`/?start=…`, `/?run=…&compare=…&t=…`): while a fetch is pending (the event stream
//!   included) Chromium's virtual time does not advance, so the DOM is dumped only after the
//!   stream has ended and the page has drawn its last event. No timing guesswork.
//! - The DevTools protocol (a websocket), for what only input can reach: a click on the
//!   chart, the keyboard, files chosen in file inputs (a multipart upload), buttons.
//!
//! Needs Chromium (`bash scripts/setup.sh` installs it); `CHROMIUM` overrides the path.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::process::Stdio;
use std::time::{Duration, Instant};

use crate::support::{TestServer, client, read, wait_ended};
use serde_json::{Value, json};

/// One Chromium page load, at most.
const LOAD_TIMEOUT: Duration = Duration::from_secs(30);
/// The whole test, at most.
const TEST_BUDGET: Duration = Duration::from_secs(60);

/// `CHROMIUM`, else `/usr/bin/chromium`, else `chromium` or `chromium-browser` on the PATH
/// (the names scripts/setup.sh accepts); `None` (the test is skipped, and says so) when
/// there is none, unless CI requires it.
fn chromium() -> Option<PathBuf> {
    if let Some(path) = std::env::var_os("CHROMIUM") {
        let path = PathBuf::from(path);
        assert!(path.exists(), "CHROMIUM={} does not exist", path.display());
        return Some(path);
    }
    crate::support::external_tool(
        "the dashboard in a browser",
        &["/usr/bin/chromium", "chromium", "chromium-browser"],
        "run `bash scripts/setup.sh`, which installs it, or set CHROMIUM to a Chromium binary",
    )
}

/// The Chromium of this test run (its presence was checked when the test began).
fn chromium_path() -> PathBuf {
    chromium().expect("Chromium was found when the test began")
}

/// Loads `url` in a fresh headless Chromium and returns the DOM once the page is done.
async fn dump_dom(url: &str) -> String {
    let profile = tempfile::tempdir().unwrap();
    let mut command = tokio::process::Command::new(chromium_path());
    command
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--window-size=1280,800",
            // Virtual time, ms: pauses while fetches are pending (see the module docs).
            "--virtual-time-budget=10000",
            "--dump-dom",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg(url)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .kill_on_drop(true);
    let output = tokio::time::timeout(LOAD_TIMEOUT, command.output())
        .await
        .unwrap_or_else(|_| panic!("Chromium did not finish loading {url} within {LOAD_TIMEOUT:?}"))
        .unwrap();
    let stdout = String::from_utf8(output.stdout).unwrap();
    assert!(
        output.status.success() && stdout.contains("</html>"),
        "Chromium failed on {url} ({}):\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    stdout
}

// ---------------------------------------------------------------- reading the DOM

fn decode(text: &str) -> String {
    text.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&nbsp;", " ")
        .replace("&#39;", "'")
        .replace("&amp;", "&")
}

/// The attributes of every `<name …>` opening tag.
fn tags(dom: &str, name: &str) -> Vec<BTreeMap<String, String>> {
    let open = format!("<{name}");
    let mut out = Vec::new();
    let mut rest = dom;
    while let Some(i) = rest.find(&open) {
        rest = &rest[i + open.len()..];
        if !rest.starts_with([' ', '>', '/']) {
            continue;
        }
        let mut attrs = BTreeMap::new();
        let mut s = rest.trim_start();
        while !s.starts_with('>') && !s.starts_with("/>") && !s.is_empty() {
            let key_end = s.find(['=', ' ', '>']).unwrap_or(s.len());
            let key = s[..key_end].to_owned();
            s = &s[key_end..];
            let mut value = String::new();
            if let Some(after) = s.strip_prefix("=\"") {
                let end = after.find('"').unwrap();
                value = decode(&after[..end]);
                s = &after[end + 1..];
            }
            attrs.insert(key, value);
            s = s.trim_start();
        }
        out.push(attrs);
    }
    out
}

/// The text of the markup from the first `open` to the next `close` after it.
fn text_between(dom: &str, open: &str, close: &str) -> String {
    let start = dom
        .find(open)
        .unwrap_or_else(|| panic!("no `{open}` in the page"));
    let end = dom[start..].find(close).map_or(dom.len(), |e| start + e);
    let mut text = String::new();
    let mut in_tag = false;
    for c in dom[start..end].chars() {
        match c {
            '<' => {
                in_tag = true;
                text.push(' ');
            }
            '>' => in_tag = false,
            _ if !in_tag => text.push(c),
            _ => {}
        }
    }
    decode(&text)
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

fn attr<'a>(t: &'a BTreeMap<String, String>, key: &str) -> Option<&'a str> {
    t.get(key).map(String::as_str)
}

/// What the page shows of the open run.
#[derive(Debug, PartialEq)]
struct Shown {
    state: String,
    run: String,
    status: String,
    /// Chart series: (series id, run key) to the path's `d`.
    series: BTreeMap<(String, String), String>,
    /// The replans list as text.
    replans: String,
    replan_stakeholders: Vec<String>,
    /// Road layers drawn.
    layers: BTreeSet<String>,
    errors: String,
}

fn shown(dom: &str) -> Shown {
    let main = tags(dom, "main")
        .into_iter()
        .next()
        .expect("the page has a <main>");
    let status = tags(dom, "p")
        .into_iter()
        .find(|t| attr(t, "id") == Some("run-status"))
        .and_then(|t| attr(&t, "data-status").map(str::to_owned))
        .unwrap_or_default();
    let mut series = BTreeMap::new();
    for t in tags(dom, "path") {
        if let (Some(id), Some(run)) = (attr(&t, "data-series"), attr(&t, "data-run")) {
            let previous = series.insert(
                (id.to_owned(), run.to_owned()),
                attr(&t, "d").unwrap_or("").to_owned(),
            );
            assert!(previous.is_none(), "series {id} of {run} drawn twice");
        }
    }
    let layers = ["path", "polygon", "line"]
        .iter()
        .flat_map(|n| tags(dom, n))
        .filter_map(|t| attr(&t, "data-layer").map(str::to_owned))
        .collect();
    Shown {
        state: attr(&main, "data-state").unwrap_or("").to_owned(),
        run: attr(&main, "data-run").unwrap_or("").to_owned(),
        status,
        series,
        replans: text_between(dom, "<ol id=\"replans\"", "</ol>"),
        replan_stakeholders: tags(dom, "li")
            .iter()
            .filter(|t| attr(t, "class") == Some("replan"))
            .filter_map(|t| attr(t, "data-stakeholder").map(str::to_owned))
            .collect(),
        layers,
        errors: text_between(dom, "<div id=\"errors\"", "<section class=\"run-head\""),
    }
}

/// The stakeholders with a score series (and a threshold series) for run `key`.
fn scored(s: &Shown, key: &str) -> Vec<String> {
    let names: Vec<String> = s
        .series
        .keys()
        .filter(|(id, run)| run == key && id.starts_with("score:"))
        .map(|(id, _)| id["score:".len()..].to_owned())
        .collect();
    for n in &names {
        assert!(
            s.series
                .contains_key(&(format!("threshold:{n}"), key.to_owned())),
            "{n} has a score but no threshold line"
        );
    }
    names
}

async fn get_json(http: &reqwest::Client, url: String) -> Value {
    http.get(url).send().await.unwrap().json().await.unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_runs_replays_compares_and_explains_in_a_browser() {
    let began = Instant::now();
    if chromium().is_none() {
        return;
    }
    let server = TestServer::start().await;
    let http = client();

    // 1. Start the paper's experiment, supervised, from a deep link, and watch it to the end.
    let live = shown(&dump_dom(&server.url("/?start=supervised&pace=max")).await);
    assert_eq!(
        live.state, "idle",
        "the stream was closed on `end`: {live:?}"
    );
    assert_eq!(live.status, "finished", "{live:?}");
    assert_eq!(live.errors, "", "no error shown");
    let id = live.run.clone();
    let run = get_json(&http, server.url(&format!("/v1/runs/{id}"))).await;
    assert_eq!(run["status"], "finished");
    assert_eq!(run["mode"], "supervised");

    // One score series (and threshold line) per stakeholder the run declares, each a line
    // through every step.
    let mut declared: Vec<String> = run["stakeholders"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap().to_owned())
        .collect();
    declared.sort();
    assert_eq!(declared, ["cyclist[c1]", "driver", "policymaker"]);
    assert_eq!(scored(&live, "main"), declared);
    let steps = run["steps"].as_u64().unwrap() as usize;
    for name in &declared {
        let d = &live.series[&(format!("score:{name}"), "main".to_owned())];
        assert_eq!(
            d.matches(['M', 'L']).count(),
            steps,
            "{name}: one point per step"
        );
    }
    for s in ["speed", "clearance"] {
        assert!(
            live.series.contains_key(&(s.to_owned(), "main".to_owned())),
            "{s}"
        );
    }

    // The replan: the driver at about 11.7 s (the paper: 11.5 s), with its sentence.
    let replan = get_json(&http, server.url(&format!("/v1/runs/{id}/replans/1"))).await;
    assert_eq!(replan["stakeholder"], "driver");
    let t_s = replan["t_s"].as_f64().unwrap();
    assert!((11.3..=12.1).contains(&t_s), "replan at {t_s} s");
    assert_eq!(live.replan_stakeholders, ["driver"]);
    let sentence = replan["sentence"].as_str().unwrap();
    assert!(
        sentence.starts_with(
            "Replanned at 11.7 s because the driver's time efficiency fell to 0.698 (threshold 0.70)"
        ),
        "{sentence}"
    );
    assert!(live.replans.contains(sentence), "{}", live.replans);
    assert!(
        live.replans
            .contains("Replan 1 at 11.7 s: the driver (driver)")
    );
    assert!(
        live.replans.contains("t_behind 11.800 s"),
        "{}",
        live.replans
    );

    // The road: centre line, goal, both bodies, the path followed, the initial and new plans.
    for layer in [
        "centre-line",
        "goal",
        "vru",
        "ego-main",
        "trace-main",
        "initial-path-main",
        "replan-path-main-1",
    ] {
        assert!(live.layers.contains(layer), "{layer} in {:?}", live.layers);
    }

    // 2. The finished run, opened by its link, replays from its stream: the same drawing.
    let replay = shown(&dump_dom(&server.url(&format!("/?run={id}"))).await);
    assert_eq!(replay, live, "the replay renders as the live run did");

    // 3. Overlaid with a baseline run, and asked "why not?" at 5 s.
    let baseline = http
        .post(server.url("/v1/runs"))
        .json(&json!({"scenario": "", "mode": "baseline", "pace": "max"}))
        .send()
        .await
        .unwrap();
    assert_eq!(baseline.status(), 201);
    let baseline: Value = baseline.json().await.unwrap();
    let base_id = baseline["id"].as_u64().unwrap();
    wait_ended(&http, &server.url(&format!("/v1/runs/{base_id}"))).await;
    let dom = dump_dom(&server.url(&format!("/?run={id}&compare={base_id}&t=5"))).await;
    let compared = shown(&dom);
    assert_eq!(compared.state, "idle");
    assert_eq!(scored(&compared, "compare"), declared);
    // The time axis now spans the longer baseline run; the open run keeps every point.
    let points = |s: &Shown, run: &str| {
        s.series[&("score:driver".to_owned(), run.to_owned())]
            .matches(['M', 'L'])
            .count()
    };
    assert_eq!(points(&compared, "main"), steps);
    let base_run = get_json(&http, server.url(&format!("/v1/runs/{base_id}"))).await;
    let base_steps = base_run["steps"].as_u64().unwrap() as usize;
    assert_eq!(points(&compared, "compare"), base_steps);
    assert!(base_steps > steps, "the baseline takes longer");
    for layer in ["trace-compare", "ego-compare"] {
        assert!(compared.layers.contains(layer), "{layer}");
    }
    let table = text_between(&dom, "<div id=\"comparison\"", "</table>");
    assert!(table.contains("The two runs side by side"), "{table}");
    assert!(
        table.contains(&format!("run {id} (supervised)"))
            && table.contains(&format!("run {base_id} (baseline)")),
        "{table}"
    );
    let why = text_between(&dom, "<div id=\"explain\"", "</section>");
    assert!(why.contains("No replan at 5.0 s"), "{why}");
    let rows: Vec<String> = tags(&dom, "tr")
        .iter()
        .filter_map(|t| attr(t, "data-stakeholder").map(str::to_owned))
        .collect();
    assert_eq!(
        rows,
        ["policymaker", "cyclist[c1]", "driver"],
        "every stakeholder's state"
    );

    // 4. Stakeholders are whatever the run declares: the paper's policymaker and a
    //    "passenger" with the driver's reasons.
    let passenger = read("stakeholders/driver.reasons").replace(
        "stakeholder driver \"the driver\"",
        "stakeholder passenger \"the passenger\"",
    );
    let custom = http
        .post(server.url("/v1/runs"))
        .json(&json!({
            "scenario": "",
            "pace": "max",
            "stakeholders": [
                {"name": "policymaker.reasons", "text": read("stakeholders/policymaker.reasons")},
                {"name": "passenger.reasons", "text": passenger},
            ],
        }))
        .send()
        .await
        .unwrap();
    assert_eq!(custom.status(), 201);
    let custom: Value = custom.json().await.unwrap();
    let custom_id = custom["id"].as_u64().unwrap();
    wait_ended(&http, &server.url(&format!("/v1/runs/{custom_id}"))).await;
    let own = shown(&dump_dom(&server.url(&format!("/?run={custom_id}"))).await);
    assert_eq!(own.status, "finished");
    assert_eq!(scored(&own, "main"), ["passenger", "policymaker"]);
    assert_eq!(own.replan_stakeholders, ["passenger"]);

    // 5. API errors are shown, readably: an unknown run, and a refused start.
    let missing = shown(&dump_dom(&server.url("/?run=999")).await);
    assert!(
        missing.errors.contains("No such resource (404)")
            && missing.errors.contains("no run has id 999"),
        "{}",
        missing.errors
    );
    let refused = shown(&dump_dom(&server.url("/?start=supervised&pace=0")).await);
    assert!(
        refused.errors.contains("The request is invalid (422)")
            && refused.errors.contains("pace : 0 is out of range")
            && refused.errors.contains("allowed: 0.01 ..= 1000"),
        "{}",
        refused.errors
    );

    server.stop().await;
    assert!(
        began.elapsed() < TEST_BUDGET,
        "the browser test took {:?}, over its {TEST_BUDGET:?} budget",
        began.elapsed()
    );
}

// ---------------------------------------------------------------- driving the page

/// A page in headless Chromium, driven over the DevTools protocol: real mouse clicks and
/// key presses, files set on file inputs, and JavaScript to read the page.
struct Browser {
    ws: tokio_tungstenite::WebSocketStream<
        tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>,
    >,
    next_id: u64,
    _chromium: tokio::process::Child,
    _profile: tempfile::TempDir,
}

impl Browser {
    async fn launch() -> Browser {
        use tokio::io::{AsyncBufReadExt, BufReader};
        let profile = tempfile::tempdir().unwrap();
        let mut chromium = tokio::process::Command::new(chromium_path())
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--window-size=1280,800",
                "--remote-debugging-port=0",
            ])
            .arg(format!("--user-data-dir={}", profile.path().display()))
            .arg("about:blank")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .kill_on_drop(true)
            .spawn()
            .unwrap();
        // Chromium names its DevTools endpoint on stderr; keep draining it afterwards so
        // that it never blocks on a full pipe.
        let mut lines = BufReader::new(chromium.stderr.take().unwrap()).lines();
        let browser_ws = tokio::time::timeout(LOAD_TIMEOUT, async {
            while let Some(line) = lines.next_line().await.unwrap() {
                if let Some(at) = line.find("ws://") {
                    return line[at..].trim().to_owned();
                }
            }
            panic!("Chromium exited without a DevTools endpoint");
        })
        .await
        .expect("Chromium starts its DevTools endpoint");
        tokio::spawn(async move { while let Ok(Some(_)) = lines.next_line().await {} });
        let host = browser_ws["ws://".len()..]
            .split('/')
            .next()
            .unwrap()
            .to_owned();
        let targets: Value = client()
            .get(format!("http://{host}/json/list"))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        let page = targets
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["type"] == "page")
            .expect("Chromium has a page");
        let url = page["webSocketDebuggerUrl"].as_str().unwrap();
        let (ws, _) = tokio_tungstenite::connect_async(url).await.unwrap();
        Browser {
            ws,
            next_id: 0,
            _chromium: chromium,
            _profile: profile,
        }
    }

    /// Calls a DevTools method and returns its result (events in between are skipped).
    async fn call(&mut self, method: &str, params: Value) -> Value {
        use futures::{SinkExt, StreamExt};
        use tokio_tungstenite::tungstenite::Message;
        self.next_id += 1;
        let id = self.next_id;
        let request = json!({"id": id, "method": method, "params": params});
        self.ws
            .send(Message::text(request.to_string()))
            .await
            .unwrap();
        let deadline = tokio::time::Instant::now() + LOAD_TIMEOUT;
        loop {
            let message = tokio::time::timeout_at(deadline, self.ws.next())
                .await
                .unwrap_or_else(|_| panic!("no answer to {method}"))
                .expect("the DevTools connection is open")
                .unwrap();
            let Message::Text(text) = message else {
                continue;
            };
            let answer: Value = serde_json::from_str(&text).unwrap();
            if answer["id"] == id {
                assert!(answer.get("error").is_none(), "{method}: {answer}");
                return answer["result"].clone();
            }
        }
    }

    /// Evaluates JavaScript in the page (awaiting a promise) and returns its value.
    async fn eval(&mut self, expression: &str) -> Value {
        let r = self
            .call(
                "Runtime.evaluate",
                json!({"expression": expression, "awaitPromise": true, "returnByValue": true}),
            )
            .await;
        assert!(
            r.get("exceptionDetails").is_none(),
            "{expression}: {}",
            r["exceptionDetails"]
        );
        r["result"]["value"].clone()
    }

    /// Waits until the JavaScript condition holds (at most 20 s).
    async fn wait_for(&mut self, condition: &str) {
        let deadline = Instant::now() + Duration::from_secs(20);
        while self.eval(&format!("!!({condition})")).await != json!(true) {
            assert!(
                Instant::now() < deadline,
                "timed out waiting for `{condition}`"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    async fn open(&mut self, url: &str) {
        self.call("Page.navigate", json!({"url": url})).await;
        self.wait_for("document.readyState === 'complete' && document.getElementById('main')")
            .await;
    }

    /// A real left click at the middle of the element (`fx` = 0.5), or at the fraction
    /// `fx` of its width.
    async fn click(&mut self, selector: &str, fx: f64) {
        let at = self
            .eval(&format!(
                "(() => {{ const e = document.querySelector({s}); e.scrollIntoView({{block: 'center'}});
                   const r = e.getBoundingClientRect(); return [r.left + r.width * {fx}, r.top + r.height / 2]; }})()",
                s = json!(selector)
            ))
            .await;
        let (x, y) = (at[0].as_f64().unwrap(), at[1].as_f64().unwrap());
        for kind in ["mousePressed", "mouseReleased"] {
            self.call(
                "Input.dispatchMouseEvent",
                json!({"type": kind, "x": x, "y": y, "button": "left", "clickCount": 1}),
            )
            .await;
        }
    }

    /// A key press (`key` as in KeyboardEvent.key, with its Windows key code).
    async fn press(&mut self, key: &str, code: u32) {
        for kind in ["rawKeyDown", "keyUp"] {
            self.call(
                "Input.dispatchKeyEvent",
                json!({"type": kind, "key": key, "code": key, "windowsVirtualKeyCode": code}),
            )
            .await;
        }
    }

    /// Chooses files in a file input, as the file dialog would.
    async fn choose_files(&mut self, selector: &str, files: &[PathBuf]) {
        let object = self
            .call(
                "Runtime.evaluate",
                json!({"expression": format!("document.querySelector({})", json!(selector))}),
            )
            .await;
        let object_id = object["result"]["objectId"].as_str().unwrap().to_owned();
        let files: Vec<String> = files.iter().map(|p| p.display().to_string()).collect();
        self.call(
            "DOM.setFileInputFiles",
            json!({"files": files, "objectId": object_id}),
        )
        .await;
    }

    /// With `DASHBOARD_SCREENSHOTS=<dir>`, saves the viewport as `<dir>/<name>.png`, to look
    /// at the layout by eye (nothing is asserted about it).
    async fn screenshot(&mut self, name: &str) {
        let Some(dir) = std::env::var_os("DASHBOARD_SCREENSHOTS") else {
            return;
        };
        self.eval("window.scrollTo(0, 0)").await;
        let shot = self
            .call("Page.captureScreenshot", json!({"format": "png"}))
            .await;
        let png = base64_decode(shot["data"].as_str().unwrap());
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(PathBuf::from(dir).join(format!("{name}.png")), png).unwrap();
    }

    async fn text(&mut self, selector: &str) -> String {
        let js = format!("document.querySelector({}).textContent", json!(selector));
        self.eval(&js).await.as_str().unwrap_or("").to_owned()
    }
}

/// Standard base64 (RFC 4648, with padding), as the DevTools protocol sends binary data.
fn base64_decode(text: &str) -> Vec<u8> {
    const ALPHABET: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = Vec::with_capacity(text.len() / 4 * 3);
    let (mut acc, mut bits) = (0u32, 0u32);
    for c in text.bytes().filter(|c| *c != b'=') {
        let v = ALPHABET.iter().position(|a| *a == c).expect("base64") as u32;
        acc = (acc << 6) | v;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    out
}

#[test]
fn base64_decodes_the_rfc_4648_examples() {
    for (encoded, plain) in [
        ("", ""),
        ("Zg==", "f"),
        ("Zm8=", "fo"),
        ("Zm9v", "foo"),
        ("Zm9vYmFy", "foobar"),
    ] {
        assert_eq!(base64_decode(encoded), plain.as_bytes(), "{encoded}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_answers_clicks_keys_and_chosen_files() {
    let began = Instant::now();
    if chromium().is_none() {
        return;
    }
    let server = TestServer::start().await;
    let mut page = Browser::launch().await;

    // A supervised run at 5x real time (about 3.7 s): drawn while it runs, then to its end.
    page.open(&server.url("/?start=supervised&pace=5")).await;
    page.wait_for(
        "document.getElementById('run-status').dataset.status === 'running' && \
         (document.querySelector('path[data-series=\"score:driver\"][data-run=main]')\
            ?.getAttribute('d').split('L').length ?? 0) > 20",
    )
    .await;
    assert_eq!(
        page.eval("document.getElementById('main').dataset.state")
            .await,
        "live"
    );
    page.wait_for("document.getElementById('main').dataset.state === 'idle'")
        .await;
    assert!(
        page.text("#run-status").await.starts_with("finished:"),
        "{}",
        page.text("#run-status").await
    );
    let first = page
        .eval("document.getElementById('main').dataset.run")
        .await;

    // A click in the middle of the score chart asks why (not) at that time.
    page.click("#score-chart svg", 0.5).await;
    page.wait_for("document.querySelector('#explain .explanation')")
        .await;
    let t_max: f64 = page
        .eval("Number(document.querySelector('#score-chart svg').getAttribute('aria-valuemax'))")
        .await
        .as_f64()
        .unwrap();
    let clicked: f64 = page
        .eval("Number(document.querySelector('#explain .explanation').dataset.t)")
        .await
        .as_f64()
        .unwrap();
    // The middle of the view box is 48 % of the way along the plot (its left margin is wider).
    assert!(
        (0.4 * t_max..=0.56 * t_max).contains(&clicked),
        "clicked at {clicked} s of {t_max} s"
    );
    let why = page.text("#explain").await;
    assert!(why.contains(&format!("at {clicked:.1} s")), "{why}");

    // The keyboard: the chart is a slider; three steps right, then Enter explains there.
    page.eval("document.querySelector('#score-chart svg').focus()")
        .await;
    for _ in 0..3 {
        page.press("ArrowRight", 39).await;
    }
    page.press("Enter", 13).await;
    let moved = format!("{:.1}", clicked + 0.3);
    page.wait_for(&format!(
        "document.querySelector('#explain .explanation')?.dataset.t === '{moved}'"
    ))
    .await;

    // The paper's files chosen in the browser, baseline: sent as a multipart form.
    let repo = crate::support::repo();
    page.click("input[name=mode][value=baseline]", 0.5).await;
    page.choose_files(
        "#scenario-file",
        &[repo.join("scenarios/cyclist_overtake.toml")],
    )
    .await;
    page.choose_files(
        "#stakeholder-files",
        &[
            repo.join("stakeholders/policymaker.reasons"),
            repo.join("stakeholders/cyclist.reasons"),
            repo.join("stakeholders/driver.reasons"),
        ],
    )
    .await;
    page.click("#start-button", 0.5).await;
    page.wait_for(&format!(
        "document.getElementById('main').dataset.run !== {first} && \
         document.getElementById('main').dataset.state === 'idle'"
    ))
    .await;
    let title = page.text("#run-title").await;
    assert!(
        title.contains("cyclist_overtake") && title.contains("baseline"),
        "{title}"
    );
    assert!(page.text("#run-meta").await.contains("(submitted files)"));
    assert_eq!(page.text("#errors").await, "");

    // The runs list: compare the baseline with the first run, by its button.
    page.click(
        &format!(
            "#runs-list li[data-run='{}'] button + button",
            first.as_str().unwrap()
        ),
        0.5,
    )
    .await;
    page.wait_for("document.querySelectorAll('path[data-run=compare][data-series^=\"score:\"]').length === 3 && document.querySelector('#comparison table')")
        .await;
    page.screenshot("compare").await;

    // A stakeholder file with an error: the problem is shown with its located diagnostic.
    let dir = tempfile::tempdir().unwrap();
    let broken = dir.path().join("driver.reasons");
    std::fs::write(
        &broken,
        "stakeholder driver \"the driver\" {\n    reason wait \"waiting\" = exp(-t_behnd)\n    score = product(wait)\n}\n",
    )
    .unwrap();
    page.choose_files("#stakeholder-files", &[broken]).await;
    page.click("#start-button", 0.5).await;
    page.wait_for("document.querySelector('#errors .diagnostic')")
        .await;
    page.screenshot("diagnostic").await;
    let shown = page.text("#errors").await;
    for needle in [
        "The stakeholder files have errors (422)",
        "driver.reasons:2:34",
        "unknown name `t_behnd`",
        "not a signal, nor a parameter",
    ] {
        assert!(shown.contains(needle), "`{needle}` in: {shown}");
    }
    assert!(
        page.eval("document.querySelector('#errors .diagnostic pre').textContent.includes('^')")
            .await
            == json!(true),
        "the caret rendering is shown"
    );

    // Pagination: with more runs than a page, "Older runs" fetches the next page.
    let http = client();
    for _ in 0..10 {
        let r = http
            .post(server.url("/v1/runs"))
            .json(&json!({"scenario": "[time]\nlimit_s = 0.5\n", "mode": "baseline"}))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 201);
    }
    page.click("#runs-refresh", 0.5).await;
    page.wait_for("document.querySelectorAll('#runs-list li').length === 10 && !document.getElementById('runs-more').hidden")
        .await;
    page.click("#runs-more", 0.5).await;
    page.wait_for("document.querySelectorAll('#runs-list li').length === 12")
        .await;

    drop(page);
    server.stop().await;
    assert!(
        began.elapsed() < TEST_BUDGET,
        "the browser test took {:?}, over its {TEST_BUDGET:?} budget",
        began.elapsed()
    );
}
