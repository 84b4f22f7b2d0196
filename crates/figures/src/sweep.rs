//! The figures of a sweep: for each metric, a heat map over two swept keys (one panel per
//! mode, a colour bar) and lines of the metric against the first key, one line per value of
//! the second key and mode. Repetitions of a point are aggregated: the mean of the runs that
//! have a value, and their count; a cell with no value (no run, or no run that has one, such
//! as a time to goal where none reached it) is drawn grey and labelled `missing`.

use std::collections::BTreeMap;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::panels::{STAKEHOLDERS, legend_line};
use crate::{FigureError, SIZE};

/// The metrics drawn when none is asked for: the time to goal, the least body clearance, the
/// share of runs that replanned and the share that entered the oncoming lane (overtook).
pub const DEFAULT_METRICS: [&str; 4] = [
    "time_to_goal_s",
    "min_clearance_m",
    "replanned",
    "entered_oncoming",
];

/// A sweep's rows as its `runs.csv` holds them, and the swept keys (`sweep.json`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SweepTable {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<String>>,
    /// The swept keys, in column order.
    pub keys: Vec<String>,
}

/// What to draw: the keys across (`x`) and up (`y`), default the first two swept keys, and
/// the metrics, default [`DEFAULT_METRICS`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SweepOptions {
    pub x: Option<String>,
    pub y: Option<String>,
    pub metrics: Vec<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SweepFigureKind {
    Heatmap,
    Lines,
}

/// One figure of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepFigure {
    /// The file name without its extension: `heatmap-time_to_goal_s`, `lines-replanned`.
    pub name: String,
    pub kind: SweepFigureKind,
    pub metric: String,
    pub svg: String,
}

/// A metric's value in one row: a number, a share (`true`/`false` as 1/0) or nothing.
#[derive(Debug, Clone)]
enum Metric {
    Column(usize),
    /// 1 when the column is above zero.
    Positive(usize),
}

impl SweepTable {
    fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    fn cell(&self, row: usize, column: usize) -> &str {
        self.rows[row].get(column).map_or("", |c| c.as_str())
    }

    fn metric(&self, name: &str) -> Result<Metric, FigureError> {
        let derived = match name {
            "replanned" => Some("replans"),
            "entered_oncoming" => Some("max_oncoming_intrusion_m"),
            _ => None,
        };
        if let Some(column) = derived {
            return self.column(column).map(Metric::Positive).ok_or_else(|| {
                FigureError::new(format!(
                    "`{name}` needs the column `{column}`, which is missing"
                ))
            });
        }
        let Some(c) = self.column(name) else {
            return Err(FigureError::new(format!(
                "no metric `{name}`: one of replanned, entered_oncoming, or a column of numbers \
                 or true/false ({})",
                self.numeric_columns().join(", ")
            )));
        };
        if (0..self.rows.len()).any(|r| value(self.cell(r, c)).is_err()) {
            return Err(FigureError::new(format!(
                "the column `{name}` is not numbers or true/false: one of replanned, \
                 entered_oncoming, {}",
                self.numeric_columns().join(", ")
            )));
        }
        Ok(Metric::Column(c))
    }

    fn numeric_columns(&self) -> Vec<String> {
        (0..self.columns.len())
            .filter(|&c| !self.keys.contains(&self.columns[c]))
            .filter(|&c| (0..self.rows.len()).all(|r| value(self.cell(r, c)).is_ok()))
            .map(|c| self.columns[c].clone())
            .collect()
    }

    fn metric_value(&self, metric: &Metric, row: usize) -> Option<f64> {
        match *metric {
            Metric::Column(c) => value(self.cell(row, c)).ok().flatten(),
            Metric::Positive(c) => value(self.cell(row, c))
                .ok()
                .flatten()
                .map(|v| f64::from(u8::from(v > 0.0))),
        }
    }
}

/// A cell's value: empty is none, `true`/`false` is 1/0, else a number.
fn value(cell: &str) -> Result<Option<f64>, ()> {
    match cell {
        "" => Ok(None),
        "true" => Ok(Some(1.0)),
        "false" => Ok(Some(0.0)),
        _ => cell.parse().map(Some).map_err(|_| ()),
    }
}

/// The unit a key's or column's name carries (docs/sweeps.md), in words.
fn unit(name: &str) -> Option<&'static str> {
    const UNITS: [(&str, &str); 8] = [
        ("_deg_per_s", "deg/s"),
        ("_mps2", "m/s²"),
        ("_kmh", "km/h"),
        ("_mps", "m/s"),
        ("_deg", "deg"),
        ("_rad", "rad"),
        ("_m", "m"),
        ("_s", "s"),
    ];
    UNITS
        .iter()
        .find(|(suffix, _)| name.ends_with(suffix))
        .map(|(_, u)| *u)
}

/// A swept key on an axis: its name and unit.
fn key_label(key: &str) -> String {
    match unit(key) {
        Some(u) => format!("{key} ({u})"),
        None if key.ends_with(".threshold") => format!("{key} (score, no unit)"),
        None => key.to_owned(),
    }
}

/// What a metric's value is, with its unit.
fn metric_label(metric: &str, table: &SweepTable) -> String {
    match metric {
        "replanned" => "share of runs that replanned".to_owned(),
        "entered_oncoming" => "share of runs that entered the oncoming lane".to_owned(),
        "time_to_goal_s" => "mean time to goal (s)".to_owned(),
        "min_clearance_m" => "mean least body clearance (m)".to_owned(),
        _ => {
            let boolean = table.column(metric).is_some_and(|c| {
                (0..table.rows.len()).all(|r| matches!(table.cell(r, c), "true" | "false" | ""))
            });
            match unit(metric) {
                _ if boolean => format!("share of runs with {metric}"),
                Some(u) => format!("mean {metric} ({u})"),
                None => format!("mean {metric}"),
            }
        }
    }
}

/// A key's distinct values in order: numerically when all are numbers.
fn levels(table: &SweepTable, column: usize) -> Vec<String> {
    let mut values: Vec<String> = Vec::new();
    for r in 0..table.rows.len() {
        let v = table.cell(r, column);
        if !values.iter().any(|x| x == v) {
            values.push(v.to_owned());
        }
    }
    let numbers: Option<Vec<f64>> = values.iter().map(|v| v.parse().ok()).collect();
    match numbers {
        Some(n) => {
            let mut both: Vec<(f64, String)> = n.into_iter().zip(values).collect();
            both.sort_by(|a, b| a.0.total_cmp(&b.0));
            both.into_iter().map(|(_, v)| v).collect()
        }
        None => {
            values.sort();
            values
        }
    }
}

/// The mean of a cell's values and their count.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Cell {
    mean: f64,
    count: usize,
}

/// A metric over the grid: per mode, per (x level, y level), the cell.
struct Grid {
    modes: Vec<String>,
    xs: Vec<String>,
    /// A single empty level when there is no second key.
    ys: Vec<String>,
    cells: BTreeMap<(usize, usize, usize), Cell>,
}

impl Grid {
    fn of(table: &SweepTable, x: usize, y: Option<usize>, metric: &Metric) -> Grid {
        let mode_column = table.column("mode");
        let modes = match mode_column {
            Some(m) => {
                let mut modes: Vec<String> = Vec::new();
                for r in 0..table.rows.len() {
                    let v = table.cell(r, m);
                    if !modes.iter().any(|x| x == v) {
                        modes.push(v.to_owned());
                    }
                }
                modes
            }
            None => vec![String::new()],
        };
        let xs = levels(table, x);
        let ys = y.map_or_else(|| vec![String::new()], |y| levels(table, y));
        let mut sums: BTreeMap<(usize, usize, usize), (f64, usize)> = BTreeMap::new();
        for r in 0..table.rows.len() {
            let place = |levels: &[String], c: Option<usize>| {
                c.map_or(Some(0), |c| {
                    levels.iter().position(|l| l == table.cell(r, c))
                })
            };
            let (Some(m), Some(i), Some(j)) = (
                place(&modes, mode_column),
                place(&xs, Some(x)),
                place(&ys, y),
            ) else {
                continue;
            };
            if let Some(v) = table.metric_value(metric, r) {
                let s = sums.entry((m, i, j)).or_insert((0.0, 0));
                s.0 += v;
                s.1 += 1;
            }
        }
        let cells = sums
            .into_iter()
            .map(|(k, (sum, count))| {
                (
                    k,
                    Cell {
                        mean: sum / count as f64,
                        count,
                    },
                )
            })
            .collect();
        Grid {
            modes,
            xs,
            ys,
            cells,
        }
    }

    fn range(&self) -> (f64, f64) {
        let (lo, hi) = self
            .cells
            .values()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), c| {
                (lo.min(c.mean), hi.max(c.mean))
            });
        if lo > hi {
            (0.0, 1.0)
        } else if hi - lo < 1e-9 {
            (lo - 0.5, hi + 0.5)
        } else {
            (lo, hi)
        }
    }
}

/// The figures of `table`: for each metric a heat map (when two keys are swept) and lines
/// (when the first key's values are numbers).
pub fn sweep_figures(
    table: &SweepTable,
    options: &SweepOptions,
) -> Result<Vec<SweepFigure>, FigureError> {
    if table.rows.is_empty() {
        return Err(FigureError::new("the sweep has no row to draw"));
    }
    let key = |name: &str| {
        if !table.keys.iter().any(|k| k == name) {
            return Err(FigureError::new(format!(
                "`{name}` is not a swept key: one of {}",
                table.keys.join(", ")
            )));
        }
        table
            .column(name)
            .ok_or_else(|| FigureError::new(format!("the rows have no column `{name}`")))
    };
    let x_name = match (&options.x, table.keys.first()) {
        (Some(x), _) => x.clone(),
        (None, Some(first)) => first.clone(),
        (None, None) => return Err(FigureError::new("the sweep has no swept key")),
    };
    let y_name = match &options.y {
        Some(y) => Some(y.clone()),
        None => table.keys.iter().find(|k| **k != x_name).cloned(),
    };
    if y_name.as_deref() == Some(x_name.as_str()) {
        return Err(FigureError::new(format!(
            "`--x` and `--y` are both `{x_name}`: two different swept keys are needed"
        )));
    }
    let x = key(&x_name)?;
    let y = y_name.as_deref().map(key).transpose()?;
    let metrics: Vec<String> = if options.metrics.is_empty() {
        DEFAULT_METRICS.iter().map(|m| (*m).to_owned()).collect()
    } else {
        options.metrics.clone()
    };
    let mut out = Vec::new();
    let e = |e: DrawingAreaErrorKind<std::io::Error>| FigureError::new(e.to_string());
    for name in &metrics {
        let metric = table.metric(name)?;
        let grid = Grid::of(table, x, y, &metric);
        let label = metric_label(name, table);
        let stem = file_stem(name);
        if let Some(y_name) = &y_name {
            let mut svg = String::new();
            heatmap(&mut svg, &grid, &x_name, y_name, &label).map_err(e)?;
            out.push(SweepFigure {
                name: format!("heatmap-{stem}"),
                kind: SweepFigureKind::Heatmap,
                metric: name.clone(),
                svg,
            });
        }
        if grid.xs.iter().all(|v| v.parse::<f64>().is_ok()) {
            let mut svg = String::new();
            lines(&mut svg, &grid, &x_name, y_name.as_deref(), &label).map_err(e)?;
            out.push(SweepFigure {
                name: format!("lines-{stem}"),
                kind: SweepFigureKind::Lines,
                metric: name.clone(),
                svg,
            });
        }
    }
    Ok(out)
}

/// A metric's name as part of a file name (`min_score.cyclist[c1]` → `min_score.cyclist_c1_`).
fn file_stem(metric: &str) -> String {
    metric
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// The colour of `t` in [0, 1]: a sequential scale from pale yellow to dark blue, light
/// for low values.
fn colour(t: f64) -> RGBColor {
    const STOPS: [(u8, u8, u8); 5] = [
        (255, 255, 204),
        (161, 218, 180),
        (65, 182, 196),
        (44, 127, 184),
        (37, 52, 148),
    ];
    let t = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f64;
    let mix = |a: u8, b: u8| (f64::from(a) + f * (f64::from(b) - f64::from(a))).round() as u8;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

const MISSING: RGBColor = RGBColor(210, 210, 210);
const PANEL_W: u32 = 430;
const BAR_W: u32 = 150;
const HEAT_H: u32 = 460;

/// A heat map's size: a panel per mode and the colour bar.
fn heatmap_size(modes: usize) -> (u32, u32) {
    (PANEL_W * modes.max(1) as u32 + BAR_W, HEAT_H)
}

type Drawn = Result<(), DrawingAreaErrorKind<std::io::Error>>;

fn heatmap(svg: &mut String, grid: &Grid, x_name: &str, y_name: &str, label: &str) -> Drawn {
    let size = heatmap_size(grid.modes.len());
    let root = SVGBackend::with_string(svg, size).into_drawing_area();
    root.fill(&WHITE)?;
    let (title, body) = root.split_vertically(34);
    title.draw(&Text::new(
        label.to_owned(),
        (size.0 as i32 / 2, 17),
        ("sans-serif", 19)
            .into_font()
            .color(&BLACK)
            .pos(Pos::new(HPos::Center, VPos::Center)),
    ))?;
    let (panels, bar) = body.split_horizontally((size.0 - BAR_W) as i32);
    let (lo, hi) = grid.range();
    let (nx, ny) = (grid.xs.len() as i32, grid.ys.len() as i32);
    let areas = panels.split_evenly((1, grid.modes.len().max(1)));
    let centred = Pos::new(HPos::Center, VPos::Center);
    for (m, area) in areas.iter().enumerate() {
        let mut chart = ChartBuilder::on(area)
            .caption(grid.modes[m].clone(), ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d(
                (0..(nx - 1).max(1)).into_segmented(),
                (0..(ny - 1).max(1)).into_segmented(),
            )?;
        let name = |levels: &[String], v: &SegmentValue<i32>| match v {
            SegmentValue::CenterOf(i) => usize::try_from(*i)
                .ok()
                .and_then(|i| levels.get(i))
                .cloned()
                .unwrap_or_default(),
            _ => String::new(),
        };
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(grid.xs.len())
            .y_labels(grid.ys.len())
            .x_label_formatter(&|v| name(&grid.xs, v))
            .y_label_formatter(&|v| name(&grid.ys, v))
            .x_desc(key_label(x_name))
            .y_desc(key_label(y_name))
            .draw()?;
        for i in 0..nx {
            for j in 0..ny {
                let cell = grid.cells.get(&(m, i as usize, j as usize));
                let fill = cell.map_or(MISSING, |c| colour((c.mean - lo) / (hi - lo)));
                chart.draw_series(std::iter::once(Rectangle::new(
                    [
                        (SegmentValue::Exact(i), SegmentValue::Exact(j)),
                        (SegmentValue::Exact(i + 1), SegmentValue::Exact(j + 1)),
                    ],
                    fill.filled(),
                )))?;
                let (text, dark) = match cell {
                    Some(c) => (
                        format!("{:.2} (n={})", c.mean, c.count),
                        (c.mean - lo) / (hi - lo) > 0.55,
                    ),
                    None => ("missing".to_owned(), false),
                };
                let ink = if dark { WHITE } else { BLACK };
                chart.draw_series(std::iter::once(Text::new(
                    text,
                    (SegmentValue::CenterOf(i), SegmentValue::CenterOf(j)),
                    ("sans-serif", 12).into_font().color(&ink).pos(centred),
                )))?;
            }
        }
    }
    // The colour bar: the scale from the lowest mean to the highest, the metric's name.
    let mut chart = ChartBuilder::on(&bar)
        .margin_top(38)
        .margin_bottom(54)
        .margin_right(8)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..1.0, lo..hi)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(label)
        .draw()?;
    const STEPS: usize = 64;
    chart.draw_series((0..STEPS).map(|k| {
        let (a, b) = (k as f64 / STEPS as f64, (k + 1) as f64 / STEPS as f64);
        Rectangle::new(
            [(0.0, lo + a * (hi - lo)), (1.0, lo + b * (hi - lo))],
            colour((a + b) / 2.0).filled(),
        )
    }))?;
    bar.draw(&Text::new(
        "grey: missing",
        (10, HEAT_H as i32 - 34 - 24),
        ("sans-serif", 12).into_font(),
    ))?;
    root.present()?;
    Ok(())
}

fn lines(svg: &mut String, grid: &Grid, x_name: &str, y_name: Option<&str>, label: &str) -> Drawn {
    let root = SVGBackend::with_string(svg, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let xs: Vec<f64> = grid
        .xs
        .iter()
        .map(|v| v.parse().unwrap_or(f64::NAN))
        .collect();
    let (x0, x1) = (xs[0], xs[xs.len() - 1]);
    let pad_x = if x1 > x0 { 0.05 * (x1 - x0) } else { 0.5 };
    let (lo, hi) = grid.range();
    let pad = 0.1 * (hi - lo);
    let mut chart = ChartBuilder::on(&root)
        .caption(label, ("sans-serif", 19))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(x0 - pad_x..x1 + pad_x, lo - pad..hi + pad)?;
    chart
        .configure_mesh()
        .x_desc(key_label(x_name))
        .y_desc(label)
        .draw()?;
    let y_unit = y_name
        .and_then(unit)
        .map_or(String::new(), |u| format!(" {u}"));
    for (m, mode) in grid.modes.iter().enumerate() {
        for (j, y) in grid.ys.iter().enumerate() {
            let c = STAKEHOLDERS[j % STAKEHOLDERS.len()];
            let style = c.stroke_width(if m == 0 { 2 } else { 1 });
            // A missing cell breaks the line: consecutive values are joined, no others.
            let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
            for (i, x) in xs.iter().enumerate() {
                match grid.cells.get(&(m, i, j)) {
                    Some(cell) => {
                        if let Some(run) = runs.last_mut() {
                            run.push((*x, cell.mean));
                        }
                    }
                    None => runs.push(Vec::new()),
                }
            }
            let name = match y_name {
                Some(key) => format!("{key} = {y}{y_unit}"),
                None => "all runs".to_owned(),
            };
            let name = if mode.is_empty() {
                name
            } else {
                format!("{name}, {mode}")
            };
            let dashed = m % 2 == 1;
            let mut first = true;
            for points in runs.iter().filter(|r| !r.is_empty()) {
                let drawn = if dashed {
                    chart.draw_series(DashedLineSeries::new(points.clone(), 6, 4, style))?
                } else {
                    chart.draw_series(LineSeries::new(points.clone(), style))?
                };
                if first {
                    drawn.label(name.clone()).legend(legend_line(c, dashed));
                    first = false;
                }
                chart.draw_series(points.iter().map(|p| Circle::new(*p, 3, c.filled())))?;
            }
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> SweepTable {
        let rows = [
            ["supervised", "0.5", "3", "20", "1"],
            ["supervised", "0.5", "3", "22", "0"],
            ["supervised", "0.9", "3", "", "2"],
            ["supervised", "0.5", "8", "18", "1"],
        ];
        SweepTable {
            columns: [
                "mode",
                "driver.threshold",
                "speed_kmh",
                "time_to_goal_s",
                "replans",
            ]
            .map(String::from)
            .to_vec(),
            rows: rows.iter().map(|r| r.map(String::from).to_vec()).collect(),
            keys: vec!["driver.threshold".into(), "speed_kmh".into()],
        }
    }

    #[test]
    fn repetitions_are_averaged_with_their_count_and_an_empty_cell_is_missing() {
        let t = table();
        let grid = Grid::of(&t, 1, Some(2), &t.metric("time_to_goal_s").expect("metric"));
        assert_eq!(grid.xs, ["0.5", "0.9"]);
        assert_eq!(grid.ys, ["3", "8"]);
        let cell = |i, j| grid.cells.get(&(0, i, j)).copied();
        assert_eq!(
            cell(0, 0),
            Some(Cell {
                mean: 21.0,
                count: 2
            })
        );
        assert_eq!(cell(1, 0), None, "no run reached the goal: missing, not 0");
        assert_eq!(cell(1, 1), None, "no run at all");
        let replanned = Grid::of(&t, 1, Some(2), &t.metric("replanned").expect("metric"));
        let share = replanned.cells.get(&(0, 0, 0)).copied();
        assert_eq!(
            share,
            Some(Cell {
                mean: 0.5,
                count: 2
            })
        );
    }

    #[test]
    fn unknown_keys_and_metrics_name_what_there_is() {
        let t = table();
        let opts = |x: Option<&str>, m: &str| SweepOptions {
            x: x.map(String::from),
            y: None,
            metrics: vec![m.into()],
        };
        let e = sweep_figures(&t, &opts(Some("mode"), "replans")).expect_err("not swept");
        assert!(e.0.contains("one of driver.threshold, speed_kmh"), "{e}");
        let e = sweep_figures(&t, &opts(None, "mode")).expect_err("text");
        assert!(e.0.contains("not numbers"), "{e}");
        let e = sweep_figures(&t, &opts(None, "wall")).expect_err("unknown");
        assert!(e.0.contains("time_to_goal_s, replans"), "{e}");
        let figures = sweep_figures(&t, &opts(None, "replans")).expect("draws");
        let names: Vec<&str> = figures.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["heatmap-replans", "lines-replans"]);
    }

    #[test]
    fn units_come_from_the_names() {
        assert_eq!(
            key_label("agents.c1.speed_kmh"),
            "agents.c1.speed_kmh (km/h)"
        );
        assert_eq!(
            key_label("driver.threshold"),
            "driver.threshold (score, no unit)"
        );
        assert_eq!(key_label("driver.t_th"), "driver.t_th");
        assert_eq!(unit("a.max_accel_mps2"), Some("m/s²"));
        assert_eq!(file_stem("min_score.cyclist[c1]"), "min_score.cyclist_c1_");
    }
}
