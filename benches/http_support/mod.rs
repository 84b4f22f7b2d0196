//! Shared by the HTTP benchmarks: a real server on a free port (in-memory database).

use std::sync::Arc;
use std::time::Duration;

use reasonable_service::runtime::{Runtime, RuntimeSettings};
use reasonable_service::server::{AppState, ServerSettings, serve};
use reasonable_service::store::Store;

/// Starts the server on `rt`; returns its base URL. It runs until the process ends.
pub(crate) fn start(rt: &tokio::runtime::Runtime, max_runs: usize) -> String {
    rt.block_on(async {
        let store = Store::open_in_memory().expect("in-memory store");
        let settings = RuntimeSettings {
            max_runs,
            ..RuntimeSettings::default()
        };
        let (runtime, _) = Runtime::new(Arc::new(store), settings).expect("runtime");
        let state = AppState::new(runtime, ServerSettings::default()).expect("settings");
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let base = format!("http://{}", listener.local_addr().expect("address"));
        tokio::spawn(serve(
            listener,
            state,
            std::future::pending(),
            Duration::from_secs(1),
        ));
        base
    })
}

pub(crate) fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime")
}
