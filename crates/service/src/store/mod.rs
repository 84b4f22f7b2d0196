//! Durable runs: every run's description, its submitted scenario and stakeholder files, and
//! its event log (one `step` event per control step, one `replan` event per replan, one
//! `end` event), written as the run goes.
//!
//! This module is the only place that knows the database. Its API speaks in the core's
//! records ([`StepRecord`], [`ReplanRecord`], [`Summary`]) and plain values; no SQLite type
//! leaves it, so a server-grade database could replace [`sqlite`] behind the same methods.
//! The records are stored as CBOR of their serde form (the core's format, not the HTTP wire
//! format): unlike JSON it keeps NaN and infinity, which records may hold.
//!
//! Invariants the runtime relies on:
//! - a batch of events is committed in one transaction together with the run's counters, so
//!   a reader never sees a run whose counters and log disagree;
//! - a run's `end` event and its final status are committed together;
//! - [`Store::recover_interrupted`] closes every run left `running` by a crash or a shutdown:
//!   it appends an `end` event with status `interrupted`, so no run is silently lost and
//!   every stored log ends with an `end` event.

mod sqlite;

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use reasonable_base::text::Source;
use reasonable_episode::records::{ReplanRecord, StepRecord, Summary};
use reasonable_supervisor::Mode;

/// A run's id: positive, increasing, never reused within a database.
pub type RunId = u64;

/// Where the database lives.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Location {
    /// A file (created when missing), journaled in WAL mode.
    File(PathBuf),
    /// Private to this process, gone when it exits (tests, throw-away servers).
    Memory,
}

impl Location {
    /// `:memory:` is [`Location::Memory`]; anything else is a file path.
    pub fn parse(text: &str) -> Location {
        if text == ":memory:" {
            Location::Memory
        } else {
            Location::File(PathBuf::from(text))
        }
    }
}

/// A run's lifecycle. `running` is the only non-final status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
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
    pub const ALL: [RunStatus; 5] = [
        RunStatus::Running,
        RunStatus::Finished,
        RunStatus::Cancelled,
        RunStatus::Interrupted,
        RunStatus::Failed,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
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
        self != RunStatus::Running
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
    /// 0: none. Default 4 MiB.
    pub reserve_bytes: u64,
}

impl Default for StoreSettings {
    fn default() -> Self {
        Self {
            max_db_bytes: 2 << 30,
            reserve_bytes: 4 << 20,
        }
    }
}

/// How much the database holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StoreUsage {
    /// Bytes of pages in use (the file may be larger: free pages are reused).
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
    db: sqlite::Db,
}

impl Store {
    pub fn open(location: &Location) -> Result<Store, StoreError> {
        Store::open_with(location, StoreSettings::default())
    }

    pub fn open_with(location: &Location, settings: StoreSettings) -> Result<Store, StoreError> {
        Ok(Store {
            db: sqlite::Db::open(location, settings)?,
        })
    }

    /// Pages in use against the limit.
    pub fn usage(&self) -> Result<StoreUsage, StoreError> {
        self.db.usage()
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
        self.db.close_failed(id, end, progress)
    }

    /// Deletes an ended run (its id is never reused): at once it is gone for every reader
    /// and its files are deleted; its log is deleted by [`Store::purge_deleted`], in small
    /// transactions (a large run never holds the writer for long, and deleting needs little
    /// room on a full disk). `None`: no such run; `Err(NotRunning)` is never returned, a
    /// running run is `Some(false)`.
    pub fn delete_run(&self, id: RunId) -> Result<Option<bool>, StoreError> {
        self.db.delete_run(id)
    }

    /// Deletes one batch of the logs of deleted runs; `true` while more remain. Call it
    /// again until `false`, on a blocking thread (each call holds the writer briefly).
    pub fn purge_deleted(&self) -> Result<bool, StoreError> {
        self.db.purge_deleted()
    }

    /// Deletes the ended runs beyond the newest `keep_runs` ended ones and those that ended
    /// before `ended_before_ms`; returns their ids. Running runs are never touched.
    pub fn prune(
        &self,
        keep_runs: Option<u64>,
        ended_before_ms: Option<i64>,
    ) -> Result<Vec<RunId>, StoreError> {
        self.db.prune(keep_runs, ended_before_ms)
    }

    /// Re-creates the reserve file when it was released and there is room again.
    pub fn restore_reserve(&self) {
        self.db.restore_reserve();
    }

    pub fn open_in_memory() -> Result<Store, StoreError> {
        Store::open(&Location::Memory)
    }

    /// Closes every run left `running` (by a crash, a kill or a shutdown that could not
    /// finish): appends an `end` event with status `interrupted` and marks the run so.
    /// Returns their ids. Call once at start-up, before any run starts.
    pub fn recover_interrupted(&self, now_ms: i64) -> Result<Vec<RunId>, StoreError> {
        self.db.recover_interrupted(now_ms)
    }

    /// Stores a new run (status `running`, empty log) and its documents.
    pub fn create_run(&self, run: &NewRun) -> Result<RunId, StoreError> {
        self.db.create_run(run)
    }

    /// Appends events (in order, numbered after the last stored one) and the counters, in
    /// one transaction. An `end` event in the batch closes the run with its status.
    pub fn append(
        &self,
        id: RunId,
        events: &[&Event],
        progress: Progress,
    ) -> Result<(), StoreError> {
        self.db.append(id, events, progress)
    }

    pub fn run(&self, id: RunId) -> Result<Option<RunRow>, StoreError> {
        self.db.run(id)
    }

    pub fn runs(&self, query: RunQuery) -> Result<Vec<RunRow>, StoreError> {
        self.db.runs(query)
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
        self.db.events_after(id, after_seq, limit, max_bytes)
    }

    /// The step records with `from_s <= t_s <= to_s`, in order.
    pub fn steps(&self, id: RunId, from_s: f64, to_s: f64) -> Result<Vec<StepRecord>, StoreError> {
        let page = StepsPage {
            after_seq: 0,
            max_seq: u64::MAX,
            limit: u32::MAX,
            max_bytes: usize::MAX,
        };
        self.db
            .steps(id, from_s, to_s, page)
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
        self.db.steps(id, range.0, range.1, page)
    }

    /// How many step records [`Store::steps_page`] would give for `seq <= max_seq`.
    pub fn count_steps(
        &self,
        id: RunId,
        range: (f64, f64),
        max_seq: u64,
    ) -> Result<u64, StoreError> {
        self.db.count_steps(id, range.0, range.1, max_seq)
    }

    /// The step record nearest to `t_s` (the earlier one on a tie); `None` when the run has
    /// no step yet.
    pub fn step_nearest(&self, id: RunId, t_s: f64) -> Result<Option<StepRecord>, StoreError> {
        self.db.step_nearest(id, t_s)
    }

    pub fn replans(&self, id: RunId) -> Result<Vec<ReplanRecord>, StoreError> {
        self.db.replans(id)
    }

    /// Replan `index` (1 = the first) of the run.
    pub fn replan(&self, id: RunId, index: u32) -> Result<Option<ReplanRecord>, StoreError> {
        self.db.replan(id, index)
    }

    pub fn sources(&self, id: RunId) -> Result<Option<RunSources>, StoreError> {
        self.db.sources(id)
    }
}

#[cfg(test)]
mod tests;
