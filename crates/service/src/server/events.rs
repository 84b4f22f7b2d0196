//! `GET /v1/runs/{id}/events`: the run's log as Server-Sent Events.
//!
//! Each client has its own feeder task: it replays the stored log after the client's
//! position, then follows the live broadcast. The runtime commits every event before it
//! publishes it, so subscribing *before* reading the store leaves no gap; events already
//! delivered are skipped by sequence number, so there is no duplicate. A client that falls
//! behind the broadcast (lag) goes back to the store. The feeder waits on its own client
//! only: a slow client never slows the run or other clients.

// `#[utoipa::path(params(T))]` expands to fully qualified paths to `T`.
#![allow(unused_qualifications)]

use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::State;
use axum::http::HeaderMap;
use axum::response::sse::{Event as SseEvent, KeepAlive, Sse};
use futures::Stream;
use serde::Deserialize;
use tokio::sync::{broadcast, mpsc};
use tokio_stream::wrappers::ReceiverStream;
use utoipa::IntoParams;

use super::AppState;
use super::error::{ApiError, Problem};
use super::extract::{ApiPath, ApiQuery};
use super::wire::EndView;
use crate::store::{Event, EventData, RunId};
use reasonable_format::records::{ReplanView, StepView};

/// Events read from the store per query.
const STORE_PAGE: u32 = 256;
/// Events buffered per client between its feeder and its connection.
const CLIENT_BUFFER: usize = 64;

/// Where to resume.
#[derive(Debug, Clone, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct EventsParams {
    /// Start after this event id (as `Last-Event-ID`, for clients that cannot set headers;
    /// the header wins).
    pub after: Option<u64>,
}

/// A run's events as Server-Sent Events.
///
/// `event: step` (the step record: time, state, every stakeholder's score and terms),
/// `event: replan` (its explanation) and `event: end` (status and summary), each with
/// `id:` = its sequence number (1, 2, …) and JSON `data:`. The stream closes after `end`.
/// Reconnect with `Last-Event-ID: <id>` to continue with the next event: no gap, no
/// duplicate. A finished run replays from the start.
#[utoipa::path(
    get,
    path = "/v1/runs/{id}/events",
    tag = "runs",
    params(
        ("id" = u64, Path, description = "The run's id"),
        ("Last-Event-ID" = Option<u64>, Header, description = "The last event id received: the stream continues after it"),
        EventsParams,
    ),
    responses(
        (status = 200, description = "An event stream (`step`, `replan`, `end`; data as StepView, ReplanView, EndView)",
            content_type = "text/event-stream", body = String),
        (status = 400, description = "A bad `Last-Event-ID`", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such run", body = Problem, content_type = "application/problem+json"),
    )
)]
pub(super) async fn run_events(
    State(app): State<AppState>,
    ApiPath(id): ApiPath<RunId>,
    ApiQuery(params): ApiQuery<EventsParams>,
    headers: HeaderMap,
) -> Result<Sse<impl Stream<Item = Result<SseEvent, Infallible>>>, ApiError> {
    let after = last_event_id(&headers)?.or(params.after).unwrap_or(0);
    // Subscribe before anything is read from the store (see the module docs).
    let live = app.runtime().subscribe(id);
    if live.is_none() {
        app.run_row(id).await?;
    }
    let (tx, rx) = mpsc::channel(CLIENT_BUFFER);
    tokio::spawn(feed(app.clone(), id, after, live, tx));
    let keep_alive =
        KeepAlive::new().interval(Duration::from_secs(app.settings().sse_keep_alive_s));
    Ok(Sse::new(ReceiverStream::new(rx)).keep_alive(keep_alive))
}

fn last_event_id(headers: &HeaderMap) -> Result<Option<u64>, ApiError> {
    let Some(value) = headers.get("last-event-id") else {
        return Ok(None);
    };
    let text = value.to_str().unwrap_or("").trim();
    if text.is_empty() {
        return Ok(None);
    }
    text.parse::<u64>().map(Some).map_err(|_| {
        ApiError::malformed(format!(
            "`Last-Event-ID` must be an event id (a number), not `{text}`"
        ))
    })
}

/// The SSE form of an event.
pub(super) fn sse_event(event: &Event) -> SseEvent {
    let sse = SseEvent::default()
        .id(event.seq.to_string())
        .event(event.data.kind());
    let data = match &event.data {
        EventData::Step(r) => sse.json_data(StepView::from(r)),
        EventData::Replan(r) => sse.json_data(ReplanView::from(r.as_ref())),
        EventData::End(e) => sse.json_data(EndView::from(e)),
    };
    // Serialising the wire types cannot fail (no maps with non-string keys).
    data.unwrap_or_else(|_| SseEvent::default().id(event.seq.to_string()).event("error"))
}

type ClientTx = mpsc::Sender<Result<SseEvent, Infallible>>;

/// What the feeder should do after delivering an event.
enum Next {
    Continue,
    /// The log is complete, or the client is gone.
    Stop,
}

async fn deliver(tx: &ClientTx, event: &Event, last: &mut u64) -> Next {
    if tx.send(Ok(sse_event(event))).await.is_err() {
        return Next::Stop;
    }
    *last = event.seq;
    if event.is_end() {
        Next::Stop
    } else {
        Next::Continue
    }
}

async fn feed(
    app: AppState,
    id: RunId,
    mut last: u64,
    mut live: Option<broadcast::Receiver<Arc<Event>>>,
    tx: ClientTx,
) {
    let mut shutdown = app.shutdown_signal();
    loop {
        // Catch up from the store, page by page.
        loop {
            let after = last;
            let page = match app.db(move |s| s.events_after(id, after, STORE_PAGE)).await {
                Ok(page) => page,
                Err(e) => {
                    tracing::warn!(run = id, error = %e.detail, "event stream ended: store read failed");
                    return;
                }
            };
            let full = page.len() == STORE_PAGE as usize;
            for event in &page {
                if let Next::Stop = deliver(&tx, event, &mut last).await {
                    return;
                }
            }
            if !full {
                break;
            }
        }
        // Follow the live run.
        let Some(rx) = live.as_mut() else {
            // Not live and the store is exhausted without an `end`: nothing more will come.
            return;
        };
        loop {
            let received = tokio::select! {
                r = rx.recv() => r,
                _ = shutdown.wait_for(|s| *s) => return,
                () = tx.closed() => return,
            };
            match received {
                Ok(event) if event.seq <= last => {}
                Ok(event) if event.seq == last + 1 => {
                    if let Next::Stop = deliver(&tx, &event, &mut last).await {
                        return;
                    }
                }
                // A gap cannot happen (commit before publish), but the store would fill it.
                Ok(_) | Err(broadcast::error::RecvError::Lagged(_)) => break,
                Err(broadcast::error::RecvError::Closed) => {
                    live = None;
                    break;
                }
            }
        }
    }
}
