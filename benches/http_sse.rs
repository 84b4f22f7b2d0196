//! SSE fan-out over real connections: N clients stream the whole event log of the paper's
//! supervised run (187 events, ~2 KB each) at once, from the store (a finished run); and
//! 10 clients follow a run live from its start (the run's own computation included).

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use serde_json::{Value, json};

#[path = "http_support/mod.rs"]
mod http_support;

fn scenario() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/cyclist_overtake.toml"
    ))
    .expect("the paper's scenario")
}

async fn start_run(client: &reqwest::Client, base: &str) -> u64 {
    let created: Value = client
        .post(format!("{base}/v1/runs"))
        .json(&json!({ "scenario": scenario() }))
        .send()
        .await
        .expect("request")
        .json()
        .await
        .expect("json");
    created["id"].as_u64().expect("an id")
}

/// Reads the stream to its end; returns the number of events.
async fn stream(client: &reqwest::Client, url: &str) -> usize {
    let text = client
        .get(url)
        .send()
        .await
        .expect("request")
        .text()
        .await
        .expect("body");
    let n = text.lines().filter(|l| l.starts_with("id:")).count();
    assert!(text.contains("event: end"), "the stream ends with `end`");
    n
}

async fn fan_out(client: &reqwest::Client, url: &str, clients: usize) -> usize {
    let streams = (0..clients).map(|_| stream(client, url));
    futures::future::join_all(streams).await.iter().sum()
}

fn bench(c: &mut Criterion) {
    let rt = http_support::runtime();
    let base = http_support::start(&rt, 64);
    let client = reqwest::Client::new();
    let id = rt.block_on(start_run(&client, &base));
    let url = format!("{base}/v1/runs/{id}/events");
    // The first replay waits for the run to finish.
    let events = rt.block_on(stream(&client, &url));
    println!("the paper's run: {events} events");

    let mut group = c.benchmark_group("http_sse");
    group.sample_size(20);
    for clients in [1usize, 10, 50] {
        group.throughput(Throughput::Elements((clients * events) as u64));
        group.bench_function(format!("replay_{clients}_clients"), |b| {
            b.iter(|| black_box(rt.block_on(fan_out(&client, &url, clients))))
        });
    }
    group.throughput(Throughput::Elements((10 * events) as u64));
    group.bench_function("live_run_10_clients", |b| {
        b.iter(|| {
            rt.block_on(async {
                let id = start_run(&client, &base).await;
                let url = format!("{base}/v1/runs/{id}/events");
                black_box(fan_out(&client, &url, 10).await)
            })
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
