#![allow(clippy::unwrap_used)]

use super::*;
use crate::testing::TestDatabase;
use reasonable_dsl::{Vocabulary, compile};
use reasonable_episode::defaults;
use reasonable_episode::episode::{Episode, StepOutcome};

/// The first `n` outcomes of the paper's supervised run: real records to store.
fn outcomes(n: usize) -> Vec<StepOutcome> {
    let program = compile(&defaults::stakeholder_sources(), &Vocabulary::standard())
        .program
        .unwrap();
    let mut episode = Episode::new(
        defaults::scenario().unwrap(),
        Some(program),
        Mode::Supervised,
    )
    .unwrap();
    (0..n).map_while(|_| episode.step()).collect()
}

/// Runs `test` on SQLite (in memory) and on PostgreSQL (a new database, when the tests have
/// a server: `REASONABLE_TEST_POSTGRES`).
fn on_each_store(name: &str, test: impl Fn(&Store)) {
    test(&Store::open_in_memory().unwrap());
    if let Some(db) = TestDatabase::create(name) {
        test(&Store::open(&Location::Postgres(db.url.clone())).unwrap());
    }
}

fn new_run(name: &str) -> NewRun {
    NewRun {
        created_ms: 1_700_000_000_000,
        mode: Mode::Supervised,
        pace: "max".to_owned(),
        scenario_name: name.to_owned(),
        scenario_file: "scenario.toml".to_owned(),
        scenario_text: defaults::SCENARIO_TOML.to_owned(),
        default_stakeholders: true,
        stakeholders: vec!["policymaker".into(), "cyclist".into(), "driver".into()],
        sources: defaults::stakeholder_sources(),
        overrides: Vec::new(),
        dt_s: 0.1,
        owner: Some("here".to_owned()),
    }
}

fn step_events(records: &[StepOutcome], first_seq: u64) -> Vec<Event> {
    records
        .iter()
        .enumerate()
        .map(|(i, o)| Event {
            seq: first_seq + i as u64,
            data: EventData::Step(o.record.clone()),
        })
        .collect()
}

fn progress(events: &[Event], steps: u64) -> Progress {
    Progress {
        last_seq: events.last().map_or(0, |e| e.seq),
        steps,
        replans: 0,
        last_t_s: None,
        now_ms: 1_700_000_000_500,
    }
}

#[test]
fn events_round_trip_in_batches_with_their_counters() {
    on_each_store(
        "events_round_trip_in_batches_with_their_counters",
        |store| {
            let id = store.create_run(&new_run("a")).unwrap();
            assert_eq!(id, 1);
            let outs = outcomes(30);
            let events = step_events(&outs, 1);
            let (first, second) = events.split_at(12);
            store
                .append(id, &first.iter().collect::<Vec<_>>(), progress(first, 12))
                .unwrap();
            store
                .append(
                    id,
                    &second.iter().collect::<Vec<_>>(),
                    progress(&events, 30),
                )
                .unwrap();

            let row = store.run(id).unwrap().unwrap();
            assert_eq!(
                (row.status, row.last_seq, row.steps),
                (RunStatus::Running, 30, 30)
            );
            assert_eq!(row.stakeholders, ["policymaker", "cyclist", "driver"]);

            // Paging through the log gives back exactly what was written, bit for bit.
            let mut read = store.events_after(id, 0, 7, usize::MAX).unwrap();
            assert_eq!(read.len(), 7);
            read.extend(store.events_after(id, 7, 100, usize::MAX).unwrap());
            assert_eq!(read, events);
            assert!(
                store
                    .events_after(id, 30, 100, usize::MAX)
                    .unwrap()
                    .is_empty()
            );

            // Time filter (inclusive, with a margin for the binary representation of 0.1 s steps).
            let steps = store.steps(id, 0.95, 1.55).unwrap();
            let times: Vec<u64> = steps.iter().map(|s| s.step).collect();
            assert_eq!(times, [10, 11, 12, 13, 14, 15]);
            let nearest = store.step_nearest(id, 2.04).unwrap().unwrap();
            assert_eq!(nearest.step, 20);
            let beyond = store.step_nearest(id, 99.0).unwrap().unwrap();
            assert_eq!(beyond.step, 29);
            assert!(store.step_nearest(id + 1, 1.0).unwrap().is_none());

            let sources = store.sources(id).unwrap().unwrap();
            assert_eq!(sources.stakeholders, defaults::stakeholder_sources());
            assert_eq!(sources.scenario_text, defaults::SCENARIO_TOML);
        },
    );
}

#[test]
fn an_end_event_closes_the_run_and_its_log() {
    on_each_store("an_end_event_closes_the_run_and_its_log", |store| {
        let id = store.create_run(&new_run("a")).unwrap();
        let outs = outcomes(3);
        let mut events = step_events(&outs, 1);
        let summary = Episode::new(defaults::scenario().unwrap(), None, Mode::Supervised)
            .unwrap()
            .cancel();
        events.push(Event {
            seq: 4,
            data: EventData::End(RunEnd {
                status: RunStatus::Cancelled,
                summary: Some(summary.clone()),
                detail: Some("cancelled by a client".into()),
            }),
        });
        store
            .append(id, &events.iter().collect::<Vec<_>>(), progress(&events, 3))
            .unwrap();
        let row = store.run(id).unwrap().unwrap();
        assert_eq!(row.status, RunStatus::Cancelled);
        assert_eq!(row.summary, Some(summary));
        assert_eq!(row.detail.as_deref(), Some("cancelled by a client"));
        let late = step_events(&outs[..1], 5);
        assert_eq!(
            store.append(id, &[&late[0]], progress(&late, 4)),
            Err(StoreError::NotRunning(id))
        );
        assert_eq!(store.events_after(id, 0, 100, usize::MAX).unwrap(), events);
    });
}

#[test]
fn replans_are_found_by_index() {
    on_each_store("replans_are_found_by_index", |store| {
        let id = store.create_run(&new_run("a")).unwrap();
        // The paper's replan happens near 11.5 s: run until it.
        let program = compile(&defaults::stakeholder_sources(), &Vocabulary::standard())
            .program
            .unwrap();
        let mut episode = Episode::new(
            defaults::scenario().unwrap(),
            Some(program),
            Mode::Supervised,
        )
        .unwrap();
        let replan = std::iter::from_fn(|| episode.step())
            .find_map(|o| o.replan)
            .expect("the paper's run replans");
        let event = Event {
            seq: 1,
            data: EventData::Replan(Box::new(replan.clone())),
        };
        store
            .append(id, &[&event], progress(std::slice::from_ref(&event), 0))
            .unwrap();
        assert_eq!(store.replans(id).unwrap(), std::slice::from_ref(&replan));
        assert_eq!(store.replan(id, 1).unwrap(), Some(replan));
        assert_eq!(store.replan(id, 2).unwrap(), None);
    });
}

#[test]
fn runs_are_listed_newest_first_by_pages_and_status() {
    on_each_store(
        "runs_are_listed_newest_first_by_pages_and_status",
        |store| {
            for i in 0..5 {
                store.create_run(&new_run(&format!("r{i}"))).unwrap();
            }
            let end = Event {
                seq: 1,
                data: EventData::End(RunEnd {
                    status: RunStatus::Finished,
                    summary: None,
                    detail: None,
                }),
            };
            store
                .append(2, &[&end], progress(std::slice::from_ref(&end), 0))
                .unwrap();
            let page = |before, status| {
                store
                    .runs(RunQuery {
                        before,
                        limit: 2,
                        status,
                    })
                    .unwrap()
                    .iter()
                    .map(|r| r.id)
                    .collect::<Vec<_>>()
            };
            assert_eq!(page(None, None), [5, 4]);
            assert_eq!(page(Some(4), None), [3, 2]);
            assert_eq!(page(Some(2), None), [1]);
            assert_eq!(page(None, Some(RunStatus::Finished)), [2]);
            assert_eq!(page(Some(3), Some(RunStatus::Running)), [1]);
        },
    );
}

/// A store, dropped while runs were `running` (as after a crash), then opened again: SQLite
/// on a file, PostgreSQL on its database.
fn on_each_reopened_store(name: &str, test: impl Fn(&dyn Fn() -> Store)) {
    let dir = tempfile::tempdir().unwrap();
    let file = Location::File(dir.path().join("runs.db"));
    test(&|| Store::open(&file).unwrap());
    if let Some(db) = TestDatabase::create(name) {
        let url = Location::Postgres(db.url.clone());
        test(&|| Store::open(&url).unwrap());
    }
}

#[test]
fn a_reopened_store_marks_unfinished_runs_interrupted() {
    on_each_reopened_store("reopened", |open| {
        let outs = outcomes(5);
        let events = step_events(&outs, 1);
        {
            let store = open();
            let id = store.create_run(&new_run("cut")).unwrap();
            store
                .append(id, &events.iter().collect::<Vec<_>>(), progress(&events, 5))
                .unwrap();
            // Dropped while `running`: as after a crash.
        }
        let store = open();
        assert_eq!(store.recover_interrupted(1).unwrap(), [1]);
        assert!(
            store.recover_interrupted(2).unwrap().is_empty(),
            "only once"
        );
        let row = store.run(1).unwrap().unwrap();
        assert_eq!(
            (row.status, row.last_seq, row.steps),
            (RunStatus::Interrupted, 6, 5)
        );
        let log = store.events_after(1, 0, 100, usize::MAX).unwrap();
        assert_eq!(&log[..5], &events[..]);
        match &log[5].data {
            EventData::End(end) => assert_eq!(end.status, RunStatus::Interrupted),
            other => panic!("expected the end event, got {other:?}"),
        }
    });
}

#[test]
fn a_database_of_another_schema_version_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("other.db");
    {
        let conn = rusqlite::Connection::open(&path).unwrap();
        conn.pragma_update(None, "user_version", 99).unwrap();
    }
    let err = Store::open(&Location::File(path)).unwrap_err();
    assert!(
        matches!(err, StoreError::Schema(ref m) if m.contains("99")),
        "{err}"
    );
    if let Some(db) = TestDatabase::create("schema_version") {
        let url = Location::Postgres(db.url.clone());
        drop(Store::open(&url).unwrap());
        db.execute("UPDATE reasonable_schema SET version = 99")
            .unwrap();
        let err = Store::open(&url).unwrap_err();
        assert!(
            matches!(err, StoreError::Schema(ref m) if m.contains("99")),
            "{err}"
        );
    }
    // Someone else's tables are not taken over.
    if let Some(db) = TestDatabase::create("foreign_tables") {
        db.execute("CREATE TABLE runs (id INT)").unwrap();
        let err = Store::open(&Location::Postgres(db.url.clone())).unwrap_err();
        assert!(
            matches!(err, StoreError::Schema(ref m) if m.contains("did not make")),
            "{err}"
        );
    }
}

#[test]
fn a_queued_run_is_claimed_once_whoever_asks() {
    on_each_store("claimed_once", |store| {
        let queued = NewRun {
            owner: None,
            ..new_run("q")
        };
        let mut changes = store.changes();
        let ids: Vec<RunId> = (0..3).map(|_| store.create_run(&queued).unwrap()).collect();
        assert_eq!(store.count_queued().unwrap(), 3);
        assert_eq!(
            store.run(ids[0]).unwrap().unwrap().status,
            RunStatus::Queued
        );
        // Every watcher hears of it (the queue's notification, at commit).
        let heard = std::iter::from_fn(|| changes.blocking_recv().ok())
            .take_while(|c| *c != Change::Queued)
            .count();
        assert_eq!(heard, 0, "the first change is the queued run");
        assert_eq!(
            store.claim_queued("a", 5).unwrap(),
            Some(ids[0]),
            "the oldest first"
        );
        assert_eq!(store.claim_queued("b", 6).unwrap(), Some(ids[1]));
        assert_eq!(store.claim_queued("a", 7).unwrap(), Some(ids[2]));
        assert_eq!(store.claim_queued("b", 8).unwrap(), None);
        assert_eq!(store.count_queued().unwrap(), 0);
        let row = store.run(ids[1]).unwrap().unwrap();
        assert_eq!((row.status, row.updated_ms), (RunStatus::Running, 6));
        // Queued and running runs are never pruned nor deleted.
        assert!(store.prune(Some(0), Some(i64::MAX)).unwrap().is_empty());
        assert_eq!(store.delete_run(ids[0]).unwrap(), Some(false));
    });
}

#[test]
fn concurrent_claims_share_the_queue_with_no_run_twice() {
    // Two stores on one database: two replicas.
    let Some(db) = TestDatabase::create("concurrent_claims") else {
        return;
    };
    let url = Location::Postgres(db.url.clone());
    let (a, b) = (
        std::sync::Arc::new(Store::open(&url).unwrap()),
        std::sync::Arc::new(Store::open(&url).unwrap()),
    );
    let queued = NewRun {
        owner: None,
        ..new_run("q")
    };
    for _ in 0..40 {
        a.create_run(&queued).unwrap();
    }
    let claimers: Vec<_> = [a.clone(), b.clone(), a, b]
        .into_iter()
        .enumerate()
        .map(|(i, store)| {
            std::thread::spawn(move || {
                let mut mine = Vec::new();
                while let Some(id) = store.claim_queued(&format!("r{i}"), 1).unwrap() {
                    mine.push(id);
                }
                mine
            })
        })
        .collect();
    let mut all: Vec<RunId> = claimers
        .into_iter()
        .flat_map(|c| c.join().unwrap())
        .collect();
    all.sort_unstable();
    assert_eq!(
        all,
        (1..=40).collect::<Vec<_>>(),
        "each run claimed exactly once"
    );
}

#[test]
fn the_runs_of_a_replica_without_heartbeat_are_closed_as_interrupted_by_another() {
    on_each_store("reaped", |store| {
        let outs = outcomes(3);
        let events = step_events(&outs, 1);
        assert!(store.heartbeat("old", 0, 1_000).unwrap().is_empty());
        assert!(store.heartbeat("live", 0, 1_000).unwrap().is_empty());
        let dead = store
            .create_run(&NewRun {
                owner: Some("old".to_owned()),
                ..new_run("dead")
            })
            .unwrap();
        store
            .append(
                dead,
                &events.iter().collect::<Vec<_>>(),
                progress(&events, 3),
            )
            .unwrap();
        let alive = store
            .create_run(&NewRun {
                owner: Some("live".to_owned()),
                ..new_run("alive")
            })
            .unwrap();
        // Within the lease nobody is dead.
        assert!(store.reap("me", 5_000, 10_000).unwrap().is_empty());
        store.heartbeat("live", 0, 12_000).unwrap();
        assert_eq!(store.reap("me", 12_000, 10_000).unwrap(), [dead]);
        assert!(
            store.reap("other", 12_001, 10_000).unwrap().is_empty(),
            "once"
        );
        let row = store.run(dead).unwrap().unwrap();
        assert_eq!((row.status, row.last_seq), (RunStatus::Interrupted, 4));
        assert!(row.detail.unwrap().contains("old"), "names the replica");
        let log = store.events_after(dead, 0, 100, usize::MAX).unwrap();
        assert_eq!(&log[..3], &events[..], "what was recorded is kept");
        assert!(log[3].is_end());
        assert_eq!(
            store.run(alive).unwrap().unwrap().status,
            RunStatus::Running
        );
        // A replica never reaps its own runs; one that left has none to reap.
        assert!(store.reap("live", 99_000, 10_000).unwrap().is_empty());
        store.leave("live").unwrap();
        assert_eq!(
            store.reap("me", 12_002, 10_000).unwrap(),
            [alive],
            "no replica row"
        );
    });
}

#[test]
fn a_cancel_closes_a_queued_run_and_marks_a_running_one_for_its_replica() {
    on_each_store("cancel", |store| {
        let queued = store
            .create_run(&NewRun {
                owner: None,
                ..new_run("q")
            })
            .unwrap();
        let running = store.create_run(&new_run("r")).unwrap();
        assert_eq!(store.request_cancel(queued, 9).unwrap(), Some(true));
        let row = store.run(queued).unwrap().unwrap();
        assert_eq!((row.status, row.last_seq), (RunStatus::Cancelled, 1));
        assert_eq!(store.request_cancel(queued, 9).unwrap(), None, "ended");
        assert_eq!(store.request_cancel(99, 9).unwrap(), None, "no such run");
        assert_eq!(store.request_cancel(running, 9).unwrap(), Some(false));
        assert_eq!(store.heartbeat("here", 0, 10).unwrap(), [running]);
        assert!(store.heartbeat("elsewhere", 0, 10).unwrap().is_empty());
    });
}

#[test]
fn steps_pages_are_bounded_in_rows_and_bytes_alike_on_each_store() {
    on_each_store("steps_pages_are_bounded_in_rows_and_bytes", |store| {
        let id = store.create_run(&new_run("a")).unwrap();
        let outs = outcomes(30);
        let events = step_events(&outs, 1);
        store
            .append(
                id,
                &events.iter().collect::<Vec<_>>(),
                progress(&events, 30),
            )
            .unwrap();
        let all = (f64::NEG_INFINITY, f64::INFINITY);
        let page = |after_seq, max_seq, limit, max_bytes| {
            store
                .steps_page(
                    id,
                    all,
                    StepsPage {
                        after_seq,
                        max_seq,
                        limit,
                        max_bytes,
                    },
                )
                .unwrap()
        };
        let seqs = |rows: &[(u64, StepRecord)]| rows.iter().map(|(s, _)| *s).collect::<Vec<_>>();
        // By rows: after 5, ten of them.
        assert_eq!(
            seqs(&page(5, u64::MAX, 10, usize::MAX)),
            (6..=15).collect::<Vec<_>>()
        );
        // By bytes: one row at least, however small the bound.
        assert_eq!(seqs(&page(0, u64::MAX, 100, 1)), [1]);
        // Up to the row that reaches the bound (its stored bytes).
        let size = |i: usize| codec::encode(&outs[i].record, "step record").unwrap().len();
        assert_eq!(seqs(&page(0, u64::MAX, 100, size(0) + size(1))), [1, 2]);
        assert_eq!(
            seqs(&page(0, u64::MAX, 100, size(0) + size(1) + 1)),
            [1, 2, 3]
        );
        let one_row = size(0);
        // Not past `max_seq`, and pages chained by their last seq give the run once, in order.
        assert_eq!(seqs(&page(25, 27, 100, usize::MAX)), [26, 27]);
        let mut after = 0;
        let mut read = Vec::new();
        loop {
            let rows = page(after, 30, 7, one_row * 3);
            let Some(&(last, _)) = rows.last() else { break };
            assert!(rows.len() <= 7);
            read.extend(rows.into_iter().map(|(_, r)| r));
            after = last;
        }
        assert_eq!(read, store.steps(id, all.0, all.1).unwrap());
        assert_eq!(read.len(), 30);
        // A time range: the steps within it, paged the same way.
        let (from_s, to_s) = (outs[10].record.t_s, outs[19].record.t_s);
        let within = store
            .steps_page(
                id,
                (from_s, to_s),
                StepsPage {
                    after_seq: 0,
                    max_seq: u64::MAX,
                    limit: 4,
                    max_bytes: usize::MAX,
                },
            )
            .unwrap();
        assert_eq!(seqs(&within), [11, 12, 13, 14]);
        assert_eq!(store.count_steps(id, (from_s, to_s), u64::MAX).unwrap(), 10);
    });
}

#[test]
fn a_deleted_runs_log_goes_in_small_batches_and_readers_never_see_it() {
    on_each_store("a_deleted_runs_log_goes_in_small_batches", |store| {
        let outs = outcomes(20);
        let id = store.create_run(&new_run("big")).unwrap();
        let kept = store.create_run(&new_run("kept")).unwrap();
        // 1300 step events: more than two batches of the purge.
        let events: Vec<Event> = (0..1300u64)
            .map(|i| Event {
                seq: i + 1,
                data: EventData::Step(outs[(i % 20) as usize].record.clone()),
            })
            .collect();
        for chunk in events.chunks(100) {
            store
                .append(id, &chunk.iter().collect::<Vec<_>>(), progress(chunk, 0))
                .unwrap();
        }
        let end = Event {
            seq: 1301,
            data: EventData::End(RunEnd {
                status: RunStatus::Cancelled,
                summary: None,
                detail: None,
            }),
        };
        store
            .append(id, &[&end], progress(std::slice::from_ref(&end), 1300))
            .unwrap();
        assert_eq!(
            store.delete_run(kept),
            Ok(Some(false)),
            "a running run stays"
        );
        assert_eq!(store.delete_run(id), Ok(Some(true)));
        // Gone for every reader at once, and not deleted twice.
        assert!(store.run(id).unwrap().is_none());
        assert!(
            store
                .runs(RunQuery {
                    before: None,
                    limit: 100,
                    status: None
                })
                .unwrap()
                .iter()
                .all(|r| r.id != id)
        );
        assert!(store.sources(id).unwrap().is_none());
        assert_eq!(store.delete_run(id), Ok(None));
        assert_eq!(store.prune(Some(0), None).unwrap(), Vec::<RunId>::new());
        let remaining = |store: &Store| {
            store
                .events_after(id, 0, u32::MAX, usize::MAX)
                .unwrap()
                .len()
        };
        let mut batches = 0;
        let mut seen = vec![remaining(store)];
        while store.purge_deleted().unwrap() {
            batches += 1;
            seen.push(remaining(store));
            assert!(batches < 100, "the purge does not end");
        }
        if store.is_shared() {
            // PostgreSQL deletes the log with the run (its writers go on meanwhile).
            assert_eq!((batches, seen), (0, vec![0]));
        } else {
            // 512 events a transaction: 1301, 789, 277, then the last with the row.
            assert_eq!(seen, [1301, 789, 277, 0]);
            assert_eq!(batches, 3);
        }
        // The other run is untouched; nothing left to purge.
        assert!(store.run(kept).unwrap().is_some());
        assert!(!store.purge_deleted().unwrap());
    });
}
