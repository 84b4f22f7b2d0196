//! For tests, this crate's and the workspace's: a throw-away PostgreSQL database on the
//! server that `REASONABLE_TEST_POSTGRES` names (`bash scripts/services.sh start` runs one on
//! loopback and prints the variable; `scripts/test.sh` sets it).

use std::sync::atomic::{AtomicU64, Ordering};

/// An empty database, dropped with this value.
#[derive(Debug)]
pub struct TestDatabase {
    /// Its connection URL (`--db`).
    pub url: String,
    admin: String,
    name: String,
}

/// Whether a missing tool or service must fail a test instead of skipping it (`.ci/run`).
pub fn tools_required() -> bool {
    std::env::var_os("REASONABLE_REQUIRE_TOOLS").is_some_and(|v| v == "1")
}

/// Runs `statement` on `url`'s database, on a thread of its own (callers may be async).
fn execute(url: &str, statement: &str) -> Result<(), String> {
    query(url, statement, false).map(|_| ())
}

/// `statement` on `url`'s database; with `one_value`, the first column of its one row.
fn query(url: &str, statement: &str, one_value: bool) -> Result<i64, String> {
    let (url, statement) = (url.to_owned(), statement.to_owned());
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| e.to_string())?;
        rt.block_on(async {
            let (client, connection) = tokio_postgres::connect(&url, tokio_postgres::NoTls)
                .await
                .map_err(|e| format!("cannot connect to {url}: {e}"))?;
            let driver = tokio::spawn(connection);
            let done = if one_value {
                client
                    .query_one(&statement, &[])
                    .await
                    .and_then(|row| row.try_get::<_, i64>(0))
                    .map_err(|e| format!("{statement}: {e}"))
            } else {
                client
                    .batch_execute(&statement)
                    .await
                    .map(|()| 0)
                    .map_err(|e| format!("{statement}: {e}"))
            };
            drop(client);
            let _ = driver.await;
            done
        })
    })
    .join()
    .map_err(|_| "the database thread panicked".to_owned())?
}

impl TestDatabase {
    /// A new database for `test`, or `None` with a "skipped" line when
    /// `REASONABLE_TEST_POSTGRES` is not set (a failure under `REASONABLE_REQUIRE_TOOLS=1`).
    ///
    /// # Panics
    /// When the server named cannot make the database (a test must not pass without it).
    pub fn create(test: &str) -> Option<TestDatabase> {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let Some(admin) = std::env::var("REASONABLE_TEST_POSTGRES")
            .ok()
            .filter(|u| !u.is_empty())
        else {
            let message = format!(
                "{test} (PostgreSQL): skipped, REASONABLE_TEST_POSTGRES is not set (`bash \
                 scripts/services.sh start` runs a server and prints it)"
            );
            assert!(
                !tools_required(),
                "{message}; REASONABLE_REQUIRE_TOOLS=1 requires it"
            );
            eprintln!("{message}");
            return None;
        };
        let tag: String = test
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() {
                    c.to_ascii_lowercase()
                } else {
                    '_'
                }
            })
            .take(30)
            .collect();
        let name = format!(
            "t{}_{}_{tag}",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed)
        );
        if let Err(e) = execute(&admin, &format!("CREATE DATABASE {name}")) {
            panic!("{test}: cannot make a PostgreSQL database: {e}");
        }
        let (base, query) = match admin.split_once('?') {
            Some((b, q)) => (b, format!("?{q}")),
            None => (admin.as_str(), String::new()),
        };
        let server = base.rsplit_once('/').map_or(base, |(s, _)| s);
        Some(TestDatabase {
            url: format!("{server}/{name}{query}"),
            admin,
            name,
        })
    }
}

impl TestDatabase {
    /// Runs SQL statements on this database.
    ///
    /// # Errors
    /// The server's, as text.
    pub fn execute(&self, statements: &str) -> Result<(), String> {
        execute(&self.url, statements)
    }

    /// The database's size on the server's disk, bytes.
    ///
    /// # Errors
    /// The server's, as text.
    pub fn size_bytes(&self) -> Result<u64, String> {
        query(
            &self.url,
            "SELECT pg_database_size(current_database())",
            true,
        )
        .map(|n| n.max(0) as u64)
    }
}

impl Drop for TestDatabase {
    fn drop(&mut self) {
        // Whoever still holds a connection (a killed replica's) is let go.
        let drop = format!("DROP DATABASE IF EXISTS {} WITH (FORCE)", self.name);
        if let Err(e) = execute(&self.admin, &drop) {
            eprintln!("cannot drop the test database {}: {e}", self.name);
        }
    }
}
