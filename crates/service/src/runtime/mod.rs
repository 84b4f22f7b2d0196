//! Running sessions: each run executes on its own OS thread (never on an async worker),
//! records its events in the [`Store`] as it goes and publishes them to live subscribers.
//!
//! - A bound on concurrent runs ([`RuntimeSettings::max_runs`]); beyond it a start is refused
//!   with a hint of when a slot frees ([`StartError::AtCapacity`]).
//! - Pacing: as fast as possible, or N times real time (for live viewing).
//! - Cancellation and shutdown stop a run between two steps; its records up to there stay,
//!   closed by an `end` event.
//! - Events are numbered per run from 1. Each batch is **committed before it is published**,
//!   so a subscriber that subscribes first and then reads the store up to the live point
//!   misses nothing; one that falls behind the broadcast goes back to the store. A slow
//!   subscriber therefore never slows a run or other subscribers.
//! - A run cut off by a crash is closed as `interrupted` when the next runtime starts on
//!   the same store ([`Store::recover_interrupted`]); on a store shared by replicas
//!   (PostgreSQL), by any other replica once the dead one's heartbeat is older than the
//!   lease ([`Store::reap`]).
//! - Beyond the bound a run may wait in the database's queue (`max_queued`): whichever
//!   replica has a free slot claims it (`replica.rs`).

mod replica;
mod session;

use std::collections::HashMap;
use std::fmt;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use tokio::sync::{Semaphore, broadcast, oneshot, watch};

use crate::limits::{LimitExceeded, Limits};
use crate::store::{Event, RunId, RunStatus, Store, StoreError};
use reasonable_base::settings::{SettingError, Validator};
use reasonable_base::text::Source;
use reasonable_dsl::Program;
use reasonable_episode::scenario::Scenario;
use reasonable_supervisor::Mode;

/// The runtime's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RuntimeSettings {
    /// Runs executing at once; a start beyond it is refused. Default 16.
    pub max_runs: usize,
    /// Longest accepted run, in control steps (`time.limit_s / time.dt_s`). Default 36 000
    /// (an hour of simulated time at 0.1 s).
    pub max_run_steps: u64,
    /// Events a live subscriber may fall behind before it must read the rest from the store.
    /// Default 1024 (a few paper runs).
    pub broadcast_capacity: usize,
    /// Most events written in one transaction. Default 64.
    pub batch_events: usize,
    /// Longest an event of an unpaced run waits before it is written and published, ms.
    /// Paced runs write every step. Default 50.
    pub batch_interval_ms: u64,
    /// A run's outputs (`max_run_outputs`) and the size of its step events
    /// (`max_step_event_bytes`); the other limits are the server's.
    pub limits: Limits,
    /// Ended runs kept: the newest this many (`--retain-runs`); `None` keeps them all.
    /// Default 1000.
    pub retain_runs: Option<u64>,
    /// Ended runs kept for this many days after they ended (`--retain-days`); `None`
    /// keeps them for ever. Default 30.
    pub retain_days: Option<u64>,
    /// Runs that may wait in the database for a free slot (on any replica) when this one
    /// has none (`--max-queued`); beyond it a start is refused. Default 0: none wait.
    pub max_queued: u64,
    /// A replica whose last heartbeat is older than this is taken for dead, ms (`--lease-s`);
    /// its runs are closed as `interrupted` by another. Default 10 000.
    pub lease_ms: u64,
    /// How often this replica signs of life, looks for dead ones and for queued runs, ms.
    /// Default 1000.
    pub heartbeat_ms: u64,
}

impl Default for RuntimeSettings {
    fn default() -> Self {
        Self {
            max_runs: 16,
            max_run_steps: 36_000,
            broadcast_capacity: 1024,
            batch_events: 64,
            batch_interval_ms: 50,
            limits: Limits::default(),
            retain_runs: Some(1000),
            retain_days: Some(30),
            max_queued: 0,
            lease_ms: 10_000,
            heartbeat_ms: 1000,
        }
    }
}

impl RuntimeSettings {
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_count("max_runs", self.max_runs, 1, 10_000);
        v.check_count(
            "max_run_steps",
            usize::try_from(self.max_run_steps).unwrap_or(usize::MAX),
            1,
            10_000_000,
        );
        v.check_count("broadcast_capacity", self.broadcast_capacity, 16, 1 << 20);
        v.check_count("batch_events", self.batch_events, 1, 100_000);
        v.check_count(
            "batch_interval_ms",
            usize::try_from(self.batch_interval_ms).unwrap_or(usize::MAX),
            0,
            10_000,
        );
        if let Some(n) = self.retain_runs {
            v.check_count(
                "retain_runs",
                usize::try_from(n).unwrap_or(usize::MAX),
                1,
                100_000_000,
            );
        }
        if let Some(d) = self.retain_days {
            v.check_count(
                "retain_days",
                usize::try_from(d).unwrap_or(usize::MAX),
                1,
                100_000,
            );
        }
        v.check_count(
            "max_queued",
            usize::try_from(self.max_queued).unwrap_or(usize::MAX),
            0,
            1_000_000,
        );
        v.check_count(
            "heartbeat_ms",
            usize::try_from(self.heartbeat_ms).unwrap_or(usize::MAX),
            10,
            60_000,
        );
        v.check_count(
            "lease_ms",
            usize::try_from(self.lease_ms).unwrap_or(usize::MAX),
            100,
            3_600_000,
        );
        let mut errors = v.finish().err().unwrap_or_default();
        if self.lease_ms < 3 * self.heartbeat_ms {
            errors.push(SettingError::new(
                "lease_ms",
                format!(
                    "{} ms is less than three heartbeats ({} ms each): a live replica would be \
                     taken for dead",
                    self.lease_ms, self.heartbeat_ms
                ),
            ));
        }
        errors.extend(self.limits.validate().err().unwrap_or_default());
        if errors.is_empty() {
            Ok(())
        } else {
            Err(errors)
        }
    }
}

/// How fast a run goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pace {
    /// As fast as the machine allows.
    Max,
    /// This many times real time: 1.0 shows the run as it would unfold.
    RealTime(f64),
}

impl Pace {
    /// Slowest and fastest accepted real-time factors.
    pub const MIN_FACTOR: f64 = 0.01;
    pub const MAX_FACTOR: f64 = 1000.0;

    /// A real-time factor within [`Pace::MIN_FACTOR`, `Pace::MAX_FACTOR`].
    pub fn real_time(factor: f64) -> Result<Pace, SettingError> {
        let mut v = Validator::new();
        v.check_range("pace", factor, Pace::MIN_FACTOR, Pace::MAX_FACTOR);
        v.finish()
            .map(|()| Pace::RealTime(factor))
            .map_err(|mut e| e.remove(0))
    }

    /// `max`, or a real-time factor (`1`, `2.5`).
    pub fn parse(text: &str) -> Result<Pace, SettingError> {
        let text = text.trim();
        if text.eq_ignore_ascii_case("max") {
            return Ok(Pace::Max);
        }
        match text.parse::<f64>() {
            Ok(f) => Pace::real_time(f),
            Err(_) => Err(SettingError::new(
                "pace",
                format!("`{text}` is neither `max` nor a number"),
            )
            .with_allowed(format!(
                "`max`, or a real-time factor {} ..= {}",
                Pace::MIN_FACTOR,
                Pace::MAX_FACTOR
            ))),
        }
    }
}

impl fmt::Display for Pace {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Pace::Max => f.write_str("max"),
            Pace::RealTime(x) => write!(f, "{x}"),
        }
    }
}

/// A run to start: the parsed scenario and compiled stakeholders, plus the documents they
/// came from (stored with the run).
#[derive(Debug, Clone)]
pub struct RunSpec {
    pub scenario: Scenario,
    /// The scenario's file name, as submitted (shown in diagnostics).
    pub scenario_file: String,
    pub scenario_text: String,
    pub stakeholder_sources: Vec<Source>,
    /// No stakeholder files were submitted; the paper's embedded ones are used.
    pub default_stakeholders: bool,
    pub program: Program,
    pub mode: Mode,
    pub pace: Pace,
    /// The `KEY=VALUE` overrides `scenario` and `program` were made with (key, value), to
    /// record with the run.
    pub overrides: Vec<(String, String)>,
}

/// Why a run was not started.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StartError {
    #[error("{running} runs are executing, the most allowed at once")]
    AtCapacity {
        running: usize,
        /// When a slot should be free, s (a hint for `Retry-After`).
        retry_after_s: u64,
    },
    #[error("the server is shutting down")]
    ShuttingDown,
    /// The scenario's settings are invalid for a run.
    #[error("the scenario is invalid")]
    Invalid(Vec<SettingError>),
    #[error("the run would take {steps} steps; the limit is {max}")]
    TooLong { steps: u64, max: u64 },
    #[error(transparent)]
    Limit(#[from] LimitExceeded),
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("cannot start the run: {0}")]
    Internal(String),
}

/// What a cancel did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CancelOutcome {
    /// The run was stopped and its log closed.
    Cancelled,
    /// The run is not executing (already ended, or unknown): nothing to cancel.
    NotRunning,
    /// The stop was requested but the run did not confirm in time; it stops at its next
    /// step.
    Pending,
}

/// A message to a run's thread.
#[derive(Debug, Clone)]
enum Control {
    Stop { status: RunStatus, detail: String },
}

/// A run being executed: how to reach it.
#[derive(Debug)]
struct LiveRun {
    events: broadcast::Sender<Arc<Event>>,
    control: std::sync::mpsc::Sender<Control>,
    done: watch::Receiver<bool>,
    pace: Pace,
    limit_s: f64,
    /// Simulated time reached, s, as `f64` bits (for the `Retry-After` estimate).
    t_s_bits: Arc<AtomicU64>,
}

#[derive(Debug)]
struct Inner {
    store: Arc<Store>,
    settings: RuntimeSettings,
    slots: Arc<Semaphore>,
    live: Mutex<HashMap<RunId, LiveRun>>,
    accepting: AtomicBool,
    /// A thread is deleting the logs of deleted runs ([`Inner::reclaim`]).
    purging: Arc<AtomicBool>,
    /// This process's name among the replicas: `runs.owner` of the runs it executes.
    replica: String,
    started_ms: i64,
    /// Wakes the replica's loop: a slot freed, or the runtime is stopping.
    wake: Arc<tokio::sync::Notify>,
}

impl Inner {
    /// Deletes the ended runs beyond the retention (`retain_runs`, `retain_days`).
    fn prune(&self) {
        let s = &self.settings;
        if s.retain_runs.is_none() && s.retain_days.is_none() {
            return;
        }
        let before = s.retain_days.map(|d| {
            now_ms().saturating_sub(
                i64::try_from(d)
                    .unwrap_or(i64::MAX / 2)
                    .saturating_mul(86_400_000),
            )
        });
        match self.store.prune(s.retain_runs, before) {
            Ok(ids) if !ids.is_empty() => {
                tracing::info!(
                    runs = ids.len(),
                    first = ids[0],
                    "deleted runs beyond the retention"
                );
                self.reclaim();
            }
            Ok(_) => {}
            Err(e) => tracing::warn!(error = %e, "could not delete runs beyond the retention"),
        }
    }

    /// Deletes the logs of deleted runs on a thread of its own, a batch at a time (so that
    /// other writes go between them), unless one is at it already.
    fn reclaim(&self) {
        if self.purging.swap(true, Ordering::SeqCst) {
            return;
        }
        let store = self.store.clone();
        let purging = self.purging.clone();
        let spawned = std::thread::Builder::new()
            .name("purge".to_owned())
            .spawn(move || {
                loop {
                    match store.purge_deleted() {
                        Ok(true) => std::thread::yield_now(),
                        Ok(false) => {
                            purging.store(false, Ordering::SeqCst);
                            // A run deleted as this pass ended (its `reclaim` saw this one
                            // at work): go on, unless another thread took over.
                            match store.purge_deleted() {
                                Ok(true) if !purging.swap(true, Ordering::SeqCst) => {}
                                _ => return,
                            }
                        }
                        Err(e) => {
                            tracing::warn!(error = %e, "could not delete a deleted run's log; retrying at the next maintenance");
                            purging.store(false, Ordering::SeqCst);
                            return;
                        }
                    }
                }
            });
        if spawned.is_err() {
            self.purging.store(false, Ordering::SeqCst);
        }
    }

    fn live(&self) -> MutexGuard<'_, HashMap<RunId, LiveRun>> {
        // The map stays consistent under a panic (single inserts and removes).
        self.live
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

/// Owns the executing runs. Cheap to clone (a handle).
#[derive(Debug, Clone)]
pub struct Runtime {
    inner: Arc<Inner>,
}

/// Wall-clock time now, ms since the Unix epoch.
pub fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| i64::try_from(d.as_millis()).unwrap_or(i64::MAX))
        .unwrap_or(0)
}

impl Runtime {
    /// A runtime over `store`. Runs the store left `running` (a crash, a kill) are closed as
    /// `interrupted` first; their ids are returned.
    pub fn new(
        store: Arc<Store>,
        settings: RuntimeSettings,
    ) -> Result<(Runtime, Vec<RunId>), RuntimeError> {
        settings.validate().map_err(RuntimeError::Settings)?;
        let started_ms = now_ms();
        let replica = replica::name(started_ms);
        let recovered = if store.is_shared() {
            // Other replicas may be running: only the runs of dead ones are closed.
            store.reap(&replica, started_ms, settings.lease_ms as i64)
        } else {
            store.recover_interrupted(started_ms)
        };
        let recovered = match recovered {
            Ok(ids) => ids,
            // A full disk (even after the reserve was given back) must not stop a start:
            // the runs are closed at the next start; reads work meanwhile.
            Err(e @ StoreError::Full(_)) => {
                tracing::error!(error = %e, "cannot mark the runs cut off by the last shutdown: the disk is full");
                Vec::new()
            }
            Err(e) => return Err(e.into()),
        };
        if !recovered.is_empty() {
            tracing::warn!(runs = ?recovered, "marked runs cut off by the last shutdown as interrupted");
        }
        match store.heartbeat(&replica, started_ms, started_ms) {
            Ok(_) => {}
            Err(e @ StoreError::Full(_)) => {
                tracing::error!(error = %e, "cannot record this replica's heartbeat: the disk is full");
            }
            Err(e) => return Err(e.into()),
        }
        let runtime = Runtime {
            inner: Arc::new(Inner {
                slots: Arc::new(Semaphore::new(settings.max_runs)),
                store,
                settings,
                live: Mutex::new(HashMap::new()),
                accepting: AtomicBool::new(true),
                purging: Arc::new(AtomicBool::new(false)),
                replica,
                started_ms,
                wake: Arc::new(tokio::sync::Notify::new()),
            }),
        };
        replica::spawn(&runtime.inner).map_err(|e| {
            RuntimeError::Store(StoreError::Database(format!(
                "cannot start the replica's thread: {e}"
            )))
        })?;
        Ok((runtime, recovered))
    }

    /// This process's name among the replicas of its database (`runs.owner`).
    pub fn replica(&self) -> &str {
        &self.inner.replica
    }

    pub fn store(&self) -> &Arc<Store> {
        &self.inner.store
    }

    pub fn settings(&self) -> &RuntimeSettings {
        &self.inner.settings
    }

    /// Runs executing now.
    pub fn running(&self) -> usize {
        self.inner.live().len()
    }

    /// Whether the run is executing in this process.
    pub fn is_live(&self, id: RunId) -> bool {
        self.inner.live().contains_key(&id)
    }

    /// Housekeeping (blocking: call it from a blocking thread): deletes the ended runs
    /// beyond the retention (and the logs of deleted runs) and re-creates the disk reserve
    /// once there is room.
    pub fn maintain(&self) {
        self.inner.prune();
        self.inner.reclaim();
        self.inner.store.restore_reserve();
    }

    /// After a run was deleted: its log is deleted in the background.
    pub fn reclaim(&self) {
        self.inner.reclaim();
    }

    /// Starts a run on its own thread; returns once it is stored (its id is then valid
    /// everywhere) and its initial plan made.
    pub async fn start(&self, spec: RunSpec) -> Result<RunId, StartError> {
        if !self.inner.accepting.load(Ordering::SeqCst) {
            return Err(StartError::ShuttingDown);
        }
        let steps = spec.scenario.time.max_steps();
        let max = self.inner.settings.max_run_steps;
        if steps > max {
            return Err(StartError::TooLong { steps, max });
        }
        let evaluated = crate::limits::as_evaluated(&spec.program, &spec.scenario);
        self.inner
            .settings
            .limits
            .check_outputs(steps, &evaluated, "the run's outputs")?;
        let Ok(permit) = self.inner.slots.clone().try_acquire_owned() else {
            return self.enqueue(spec).await;
        };
        let (reply_tx, reply_rx) = oneshot::channel();
        let inner = self.inner.clone();
        std::thread::Builder::new()
            .name("run".to_owned())
            .spawn(move || session::run(inner, spec, permit, reply_tx))
            .map_err(|e| StartError::Internal(e.to_string()))?;
        reply_rx
            .await
            .map_err(|_| StartError::Internal("the run's thread ended before it started".into()))?
    }

    /// No slot here: the run waits in the database for a replica with room, if the queue
    /// has room (`max_queued`), checked as a started run is.
    async fn enqueue(&self, spec: RunSpec) -> Result<RunId, StartError> {
        let max_queued = self.inner.settings.max_queued;
        let at_capacity = || StartError::AtCapacity {
            running: self.inner.settings.max_runs,
            retry_after_s: self.retry_after_s(),
        };
        if max_queued == 0 {
            return Err(at_capacity());
        }
        let inner = self.inner.clone();
        let queued = tokio::task::spawn_blocking(move || {
            // Replicas queueing at once may pass the bound by a few runs each.
            if inner.store.count_queued()? >= max_queued {
                return Ok(None);
            }
            let prepared = session::prepare(&inner, spec, None)?;
            inner
                .store
                .create_run(&prepared.new_run)
                .map(Some)
                .map_err(StartError::Store)
        })
        .await
        .map_err(|e| StartError::Internal(e.to_string()))??;
        let id = queued.ok_or_else(at_capacity)?;
        tracing::info!(run = id, "run queued");
        // A slot may have freed meanwhile.
        self.inner.wake.notify_one();
        Ok(id)
    }

    /// A receiver of the run's next events, or `None` when it is not executing (then the
    /// store holds its whole log, `end` event included).
    pub fn subscribe(&self, id: RunId) -> Option<broadcast::Receiver<Arc<Event>>> {
        self.inner.live().get(&id).map(|r| r.events.subscribe())
    }

    /// Stops a run between two steps; waits (up to `wait`) until its log is closed. A run
    /// of another replica is stopped by that replica at its next heartbeat; a queued one
    /// is closed at once.
    pub async fn cancel(&self, id: RunId, wait: Duration) -> CancelOutcome {
        let done = {
            let live = self.inner.live();
            match live.get(&id) {
                Some(run) => {
                    let stop = Control::Stop {
                        status: RunStatus::Cancelled,
                        detail: "cancelled by a client".to_owned(),
                    };
                    if run.control.send(stop).is_err() {
                        return CancelOutcome::NotRunning;
                    }
                    Some(run.done.clone())
                }
                None => None,
            }
        };
        let Some(done) = done else {
            return self.cancel_elsewhere(id, wait).await;
        };
        if wait_done(done, wait).await {
            CancelOutcome::Cancelled
        } else {
            CancelOutcome::Pending
        }
    }

    async fn cancel_elsewhere(&self, id: RunId, wait: Duration) -> CancelOutcome {
        let store = self.inner.store.clone();
        let asked = tokio::task::spawn_blocking(move || store.request_cancel(id, now_ms())).await;
        match asked {
            Ok(Ok(Some(true))) => return CancelOutcome::Cancelled,
            Ok(Ok(Some(false))) => {}
            Ok(Ok(None)) => return CancelOutcome::NotRunning,
            Ok(Err(e)) => {
                tracing::warn!(run = id, error = %e, "cannot ask for the run's cancel");
                return CancelOutcome::NotRunning;
            }
            Err(_) => return CancelOutcome::NotRunning,
        }
        let deadline = Instant::now() + wait;
        while Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(50)).await;
            let store = self.inner.store.clone();
            let row = tokio::task::spawn_blocking(move || store.run(id)).await;
            if let Ok(Ok(Some(row))) = row
                && row.status.is_final()
            {
                return CancelOutcome::Cancelled;
            }
        }
        CancelOutcome::Pending
    }

    /// Refuses new runs, stops the executing ones as `interrupted` and waits (up to `grace`)
    /// for their logs to be closed. A run that does not stop in time is closed as
    /// `interrupted` at the next start.
    pub async fn shutdown(&self, grace: Duration) {
        self.inner.accepting.store(false, Ordering::SeqCst);
        let waits: Vec<watch::Receiver<bool>> = {
            let live = self.inner.live();
            live.values()
                .map(|run| {
                    let _ = run.control.send(Control::Stop {
                        status: RunStatus::Interrupted,
                        detail: "the server shut down during the run".to_owned(),
                    });
                    run.done.clone()
                })
                .collect()
        };
        let deadline = Instant::now() + grace;
        for done in waits {
            let left = deadline.saturating_duration_since(Instant::now());
            wait_done(done, left).await;
        }
        self.inner.wake.notify_one();
        if self.running() == 0 {
            // Gone cleanly: no other replica need wait out the lease for it.
            let inner = self.inner.clone();
            let _ = tokio::task::spawn_blocking(move || inner.store.leave(&inner.replica)).await;
        }
    }

    /// The soonest a slot is sure to free, s: 1 when an unpaced run is executing (runs take
    /// about a second), else the smallest remaining wall time of a paced one.
    fn retry_after_s(&self) -> u64 {
        let live = self.inner.live();
        let soonest = live
            .values()
            .map(|r| match r.pace {
                Pace::Max => 1.0,
                Pace::RealTime(f) => {
                    let t_s = f64::from_bits(r.t_s_bits.load(Ordering::Relaxed));
                    (r.limit_s - t_s).max(0.0) / f
                }
            })
            .fold(f64::INFINITY, f64::min);
        if soonest.is_finite() {
            soonest.ceil().clamp(1.0, 3600.0) as u64
        } else {
            1
        }
    }
}

async fn wait_done(mut done: watch::Receiver<bool>, wait: Duration) -> bool {
    tokio::time::timeout(wait, done.wait_for(|d| *d))
        .await
        .is_ok_and(|r| r.is_ok())
        // The sender is dropped only after it sent `true`.
        || *done.borrow()
}

/// Why a runtime could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RuntimeError {
    #[error("invalid runtime settings: {}", .0.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
    Settings(Vec<SettingError>),
    #[error(transparent)]
    Store(#[from] StoreError),
}

#[cfg(test)]
mod tests;
