//! `reasonable serve`: the HTTP API (docs/api.md) on one address, with its run database.

use std::io::IsTerminal;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use reasonable_service::runtime::{Runtime, RuntimeSettings};
use reasonable_service::server::{AppState, ServerSettings, serve};
use reasonable_service::store::{Location, Store};

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Address to listen on.
    #[arg(long, env = "REASONABLE_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// The run database (SQLite, created when missing); `:memory:` keeps nothing.
    #[arg(long, env = "REASONABLE_DB", default_value = "reasonable.db")]
    pub db: PathBuf,
    /// Runs executing at once; more are refused with 503 and Retry-After.
    #[arg(long, env = "REASONABLE_MAX_RUNS", default_value_t = RuntimeSettings::default().max_runs)]
    pub max_runs: usize,
    /// Longest accepted run, in control steps.
    #[arg(long, env = "REASONABLE_MAX_RUN_STEPS", default_value_t = RuntimeSettings::default().max_run_steps)]
    pub max_run_steps: u64,
    /// Largest accepted request body, bytes.
    #[arg(long, env = "REASONABLE_MAX_BODY_BYTES", default_value_t = ServerSettings::default().max_body_bytes)]
    pub max_body_bytes: usize,
    /// On shutdown, how long to wait for the runs to record their end, s.
    #[arg(long, env = "REASONABLE_SHUTDOWN_GRACE_S", default_value_t = 10)]
    pub shutdown_grace_s: u64,
    /// Log filter (tracing's `EnvFilter` syntax), e.g. `info` or `reasonable=debug`.
    #[arg(long, env = "REASONABLE_LOG", default_value = "info")]
    pub log: String,
}

pub(crate) fn run(args: Args) -> ExitCode {
    let filter = tracing_subscriber::EnvFilter::try_new(&args.log)
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .try_init();
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return ExitCode::from(1);
        }
    };
    match runtime.block_on(serve_until_signal(args)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::from(1)
        }
    }
}

async fn serve_until_signal(args: Args) -> Result<(), String> {
    let location = Location::parse(&args.db.to_string_lossy());
    let store = Store::open(&location).map_err(|e| e.to_string())?;
    let settings = RuntimeSettings {
        max_runs: args.max_runs,
        max_run_steps: args.max_run_steps,
        ..RuntimeSettings::default()
    };
    let (runtime, _) = Runtime::new(Arc::new(store), settings).map_err(|e| e.to_string())?;
    let server_settings = ServerSettings {
        max_body_bytes: args.max_body_bytes,
        ..ServerSettings::default()
    };
    let state = AppState::new(runtime, server_settings).map_err(|errors| {
        let lines: Vec<String> = errors.iter().map(ToString::to_string).collect();
        format!("invalid settings: {}", lines.join("; "))
    })?;
    let listener = tokio::net::TcpListener::bind(args.addr)
        .await
        .map_err(|e| format!("cannot listen on {}: {e}", args.addr))?;
    let local = listener.local_addr().map_err(|e| e.to_string())?;
    tracing::info!(addr = %local, db = %args.db.display(), "serving; API reference at /docs");
    serve(
        listener,
        state,
        shutdown_signal(),
        Duration::from_secs(args.shutdown_grace_s),
    )
    .await
    .map_err(|e| e.to_string())?;
    tracing::info!("stopped");
    Ok(())
}

/// SIGINT (Ctrl-C) or SIGTERM.
async fn shutdown_signal() {
    let ctrl_c = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = terminate => {},
    }
}
