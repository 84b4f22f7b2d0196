//! Connections: the accept loop (hyper's HTTP/1 server under the axum router), with a
//! timeout for a request's head, an idle timeout between requests, a write timeout on every
//! response, and a bound on the connections held, shared fairly between clients.
//!
//! - At the bound, a newcomer whose client holds less than its share
//!   (`max_connections_per_client`) takes the place of the connection idle the longest (one
//!   of a client beyond its share first: a client that opens sockets and sends nothing
//!   cannot lock others out), or, when none is idle, of the oldest connection of the client
//!   holding the most, if that one holds more than its share. A newcomer whose client holds
//!   its share already only replaces an idle connection of its own. Else it gets a 503
//!   problem. A client is its address, or the token its last request
//!   presented (behind a proxy every client has the proxy's address).
//! - A response whose client takes nothing for `write_timeout_s` (a write to the socket
//!   found the kernel's send buffer full, and no byte was taken since) is dropped with its
//!   connection: a reader that never reads holds a bounded buffer for a bounded time. This is
//!   watched at the socket, not at the body: hyper takes small frames (SSE events) into its
//!   own buffer and asks for more while its earlier bytes are still unwritten, so "hyper asks
//!   for no more" misses a stalled stream of small events. Frames are at most
//!   [`FRAME_BYTES`], so that what hyper holds of a response is bounded in bytes too.

use std::collections::HashMap;
use std::convert::Infallible;
use std::future::Future;
use std::net::IpAddr;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use axum::Router;
use axum::body::{Body, Bytes};
use axum::extract::Request;
use axum::http::HeaderMap;
use axum::response::{IntoResponse, Response};
use hyper::body::{Body as HttpBody, Frame, Incoming, SizeHint};
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Notify, watch};
use tower::ServiceExt;

use super::error::{ApiError, TOO_MANY_CONNECTIONS};

/// The largest frame handed to hyper: a larger body is handed in slices of this size.
pub(super) const FRAME_BYTES: usize = 64 << 10;

/// The kernel's send buffer of a connection, as asked for (Linux doubles it): enough for
/// tens of MB/s to a client 10 ms away, little for a thousand clients that do not read.
const SEND_BUFFER_BYTES: usize = 128 << 10;

/// The connection settings (`--header-timeout-s`, `--idle-timeout-s`, `--write-timeout-s`,
/// `--max-connections`, `--max-connections-per-client`; the body timeout and the head's
/// sizes are enforced by the router).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConnectionSettings {
    pub header_timeout_s: u64,
    pub idle_timeout_s: u64,
    pub write_timeout_s: u64,
    pub max_connections: usize,
    pub max_connections_per_client: usize,
    /// hyper's own buffer for a request's head (beyond it hyper answers 431 itself, with
    /// no body): above the router's `max_header_bytes`, so that the router answers first.
    pub head_buffer_bytes: usize,
    /// The most headers hyper parses (beyond it, hyper's own empty 431): above the router's
    /// `max_headers`, so that the router answers first.
    pub head_max_headers: usize,
}

/// Who a connection belongs to, for the shares of the connection bound.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(super) enum ClientKey {
    Address(IpAddr),
    /// The index of the server's token its last request presented.
    Token(usize),
}

/// The token a request presents, if it is one of the server's (its index): the
/// connection's client from then on.
pub(super) type Identify = Arc<dyn Fn(&HeaderMap) -> Option<usize> + Send + Sync>;

/// One connection, as the accept loop sees it.
#[derive(Debug)]
struct Conn {
    client: Mutex<ClientKey>,
    /// When it was accepted, ms since the server started.
    opened_ms: u64,
    /// Requests being answered (their response bodies included).
    in_flight: AtomicUsize,
    /// When the last request ended (or the connection opened), ms since the server started.
    idle_since_ms: AtomicU64,
    /// Since when a write to the socket finds the kernel's send buffer full (no byte taken
    /// since), ms since the server started plus one; 0: the last write was taken.
    blocked_since_ms: AtomicU64,
    /// Closes the connection now.
    evict: Notify,
}

impl Conn {
    fn client(&self) -> ClientKey {
        *self
            .client
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn set_client(&self, key: ClientKey) {
        *self
            .client
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = key;
    }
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

    /// Makes room for one more connection of `newcomer` (see the module docs): `false` when
    /// it must be refused.
    fn make_room(&self, newcomer: ClientKey, max: usize, share: usize) -> bool {
        let mut conns = self.lock();
        if conns.len() < max {
            return true;
        }
        let mut held: HashMap<ClientKey, usize> = HashMap::new();
        for c in conns.values() {
            *held.entry(c.client()).or_default() += 1;
        }
        let holds = |key: &ClientKey| held.get(key).copied().unwrap_or(0);
        let idle = |c: &Conn| c.in_flight.load(Ordering::SeqCst) == 0;
        // The oldest idle connection among those `keep` allows.
        let oldest_idle = |keep: &dyn Fn(&Conn) -> bool| {
            conns
                .iter()
                .filter(|(_, c)| idle(c) && keep(c))
                .min_by_key(|(_, c)| c.idle_since_ms.load(Ordering::SeqCst))
                .map(|(id, _)| *id)
        };
        let victim = if holds(&newcomer) >= share {
            // A client at its share only ever replaces an idle connection of its own (a
            // flood of new connections cannot close another client's, even one whose
            // request has not arrived yet).
            oldest_idle(&|c| c.client() == newcomer)
        } else {
            // Idle connections of clients beyond their share first, then anyone's idle one
            // (sockets that send nothing lock nobody out), then the oldest of the client
            // holding the most, if that is beyond its share.
            oldest_idle(&|c| holds(&c.client()) > share)
                .or_else(|| oldest_idle(&|_| true))
                .or_else(|| {
                    let (hog, n) = held.iter().max_by_key(|(_, n)| **n)?;
                    if *n <= share {
                        return None;
                    }
                    conns
                        .iter()
                        .filter(|(_, c)| c.client() == *hog)
                        .min_by_key(|(_, c)| c.opened_ms)
                        .map(|(id, _)| *id)
                })
        };
        match victim.and_then(|id| conns.remove(&id)) {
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

/// A response body as hyper takes it: in frames of at most [`FRAME_BYTES`], marking the
/// request in flight until the body is done.
struct Tracked {
    inner: Body,
    /// The rest of a large data frame, handed on in slices.
    rest: Bytes,
    /// Held (dropped with the body) only.
    _guard: InFlight,
}

impl Tracked {
    fn hand(&mut self, mut data: Bytes) -> Frame<Bytes> {
        if data.len() > FRAME_BYTES {
            self.rest = data.split_off(FRAME_BYTES);
        }
        Frame::data(data)
    }
}

impl HttpBody for Tracked {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, axum::Error>>> {
        if !self.rest.is_empty() {
            let rest = std::mem::take(&mut self.rest);
            return Poll::Ready(Some(Ok(self.hand(rest))));
        }
        match Pin::new(&mut self.inner).poll_frame(cx) {
            Poll::Ready(Some(Ok(frame))) => match frame.into_data() {
                Ok(data) => Poll::Ready(Some(Ok(self.hand(data)))),
                Err(frame) => Poll::Ready(Some(Ok(frame))),
            },
            other => other,
        }
    }

    fn is_end_stream(&self) -> bool {
        self.rest.is_empty() && self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        let mut hint = self.inner.size_hint();
        let rest = self.rest.len() as u64;
        hint.set_lower(hint.lower() + rest);
        if let Some(upper) = hint.upper() {
            hint.set_upper(upper + rest);
        }
        hint
    }
}

/// A connection's socket as hyper uses it, noting when a write finds the kernel's send
/// buffer full (and clearing that when a write is taken): what the write timeout watches.
struct WatchedIo {
    inner: TokioIo<TcpStream>,
    conn: Arc<Conn>,
    epoch: Instant,
}

impl WatchedIo {
    fn note<T>(
        &self,
        polled: Poll<std::io::Result<T>>,
        taken: impl Fn(&T) -> bool,
    ) -> Poll<std::io::Result<T>> {
        match &polled {
            Poll::Pending => {
                // Blocked from the first refused write on, until one is taken.
                let _ = self.conn.blocked_since_ms.compare_exchange(
                    0,
                    ms_since(self.epoch) + 1,
                    Ordering::SeqCst,
                    Ordering::SeqCst,
                );
            }
            Poll::Ready(Ok(v)) if taken(v) => self.conn.blocked_since_ms.store(0, Ordering::SeqCst),
            Poll::Ready(_) => {}
        }
        polled
    }
}

impl hyper::rt::Read for WatchedIo {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: hyper::rt::ReadBufCursor<'_>,
    ) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl hyper::rt::Write for WatchedIo {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        let polled = Pin::new(&mut self.inner).poll_write(cx, buf);
        self.note(polled, |n| *n > 0)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        let polled = Pin::new(&mut self.inner).poll_write_vectored(cx, bufs);
        self.note(polled, |n| *n > 0)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

/// Serves `app` on `listener` until `stop` turns `true`; then each connection finishes its
/// request in flight and closes (within `drain`).
pub(super) async fn accept_loop(
    listener: TcpListener,
    app: Router,
    settings: ConnectionSettings,
    identify: Identify,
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
        let (stream, peer) = match accepted {
            Ok(accepted) => accepted,
            Err(e) => {
                // Out of file descriptors and the like: wait a little rather than spin.
                tracing::warn!(error = %e, "accept failed");
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        let _ = stream.set_nodelay(true);
        // The kernel's buffer for what the client has not taken yet, bounded (it grows to
        // megabytes on its own): a reader that never reads then stalls the response within
        // a few pages, and the write timeout drops it.
        let _ = socket2::SockRef::from(&stream).set_send_buffer_size(SEND_BUFFER_BYTES);
        // Reap finished connection tasks.
        while tasks.try_join_next().is_some() {}
        let client = ClientKey::Address(peer.ip());
        if !registry.make_room(
            client,
            settings.max_connections,
            settings.max_connections_per_client,
        ) {
            refuse(stream, &overflow, settings);
            continue;
        }
        next_id += 1;
        let now = ms_since(epoch);
        let conn = Arc::new(Conn {
            client: Mutex::new(client),
            opened_ms: now,
            in_flight: AtomicUsize::new(0),
            idle_since_ms: AtomicU64::new(now),
            blocked_since_ms: AtomicU64::new(0),
            evict: Notify::new(),
        });
        registry.lock().insert(next_id, conn.clone());
        let registry = registry.clone();
        let app = app.clone();
        let stop = stop.clone();
        let identify = identify.clone();
        let id = next_id;
        tasks.spawn(async move {
            serve_connection(stream, app, conn, epoch, settings, identify, stop).await;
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
                    "the server holds {} connections (`--max-connections`), none idle, and this \
                     client already holds its share ({}, `--max-connections-per-client`) or \
                     no other client holds more than its share",
                    settings.max_connections, settings.max_connections_per_client
                ),
            );
            err.retry_after_s = Some(1);
            Ok::<Response, Infallible>(err.into_response())
        });
        let mut http = hyper::server::conn::http1::Builder::new();
        http.timer(TokioTimer::new())
            .keep_alive(false)
            .header_read_timeout(Duration::from_secs(settings.header_timeout_s.min(5)));
        let served = http.serve_connection(TokioIo::new(stream), service);
        let _ = tokio::time::timeout(Duration::from_secs(settings.write_timeout_s), served).await;
        overflow.fetch_sub(1, Ordering::SeqCst);
    });
}

async fn serve_connection(
    stream: TcpStream,
    app: Router,
    conn: Arc<Conn>,
    epoch: Instant,
    settings: ConnectionSettings,
    identify: Identify,
    mut stop: watch::Receiver<bool>,
) {
    let tracked = conn.clone();
    let io = WatchedIo {
        inner: TokioIo::new(stream),
        conn: conn.clone(),
        epoch,
    };
    let service = hyper::service::service_fn(move |req: Request<Incoming>| {
        if let Some(token) = identify(req.headers()) {
            tracked.set_client(ClientKey::Token(token));
        }
        let guard = InFlight::enter(&tracked, epoch);
        let app = app.clone();
        async move {
            let response = app.oneshot(req.map(Body::new)).await?;
            // The guard lives as long as the response body: a stream is a request in flight.
            Ok::<Response, Infallible>(response.map(move |inner| {
                Body::new(Tracked {
                    inner,
                    rest: Bytes::new(),
                    _guard: guard,
                })
            }))
        }
    });
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new())
        .header_read_timeout(Duration::from_secs(settings.header_timeout_s))
        .max_buf_size(settings.head_buffer_bytes.max(8192))
        .max_headers(settings.head_max_headers);
    let connection = http.serve_connection(io, service);
    tokio::pin!(connection);
    let idle = Duration::from_secs(settings.idle_timeout_s);
    let write_ms = settings.write_timeout_s.saturating_mul(1000);
    let mut closing = false;
    loop {
        let idle_for = Duration::from_millis(
            ms_since(epoch).saturating_sub(conn.idle_since_ms.load(Ordering::SeqCst)),
        );
        // Checked at least every second: a request may come (and its response stall) while
        // this waits, and the wait is not renewed until it ends.
        let check_in = idle
            .saturating_sub(idle_for)
            .clamp(Duration::from_millis(100), Duration::from_secs(1));
        tokio::select! {
            result = connection.as_mut() => {
                if let Err(e) = result {
                    tracing::debug!(error = %e, "connection ended with an error");
                }
                return;
            }
            () = conn.evict.notified() => {
                tracing::debug!("closed a connection to make room for another client's");
                return;
            }
            _ = stop.wait_for(|s| *s), if !closing => {
                closing = true;
                connection.as_mut().graceful_shutdown();
            }
            () = tokio::time::sleep(check_in) => {
                let now = ms_since(epoch);
                let blocked = conn.blocked_since_ms.load(Ordering::SeqCst);
                if blocked > 0 && now.saturating_sub(blocked - 1) >= write_ms {
                    tracing::info!(
                        write_timeout_s = settings.write_timeout_s,
                        "dropped a response whose client took nothing for the write timeout \
                         (an event stream resumes with Last-Event-ID)"
                    );
                    return;
                }
                let idle_now = conn.in_flight.load(Ordering::SeqCst) == 0
                    && now.saturating_sub(conn.idle_since_ms.load(Ordering::SeqCst))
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
    identify: Identify,
    shutdown: impl Future<Output = ()> + Send + 'static,
    on_shutdown: F,
    drain: Duration,
) where
    F: Future<Output = ()> + Send + 'static,
{
    let (stop_tx, stop_rx) = watch::channel(false);
    let server = tokio::spawn(accept_loop(
        listener, app, settings, identify, stop_rx, drain,
    ));
    shutdown.await;
    tracing::info!("shutting down: stopping the runs");
    on_shutdown.await;
    let _ = stop_tx.send(true);
    let _ = server.await;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn conn(client: ClientKey, opened_ms: u64, busy: bool) -> Arc<Conn> {
        Arc::new(Conn {
            client: Mutex::new(client),
            opened_ms,
            in_flight: AtomicUsize::new(usize::from(busy)),
            idle_since_ms: AtomicU64::new(opened_ms),
            blocked_since_ms: AtomicU64::new(0),
            evict: Notify::new(),
        })
    }

    #[test]
    fn at_the_bound_a_newcomer_takes_the_place_of_the_client_holding_the_most() {
        let hog = ClientKey::Address("127.0.0.2".parse().expect("an address"));
        let other = ClientKey::Address("127.0.0.3".parse().expect("an address"));
        let registry = Registry::default();
        for i in 0..6 {
            registry.lock().insert(i, conn(hog, i, true));
        }
        registry.lock().insert(6, conn(other, 6, true));
        registry
            .lock()
            .insert(7, conn(ClientKey::Token(0), 7, true));
        // Below the bound: room.
        assert!(registry.make_room(other, 9, 2));
        // At the bound, none idle: a newcomer under its share takes the hog's oldest.
        let newcomer = ClientKey::Address("127.0.0.1".parse().expect("an address"));
        assert!(registry.make_room(newcomer, 8, 2));
        assert!(!registry.lock().contains_key(&0));
        assert_eq!(registry.lock().len(), 7);
        // The hog itself is refused; so is anyone when nobody holds more than the share.
        registry.lock().insert(8, conn(newcomer, 8, true));
        assert!(!registry.make_room(hog, 8, 2));
        assert!(!registry.make_room(newcomer, 8, 8));
        // An idle connection goes first; but a client at its share replaces only its own
        // (the hog cannot close a newcomer's connection whose request has not come yet).
        registry
            .lock()
            .get(&7)
            .expect("a test connection")
            .in_flight
            .store(0, Ordering::SeqCst);
        assert!(!registry.make_room(hog, 8, 2));
        assert!(registry.lock().contains_key(&7));
        registry
            .lock()
            .get(&3)
            .expect("a test connection")
            .in_flight
            .store(0, Ordering::SeqCst);
        assert!(registry.make_room(hog, 8, 2));
        assert!(!registry.lock().contains_key(&3));
        assert!(registry.lock().contains_key(&7));
        // A client under its share takes an idle connection of one beyond it first.
        registry.lock().insert(3, conn(hog, 3, false));
        registry
            .lock()
            .get(&3)
            .expect("a test connection")
            .idle_since_ms
            .store(100, Ordering::SeqCst);
        assert!(registry.make_room(other, 8, 2));
        assert!(
            !registry.lock().contains_key(&3),
            "the hog's idle one, not the older idle 7"
        );
        assert!(registry.lock().contains_key(&7));
    }
}
