//! `GET /v1/runs/{id}/figures/{file}`: the paper's panels of a run held by the service, as
//! SVG or PNG: the figures `reasonable plot` writes (`reasonable-figures` draws both, from
//! the same public records), with `?compare={other_id}` overlaid.
//!
//! Drawing is heavy work (`heavy`: a turn is taken first); a figure of ended runs is
//! drawn once and served from a cache after that.

// `#[utoipa::path(params(T))]` expands to fully qualified paths to `T`.
#![allow(unused_qualifications)]

use std::collections::VecDeque;
use std::sync::{Mutex, MutexGuard};

use axum::body::Bytes;
use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use utoipa::{IntoParams, ToSchema};

use super::AppState;
use super::error::{ApiError, NO_STEPS_YET, NOT_FOUND, Problem};
use super::extract::{ApiPath, ApiQuery};
use crate::store::{RunId, StepsPage, Store, StoreError};
use reasonable_episode::scenario::Scenario;
use reasonable_figures::{RoadView, Run, RunBuilder, RunFigure, png_from_svg, run_figure_svg};
use reasonable_format::records::{ModeView, ReplanView, StepView};

/// Rows of the store read at a time: a run is never whole in memory as records, only as the
/// numbers a figure draws.
const STEPS_PAGE: u32 = 256;
/// And about this many bytes of stored data.
const STEPS_PAGE_BYTES: usize = 256 << 10;

/// The run to overlay.
#[derive(Debug, Clone, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct FigureParams {
    /// Another run's id, drawn with this one (dashed or grey), e.g. its baseline.
    #[param(value_type = Option<u64>, minimum = 0, maximum = 9_223_372_036_854_775_807_i64)]
    pub compare: Option<RunId>,
}

/// The bytes of figures the cache keeps (the oldest go first).
const FIGURE_CACHE_BYTES: usize = 32 << 20;

/// A drawn figure: the run, the compared run, which figure, the format.
type FigureKey = (RunId, Option<RunId>, RunFigure, Format);

/// Figures of ended runs, once drawn (a run still going is drawn afresh each time).
#[derive(Debug, Default)]
pub(super) struct FigureCache {
    entries: Mutex<VecDeque<(FigureKey, Bytes)>>,
}

impl FigureCache {
    fn lock(&self) -> MutexGuard<'_, VecDeque<(FigureKey, Bytes)>> {
        self.entries
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn get(&self, key: &FigureKey) -> Option<Bytes> {
        self.lock()
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, b)| b.clone())
    }

    fn insert(&self, key: FigureKey, bytes: Bytes) {
        if bytes.len() > FIGURE_CACHE_BYTES / 4 {
            return;
        }
        let mut entries = self.lock();
        entries.retain(|(k, _)| *k != key);
        entries.push_back((key, bytes));
        let mut total: usize = entries.iter().map(|(_, b)| b.len()).sum();
        while total > FIGURE_CACHE_BYTES {
            let Some((_, old)) = entries.pop_front() else {
                break;
            };
            total -= old.len();
        }
    }
}

/// A PNG image (the OpenAPI document's name for the bytes of `image/png`).
#[derive(Debug, ToSchema)]
#[schema(value_type = String, format = Binary)]
#[allow(
    dead_code,
    reason = "only named in the OpenAPI document; the bytes are sent as they are"
)]
pub(super) struct PngImage(Vec<u8>);

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Svg,
    Png,
}

/// `trajectory.svg` → the figure and the format; anything else is 404.
fn parse_file(file: &str) -> Result<(RunFigure, Format), ApiError> {
    let known = || {
        RunFigure::ALL
            .iter()
            .map(|f| f.name())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let shown: String = file.chars().take(60).collect();
    let (name, format) = match file.rsplit_once('.') {
        Some((name, "svg")) => (name, Format::Svg),
        Some((name, "png")) => (name, Format::Png),
        _ => {
            return Err(ApiError::new(
                NOT_FOUND,
                format!("no figure `{shown}`: a figure is NAME.svg or NAME.png"),
            ));
        }
    };
    let figure = RunFigure::parse(name).ok_or_else(|| {
        ApiError::new(
            NOT_FOUND,
            format!(
                "no figure `{shown}`: the figures are {} (.svg or .png)",
                known()
            ),
        )
    })?;
    Ok((figure, format))
}

/// A figure of a run, as SVG or PNG.
///
/// The paper's panels, the same figures `reasonable plot RUN_DIR` writes (docs/figures.md):
/// `trajectory` (the road from above: the path followed, every agent, the new plans and
/// where the car replanned), `scores` (each stakeholder's score against time, its threshold
/// and the replans), `speed` and `lateral` (deviation from the lane's centre). `file` is the
/// name and `.svg` (`image/svg+xml`) or `.png` (`image/png`, twice the SVG's size:
/// 1800 × 840 px). A run still going is drawn as far as its recorded steps go; one with no
/// step yet is a 409. The road is the run's own scenario's.
#[utoipa::path(
    get,
    path = "/v1/runs/{id}/figures/{file}",
    tag = "runs",
    params(
        ("id" = u64, Path, description = "The run's id"),
        ("file" = String, Path, description = "`trajectory`, `scores`, `speed` or `lateral`, then `.svg` or `.png`", example = "scores.svg"),
        FigureParams,
    ),
    responses(
        (status = 200, description = "The figure", content(
            (String = "image/svg+xml"),
            (PngImage = "image/png"),
        )),
        (status = 400, description = "A `compare` that is not an id", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such run (or compared run), or no such figure", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The run (or the compared one) has no step yet", body = Problem, content_type = "application/problem+json"),
    )
)]
pub(super) async fn run_figure(
    State(app): State<AppState>,
    ApiPath((id, file)): ApiPath<(RunId, String)>,
    ApiQuery(params): ApiQuery<FigureParams>,
) -> Result<Response, ApiError> {
    let (figure, format) = parse_file(&file)?;
    let content_type = match format {
        Format::Svg => "image/svg+xml",
        Format::Png => "image/png",
    };
    let mut ids = vec![id];
    ids.extend(params.compare);
    let mut rows = Vec::new();
    for &run in &ids {
        rows.push(app.run_row(run).await?);
    }
    let key = (id, params.compare, figure, format);
    let ended = rows.iter().all(|r| r.status.is_final());
    if ended && let Some(bytes) = app.figures().get(&key) {
        return Ok(([(header::CONTENT_TYPE, content_type)], bytes).into_response());
    }
    let turn = app.heavy().turn("a figure").await?;
    let mut runs = Vec::new();
    for row in rows {
        let run = row.id;
        let label = serde_json::to_value(ModeView::from(row.mode))
            .ok()
            .and_then(|v| v.as_str().map(str::to_owned))
            .unwrap_or_else(|| "run".to_owned());
        let max_seq = row.last_seq;
        let drawn = app.db(move |s| load(s, run, &label, max_seq)).await?;
        runs.push(drawn.ok_or_else(|| {
            ApiError::new(
                NO_STEPS_YET,
                format!("run {run} has no step yet: nothing to draw"),
            )
        })?);
    }
    if let [first, second] = &mut runs[..]
        && first.label == second.label
    {
        first.label = format!("{} (run {})", first.label, ids[0]);
        second.label = format!("{} (run {})", second.label, ids[1]);
    }
    let sources = app
        .db(move |s| s.sources(id))
        .await?
        .ok_or_else(|| ApiError::run_not_found(id))?;
    let bytes = app
        .compute(move || {
            // The scenario was validated when the run was created; failing now means the
            // stored copy no longer parses (e.g. written by another version).
            // With the run's overrides, so that a `road.*` override draws the road it ran on.
            let scenario = Scenario::parse_with_overrides(
                &sources.scenario_file,
                &sources.scenario_text,
                &super::runs::stored_overrides(&sources.overrides),
            )
            .map_err(|d| {
                ApiError::internal(format!(
                    "the stored scenario of run {id} does not parse: {}",
                    d.first().map(|d| d.message.as_str()).unwrap_or("no detail")
                ))
            })?;
            let svg = run_figure_svg(figure, &runs, &RoadView::of(&scenario))
                .map_err(ApiError::internal)?;
            match format {
                Format::Svg => Ok(svg.into_bytes()),
                Format::Png => png_from_svg(&svg).map_err(ApiError::internal),
            }
        })
        .await??;
    let bytes = Bytes::from(bytes);
    if ended {
        app.figures().insert(key, bytes.clone());
    }
    let response = ([(header::CONTENT_TYPE, content_type)], bytes).into_response();
    Ok(super::heavy::hold(response, turn))
}

/// The run's steps recorded up to `max_seq` and its replans, as the figures need them;
/// `None` when it has no step yet.
fn load(store: &Store, id: RunId, label: &str, max_seq: u64) -> Result<Option<Run>, StoreError> {
    let mut run = RunBuilder::new(label);
    let mut after = 0;
    loop {
        let page = store.steps_page(
            id,
            (f64::NEG_INFINITY, f64::INFINITY),
            StepsPage {
                after_seq: after,
                max_seq,
                limit: STEPS_PAGE,
                max_bytes: STEPS_PAGE_BYTES,
            },
        )?;
        let Some((last, _)) = page.last() else { break };
        after = *last;
        for (_, record) in &page {
            run.step(&StepView::from(record));
        }
    }
    for replan in store.replans(id)? {
        run.replan(&ReplanView::from(&replan));
    }
    Ok(run.finish().ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_figure_is_a_known_name_and_svg_or_png() {
        assert_eq!(
            parse_file("scores.svg").ok(),
            Some((RunFigure::Scores, Format::Svg))
        );
        assert_eq!(
            parse_file("trajectory.png").ok(),
            Some((RunFigure::Trajectory, Format::Png))
        );
        for bad in [
            "score.svg",
            "scores.pdf",
            "scores",
            ".svg",
            "scores.svg.png",
        ] {
            let e = parse_file(bad).expect_err(bad);
            assert_eq!(e.problem, NOT_FOUND, "{bad}");
        }
    }
}
