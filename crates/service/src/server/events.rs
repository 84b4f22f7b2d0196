//! `GET /v1/runs/{id}/events`: the run's log as Server-Sent Events.
//!
//! Each client has its own feeder task: it replays the stored log after the client's
//! position, then follows the live broadcast. The runtime commits every event before it
//! publishes it, so subscribing *before* reading the store leaves no gap; events already
//! delivered are skipped by sequence number, so there is no duplicate. A client that falls
//! behind the broadcast (lag) goes back to the store. The feeder waits on its own client
//! only: a slow client never slows the run or other clients.
//!
//! A run queued, or executing on another replica of a shared database, has no broadcast
//! here: the feeder reads the store each time the store says the run has new events
//! ([`crate::store::Store::changes`]: PostgreSQL's `NOTIFY` from whichever replica wrote
//! them), and at least every `sse_poll_ms` in case a notification was lost, until `end`.
//!
//! What a client may have on its way is bounded in bytes (`sse_buffer_bytes`: store pages
//! and encoded events); a client that takes nothing for `write_timeout_s` is dropped with
//! its connection (as every response is, `net`), and resumes from its `Last-Event-ID` when
//! it reconnects.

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
use tokio::sync::{OwnedSemaphorePermit, Semaphore, broadcast, mpsc};
use tokio_stream::StreamExt;
use tokio_stream::wrappers::ReceiverStream;
use utoipa::IntoParams;

use super::AppState;
use super::error::{ApiError, Problem};
use super::extract::{ApiPath, ApiQuery};
use super::runs::MAX_ID;
use super::wire::EndView;
use crate::store::{Change, Event, EventData, RunId};
use reasonable_format::records::{ReplanView, StepView};

/// Events read from the store per query (and at most a quarter of the client's buffer).
const STORE_PAGE: u32 = 256;
/// Events queued per client between its feeder and its connection (and at most its
/// buffer's bytes).
const CLIENT_BUFFER: usize = 64;

/// Where to resume.
#[derive(Debug, Clone, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct EventsParams {
    /// Start after this event id (as `Last-Event-ID`, for clients that cannot set headers;
    /// the header wins).
    #[param(minimum = 0, maximum = 9_223_372_036_854_775_807_i64)]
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
        ("Last-Event-ID" = u64, Header, minimum = 0, maximum = 9_223_372_036_854_775_807_i64, description = "The last event id received: the stream continues after it (optional: `openapi()` marks it so)"),
        EventsParams,
    ),
    responses(
        (status = 200, description = "An event stream (`step`, `replan`, `end`; data as StepView, ReplanView, EndView). After the run's last event, the stream is its `end` event again.",
            content_type = "text/event-stream"),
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
    let header = last_event_id(&headers)?;
    if let Some(bad) = [header, params.after]
        .into_iter()
        .flatten()
        .find(|a| *a > MAX_ID)
    {
        return Err(ApiError::malformed(format!(
            "an event id is 0 ..= {MAX_ID}, not {bad}"
        )));
    }
    let mut after = header.or(params.after).unwrap_or(0);
    if after > MAX_ID {
        return Err(ApiError::malformed(format!(
            "an event id is 0 ..= {MAX_ID}, not {after}"
        )));
    }
    // Subscribe before anything is read from the store (see the module docs).
    let changes = app.store().changes();
    let live = app.runtime().subscribe(id);
    let row = app.run_row(id).await?;
    if after >= row.last_seq && row.status.is_final() {
        // Past the end of an ended run: its `end` again, so that the client stops (an
        // empty stream would have a browser reconnect for ever).
        after = row.last_seq.saturating_sub(1);
    }
    // Past the last event of a running run: the stream goes on after that id, and ends with
    // the run's `end` should the run end before it.
    let budget = app.settings().sse_buffer_bytes;
    let (tx, rx) = mpsc::channel(CLIENT_BUFFER);
    let client = Client {
        tx,
        budget: Arc::new(Semaphore::new(budget)),
        budget_bytes: budget,
    };
    tokio::spawn(feed(app.clone(), id, after, live, changes, client));
    let keep_alive =
        KeepAlive::new().interval(Duration::from_secs(app.settings().sse_keep_alive_s));
    // An event's bytes are given back to the budget as the connection takes it.
    let stream = ReceiverStream::new(rx).map(|(event, permit): Queued| {
        drop(permit);
        Ok::<SseEvent, Infallible>(event)
    });
    Ok(Sse::new(stream).keep_alive(keep_alive))
}

fn last_event_id(headers: &HeaderMap) -> Result<Option<u64>, ApiError> {
    let Some(value) = headers.get("last-event-id") else {
        return Ok(None);
    };
    let text = value.to_str().unwrap_or("").trim();
    // Digits only (`+1` is not an id), as the path's ids.
    if text.is_empty() || !text.bytes().all(|b| b.is_ascii_digit()) {
        return Err(ApiError::malformed(format!(
            "`Last-Event-ID` must be an event id (decimal digits), not `{}`",
            text.chars().take(40).collect::<String>()
        )));
    }
    text.parse::<u64>().map(Some).map_err(|_| {
        ApiError::malformed(format!(
            "`Last-Event-ID` must be an event id (a number), not `{text}`"
        ))
    })
}

/// The SSE form of an event, and its size in bytes (about).
pub(super) fn sse_event(event: &Event) -> (SseEvent, usize) {
    let data = match &event.data {
        EventData::Step(r) => serde_json::to_string(&StepView::from(r)),
        EventData::Replan(r) => serde_json::to_string(&ReplanView::from(r.as_ref())),
        EventData::End(e) => serde_json::to_string(&EndView::from(e)),
    };
    // Serialising the wire types cannot fail (no maps with non-string keys).
    let data = data.unwrap_or_else(|_| "null".to_owned());
    let len = data.len() + 40;
    let sse = SseEvent::default()
        .id(event.seq.to_string())
        .event(event.data.kind())
        .data(data);
    (sse, len)
}

/// An encoded event on its way, holding its bytes of the client's budget.
type Queued = (SseEvent, OwnedSemaphorePermit);

/// One client's side of the feeder.
struct Client {
    tx: mpsc::Sender<Queued>,
    budget: Arc<Semaphore>,
    budget_bytes: usize,
}

impl Client {
    fn closed(&self) -> impl std::future::Future<Output = ()> + '_ {
        self.tx.closed()
    }
}

/// What the feeder should do after delivering an event.
enum Next {
    Continue,
    /// The log is complete, or the client is gone.
    Stop,
}

async fn deliver(client: &Client, event: &Event, last: &mut u64) -> Next {
    let (sse, len) = sse_event(event);
    // An event larger than the whole budget takes all of it (and goes alone).
    let want = u32::try_from(len.min(client.budget_bytes)).unwrap_or(u32::MAX);
    // A client that stops reading is dropped with its connection after the write timeout
    // (`net`): its queue goes, and this wait ends.
    let queued = tokio::select! {
        sent = async {
            let permit = client.budget.clone().acquire_many_owned(want).await.ok()?;
            client.tx.send((sse, permit)).await.ok()
        } => sent,
        () = client.tx.closed() => None,
    };
    if queued.is_none() {
        return Next::Stop;
    }
    *last = event.seq;
    if event.is_end() {
        Next::Stop
    } else {
        Next::Continue
    }
}

/// Resolves when the store says that run `id` has new events (or changes were missed).
async fn run_changed(changes: &mut broadcast::Receiver<Change>, id: RunId) {
    loop {
        match changes.recv().await {
            Ok(Change::Events(changed)) if changed == id => return,
            Ok(_) => {}
            Err(broadcast::error::RecvError::Lagged(_)) => return,
            Err(broadcast::error::RecvError::Closed) => std::future::pending::<()>().await,
        }
    }
}

async fn feed(
    app: AppState,
    id: RunId,
    mut last: u64,
    mut live: Option<broadcast::Receiver<Arc<Event>>>,
    mut changes: broadcast::Receiver<Change>,
    client: Client,
) {
    let mut shutdown = app.shutdown_signal();
    let page_bytes = client.budget_bytes / 4;
    let poll = Duration::from_millis(app.settings().sse_poll_ms);
    loop {
        // Catch up from the store, page by page.
        loop {
            let after = last;
            let page = match app
                .bulk_db(move |s| s.events_after(id, after, STORE_PAGE, page_bytes))
                .await
            {
                Ok(page) => page,
                Err(e) => {
                    tracing::warn!(run = id, error = %e.detail, "event stream ended: store read failed");
                    return;
                }
            };
            if page.is_empty() {
                break;
            }
            for event in &page {
                if let Next::Stop = deliver(&client, event, &mut last).await {
                    return;
                }
            }
        }
        // Follow the live run.
        if live.is_none() {
            // It may have been claimed here since (a queued run).
            live = app.runtime().subscribe(id);
        }
        let Some(rx) = live.as_mut() else {
            // Not live here. Ended: the store is exhausted, so the client is past the end
            // of the run (it ended while the client was ahead of it): its `end`, and nothing
            // more will come. Queued, or executing on another replica: wait for its next
            // events.
            let row = app.db(move |s| s.run(id)).await;
            match row {
                Ok(Some(r)) if r.status.is_final() => {
                    if r.last_seq > last {
                        // Its last events came after the page was read.
                        continue;
                    }
                    let end = app
                        .db(move |s| {
                            s.events_after(id, r.last_seq.saturating_sub(1), 1, usize::MAX)
                        })
                        .await;
                    if let Some(event) = end.ok().and_then(|e| e.into_iter().next()) {
                        let _ = deliver(&client, &event, &mut last).await;
                    }
                    return;
                }
                Ok(Some(_)) => {}
                // Deleted, or the store failed: nothing more will come.
                Ok(None) | Err(_) => return,
            }
            tokio::select! {
                () = run_changed(&mut changes, id) => {}
                () = tokio::time::sleep(poll) => {}
                _ = shutdown.wait_for(|s| *s) => return,
                () = client.closed() => return,
            }
            continue;
        };
        loop {
            let received = tokio::select! {
                r = rx.recv() => r,
                _ = shutdown.wait_for(|s| *s) => return,
                () = client.closed() => return,
            };
            match received {
                // Past the end (a `Last-Event-ID` beyond the run's last event): its `end`.
                Ok(event) if event.is_end() && event.seq <= last => {
                    let _ = deliver(&client, &event, &mut last).await;
                    return;
                }
                Ok(event) if event.seq <= last => {}
                Ok(event) if event.seq == last + 1 => {
                    if let Next::Stop = deliver(&client, &event, &mut last).await {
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
