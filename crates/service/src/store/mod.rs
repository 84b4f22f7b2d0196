//! Durable runs: every run's description, its submitted scenario and stakeholder files, and
//! its event log (one `step` event per control step, one `replan` event per replan, one
//! `end` event), written as the run goes.
//!
//! This module is the only place that knows the database. Its API speaks in the core's
//! records ([`StepRecord`], [`ReplanRecord`], [`Summary`]) and plain values; no database
//! type leaves it. Two databases stand behind the same methods: SQLite ([`sqlite`], the
//! embedded default, one process) and PostgreSQL ([`postgres`], shared by any number of
//! `serve` replicas: see [`Store::is_shared`]).
//! The records are stored as CBOR of their serde form (the core's format, not the HTTP wire
//! format): unlike JSON it keeps NaN and infinity, which records may hold.
//!
//! Invariants the runtime relies on:
//! - a batch of events is committed in one transaction together with the run's counters, so
//!   a reader never sees a run whose counters and log disagree;
//! - a run's `end` event and its final status are committed together;
//! - [`Store::recover_interrupted`] closes every run left `running` by a crash or a shutdown:
//!   it appends an `end` event with status `interrupted`, so no run is silently lost and
//!   every stored log ends with an `end` event. On a shared database the runs of a replica
//!   that stopped answering are closed so instead ([`Store::reap`]): each replica signs of
//!   life ([`Store::heartbeat`]) and owns the runs it executes (`owner`).
//! - A queued run (no owner yet) is claimed by exactly one replica ([`Store::claim_queued`]:
//!   a row lock, `FOR UPDATE SKIP LOCKED` on PostgreSQL).

mod codec;
mod postgres;
mod sqlite;

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use reasonable_base::text::Source;
use reasonable_episode::records::{ReplanRecord, StepRecord, Summary};
use reasonable_supervisor::Mode;

/// A run's id: positive, increasing, never reused within a database.
pub type RunId = u64;

/// Where the database lives.
#[derive(Clone, PartialEq, Eq)]
pub enum Location {
    /// A file (created when missing), journaled in WAL mode.
    File(PathBuf),
    /// Private to this process, gone when it exits (tests, throw-away servers).
    Memory,
    /// A PostgreSQL database, by its connection URL (`postgres://user:password@host:port/db`,
    /// libpq's form); its tables are created when missing.
    Postgres(String),
}

impl Location {
    /// `:memory:` is [`Location::Memory`], a `postgres://` or `postgresql://` URL is
    /// [`Location::Postgres`]; anything else is a file path.
    pub fn parse(text: &str) -> Location {
        if text == ":memory:" {
            Location::Memory
        } else if text.starts_with("postgres://") || text.starts_with("postgresql://") {
            Location::Postgres(text.to_owned())
        } else {
            Location::File(PathBuf::from(text))
        }
    }
}

impl std::fmt::Debug for Location {
    /// A URL's password is not shown (logs, errors).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Location::File(p) => write!(f, "File({})", p.display()),
            Location::Memory => f.write_str("Memory"),
            Location::Postgres(url) => write!(f, "Postgres({})", postgres::redacted(url)),
        }
    }
}

impl std::fmt::Display for Location {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Location::File(p) => write!(f, "{}", p.display()),
            Location::Memory => f.write_str(":memory:"),
            Location::Postgres(url) => f.write_str(&postgres::redacted(url)),
        }
    }
}

/// Changes a slow watcher may fall behind before it reads the database again.
const CHANGES: usize = 1024;

/// What changed in the database, as the store tells its watchers ([`Store::changes`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Change {
    /// New events of this run were committed.
    Events(RunId),
    /// A run was queued: a replica with room may claim it.
    Queued,
}

/// A run's lifecycle. `queued` and `running` are the non-final statuses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Accepted and stored, waiting for a replica with room (`--max-queued`).
    Queued,
    Running,
    /// Ended by itself: goal, collision or time limit (the summary says which).
    Finished,
    /// Stopped by a client (`DELETE`); what was recorded stays.
    Cancelled,
    /// Cut off by a shutdown or a crash of the server.
    Interrupted,
    /// Stopped by an internal error (e.g. the database refused a write).
    Failed,
}

impl RunStatus {
    pub const ALL: [RunStatus; 6] = [
        RunStatus::Queued,
        RunStatus::Running,
        RunStatus::Finished,
        RunStatus::Cancelled,
        RunStatus::Interrupted,
        RunStatus::Failed,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            RunStatus::Queued => "queued",
            RunStatus::Running => "running",
            RunStatus::Finished => "finished",
            RunStatus::Cancelled => "cancelled",
            RunStatus::Interrupted => "interrupted",
            RunStatus::Failed => "failed",
        }
    }

    pub fn parse(text: &str) -> Option<RunStatus> {
        RunStatus::ALL.into_iter().find(|s| s.as_str() == text)
    }

    pub fn is_final(self) -> bool {
        !matches!(self, RunStatus::Queued | RunStatus::Running)
    }
}

/// How a run ended: the payload of its `end` event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunEnd {
    /// Final (never `running`).
    pub status: RunStatus,
    /// What the episode recorded up to its end; `None` when the run was cut off by a crash
    /// (there was no episode left to summarise).
    pub summary: Option<Summary>,
    /// Why, in words, when the status is not `finished`.
    pub detail: Option<String>,
}

/// What an event carries.
#[derive(Debug, Clone, PartialEq)]
pub enum EventData {
    Step(StepRecord),
    /// Boxed: a replan is rare and much larger than a step.
    Replan(Box<ReplanRecord>),
    End(RunEnd),
}

impl EventData {
    /// `step`, `replan` or `end`: the SSE event name.
    pub fn kind(&self) -> &'static str {
        match self {
            EventData::Step(_) => "step",
            EventData::Replan(_) => "replan",
            EventData::End(_) => "end",
        }
    }
}

/// One entry of a run's log. `seq` starts at 1 and grows by 1: the SSE event id.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub seq: u64,
    pub data: EventData,
}

impl Event {
    pub fn is_end(&self) -> bool {
        matches!(self.data, EventData::End(_))
    }
}

/// A run to create.
#[derive(Debug, Clone)]
pub struct NewRun {
    pub created_ms: i64,
    pub mode: Mode,
    /// `max` or the real-time factor, as the runtime writes it.
    pub pace: String,
    /// `scenario.name` from the file.
    pub scenario_name: String,
    /// The scenario's file name, as submitted.
    pub scenario_file: String,
    pub scenario_text: String,
    /// No stakeholder files were submitted: the paper's embedded ones were used.
    pub default_stakeholders: bool,
    /// The stakeholders' names, in declaration order.
    pub stakeholders: Vec<String>,
    /// The stakeholder files as submitted (name, text).
    pub sources: Vec<Source>,
    /// The `KEY=VALUE` overrides applied to the scenario and the stakeholders, in order.
    pub overrides: Vec<(String, String)>,
    /// The run's control step, s.
    pub dt_s: f64,
    /// The replica that runs it (status `running`), or `None`: queued for any replica.
    pub owner: Option<String>,
}

impl NewRun {
    /// `running` with an owner, else `queued`.
    pub fn status(&self) -> RunStatus {
        if self.owner.is_some() {
            RunStatus::Running
        } else {
            RunStatus::Queued
        }
    }
}

/// A stored run, without its log.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRow {
    pub id: RunId,
    pub status: RunStatus,
    pub mode: Mode,
    pub pace: String,
    pub created_ms: i64,
    pub updated_ms: i64,
    pub scenario_name: String,
    pub scenario_file: String,
    pub default_stakeholders: bool,
    pub stakeholders: Vec<String>,
    pub dt_s: f64,
    /// The last event's sequence number (0: none yet).
    pub last_seq: u64,
    /// Step events recorded.
    pub steps: u64,
    /// Replan events recorded.
    pub replans: u64,
    /// Simulated time of the last recorded step, s.
    pub last_t_s: Option<f64>,
    pub summary: Option<Summary>,
    pub detail: Option<String>,
    /// The replica that executes it, or did (`None` while queued, and for runs of a
    /// database older than schema 4).
    pub replica: Option<String>,
}

/// The documents a run was started from: enough to rebuild its program (for explanations)
/// or to start it again.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSources {
    pub scenario_file: String,
    pub scenario_text: String,
    pub stakeholders: Vec<Source>,
    /// The `KEY=VALUE` overrides the run was made with (key, value), in order.
    pub overrides: Vec<(String, String)>,
}

/// The counters committed with a batch of events.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    pub last_seq: u64,
    pub steps: u64,
    pub replans: u64,
    pub last_t_s: Option<f64>,
    pub now_ms: i64,
}

/// A page of runs, newest first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunQuery {
    /// Only runs with an id below this one (the cursor of the previous page).
    pub before: Option<RunId>,
    /// At most this many.
    pub limit: u32,
    pub status: Option<RunStatus>,
}

/// Which page of a run's steps to read ([`Store::steps_page`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepsPage {
    /// After this sequence number (the previous page's last).
    pub after_seq: u64,
    /// Up to this one (the run's last event when the reading began).
    pub max_seq: u64,
    /// At most this many rows.
    pub limit: u32,
    /// About this many bytes of stored data at most (at least one row).
    pub max_bytes: usize,
}

/// How big the database may grow, and what it keeps back for bad days.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StoreSettings {
    /// The database's largest size, bytes (SQLite's `max_page_count`); a write beyond it
    /// fails as [`StoreError::Full`]. Default 2 GiB.
    pub max_db_bytes: u64,
    /// Kept in reserve: a file of this size beside the database (`<db>.reserve`), released
    /// when the disk is full so that a failing run can still record its end and a restart
    /// can still start; the same number of bytes above `max_db_bytes` for those ends.
    /// 0: none. Default 4 MiB. SQLite only: a PostgreSQL server keeps its own disk.
    pub reserve_bytes: u64,
    /// PostgreSQL: connections this process keeps to the server (one more listens for
    /// changes). Default 8.
    pub pool_size: usize,
}

impl Default for StoreSettings {
    fn default() -> Self {
        Self {
            max_db_bytes: 2 << 30,
            reserve_bytes: 4 << 20,
            pool_size: 8,
        }
    }
}

/// How much the database holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StoreUsage {
    /// Bytes of pages in use (the file may be larger: free pages are reused); PostgreSQL:
    /// the database's size on the server's disk.
    pub used_bytes: u64,
    pub max_db_bytes: u64,
}

/// Why the store could not do what it was asked. Outcomes such as "no such run" are not
/// errors: those methods return `Option`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StoreError {
    #[error("database error: {0}")]
    Database(String),
    /// The database reached its size limit, or its disk is full.
    #[error("the database cannot grow: {0}")]
    Full(String),
    /// A stored record could not be read back (written by an incompatible build?).
    #[error("stored data is unreadable: {0}")]
    Corrupt(String),
    #[error("{0}")]
    Schema(String),
    /// The run is not `running` (its log is closed).
    #[error("run {0} is not running")]
    NotRunning(RunId),
}

/// The run database. Cheap to share behind an `Arc`; every method is blocking and short
/// (call it from a blocking thread, not from an async worker).
#[derive(Debug)]
pub struct Store {
    db: Backend,
}

#[derive(Debug)]
enum Backend {
    Sqlite(sqlite::Db),
    Postgres(postgres::Db),
}

/// The same call on whichever database the store has.
macro_rules! on_db {
    ($store:expr, $db:ident => $call:expr) => {
        match &$store.db {
            Backend::Sqlite($db) => $call,
            Backend::Postgres($db) => $call,
        }
    };
}

impl Store {
    pub fn open(location: &Location) -> Result<Store, StoreError> {
        Store::open_with(location, StoreSettings::default())
    }

    pub fn open_with(location: &Location, settings: StoreSettings) -> Result<Store, StoreError> {
        let db = match location {
            Location::Postgres(url) => Backend::Postgres(postgres::Db::open(url, settings)?),
            _ => Backend::Sqlite(sqlite::Db::open(location, settings)?),
        };
        Ok(Store { db })
    }

    /// Whether other processes may use the same database at once (PostgreSQL): then a
    /// start closes only the runs of replicas that stopped answering ([`Store::reap`]), not
    /// every run left `running` ([`Store::recover_interrupted`]).
    pub fn is_shared(&self) -> bool {
        matches!(self.db, Backend::Postgres(_))
    }

    /// What changes, as it is committed: this process's writes, and on a shared database
    /// every replica's (PostgreSQL's `LISTEN`/`NOTIFY`). A watcher that lags or misses one
    /// reads the database again: the changes only say when to look.
    pub fn changes(&self) -> tokio::sync::broadcast::Receiver<Change> {
        on_db!(self, db => db.changes())
    }

    /// Pages in use against the limit.
    pub fn usage(&self) -> Result<StoreUsage, StoreError> {
        on_db!(self, db => db.usage())
    }

    /// Appends a run's last event after its records could not be stored: with the reserve
    /// (the pages above the limit, and on a full disk the reserve file's space) so that the
    /// end is durable whenever anything can be written.
    pub fn close_failed(
        &self,
        id: RunId,
        end: &Event,
        progress: Progress,
    ) -> Result<(), StoreError> {
        on_db!(self, db => db.close_failed(id, end, progress))
    }

    /// Deletes an ended run (its id is never reused): at once it is gone for every reader
    /// and its files are deleted; its log is deleted by [`Store::purge_deleted`], in small
    /// transactions (a large run never holds the writer for long, and deleting needs little
    /// room on a full disk). `None`: no such run; `Err(NotRunning)` is never returned, a
    /// running run is `Some(false)`.
    pub fn delete_run(&self, id: RunId) -> Result<Option<bool>, StoreError> {
        on_db!(self, db => db.delete_run(id))
    }

    /// Deletes one batch of the logs of deleted runs; `true` while more remain. Call it
    /// again until `false`, on a blocking thread (each call holds the writer briefly).
    pub fn purge_deleted(&self) -> Result<bool, StoreError> {
        on_db!(self, db => db.purge_deleted())
    }

    /// Deletes the ended runs beyond the newest `keep_runs` ended ones and those that ended
    /// before `ended_before_ms`; returns their ids. Running runs are never touched.
    pub fn prune(
        &self,
        keep_runs: Option<u64>,
        ended_before_ms: Option<i64>,
    ) -> Result<Vec<RunId>, StoreError> {
        on_db!(self, db => db.prune(keep_runs, ended_before_ms))
    }

    /// Re-creates the reserve file when it was released and there is room again.
    pub fn restore_reserve(&self) {
        on_db!(self, db => db.restore_reserve());
    }

    pub fn open_in_memory() -> Result<Store, StoreError> {
        Store::open(&Location::Memory)
    }

    /// Closes every run left `running` (by a crash, a kill or a shutdown that could not
    /// finish): appends an `end` event with status `interrupted` and marks the run so.
    /// Returns their ids. Call once at start-up, before any run starts, on a database no
    /// other process uses (see [`Store::is_shared`]).
    pub fn recover_interrupted(&self, now_ms: i64) -> Result<Vec<RunId>, StoreError> {
        on_db!(self, db => db.recover_interrupted(now_ms))
    }

    /// Stores a new run (status `running` with its owner, or `queued`; empty log) and its
    /// documents.
    pub fn create_run(&self, run: &NewRun) -> Result<RunId, StoreError> {
        on_db!(self, db => db.create_run(run))
    }

    /// Appends events (in order, numbered after the last stored one) and the counters, in
    /// one transaction. An `end` event in the batch closes the run with its status.
    pub fn append(
        &self,
        id: RunId,
        events: &[&Event],
        progress: Progress,
    ) -> Result<(), StoreError> {
        on_db!(self, db => db.append(id, events, progress))
    }

    pub fn run(&self, id: RunId) -> Result<Option<RunRow>, StoreError> {
        on_db!(self, db => db.run(id))
    }

    pub fn runs(&self, query: RunQuery) -> Result<Vec<RunRow>, StoreError> {
        on_db!(self, db => db.runs(query))
    }

    /// Up to `limit` events with `seq > after_seq`, in order, and no more than about
    /// `max_bytes` of stored data (at least one event).
    pub fn events_after(
        &self,
        id: RunId,
        after_seq: u64,
        limit: u32,
        max_bytes: usize,
    ) -> Result<Vec<Event>, StoreError> {
        on_db!(self, db => db.events_after(id, after_seq, limit, max_bytes))
    }

    /// The step records with `from_s <= t_s <= to_s`, in order.
    pub fn steps(&self, id: RunId, from_s: f64, to_s: f64) -> Result<Vec<StepRecord>, StoreError> {
        let page = StepsPage {
            after_seq: 0,
            max_seq: u64::MAX,
            limit: u32::MAX,
            max_bytes: usize::MAX,
        };
        self.steps_page(id, (from_s, to_s), page)
            .map(|rows| rows.into_iter().map(|(_, r)| r).collect())
    }

    /// One page of [`Store::steps`]: those with `after_seq < seq <= max_seq`, at most
    /// `limit` and about `max_bytes` of stored data (at least one), with their sequence
    /// numbers (the cursor of the next page).
    pub fn steps_page(
        &self,
        id: RunId,
        range: (f64, f64),
        page: StepsPage,
    ) -> Result<Vec<(u64, StepRecord)>, StoreError> {
        on_db!(self, db => db.steps(id, range.0, range.1, page))
    }

    /// How many step records [`Store::steps_page`] would give for `seq <= max_seq`.
    pub fn count_steps(
        &self,
        id: RunId,
        range: (f64, f64),
        max_seq: u64,
    ) -> Result<u64, StoreError> {
        on_db!(self, db => db.count_steps(id, range.0, range.1, max_seq))
    }

    /// The step record nearest to `t_s` (the earlier one on a tie); `None` when the run has
    /// no step yet.
    pub fn step_nearest(&self, id: RunId, t_s: f64) -> Result<Option<StepRecord>, StoreError> {
        on_db!(self, db => db.step_nearest(id, t_s))
    }

    pub fn replans(&self, id: RunId) -> Result<Vec<ReplanRecord>, StoreError> {
        on_db!(self, db => db.replans(id))
    }

    /// Replan `index` (1 = the first) of the run.
    pub fn replan(&self, id: RunId, index: u32) -> Result<Option<ReplanRecord>, StoreError> {
        on_db!(self, db => db.replan(id, index))
    }

    pub fn sources(&self, id: RunId) -> Result<Option<RunSources>, StoreError> {
        on_db!(self, db => db.sources(id))
    }

    /// Runs waiting for a replica.
    pub fn count_queued(&self) -> Result<u64, StoreError> {
        on_db!(self, db => db.count_queued())
    }

    /// Takes the oldest queued run for `replica` (status `running`, owner `replica`); no
    /// two replicas get the same run. `None`: the queue is empty.
    pub fn claim_queued(&self, replica: &str, now_ms: i64) -> Result<Option<RunId>, StoreError> {
        on_db!(self, db => db.claim_queued(replica, now_ms))
    }

    /// `replica` is alive at `now_ms` (registered on its first call). Returns its running
    /// runs that a client asked to cancel through another replica.
    pub fn heartbeat(
        &self,
        replica: &str,
        started_ms: i64,
        now_ms: i64,
    ) -> Result<Vec<RunId>, StoreError> {
        on_db!(self, db => db.heartbeat(replica, started_ms, now_ms))
    }

    /// Closes as `interrupted` the running runs of every replica but `me` whose last
    /// heartbeat is older than `lease_ms` (or that has none), and forgets those replicas.
    /// Returns the runs closed. Any replica may call it at any time: each run is closed once.
    pub fn reap(&self, me: &str, now_ms: i64, lease_ms: i64) -> Result<Vec<RunId>, StoreError> {
        on_db!(self, db => db.reap(me, now_ms, lease_ms))
    }

    /// A replica that stops cleanly forgets itself (its runs are closed by then).
    pub fn leave(&self, replica: &str) -> Result<(), StoreError> {
        on_db!(self, db => db.leave(replica))
    }

    /// Asks for a run to stop, whichever replica runs it: a queued run is closed as
    /// `cancelled` at once (`Some(true)`); a running one is marked, and its replica stops it
    /// at its next heartbeat (`Some(false)`). `None`: no such run, or it has ended.
    pub fn request_cancel(&self, id: RunId, now_ms: i64) -> Result<Option<bool>, StoreError> {
        on_db!(self, db => db.request_cancel(id, now_ms))
    }
}

#[cfg(test)]
mod tests;
