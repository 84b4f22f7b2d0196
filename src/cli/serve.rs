//! `reasonable serve`: the HTTP API (docs/api.md) on one address, with its run database.
//! Every limit has a flag and an environment variable (docs/api.md#limits).

use std::io::IsTerminal;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use reasonable_service::limits::Limits;
use reasonable_service::runtime::{Runtime, RuntimeSettings};
use reasonable_service::server::{AccessSettings, AppState, ServerSettings, serve};
use reasonable_service::store::{Location, Store, StoreSettings};

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Address to listen on. Beyond loopback, set tokens (`--token-file`) and
    /// `--allowed-hosts`.
    #[arg(long, env = "REASONABLE_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// The run database: a SQLite file (created when missing), `:memory:` (keeps nothing),
    /// or a PostgreSQL URL (`postgres://user:password@host:5432/db`), which any number of
    /// replicas may share (docs/deploy.md).
    #[arg(long, env = "REASONABLE_DB", default_value = "reasonable.db")]
    pub db: String,
    /// `--db` read from this file (a mounted secret: a PostgreSQL URL's password stays out
    /// of the process list and the environment); wins over `--db`.
    #[arg(long, env = "REASONABLE_DB_FILE")]
    pub db_file: Option<PathBuf>,
    /// Runs that may wait in the database for a free slot on any replica when this one has
    /// none; beyond it, 503. 0: none wait (a run beyond `--max-runs` is refused).
    #[arg(long, env = "REASONABLE_MAX_QUEUED", default_value_t = RuntimeSettings::default().max_queued)]
    pub max_queued: u64,
    /// A replica that gave no heartbeat for this long is taken for dead and its runs are
    /// closed as `interrupted` by another, s.
    #[arg(long, env = "REASONABLE_LEASE_S", default_value_t = RuntimeSettings::default().lease_ms / 1000)]
    pub lease_s: u64,
    /// PostgreSQL: connections this process keeps to the server.
    #[arg(long, env = "REASONABLE_DB_POOL", default_value_t = StoreSettings::default().pool_size)]
    pub db_pool: usize,
    /// Runs executing at once; more are refused with 503 and Retry-After.
    #[arg(long, env = "REASONABLE_MAX_RUNS", default_value_t = RuntimeSettings::default().max_runs)]
    pub max_runs: usize,
    /// Longest accepted run, in control steps.
    #[arg(long, env = "REASONABLE_MAX_RUN_STEPS", default_value_t = RuntimeSettings::default().max_run_steps)]
    pub max_run_steps: u64,
    /// Largest accepted request body, bytes.
    #[arg(long, env = "REASONABLE_MAX_BODY_BYTES", default_value_t = ServerSettings::default().max_body_bytes)]
    pub max_body_bytes: usize,
    /// Stakeholders in one run, check or evaluation.
    #[arg(long, env = "REASONABLE_MAX_STAKEHOLDERS", default_value_t = Limits::default().max_stakeholders)]
    pub max_stakeholders: usize,
    /// Reason terms of one stakeholder.
    #[arg(long, env = "REASONABLE_MAX_TERMS", default_value_t = Limits::default().max_terms)]
    pub max_terms: usize,
    /// Compiled instructions per stakeholder (on average over a request's stakeholders).
    #[arg(long, env = "REASONABLE_MAX_INSTRUCTIONS", default_value_t = Limits::default().max_instructions)]
    pub max_instructions: usize,
    /// Bytes of a submitted file name (names are sanitised first: last path component, no
    /// control characters).
    #[arg(long, env = "REASONABLE_MAX_FILE_NAME_BYTES", default_value_t = Limits::default().max_file_name_bytes)]
    pub max_file_name_bytes: usize,
    /// A run's outputs: its step limit times its stakeholders (an evaluation: points times
    /// stakeholders).
    #[arg(long, env = "REASONABLE_MAX_RUN_OUTPUTS", default_value_t = Limits::default().max_run_outputs)]
    pub max_run_outputs: u64,
    /// Bytes of one step event's JSON.
    #[arg(long, env = "REASONABLE_MAX_STEP_EVENT_BYTES", default_value_t = Limits::default().max_step_event_bytes)]
    pub max_step_event_bytes: usize,
    /// Overrides (`KEY=VALUE`) of one run.
    #[arg(long, env = "REASONABLE_MAX_OVERRIDES", default_value_t = Limits::default().max_overrides)]
    pub max_overrides: usize,
    /// Bytes of one override.
    #[arg(long, env = "REASONABLE_MAX_OVERRIDE_BYTES", default_value_t = Limits::default().max_override_bytes)]
    pub max_override_bytes: usize,
    /// Bytes of a run's step events (their JSON): its step limit times its first step's
    /// size, checked before it runs (422), and as it runs.
    #[arg(long, env = "REASONABLE_MAX_RUN_BYTES", default_value_t = Limits::default().max_run_bytes)]
    pub max_run_bytes: u64,
    /// The database's largest size, bytes (507 beyond).
    #[arg(long, env = "REASONABLE_MAX_DB_BYTES", default_value_t = StoreSettings::default().max_db_bytes)]
    pub max_db_bytes: u64,
    /// Space kept in reserve beside the database (`<db>.reserve`), released on a full disk
    /// so that failing runs record their end and a restart starts; 0: none.
    #[arg(long, env = "REASONABLE_DISK_RESERVE_BYTES", default_value_t = StoreSettings::default().reserve_bytes)]
    pub disk_reserve_bytes: u64,
    /// Ended runs kept (the newest); 0 keeps all.
    #[arg(long, env = "REASONABLE_RETAIN_RUNS", default_value_t = 1000)]
    pub retain_runs: u64,
    /// Days an ended run is kept; 0 keeps them for ever.
    #[arg(long, env = "REASONABLE_RETAIN_DAYS", default_value_t = 30)]
    pub retain_days: u64,
    /// A file of bearer tokens, one per line (`#` comments), each 16 characters or more;
    /// with it every write needs `Authorization: Bearer <token>`.
    #[arg(long, env = "REASONABLE_TOKEN_FILE")]
    pub token_file: Option<PathBuf>,
    /// With tokens: reads of run data need one too.
    #[arg(long, env = "REASONABLE_AUTH_READS", default_value_t = false)]
    pub auth_reads: bool,
    /// Host names the server answers for (comma-separated; `.example.org` matches its
    /// subdomains, `*` any). Default: the loopback names when bound to loopback, any
    /// otherwise.
    #[arg(long, env = "REASONABLE_ALLOWED_HOSTS", value_delimiter = ',')]
    pub allowed_hosts: Vec<String>,
    /// A request's head must arrive within this, s.
    #[arg(long, env = "REASONABLE_HEADER_TIMEOUT_S", default_value_t = ServerSettings::default().header_timeout_s)]
    pub header_timeout_s: u64,
    /// A request's body must arrive within this, s (408 after).
    #[arg(long, env = "REASONABLE_BODY_TIMEOUT_S", default_value_t = ServerSettings::default().body_timeout_s)]
    pub body_timeout_s: u64,
    /// A connection with no request for this long is closed, s.
    #[arg(long, env = "REASONABLE_IDLE_TIMEOUT_S", default_value_t = ServerSettings::default().idle_timeout_s)]
    pub idle_timeout_s: u64,
    /// Connections held at once (beyond it the longest idle one is closed, or one of the
    /// client holding the most beyond its share, or 503).
    #[arg(long, env = "REASONABLE_MAX_CONNECTIONS", default_value_t = ServerSettings::default().max_connections)]
    pub max_connections: usize,
    /// A client's share of the connections (a client is its address, or its token).
    #[arg(long, env = "REASONABLE_MAX_CONNECTIONS_PER_CLIENT", default_value_t = ServerSettings::default().max_connections_per_client)]
    pub max_connections_per_client: usize,
    /// A response whose client takes nothing for this long is dropped, s.
    #[arg(long, env = "REASONABLE_WRITE_TIMEOUT_S", default_value_t = ServerSettings::default().write_timeout_s)]
    pub write_timeout_s: u64,
    /// Heavy requests (figures, evaluations) worked on at once.
    #[arg(long, env = "REASONABLE_MAX_HEAVY", default_value_t = ServerSettings::default().max_heavy)]
    pub max_heavy: usize,
    /// Heavy requests waiting for a turn (503 beyond).
    #[arg(long, env = "REASONABLE_HEAVY_QUEUE", default_value_t = ServerSettings::default().heavy_queue)]
    pub heavy_queue: usize,
    /// Bytes of a request's path and query (414 beyond).
    #[arg(long, env = "REASONABLE_MAX_URI_BYTES", default_value_t = AccessSettings::default().max_uri_bytes)]
    pub max_uri_bytes: usize,
    /// Bytes of a request's headers (431 beyond).
    #[arg(long, env = "REASONABLE_MAX_HEADER_BYTES", default_value_t = AccessSettings::default().max_header_bytes)]
    pub max_header_bytes: usize,
    /// Number of a request's headers (431 beyond).
    #[arg(long, env = "REASONABLE_MAX_HEADERS", default_value_t = AccessSettings::default().max_headers)]
    pub max_headers: usize,
    /// SSE keep-alive comment interval, s.
    #[arg(long, env = "REASONABLE_SSE_KEEP_ALIVE_S", default_value_t = ServerSettings::default().sse_keep_alive_s)]
    pub sse_keep_alive_s: u64,
    /// Bytes an SSE client may have on its way.
    #[arg(long, env = "REASONABLE_SSE_BUFFER_BYTES", default_value_t = ServerSettings::default().sse_buffer_bytes)]
    pub sse_buffer_bytes: usize,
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

fn nonzero(n: u64) -> Option<u64> {
    (n > 0).then_some(n)
}

/// Who may act: the tokens, and the hosts (loopback names by default on loopback).
fn access(args: &Args) -> Result<AccessSettings, String> {
    let tokens = match &args.token_file {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("cannot read the token file `{}`: {e}", path.display()))?;
            let tokens = AccessSettings::parse_tokens(&text);
            if tokens.is_empty() {
                return Err(format!("the token file `{}` has no token", path.display()));
            }
            tokens
        }
        None => Vec::new(),
    };
    let defaults = AccessSettings::default();
    let allowed_hosts = if !args.allowed_hosts.is_empty() {
        Some(
            args.allowed_hosts
                .iter()
                .map(|h| h.trim().to_owned())
                .collect(),
        )
    } else if args.addr.ip().is_loopback() {
        defaults.allowed_hosts.clone()
    } else {
        None
    };
    Ok(AccessSettings {
        tokens,
        auth_reads: args.auth_reads,
        allowed_hosts,
        max_uri_bytes: args.max_uri_bytes,
        max_header_bytes: args.max_header_bytes,
        max_headers: args.max_headers,
    })
}

async fn serve_until_signal(mut args: Args) -> Result<(), String> {
    if let Some(path) = &args.db_file {
        args.db = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read the database file `{}`: {e}", path.display()))?
            .trim()
            .to_owned();
    }
    let location = Location::parse(&args.db);
    let store_settings = StoreSettings {
        max_db_bytes: args.max_db_bytes,
        reserve_bytes: args.disk_reserve_bytes,
        pool_size: args.db_pool,
    };
    let store = tokio::task::spawn_blocking(move || Store::open_with(&location, store_settings))
        .await
        .map_err(|e| e.to_string())?
        .map_err(|e| e.to_string())?;
    let settings = RuntimeSettings {
        max_runs: args.max_runs,
        max_run_steps: args.max_run_steps,
        limits: Limits {
            max_stakeholders: args.max_stakeholders,
            max_terms: args.max_terms,
            max_instructions: args.max_instructions,
            max_file_name_bytes: args.max_file_name_bytes,
            max_run_outputs: args.max_run_outputs,
            max_step_event_bytes: args.max_step_event_bytes,
            max_overrides: args.max_overrides,
            max_override_bytes: args.max_override_bytes,
            max_run_bytes: args.max_run_bytes,
        },
        retain_runs: nonzero(args.retain_runs),
        retain_days: nonzero(args.retain_days),
        max_queued: args.max_queued,
        lease_ms: args.lease_s.saturating_mul(1000),
        ..RuntimeSettings::default()
    };
    let store = Arc::new(store);
    let (runtime, _) = tokio::task::spawn_blocking(move || Runtime::new(store, settings))
        .await
        .map_err(|e| e.to_string())?
        .map_err(|e| e.to_string())?;
    let access = access(&args)?;
    if !args.addr.ip().is_loopback() && access.tokens.is_empty() {
        tracing::warn!(
            addr = %args.addr,
            "NO AUTHENTICATION: listening beyond loopback without tokens, so anyone who can \
             reach this address can start and cancel runs. Set --token-file (and \
             --allowed-hosts), or bind to 127.0.0.1."
        );
    } else if !args.addr.ip().is_loopback() && !access.auth_reads {
        // Writes need a token, but reads do not: anyone who can reach the address, and any
        // page that rebinds its name to it when every Host is answered, reads the runs.
        tracing::warn!(
            addr = %args.addr,
            any_host = access.allowed_hosts.is_none(),
            "PUBLIC READS: listening beyond loopback with tokens for writes only, so anyone \
             who can reach this address can read every run{}. Set --auth-reads to need a \
             token for reads too.",
            if access.allowed_hosts.is_none() {
                ", and any Host is answered (a web page can rebind its name to this address \
                 and read them): set --allowed-hosts"
            } else {
                ""
            }
        );
    }
    let server_settings = ServerSettings {
        max_body_bytes: args.max_body_bytes,
        header_timeout_s: args.header_timeout_s,
        body_timeout_s: args.body_timeout_s,
        idle_timeout_s: args.idle_timeout_s,
        max_connections: args.max_connections,
        max_connections_per_client: args.max_connections_per_client,
        write_timeout_s: args.write_timeout_s,
        max_heavy: args.max_heavy,
        heavy_queue: args.heavy_queue,
        sse_keep_alive_s: args.sse_keep_alive_s,
        sse_buffer_bytes: args.sse_buffer_bytes,
        access,
        ..ServerSettings::default()
    };
    let tokens = server_settings.access.tokens.len();
    let runtime_name = runtime.replica().to_owned();
    let state = AppState::new(runtime, server_settings).map_err(|errors| {
        let lines: Vec<String> = errors.iter().map(ToString::to_string).collect();
        format!("invalid settings: {}", lines.join("; "))
    })?;
    let listener = tokio::net::TcpListener::bind(args.addr)
        .await
        .map_err(|e| format!("cannot listen on {}: {e}", args.addr))?;
    let local = listener.local_addr().map_err(|e| e.to_string())?;
    let stop = shutdown_signal();
    let db = Location::parse(&args.db).to_string();
    tracing::info!(addr = %local, %db, replica = %runtime_name, tokens, "serving; API reference at /docs");
    serve(
        listener,
        state,
        stop,
        Duration::from_secs(args.shutdown_grace_s),
    )
    .await
    .map_err(|e| e.to_string())?;
    tracing::info!("stopped");
    Ok(())
}

/// SIGINT (Ctrl-C) or SIGTERM. The handlers are installed now, before the server says it
/// is serving, so that a signal sent right after that line stops it gracefully.
fn shutdown_signal() -> impl Future<Output = ()> + Send + 'static {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let mut term = signal(SignalKind::terminate()).ok();
        let mut int = signal(SignalKind::interrupt()).ok();
        async move {
            let term = async {
                match term.as_mut() {
                    Some(s) => {
                        s.recv().await;
                    }
                    None => std::future::pending::<()>().await,
                }
            };
            let int = async {
                match int.as_mut() {
                    Some(s) => {
                        s.recv().await;
                    }
                    None => std::future::pending::<()>().await,
                }
            };
            tokio::select! {
                () = term => {},
                () = int => {},
            }
        }
    }
    #[cfg(not(unix))]
    async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    }
}
