//! Connections: the accept loop (hyper's HTTP/1 server under the axum router), with a
//! timeout for a request's head, an idle timeout between requests, and a bound on the
//! connections held. At the bound, the connection idle the longest is closed to make room
//! (a client that opens sockets and sends nothing cannot lock others out); when none is
//! idle, the newcomer gets a 503 problem and is closed.

use std::collections::HashMap;
use std::convert::Infallible;
use std::future::Future;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use axum::Router;
use axum::body::Body;
use axum::extract::Request;
use axum::response::{IntoResponse, Response};
use http_body_util::BodyExt;
use hyper::body::Incoming;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Notify, watch};
use tower::ServiceExt;

use super::error::{ApiError, TOO_MANY_CONNECTIONS};

/// The connection settings (`--header-timeout-s`, `--idle-timeout-s`, `--max-connections`;
/// the body timeout and the head's sizes are enforced by the router).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConnectionSettings {
    pub header_timeout_s: u64,
    pub idle_timeout_s: u64,
    pub max_connections: usize,
    /// hyper's own buffer for a request's head (beyond it hyper answers 431 itself, with
    /// no body): above the router's `max_header_bytes`, so that the router answers first.
    pub head_buffer_bytes: usize,
}

/// One connection, as the accept loop sees it.
#[derive(Debug)]
struct Conn {
    /// Requests being answered (their response bodies included).
    in_flight: AtomicUsize,
    /// When the last request ended (or the connection opened), ms since the server started.
    idle_since_ms: AtomicU64,
    /// Closes the connection now.
    evict: Notify,
}

#[derive(Debug, Default)]
struct Registry {
    conns: Mutex<HashMap<u64, Arc<Conn>>>,
}

impl Registry {
    fn lock(&self) -> MutexGuard<'_, HashMap<u64, Arc<Conn>>> {
        self.conns
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Makes room for one more: `false` when every connection is busy.
    fn make_room(&self, max: usize) -> bool {
        let mut conns = self.lock();
        if conns.len() < max {
            return true;
        }
        let oldest_idle = conns
            .iter()
            .filter(|(_, c)| c.in_flight.load(Ordering::SeqCst) == 0)
            .min_by_key(|(_, c)| c.idle_since_ms.load(Ordering::SeqCst))
            .map(|(id, _)| *id);
        match oldest_idle.and_then(|id| conns.remove(&id)) {
            Some(conn) => {
                conn.evict.notify_one();
                true
            }
            None => false,
        }
    }
}

/// Marks a request in flight on its connection until the response body is done.
struct InFlight {
    conn: Arc<Conn>,
    epoch: Instant,
}

impl InFlight {
    fn enter(conn: &Arc<Conn>, epoch: Instant) -> InFlight {
        conn.in_flight.fetch_add(1, Ordering::SeqCst);
        InFlight {
            conn: conn.clone(),
            epoch,
        }
    }
}

impl Drop for InFlight {
    fn drop(&mut self) {
        self.conn
            .idle_since_ms
            .store(ms_since(self.epoch), Ordering::SeqCst);
        self.conn.in_flight.fetch_sub(1, Ordering::SeqCst);
    }
}

fn ms_since(epoch: Instant) -> u64 {
    u64::try_from(epoch.elapsed().as_millis()).unwrap_or(u64::MAX)
}

/// Serves `app` on `listener` until `stop` turns `true`; then each connection finishes its
/// request in flight and closes (within `drain`).
pub(super) async fn accept_loop(
    listener: TcpListener,
    app: Router,
    settings: ConnectionSettings,
    mut stop: watch::Receiver<bool>,
    drain: Duration,
) {
    let registry = Arc::new(Registry::default());
    let epoch = Instant::now();
    let overflow = Arc::new(AtomicUsize::new(0));
    let mut next_id: u64 = 0;
    let mut tasks = tokio::task::JoinSet::new();
    loop {
        let accepted = tokio::select! {
            a = listener.accept() => a,
            _ = stop.wait_for(|s| *s) => break,
        };
        let stream = match accepted {
            Ok((stream, _)) => stream,
            Err(e) => {
                // Out of file descriptors and the like: wait a little rather than spin.
                tracing::warn!(error = %e, "accept failed");
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        let _ = stream.set_nodelay(true);
        // Reap finished connection tasks.
        while tasks.try_join_next().is_some() {}
        if !registry.make_room(settings.max_connections) {
            refuse(stream, &overflow, settings);
            continue;
        }
        next_id += 1;
        let conn = Arc::new(Conn {
            in_flight: AtomicUsize::new(0),
            idle_since_ms: AtomicU64::new(ms_since(epoch)),
            evict: Notify::new(),
        });
        registry.lock().insert(next_id, conn.clone());
        let registry = registry.clone();
        let app = app.clone();
        let stop = stop.clone();
        let id = next_id;
        tasks.spawn(async move {
            serve_connection(stream, app, conn, epoch, settings, stop).await;
            registry.lock().remove(&id);
        });
    }
    // Stop accepting; let the connections drain (each closes once idle).
    drop(listener);
    let _ = tokio::time::timeout(drain, async { while tasks.join_next().await.is_some() {} }).await;
    tasks.abort_all();
}

/// At the bound with every connection busy: a 503 problem, then close. These answers are
/// bounded too (beyond 64 at once the socket is simply closed).
fn refuse(stream: TcpStream, overflow: &Arc<AtomicUsize>, settings: ConnectionSettings) {
    if overflow.fetch_add(1, Ordering::SeqCst) >= 64 {
        overflow.fetch_sub(1, Ordering::SeqCst);
        return;
    }
    let overflow = overflow.clone();
    tokio::spawn(async move {
        let service = hyper::service::service_fn(|_req: Request<Incoming>| async move {
            let mut err = ApiError::new(
                TOO_MANY_CONNECTIONS,
                format!(
                    "the server holds {} connections (`--max-connections`), none idle",
                    settings.max_connections
                ),
            );
            err.retry_after_s = Some(1);
            Ok::<Response, Infallible>(err.into_response())
        });
        let mut http = hyper::server::conn::http1::Builder::new();
        http.timer(TokioTimer::new())
            .keep_alive(false)
            .header_read_timeout(Duration::from_secs(settings.header_timeout_s.min(5)));
        let _ = http.serve_connection(TokioIo::new(stream), service).await;
        overflow.fetch_sub(1, Ordering::SeqCst);
    });
}

async fn serve_connection(
    stream: TcpStream,
    app: Router,
    conn: Arc<Conn>,
    epoch: Instant,
    settings: ConnectionSettings,
    mut stop: watch::Receiver<bool>,
) {
    let tracked = conn.clone();
    let service = hyper::service::service_fn(move |req: Request<Incoming>| {
        let guard = InFlight::enter(&tracked, epoch);
        let app = app.clone();
        async move {
            let response = app.oneshot(req.map(Body::new)).await?;
            // The guard lives as long as the response body: a stream is a request in flight.
            Ok::<Response, Infallible>(response.map(move |body| {
                Body::new(body.map_frame(move |frame| {
                    let _ = &guard;
                    frame
                }))
            }))
        }
    });
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new())
        .header_read_timeout(Duration::from_secs(settings.header_timeout_s))
        .max_buf_size(settings.head_buffer_bytes.max(8192));
    let connection = http.serve_connection(TokioIo::new(stream), service);
    tokio::pin!(connection);
    let idle = Duration::from_secs(settings.idle_timeout_s);
    let mut closing = false;
    loop {
        let idle_for = Duration::from_millis(
            ms_since(epoch).saturating_sub(conn.idle_since_ms.load(Ordering::SeqCst)),
        );
        let check_in = idle
            .saturating_sub(idle_for)
            .max(Duration::from_millis(100));
        tokio::select! {
            result = connection.as_mut() => {
                if let Err(e) = result {
                    tracing::debug!(error = %e, "connection ended with an error");
                }
                return;
            }
            () = conn.evict.notified() => {
                tracing::debug!("closed an idle connection to make room for a new one");
                return;
            }
            _ = stop.wait_for(|s| *s), if !closing => {
                closing = true;
                connection.as_mut().graceful_shutdown();
            }
            () = tokio::time::sleep(check_in) => {
                let idle_now = conn.in_flight.load(Ordering::SeqCst) == 0
                    && ms_since(epoch).saturating_sub(conn.idle_since_ms.load(Ordering::SeqCst))
                        >= u64::try_from(idle.as_millis()).unwrap_or(u64::MAX);
                if idle_now {
                    tracing::debug!("closed a connection idle for the idle timeout");
                    return;
                }
            }
        }
    }
}

/// Serves `app` on `listener` until `shutdown` resolves, then runs `on_shutdown` (which
/// stops the runs and ends the streams) and drains the connections.
pub(super) async fn serve_until<F>(
    listener: TcpListener,
    app: Router,
    settings: ConnectionSettings,
    shutdown: impl Future<Output = ()> + Send + 'static,
    on_shutdown: F,
    drain: Duration,
) where
    F: Future<Output = ()> + Send + 'static,
{
    let (stop_tx, stop_rx) = watch::channel(false);
    let server = tokio::spawn(accept_loop(listener, app, settings, stop_rx, drain));
    shutdown.await;
    tracing::info!("shutting down: stopping the runs");
    on_shutdown.await;
    let _ = stop_tx.send(true);
    let _ = server.await;
}
