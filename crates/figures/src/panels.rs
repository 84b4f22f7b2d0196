//! The paper's panels of a run, as SVG: the road from above with the path followed, every
//! agent, the plans and the replan points; each stakeholder's score against time with its
//! threshold and the replans; the speed; the lateral deviation from the lane's centre.

use plotters::prelude::*;

use crate::{FigureError, RoadView, Run, SIZE};

/// The figures of a run, in the order written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunFigure {
    Trajectory,
    Scores,
    Speed,
    Lateral,
}

impl RunFigure {
    pub const ALL: [RunFigure; 4] = [
        RunFigure::Trajectory,
        RunFigure::Scores,
        RunFigure::Speed,
        RunFigure::Lateral,
    ];

    /// Its file name without the extension (`trajectory`), also its name over HTTP.
    pub fn name(self) -> &'static str {
        match self {
            RunFigure::Trajectory => "trajectory",
            RunFigure::Scores => "scores",
            RunFigure::Speed => "speed",
            RunFigure::Lateral => "lateral",
        }
    }

    /// The figure called `name`, if any.
    pub fn parse(name: &str) -> Option<RunFigure> {
        RunFigure::ALL.into_iter().find(|f| f.name() == name)
    }
}

/// The replans' colour: markers in every panel.
const REPLAN: RGBColor = RGBColor(200, 30, 30);
/// The runs' colours (the first run, the compared one) and the stakeholders'.
const RUNS: [RGBColor; 2] = [RGBColor(31, 119, 180), RGBColor(127, 127, 127)];
pub(crate) const STAKEHOLDERS: [RGBColor; 6] = [
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];

/// `figure` of `runs` (the first solid, a second one, compared, dashed or grey) on `road`,
/// as an SVG document.
pub fn run_figure_svg(
    figure: RunFigure,
    runs: &[Run],
    road: &RoadView,
) -> Result<String, FigureError> {
    if runs.is_empty() {
        return Err(FigureError::new("no run to draw"));
    }
    let e = |e: DrawingAreaErrorKind<std::io::Error>| FigureError::new(e.to_string());
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        match figure {
            RunFigure::Trajectory => trajectory(&root, runs, road).map_err(e)?,
            RunFigure::Scores => scores(&root, runs).map_err(e)?,
            RunFigure::Speed => {
                series(&root, runs, "speed", "speed (km/h)", |p| p.3 * 3.6).map_err(e)?
            }
            RunFigure::Lateral => {
                let centre = road.centre_line_x_m + road.lane_width_m / 2.0;
                series(
                    &root,
                    runs,
                    "lateral deviation",
                    "lateral deviation from the lane centre (m)",
                    move |p| p.1 - centre,
                )
                .map_err(e)?
            }
        }
        root.present().map_err(e)?;
    }
    Ok(svg)
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;
type Drawn = Result<(), DrawingAreaErrorKind<std::io::Error>>;

pub(crate) fn legend_line(
    color: RGBColor,
    dashed: bool,
) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| {
        let style = color.stroke_width(if dashed { 1 } else { 2 });
        PathElement::new(vec![(x, y), (x + 20, y)], style)
    }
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
