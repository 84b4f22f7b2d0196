//! One run's thread: build the episode, store the run, step it with pacing and control,
//! record and publish its events.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, TryRecvError};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use tokio::sync::{OwnedSemaphorePermit, broadcast, oneshot, watch};

use super::{Control, Inner, LiveRun, Pace, RunSpec, StartError, now_ms};
use crate::limits::LimitExceeded;
use crate::store::{Event, EventData, NewRun, Progress, RunEnd, RunId, RunStatus, StoreError};
use reasonable_episode::episode::{Episode, StepOutcome};
use reasonable_episode::records::StepRecord;
use reasonable_format::records::StepView;

/// Bytes of `value` as JSON, without keeping the text.
fn json_len<T: serde::Serialize>(value: &T) -> usize {
    struct Count(usize);
    impl std::io::Write for Count {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0 += buf.len();
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    let mut count = Count(0);
    match serde_json::to_writer(&mut count, value) {
        Ok(()) => count.0,
        Err(_) => usize::MAX,
    }
}

/// The step's event is within `max_step_event_bytes` (as the JSON clients receive); its
/// bytes.
fn check_step_size(record: &StepRecord, max: usize) -> Result<usize, LimitExceeded> {
    let len = json_len(&StepView::from(record));
    if len > max {
        return Err(LimitExceeded::new(
            "max_step_event_bytes",
            max as u64,
            len as u64,
            format!("bytes of the step event at t = {} s", record.t_s),
        ));
    }
    Ok(len)
}

/// What makes a step record large, for the detail of `max_run_bytes`.
fn step_contents(record: &StepRecord) -> String {
    let terms: usize = record.stakeholders.iter().map(|s| s.terms.0.len()).sum();
    format!(
        "{} agents, {} stakeholders as evaluated, {terms} reason terms",
        record.agents.len(),
        record.stakeholders.len()
    )
}

/// Removes the run from the live map and signals `done` when the thread ends, however it
/// ends (a panic included), so that cancels and shutdowns never wait for a dead run.
struct LiveGuard {
    inner: Arc<Inner>,
    id: RunId,
    done: watch::Sender<bool>,
    /// The run's slot, given back before the replica's loop is woken.
    permit: Option<OwnedSemaphorePermit>,
}

impl Drop for LiveGuard {
    fn drop(&mut self) {
        self.inner.live().remove(&self.id);
        let _ = self.done.send(true);
        // A slot frees as the thread ends: the replica's loop may claim a queued run.
        drop(self.permit.take());
        self.inner.wake.notify_one();
    }
}

/// A run checked and ready to execute: its episode, with the first step taken.
pub(super) struct Prepared {
    episode: Episode,
    first: Option<StepOutcome>,
    pub(super) new_run: NewRun,
    pace: Pace,
    dt_s: f64,
    limit_s: f64,
}

/// Builds the run's episode and takes its first step, which shows how large each step event
/// will be: a run that would exceed a limit is refused before it is stored rather than
/// failed later. `owner`: the replica that will run it, or `None` to queue it.
pub(super) fn prepare(
    inner: &Inner,
    spec: RunSpec,
    owner: Option<String>,
) -> Result<Prepared, StartError> {
    let RunSpec {
        scenario,
        scenario_file,
        scenario_text,
        stakeholder_sources,
        default_stakeholders,
        program,
        mode,
        pace,
        overrides,
    } = spec;
    let dt_s = scenario.time.dt_s;
    let limit_s = scenario.time.limit_s;
    let max_steps = scenario.time.max_steps();
    let scenario_name = scenario.scenario.name.clone();
    let mut episode = Episode::new(scenario, Some(program), mode).map_err(StartError::Invalid)?;
    episode.record_overrides(overrides.clone());
    let new_run = NewRun {
        created_ms: now_ms(),
        mode,
        pace: pace.to_string(),
        scenario_name,
        scenario_file,
        scenario_text,
        default_stakeholders,
        stakeholders: episode.stakeholder_names(),
        sources: stakeholder_sources,
        overrides,
        dt_s,
        owner,
    };
    // The first step shows how large each step event will be: refuse the run before it is
    // stored rather than fail it later.
    // So does the run's size: every step record is about as large as the first (the same
    // agents and stakeholders), so the run is refused when its step limit's worth would pass
    // `max_run_bytes` (and stopped should it grow past it after all).
    let limits = &inner.settings.limits;
    let first = episode.step();
    if let Some(first) = &first {
        let bytes = check_step_size(&first.record, limits.max_step_event_bytes)?;
        limits
            .check_run_bytes(
                max_steps.saturating_add(1),
                bytes as u64,
                &step_contents(&first.record),
            )
            .map_err(StartError::Limit)?;
    }
    Ok(Prepared {
        episode,
        first,
        new_run,
        pace,
        dt_s,
        limit_s,
    })
}

/// Checks, stores and executes a new run; `reply` gets its id once it is stored.
pub(super) fn run(
    inner: Arc<Inner>,
    spec: RunSpec,
    permit: OwnedSemaphorePermit,
    reply: oneshot::Sender<Result<RunId, StartError>>,
) {
    let prepared = match prepare(&inner, spec, Some(inner.replica.clone())) {
        Ok(p) => p,
        Err(e) => {
            let _ = reply.send(Err(e));
            return;
        }
    };
    let id = match inner.store.create_run(&prepared.new_run) {
        Ok(id) => id,
        Err(e) => {
            let _ = reply.send(Err(StartError::Store(e)));
            return;
        }
    };
    execute(inner, prepared, id, permit, Some(reply));
}

/// Executes a stored run (`running`, owned by this replica) to its end.
pub(super) fn execute(
    inner: Arc<Inner>,
    prepared: Prepared,
    id: RunId,
    permit: OwnedSemaphorePermit,
    reply: Option<oneshot::Sender<Result<RunId, StartError>>>,
) {
    let Prepared {
        mut episode,
        first,
        new_run,
        pace,
        dt_s,
        limit_s,
    } = prepared;
    let mode = new_run.mode;
    let (events, _) = broadcast::channel(inner.settings.broadcast_capacity);
    let (control_tx, control) = mpsc::channel();
    let (done_tx, done_rx) = watch::channel(false);
    let t_s_bits = Arc::new(AtomicU64::new(0.0f64.to_bits()));
    inner.live().insert(
        id,
        LiveRun {
            events: events.clone(),
            control: control_tx,
            done: done_rx,
            pace,
            limit_s,
            t_s_bits: t_s_bits.clone(),
        },
    );
    // The slot is held until the thread ends.
    let _guard = LiveGuard {
        inner: inner.clone(),
        id,
        done: done_tx,
        permit: Some(permit),
    };
    // The client may have gone; the run is stored and goes on regardless.
    if let Some(reply) = reply {
        let _ = reply.send(Ok(id));
    }
    tracing::info!(run = id, mode = mode.as_str(), %pace, "run started");

    let zero = Progress {
        last_seq: 0,
        steps: 0,
        replans: 0,
        last_t_s: None,
        now_ms: 0,
    };
    let mut recorder = Recorder {
        inner: &inner,
        id,
        events,
        pending: Vec::with_capacity(inner.settings.batch_events),
        oldest_pending: None,
        progress: zero,
        stored: zero,
    };
    let stepping = Stepping {
        control: &control,
        pace,
        dt_s,
        t_s_bits: &t_s_bits,
        max_step_event_bytes: inner.settings.limits.max_step_event_bytes,
        max_run_bytes: inner.settings.limits.max_run_bytes,
    };
    let end = step_until_end(&mut episode, first, &mut recorder, &stepping);
    match end {
        Ok(end) => tracing::info!(
            run = id,
            status = end.status.as_str(),
            steps = recorder.progress.steps,
            replans = recorder.progress.replans,
            "run ended"
        ),
        // Another replica closed it (this one was taken for dead): nothing more to record.
        Err(StoreError::NotRunning(_)) => {
            tracing::warn!(run = id, "the run was closed by another replica; stopped");
        }
        Err(e) => {
            tracing::error!(run = id, error = %e, "run failed: its records could not be stored");
            recorder.fail(&e, &control);
        }
    }
    inner.prune();
}

/// How a run steps.
struct Stepping<'a> {
    control: &'a Receiver<Control>,
    pace: Pace,
    dt_s: f64,
    t_s_bits: &'a AtomicU64,
    max_step_event_bytes: usize,
    max_run_bytes: u64,
}

/// Steps the episode to its end (or a stop), recording every event; `first` is the step
/// already taken.
fn step_until_end(
    episode: &mut Episode,
    mut first: Option<StepOutcome>,
    recorder: &mut Recorder<'_>,
    how: &Stepping<'_>,
) -> Result<RunEnd, StoreError> {
    let Stepping {
        control,
        pace,
        dt_s,
        t_s_bits,
        max_step_event_bytes,
        max_run_bytes,
    } = *how;
    let started = Instant::now();
    let mut stop = None;
    let mut steps_done: u64 = 0;
    // Bytes of the step events so far (their JSON), against `max_run_bytes`.
    let mut run_bytes: u64 = 0;
    loop {
        if stop.is_none() {
            stop = match control.try_recv() {
                Ok(Control::Stop { status, detail }) => Some((status, detail)),
                Err(TryRecvError::Empty | TryRecvError::Disconnected) => None,
            };
        }
        if let Some((status, detail)) = stop.take() {
            let end = RunEnd {
                status,
                summary: Some(episode.cancel()),
                detail: Some(detail),
            };
            recorder.push(EventData::End(end.clone()));
            recorder.flush()?;
            return Ok(end);
        }
        let Some(outcome) = first.take().or_else(|| episode.step()) else {
            // Unreachable: the outcome that ends the episode returns below.
            let end = RunEnd {
                status: RunStatus::Finished,
                summary: None,
                detail: Some("the episode ended without a summary".to_owned()),
            };
            recorder.push(EventData::End(end.clone()));
            recorder.flush()?;
            return Ok(end);
        };
        steps_done += 1;
        let sized = check_step_size(&outcome.record, max_step_event_bytes).and_then(|bytes| {
            run_bytes = run_bytes.saturating_add(bytes as u64);
            if run_bytes > max_run_bytes {
                return Err(LimitExceeded::new(
                    "max_run_bytes",
                    max_run_bytes,
                    run_bytes,
                    format!(
                        "bytes of the run's step events at t = {} s",
                        outcome.record.t_s
                    ),
                ));
            }
            Ok(())
        });
        if let Err(limit) = sized {
            // Recorded as the run's outcome: the step is not stored, the run ends.
            let end = RunEnd {
                status: RunStatus::Failed,
                summary: Some(episode.cancel()),
                detail: Some(format!("{limit}; the run was stopped")),
            };
            recorder.push(EventData::End(end.clone()));
            recorder.flush()?;
            return Ok(end);
        }
        t_s_bits.store(outcome.record.t_s.to_bits(), Ordering::Relaxed);
        recorder.push(EventData::Step(outcome.record));
        if let Some(replan) = outcome.replan {
            recorder.push(EventData::Replan(Box::new(replan)));
        }
        if let Some(summary) = outcome.end {
            let end = RunEnd {
                status: RunStatus::Finished,
                summary: Some(summary),
                detail: None,
            };
            recorder.push(EventData::End(end.clone()));
            recorder.flush()?;
            return Ok(end);
        }
        match pace {
            Pace::Max => {
                if recorder.due() {
                    recorder.flush()?;
                }
            }
            Pace::RealTime(factor) => {
                // Live viewers see each step as it happens; the next one is due at an absolute
                // time, so pacing does not drift.
                recorder.flush()?;
                let due = started + Duration::from_secs_f64(steps_done as f64 * dt_s / factor);
                let wait = due.saturating_duration_since(Instant::now());
                stop = match control.recv_timeout(wait) {
                    Ok(Control::Stop { status, detail }) => Some((status, detail)),
                    Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => None,
                };
            }
        }
    }
}

/// Batches events, commits them, then publishes them (in that order: see the module docs).
struct Recorder<'a> {
    inner: &'a Inner,
    id: RunId,
    events: broadcast::Sender<Arc<Event>>,
    pending: Vec<Event>,
    oldest_pending: Option<Instant>,
    progress: Progress,
    /// The counters as last committed.
    stored: Progress,
}

impl Recorder<'_> {
    fn push(&mut self, data: EventData) {
        self.progress.last_seq += 1;
        match &data {
            EventData::Step(r) => {
                self.progress.steps += 1;
                self.progress.last_t_s = Some(r.t_s);
            }
            EventData::Replan(_) => self.progress.replans += 1,
            EventData::End(_) => {}
        }
        self.pending.push(Event {
            seq: self.progress.last_seq,
            data,
        });
        self.oldest_pending.get_or_insert_with(Instant::now);
    }

    fn due(&self) -> bool {
        self.pending.len() >= self.inner.settings.batch_events
            || self.oldest_pending.is_some_and(|t| {
                t.elapsed() >= Duration::from_millis(self.inner.settings.batch_interval_ms)
            })
    }

    fn flush(&mut self) -> Result<(), StoreError> {
        if self.pending.is_empty() {
            return Ok(());
        }
        self.progress.now_ms = now_ms();
        let batch: Vec<&Event> = self.pending.iter().collect();
        self.inner.store.append(self.id, &batch, self.progress)?;
        self.stored = self.progress;
        for event in self.pending.drain(..) {
            // No receiver is not an error: nobody is watching.
            let _ = self.events.send(Arc::new(event));
        }
        self.oldest_pending = None;
        Ok(())
    }

    /// After a failed write: close the run as `failed` (with the store's reserve), then tell
    /// live subscribers, with an `end` event numbered after the last one they were sent. The
    /// end is published only once it is stored, so that a live client and a replay see the
    /// same log. While it cannot be stored the run stays live and the write is retried
    /// every second until the server shuts down; then the next start marks it
    /// `interrupted`.
    fn fail(&mut self, error: &StoreError, control: &Receiver<Control>) {
        let first_unstored = self.stored.last_seq + 1;
        self.pending.clear();
        let end = Event {
            seq: first_unstored,
            data: EventData::End(RunEnd {
                status: RunStatus::Failed,
                summary: None,
                detail: Some(format!("the run's records could not be stored: {error}")),
            }),
        };
        let mut attempts: u64 = 0;
        loop {
            let progress = Progress {
                last_seq: first_unstored,
                now_ms: now_ms(),
                ..self.stored
            };
            match self.inner.store.close_failed(self.id, &end, progress) {
                Ok(()) => {
                    let _ = self.events.send(Arc::new(end));
                    return;
                }
                Err(StoreError::NotRunning(_)) => return,
                Err(e) => {
                    if attempts.is_multiple_of(60) {
                        tracing::error!(run = self.id, error = %e, attempts, "cannot record the run's failure yet; retrying every second");
                    }
                    attempts += 1;
                }
            }
            let stopping = !self.inner.accepting.load(Ordering::SeqCst);
            if stopping {
                tracing::error!(
                    run = self.id,
                    "the run's failure could not be recorded before the shutdown; the next start marks it interrupted"
                );
                return;
            }
            // A cancel is answered by the same retry; a shutdown ends it above.
            if let Err(RecvTimeoutError::Disconnected) =
                control.recv_timeout(Duration::from_secs(1))
            {
                std::thread::sleep(Duration::from_secs(1));
            }
        }
    }
}
