#![allow(clippy::unwrap_used)]

use super::*;
use crate::store::EventData;
use reasonable_dsl::{Vocabulary, compile};
use reasonable_episode::defaults;

fn spec(pace: Pace) -> RunSpec {
    let sources = defaults::stakeholder_sources();
    let program = compile(&sources, &Vocabulary::standard()).program.unwrap();
    RunSpec {
        scenario: defaults::scenario().unwrap(),
        scenario_file: defaults::SCENARIO_NAME.to_owned(),
        scenario_text: defaults::SCENARIO_TOML.to_owned(),
        stakeholder_sources: sources,
        default_stakeholders: true,
        program,
        mode: Mode::Supervised,
        pace,
        overrides: Vec::new(),
    }
}

fn runtime(settings: RuntimeSettings) -> Runtime {
    Runtime::new(Arc::new(Store::open_in_memory().unwrap()), settings)
        .unwrap()
        .0
}

#[test]
fn paces_parse_and_are_bounded() {
    assert_eq!(Pace::parse("max"), Ok(Pace::Max));
    assert_eq!(Pace::parse(" 2.5 "), Ok(Pace::RealTime(2.5)));
    assert_eq!(Pace::RealTime(2.5).to_string(), "2.5");
    let err = Pace::parse("0").unwrap_err();
    assert_eq!(
        (err.key.as_str(), err.allowed.as_deref()),
        ("pace", Some("0.01 ..= 1000"))
    );
    assert!(Pace::parse("fast").is_err());
    assert!(Pace::parse("NaN").is_err());
}

#[test]
fn settings_report_every_error() {
    let bad = RuntimeSettings {
        max_runs: 0,
        batch_events: 0,
        ..RuntimeSettings::default()
    };
    let keys: Vec<String> = bad
        .validate()
        .unwrap_err()
        .into_iter()
        .map(|e| e.key)
        .collect();
    assert_eq!(keys, ["max_runs", "batch_events"]);
    assert!(RuntimeSettings::default().validate().is_ok());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subscriber_gets_the_whole_log_in_order_and_the_store_agrees() {
    let rt = runtime(RuntimeSettings::default());
    let id = rt.start(spec(Pace::Max)).await.unwrap();
    // Subscribe first, then read the store up to the live point: the pattern the server uses.
    let live = rt.subscribe(id);
    let mut seen: Vec<u64> = Vec::new();
    let mut ended = false;
    for e in rt.store().events_after(id, 0, 100_000, usize::MAX).unwrap() {
        ended |= e.is_end();
        seen.push(e.seq);
    }
    if let (false, Some(mut rx)) = (ended, live) {
        while let Ok(e) = rx.recv().await {
            if e.seq > seen.last().copied().unwrap_or(0) {
                seen.push(e.seq);
            }
            if e.is_end() {
                break;
            }
        }
    }
    let expected: Vec<u64> = (1..=seen.len() as u64).collect();
    assert_eq!(seen, expected, "no gap, no duplicate");

    let row = rt.store().run(id).unwrap().unwrap();
    assert_eq!(row.status, RunStatus::Finished);
    assert_eq!(row.last_seq, seen.len() as u64);
    let summary = row.summary.unwrap();
    assert!(summary.reached_goal && !summary.collision, "{summary:?}");
    assert_eq!(row.steps, summary.steps);
    assert_eq!(row.replans, summary.replans.len() as u64);
    // The thread leaves the live set just after publishing `end`.
    for _ in 0..100 {
        if rt.subscribe(id).is_none() {
            return;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    panic!("an ended run is still live after 1 s");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancel_stops_a_paced_run_and_keeps_its_records() {
    let rt = runtime(RuntimeSettings::default());
    let id = rt.start(spec(Pace::RealTime(1.0))).await.unwrap();
    tokio::time::sleep(Duration::from_millis(350)).await;
    assert_eq!(
        rt.cancel(id, Duration::from_secs(5)).await,
        CancelOutcome::Cancelled
    );
    assert_eq!(
        rt.cancel(id, Duration::from_secs(5)).await,
        CancelOutcome::NotRunning
    );
    let row = rt.store().run(id).unwrap().unwrap();
    assert_eq!(row.status, RunStatus::Cancelled);
    // About 0.35 s of a real-time run: a handful of steps, not the whole run.
    assert!((2..=8).contains(&row.steps), "{} steps", row.steps);
    let log = rt.store().events_after(id, 0, 1000, usize::MAX).unwrap();
    match &log.last().unwrap().data {
        EventData::End(end) => {
            assert_eq!(end.status, RunStatus::Cancelled);
            let summary = end.summary.as_ref().unwrap();
            assert_eq!(
                summary.end,
                reasonable_episode::records::EndReason::Cancelled
            );
        }
        other => panic!("the log ends with {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn at_capacity_a_start_is_refused_with_a_retry_hint() {
    let rt = runtime(RuntimeSettings {
        max_runs: 1,
        ..RuntimeSettings::default()
    });
    let first = rt.start(spec(Pace::RealTime(10.0))).await.unwrap();
    match rt.start(spec(Pace::Max)).await {
        Err(StartError::AtCapacity {
            running,
            retry_after_s,
        }) => {
            assert_eq!(running, 1);
            // 60 s limit at 10x real time: at most 6 s from now.
            assert!((1..=6).contains(&retry_after_s), "{retry_after_s}");
        }
        other => panic!("expected AtCapacity, got {other:?}"),
    }
    assert_eq!(
        rt.cancel(first, Duration::from_secs(5)).await,
        CancelOutcome::Cancelled
    );
    // The slot is free again once the thread is gone.
    tokio::time::sleep(Duration::from_millis(50)).await;
    let second = rt.start(spec(Pace::RealTime(10.0))).await.unwrap();
    assert!(second > first);
    rt.shutdown(Duration::from_secs(5)).await;
    assert_eq!(
        rt.store().run(second).unwrap().unwrap().status,
        RunStatus::Interrupted
    );
    assert_eq!(
        rt.start(spec(Pace::Max)).await.unwrap_err(),
        StartError::ShuttingDown
    );
}

#[tokio::test]
async fn a_run_too_long_for_the_settings_is_refused() {
    let rt = runtime(RuntimeSettings {
        max_run_steps: 100,
        ..RuntimeSettings::default()
    });
    assert_eq!(
        rt.start(spec(Pace::Max)).await.unwrap_err(),
        StartError::TooLong {
            steps: 600,
            max: 100
        }
    );
}
