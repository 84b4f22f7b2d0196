//! The replica's loop, on a thread of its own: every `heartbeat_ms` it signs of life in the
//! store (and stops the runs a client cancelled through another replica), closes the runs of
//! replicas whose heartbeat is older than the lease, and, whenever it has a free slot,
//! claims queued runs (woken at once by a freed slot or a run queued anywhere).

use std::sync::{Arc, Weak};
use std::time::{Duration, Instant};

use super::session;
use super::{Control, Inner, Pace, RunSpec, StartError, now_ms};
use crate::store::{Change, Event, EventData, Progress, RunEnd, RunId, RunStatus};
use reasonable_dsl::{Vocabulary, compile};
use reasonable_episode::overrides::{Override, apply_to_program};
use reasonable_episode::scenario::Scenario;

/// A name no other replica has, now or later: the host, the process and its start.
pub(super) fn name(started_ms: i64) -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|h| h.trim().to_owned())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "host".to_owned());
    format!("{host}:{}:{started_ms}", std::process::id())
}

pub(super) fn spawn(inner: &Arc<Inner>) -> std::io::Result<()> {
    let weak = Arc::downgrade(inner);
    let wake = inner.wake.clone();
    let changes = inner.store.changes();
    std::thread::Builder::new()
        .name("replica".to_owned())
        .spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_time()
                .build();
            match rt {
                Ok(rt) => rt.block_on(run(weak, wake, changes)),
                Err(e) => tracing::error!(error = %e, "the replica's loop cannot start"),
            }
        })
        .map(|_| ())
}

async fn run(
    inner: Weak<Inner>,
    wake: Arc<tokio::sync::Notify>,
    mut changes: tokio::sync::broadcast::Receiver<Change>,
) {
    let mut last_beat: Option<Instant> = None;
    loop {
        let interval = {
            let Some(inner) = inner.upgrade() else { return };
            if !inner.accepting.load(std::sync::atomic::Ordering::SeqCst) {
                return;
            }
            let interval = Duration::from_millis(inner.settings.heartbeat_ms);
            if last_beat.is_none_or(|t| t.elapsed() >= interval) {
                beat(&inner);
                last_beat = Some(Instant::now());
            }
            claim(&inner);
            interval
        };
        let left = interval.saturating_sub(last_beat.map_or(Duration::ZERO, |t| t.elapsed()));
        tokio::select! {
            () = wake.notified() => {}
            () = tokio::time::sleep(left) => {}
            () = queued(&mut changes) => {}
        }
    }
}

/// Resolves when a run was queued anywhere (or changes were missed).
async fn queued(changes: &mut tokio::sync::broadcast::Receiver<Change>) {
    use tokio::sync::broadcast::error::RecvError;
    loop {
        match changes.recv().await {
            Ok(Change::Queued) | Err(RecvError::Lagged(_)) => return,
            Ok(Change::Events(_)) => {}
            Err(RecvError::Closed) => std::future::pending::<()>().await,
        }
    }
}

/// The heartbeat, the cancels asked of this replica, and the dead replicas' runs.
fn beat(inner: &Inner) {
    let now = now_ms();
    match inner.store.heartbeat(&inner.replica, inner.started_ms, now) {
        Ok(cancelled) => {
            let live = inner.live();
            for id in cancelled {
                if let Some(run) = live.get(&id) {
                    let _ = run.control.send(Control::Stop {
                        status: RunStatus::Cancelled,
                        detail: "cancelled by a client".to_owned(),
                    });
                }
            }
        }
        Err(e) => tracing::warn!(error = %e, "cannot record this replica's heartbeat"),
    }
    match inner
        .store
        .reap(&inner.replica, now, inner.settings.lease_ms as i64)
    {
        Ok(ids) if !ids.is_empty() => {
            tracing::warn!(runs = ?ids, "closed the runs of a replica that stopped answering as interrupted");
        }
        Ok(_) => {}
        Err(e) => tracing::warn!(error = %e, "cannot look for replicas that stopped answering"),
    }
}

/// Claims queued runs while this replica has free slots.
fn claim(inner: &Arc<Inner>) {
    while inner.accepting.load(std::sync::atomic::Ordering::SeqCst) {
        let Ok(permit) = inner.slots.clone().try_acquire_owned() else {
            return;
        };
        let id = match inner.store.claim_queued(&inner.replica, now_ms()) {
            Ok(Some(id)) => id,
            Ok(None) => return,
            Err(e) => {
                tracing::warn!(error = %e, "cannot claim a queued run");
                return;
            }
        };
        tracing::info!(run = id, "claimed a queued run");
        let thread = inner.clone();
        let spawned = std::thread::Builder::new()
            .name("run".to_owned())
            .spawn(move || match queued_spec(&thread, id) {
                Ok(prepared) => session::execute(thread, prepared, id, permit, None),
                Err(why) => fail_claimed(&thread, id, &why),
            });
        if let Err(e) = spawned {
            fail_claimed(inner, id, &format!("cannot start its thread: {e}"));
            return;
        }
    }
}

/// The run as it was queued, from the documents stored with it.
fn queued_spec(inner: &Inner, id: RunId) -> Result<session::Prepared, String> {
    let row = inner
        .store
        .run(id)
        .map_err(|e| e.to_string())?
        .ok_or("the run is gone")?;
    let sources = inner
        .store
        .sources(id)
        .map_err(|e| e.to_string())?
        .ok_or("the run's documents are gone")?;
    let overrides: Vec<Override> = sources
        .overrides
        .iter()
        .enumerate()
        .map(|(i, (key, value))| Override::new(&format!("overrides[{i}]"), key, value))
        .collect();
    let first = |what: &str, d: Vec<reasonable_base::text::Diagnostic>| {
        format!(
            "its {what} no longer read with this build: {}",
            d.first().map_or("no detail", |d| d.message.as_str())
        )
    };
    let scenario =
        Scenario::parse_with_overrides(&sources.scenario_file, &sources.scenario_text, &overrides)
            .map_err(|d| first("scenario", d))?;
    let program = compile(&sources.stakeholders, &Vocabulary::standard())
        .program
        .ok_or("its stakeholder files no longer compile with this build")?;
    let program = apply_to_program(&program, &overrides).map_err(|d| first("overrides", d))?;
    let spec = RunSpec {
        scenario,
        scenario_file: sources.scenario_file,
        scenario_text: sources.scenario_text,
        stakeholder_sources: sources.stakeholders,
        default_stakeholders: row.default_stakeholders,
        program,
        mode: row.mode,
        pace: Pace::parse(&row.pace).map_err(|e| e.to_string())?,
        overrides: sources.overrides,
    };
    session::prepare(inner, spec, None).map_err(|e| match e {
        StartError::Invalid(errors) => format!(
            "its scenario is invalid: {}",
            errors.first().map_or(String::new(), ToString::to_string)
        ),
        other => other.to_string(),
    })
}

/// A claimed run that cannot be executed is closed as `failed`, with why.
fn fail_claimed(inner: &Inner, id: RunId, why: &str) {
    tracing::error!(run = id, why, "a claimed run cannot be executed");
    let end = Event {
        seq: 1,
        data: EventData::End(RunEnd {
            status: RunStatus::Failed,
            summary: None,
            detail: Some(format!("the run could not be started: {why}")),
        }),
    };
    let progress = Progress {
        last_seq: 1,
        steps: 0,
        replans: 0,
        last_t_s: None,
        now_ms: now_ms(),
    };
    if let Err(e) = inner.store.close_failed(id, &end, progress) {
        tracing::error!(run = id, error = %e, "cannot record that the claimed run failed");
    }
}
