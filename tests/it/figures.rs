//! `reasonable plot`: the figures of the paper's run against the baseline, through the real
//! binary. Each SVG parses, carries its axis labels, legend entries and threshold lines as
//! text, and its replan marker sits where the run replanned; each PNG decodes to its stated
//! size and is the same bytes on a second drawing. A sweep's heat map holds the mean and
//! count of each cell as computed here from `runs.csv`. Over HTTP, on a real socket, a run's
//! figures are the bytes the command line writes for the same run.

use std::path::Path;
use std::process::{Command, Output};

use crate::support::{TestServer, assert_complete, client, events, post_json};

fn reasonable(args: &[&str], dir: &Path) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_reasonable"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Every `<text>`'s content with its x and y attributes.
fn texts(doc: &roxmltree::Document<'_>) -> Vec<(String, f64, f64)> {
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| {
            let attr = |a: &str| {
                n.attribute(a)
                    .and_then(|v| v.parse().ok())
                    .unwrap_or(f64::NAN)
            };
            (
                n.text().unwrap_or_default().trim().to_owned(),
                attr("x"),
                attr("y"),
            )
        })
        .collect()
}

/// The horizontal axis's pixel of a data value, from its tick labels: the numeric texts on
/// the lowest row of numbers, centred under their ticks.
fn x_pixel(texts: &[(String, f64, f64)], value: f64) -> f64 {
    let numbers: Vec<(f64, f64, f64)> = texts
        .iter()
        .filter_map(|(t, x, y)| t.parse::<f64>().ok().map(|v| (v, *x, *y)))
        .collect();
    let row = numbers
        .iter()
        .map(|n| n.2)
        .fold(f64::NEG_INFINITY, f64::max);
    let ticks: Vec<&(f64, f64, f64)> = numbers.iter().filter(|n| n.2 == row).collect();
    assert!(ticks.len() >= 3, "{ticks:?}");
    let (a, b) = (ticks[0], ticks[ticks.len() - 1]);
    a.1 + (value - a.0) * (b.1 - a.1) / (b.0 - a.0)
}

/// A PNG's width, height and RGBA pixels, decoded in full.
fn decode_png(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().expect("a PNG header");
    let mut pixels = vec![0; reader.output_buffer_size().expect("size")];
    let info = reader.next_frame(&mut pixels).expect("the PNG decodes");
    assert_eq!(info.color_type, png::ColorType::Rgba, "RGBA");
    pixels.truncate(info.buffer_size());
    (info.width, info.height, pixels)
}

#[test]
fn the_figures_show_the_run_its_thresholds_and_its_replan_where_it_was() {
    let dir = tempfile::tempdir().expect("tmp");
    let p = dir.path();
    reasonable(&["run", "--quiet", "--out", "sup"], p);
    reasonable(&["run", "--quiet", "--baseline", "--out", "base"], p);
    let printed = reasonable(&["plot", "sup", "--compare", "base", "--out", "fig"], p);
    assert_eq!(
        String::from_utf8_lossy(&printed.stdout),
        "wrote fig/{trajectory.svg, trajectory.png, scores.svg, scores.png, speed.svg, \
         speed.png, lateral.svg, lateral.png}\n"
    );
    // Each PNG decodes, to twice the SVG's 900 x 420, and is not blank; a second drawing of
    // the same runs gives the same bytes (the font is embedded, not the machine's).
    reasonable(&["plot", "sup", "--compare", "base", "--out", "again"], p);
    for name in ["trajectory", "scores", "speed", "lateral"] {
        let bytes = std::fs::read(p.join(format!("fig/{name}.png"))).expect("png");
        let (width, height, pixels) = decode_png(&bytes);
        assert_eq!((width, height), (1800, 840), "{name}.png");
        let distinct: std::collections::BTreeSet<&[u8]> = pixels.chunks(4).collect();
        assert!(
            distinct.len() > 20,
            "{name}.png has {} colours",
            distinct.len()
        );
        for ext in ["png", "svg"] {
            let again = std::fs::read(p.join(format!("again/{name}.{ext}"))).expect("again");
            let first = std::fs::read(p.join(format!("fig/{name}.{ext}"))).expect("first");
            assert!(first == again, "{name}.{ext} differs on a second drawing");
        }
    }
    let replan: serde_json::Value = serde_json::from_str(
        std::fs::read_to_string(p.join("sup/replans.jsonl"))
            .expect("replans")
            .lines()
            .next()
            .expect("the paper's run replans"),
    )
    .expect("json");
    let t = replan["t_s"].as_f64().expect("t_s");
    let label = format!("replan 1 at {t:.1} s");
    for (name, wanted) in [
        (
            "scores",
            vec![
                "time (s)",
                "score",
                "driver, supervised",
                "driver, baseline",
                "cyclist[c1], supervised",
                "replan",
                "threshold 0.70 (policymaker, cyclist[c1], driver)",
                label.as_str(),
            ],
        ),
        (
            "trajectory",
            vec![
                "along the road, y (m)",
                "across the road, x (m)",
                "centre line",
                "ego path (rear axle), supervised",
                "ego path (rear axle), baseline",
                "agent c1",
                "new plan",
            ],
        ),
        (
            "speed",
            vec![
                "time (s)",
                "speed (km/h)",
                "supervised",
                "baseline",
                label.as_str(),
            ],
        ),
        (
            "lateral",
            vec![
                "lateral deviation from the lane centre (m)",
                "supervised",
                "baseline",
            ],
        ),
    ] {
        let svg = std::fs::read_to_string(p.join(format!("fig/{name}.svg"))).expect("svg");
        let doc = roxmltree::Document::parse(&svg).unwrap_or_else(|e| panic!("{name}.svg: {e}"));
        assert_eq!(doc.root_element().tag_name().name(), "svg");
        let all = texts(&doc);
        for w in wanted {
            assert!(
                all.iter().any(|(t, ..)| t == w),
                "{name}.svg has no text {w:?}: {:?}",
                all.iter().map(|t| &t.0).collect::<Vec<_>>()
            );
        }
        if name == "scores" {
            // The replan's vertical line is at the replan's time on the time axis.
            let marker: Vec<f64> = doc
                .descendants()
                .filter(|n| n.has_tag_name("polyline") && n.attribute("stroke") == Some("#C81E1E"))
                .filter_map(|n| {
                    let pts: Vec<(f64, f64)> = n
                        .attribute("points")?
                        .split_whitespace()
                        .filter_map(|xy| {
                            let (x, y) = xy.split_once(',')?;
                            Some((x.parse().ok()?, y.parse().ok()?))
                        })
                        .collect();
                    // Vertical: the same x, top to bottom of the plot (not the legend's swatch).
                    (pts.len() == 2 && pts[0].0 == pts[1].0 && (pts[0].1 - pts[1].1).abs() > 100.0)
                        .then_some(pts[0].0)
                })
                .collect();
            assert_eq!(marker.len(), 1, "one replan line");
            let expected = x_pixel(&all, t);
            assert!(
                (marker[0] - expected).abs() <= 1.5,
                "{} vs {expected}",
                marker[0]
            );
        }
        if name == "trajectory" {
            // The replan's dot is at the ego's position along the road when it replanned.
            let steps = std::fs::read_to_string(p.join("sup/steps.jsonl")).expect("steps");
            let step = replan["step"].as_u64().expect("step") as usize;
            let at: serde_json::Value =
                serde_json::from_str(steps.lines().nth(step).expect("the step")).expect("json");
            let y = at["ego"]["y_m"].as_f64().expect("y");
            let dot: Vec<f64> = doc
                .descendants()
                .filter(|n| n.has_tag_name("circle") && n.attribute("fill") == Some("#C81E1E"))
                .filter_map(|n| n.attribute("cx")?.parse().ok())
                .collect();
            assert_eq!(dot.len(), 1, "one replan dot");
            let expected = x_pixel(&all, y);
            assert!((dot[0] - expected).abs() <= 1.5, "{} vs {expected}", dot[0]);
        }
    }
}

/// A small sweep of the paper's experiment: two thresholds, two cyclist speeds, two
/// repetitions, a time limit that one point's run does not reach the goal within.
const SWEEP: &str = r#"
modes = ["supervised"]
repetitions = 2

[set]
"time.limit_s" = 20

[grid]
"driver.threshold" = [0.5, 0.9]
"agents.c1.speed_kmh" = [3, 5]
"#;

/// The texts equal to `label` that are axis ticks: the lowest one (x axis) or the leftmost
/// (y axis).
fn tick(texts: &[(String, f64, f64)], label: &str, x_axis: bool) -> (f64, f64) {
    let found: Vec<(f64, f64)> = texts
        .iter()
        .filter(|(t, ..)| t == label)
        .map(|(_, x, y)| (*x, *y))
        .collect();
    assert!(!found.is_empty(), "no tick {label:?}");
    let pick = |a: &(f64, f64), b: &(f64, f64)| {
        if x_axis {
            a.1.total_cmp(&b.1)
        } else {
            b.0.total_cmp(&a.0)
        }
    };
    found.into_iter().max_by(pick).expect("a tick")
}

#[test]
fn a_sweeps_heat_map_holds_each_cells_mean_and_count_and_shows_missing_cells() {
    let dir = tempfile::tempdir().expect("tmp");
    let p = dir.path();
    std::fs::write(p.join("sweep.toml"), SWEEP).expect("write");
    reasonable(&["sweep", "sweep.toml", "--quiet", "--out", "sw"], p);
    let printed = reasonable(&["plot", "sw", "--out", "fig"], p);
    let printed = String::from_utf8_lossy(&printed.stdout).into_owned();
    for name in [
        "heatmap-time_to_goal_s.svg",
        "heatmap-time_to_goal_s.png",
        "lines-time_to_goal_s.svg",
        "heatmap-min_clearance_m.svg",
        "heatmap-replanned.svg",
        "lines-entered_oncoming.png",
    ] {
        assert!(printed.contains(name), "{name} not in {printed}");
    }

    // The expected cells, from the rows: (threshold, speed) -> the runs' times to goal.
    let mut reader = csv::Reader::from_path(p.join("sw/runs.csv")).expect("runs.csv");
    let header: Vec<String> = reader
        .headers()
        .expect("header")
        .iter()
        .map(String::from)
        .collect();
    let col = |name: &str| header.iter().position(|h| h == name).expect(name);
    let (th, sp, ttg) = (
        col("driver.threshold"),
        col("agents.c1.speed_kmh"),
        col("time_to_goal_s"),
    );
    let mut cells: std::collections::BTreeMap<(String, String), Vec<f64>> = Default::default();
    let mut runs = 0;
    for row in reader.records() {
        let row = row.expect("row");
        runs += 1;
        let entry = cells
            .entry((row[th].to_owned(), row[sp].to_owned()))
            .or_default();
        if let Ok(t) = row[ttg].parse::<f64>() {
            entry.push(t);
        }
    }
    assert_eq!(runs, 8);
    let missing: Vec<_> = cells.iter().filter(|(_, v)| v.is_empty()).collect();
    assert_eq!(
        missing.len(),
        1,
        "one point does not reach the goal in 20 s: {cells:?}"
    );

    let svg = std::fs::read_to_string(p.join("fig/heatmap-time_to_goal_s.svg")).expect("svg");
    let doc = roxmltree::Document::parse(&svg).expect("the heat map parses");
    let all = texts(&doc);
    for wanted in [
        "mean time to goal (s)",
        "driver.threshold (score, no unit)",
        "agents.c1.speed_kmh (km/h)",
        "supervised",
        "grey: missing",
    ] {
        assert!(
            all.iter().any(|(t, ..)| t == wanted),
            "no text {wanted:?}: {:?}",
            all.iter().map(|t| &t.0).collect::<Vec<_>>()
        );
    }
    // Each cell's label sits where its speed (across: the first swept key, alphabetically)
    // and threshold (up) ticks meet.
    for ((threshold, speed), times) in &cells {
        let (x, _) = tick(&all, speed, true);
        let (_, y) = tick(&all, threshold, false);
        let label = all
            .iter()
            .filter(|(t, ..)| t.contains("(n=") || t == "missing")
            .find(|(_, tx, ty)| (tx - x).abs() < 2.0 && (ty - y).abs() < 2.0)
            .unwrap_or_else(|| panic!("no cell label at ({x}, {y}) for {threshold}, {speed}"));
        let expected = if times.is_empty() {
            "missing".to_owned()
        } else {
            let mean = times.iter().sum::<f64>() / times.len() as f64;
            format!("{mean:.2} (n={})", times.len())
        };
        assert_eq!(label.0, expected, "the cell {threshold}, {speed}");
    }

    // Not a swept key: refused, naming the swept ones.
    let out = Command::new(env!("CARGO_BIN_EXE_reasonable"))
        .args(["plot", "sw", "--x", "driver.t_th", "--out", "fig2"])
        .current_dir(p)
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(
            "`driver.t_th` is not a swept key: one of agents.c1.speed_kmh, driver.threshold"
        ) || err.contains(
            "`driver.t_th` is not a swept key: one of driver.threshold, agents.c1.speed_kmh"
        ),
        "{err}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn over_http_a_runs_figures_are_the_bytes_the_command_line_draws() {
    let dir = tempfile::tempdir().expect("tmp");
    let p = dir.path().to_owned();
    let cli = p.clone();
    // The same scenario file for both (the service stores the text it was sent).
    let scenario = crate::support::repo().join("scenarios/cyclist_overtake.toml");
    let file = scenario.display().to_string();
    tokio::task::spawn_blocking(move || {
        let s = file.as_str();
        reasonable(&["run", s, "--quiet", "--out", "sup"], &cli);
        reasonable(&["run", s, "--quiet", "--baseline", "--out", "base"], &cli);
        reasonable(&["plot", "sup", "--scenario", s, "--out", "alone"], &cli);
        let both = [
            "plot",
            "sup",
            "--compare",
            "base",
            "--scenario",
            s,
            "--out",
            "both",
        ];
        reasonable(&both, &cli);
    })
    .await
    .expect("the command line");

    let server = TestServer::start().await;
    let http = client();
    let mut ids = Vec::new();
    for mode in ["supervised", "baseline"] {
        let created = post_json(
            &http,
            server.url("/v1/runs"),
            &serde_json::json!({
                "scenario": std::fs::read_to_string(&scenario).expect("the scenario"),
                "mode": mode,
                "pace": "max",
            }),
        )
        .await;
        let id = created["id"].as_u64().expect("id");
        let stream = events(
            &http,
            &server.url(&format!("/v1/runs/{id}/events")),
            None,
            None,
        )
        .await;
        assert_complete(&stream);
        ids.push(id);
    }
    let (sup, base) = (ids[0], ids[1]);
    for name in ["trajectory", "scores", "speed", "lateral"] {
        for (query, cli_dir) in [
            (String::new(), "alone"),
            (format!("?compare={base}"), "both"),
        ] {
            for (ext, content_type) in [("svg", "image/svg+xml"), ("png", "image/png")] {
                let url = server.url(&format!("/v1/runs/{sup}/figures/{name}.{ext}{query}"));
                let response = http.get(&url).send().await.expect("get");
                assert_eq!(response.status(), 200, "{url}");
                assert_eq!(response.headers()["content-type"], content_type, "{url}");
                let body = response.bytes().await.expect("body");
                let file = std::fs::read(p.join(format!("{cli_dir}/{name}.{ext}"))).expect("cli");
                assert!(
                    body[..] == file[..],
                    "{url} differs from {cli_dir}/{name}.{ext}"
                );
            }
        }
    }
    // A name that is not a figure, an extension that is not SVG or PNG: 404, problem+json.
    for bad in ["velocity.svg", "scores.pdf"] {
        let url = server.url(&format!("/v1/runs/{sup}/figures/{bad}"));
        let response = http.get(&url).send().await.expect("get");
        assert_eq!(response.status(), 404, "{bad}");
        assert_eq!(
            response.headers()["content-type"],
            "application/problem+json"
        );
        let problem: serde_json::Value = response.json().await.expect("json");
        assert_eq!(problem["type"], "/docs#problem-not-found");
        let detail = problem["detail"].as_str().expect("detail");
        assert!(detail.contains(bad), "{detail}");
    }
    // No such run, to draw or to compare with.
    for url in [
        "/v1/runs/999/figures/scores.svg".to_owned(),
        format!("/v1/runs/{sup}/figures/scores.svg?compare=999"),
    ] {
        let response = http.get(server.url(&url)).send().await.expect("get");
        assert_eq!(response.status(), 404, "{url}");
    }
    let response = http
        .get(server.url(&format!("/v1/runs/{sup}/figures/scores.svg?compare=x")))
        .send()
        .await
        .expect("get");
    assert_eq!(response.status(), 400);
    server.stop().await;
}

#[test]
fn a_run_made_with_a_road_override_is_drawn_on_its_own_road() {
    let dir = tempfile::tempdir().expect("tmp");
    let p = dir.path();
    // The same road twice: by an override recorded in the summary, and by the file.
    let paper =
        std::fs::read_to_string(crate::support::repo().join("scenarios/cyclist_overtake.toml"))
            .expect("the paper's scenario");
    let wide = paper.replace("lane_width_m = 4.0", "lane_width_m = 4.5");
    assert_ne!(wide, paper);
    // As in a checkout: the scenario names its stakeholder files `../stakeholders/*`.
    std::fs::create_dir_all(p.join("scenarios")).expect("mkdir");
    std::fs::create_dir_all(p.join("stakeholders")).expect("mkdir");
    for who in ["policymaker", "cyclist", "driver"] {
        let file = format!("stakeholders/{who}.reasons");
        std::fs::copy(crate::support::repo().join(&file), p.join(&file)).expect("copy");
    }
    std::fs::write(p.join("scenarios/wide.toml"), wide).expect("write");
    std::fs::write(p.join("scenarios/paper.toml"), &paper).expect("write");
    let set = [
        "run",
        "scenarios/paper.toml",
        "--quiet",
        "--set",
        "road.lane_width_m=4.5",
        "--out",
        "set",
    ];
    reasonable(&set, p);
    reasonable(
        &["run", "scenarios/wide.toml", "--quiet", "--out", "file"],
        p,
    );
    reasonable(
        &[
            "plot",
            "set",
            "--scenario",
            "scenarios/paper.toml",
            "--out",
            "set-fig",
        ],
        p,
    );
    reasonable(
        &[
            "plot",
            "file",
            "--scenario",
            "scenarios/wide.toml",
            "--out",
            "file-fig",
        ],
        p,
    );
    for name in ["trajectory", "lateral"] {
        let read =
            |d: &str| std::fs::read_to_string(p.join(format!("{d}/{name}.svg"))).expect("svg");
        // Drawn on the file's 4.0 m lanes, the lateral deviation would be 0.25 m off.
        assert!(
            read("set-fig") == read("file-fig"),
            "{name}: the override's road is the file's"
        );
    }
}
