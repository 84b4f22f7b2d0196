//! The SQLite implementation of [`super::Store`] (rusqlite, bundled SQLite).
//!
//! One writer connection and, for a file, a few reader connections: in WAL mode readers do
//! not wait for the writer, so SSE catch-up and GETs proceed while runs are being recorded.
//! An in-memory database is private to its connection, so it uses the writer for reads too.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

use rusqlite::{Connection, ErrorCode, OptionalExtension, Row, params};

use tokio::sync::broadcast;

use super::codec::{
    self, RECORD_VERSION, RUN_COLUMNS, RawRun, SCHEMA_VERSION, corrupt, decode, encode,
};
use super::{
    CHANGES, Change, Event, EventData, Location, NewRun, Progress, RunEnd, RunId, RunQuery, RunRow,
    RunSources, RunStatus, StepsPage, StoreError, StoreSettings, StoreUsage,
};
use reasonable_base::text::Source;
use reasonable_episode::records::{ReplanRecord, StepRecord};

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    status TEXT NOT NULL,
    mode TEXT NOT NULL,
    pace TEXT NOT NULL,
    created_ms INTEGER NOT NULL,
    updated_ms INTEGER NOT NULL,
    scenario_name TEXT NOT NULL,
    scenario_file TEXT NOT NULL,
    scenario_text TEXT NOT NULL,
    default_stakeholders INTEGER NOT NULL,
    stakeholders TEXT NOT NULL,
    dt_s REAL NOT NULL,
    last_seq INTEGER NOT NULL DEFAULT 0,
    steps INTEGER NOT NULL DEFAULT 0,
    replans INTEGER NOT NULL DEFAULT 0,
    last_t_s REAL,
    summary BLOB,
    detail TEXT,
    summary_v INTEGER,
    overrides TEXT,
    owner TEXT,
    cancel_requested INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX IF NOT EXISTS runs_by_status ON runs (status, id);
-- The processes that execute runs (`runs.owner`), each with its last sign of life.
CREATE TABLE IF NOT EXISTS replicas (
    id TEXT PRIMARY KEY,
    started_ms INTEGER NOT NULL,
    heartbeat_ms INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS sources (
    run_id INTEGER NOT NULL REFERENCES runs (id),
    idx INTEGER NOT NULL,
    name TEXT NOT NULL,
    text TEXT NOT NULL,
    PRIMARY KEY (run_id, idx)
) WITHOUT ROWID;
-- kind: step | replan | end; num: the step number or the replan index; data: the record in
-- CBOR (serde), which keeps NaN and infinities (JSON cannot); v: the record encoding's
-- version (RECORD_VERSION).
CREATE TABLE IF NOT EXISTS events (
    run_id INTEGER NOT NULL REFERENCES runs (id),
    seq INTEGER NOT NULL,
    kind TEXT NOT NULL,
    t_s REAL,
    num INTEGER,
    data BLOB NOT NULL,
    v INTEGER NOT NULL DEFAULT 1,
    PRIMARY KEY (run_id, seq)
) WITHOUT ROWID;
CREATE INDEX IF NOT EXISTS events_by_kind ON events (run_id, kind, t_s);
";

const READERS_FOR_FILE: usize = 3;

/// The status of a run being deleted: no reader sees it (every query leaves it out) while
/// its log is deleted in batches ([`Db::purge_deleted`]), so that deleting a large run
/// neither holds the writer for long nor needs much room on a full disk.
const DELETED: &str = "deleted";

/// Events deleted per transaction of a purge.
const PURGE_BATCH: i64 = 512;

#[derive(Debug)]
pub(super) struct Db {
    writer: Mutex<Connection>,
    readers: Vec<Mutex<Connection>>,
    next_reader: AtomicUsize,
    settings: StoreSettings,
    /// The writer's `max_page_count` in normal operation.
    max_pages: u64,
    page_size: u64,
    /// `<db>.reserve`, for a file database with a reserve.
    reserve: Option<PathBuf>,
    /// The reserve file was given back to the disk (a write failed for want of space).
    reserve_released: AtomicBool,
    /// A write failed for want of space: new runs and their events are refused at once
    /// (the space left, and the reserve, are kept for the ends of failing runs) until
    /// [`Db::restore_reserve`] finds room again.
    full: AtomicBool,
    /// When a write refused while `full` last looked for room, ms since the epoch.
    room_checked_ms: AtomicU64,
    changes: broadcast::Sender<Change>,
}

fn db_err(e: rusqlite::Error) -> StoreError {
    if e.sqlite_error_code() == Some(ErrorCode::DiskFull) {
        StoreError::Full(e.to_string())
    } else {
        StoreError::Database(e.to_string())
    }
}

/// Pages of `settings.max_db_bytes` (at least the few a schema needs).
fn pages(bytes: u64, page_size: u64) -> u64 {
    (bytes / page_size.max(512)).max(16)
}

/// Writes the reserve file: real blocks (zeros), so that releasing it frees disk space.
fn write_reserve(path: &Path, bytes: u64) -> std::io::Result<()> {
    use std::io::Write;
    if std::fs::metadata(path).is_ok_and(|m| m.len() >= bytes) {
        return Ok(());
    }
    let mut file = std::fs::File::create(path)?;
    let block = vec![0u8; 64 << 10];
    let mut left = bytes;
    let written = (|| {
        while left > 0 {
            let n = left.min(block.len() as u64) as usize;
            file.write_all(&block[..n])?;
            left -= n as u64;
        }
        file.sync_all()
    })();
    if written.is_err() {
        // A partial reserve would only take space: no reserve until there is room.
        let _ = std::fs::remove_file(path);
    }
    written
}

fn to_sql_id(id: RunId) -> i64 {
    // Ids come from SQLite's rowids, so they fit; a larger one simply matches nothing.
    i64::try_from(id).unwrap_or(i64::MAX)
}

fn lock(m: &Mutex<Connection>) -> MutexGuard<'_, Connection> {
    // A panic while holding the lock leaves the connection usable (SQLite rolls back an
    // unfinished transaction when the next one begins), so poisoning is not fatal.
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn configure(conn: &Connection, file: bool) -> Result<(), StoreError> {
    conn.busy_timeout(Duration::from_secs(5)).map_err(db_err)?;
    conn.pragma_update(None, "foreign_keys", "ON")
        .map_err(db_err)?;
    if file {
        // WAL: readers never block the writer; NORMAL sync is durable across process crashes
        // (an OS crash may lose the last transactions, never corrupt the file).
        conn.pragma_update(None, "journal_mode", "WAL")
            .map_err(db_err)?;
        conn.pragma_update(None, "synchronous", "NORMAL")
            .map_err(db_err)?;
        // After a checkpoint the WAL is cut back to this size instead of keeping its peak.
        conn.pragma_update(None, "journal_size_limit", 16i64 << 20)
            .map_err(db_err)?;
    }
    Ok(())
}

impl Db {
    pub(super) fn open(location: &Location, settings: StoreSettings) -> Result<Db, StoreError> {
        let reserve = match location {
            Location::File(path) if settings.reserve_bytes > 0 => {
                let mut name = path.as_os_str().to_owned();
                name.push(".reserve");
                Some(PathBuf::from(name))
            }
            _ => None,
        };
        let opened = Db::open_connections(location);
        let (writer, readers) = match (opened, &reserve) {
            // Nearly full disk: opening may need a few pages (the WAL, a recovery); give
            // the reserve back and try once more.
            (Err(StoreError::Full(e)), Some(reserve)) => {
                tracing::warn!(error = %e, "the disk is full: releasing the reserve to open the database");
                let _ = std::fs::remove_file(reserve);
                Db::open_connections(location)?
            }
            (opened, _) => opened?,
        };
        let page_size: u64 = writer
            .pragma_query_value(None, "page_size", |r| r.get::<_, i64>(0))
            .map_err(db_err)?
            .max(512) as u64;
        let max_pages = pages(settings.max_db_bytes, page_size);
        let db = Db {
            writer: Mutex::new(writer),
            readers,
            next_reader: AtomicUsize::new(0),
            settings,
            max_pages,
            page_size,
            reserve_released: AtomicBool::new(false),
            changes: broadcast::channel(CHANGES).0,
            full: AtomicBool::new(false),
            room_checked_ms: AtomicU64::new(0),
            reserve,
        };
        db.set_max_pages(max_pages)?;
        if let Some(path) = &db.reserve
            && let Err(e) = write_reserve(path, settings.reserve_bytes)
        {
            db.reserve_released.store(true, Ordering::SeqCst);
            tracing::warn!(path = %path.display(), error = %e, "cannot write the disk reserve (the disk is nearly full?)");
        }
        Ok(db)
    }

    fn open_connections(
        location: &Location,
    ) -> Result<(Connection, Vec<Mutex<Connection>>), StoreError> {
        match location {
            Location::Postgres(_) => Err(StoreError::Database(
                "not a SQLite location (a PostgreSQL URL)".to_owned(),
            )),
            Location::Memory => {
                let writer = Connection::open_in_memory().map_err(db_err)?;
                configure(&writer, false)?;
                migrate(&writer)?;
                Ok((writer, Vec::new()))
            }
            Location::File(path) => {
                let writer = Connection::open(path).map_err(|e| match db_err(e) {
                    StoreError::Full(e) => StoreError::Full(e),
                    e => StoreError::Database(format!("cannot open `{}`: {e}", path.display())),
                })?;
                configure(&writer, true)?;
                migrate(&writer)?;
                let mut readers = Vec::new();
                for _ in 0..READERS_FOR_FILE {
                    let r = Connection::open(path).map_err(db_err)?;
                    configure(&r, true)?;
                    readers.push(Mutex::new(r));
                }
                Ok((writer, readers))
            }
        }
    }

    fn set_max_pages(&self, pages: u64) -> Result<(), StoreError> {
        let conn = lock(&self.writer);
        // SQLite never lowers the limit below the pages in use; that is fine.
        let _: i64 = conn
            .query_row(&format!("PRAGMA max_page_count = {pages}"), [], |r| {
                r.get(0)
            })
            .map_err(db_err)?;
        Ok(())
    }

    pub(super) fn usage(&self) -> Result<StoreUsage, StoreError> {
        let conn = self.reader();
        let count: i64 = conn
            .pragma_query_value(None, "page_count", |r| r.get(0))
            .map_err(db_err)?;
        let free: i64 = conn
            .pragma_query_value(None, "freelist_count", |r| r.get(0))
            .map_err(db_err)?;
        Ok(StoreUsage {
            used_bytes: (count - free).max(0) as u64 * self.page_size,
            max_db_bytes: self.settings.max_db_bytes,
        })
    }

    /// Gives the reserve file's space back to the disk (once).
    fn release_reserve(&self) {
        if let Some(path) = &self.reserve
            && !self.reserve_released.swap(true, Ordering::SeqCst)
        {
            let _ = std::fs::remove_file(path);
            tracing::warn!(path = %path.display(), "the disk is full: released the reserve");
        }
    }

    pub(super) fn restore_reserve(&self) {
        if let Some(path) = &self.reserve
            && self.reserve_released.load(Ordering::SeqCst)
        {
            if write_reserve(path, self.settings.reserve_bytes).is_err() {
                return;
            }
            self.reserve_released.store(false, Ordering::SeqCst);
            tracing::info!(path = %path.display(), "the disk reserve is back");
        }
        if self.full.load(Ordering::SeqCst)
            && self
                .usage()
                .is_ok_and(|u| u.used_bytes + self.margin() <= u.max_db_bytes)
        {
            self.full.store(false, Ordering::SeqCst);
            tracing::info!("the database has room again: runs are accepted");
        }
    }

    /// Room a new run needs below the limit.
    fn margin(&self) -> u64 {
        (self.settings.max_db_bytes / 100).max(1 << 20)
    }

    /// Refuses at once while full (see `full`), looking for room again at most once a
    /// second; notes a write that failed for want of space.
    fn guarded<T>(&self, write: impl FnOnce() -> Result<T, StoreError>) -> Result<T, StoreError> {
        if self.full.load(Ordering::SeqCst) {
            let now = u64::try_from(
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_millis()),
            )
            .unwrap_or(u64::MAX);
            let last = self.room_checked_ms.load(Ordering::SeqCst);
            if now.saturating_sub(last) >= 1000
                && self
                    .room_checked_ms
                    .compare_exchange(last, now, Ordering::SeqCst, Ordering::SeqCst)
                    .is_ok()
            {
                self.restore_reserve();
            }
        }
        if self.full.load(Ordering::SeqCst) {
            return Err(StoreError::Full(
                "the disk or the database was full at the last write; waiting for room".into(),
            ));
        }
        let result = write();
        if matches!(result, Err(StoreError::Full(_))) {
            self.full.store(true, Ordering::SeqCst);
        }
        result
    }

    /// Runs `write` with the reserve: first as is; if the database is full, with the pages
    /// above the limit and, on a full disk, with the reserve file's space given back.
    fn with_reserve<T>(&self, write: impl Fn() -> Result<T, StoreError>) -> Result<T, StoreError> {
        match write() {
            Err(StoreError::Full(_)) => {}
            done => return done,
        }
        let extra = pages(self.settings.reserve_bytes.max(1 << 20), self.page_size);
        self.set_max_pages(self.max_pages + extra)?;
        let mut result = write();
        if matches!(result, Err(StoreError::Full(_))) {
            self.release_reserve();
            result = write();
        }
        let _ = self.set_max_pages(self.max_pages);
        result
    }

    fn reader(&self) -> MutexGuard<'_, Connection> {
        if self.readers.is_empty() {
            return lock(&self.writer);
        }
        // Try every reader without waiting before queueing on one.
        let start = self.next_reader.fetch_add(1, Ordering::Relaxed);
        for i in 0..self.readers.len() {
            if let Ok(guard) = self.readers[(start + i) % self.readers.len()].try_lock() {
                return guard;
            }
        }
        lock(&self.readers[start % self.readers.len()])
    }

    pub(super) fn recover_interrupted(&self, now_ms: i64) -> Result<Vec<RunId>, StoreError> {
        self.with_reserve(|| self.recover_interrupted_once(now_ms))
    }

    fn recover_interrupted_once(&self, now_ms: i64) -> Result<Vec<RunId>, StoreError> {
        let mut conn = lock(&self.writer);
        let tx = conn.transaction().map_err(db_err)?;
        let open: Vec<(i64, i64)> = {
            let mut stmt = tx
                .prepare("SELECT id, last_seq FROM runs WHERE status = 'running' ORDER BY id")
                .map_err(db_err)?;
            stmt.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
                .map_err(db_err)?
                .collect::<Result<_, _>>()
                .map_err(db_err)?
        };
        if open.is_empty() {
            // Nothing to write: a read-only look (a full disk must not stop a start).
            return Ok(Vec::new());
        }
        let end = codec::crash_end(None);
        for &(id, last_seq) in &open {
            close_run(&tx, id, last_seq, &end, now_ms)?;
        }
        tx.commit().map_err(db_err)?;
        for &(id, _) in &open {
            self.changed(Change::Events(id as RunId));
        }
        Ok(open.into_iter().map(|(id, _)| id as RunId).collect())
    }

    /// The store's watchers: see [`super::Store::changes`].
    pub(super) fn changes(&self) -> broadcast::Receiver<Change> {
        self.changes.subscribe()
    }

    fn changed(&self, change: Change) {
        // No watcher is not an error.
        let _ = self.changes.send(change);
    }

    pub(super) fn count_queued(&self) -> Result<u64, StoreError> {
        let conn = self.reader();
        let n: i64 = conn
            .query_row(
                "SELECT count(*) FROM runs WHERE status = 'queued'",
                [],
                |r| r.get(0),
            )
            .map_err(db_err)?;
        Ok(n.max(0) as u64)
    }

    pub(super) fn claim_queued(
        &self,
        replica: &str,
        now_ms: i64,
    ) -> Result<Option<RunId>, StoreError> {
        // One writer: the statement is atomic, no two claims see the same row.
        let conn = lock(&self.writer);
        let id: Option<i64> = conn
            .query_row(
                "UPDATE runs SET status = 'running', owner = ?1, updated_ms = ?2 WHERE id = \
                 (SELECT id FROM runs WHERE status = 'queued' ORDER BY id LIMIT 1) RETURNING id",
                params![replica, now_ms],
                |r| r.get(0),
            )
            .optional()
            .map_err(db_err)?;
        Ok(id.map(|id| id as RunId))
    }

    pub(super) fn heartbeat(
        &self,
        replica: &str,
        started_ms: i64,
        now_ms: i64,
    ) -> Result<Vec<RunId>, StoreError> {
        let conn = lock(&self.writer);
        conn.execute(
            "INSERT INTO replicas (id, started_ms, heartbeat_ms) VALUES (?1, ?2, ?3) \
             ON CONFLICT (id) DO UPDATE SET heartbeat_ms = excluded.heartbeat_ms",
            params![replica, started_ms, now_ms],
        )
        .map_err(db_err)?;
        let mut stmt = conn
            .prepare_cached(
                "SELECT id FROM runs WHERE owner = ?1 AND status = 'running' \
                 AND cancel_requested != 0 ORDER BY id",
            )
            .map_err(db_err)?;
        stmt.query_map([replica], |r| r.get::<_, i64>(0).map(|id| id as RunId))
            .map_err(db_err)?
            .collect::<Result<_, _>>()
            .map_err(db_err)
    }

    pub(super) fn reap(
        &self,
        me: &str,
        now_ms: i64,
        lease_ms: i64,
    ) -> Result<Vec<RunId>, StoreError> {
        let cutoff = now_ms.saturating_sub(lease_ms);
        let mut conn = lock(&self.writer);
        let tx = conn.transaction().map_err(db_err)?;
        let open: Vec<(i64, i64, String)> = {
            let mut stmt = tx
                .prepare_cached(
                    "SELECT r.id, r.last_seq, r.owner FROM runs r \
                     LEFT JOIN replicas p ON p.id = r.owner \
                     WHERE r.status = 'running' AND r.owner IS NOT NULL AND r.owner != ?1 \
                     AND (p.id IS NULL OR p.heartbeat_ms < ?2) ORDER BY r.id",
                )
                .map_err(db_err)?;
            stmt.query_map(params![me, cutoff], |r| {
                Ok((r.get(0)?, r.get(1)?, r.get(2)?))
            })
            .map_err(db_err)?
            .collect::<Result<_, _>>()
            .map_err(db_err)?
        };
        for (id, last_seq, owner) in &open {
            let end = codec::crash_end(Some((owner, lease_ms)));
            close_run(&tx, *id, *last_seq, &end, now_ms)?;
        }
        tx.execute(
            "DELETE FROM replicas WHERE id != ?1 AND heartbeat_ms < ?2",
            params![me, cutoff],
        )
        .map_err(db_err)?;
        tx.commit().map_err(db_err)?;
        for (id, ..) in &open {
            self.changed(Change::Events(*id as RunId));
        }
        Ok(open.into_iter().map(|(id, ..)| id as RunId).collect())
    }

    pub(super) fn leave(&self, replica: &str) -> Result<(), StoreError> {
        let conn = lock(&self.writer);
        conn.execute("DELETE FROM replicas WHERE id = ?1", [replica])
            .map_err(db_err)?;
        Ok(())
    }

    pub(super) fn request_cancel(
        &self,
        id: RunId,
        now_ms: i64,
    ) -> Result<Option<bool>, StoreError> {
        let sql_id = to_sql_id(id);
        let mut conn = lock(&self.writer);
        let tx = conn.transaction().map_err(db_err)?;
        let status: Option<String> = tx
            .query_row("SELECT status FROM runs WHERE id = ?1", [sql_id], |r| {
                r.get(0)
            })
            .optional()
            .map_err(db_err)?;
        let answer = match status.as_deref().and_then(RunStatus::parse) {
            Some(RunStatus::Queued) => {
                close_run(&tx, sql_id, 0, &codec::cancelled_end(), now_ms)?;
                Some(true)
            }
            Some(RunStatus::Running) => {
                tx.execute(
                    "UPDATE runs SET cancel_requested = 1 WHERE id = ?1",
                    [sql_id],
                )
                .map_err(db_err)?;
                Some(false)
            }
            _ => None,
        };
        tx.commit().map_err(db_err)?;
        if answer == Some(true) {
            self.changed(Change::Events(id));
        }
        Ok(answer)
    }

    pub(super) fn create_run(&self, run: &NewRun) -> Result<RunId, StoreError> {
        // A new run needs room for its log: refuse it near the limit rather than start it
        // only to fail at its first batch.
        self.guarded(|| self.create_run_unguarded(run))
    }

    fn create_run_unguarded(&self, run: &NewRun) -> Result<RunId, StoreError> {
        let usage = self.usage()?;
        let margin = self.margin();
        if usage.used_bytes.saturating_add(margin) > usage.max_db_bytes {
            return Err(StoreError::Full(format!(
                "{} of {} bytes (`--max-db-bytes`) are in use",
                usage.used_bytes, usage.max_db_bytes
            )));
        }
        let stakeholders =
            serde_json::to_string(&run.stakeholders).map_err(|e| corrupt("stakeholders", e))?;
        // NULL when none: a run without overrides is stored as before.
        let overrides = if run.overrides.is_empty() {
            None
        } else {
            Some(serde_json::to_string(&run.overrides).map_err(|e| corrupt("overrides", e))?)
        };
        let mut conn = lock(&self.writer);
        let tx = conn.transaction().map_err(db_err)?;
        tx.execute(
            "INSERT INTO runs (status, mode, pace, created_ms, updated_ms, scenario_name, \
             scenario_file, scenario_text, default_stakeholders, stakeholders, dt_s, \
             overrides, owner) VALUES (?11, ?1, ?2, ?3, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?12)",
            params![
                run.mode.as_str(),
                run.pace,
                run.created_ms,
                run.scenario_name,
                run.scenario_file,
                run.scenario_text,
                run.default_stakeholders,
                stakeholders,
                run.dt_s,
                overrides,
                run.status().as_str(),
                run.owner,
            ],
        )
        .map_err(db_err)?;
        let id = tx.last_insert_rowid();
        for (idx, source) in run.sources.iter().enumerate() {
            tx.execute(
                "INSERT INTO sources (run_id, idx, name, text) VALUES (?1, ?2, ?3, ?4)",
                params![id, idx as i64, source.name, source.text],
            )
            .map_err(db_err)?;
        }
        tx.commit().map_err(db_err)?;
        if run.owner.is_none() {
            self.changed(Change::Queued);
        }
        Ok(id as RunId)
    }

    pub(super) fn close_failed(
        &self,
        id: RunId,
        end: &Event,
        progress: Progress,
    ) -> Result<(), StoreError> {
        // Past the guard: the space left and the reserve are kept for exactly this.
        self.with_reserve(|| self.append_unguarded(id, &[end], progress))
    }

    /// Marks the run deleted (readers no longer see it) and deletes its files: one small
    /// transaction, which the reserve covers on a full disk. Its log goes in
    /// [`Db::purge_deleted`].
    pub(super) fn delete_run(&self, id: RunId) -> Result<Option<bool>, StoreError> {
        let sql_id = to_sql_id(id);
        self.with_reserve(|| {
            let mut conn = lock(&self.writer);
            let tx = conn.transaction().map_err(db_err)?;
            let status: Option<String> = tx
                .query_row(
                    "SELECT status FROM runs WHERE id = ?1 AND status != ?2",
                    params![sql_id, DELETED],
                    |r| r.get(0),
                )
                .optional()
                .map_err(db_err)?;
            match status.as_deref() {
                None => return Ok(None),
                Some(s) if !RunStatus::parse(s).is_some_and(RunStatus::is_final) => {
                    return Ok(Some(false));
                }
                Some(_) => {}
            }
            tx.execute(
                "UPDATE runs SET status = ?2 WHERE id = ?1",
                params![sql_id, DELETED],
            )
            .map_err(db_err)?;
            tx.execute("DELETE FROM sources WHERE run_id = ?1", [sql_id])
                .map_err(db_err)?;
            tx.commit().map_err(db_err)?;
            Ok(Some(true))
        })
    }

    /// Deletes up to [`PURGE_BATCH`] events of a run marked deleted (its row once its log
    /// is gone), in one transaction; `true` while more remain. Once none remain, the free
    /// pages go back to the file system and room is looked for again.
    pub(super) fn purge_deleted(&self) -> Result<bool, StoreError> {
        let more = self.with_reserve(|| {
            let mut conn = lock(&self.writer);
            let tx = conn.transaction().map_err(db_err)?;
            let id: Option<i64> = tx
                .query_row(
                    "SELECT id FROM runs WHERE status = ?1 ORDER BY id LIMIT 1",
                    [DELETED],
                    |r| r.get(0),
                )
                .optional()
                .map_err(db_err)?;
            let Some(id) = id else {
                return Ok(false);
            };
            let deleted = tx
                .execute(
                    "DELETE FROM events WHERE run_id = ?1 AND seq IN \
                     (SELECT seq FROM events WHERE run_id = ?1 ORDER BY seq LIMIT ?2)",
                    params![id, PURGE_BATCH],
                )
                .map_err(db_err)?;
            if (deleted as i64) < PURGE_BATCH {
                tx.execute("DELETE FROM runs WHERE id = ?1", [id])
                    .map_err(db_err)?;
            }
            tx.commit().map_err(db_err)?;
            Ok(true)
        })?;
        if !more {
            self.vacuum_some();
            self.restore_reserve();
        }
        Ok(more)
    }

    /// Gives free pages back to the file system (databases created with incremental
    /// auto-vacuum; older ones reuse their free pages).
    fn vacuum_some(&self) {
        let conn = lock(&self.writer);
        if let Err(e) = conn.execute_batch("PRAGMA incremental_vacuum(4096)") {
            tracing::debug!(error = %e, "incremental vacuum failed");
        }
    }

    pub(super) fn prune(
        &self,
        keep_runs: Option<u64>,
        ended_before_ms: Option<i64>,
    ) -> Result<Vec<RunId>, StoreError> {
        let ids: Vec<i64> = {
            let conn = self.reader();
            let keep = keep_runs.map_or(i64::MAX, |k| i64::try_from(k).unwrap_or(i64::MAX));
            let before = ended_before_ms.unwrap_or(i64::MIN);
            let mut stmt = conn
                .prepare_cached(
                    "SELECT id FROM (SELECT id, updated_ms, \
                     ROW_NUMBER() OVER (ORDER BY id DESC) AS rank FROM runs \
                     WHERE status NOT IN ('queued', 'running', 'deleted')) \
                     WHERE rank > ?1 OR updated_ms < ?2 ORDER BY id",
                )
                .map_err(db_err)?;
            stmt.query_map(params![keep, before], |r| r.get(0))
                .map_err(db_err)?
                .collect::<Result<_, _>>()
                .map_err(db_err)?
        };
        let mut pruned = Vec::new();
        for id in ids {
            // Marked one run per transaction; their logs go in the purge.
            if self.delete_run(id as RunId)? == Some(true) {
                pruned.push(id as RunId);
            }
        }
        Ok(pruned)
    }

    pub(super) fn append(
        &self,
        id: RunId,
        events: &[&Event],
        progress: Progress,
    ) -> Result<(), StoreError> {
        self.guarded(|| self.append_unguarded(id, events, progress))
    }

    fn append_unguarded(
        &self,
        id: RunId,
        events: &[&Event],
        progress: Progress,
    ) -> Result<(), StoreError> {
        // Serialise outside the lock: other runs' writers wait only for the inserts.
        let mut rows = Vec::with_capacity(events.len());
        let mut end = None;
        for event in events {
            let (t_s, num, data) = match &event.data {
                EventData::Step(r) => (Some(r.t_s), Some(r.step as i64), encode(r, "step record")?),
                EventData::Replan(r) => (
                    Some(r.t_s),
                    Some(i64::from(r.index)),
                    encode(r, "replan record")?,
                ),
                EventData::End(e) => {
                    end = Some(e);
                    (None, None, encode(e, "end event")?)
                }
            };
            rows.push((event.seq as i64, event.data.kind(), t_s, num, data));
        }
        let sql_id = to_sql_id(id);
        let mut conn = lock(&self.writer);
        let tx = conn.transaction().map_err(db_err)?;
        let status: Option<String> = tx
            .query_row("SELECT status FROM runs WHERE id = ?1", [sql_id], |r| {
                r.get(0)
            })
            .optional()
            .map_err(db_err)?;
        if status.as_deref() != Some(RunStatus::Running.as_str()) {
            return Err(StoreError::NotRunning(id));
        }
        {
            let mut insert = tx
                .prepare_cached(
                    "INSERT INTO events (run_id, seq, kind, t_s, num, data, v) \
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
                )
                .map_err(db_err)?;
            for (seq, kind, t_s, num, data) in &rows {
                insert
                    .execute(params![sql_id, seq, kind, t_s, num, data, RECORD_VERSION])
                    .map_err(db_err)?;
            }
        }
        tx.execute(
            "UPDATE runs SET last_seq = ?2, steps = ?3, replans = ?4, last_t_s = ?5, \
             updated_ms = ?6 WHERE id = ?1",
            params![
                sql_id,
                progress.last_seq as i64,
                progress.steps as i64,
                progress.replans as i64,
                progress.last_t_s,
                progress.now_ms,
            ],
        )
        .map_err(db_err)?;
        if let Some(end) = end {
            let summary = end
                .summary
                .as_ref()
                .map(|s| encode(s, "summary"))
                .transpose()?;
            tx.execute(
                "UPDATE runs SET status = ?2, summary = ?3, detail = ?4, summary_v = ?5 \
                 WHERE id = ?1",
                params![
                    sql_id,
                    end.status.as_str(),
                    summary,
                    end.detail,
                    RECORD_VERSION
                ],
            )
            .map_err(db_err)?;
        }
        tx.commit().map_err(db_err)?;
        self.changed(Change::Events(id));
        Ok(())
    }

    pub(super) fn run(&self, id: RunId) -> Result<Option<RunRow>, StoreError> {
        let conn = self.reader();
        let mut stmt = conn
            .prepare_cached(&format!(
                "SELECT {RUN_COLUMNS} FROM runs WHERE id = ?1 AND status != 'deleted'"
            ))
            .map_err(db_err)?;
        let raw = stmt
            .query_row([to_sql_id(id)], raw_run)
            .optional()
            .map_err(db_err)?;
        raw.map(RawRun::into_row).transpose()
    }

    pub(super) fn runs(&self, query: RunQuery) -> Result<Vec<RunRow>, StoreError> {
        let conn = self.reader();
        let before = query.before.map(to_sql_id).unwrap_or(i64::MAX);
        let status = query.status.map(RunStatus::as_str);
        let mut stmt = conn
            .prepare_cached(&format!(
                "SELECT {RUN_COLUMNS} FROM runs WHERE id < ?1 AND (?2 IS NULL OR status = ?2) \
                 AND status != 'deleted' ORDER BY id DESC LIMIT ?3"
            ))
            .map_err(db_err)?;
        let raws: Vec<RawRun> = stmt
            .query_map(params![before, status, i64::from(query.limit)], raw_run)
            .map_err(db_err)?
            .collect::<Result<_, _>>()
            .map_err(db_err)?;
        raws.into_iter().map(RawRun::into_row).collect()
    }

    pub(super) fn events_after(
        &self,
        id: RunId,
        after_seq: u64,
        limit: u32,
        max_bytes: usize,
    ) -> Result<Vec<Event>, StoreError> {
        let conn = self.reader();
        let mut stmt = conn
            .prepare_cached(
                "SELECT seq, kind, data, v FROM events WHERE run_id = ?1 AND seq > ?2 \
                 ORDER BY seq LIMIT ?3",
            )
            .map_err(db_err)?;
        let rows = stmt
            .query_map(
                params![
                    to_sql_id(id),
                    i64::try_from(after_seq).unwrap_or(i64::MAX),
                    i64::from(limit)
                ],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)),
            )
            .map_err(db_err)?;
        let mut raws: Vec<(i64, String, Vec<u8>, i64)> = Vec::new();
        let mut bytes = 0usize;
        for row in rows {
            let row: (i64, String, Vec<u8>, i64) = row.map_err(db_err)?;
            bytes += row.2.len();
            raws.push(row);
            if bytes >= max_bytes {
                break;
            }
        }
        drop(stmt);
        drop(conn);
        raws.into_iter()
            .map(|(seq, kind, data, v)| {
                let data = match kind.as_str() {
                    "step" => EventData::Step(decode(v, &data, "step record")?),
                    "replan" => EventData::Replan(Box::new(decode(v, &data, "replan record")?)),
                    "end" => EventData::End(decode(v, &data, "end event")?),
                    other => return Err(corrupt("event kind", other)),
                };
                Ok(Event {
                    seq: seq as u64,
                    data,
                })
            })
            .collect()
    }

    /// `(v, data)` of the rows `sql` selects (`SELECT v, data ...`).
    fn kind_data(
        &self,
        sql: &str,
        params: impl rusqlite::Params,
    ) -> Result<Vec<(i64, Vec<u8>)>, StoreError> {
        let conn = self.reader();
        let mut stmt = conn.prepare_cached(sql).map_err(db_err)?;
        stmt.query_map(params, |r| Ok((r.get(0)?, r.get(1)?)))
            .map_err(db_err)?
            .collect::<Result<_, _>>()
            .map_err(db_err)
    }

    pub(super) fn steps(
        &self,
        id: RunId,
        from_s: f64,
        to_s: f64,
        page: StepsPage,
    ) -> Result<Vec<(u64, StepRecord)>, StoreError> {
        let rows: Vec<(i64, i64, Vec<u8>)> = {
            let conn = self.reader();
            let mut stmt = conn
                .prepare_cached(
                    "SELECT seq, v, data FROM events WHERE run_id = ?1 AND seq > ?2 \
                     AND seq <= ?3 AND kind = 'step' AND t_s >= ?4 AND t_s <= ?5 \
                     ORDER BY seq LIMIT ?6",
                )
                .map_err(db_err)?;
            let rows = stmt
                .query_map(
                    params![
                        to_sql_id(id),
                        to_sql_id(page.after_seq),
                        to_sql_id(page.max_seq),
                        from_s,
                        to_s,
                        i64::from(page.limit)
                    ],
                    |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
                )
                .map_err(db_err)?;
            let mut out = Vec::new();
            let mut bytes = 0usize;
            for row in rows {
                let row: (i64, i64, Vec<u8>) = row.map_err(db_err)?;
                bytes = bytes.saturating_add(row.2.len());
                out.push(row);
                if bytes >= page.max_bytes {
                    break;
                }
            }
            out
        };
        rows.iter()
            .map(|(seq, v, d)| Ok((*seq as u64, decode(*v, d, "step record")?)))
            .collect()
    }

    pub(super) fn count_steps(
        &self,
        id: RunId,
        from_s: f64,
        to_s: f64,
        max_seq: u64,
    ) -> Result<u64, StoreError> {
        let conn = self.reader();
        let n: i64 = conn
            .query_row(
                "SELECT count(*) FROM events WHERE run_id = ?1 AND seq <= ?2 AND kind = 'step' \
                 AND t_s >= ?3 AND t_s <= ?4",
                params![to_sql_id(id), to_sql_id(max_seq), from_s, to_s],
                |r| r.get(0),
            )
            .map_err(db_err)?;
        Ok(n.max(0) as u64)
    }

    pub(super) fn step_nearest(
        &self,
        id: RunId,
        t_s: f64,
    ) -> Result<Option<StepRecord>, StoreError> {
        let rows = self.kind_data(
            "SELECT v, data FROM events WHERE run_id = ?1 AND kind = 'step' \
             ORDER BY abs(t_s - ?2), t_s LIMIT 1",
            params![to_sql_id(id), t_s],
        )?;
        rows.first()
            .map(|(v, d)| decode(*v, d, "step record"))
            .transpose()
    }

    pub(super) fn replans(&self, id: RunId) -> Result<Vec<ReplanRecord>, StoreError> {
        let rows = self.kind_data(
            "SELECT v, data FROM events WHERE run_id = ?1 AND kind = 'replan' ORDER BY seq",
            params![to_sql_id(id)],
        )?;
        rows.iter()
            .map(|(v, d)| decode(*v, d, "replan record"))
            .collect()
    }

    pub(super) fn replan(&self, id: RunId, index: u32) -> Result<Option<ReplanRecord>, StoreError> {
        let rows = self.kind_data(
            "SELECT v, data FROM events WHERE run_id = ?1 AND kind = 'replan' AND num = ?2",
            params![to_sql_id(id), i64::from(index)],
        )?;
        rows.first()
            .map(|(v, d)| decode(*v, d, "replan record"))
            .transpose()
    }

    pub(super) fn sources(&self, id: RunId) -> Result<Option<RunSources>, StoreError> {
        let conn = self.reader();
        let head: Option<(String, String, Option<String>)> = conn
            .query_row(
                "SELECT scenario_file, scenario_text, overrides FROM runs WHERE id = ?1 \
                 AND status != 'deleted'",
                [to_sql_id(id)],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            )
            .optional()
            .map_err(db_err)?;
        let Some((scenario_file, scenario_text, overrides)) = head else {
            return Ok(None);
        };
        let overrides = match overrides {
            Some(json) => serde_json::from_str(&json).map_err(|e| corrupt("overrides", e))?,
            None => Vec::new(),
        };
        let mut stmt = conn
            .prepare_cached("SELECT name, text FROM sources WHERE run_id = ?1 ORDER BY idx")
            .map_err(db_err)?;
        let stakeholders = stmt
            .query_map([to_sql_id(id)], |r| {
                Ok(Source::new(r.get::<_, String>(0)?, r.get::<_, String>(1)?))
            })
            .map_err(db_err)?
            .collect::<Result<_, _>>()
            .map_err(db_err)?;
        Ok(Some(RunSources {
            scenario_file,
            scenario_text,
            stakeholders,
            overrides,
        }))
    }
}

/// Appends `end` after event `last_seq` and closes the run with its status.
fn close_run(
    tx: &rusqlite::Transaction<'_>,
    id: i64,
    last_seq: i64,
    end: &RunEnd,
    now_ms: i64,
) -> Result<(), StoreError> {
    tx.execute(
        "INSERT INTO events (run_id, seq, kind, t_s, num, data, v) \
         VALUES (?1, ?2, 'end', NULL, NULL, ?3, ?4)",
        params![id, last_seq + 1, encode(end, "end event")?, RECORD_VERSION],
    )
    .map_err(db_err)?;
    tx.execute(
        "UPDATE runs SET status = ?2, detail = ?3, last_seq = ?4, updated_ms = ?5 WHERE id = ?1",
        params![id, end.status.as_str(), end.detail, last_seq + 1, now_ms],
    )
    .map_err(db_err)?;
    Ok(())
}

fn migrate(conn: &Connection) -> Result<(), StoreError> {
    let version: i64 = conn
        .pragma_query_value(None, "user_version", |r| r.get(0))
        .map_err(db_err)?;
    if version == SCHEMA_VERSION {
        // Up to date: nothing to write (a restart on a full disk must not need a page).
        return Ok(());
    }
    if version == 0 {
        let tables: i64 = conn
            .query_row("SELECT count(*) FROM sqlite_master", [], |r| r.get(0))
            .map_err(db_err)?;
        if tables == 0 {
            // A new database: free pages go back to the file system (runs are deleted).
            conn.pragma_update(None, "auto_vacuum", "INCREMENTAL")
                .map_err(db_err)?;
        }
    }
    if version > SCHEMA_VERSION {
        return Err(StoreError::Schema(format!(
            "the database has schema version {version}; this build reads versions up to \
             {SCHEMA_VERSION} (a newer build wrote it; use that build or another file)"
        )));
    }
    // Each step takes a database of one version to the next (0: a new one, made whole by
    // SCHEMA below), all in one transaction.
    let mut steps = String::from("BEGIN;");
    let first = if version == 0 {
        SCHEMA_VERSION
    } else {
        version
    };
    for from in first..SCHEMA_VERSION {
        steps.push_str(match from {
            // Schema 1 stored records without their version: they are version 1.
            1 => {
                "ALTER TABLE events ADD COLUMN v INTEGER NOT NULL DEFAULT 1;
                  ALTER TABLE runs ADD COLUMN summary_v INTEGER;
                  UPDATE runs SET summary_v = 1 WHERE summary IS NOT NULL;"
            }
            // Runs before schema 3 had no overrides (NULL).
            2 => "ALTER TABLE runs ADD COLUMN overrides TEXT;",
            // Runs before schema 4 were run by the one process that had the file.
            _ => {
                "ALTER TABLE runs ADD COLUMN owner TEXT;
                  ALTER TABLE runs ADD COLUMN cancel_requested INTEGER NOT NULL DEFAULT 0;"
            }
        });
    }
    steps.push_str(SCHEMA);
    steps.push_str(&format!("PRAGMA user_version = {SCHEMA_VERSION}; COMMIT;"));
    conn.execute_batch(&steps).map_err(db_err)
}

/// A `runs` row as SQLite returns it, before its text columns are decoded.
fn raw_run(r: &Row<'_>) -> rusqlite::Result<RawRun> {
    Ok(RawRun {
        id: r.get(0)?,
        status: r.get(1)?,
        mode: r.get(2)?,
        pace: r.get(3)?,
        created_ms: r.get(4)?,
        updated_ms: r.get(5)?,
        scenario_name: r.get(6)?,
        scenario_file: r.get(7)?,
        default_stakeholders: r.get(8)?,
        stakeholders: r.get(9)?,
        dt_s: r.get(10)?,
        last_seq: r.get(11)?,
        steps: r.get(12)?,
        replans: r.get(13)?,
        last_t_s: r.get(14)?,
        summary: r.get(15)?,
        detail: r.get(16)?,
        summary_v: r.get(17)?,
        owner: r.get(18)?,
    })
}
