//! `reasonable plot`: the figures of the paper's run against the baseline, through the real
//! binary. Each SVG parses, carries its axis labels, legend entries and threshold lines as
//! text, and its replan marker sits where the run replanned.

use std::path::Path;
use std::process::{Command, Output};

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

#[test]
fn the_figures_show_the_run_its_thresholds_and_its_replan_where_it_was() {
    let dir = tempfile::tempdir().expect("tmp");
    let p = dir.path();
    reasonable(&["run", "--quiet", "--out", "sup"], p);
    reasonable(&["run", "--quiet", "--baseline", "--out", "base"], p);
    let printed = reasonable(&["plot", "sup", "--compare", "base", "--out", "fig"], p);
    assert_eq!(
        String::from_utf8_lossy(&printed.stdout),
        "wrote fig/{trajectory.svg, scores.svg, speed.svg, lateral.svg}\n"
    );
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
