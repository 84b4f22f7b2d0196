//! Heavy requests (a figure drawn, an evaluation): at most `max_heavy` are worked on at once
//! and `heavy_queue` wait for a turn; beyond that, and after [`QUEUE_WAIT`] in the queue, a
//! 503 `busy` with `Retry-After`. A turn is taken before the request's body is read (a
//! waiting request holds nothing but its connection) and held until its response is sent
//! (a response nobody reads is dropped after the write timeout): so at most `max_heavy`
//! heavy requests' memory is ever held.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::response::Response;
use http_body_util::BodyExt;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

use super::error::{ApiError, BUSY};

/// The longest a heavy request waits in the queue.
pub(super) const QUEUE_WAIT: Duration = Duration::from_secs(30);

/// The turns of heavy work.
#[derive(Debug)]
pub(super) struct Heavy {
    slots: Arc<Semaphore>,
    max_heavy: usize,
    max_queue: usize,
    /// Requests waiting or at work.
    admitted: Arc<AtomicUsize>,
    /// A moving average of how long a turn lasts, ms (for `Retry-After`).
    mean_ms: Arc<AtomicU64>,
}

/// A turn of heavy work; the next waiting request goes when it is dropped.
#[derive(Debug)]
pub(super) struct Turn {
    _slot: OwnedSemaphorePermit,
    _admission: Admitted,
    started: Instant,
    mean_ms: Arc<AtomicU64>,
}

impl Drop for Turn {
    fn drop(&mut self) {
        let ms = u64::try_from(self.started.elapsed().as_millis()).unwrap_or(u64::MAX);
        let mean = self.mean_ms.load(Ordering::Relaxed);
        // An eighth of the new duration: a few slow turns raise the estimate quickly.
        self.mean_ms
            .store(mean - mean / 8 + ms / 8, Ordering::Relaxed);
    }
}

/// Releases the admission when the request leaves the queue or ends its turn.
#[derive(Debug)]
struct Admitted(Arc<AtomicUsize>);

impl Drop for Admitted {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

impl Heavy {
    pub(super) fn new(max_heavy: usize, max_queue: usize) -> Heavy {
        Heavy {
            slots: Arc::new(Semaphore::new(max_heavy)),
            max_heavy,
            max_queue,
            admitted: Arc::new(AtomicUsize::new(0)),
            mean_ms: Arc::new(AtomicU64::new(1000)),
        }
    }

    /// A turn for `what` (a figure, an evaluation), waiting in the queue if need be; 503
    /// `busy` when the queue is full or the wait too long.
    pub(super) async fn turn(&self, what: &str) -> Result<Turn, ApiError> {
        let admitted = self.admitted.fetch_add(1, Ordering::SeqCst);
        let admission = Admitted(self.admitted.clone());
        if admitted >= self.max_heavy + self.max_queue {
            return Err(self.busy(
                what,
                format!(
                    "{} heavy requests are at work and {} wait (`--max-heavy`, `--heavy-queue`)",
                    self.max_heavy, self.max_queue
                ),
                admitted,
            ));
        }
        let slot = tokio::time::timeout(QUEUE_WAIT, self.slots.clone().acquire_owned()).await;
        match slot {
            Ok(Ok(slot)) => Ok(Turn {
                _slot: slot,
                _admission: admission,
                started: Instant::now(),
                mean_ms: self.mean_ms.clone(),
            }),
            _ => Err(self.busy(
                what,
                format!("it waited {} s for a turn", QUEUE_WAIT.as_secs()),
                admitted,
            )),
        }
    }

    /// 503 `busy`, with when a turn should be free: the turns ahead of a newcomer, at the
    /// average duration of a turn, shared by the slots.
    fn busy(&self, what: &str, why: String, ahead: usize) -> ApiError {
        let mean_s = self.mean_ms.load(Ordering::Relaxed) as f64 / 1000.0;
        let wait_s =
            (ahead.saturating_sub(self.max_heavy) + 1) as f64 * mean_s / self.max_heavy as f64;
        let mut err = ApiError::new(BUSY, format!("{what} was refused: {why}"));
        err.retry_after_s = Some(wait_s.ceil().clamp(1.0, 60.0) as u64);
        err
    }
}

/// `response` with `turn` held until its body is sent (or dropped).
pub(super) fn hold(response: Response, turn: Turn) -> Response {
    response.map(|body| {
        Body::new(body.map_frame(move |frame| {
            let _ = &turn;
            frame
        }))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn beyond_the_slots_and_the_queue_a_request_is_busy_with_retry_after() {
        let heavy = Arc::new(Heavy::new(1, 1));
        let first = heavy.turn("a figure").await.expect("a slot");
        // The second waits in the queue; the third finds it full.
        let queued = {
            let heavy = heavy.clone();
            tokio::spawn(async move { heavy.turn("a figure").await.map(|_| ()) })
        };
        tokio::time::sleep(Duration::from_millis(50)).await;
        let err = heavy.turn("an evaluation").await.expect_err("busy");
        assert_eq!(err.problem, BUSY);
        assert!(err.retry_after_s.is_some_and(|s| (1..=60).contains(&s)));
        assert!(err.detail.contains("--heavy-queue"), "{}", err.detail);
        drop(first);
        queued
            .await
            .expect("the queued turn")
            .expect("the queued request gets its turn");
        // Every admission was given back.
        assert_eq!(heavy.admitted.load(Ordering::SeqCst), 0);
    }
}
