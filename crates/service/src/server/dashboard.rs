//! The browser dashboard: `GET /` and its static assets under `/dashboard/`, embedded in the
//! binary (no build step, nothing loaded from elsewhere, so it works offline), plus one
//! helper the page needs and the JSON API does not offer: a run's scene (the road as shapes,
//! the bodies, the agents' predictions, the goal: the format's `RunSceneView`) from its
//! stored scenario, at `GET /dashboard/runs/{id}/scene`.
//!
//! None of this is part of the OpenAPI document: the page is a client of the JSON API
//! (`/v1/...`) like any other, and the scene is shaped for drawing, not a stable contract.

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::{HeaderValue, Method, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;

use super::AppState;
use super::error::{self, ApiError};
use super::extract::ApiPath;
use crate::store::{RunId, RunSources};
use reasonable_episode::scenario::Scenario;
use reasonable_format::scene::{RunSceneView, SceneView};

/// One embedded file of the page.
#[derive(Debug, Clone, Copy)]
pub(super) struct Asset {
    /// The file name under `/dashboard/`.
    pub name: &'static str,
    pub content_type: &'static str,
    pub body: &'static str,
}

const HTML: &str = "text/html; charset=utf-8";
const JS: &str = "text/javascript; charset=utf-8";
const CSS: &str = "text/css; charset=utf-8";
const SVG: &str = "image/svg+xml";
const TOML: &str = "text/plain; charset=utf-8";

/// The page itself (served at `/`).
pub(super) const INDEX: Asset = Asset {
    name: "index.html",
    content_type: HTML,
    body: include_str!("dashboard/index.html"),
};

/// Everything served under `/dashboard/`: the page's ES modules, its style sheet and icon.
pub(super) const ASSETS: &[Asset] = &[
    Asset {
        name: "app.js",
        content_type: JS,
        body: include_str!("dashboard/app.js"),
    },
    Asset {
        name: "api.js",
        content_type: JS,
        body: include_str!("dashboard/api.js"),
    },
    Asset {
        name: "chart.js",
        content_type: JS,
        body: include_str!("dashboard/chart.js"),
    },
    Asset {
        name: "road.js",
        content_type: JS,
        body: include_str!("dashboard/road.js"),
    },
    Asset {
        name: "views.js",
        content_type: JS,
        body: include_str!("dashboard/views.js"),
    },
    Asset {
        name: "playback.js",
        content_type: JS,
        body: include_str!("dashboard/playback.js"),
    },
    Asset {
        name: "export.js",
        content_type: JS,
        body: include_str!("dashboard/export.js"),
    },
    Asset {
        name: "style.css",
        content_type: CSS,
        body: include_str!("dashboard/style.css"),
    },
    Asset {
        name: "icon.svg",
        content_type: SVG,
        body: include_str!("dashboard/icon.svg"),
    },
    // The paper's experiment as `reasonable run` runs it: what "Start the paper's
    // experiment" sends (an empty scenario would be every key's default, not the file).
    Asset {
        name: "cyclist_overtake.toml",
        content_type: TOML,
        body: reasonable_episode::defaults::SCENARIO_TOML,
    },
];

/// The browser may load the page's parts from this server only: a mechanical guarantee
/// that the page works offline (no CDN, no inline script).
const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; script-src 'self'; \
     style-src 'self'; img-src 'self' data:; connect-src 'self'; base-uri 'none'; \
     form-action 'self'; frame-ancestors 'none'";

/// The dashboard's routes: `GET /`, `GET /dashboard/{file}`, `GET /dashboard/runs/{id}/scene`.
pub(super) fn routes() -> Router<AppState> {
    Router::new()
        .route("/", get(index).fallback(get_only))
        .route("/dashboard/{file}", get(asset).fallback(get_only))
        .route("/dashboard/runs/{id}/scene", get(scene).fallback(get_only))
}

fn serve(asset: &Asset) -> Response {
    let mut response = asset.body.into_response();
    let headers = response.headers_mut();
    headers.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(asset.content_type),
    );
    // The files change with the binary: revalidate rather than keep a stale page.
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    if asset.content_type == HTML {
        headers.insert(
            header::CONTENT_SECURITY_POLICY,
            HeaderValue::from_static(CONTENT_SECURITY_POLICY),
        );
    }
    response
}

async fn index() -> Response {
    serve(&INDEX)
}

async fn asset(ApiPath(file): ApiPath<String>) -> Result<Response, ApiError> {
    ASSETS
        .iter()
        .find(|a| a.name == file)
        .map(serve)
        .ok_or_else(|| {
            ApiError::new(
                error::NOT_FOUND,
                format!("the dashboard has no file `{file}`"),
            )
        })
}

async fn get_only(method: Method) -> ApiError {
    let mut err = ApiError::new(
        error::METHOD_NOT_ALLOWED,
        format!("the dashboard does not accept {method}; it accepts GET, HEAD"),
    );
    err.allow = Some("GET, HEAD".to_owned());
    err
}

/// The scene of run `run`: its scenario's (the format's [`SceneView`]) and what it was started
/// with.
pub(super) fn run_scene(run: RunId, s: &Scenario, sources: &RunSources) -> RunSceneView {
    RunSceneView {
        run,
        scenario_builtin: sources
            .scenario_text
            .lines()
            .map(str::trim)
            .all(|l| l.is_empty() || l.starts_with('#')),
        stakeholder_files: sources
            .stakeholders
            .iter()
            .map(|f| f.name.clone())
            .collect(),
        scene: SceneView::from(s),
    }
}

async fn scene(
    State(app): State<AppState>,
    ApiPath(id): ApiPath<RunId>,
) -> Result<Json<RunSceneView>, ApiError> {
    let sources = app
        .db(move |s| s.sources(id))
        .await?
        .ok_or_else(|| ApiError::run_not_found(id))?;
    // The scenario was validated when the run was created; failing now means the stored
    // copy no longer parses (e.g. written by another version).
    let scene = app
        .compute(move || {
            Scenario::parse_with_overrides(
                &sources.scenario_file,
                &sources.scenario_text,
                &super::runs::stored_overrides(&sources.overrides),
            )
            .map(|scenario| run_scene(id, &scenario, &sources))
        })
        .await?
        .map_err(|d| {
            ApiError::internal(format!(
                "the stored scenario of run {id} does not parse: {}",
                d.first().map(|d| d.message.as_str()).unwrap_or("no detail")
            ))
        })?;
    Ok(Json(scene))
}

#[cfg(test)]
mod tests {
    use super::*;
    use reasonable_episode::defaults;

    #[test]
    fn assets_load_nothing_from_elsewhere_and_every_import_is_served() {
        let names: Vec<&str> = ASSETS.iter().map(|a| a.name).collect();
        for a in ASSETS.iter().chain([&INDEX]) {
            // The SVG namespace is a name, never fetched.
            let body = a.body.replace("\"http://www.w3.org/2000/svg\"", "");
            for needle in ["http://", "https://", "//cdn", "@import", "<script>"] {
                assert!(!body.contains(needle), "{} refers to `{needle}`", a.name);
            }
            // Every module import and every `/dashboard/` reference names a served file.
            for piece in a.body.split(['"', '\'']) {
                let file = piece
                    .strip_prefix("./")
                    .or_else(|| piece.strip_prefix("/dashboard/"));
                if let Some(file) = file.filter(|f| f.ends_with(".js") || f.ends_with(".css")) {
                    assert!(names.contains(&file), "{} refers to `{piece}`", a.name);
                }
            }
        }
    }

    #[test]
    fn the_paper_scene_matches_the_scenario_defaults() {
        let scenario = Scenario::parse("scenario.toml", "").expect("the empty scenario parses");
        let sources = RunSources {
            scenario_file: "scenario.toml".to_owned(),
            scenario_text: "# the paper's experiment\n\n".to_owned(),
            stakeholders: defaults::stakeholder_sources(),
            overrides: Vec::new(),
        };
        let scene = run_scene(7, &scenario, &sources);
        assert_eq!(scene.run, 7);
        assert!(
            scene.scenario_builtin,
            "only a comment: every key defaulted"
        );
        assert_eq!(
            scene.stakeholder_files,
            [
                "stakeholders/policymaker.reasons",
                "stakeholders/cyclist.reasons",
                "stakeholders/driver.reasons"
            ]
        );
        let edited = RunSources {
            scenario_text: "[time]\nlimit_s = 5\n".to_owned(),
            ..sources
        };
        assert!(!run_scene(7, &scenario, &edited).scenario_builtin);
        // The paper's road (the format's tests check its shapes): x from -7 m to 7 m.
        let scene = scene.scene;
        assert_eq!(
            (scene.road.bounds.min_x_m, scene.road.bounds.max_x_m),
            (-7.0, 7.0)
        );
        // The car 2.0 m x 3.5 m, its centre 1.43 m ahead of the rear axle; the cyclist
        // 0.45 m x 1.64 m, predicted at constant velocity.
        assert_eq!((scene.ego.width_m, scene.ego.length_m), (2.0, 3.5));
        assert_eq!(scene.ego.centre_ahead_m, 1.43);
        assert_eq!(scene.agents.len(), 1);
        assert_eq!(scene.agents[0].body.centre_ahead_m, 0.82);
        assert_eq!(scene.agents[0].id, "c1");
        assert_eq!(
            scene.agents[0].prediction.model,
            reasonable_format::scene::PredictionModel::ConstantVelocity
        );
        assert_eq!((scene.goal.x_m, scene.goal.y_m), (2.0, 22.0));
    }
}
