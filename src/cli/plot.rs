//! `reasonable plot RUN_DIR [--compare OTHER_RUN_DIR] --out DIR`: the paper's panels of a run
//! as SVG (docs/figures.md): the road from above with the path followed, every agent, the
//! plans and the replan points; each stakeholder's score against time with its threshold and
//! the replans; the speed; the lateral deviation from the lane's centre.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use plotters::prelude::*;
use serde_json::Value;

use crate::cli::run::Inputs;

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// A run's directory (from `reasonable run --out`).
    #[arg(value_name = "RUN_DIR")]
    pub run: PathBuf,
    /// Another run of the same scenario, overlaid (e.g. the baseline).
    #[arg(long, value_name = "RUN_DIR")]
    pub compare: Option<PathBuf>,
    /// The scenario the runs are of, for the road. Default: the paper's experiment.
    #[arg(long, value_name = "SCENARIO")]
    pub scenario: Option<PathBuf>,
    /// Where to write trajectory.svg, scores.svg, speed.svg and lateral.svg.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// The figures' names, in the order written.
pub(crate) const FIGURES: [&str; 4] = ["trajectory", "scores", "speed", "lateral"];

/// The replans' colour: markers in every panel.
const REPLAN: RGBColor = RGBColor(200, 30, 30);
/// The runs' colours (the first run, the compared one) and the stakeholders'.
const RUNS: [RGBColor; 2] = [RGBColor(31, 119, 180), RGBColor(127, 127, 127)];
const STAKEHOLDERS: [RGBColor; 6] = [
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];
const SIZE: (u32, u32) = (900, 420);

/// One run as the figures need it.
#[derive(Debug)]
struct Run {
    label: String,
    /// (t, x, y, speed m/s)
    ego: Vec<(f64, f64, f64, f64)>,
    /// Each agent: id and (x, y) over time.
    agents: Vec<(String, Vec<(f64, f64)>)>,
    /// Each stakeholder: name, threshold and (t, score).
    scores: Vec<Scores>,
    /// Each replan: number, time, stakeholder, ego position, the new path.
    replans: Vec<Replan>,
}

/// A stakeholder's name, threshold and (t, score).
type Scores = (String, f64, Vec<(f64, f64)>);

#[derive(Debug)]
struct Replan {
    index: u64,
    t_s: f64,
    stakeholder: String,
    at: (f64, f64),
    new_path: Vec<(f64, f64)>,
}

pub(crate) fn run(args: Args) -> ExitCode {
    match plot(&args) {
        Ok(written) => {
            println!("wrote {}/{{{}}}", args.out.display(), written.join(", "));
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

fn plot(args: &Args) -> Result<Vec<String>, String> {
    let mut runs = vec![load(&args.run)?];
    if let Some(other) = &args.compare {
        runs.push(load(other)?);
        if runs[0].label == runs[1].label {
            runs[0].label = format!("{} ({})", runs[0].label, args.run.display());
            runs[1].label = format!("{} ({})", runs[1].label, other.display());
        }
    }
    let inputs = Inputs::load(args.scenario.as_deref(), &[])?;
    let settings = &inputs.scenario.road;
    let built = inputs.scenario.road();
    let road = RoadView {
        y_range_m: built.y_range_m(),
        drivable_x_m: built.drivable_x_m(),
        pavement_width_m: settings.pavement_width_m,
        centre_line_x_m: built.centre_line_x_m(),
        lane_width_m: settings.lane_width_m,
    };
    fs::create_dir_all(&args.out)
        .map_err(|e| format!("cannot create `{}`: {e}", args.out.display()))?;
    let e = |e: DrawingAreaErrorKind<std::io::Error>| e.to_string();
    let mut written = Vec::new();
    for name in FIGURES {
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
            root.fill(&WHITE).map_err(e)?;
            match name {
                "trajectory" => trajectory(&root, &runs, &road).map_err(e)?,
                "scores" => scores(&root, &runs).map_err(e)?,
                "speed" => {
                    series(&root, &runs, "speed", "speed (km/h)", |p| p.3 * 3.6).map_err(e)?
                }
                _ => {
                    let centre = road.centre_line_x_m + road.lane_width_m / 2.0;
                    series(
                        &root,
                        &runs,
                        "lateral deviation",
                        "lateral deviation from the lane centre (m)",
                        move |p| p.1 - centre,
                    )
                    .map_err(e)?
                }
            }
            root.present().map_err(e)?;
        }
        let file = format!("{name}.svg");
        let path = args.out.join(&file);
        fs::write(&path, svg).map_err(|e| format!("cannot write `{}`: {e}", path.display()))?;
        written.push(file);
    }
    Ok(written)
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;
type Drawn = Result<(), DrawingAreaErrorKind<std::io::Error>>;

fn legend_line(color: RGBColor, dashed: bool) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| {
        let style = color.stroke_width(if dashed { 1 } else { 2 });
        PathElement::new(vec![(x, y), (x + 20, y)], style)
    }
}

/// What the top view needs of the road.
#[derive(Debug)]
struct RoadView {
    y_range_m: (f64, f64),
    drivable_x_m: (f64, f64),
    pavement_width_m: f64,
    centre_line_x_m: f64,
    lane_width_m: f64,
}

fn trajectory(root: &Area<'_>, runs: &[Run], road: &RoadView) -> Drawn {
    let (y0, y1) = road.y_range_m;
    let (x0, x1) = road.drivable_x_m;
    let pad = road.pavement_width_m;
    let mut chart = ChartBuilder::on(root)
        .caption("The road from above", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(y0 - 2.0..y1 + 2.0, x0 - pad..x1 + pad)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("along the road, y (m)")
        .y_desc("across the road, x (m)")
        .draw()?;
    let grey = RGBColor(225, 225, 225);
    for (lo, hi) in [(x0 - pad, x0), (x1, x1 + pad)] {
        chart.draw_series(std::iter::once(Rectangle::new(
            [(y0, lo), (y1, hi)],
            grey.filled(),
        )))?;
    }
    let centre = road.centre_line_x_m;
    chart
        .draw_series(DashedLineSeries::new(
            vec![(y0, centre), (y1, centre)],
            6,
            4,
            BLACK.stroke_width(1),
        ))?
        .label("centre line")
        .legend(legend_line(BLACK, true));
    // The compared run first, under the first; then the agents, the plans, the replans.
    for (r, run) in runs.iter().enumerate().rev() {
        let color = RUNS[r.min(1)];
        chart
            .draw_series(LineSeries::new(
                run.ego.iter().map(|p| (p.2, p.1)),
                color.stroke_width(if r == 0 { 3 } else { 2 }),
            ))?
            .label(format!("ego path (rear axle), {}", run.label))
            .legend(legend_line(color, false));
    }
    for (a, (id, path)) in runs[0].agents.iter().enumerate() {
        let c = STAKEHOLDERS[(a + 1) % STAKEHOLDERS.len()];
        chart
            .draw_series(DashedLineSeries::new(
                path.iter().map(|p| (p.1, p.0)),
                3,
                3,
                c.stroke_width(3),
            ))?
            .label(format!("agent {id}"))
            .legend(legend_line(c, true));
    }
    for (i, rp) in runs[0].replans.iter().enumerate() {
        let plan = chart.draw_series(DashedLineSeries::new(
            rp.new_path.iter().map(|p| (p.1, p.0)),
            5,
            3,
            REPLAN.mix(0.7).stroke_width(1),
        ))?;
        if i == 0 {
            plan.label("new plan").legend(legend_line(REPLAN, true));
        }
        chart.draw_series(std::iter::once(Circle::new(
            (rp.at.1, rp.at.0),
            5,
            REPLAN.filled(),
        )))?;
        chart.draw_series(std::iter::once(Text::new(
            format!(
                "replan {} at {} s ({})",
                rp.index,
                fmt(rp.t_s),
                rp.stakeholder
            ),
            (rp.at.1, rp.at.0 + 0.6),
            ("sans-serif", 13).into_font().color(&REPLAN),
        )))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

fn t_range(runs: &[Run]) -> (f64, f64) {
    let end = runs
        .iter()
        .filter_map(|r| r.ego.last().map(|p| p.0))
        .fold(0.0_f64, f64::max);
    (0.0, end.max(0.1))
}

/// A vertical line at each replan of the first run, labelled `replan N`.
fn replan_lines<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    run: &Run,
    (lo, hi): (f64, f64),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    for (i, rp) in run.replans.iter().enumerate() {
        let series = chart.draw_series(LineSeries::new(
            vec![(rp.t_s, lo), (rp.t_s, hi)],
            REPLAN.stroke_width(1),
        ))?;
        if i == 0 {
            series.label("replan").legend(legend_line(REPLAN, false));
        }
        chart.draw_series(std::iter::once(Text::new(
            format!("replan {} at {} s", rp.index, fmt(rp.t_s)),
            (rp.t_s, hi),
            ("sans-serif", 13).into_font().color(&REPLAN),
        )))?;
    }
    Ok(())
}

fn scores(root: &Area<'_>, runs: &[Run]) -> Drawn {
    let (t0, t1) = t_range(runs);
    let mut chart = ChartBuilder::on(root)
        .caption("Each stakeholder's score", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(t0..t1, 0.0..1.1)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("score")
        .draw()?;
    let mut thresholds: Vec<(f64, Vec<&str>)> = Vec::new();
    for (s, (name, threshold, points)) in runs[0].scores.iter().enumerate() {
        let c = STAKEHOLDERS[s % STAKEHOLDERS.len()];
        chart
            .draw_series(LineSeries::new(points.iter().copied(), c.stroke_width(2)))?
            .label(format!("{name}, {}", runs[0].label))
            .legend(legend_line(c, false));
        if let Some(other) = runs.get(1)
            && let Some((_, _, p)) = other.scores.iter().find(|(n, _, _)| n == name)
        {
            chart
                .draw_series(DashedLineSeries::new(
                    p.iter().copied(),
                    5,
                    3,
                    c.stroke_width(1),
                ))?
                .label(format!("{name}, {}", other.label))
                .legend(legend_line(c, true));
        }
        match thresholds.iter_mut().find(|(t, _)| t == threshold) {
            Some((_, names)) => names.push(name),
            None => thresholds.push((*threshold, vec![name])),
        }
    }
    for (t, names) in &thresholds {
        chart.draw_series(DashedLineSeries::new(
            vec![(t0, *t), (t1, *t)],
            8,
            4,
            BLACK.stroke_width(1),
        ))?;
        chart.draw_series(std::iter::once(Text::new(
            format!("threshold {t:.2} ({})", names.join(", ")),
            (t0 + 0.01 * (t1 - t0), *t - 0.02),
            ("sans-serif", 13).into_font(),
        )))?;
    }
    replan_lines(&mut chart, &runs[0], (0.0, 1.05))?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// One value of the ego against time, every run overlaid.
fn series(
    root: &Area<'_>,
    runs: &[Run],
    title: &str,
    y_desc: &str,
    value: impl Fn(&(f64, f64, f64, f64)) -> f64,
) -> Drawn {
    let (t0, t1) = t_range(runs);
    let values: Vec<f64> = runs.iter().flat_map(|r| r.ego.iter().map(&value)).collect();
    let lo = values
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
        .min(0.0);
    let hi = values
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max)
        .max(lo + 0.1);
    let pad = 0.08 * (hi - lo);
    let mut chart = ChartBuilder::on(root)
        .caption(format!("The ego's {title}"), ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(t0..t1, lo - pad..hi + pad)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc(y_desc)
        .draw()?;
    for (r, run) in runs.iter().enumerate() {
        let color = RUNS[r.min(1)];
        chart
            .draw_series(LineSeries::new(
                run.ego.iter().map(|p| (p.0, value(p))),
                color.stroke_width(2),
            ))?
            .label(run.label.clone())
            .legend(legend_line(color, false));
    }
    replan_lines(&mut chart, &runs[0], (lo - pad, hi))?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

fn fmt(t: f64) -> String {
    format!("{t:.1}")
}

fn load(dir: &Path) -> Result<Run, String> {
    let read = |file: &str| {
        let path = dir.join(file);
        fs::read_to_string(&path).map_err(|e| format!("cannot read `{}`: {e}", path.display()))
    };
    let lines = |text: String, file: &str| -> Result<Vec<Value>, String> {
        text.lines()
            .filter(|l| !l.trim().is_empty())
            .enumerate()
            .map(|(i, l)| {
                serde_json::from_str(l)
                    .map_err(|e| format!("`{}/{file}` line {}: {e}", dir.display(), i + 1))
            })
            .collect()
    };
    let summary: Value = serde_json::from_str(&read("summary.json")?)
        .map_err(|e| format!("`{}/summary.json`: {e}", dir.display()))?;
    let steps = lines(read("steps.jsonl")?, "steps.jsonl")?;
    let replans = lines(read("replans.jsonl")?, "replans.jsonl")?;
    let num = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
    let mut run = Run {
        label: summary["mode"].as_str().unwrap_or("run").to_owned(),
        ego: Vec::new(),
        agents: Vec::new(),
        scores: Vec::new(),
        replans: Vec::new(),
    };
    for s in &steps {
        let t = num(&s["t_s"]);
        let e = &s["ego"];
        run.ego
            .push((t, num(&e["x_m"]), num(&e["y_m"]), num(&e["speed_mps"])));
        for a in s["agents"].as_array().into_iter().flatten() {
            let id = a["id"].as_str().unwrap_or_default();
            let i = match run.agents.iter().position(|(n, _)| n == id) {
                Some(i) => i,
                None => {
                    run.agents.push((id.to_owned(), Vec::new()));
                    run.agents.len() - 1
                }
            };
            run.agents[i].1.push((num(&a["x_m"]), num(&a["y_m"])));
        }
        for st in s["stakeholders"].as_array().into_iter().flatten() {
            let name = st["name"].as_str().unwrap_or_default();
            let i = match run.scores.iter().position(|(n, _, _)| n == name) {
                Some(i) => i,
                None => {
                    run.scores
                        .push((name.to_owned(), num(&st["threshold"]), Vec::new()));
                    run.scores.len() - 1
                }
            };
            run.scores[i].2.push((t, num(&st["score"])));
        }
    }
    for r in &replans {
        let step = r["step"].as_u64().unwrap_or_default() as usize;
        let at = steps.get(step).map_or((f64::NAN, f64::NAN), |s| {
            (num(&s["ego"]["x_m"]), num(&s["ego"]["y_m"]))
        });
        run.replans.push(Replan {
            index: r["index"].as_u64().unwrap_or_default(),
            t_s: num(&r["t_s"]),
            stakeholder: r["stakeholder"].as_str().unwrap_or_default().to_owned(),
            at,
            new_path: r["new_path"]
                .as_array()
                .into_iter()
                .flatten()
                .map(|p| (num(&p[0]), num(&p[1])))
                .collect(),
        });
    }
    if run.ego.is_empty() {
        return Err(format!("`{}/steps.jsonl` has no step", dir.display()));
    }
    Ok(run)
}
