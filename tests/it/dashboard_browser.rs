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

/// A scenario of every default but the paper's single response (the paper's experiment).
const PAPER_POLICY: &str = "[supervision.decision]\npolicy = \"paper\"\n";

/// One browser test at a time: each starts its own Chromium, and two at once on a small
/// machine would slow each other down and blur the times they print.
static ONE_BROWSER: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// The machine's load average (1 min) and cores, printed beside a measured time: the tests
/// print times (BENCHMARKS.md records them) but never assert them, as the machine is shared.
fn load_and_cores() -> (f64, usize) {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let load: f64 = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|l| l.split(' ').next()?.parse().ok())
        .unwrap_or(0.0);
    (load, cores)
}

/// One Chromium page load, at most (a hang guard, not a measure).
const LOAD_TIMEOUT: Duration = Duration::from_secs(30);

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
    if chromium().is_none() {
        return;
    }
    let _one = ONE_BROWSER.lock().await;
    let began = Instant::now(); // Once this test has the browser.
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

    // The scene: centre line, goal, both bodies, the path followed, the plan in force, where
    // the car predicts the cyclist.
    for layer in [
        "centre-line",
        "goal",
        "vru",
        "ego-main",
        "trace-main",
        "plan-main",
        "predicted-c1",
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
    eprintln!("dashboard: the browser test took {:?}", began.elapsed());
}

// ---------------------------------------------------------------- driving the page

/// A page in headless Chromium, driven over the DevTools protocol: real mouse clicks and
/// key presses, files set on file inputs, and JavaScript to read the page.
struct Browser {
    ws: tokio_tungstenite::WebSocketStream<
        tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>,
    >,
    next_id: u64,
    /// Every URL the page requested since `Network.enable` (read as calls go by).
    requests: Vec<String>,
    /// Every error the page logged since `Runtime.enable` and `Log.enable` (a console
    /// error, an uncaught exception, a Content-Security-Policy violation).
    console: Vec<String>,
    chromium: tokio::process::Child,
    _profile: tempfile::TempDir,
}

impl Browser {
    async fn launch() -> Browser {
        use tokio::io::{AsyncBufReadExt, BufReader};
        let profile = tempfile::tempdir().unwrap();
        // The page may download many files, one per press of an export button: allowed, as
        // a user answers Chromium's "download multiple files?" once (a headless browser
        // cannot ask, and refuses from the eleventh on).
        std::fs::create_dir_all(profile.path().join("Default")).unwrap();
        std::fs::write(
            profile.path().join("Default/Preferences"),
            r#"{"profile":{"default_content_setting_values":{"automatic_downloads":1}}}"#,
        )
        .unwrap();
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
            requests: Vec::new(),
            console: Vec::new(),
            chromium,
            _profile: profile,
        }
    }

    /// The CPU time Chromium has used so far, ms: its browser process and every process
    /// under it (the renderer, the GPU and utility processes), user and system, from
    /// `/proc` (`None` off Linux). Unlike wall times it hardly depends on what else the
    /// machine runs, so the tests print it beside them.
    fn cpu_ms(&self) -> Option<f64> {
        let root = self.chromium.id()?;
        cpu_ms_of_tree(root)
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
            if answer["method"] == "Network.requestWillBeSent" {
                let url = answer["params"]["request"]["url"].as_str().unwrap_or("");
                self.requests.push(url.to_owned());
            }
            let params = &answer["params"];
            match answer["method"].as_str() {
                Some("Runtime.consoleAPICalled") if params["type"] == "error" => {
                    self.console.push(params["args"].to_string());
                }
                Some("Runtime.exceptionThrown") => {
                    self.console.push(params["exceptionDetails"].to_string());
                }
                Some("Log.entryAdded") if params["entry"]["level"] == "error" => {
                    self.console.push(params["entry"]["text"].to_string());
                }
                _ => {}
            }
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
        // A click lands on what is drawn there: say so when that is not the element.
        let hit = self
            .eval(&format!(
                "(() => {{ const e = document.querySelector({s}); const h = document.elementFromPoint({x}, {y});
                   return e.contains(h) ? '' : (h ? h.outerHTML.slice(0, 200) : 'nothing'); }})()",
                s = json!(selector)
            ))
            .await;
        if hit.as_str().is_some_and(|h| !h.is_empty()) {
            eprintln!("click on {selector} at ({x:.0}, {y:.0}) lands on {hit}");
        }
        for kind in ["mousePressed", "mouseReleased"] {
            self.call(
                "Input.dispatchMouseEvent",
                json!({"type": kind, "x": x, "y": y, "button": "left", "clickCount": 1}),
            )
            .await;
        }
    }

    /// The viewport point at the fraction (`fx`, `fy`) of the element's box, scrolled into
    /// view first.
    async fn point(&mut self, selector: &str, fx: f64, fy: f64) -> (f64, f64) {
        let at = self
            .eval(&format!(
                "(() => {{ const e = document.querySelector({s}); e.scrollIntoView({{block: 'center'}});
                   const r = e.getBoundingClientRect(); return [r.left + r.width * {fx}, r.top + r.height * {fy}]; }})()",
                s = json!(selector)
            ))
            .await;
        (at[0].as_f64().unwrap(), at[1].as_f64().unwrap())
    }

    /// A mouse event at a viewport point (`buttons`: 1 while the left button is down).
    async fn mouse(&mut self, kind: &str, (x, y): (f64, f64), buttons: u32) {
        let button = if buttons == 1 || kind != "mouseMoved" {
            "left"
        } else {
            "none"
        };
        self.call(
            "Input.dispatchMouseEvent",
            json!({"type": kind, "x": x, "y": y, "button": button, "buttons": buttons, "clickCount": 1}),
        )
        .await;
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

    /// The viewport as a PNG, as it is now (not scrolled).
    async fn capture(&mut self) -> Vec<u8> {
        let shot = self
            .call("Page.captureScreenshot", json!({"format": "png"}))
            .await;
        base64_decode(shot["data"].as_str().unwrap())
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
    if chromium().is_none() {
        return;
    }
    let _one = ONE_BROWSER.lock().await;
    let began = Instant::now(); // Once this test has the browser.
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
    // The short answer is beside the chart, in view, without taking the focus.
    page.wait_for(&format!(
        "document.querySelector('#answer-body .answer-card')?.dataset.t === '{clicked:.1}'"
    ))
    .await;
    let card = page
        .eval("(() => { const r = document.querySelector('#answer-body .answer-card').getBoundingClientRect(); return [r.top, r.bottom, innerHeight, document.activeElement.tagName]; })()")
        .await;
    assert!(
        card[0].as_f64().unwrap() >= 0.0
            && card[0].as_f64().unwrap() < card[2].as_f64().unwrap() - 30.0,
        "the answer is in view: {card}"
    );
    assert_ne!(card[3], "BUTTON", "{card}");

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
    // "Check the files" compiles them without running anything.
    page.click("#check-button", 0.5).await;
    page.wait_for(
        "document.querySelectorAll('#check-report .check-ok li[data-stakeholder]').length === 3",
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
    page.wait_for("document.querySelector('#start-errors .diagnostic')")
        .await;
    page.screenshot("diagnostic").await;
    let shown = page.text("#start-errors").await;
    for needle in [
        "The stakeholder files have errors (422)",
        "driver.reasons:2:34",
        "unknown name `t_behnd`",
        "not a signal, nor a parameter",
    ] {
        assert!(shown.contains(needle), "`{needle}` in: {shown}");
    }
    assert!(
        page.eval(
            "document.querySelector('#start-errors .diagnostic pre').textContent.includes('^')"
        )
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
    eprintln!("dashboard: the browser test took {:?}", began.elapsed());
}

// ---------------------------------------------------------------- issue 13's controls

/// In the page: every visible line and label against what it is drawn on, by WCAG's
/// contrast ratio, from computed styles. Lines (chart series, road layers, legend swatches)
/// need 3:1, text 4.5:1. Returns the failures and how many of each were measured (so that
/// a page that draws nothing cannot pass).
const CONTRAST_JS: &str = r##"(() => {
  const parse = (c) => {
    const m = /rgba?\(([^)]+)\)/.exec(c || "");
    if (!m) return null;
    const p = m[1].split(/[\s,\/]+/).filter(Boolean).map(Number);
    return { r: p[0], g: p[1], b: p[2], a: p.length > 3 ? p[3] : 1 };
  };
  const lum = (c) => {
    const f = (v) => ((v /= 255) <= 0.03928 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4);
    return 0.2126 * f(c.r) + 0.7152 * f(c.g) + 0.0722 * f(c.b);
  };
  const ratio = (a, b) => {
    const [x, y] = [lum(a), lum(b)];
    return (Math.max(x, y) + 0.05) / (Math.min(x, y) + 0.05);
  };
  const over = (fg, bg) => ({ r: fg.r * fg.a + bg.r * (1 - fg.a), g: fg.g * fg.a + bg.g * (1 - fg.a), b: fg.b * fg.a + bg.b * (1 - fg.a), a: 1 });
  const WHITE = { r: 255, g: 255, b: 255, a: 1 };
  // An HTML element's backdrop: its own and its ancestors' backgrounds, composed.
  const backdrop = (el) => {
    const layers = [];
    for (let e = el; e && e.nodeType === 1; e = e.parentElement) {
      const c = parse(getComputedStyle(e).backgroundColor);
      if (c && c.a > 0) { layers.push(c); if (c.a >= 1) break; }
    }
    return layers.reverse().reduce((bg, c) => over(c, bg), WHITE);
  };
  const visible = (el) => {
    const r = el.getBoundingClientRect();
    return el.getClientRects().length > 0 && r.width > 1 && r.height > 1 && getComputedStyle(el).visibility === "visible";
  };
  // What an SVG drawing's marks sit on: the chart's background, or any of the road's grounds.
  const grounds = (svg) => {
    const g = [...svg.querySelectorAll(".chart-bg, .road-bg, [data-ground], .span")].map((e) => parse(getComputedStyle(e).fill)).filter(Boolean);
    return g.length ? g : [backdrop(svg.parentElement)];
  };
  const failures = [];
  let lines = 0, texts = 0;
  const check = (el, colour, bgs, need, what) => {
    const fg = parse(colour);
    if (!fg || fg.a === 0) return false;
    const worst = Math.min(...bgs.map((bg) => ratio(over(fg, bg), bg)));
    if (worst < need) failures.push(`${what} ${el.tagName.toLowerCase()}.${el.getAttribute("class") || ""}${el.dataset.layer ? "[" + el.dataset.layer + "]" : ""}${el.dataset.series ? "[" + el.dataset.series + "]" : ""} "${(el.textContent || "").trim().slice(0, 30)}": ${worst.toFixed(2)} < ${need}`);
    return true;
  };
  for (const svg of document.querySelectorAll("svg.chart, svg.road")) {
    if (!visible(svg)) continue;
    const bgs = grounds(svg);
    for (const el of svg.querySelectorAll("path.line, .marker, .cursor, .trace, .trace-done, .planned, .trail, .agent, .ego, .time-mark, .replan-mark, .goal, .centre-line, .scale-bar, .candidate")) {
      if (!visible(el)) continue;
      const cs = getComputedStyle(el);
      // A mark stands out by its outline or by its fill, whichever is stronger.
      const paints = [cs.stroke, cs.fill].filter((p) => p && p !== "none");
      const best = paints.map((p) => { const c = parse(p); return c ? Math.min(...bgs.map((bg) => ratio(over(c, bg), bg))) : 0; });
      const i = best.indexOf(Math.max(...best));
      if (i >= 0 && check(el, paints[i], bgs, 3, "line")) lines++;
    }
    for (const el of svg.querySelectorAll("text")) {
      if (!visible(el) || !el.textContent.trim()) continue;
      const cs = getComputedStyle(el);
      // A white halo drawn under the letters (paint-order: stroke) puts them on white.
      const halo = cs.paintOrder.startsWith("stroke") && parse(cs.stroke) && lum(parse(cs.stroke)) > 0.95 && parseFloat(cs.strokeWidth) >= 2;
      if (check(el, cs.fill, halo ? [WHITE] : bgs, 4.5, "svg text")) texts++;
    }
  }
  for (const el of document.querySelectorAll("svg.swatch line")) {
    if (visible(el.ownerSVGElement) && check(el, getComputedStyle(el).stroke, [backdrop(el.ownerSVGElement.parentElement)], 3, "swatch")) lines++;
  }
  for (const el of document.body.querySelectorAll("*")) {
    if (el.closest("svg") || !visible(el) || el.closest(":disabled, .visually-hidden")) continue;
    if (![...el.childNodes].some((n) => n.nodeType === 3 && n.textContent.trim())) continue;
    if (check(el, getComputedStyle(el).color, [backdrop(el)], 4.5, "text")) texts++;
  }
  return { failures, lines, texts };
})()"##;

/// In the page: visible text smaller than 11 px as drawn (an SVG's text scales with its
/// box), how wide the page is, and where the run and the runs column start.
const LAYOUT_JS: &str = r##"(() => {
  const small = [];
  let texts = 0;
  for (const el of document.body.querySelectorAll("*")) {
    if (!(el.getClientRects().length > 0) || el.closest(".visually-hidden")) continue;
    if (![...el.childNodes].some((n) => n.nodeType === 3 && n.textContent.trim())) continue;
    let px = parseFloat(getComputedStyle(el).fontSize);
    const svg = el.closest("svg");
    if (svg) {
      const vb = svg.viewBox.baseVal;
      if (vb && vb.width > 0) px *= svg.getBoundingClientRect().width / vb.width;
    }
    texts++;
    if (px < 11 - 0.05) small.push(`${el.tagName.toLowerCase()}.${el.getAttribute("class") || ""} "${el.textContent.trim().slice(0, 30)}": ${px.toFixed(1)} px`);
  }
  const top = (sel) => document.querySelector(sel).getBoundingClientRect().top + scrollY;
  return { small, texts, scrollWidth: document.documentElement.scrollWidth, runTitle: top("#run-title"), scoreChart: top("#score-chart"), runs: top("aside.side") };
})()"##;

/// In the page: a PNG (base64) decoded by the browser's image decoder, its size, how many
/// pixels are not white and how many are near `rgb` (the colour of a line it must show).
const PNG_JS: &str = r##"(async (b64, rgb) => {
  const img = new Image();
  img.src = "data:image/png;base64," + b64;
  await img.decode();
  const c = document.createElement("canvas");
  c.width = img.naturalWidth;
  c.height = img.naturalHeight;
  const g = c.getContext("2d");
  g.drawImage(img, 0, 0);
  const d = g.getImageData(0, 0, c.width, c.height).data;
  let ink = 0, near = 0;
  for (let i = 0; i < d.length; i += 4) {
    if (d[i] < 235 || d[i + 1] < 235 || d[i + 2] < 235) ink++;
    if (Math.abs(d[i] - rgb[0]) + Math.abs(d[i + 1] - rgb[1]) + Math.abs(d[i + 2] - rgb[2]) < 40) near++;
  }
  return { width: c.width, height: c.height, ink, near };
})"##;

/// Waits for a downloaded file `name` in `dir` (Chromium writes `<name>.crdownload` first).
async fn downloaded(dir: &std::path::Path, name: &str) -> Vec<u8> {
    let path = dir.join(name);
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Ok(bytes) = std::fs::read(&path)
            && !bytes.is_empty()
        {
            return bytes;
        }
        assert!(
            Instant::now() < deadline,
            "no download {name}; in the folder: {:?}",
            std::fs::read_dir(dir)
                .unwrap()
                .map(|e| e.unwrap().file_name())
                .collect::<Vec<_>>()
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

fn hex_rgb(hex: &str) -> [u8; 3] {
    let v = u32::from_str_radix(hex.trim_start_matches('#'), 16).expect("a #rrggbb colour");
    [(v >> 16) as u8, (v >> 8) as u8, v as u8]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_plays_back_exports_shares_and_reads_well() {
    if chromium().is_none() {
        return;
    }
    let _one = ONE_BROWSER.lock().await;
    let began = Instant::now(); // Once this test has the browser.
    let server = TestServer::start().await;
    let http = client();
    let start = |mode: &'static str, pace: Value| {
        let http = http.clone();
        let url = server.url("/v1/runs");
        async move {
            let r = http
                .post(url)
                // The paper's response, whose holds (`held:disarmed`) the checks below read.
                .json(&json!({"scenario": PAPER_POLICY, "mode": mode, "pace": pace}))
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), 201);
            r.json::<Value>().await.unwrap()["id"].as_u64().unwrap()
        }
    };
    let id = start("supervised", json!("max")).await;
    let base_id = start("baseline", json!("max")).await;
    for run in [id, base_id] {
        wait_ended(&http, &server.url(&format!("/v1/runs/{run}"))).await;
    }
    let mut page = Browser::launch().await;
    let idle = "document.getElementById('main').dataset.state === 'idle'";

    // 1. The page loads, draws the run and asks nothing of any other host. Its load time
    //    is printed, not asserted (the machine is shared; BENCHMARKS.md records it on a quiet
    //    one): the first load also starts Chromium's renderer, so the median of the three
    //    loads after it is the page's own time.
    page.call("Network.enable", json!({})).await;
    let loads = time_page_loads(&mut page, &server.url(&format!("/?run={id}")), 4).await;
    report_page_loads(
        &format!(
            "run {id} (the paper's policy, {} steps)",
            steps_of(&http, &server, id).await
        ),
        &loads,
    );
    page.eval("1").await; // Reads the network events that came in meanwhile.
    let origin = server.url("/");
    assert!(
        page.requests.len() >= 8,
        "the page, its modules and the API: {:?}",
        page.requests
    );
    let elsewhere: Vec<&String> = page
        .requests
        .iter()
        .filter(|u| !u.starts_with(&origin) && !u.starts_with("data:") && !u.starts_with("blob:"))
        .collect();
    assert!(
        elsewhere.is_empty(),
        "requests to other hosts: {elsewhere:?}"
    );

    // 2. The legend isolates a stakeholder, and shows every one again.
    let scored_now = "[...document.querySelectorAll('#score-chart path[data-run=main][data-series^=\"score:\"]')].map(p => p.dataset.series).sort().join()";
    assert_eq!(
        page.eval(scored_now).await,
        "score:cyclist[c1],score:driver,score:policymaker"
    );
    page.click("#score-legend li[data-stakeholder=driver] button.only", 0.5)
        .await;
    page.wait_for(&format!("{scored_now} === 'score:driver'"))
        .await;
    assert_eq!(
        page.eval("[...document.querySelectorAll('#score-chart path[data-run=main]')].map(p => p.dataset.series).sort().join()")
            .await,
        "score:driver,threshold:driver",
        "the driver alone, with its threshold"
    );
    page.click("#score-legend li[data-stakeholder=driver] button.only", 0.5)
        .await;
    page.wait_for(&format!("{scored_now}.split(',').length === 3"))
        .await;
    page.click(
        "#score-legend li[data-stakeholder=policymaker] button.toggle",
        0.5,
    )
    .await;
    page.wait_for(&format!(
        "{scored_now} === 'score:cyclist[c1],score:driver'"
    ))
    .await;
    page.click(
        "#score-legend li[data-stakeholder=policymaker] button.toggle",
        0.5,
    )
    .await;
    page.wait_for(&format!("{scored_now}.split(',').length === 3"))
        .await;

    // 3. Hovering shows every score at the pointer: the values the steps API gives there.
    let at = page.point("#score-chart svg", 0.62, 0.5).await;
    page.mouse("mouseMoved", at, 0).await;
    page.wait_for("!document.querySelector('#score-chart .readout').hidden")
        .await;
    let readout = page
        .eval(
            "(() => { const r = document.querySelector('#score-chart .readout');
               return [r.dataset.t, ...[...r.querySelectorAll('.readout-row[data-run=main]')].map(x => [x.dataset.series, x.querySelector('.readout-value').textContent])]; })()",
        )
        .await;
    let hover_t: f64 = readout[0].as_str().unwrap().parse().unwrap();
    let rows = &readout.as_array().unwrap()[1..];
    assert_eq!(rows.len(), 3, "one row per stakeholder: {readout}");
    let api_steps = get_json(
        &http,
        server.url(&format!(
            "/v1/runs/{id}/steps?format=json&from_s={}&to_s={}",
            hover_t - 0.04,
            hover_t + 0.04
        )),
    )
    .await;
    let step = &api_steps["steps"][0];
    assert!((step["t_s"].as_f64().unwrap() - hover_t).abs() < 0.05);
    for row in rows {
        let name = row[0].as_str().unwrap().trim_start_matches("score:");
        let want = step["stakeholders"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["name"] == name)
            .unwrap()["score"]
            .as_f64()
            .unwrap();
        assert_eq!(row[1], format!("{want:.3}"), "{name} at {hover_t} s");
    }
    page.mouse("mouseMoved", (2.0, 2.0), 0).await;

    // 4. Where the supervisor held back is shaded, and its why-not is a click away.
    let held = page
        .eval("[...document.querySelectorAll('#score-chart rect[data-span]')].map(r => r.dataset.span)")
        .await;
    assert!(
        held.as_array().is_some_and(
            |a| !a.is_empty() && a.iter().all(|k| k.as_str().unwrap().starts_with("held:"))
        ),
        "{held}"
    );
    page.click("#held li button", 0.5).await;
    page.wait_for("document.querySelector('#answer-body .answer-card')")
        .await;
    let answer = page.text("#answer-body").await;
    assert!(answer.contains("held back"), "{answer}");

    // 5. Playback at 5x moves the road; pausing stops it.
    // The car's box on the screen, and the scene's centre (which moves while following); the
    // playback clock's reading of the last frame (the time shown, the wall time, ms).
    let ego = "(() => { const e = document.querySelector('[data-layer=ego-main]'); return [Number(e.dataset.t), e.getAttribute('points') + ' @ ' + e.ownerSVGElement.dataset.centre, document.getElementById('playback').dataset.clock || '']; })()";
    page.eval("(() => { const s = document.getElementById('speed'); s.value = '5'; s.dispatchEvent(new Event('change')); })()")
        .await;
    // From 2 s (a finished run opens at its end).
    page.eval("(() => { const s = document.getElementById('scrub'); s.value = '2'; s.dispatchEvent(new Event('input')); })()")
        .await;
    page.click("#play", 0.5).await;
    page.wait_for("document.getElementById('play').textContent === 'Pause'")
        .await;
    let a = page.eval(ego).await;
    // Some frames later (however long the machine takes to draw them).
    page.wait_for(&format!(
        "(document.getElementById('playback').dataset.clock || '') !== {} && Number(document.querySelector('[data-layer=ego-main]').dataset.t) > {} + 0.25",
        a[2], a[0]
    ))
    .await;
    let b = page.eval(ego).await;
    page.click("#play", 0.5).await; // Pause.
    // The clock plays 5 s of the run per second of wall time between any two frames.
    let rate = clock_rate(&a[2], &b[2]);
    assert!(
        (rate - 5.0).abs() < 1e-6,
        "5x plays {rate} s per second ({a} .. {b})"
    );
    assert_ne!(a[1], b[1], "the car moved on the road");
    let paused = page.eval(ego).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(page.eval(ego).await[0], paused[0], "paused");
    assert_eq!(page.text("#play").await, "Play");

    // 6. Dragging the handle to three quarters shows that time.
    let t_end: f64 = page
        .eval("Number(document.getElementById('scrub').max)")
        .await
        .as_f64()
        .unwrap();
    let scrub = "Number(document.getElementById('scrub').value)";
    let from = page.eval(scrub).await.as_f64().unwrap() / t_end;
    // The thumb's centre runs from half a thumb in to half a thumb from the end (16 px).
    let (x0, y) = page.point("#scrub", 0.0, 0.5).await;
    let width = page
        .eval("document.getElementById('scrub').getBoundingClientRect().width")
        .await
        .as_f64()
        .unwrap();
    let x_at = |f: f64| x0 + 8.0 + f * (width - 16.0);
    page.mouse("mousePressed", (x_at(from), y), 1).await;
    for i in 1..=5 {
        let f = from + (0.75 - from) * i as f64 / 5.0;
        page.mouse("mouseMoved", (x_at(f), y), 1).await;
    }
    page.mouse("mouseReleased", (x_at(0.75), y), 1).await;
    let dragged = page.eval(scrub).await.as_f64().unwrap();
    assert!(
        (dragged / t_end - 0.75).abs() < 0.05,
        "dragged to {dragged} s of {t_end} s"
    );
    page.wait_for(&format!(
        "document.querySelector('[data-layer=ego-main]').dataset.t === '{dragged:.1}' && \
         new URLSearchParams(location.search).get('t') === '{dragged:.1}'"
    ))
    .await;
    // The page's step keys (outside a field): full stop forward, comma back.
    page.eval("document.activeElement.blur()").await;
    for _ in 0..2 {
        page.press(".", 190).await;
    }
    page.press(",", 188).await;
    let stepped = page.eval(scrub).await.as_f64().unwrap();
    assert!(
        (stepped - dragged - 0.1).abs() < 1e-6,
        "{dragged} s, then {stepped} s"
    );
    let dragged = stepped;

    // 7. PNG and SVG of the score chart, decoded and checked.
    let downloads = tempfile::tempdir().unwrap();
    page.call(
        "Page.setDownloadBehavior",
        json!({"behavior": "allow", "downloadPath": downloads.path().display().to_string()}),
    )
    .await;
    let name = format!("run-{id}-scores-t{dragged:.1}");
    page.click("#score-exports button[data-export=svg]", 0.5)
        .await;
    let svg_text = String::from_utf8(downloaded(downloads.path(), &format!("{name}.svg")).await)
        .expect("the SVG is UTF-8");
    assert!(svg_text.starts_with("<?xml"), "{}", &svg_text[..80]);
    let parsed = page
        .eval(&format!(
            "(() => {{ const d = new DOMParser().parseFromString({}, 'image/svg+xml');
               const r = d.documentElement;
               return [r.namespaceURI, r.getAttribute('width'), r.getAttribute('height'), d.getElementsByTagName('parsererror').length,
                       [...d.querySelectorAll('path[data-series^=\"score:\"]')].map(p => [p.dataset.series, /^#|^rgb/.test(p.getAttribute('stroke') || ''), p.getAttribute('d').length > 100])]; }})()",
            json!(svg_text)
        ))
        .await;
    assert_eq!(parsed[0], "http://www.w3.org/2000/svg", "{parsed}");
    assert_eq!(parsed[3], 0, "the SVG parses: {parsed}");
    assert_eq!(
        parsed[4].as_array().unwrap().len(),
        3,
        "three score lines: {parsed}"
    );
    assert!(
        parsed[4]
            .as_array()
            .unwrap()
            .iter()
            .all(|p| p[1] == true && p[2] == true),
        "each line drawn, its style inlined: {parsed}"
    );
    let (svg_w, svg_h): (u32, u32) = (
        parsed[1].as_str().unwrap().parse().unwrap(),
        parsed[2].as_str().unwrap().parse().unwrap(),
    );
    page.click("#score-exports button[data-export=png]", 0.5)
        .await;
    let png = downloaded(downloads.path(), &format!("{name}.png")).await;
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "a PNG signature");
    assert_eq!(&png[12..16], b"IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    assert_eq!(
        (be(&png[16..20]), be(&png[20..24])),
        (svg_w * 2, svg_h * 2),
        "twice the chart's size"
    );
    let driver = page
        .eval("document.querySelector('path[data-series=\"score:driver\"][data-run=main]').getAttribute('stroke')")
        .await;
    let decoded = page
        .eval(&format!(
            "({PNG_JS})({}, {})",
            json!(base64_encode(&png)),
            json!(hex_rgb(driver.as_str().unwrap()))
        ))
        .await;
    assert_eq!(decoded["width"], svg_w * 2, "{decoded}");
    let pixels = (svg_w * svg_h * 4) as f64;
    let ink = decoded["ink"].as_f64().unwrap();
    assert!(
        ink > pixels * 0.01 && ink < pixels * 0.5,
        "drawn, on white: {decoded}"
    );
    assert!(
        decoded["near"].as_f64().unwrap() > 200.0,
        "the driver's line is in the image: {decoded}"
    );

    // 8. Compared with the baseline, at a chosen time: the address restores all three.
    page.click(
        &format!("#runs-list li[data-run='{base_id}'] button + button"),
        0.5,
    )
    .await;
    page.wait_for(&format!(
        "document.querySelectorAll('path[data-run=compare]').length > 3 && {idle}"
    ))
    .await;
    page.eval("(() => { const f = document.getElementById('explain-t'); f.value = '12.3'; })()")
        .await;
    page.click("#explain-form button[type=submit]", 0.5).await;
    page.wait_for("document.querySelector('#explain .explanation')?.dataset.t === '12.3'")
        .await;
    let shared = page.eval("location.href").await;
    let shared = shared.as_str().unwrap().to_owned();
    assert!(
        shared.contains(&format!("/?run={id}&compare={base_id}&t=12.3")),
        "{shared}"
    );
    page.screenshot("playback-compare").await;

    // Zoom: the window halves around the time shown, and comes back whole.
    let window = "document.querySelector('#score-chart svg').dataset.window.split(' ').map(Number)";
    page.click("#zoom-in", 0.5).await;
    let zoomed = page.eval(window).await;
    let span = zoomed[1].as_f64().unwrap() - zoomed[0].as_f64().unwrap();
    let whole = page
        .eval("Number(document.querySelector('#score-chart svg').getAttribute('aria-valuemax'))")
        .await
        .as_f64()
        .unwrap();
    assert!((span - whole / 2.0).abs() < 0.1, "{zoomed} of {whole} s");
    page.click("#zoom-all", 0.5).await;
    page.wait_for("document.querySelector('#score-chart svg').dataset.window.startsWith('0.00 ')")
        .await;
    // A drag across a chart zooms every chart to the dragged span.
    let (a, b) = (
        page.point("#speed-chart svg", 0.3, 0.5).await,
        page.point("#speed-chart svg", 0.6, 0.5).await,
    );
    page.mouse("mousePressed", a, 1).await;
    for i in 1..=4 {
        let x = a.0 + (b.0 - a.0) * i as f64 / 4.0;
        page.mouse("mouseMoved", (x, a.1), 1).await;
    }
    page.mouse("mouseReleased", b, 1).await;
    let dragged_window = page.eval(window).await;
    let span = dragged_window[1].as_f64().unwrap() - dragged_window[0].as_f64().unwrap();
    assert!(
        span > 0.2 * whole && span < 0.4 * whole,
        "{dragged_window} of {whole} s"
    );
    assert_eq!(
        page.eval("document.querySelector('#speed-chart svg').dataset.window")
            .await,
        page.eval("document.querySelector('#score-chart svg').dataset.window")
            .await,
        "one window for every chart"
    );
    page.click("#zoom-all", 0.5).await;
    page.wait_for("document.querySelector('#score-chart svg').dataset.window.startsWith('0.00 ')")
        .await;

    // One panel per stakeholder, as in the paper, each with its threshold labelled.
    page.click("input[name=score-layout][value=panels]", 0.5)
        .await;
    page.wait_for("document.querySelectorAll('#score-panels .panel').length === 3")
        .await;
    let panels = page
        .eval("[...document.querySelectorAll('#score-panels .panel')].map(p => [p.dataset.stakeholder, p.querySelectorAll('path[data-series^=\"score:\"]').length, p.querySelector('.level-label').textContent])")
        .await;
    assert_eq!(
        panels,
        json!([
            ["policymaker", 2, "policymaker's threshold 0.70"],
            ["cyclist[c1]", 2, "cyclist[c1]'s threshold 0.70"],
            ["driver", 2, "driver's threshold 0.70"]
        ]),
        "the open and the compared run in each"
    );
    assert!(
        page.eval("location.search")
            .await
            .as_str()
            .unwrap()
            .contains("layout=panels")
    );
    page.click("input[name=score-layout][value=overlay]", 0.5)
        .await;
    page.wait_for("document.querySelectorAll('#score-panels .panel').length === 0 && document.querySelector('#score-chart path')")
        .await;

    // 9. Contrast, with the comparison, the shading and the cursor drawn.
    let contrast = page.eval(CONTRAST_JS).await;
    assert!(
        contrast["lines"].as_u64().unwrap() >= 20 && contrast["texts"].as_u64().unwrap() >= 50,
        "{contrast}"
    );
    assert_eq!(contrast["failures"], json!([]), "{contrast}");

    // A fresh page at the shared address (the marker tells the old document from the new).
    page.eval("window.oldPage = true").await;
    page.open(&shared).await;
    page.wait_for(&format!(
        "!window.oldPage && {idle} && document.getElementById('main').dataset.run === '{id}' && \
         document.querySelectorAll('path[data-run=compare][data-series^=\"score:\"]').length === 3 && \
         document.getElementById('scrub').value === '12.3' && \
         document.querySelector('[data-layer=ego-main]').dataset.t === '12.3' && \
         document.querySelector('#explain .explanation')?.dataset.t === '12.3'"
    ))
    .await;

    // 10. At 800 px: the run first, no text under 11 px, nothing wider than the window.
    page.call(
        "Emulation.setDeviceMetricsOverride",
        json!({"width": 800, "height": 900, "deviceScaleFactor": 1, "mobile": false}),
    )
    .await;
    // Until every drawing is redrawn at its new box width (CSS alone would only scale it
    // down, text included): what the page does on a resize.
    page.wait_for(
        "document.querySelector('#score-chart svg').getBoundingClientRect().width < 760 && \
         [...document.querySelectorAll('svg.chart, svg.road')].every(s => !(s.viewBox.baseVal.width > 0) || \
            Math.abs(s.getBoundingClientRect().width - s.viewBox.baseVal.width) < 1)",
    )
    .await;
    page.screenshot("800px").await;
    let layout = page.eval(LAYOUT_JS).await;
    assert!(layout["texts"].as_u64().unwrap() >= 50, "{layout}");
    assert_eq!(layout["small"], json!([]), "{layout}");
    assert!(layout["scrollWidth"].as_f64().unwrap() <= 800.0, "{layout}");
    assert!(
        layout["runTitle"].as_f64().unwrap() < 150.0
            && layout["scoreChart"].as_f64().unwrap() < layout["runs"].as_f64().unwrap(),
        "the run view first: {layout}"
    );
    page.call("Emulation.clearDeviceMetricsOverride", json!({}))
        .await;

    // 11. Every agent of a busier world drawn on the road with its kind and id, and its trail.
    let crowd = "[scenario]\nname = \"crowd\"\n[time]\nlimit_s = 3.0\n[road]\nlength_m = 300.0\n\
        [[agents]]\nid = \"c1\"\nkind = \"cyclist\"\nx_m = 2.0\ny_m = -12.3\nheading_deg = 90.0\nspeed_kmh = 5.0\n\
        [[agents]]\nid = \"car1\"\nkind = \"car\"\nx_m = -2.0\ny_m = 60.0\nheading_deg = -90.0\nspeed_kmh = 30.0\n\
        [[agents]]\nid = \"p1\"\nkind = \"pedestrian\"\nx_m = 5.0\ny_m = 10.0\nheading_deg = 180.0\nspeed_kmh = 4.0\n\
        [[agents]]\nid = \"box\"\nkind = \"obstacle\"\nx_m = -2.0\ny_m = 30.0\nheading_deg = 90.0\nmotion = \"static\"\n";
    let r = http
        .post(server.url("/v1/runs"))
        .json(&json!({"scenario": crowd, "mode": "supervised", "pace": "max"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201, "{}", r.text().await.unwrap());
    let crowd_id = r.json::<Value>().await.unwrap()["id"].as_u64().unwrap();
    page.open(&server.url(&format!("/?run={crowd_id}"))).await;
    page.wait_for(idle).await;
    // Every agent drawn, its trail if it moved, and labelled when it is in view (zoomed out
    // from the default, which follows the car on a long road).
    for _ in 0..3 {
        page.click("#scene-zoom-out", 0.5).await;
    }
    let drawn = page
        .eval(
            "(() => { const svg = document.querySelector('#road svg.road'); const w = svg.viewBox.baseVal;
               return [...svg.querySelectorAll('polygon[data-agent]')].map(p => { const id = p.dataset.agent;
                 const pts = p.getAttribute('points').split(' ').map(q => q.split(',').map(Number));
                 const cx = pts.reduce((a, q) => a + q[0], 0) / pts.length, cy = pts.reduce((a, q) => a + q[1], 0) / pts.length;
                 const inView = cx > 40 && cx < w.width - 40 && cy > 20 && cy < w.height - 30;
                 const label = svg.querySelector(`[data-agent-label='${id}']`);
                 return [id, !!svg.querySelector(`[data-layer='trail-${id}']`), inView, inView ? (label ? label.textContent : null) : 'out of view']; }); })()",
        )
        .await;
    let ids: Vec<&str> = drawn
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d[0].as_str().unwrap())
        .collect();
    assert_eq!(ids, ["c1", "car1", "p1", "box"], "{drawn}");
    for d in drawn.as_array().unwrap() {
        let id = d[0].as_str().unwrap();
        assert_eq!(
            d[1],
            id != "box",
            "a static obstacle leaves no trail: {drawn}"
        );
        if d[2] == true {
            assert!(
                d[3].as_str()
                    .is_some_and(|l| l.ends_with(&format!(" {id}"))),
                "{id} labelled: {drawn}"
            );
        }
    }
    assert!(
        drawn
            .as_array()
            .unwrap()
            .iter()
            .filter(|d| d[2] == true)
            .count()
            >= 2,
        "{drawn}"
    );
    // A 300 m road is not squeezed into a strip: the default view (Fit) keeps the road
    // readable, follows the car, and its axes say where it is.
    page.click("#scene-fit", 0.5).await;
    let road = page
        .eval("(() => { const r = document.querySelector('#road svg.road'); return [r.dataset.follow, Number(r.dataset.scale), r.getBoundingClientRect().height, r.querySelector('[data-layer=axes]').textContent]; })()")
        .await;
    assert_eq!(road[0], "true", "{road}");
    assert!(road[1].as_f64().unwrap() > 8.0, "px per metre: {road}");
    assert!(road[2].as_f64().unwrap() >= 300.0, "{road}");
    assert!(road[3].as_str().unwrap().contains("y (m)"), "{road}");
    page.screenshot("crowd").await;

    // 12. A live run: a click holds a time, "Follow live" follows again, "Stop" stops it.
    // Started elsewhere (here, the API): the runs list shows it without a Refresh.
    let live = start("supervised", json!(2)).await;
    page.wait_for(&format!(
        "document.querySelector(\"#runs-list li[data-run='{live}']\")"
    ))
    .await;
    page.open(&server.url(&format!("/?run={live}"))).await;
    let live_steps = "(document.querySelector('path[data-series=\"score:driver\"][data-run=main]')?.getAttribute('d').split('L').length ?? 0)";
    page.wait_for(&format!("{live_steps} > 10")).await;
    page.click("#score-chart svg", 0.1).await;
    page.wait_for("document.getElementById('follow').getAttribute('aria-pressed') === 'false'")
        .await;
    let held_t = page.eval(ego).await[0].clone();
    let before = page.eval(live_steps).await.as_u64().unwrap();
    page.wait_for(&format!("{live_steps} > {before} + 3")).await;
    // The runs list counts the streaming run's steps as they come (not the list's snapshot).
    let entry = page
        .eval(&format!("(() => {{ const li = document.querySelector(\"#runs-list li[data-run='{live}']\"); return [li.dataset.status, Number(li.dataset.steps)]; }})()"))
        .await;
    assert!(
        entry[0] == "running" && entry[1].as_u64().unwrap() > before,
        "{entry}"
    );
    assert_eq!(
        page.eval(ego).await[0],
        held_t,
        "the time stays where it was clicked"
    );
    page.click("#follow", 0.5).await;
    page.wait_for(&format!(
        "document.getElementById('follow').getAttribute('aria-pressed') === 'true' && \
         Number(document.querySelector('[data-layer=ego-main]').dataset.t) > {held_t} + 0.5 && \
         document.querySelector('[data-layer=ego-main]').dataset.t === Number(document.getElementById('scrub').max).toFixed(1)"
    ))
    .await;
    page.click("#stop-button", 0.5).await;
    page.wait_for(&format!(
        "{idle} && document.getElementById('run-status').dataset.status === 'cancelled'"
    ))
    .await;
    let stopped = get_json(&http, server.url(&format!("/v1/runs/{live}"))).await;
    assert_eq!(stopped["status"], "cancelled");

    drop(page);
    server.stop().await;
    eprintln!("dashboard: the playback test took {:?}", began.elapsed());
}

/// Standard base64 with padding (to hand bytes to the page).
fn base64_encode(bytes: &[u8]) -> String {
    const ALPHABET: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let n = chunk.len();
        let v = (chunk[0] as u32) << 16
            | (chunk.get(1).copied().unwrap_or(0) as u32) << 8
            | chunk.get(2).copied().unwrap_or(0) as u32;
        for i in 0..4 {
            if i <= n {
                out.push(ALPHABET[(v >> (18 - 6 * i) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

#[test]
fn base64_encoding_inverts_decoding() {
    for plain in ["", "f", "fo", "foo", "foob", "fooba", "foobar"] {
        assert_eq!(
            base64_decode(&base64_encode(plain.as_bytes())),
            plain.as_bytes()
        );
    }
    assert_eq!(base64_encode(b"foobar"), "Zm9vYmFy");
    assert_eq!(base64_encode(b"fo"), "Zm8=");
}

// ---------------------------------------------------------------- the scene player (issue 23)

/// The screenshots of docs/dashboard.md, taken below (`UPDATE_DASHBOARD_SCREENSHOTS=1`
/// writes them into docs/img/; otherwise they are taken and checked non-blank only).
const DOC_SCREENSHOTS: [&str; 4] = [
    "dashboard-player",
    "dashboard-decision",
    "dashboard-compare",
    "dashboard-800px",
];

/// In the page: an exported SVG (text) parsed as a standalone document: parse errors, its
/// title, the title line drawn, the legend's labels, how many marks it draws, and whether
/// it leans on anything outside itself (a class, a style attribute, an external reference).
const SVG_FILE_JS: &str = r##"((text) => {
  const d = new DOMParser().parseFromString(text, "image/svg+xml");
  const r = d.documentElement;
  const all = [...d.querySelectorAll("*")];
  return {
    ns: r.namespaceURI,
    errors: d.getElementsByTagName("parsererror").length,
    title: d.querySelector("title")?.textContent || "",
    drawnTitle: d.querySelector("[data-role=title]")?.textContent || "",
    legend: [...d.querySelectorAll("[data-role=legend] text")].map((t) => t.textContent),
    texts: [...d.querySelectorAll("text")].map((t) => t.textContent).join(" | "),
    marks: d.querySelectorAll("path, polygon, line, circle, rect").length,
    outside: all.filter((e) => e.hasAttribute("class") || e.hasAttribute("style") || /^(https?:|\/)/.test(e.getAttribute("href") || e.getAttribute("xlink:href") || "")).length,
    width: Number(r.getAttribute("width")),
    height: Number(r.getAttribute("height")),
    titleBand: (r.getAttribute("data-title-band") || "").split(" ").map(Number),
    legendBand: (r.getAttribute("data-legend-band") || "").split(" ").map(Number),
  };
})"##;

/// The playback speed between two readings of the page's playback clock (`"t_s wall_ms"`, as
/// `#playback[data-clock]` gives them): run seconds per wall second.
fn clock_rate(a: &Value, b: &Value) -> f64 {
    let read = |v: &Value| -> [f64; 2] {
        let text = v.as_str().unwrap_or_default();
        let mut parts = text
            .split(' ')
            .map(|p| p.parse::<f64>().unwrap_or(f64::NAN));
        [
            parts.next().unwrap_or(f64::NAN),
            parts.next().unwrap_or(f64::NAN),
        ]
    };
    let ([ta, wa], [tb, wb]) = (read(a), read(b));
    assert!(wb > wa, "two frames apart: {a} .. {b}");
    (tb - ta) / ((wb - wa) / 1000.0)
}

/// The CPU time, ms, of process `root` and of every process under it (user and system time,
/// `/proc/PID/stat`'s fields 14 and 15, in Linux's USER_HZ of 100 ticks a second); `None`
/// when `/proc` cannot be read.
fn cpu_ms_of_tree(root: u32) -> Option<f64> {
    // pid -> (parent, ticks)
    let mut procs: BTreeMap<u32, (u32, u64)> = BTreeMap::new();
    for entry in std::fs::read_dir("/proc").ok()?.flatten() {
        let Some(pid) = entry
            .file_name()
            .to_str()
            .and_then(|n| n.parse::<u32>().ok())
        else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else {
            continue; // Gone meanwhile.
        };
        // "pid (comm) state ppid ...": the command may hold spaces and parentheses.
        let Some(after) = stat.rfind(')').map(|i| &stat[i + 1..]) else {
            continue;
        };
        let fields: Vec<&str> = after.split_whitespace().collect();
        // After the command: state (3), ppid (4), ..., utime (14), stime (15).
        let field = |n: usize| fields.get(n - 3).and_then(|f| f.parse::<u64>().ok());
        if let (Some(ppid), Some(utime), Some(stime)) = (field(4), field(14), field(15)) {
            procs.insert(pid, (ppid as u32, utime + stime));
        }
    }
    procs.get(&root)?;
    let under = |mut pid: u32| -> bool {
        for _ in 0..64 {
            if pid == root {
                return true;
            }
            match procs.get(&pid) {
                Some(&(parent, _)) if parent != pid && parent != 0 => pid = parent,
                _ => return false,
            }
        }
        false
    };
    let ticks: u64 = procs
        .iter()
        .filter(|&(&pid, _)| under(pid))
        .map(|(_, &(_, t))| t)
        .sum();
    Some(ticks as f64 * 10.0)
}

#[test]
fn the_cpu_time_of_a_process_tree_grows_while_it_works() {
    let before = cpu_ms_of_tree(std::process::id()).expect("/proc is readable");
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut x = 0u64;
    let after = loop {
        for _ in 0..100_000 {
            x = std::hint::black_box(x.wrapping_add(1));
        }
        let now = cpu_ms_of_tree(std::process::id()).unwrap();
        if now > before || Instant::now() > deadline {
            break now;
        }
    };
    assert!(after > before, "{before} .. {after} ms");
    assert_eq!(cpu_ms_of_tree(u32::MAX), None, "no such process");
}

/// One load of the dashboard, on the page's own clock, ms from the navigation's start.
#[derive(Debug, Clone, Copy)]
struct PageLoad {
    /// The document parsed and its modules run (`DOMContentLoaded` handled).
    dom_ms: f64,
    /// Everything the page loads, loaded (`load` handled).
    load_ms: f64,
    /// Everything shown in and drawn: the run's records streamed and drawn, no stream open
    /// (the page's `dashboard:ready` mark).
    ready_ms: f64,
    /// Chromium's CPU time from the navigation until then, ms (all its processes).
    cpu_ms: Option<f64>,
}

/// `n` loads of the dashboard at `url`, each a new navigation waited for until the page is
/// ready (the first of them also starts Chromium's renderer, so it is the cold one).
async fn time_page_loads(page: &mut Browser, url: &str, n: usize) -> Vec<PageLoad> {
    let mut loads = Vec::new();
    for _ in 0..n {
        page.eval("window.oldPage = true").await;
        let cpu_before = page.cpu_ms();
        page.open(url).await;
        page.wait_for("!window.oldPage && performance.getEntriesByName('dashboard:ready').length === 1 && performance.getEntriesByType('navigation')[0].loadEventEnd > 0")
            .await;
        let cpu_ms = page.cpu_ms().zip(cpu_before).map(|(b, a)| b - a);
        let timing = page
            .eval(
                "(() => { const n = performance.getEntriesByType('navigation')[0];
                   return [n.domContentLoadedEventEnd, n.loadEventEnd, performance.getEntriesByName('dashboard:ready')[0].startTime]; })()",
            )
            .await;
        let [dom_ms, load_ms, ready_ms] = [0, 1, 2].map(|i| timing[i].as_f64().unwrap());
        assert!(
            0.0 < dom_ms && dom_ms <= load_ms && ready_ms > 0.0,
            "{timing}"
        );
        loads.push(PageLoad {
            dom_ms,
            load_ms,
            ready_ms,
            cpu_ms,
        });
    }
    loads
}

/// The median of `xs` (the upper one of an even count).
fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

/// The warm loads' medians (all but the first): `load` handled, and the run drawn, ms.
fn warm_medians(loads: &[PageLoad]) -> (f64, f64) {
    let warm = &loads[1.min(loads.len() - 1)..];
    (
        median(warm.iter().map(|l| l.load_ms).collect()),
        median(warm.iter().map(|l| l.ready_ms).collect()),
    )
}

/// Prints the page's load times (BENCHMARKS.md records them), with the machine's load.
fn report_page_loads(what: &str, loads: &[PageLoad]) {
    let (load_ms, ready_ms) = warm_medians(loads);
    let (load, cores) = load_and_cores();
    let all: Vec<String> = loads
        .iter()
        .map(|l| format!("{:.0}/{:.0}/{:.0}", l.dom_ms, l.load_ms, l.ready_ms))
        .collect();
    let cpu: Vec<f64> = loads[1.min(loads.len() - 1)..]
        .iter()
        .filter_map(|l| l.cpu_ms)
        .collect();
    let cpu = if cpu.is_empty() {
        "unknown".to_owned()
    } else {
        format!("{:.0} ms", median(cpu))
    };
    eprintln!(
        "dashboard: the page of {what} loads in {load_ms:.0} ms and has drawn the run by {ready_ms:.0} ms, using {cpu} of Chromium's CPU time (warm medians of {}; each load DOMContentLoaded/load/drawn, ms: {}; load average {load:.1} on {cores} cores)",
        loads.len().saturating_sub(1).max(1),
        all.join(", ")
    );
}

/// Playback measured in the page.
#[derive(Debug, Clone, Copy)]
struct Played {
    /// The scene's frames drawn between the two readings.
    frames: f64,
    /// The wall time between them, s (the playback clock's, of those frames).
    wall_s: f64,
    /// The script's time a frame, ms (the page's average since the playback started).
    script_ms: f64,
    /// Chromium's CPU time between the two readings, ms (all its processes).
    cpu_ms: Option<f64>,
}

impl Played {
    fn fps(&self) -> f64 {
        self.frames / self.wall_s
    }
}

/// Plays the run at `url` from its start at `speed`, and reads the page twice, `over` apart
/// (and then at least three frames later, however long a busy machine takes to draw them).
/// Checks what does not depend on the machine: every frame draws the scene at the time the
/// playback clock says, and the clock plays `speed` s of the run per second of wall time.
/// `over` must end before the playback does.
async fn measure_playback(page: &mut Browser, url: &str, speed: f64, over: Duration) -> Played {
    page.open(url).await;
    page.wait_for("document.getElementById('main').dataset.state === 'idle'")
        .await;
    page.eval(&format!("(() => {{ const s = document.getElementById('speed'); s.value = '{speed}'; s.dispatchEvent(new Event('change')); const r = document.getElementById('scrub'); r.value = '0'; r.dispatchEvent(new Event('input')); }})()"))
        .await;
    // The scene's frames drawn, the playback clock's last reading ("t_s wall_ms"), the
    // script's time a frame, ms, the time the scene shows, and the play button's label.
    let frames = "[Number(document.querySelector('#road svg.road').dataset.frames), document.getElementById('playback').dataset.clock || '', document.getElementById('playback').dataset.frameMs, Number(document.querySelector('#road svg.road').dataset.t), document.getElementById('play').textContent]";
    page.click("#play", 0.5).await;
    page.wait_for("document.getElementById('play').textContent === 'Pause'")
        .await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let a = page.eval(frames).await;
    let cpu_a = page.cpu_ms();
    tokio::time::sleep(over).await;
    page.wait_for(&format!(
        "Number(document.querySelector('#road svg.road').dataset.frames) >= {} + 3",
        a[0]
    ))
    .await;
    let b = page.eval(frames).await;
    let cpu_b = page.cpu_ms();
    page.click("#play", 0.5).await; // Pause.
    assert_eq!(
        (&a[4], &b[4]),
        (&json!("Pause"), &json!("Pause")),
        "both readings while playing (the playback had not ended): {a} .. {b}"
    );
    let rate = clock_rate(&a[1], &b[1]);
    assert!(
        (rate - speed).abs() < 1e-6,
        "{speed}x plays {rate} s per second ({a} .. {b})"
    );
    for r in [&a, &b] {
        let clock_t: f64 = r[1]
            .as_str()
            .unwrap()
            .split(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!(
            (r[3].as_f64().unwrap() - clock_t).abs() <= 0.1 + 1e-6,
            "the scene shows the clock's time: {r}"
        );
    }
    let wall_ms = |r: &Value| -> f64 {
        r[1].as_str()
            .unwrap()
            .split(' ')
            .nth(1)
            .unwrap()
            .parse()
            .unwrap()
    };
    Played {
        frames: b[0].as_f64().unwrap() - a[0].as_f64().unwrap(),
        wall_s: (wall_ms(&b) - wall_ms(&a)) / 1000.0,
        script_ms: b[2].as_str().unwrap().parse().unwrap(),
        cpu_ms: cpu_b.zip(cpu_a).map(|(b, a)| b - a),
    }
}

/// Prints a playback's frames a second (BENCHMARKS.md records them), with the machine's load.
fn report_playback(what: &str, speed: f64, played: &Played) {
    let (load, cores) = load_and_cores();
    let cpu = played.cpu_ms.map_or("unknown".to_owned(), |ms| {
        format!("{:.1} ms", ms / played.frames)
    });
    eprintln!(
        "dashboard: playback at {speed}x of {what}: {:.1} frames/s ({} frames in {:.2} s), {:.2} ms of script and {cpu} of Chromium's CPU time a frame; load average {load:.1} on {cores} cores",
        played.fps(),
        played.frames,
        played.wall_s,
        played.script_ms
    );
}

/// The issue's speed targets, checked on request only (a quiet machine: nothing else running),
/// never in the normal suite, as times depend on the machine's load:
///
/// ```sh
/// cargo test --locked --test it dashboard_speed -- --ignored --nocapture
/// ```
///
/// The page of the paper's run loads in under 0.3 s (warm median of ten), and playback at 5x
/// of the library's longest run draws at least 30 frames a second.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "a measurement for a quiet machine: --ignored"]
async fn dashboard_speed_on_a_quiet_machine() {
    if chromium().is_none() {
        return;
    }
    let _one = ONE_BROWSER.lock().await;
    let server = TestServer::start().await;
    let http = client();
    let mut ids = Vec::new();
    for scenario in [
        read("scenarios/cyclist_overtake.toml"),
        read("scenarios/oncoming_car.toml"),
    ] {
        let r = http
            .post(server.url("/v1/runs"))
            .json(&json!({"scenario": scenario, "mode": "supervised", "pace": "max"}))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 201);
        let id = r.json::<Value>().await.unwrap()["id"].as_u64().unwrap();
        wait_ended(&http, &server.url(&format!("/v1/runs/{id}"))).await;
        ids.push(id);
    }
    let (paper, largest) = (ids[0], ids[1]);
    let mut page = Browser::launch().await;
    let loads = time_page_loads(&mut page, &server.url(&format!("/?run={paper}")), 11).await;
    let what = format!(
        "run {paper} (cyclist_overtake, {} steps)",
        steps_of(&http, &server, paper).await
    );
    report_page_loads(&what, &loads);
    let big = time_page_loads(&mut page, &server.url(&format!("/?run={largest}")), 11).await;
    let big_what = format!(
        "run {largest} (oncoming_car, {} steps)",
        steps_of(&http, &server, largest).await
    );
    report_page_loads(&big_what, &big);
    // 35.8 s at 5x lasts 7.2 s: measured over 5 s of it.
    let played = measure_playback(
        &mut page,
        &server.url(&format!("/?run={largest}")),
        5.0,
        Duration::from_secs(5),
    )
    .await;
    report_playback(&big_what, 5.0, &played);
    let (load_ms, _) = warm_medians(&loads);
    assert!(
        load_ms < 300.0,
        "the page loads in {load_ms:.0} ms (target: under 300)"
    );
    assert!(
        played.fps() >= 30.0,
        "{:.1} frames/s at 5x (target: at least 30)",
        played.fps()
    );
    drop(page);
    server.stop().await;
}

/// In the page: a PNG (base64) decoded, its size, the share of pixels not white, and the dark
/// pixels (text) within two bands of rows (the title's and the legend's, in PNG pixels).
const PNG_BANDS_JS: &str = r##"(async (b64, bands) => {
  const img = new Image();
  img.src = "data:image/png;base64," + b64;
  await img.decode();
  const c = document.createElement("canvas");
  c.width = img.naturalWidth;
  c.height = img.naturalHeight;
  const g = c.getContext("2d");
  g.drawImage(img, 0, 0);
  const d = g.getImageData(0, 0, c.width, c.height).data;
  let ink = 0;
  const dark = bands.map(() => 0);
  for (let i = 0; i < d.length; i += 4) {
    const y = Math.floor(i / 4 / c.width);
    if (d[i] < 235 || d[i + 1] < 235 || d[i + 2] < 235) ink++;
    if (d[i] + d[i + 1] + d[i + 2] < 300) bands.forEach(([a, b], k) => { if (y >= a && y < b) dark[k]++; });
  }
  return { width: c.width, height: c.height, ink: ink / (c.width * c.height), dark };
})"##;

/// The `tEXt` chunks of a PNG, keyword to text.
fn png_text(png: &[u8]) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut at = 8;
    while at + 8 <= png.len() {
        let len = u32::from_be_bytes([png[at], png[at + 1], png[at + 2], png[at + 3]]) as usize;
        let kind = &png[at + 4..at + 8];
        let data = &png[at + 8..(at + 8 + len).min(png.len())];
        if kind == b"tEXt"
            && let Some(nul) = data.iter().position(|b| *b == 0)
        {
            let latin1 = |b: &[u8]| b.iter().map(|&c| c as char).collect::<String>();
            out.insert(latin1(&data[..nul]), latin1(&data[nul + 1..]));
        }
        at += 12 + len;
    }
    out
}

/// The files in `dir` with extension `ext`, by name.
fn files_with(dir: &std::path::Path, ext: &str) -> BTreeSet<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(&format!(".{ext}")))
        .collect()
}

/// Presses an export button pair (`within` its container) and checks both files: the SVG
/// stands alone, its title (containing `what`) and legend (each of `legend`) are there; the
/// PNG is that figure at twice the size, not blank, with text drawn in the title's and the
/// legend's bands, and the title in its text chunks.
async fn check_export(
    page: &mut Browser,
    dir: &std::path::Path,
    within: &str,
    what: &str,
    legend: &[&str],
) {
    let mut found = Vec::new();
    // An export's failure is an exception in its handler, not a console message: kept.
    page.eval("window.__exportErrors = window.__exportErrors || (addEventListener('error', (e) => __exportErrors.push(String(e.message))), [])")
        .await;
    for ext in ["svg", "png"] {
        let before = files_with(dir, ext);
        page.click(&format!("{within} button[data-export={ext}]"), 0.5)
            .await;
        let deadline = Instant::now() + Duration::from_secs(60);
        let name = loop {
            let now = files_with(dir, ext);
            if let Some(n) = now.difference(&before).next() {
                break n.clone();
            }
            if Instant::now() > deadline {
                let probe = page
                    .eval(&format!(
                        "(() => {{ const b = document.querySelector({s}); return [b ? b.outerHTML.slice(0, 300) : 'no button', window.__exportErrors]; }})()",
                        s = json!(format!("{within} button[data-export={ext}]"))
                    ))
                    .await;
                panic!(
                    "no {ext} from {within}: {:?}; button {probe}; files {:?}",
                    page.console,
                    std::fs::read_dir(dir)
                        .unwrap()
                        .map(|e| e.unwrap().file_name())
                        .collect::<Vec<_>>()
                );
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        };
        found.push(downloaded(dir, &name).await);
    }
    let svg_text = String::from_utf8(found[0].clone()).expect("the SVG is UTF-8");
    assert!(svg_text.starts_with("<?xml"), "{within}");
    let f = page
        .eval(&format!("({SVG_FILE_JS})({})", json!(svg_text)))
        .await;
    assert_eq!(f["ns"], "http://www.w3.org/2000/svg", "{within}: {f}");
    assert_eq!(f["errors"], 0, "{within}: the SVG parses: {f}");
    assert_eq!(f["outside"], 0, "{within}: stands alone: {f}");
    let title = f["title"].as_str().unwrap();
    assert!(
        title.contains(what) && f["drawnTitle"] == title,
        "{within}: {f}"
    );
    let labels: Vec<&str> = f["legend"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l.as_str().unwrap())
        .collect();
    for want in legend {
        assert!(
            labels.iter().any(|l| l.contains(want)),
            "{within}: `{want}` in the legend {labels:?}"
        );
    }
    assert!(f["marks"].as_u64().unwrap() > 10, "{within}: drawn: {f}");
    let png = &found[1];
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{within}: a PNG");
    assert_eq!(png_text(png).get("Title").map(String::as_str), Some(title));
    let band = |key: &str| -> [f64; 2] {
        let b = &f[key];
        [b[0].as_f64().unwrap() * 2.0, b[1].as_f64().unwrap() * 2.0]
    };
    let decoded = page
        .eval(&format!(
            "({PNG_BANDS_JS})({}, {})",
            json!(base64_encode(png)),
            json!([band("titleBand"), band("legendBand")])
        ))
        .await;
    assert_eq!(
        (
            decoded["width"].as_f64().unwrap(),
            decoded["height"].as_f64().unwrap()
        ),
        (
            f["width"].as_f64().unwrap() * 2.0,
            f["height"].as_f64().unwrap() * 2.0
        ),
        "{within}: twice the SVG's size"
    );
    let ink = decoded["ink"].as_f64().unwrap();
    assert!(
        ink > 0.02 && ink < 0.7,
        "{within}: drawn, on white: {decoded}"
    );
    let dark = &decoded["dark"];
    assert!(
        dark[0].as_u64().unwrap() > 150 && dark[1].as_u64().unwrap() > 150,
        "{within}: the title's and the legend's text drawn dark, no blob: {decoded}"
    );
}

/// How many steps run `id` recorded.
async fn steps_of(http: &reqwest::Client, server: &TestServer, id: u64) -> u64 {
    get_json(http, server.url(&format!("/v1/runs/{id}"))).await["steps"]
        .as_u64()
        .unwrap()
}

/// The step of a steps page at time `t_s` (to 0.05 s).
fn step_at(steps: &[Value], t_s: f64) -> &Value {
    steps
        .iter()
        .find(|s| (s["t_s"].as_f64().unwrap() - t_s).abs() < 0.05)
        .unwrap_or_else(|| panic!("no step at {t_s} s"))
}

/// The distance from point `p` to the polyline `line`, m.
fn to_polyline(p: [f64; 2], line: &[[f64; 2]]) -> f64 {
    line.windows(2)
        .map(|w| {
            let ([ax, ay], [bx, by]) = (w[0], w[1]);
            let (dx, dy) = (bx - ax, by - ay);
            let len2 = dx * dx + dy * dy;
            let f = if len2 > 0.0 {
                (((p[0] - ax) * dx + (p[1] - ay) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (p[0] - ax - f * dx).hypot(p[1] - ay - f * dy)
        })
        .fold(f64::INFINITY, f64::min)
}

/// The world points a scene layer carries in `data-points` ("x,y x,y ...").
fn points_of(v: &Value) -> Vec<[f64; 2]> {
    v.as_str()
        .unwrap_or("")
        .split(' ')
        .filter(|p| !p.is_empty())
        .map(|p| {
            let (x, y) = p.split_once(',').unwrap();
            [x.parse().unwrap(), y.parse().unwrap()]
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_plays_a_scene_reads_a_decision_exports_figures_and_compares_runs() {
    if chromium().is_none() {
        return;
    }
    let _one = ONE_BROWSER.lock().await;
    let began = Instant::now(); // Once this test has the browser.
    let server = TestServer::start().await;
    let http = client();
    let start = |scenario: String, mode: &'static str| {
        let http = http.clone();
        let url = server.url("/v1/runs");
        async move {
            let r = http
                .post(url)
                .json(&json!({"scenario": scenario, "mode": mode, "pace": "max"}))
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), 201);
            r.json::<Value>().await.unwrap()["id"].as_u64().unwrap()
        }
    };
    // The judged policy (the default) on the paper's road; the paper's; its baseline; a
    // pedestrian on a route; and the library's longest run (oncoming_car: 35.8 s, two agents, a 150 m road).
    let judged = start(String::new(), "supervised").await;
    let paper = start(PAPER_POLICY.to_owned(), "supervised").await;
    let baseline = start(PAPER_POLICY.to_owned(), "baseline").await;
    let crossing = start(read("scenarios/pedestrian_crossing.toml"), "supervised").await;
    let largest = start(read("scenarios/oncoming_car.toml"), "supervised").await;
    for run in [judged, paper, baseline, crossing, largest] {
        wait_ended(&http, &server.url(&format!("/v1/runs/{run}"))).await;
    }
    let mut page = Browser::launch().await;
    page.call("Runtime.enable", json!({})).await;
    page.call("Log.enable", json!({})).await;
    let downloads = tempfile::tempdir().unwrap();
    page.call(
        "Page.setDownloadBehavior",
        json!({"behavior": "allow", "downloadPath": downloads.path().display().to_string()}),
    )
    .await;
    let metrics =
        |w: u32| json!({"width": w, "height": 900, "deviceScaleFactor": 1, "mobile": false});
    page.call("Emulation.setDeviceMetricsOverride", metrics(1400))
        .await;
    let idle = "document.getElementById('main').dataset.state === 'idle'";
    let mut shots: BTreeMap<&str, Vec<u8>> = BTreeMap::new();

    // 1. The scene at a chosen time: the plan in force and where the car predicts the
    //    pedestrian, against the steps API.
    let t = 4.0;
    page.open(&server.url(&format!("/?run={crossing}&t={t}")))
        .await;
    page.wait_for(&format!(
        "{idle} && document.querySelector('#road svg.road')?.dataset.t === '{t:.1}'"
    ))
    .await;
    let steps = get_json(
        &http,
        server.url(&format!("/v1/runs/{crossing}/steps?format=json")),
    )
    .await;
    let steps = steps["steps"].as_array().unwrap();
    let now = step_at(steps, t);
    let in_force = steps
        .iter()
        .take_while(|s| s["t_s"].as_f64().unwrap() <= t + 1e-9)
        .filter(|s| s["reference"]["plan"].is_array())
        .last()
        .expect("the first step gives the initial plan");
    assert_eq!(in_force["reference"]["path"], now["reference"]["path"]);
    let drawn = page
        .eval("(() => { const p = document.querySelector('#road [data-layer=plan-main]'); return [p.dataset.path, p.getAttribute('d').split(/[ML]/).length - 1]; })()")
        .await;
    assert_eq!(drawn[0], now["reference"]["path"].to_string(), "{drawn}");
    assert_eq!(
        drawn[1].as_u64().unwrap() as usize,
        in_force["reference"]["plan"].as_array().unwrap().len(),
        "every point of the plan in force"
    );
    let predicted = points_of(
        &page
            .eval("document.querySelector('#road [data-layer=predicted-p1]').dataset.points")
            .await,
    );
    // A route is predicted as scripted: where the pedestrian then was, step by step, lies on
    // the path drawn (to the 1 mm the layer's points are written to), and the path starts
    // where it is now.
    let here = [
        now["agents"][0]["x_m"].as_f64().unwrap(),
        now["agents"][0]["y_m"].as_f64().unwrap(),
    ];
    assert!(
        (predicted[0][0] - here[0]).abs() < 2e-3 && (predicted[0][1] - here[1]).abs() < 2e-3,
        "{predicted:?}"
    );
    let mut checked = 0;
    for s in steps.iter().filter(|s| {
        let ts = s["t_s"].as_f64().unwrap();
        ts > t && ts <= t + 7.0
    }) {
        let p = [
            s["agents"][0]["x_m"].as_f64().unwrap(),
            s["agents"][0]["y_m"].as_f64().unwrap(),
        ];
        assert!(
            to_polyline(p, &predicted) < 3e-3,
            "at {} s: {p:?} off {predicted:?}",
            s["t_s"]
        );
        checked += 1;
    }
    assert!(checked >= 30, "{checked} later steps checked");
    // The car and the pedestrian carry velocity arrows; the scene has its axes in metres.
    for layer in ["velocity-ego-main", "velocity-p1", "axes", "goal"] {
        assert!(
            page.eval(&format!(
                "!!document.querySelector('#road [data-layer={layer}]')"
            ))
            .await
                == json!(true),
            "{layer}"
        );
    }

    // 2. One screen at 1400 x 900: the scrubber, the scores and the scene together.
    let together = page
        .eval(
            "(() => { const bar = document.getElementById('playback').getBoundingClientRect().height;
               window.scrollTo(0, document.getElementById('player').getBoundingClientRect().top + scrollY - bar - 16);
               return [...['#scrub', '#score-chart svg', '#road svg.road']].map((s) => { const r = document.querySelector(s).getBoundingClientRect(); return [r.top, r.bottom, r.height]; }); })()",
        )
        .await;
    for r in together.as_array().unwrap() {
        assert!(
            r[0].as_f64().unwrap() >= 0.0
                && r[1].as_f64().unwrap() <= 900.0
                && r[2].as_f64().unwrap() > 10.0,
            "in one screen: {together}"
        );
    }
    shots.insert("dashboard-player", page.capture().await);

    // 3. A judged decision as a table: one row per candidate, the winner marked; a row drawn.
    let replans = get_json(&http, server.url(&format!("/v1/runs/{judged}/replans"))).await;
    let replans = replans["replans"]
        .as_array()
        .or(replans.as_array())
        .unwrap()
        .clone();
    let rp = replans
        .iter()
        .find(|r| r["decision"].is_object())
        .expect("a judged decision");
    let decision = &rp["decision"];
    let at = rp["t_s"].as_f64().unwrap() + 0.5;
    page.open(&server.url(&format!("/?run={judged}&t={at:.1}")))
        .await;
    page.wait_for(&format!(
        "{idle} && document.querySelector('#decision table.candidates')"
    ))
    .await;
    let table = page
        .eval("[...document.querySelectorAll('#decision table.candidates tbody tr')].map(r => [r.dataset.candidate, r.classList.contains('chosen'), r.textContent])")
        .await;
    let names: Vec<&str> = decision["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    let rows = table.as_array().unwrap();
    assert_eq!(
        rows.iter()
            .map(|r| r[0].as_str().unwrap())
            .collect::<Vec<_>>(),
        names
    );
    let winners: Vec<&Value> = rows.iter().filter(|r| r[1] == true).collect();
    assert_eq!(winners.len(), 1, "{table}");
    assert_eq!(winners[0][0], decision["chosen"]);
    assert!(
        winners[0][2].as_str().unwrap().contains("✔ chosen"),
        "{table}"
    );
    for (row, c) in rows.iter().zip(decision["candidates"].as_array().unwrap()) {
        let text = row[2].as_str().unwrap();
        assert!(text.contains(c["description"].as_str().unwrap()), "{text}");
        if let Some(why) = c["why_not"].as_str() {
            assert!(text.contains(why), "why it lost: {text}");
        }
    }
    // Only that replan's candidates are drawn; selecting another row draws it, labelled.
    let other = decision["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["chosen"] == false && c["path"].as_array().is_some_and(|p| p.len() > 1))
        .expect("a planned candidate that lost");
    let other = other["name"].as_str().unwrap();
    page.click(&format!("#decision tr[data-candidate='{other}']"), 0.3)
        .await;
    page.wait_for(&format!(
        "document.querySelector(\"#road [data-candidate-label='{other}']\") && document.querySelector(\"#road path.candidate.selected[data-candidate='{other}']\")"
    ))
    .await;
    let layers = page
        .eval("[...document.querySelectorAll('#road path[data-candidate]')].map(p => p.dataset.layer)")
        .await;
    let prefix = format!("candidate-{}-", rp["index"]);
    assert!(
        layers
            .as_array()
            .unwrap()
            .iter()
            .all(|l| l.as_str().unwrap().starts_with(&prefix)),
        "{layers}"
    );
    page.eval("document.getElementById('decision-box').scrollIntoView()")
        .await;
    shots.insert("dashboard-decision", page.capture().await);

    // 4. Figures: every export is titled, has its legend, reads standalone, and is drawn.
    check_export(
        &mut page,
        downloads.path(),
        "#score-exports",
        "stakeholders' scores",
        &["driver", "threshold", "replan"],
    )
    .await;
    check_export(
        &mut page,
        downloads.path(),
        "#speed-exports",
        "speed",
        &[&format!("run {judged}")],
    )
    .await;
    check_export(
        &mut page,
        downloads.path(),
        "#distance-exports",
        "clearance",
        &[&format!("run {judged}")],
    )
    .await;
    check_export(
        &mut page,
        downloads.path(),
        "#road-exports",
        "the scene at",
        &[
            "the plan in force",
            "cyclist",
            "predicted",
            "selected candidate",
        ],
    )
    .await;
    page.click("input[name=score-layout][value=panels]", 0.5)
        .await;
    page.wait_for("document.querySelectorAll('#score-panels .panel').length === 3")
        .await;
    check_export(
        &mut page,
        downloads.path(),
        "#score-exports",
        "one panel each",
        &["policymaker", "cyclist[c1]", "driver"],
    )
    .await;
    check_export(
        &mut page,
        downloads.path(),
        "#score-panels .panel[data-stakeholder=driver]",
        ": driver's score",
        &["driver", "threshold"],
    )
    .await;
    page.click("input[name=score-layout][value=overlay]", 0.5)
        .await;

    // 5. Four runs compared: scores overlaid, an outcome table with differences, and the
    //    whole view in the address, reopened in a fresh page.
    for other in [paper, baseline, crossing] {
        page.click(
            &format!("#runs-list li[data-run='{other}'] button.compare"),
            0.5,
        )
        .await;
        page.wait_for(&format!("document.querySelector(\"#runs-list li[data-run='{other}'] button.compare\").getAttribute('aria-pressed') === 'true'"))
            .await;
    }
    page.wait_for(&format!(
        "{idle} && ['compare', 'compare-2', 'compare-3'].every(k => document.querySelector(`#score-chart path[data-run=${{k}}][data-series^='score:']`)) && document.querySelectorAll('#comparison table thead th[data-run]').length === 4"
    ))
    .await;
    let outcome = page
        .eval("[document.querySelectorAll('#comparison td.differs').length, document.querySelector('#comparison table').textContent]")
        .await;
    assert!(outcome[0].as_u64().unwrap() >= 3, "{outcome}");
    for row in [
        "goal reached at",
        "collision",
        "replans, by whom",
        "least clearance to c1",
    ] {
        assert!(
            outcome[1].as_str().unwrap().contains(row),
            "{row}: {outcome}"
        );
    }
    page.eval("(() => { const f = document.getElementById('explain-t'); f.value = '9.0'; })()")
        .await;
    page.click("#explain-form button[type=submit]", 0.5).await;
    page.click(
        "#score-legend li[data-stakeholder=policymaker] button.toggle",
        0.5,
    )
    .await;
    page.click("#zoom-in", 0.5).await;
    page.eval("(() => { const s = document.getElementById('speed'); s.value = '2'; s.dispatchEvent(new Event('change')); })()").await;
    page.click("#scene-zoom-in", 0.5).await;
    page.click("#scenes-side", 0.5).await;
    page.click("input[name=score-layout][value=panels]", 0.5)
        .await;
    let view = "JSON.stringify({
        run: document.getElementById('main').dataset.run,
        compared: [...document.querySelectorAll('#runs-list button.compare[aria-pressed=true]')].map(b => b.closest('li').dataset.run),
        t: document.getElementById('scrub').value,
        hidden: [...document.querySelectorAll('#score-legend button.toggle[aria-pressed=false]')].map(b => b.closest('li').dataset.stakeholder),
        panels: [...document.querySelectorAll('#score-panels .panel')].map(p => p.dataset.stakeholder),
        window: document.querySelector('#score-panels svg.chart')?.dataset.window,
        speed: document.getElementById('speed').value,
        side: document.getElementById('scenes-side').checked,
        scenes: [...document.querySelectorAll('#scenes figure')].map(f => f.dataset.run),
        scale: document.querySelector('#scenes svg.road')?.dataset.scale,
      })";
    page.wait_for("document.querySelectorAll('#scenes svg.road').length === 4 && document.querySelector('#explain .explanation')?.dataset.t === '9.0'")
        .await;
    let before = page.eval(view).await;
    let shared = page
        .eval("location.href")
        .await
        .as_str()
        .unwrap()
        .to_owned();
    for key in [
        "compare=",
        "t=9.0",
        "hide=policymaker",
        "window=",
        "speed=2",
        "zoom=",
        "scenes=side",
        "layout=panels",
    ] {
        assert!(shared.contains(key), "{key} in {shared}");
    }
    shots.insert("dashboard-compare", {
        page.eval("window.scrollTo(0, 0)").await;
        page.capture().await
    });
    page.eval("window.oldPage = true").await;
    page.open(&shared).await;
    page.wait_for(&format!(
        "!window.oldPage && {idle} && document.querySelectorAll('#scenes svg.road').length === 4 && ({view}) === {}",
        json!(before)
    ))
    .await;

    // 6. At 800 x 900: stacked, the scene at least 300 px tall, and a refused upload's error
    //    beside the button that sent it, in view.
    page.open(&server.url(&format!("/?run={crossing}&t=4.0")))
        .await;
    page.wait_for(idle).await;
    page.call("Emulation.setDeviceMetricsOverride", metrics(800))
        .await;
    page.wait_for("Math.abs(document.querySelector('#road svg.road').getBoundingClientRect().width - document.querySelector('#road svg.road').viewBox.baseVal.width) < 1 && document.querySelector('#road svg.road').getBoundingClientRect().width < 790")
        .await;
    let stacked = page
        .eval("(() => { const a = document.querySelector('#score-chart svg').getBoundingClientRect(); const b = document.querySelector('#road svg.road').getBoundingClientRect(); return [a.bottom, b.top, b.height, document.documentElement.scrollWidth]; })()")
        .await;
    assert!(
        stacked[1].as_f64().unwrap() >= stacked[0].as_f64().unwrap(),
        "stacked: {stacked}"
    );
    assert!(stacked[2].as_f64().unwrap() >= 300.0, "{stacked}");
    assert!(stacked[3].as_f64().unwrap() <= 800.0, "{stacked}");
    let dir = tempfile::tempdir().unwrap();
    let broken = dir.path().join("driver.reasons");
    std::fs::write(
        &broken,
        "stakeholder driver \"the driver\" {\n    score = nonsense(\n}\n",
    )
    .unwrap();
    page.choose_files("#stakeholder-files", &[broken]).await;
    page.click("#start-button", 0.5).await;
    page.wait_for("document.querySelector('#start-errors .problem')")
        .await;
    tokio::time::sleep(Duration::from_millis(300)).await; // The scroll settles.
    let seen = page
        .eval("(() => { const r = document.querySelector('#start-errors .problem').getBoundingClientRect(); return [r.top, r.bottom, innerHeight]; })()")
        .await;
    assert!(
        seen[0].as_f64().unwrap() >= 0.0
            && seen[0].as_f64().unwrap() < seen[2].as_f64().unwrap() - 40.0,
        "the error is in view: {seen}"
    );
    shots.insert("dashboard-800px", page.capture().await);
    page.call("Emulation.setDeviceMetricsOverride", metrics(1400))
        .await;

    // 7. Smooth: playback at 5x on the library's longest run draws every frame at the
    //    clock's time, 5 s of the run per second; its frames a second are printed (the issue's
    //    target is 30), not asserted: `dashboard_speed_on_a_quiet_machine` checks them.
    let played = measure_playback(
        &mut page,
        &server.url(&format!("/?run={largest}")),
        5.0,
        Duration::from_millis(2000),
    )
    .await;
    report_playback(
        &format!(
            "run {largest} (oncoming_car, {} steps)",
            steps_of(&http, &server, largest).await
        ),
        5.0,
        &played,
    );

    // 8. Nothing logged an error (an export's CSP violation, an exception) along the way.
    // (The refused upload's 422 is the one the browser logs as a failed load.)
    page.eval("1").await;
    let refused = "Failed to load resource: the server responded with a status of 422";
    let errors: Vec<&String> = page
        .console
        .iter()
        .filter(|e| !e.contains(refused))
        .collect();
    assert_eq!(errors, Vec::<&String>::new(), "console errors");
    assert_eq!(
        page.console.len(),
        1,
        "the refused upload's: {:?}",
        page.console
    );

    // The screenshots of docs/dashboard.md: taken here, written on request.
    let docs = read("docs/dashboard.md");
    for name in DOC_SCREENSHOTS {
        let png = &shots[name];
        assert!(
            png.len() > 20_000 && &png[..8] == b"\x89PNG\r\n\x1a\n",
            "{name}"
        );
        let path = format!("docs/img/{name}.png");
        assert!(
            docs.contains(&format!("img/{name}.png")),
            "docs/dashboard.md shows {path}"
        );
        if std::env::var_os("UPDATE_DASHBOARD_SCREENSHOTS").is_some() {
            std::fs::write(crate::support::repo().join(&path), png).unwrap();
        }
        assert!(
            crate::support::repo().join(&path).exists(),
            "{path} (UPDATE_DASHBOARD_SCREENSHOTS=1 writes it)"
        );
    }

    drop(page);
    server.stop().await;
    eprintln!(
        "dashboard: the scene player test took {:?}",
        began.elapsed()
    );
}
