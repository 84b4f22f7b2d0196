//! `POST /v1/evaluate` throughput over a real connection: a 30 s trajectory (301 points at
//! 0.1 s, the ego following the cyclist as in the paper's baseline) scored with the paper's
//! stakeholders; one request at a time, and 8 at once (2 worker threads, 2 cores).

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use serde_json::{Value, json};

#[path = "http_support/mod.rs"]
mod http_support;

const POINTS: usize = 301;

fn trajectory() -> Value {
    let v = 5.0 / 3.6;
    let points: Vec<Value> = (0..POINTS)
        .map(|i| {
            let t = i as f64 * 0.1;
            let heading = std::f64::consts::FRAC_PI_2;
            json!({
                "t_s": t,
                "ego": { "x_m": 2.0, "y_m": -22.0 + v * t, "heading_rad": heading, "speed_mps": v },
                "vru": { "x_m": 2.0, "y_m": -12.3 + v * t, "heading_rad": heading, "speed_mps": v },
            })
        })
        .collect();
    json!({ "trajectory": points })
}

async fn evaluate(client: &reqwest::Client, url: &str, body: &[u8]) -> usize {
    let response = client
        .post(url)
        .header("content-type", "application/json")
        .body(body.to_vec())
        .send()
        .await
        .expect("request");
    assert_eq!(response.status(), 200);
    response.bytes().await.expect("body").len()
}

fn bench(c: &mut Criterion) {
    let rt = http_support::runtime();
    let base = http_support::start(&rt, 4);
    let url = format!("{base}/v1/evaluate");
    let client = reqwest::Client::new();
    // Serialised once: the benchmark measures the server, not the client's JSON.
    let body = serde_json::to_vec(&trajectory()).expect("json");
    let response_bytes = rt.block_on(evaluate(&client, &url, &body));
    println!(
        "request {} bytes, response {response_bytes} bytes, {POINTS} points",
        body.len()
    );

    let mut group = c.benchmark_group("http_evaluate");
    group.throughput(Throughput::Elements(POINTS as u64));
    group.bench_function("one_request_301_points", |b| {
        b.iter(|| rt.block_on(evaluate(&client, &url, &body)))
    });
    group.throughput(Throughput::Elements(8 * POINTS as u64));
    group.bench_function("8_concurrent_requests_301_points", |b| {
        b.iter(|| {
            rt.block_on(async {
                let requests = (0..8).map(|_| evaluate(&client, &url, &body));
                black_box(futures::future::join_all(requests).await)
            })
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
