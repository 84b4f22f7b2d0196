#![allow(clippy::unwrap_used)]

use super::*;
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
    let store = Store::open_in_memory().unwrap();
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
}

#[test]
fn an_end_event_closes_the_run_and_its_log() {
    let store = Store::open_in_memory().unwrap();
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
}

#[test]
fn replans_are_found_by_index() {
    let store = Store::open_in_memory().unwrap();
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
}

#[test]
fn runs_are_listed_newest_first_by_pages_and_status() {
    let store = Store::open_in_memory().unwrap();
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
}

#[test]
fn a_reopened_file_marks_unfinished_runs_interrupted() {
    let dir = tempfile::tempdir().unwrap();
    let location = Location::File(dir.path().join("runs.db"));
    let outs = outcomes(5);
    let events = step_events(&outs, 1);
    {
        let store = Store::open(&location).unwrap();
        let id = store.create_run(&new_run("cut")).unwrap();
        store
            .append(id, &events.iter().collect::<Vec<_>>(), progress(&events, 5))
            .unwrap();
        // Dropped while `running`: as after a crash.
    }
    let store = Store::open(&location).unwrap();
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
}
