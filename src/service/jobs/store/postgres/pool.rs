//! A small pool of synchronous PostgreSQL connections for [`super::PgStore`].
//!
//! The store's calls run on tokio's blocking threads (like the SQLite store's), so a
//! synchronous client fits them: each call takes a connection, runs its statements and puts
//! the connection back. At most [`Pool::max_open`] connections are open at once; a caller
//! waits up to [`WAIT`] for one, then fails (a 503 `store-unavailable`, never a hang).
//!
//! Each connection keeps the statements prepared on it, by their SQL text: `postgres` prepares
//! a statement given as text again at every call (a round trip of its own), so the lent
//! connection's and its transaction's `execute` / `query*` take the text and prepare it only
//! the first time this connection runs it ([`Statements`]).

use std::collections::HashMap;
use std::ops::{Deref, DerefMut};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

use postgres::types::ToSql;
use postgres::{Client, Config, NoTls, Row, Statement, Transaction};

use super::super::StoreError;

/// How long a call waits for a free connection before it fails.
const WAIT: Duration = Duration::from_secs(10);

/// How long connecting may take when the URL does not say (`connect_timeout`).
const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// The longest one statement may run (`statement_timeout`, in milliseconds): a result is
/// written in 1 MiB chunks, one statement each, so every statement is short.
const STATEMENT_TIMEOUT_MS: u32 = 60_000;

/// Open connections: the idle ones, and how many exist in all (idle and lent).
struct Connections {
    idle: Vec<Connection>,
    open: usize,
}

/// One open connection and the statements prepared on it.
struct Connection {
    client: Client,
    statements: Statements,
}

/// The statements prepared on one connection, by their SQL text. A prepared statement lasts
/// as long as its connection (a rollback does not drop it), so each text is prepared once.
#[derive(Default)]
pub(super) struct Statements(HashMap<String, Statement>);

impl Statements {
    /// `sql` prepared on `client`'s connection: the cached statement, else prepared now.
    fn get(
        &mut self,
        sql: &str,
        prepare: impl FnOnce(&str) -> Result<Statement, postgres::Error>,
    ) -> Result<Statement, postgres::Error> {
        if let Some(statement) = self.0.get(sql) {
            return Ok(statement.clone());
        }
        let statement = prepare(sql)?;
        self.0.insert(sql.to_string(), statement.clone());
        Ok(statement)
    }
}

/// The parameters of a statement, as `postgres` takes them.
type Params<'p> = [&'p (dyn ToSql + Sync)];

/// Connections to one database, opened on demand up to `max_open`.
pub(super) struct Pool {
    config: Config,
    max_open: usize,
    connections: Mutex<Connections>,
    returned: Condvar,
}

impl Pool {
    /// A pool for `url` (`postgres://user:password@host:port/database?…`, or the key=value
    /// form), with the connect and statement timeouts set; nothing is connected yet.
    pub(super) fn new(url: &str, max_open: usize) -> Result<Self, StoreError> {
        let mut config: Config = url.parse()?;
        if config.get_connect_timeout().is_none() {
            config.connect_timeout(CONNECT_TIMEOUT);
        }
        let options = format!(
            "{} -c statement_timeout={STATEMENT_TIMEOUT_MS}",
            config.get_options().unwrap_or_default()
        );
        config.options(options.trim_start());
        if config.get_application_name().is_none() {
            config.application_name("beltrami");
        }
        Ok(Self {
            config,
            max_open,
            connections: Mutex::new(Connections {
                idle: Vec::new(),
                open: 0,
            }),
            returned: Condvar::new(),
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Connections> {
        self.connections.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// An idle connection, a new one while fewer than `max_open` exist, else the next one
    /// returned within [`WAIT`]. A connection the server closed is dropped, not lent.
    pub(super) fn get(&self) -> Result<Pooled<'_>, StoreError> {
        let mut connections = self.lock();
        loop {
            if let Some(connection) = connections.idle.pop() {
                if connection.client.is_closed() {
                    connections.open -= 1;
                    continue;
                }
                return Ok(Pooled {
                    pool: self,
                    connection: Some(connection),
                });
            }
            if connections.open < self.max_open {
                connections.open += 1;
                drop(connections);
                return match self.config.connect(NoTls) {
                    Ok(client) => Ok(Pooled {
                        pool: self,
                        connection: Some(Connection {
                            client,
                            statements: Statements::default(),
                        }),
                    }),
                    Err(e) => {
                        self.lock().open -= 1;
                        self.returned.notify_one();
                        Err(e.into())
                    }
                };
            }
            let (guard, waited) = self
                .returned
                .wait_timeout(connections, WAIT)
                .unwrap_or_else(|e| e.into_inner());
            connections = guard;
            if waited.timed_out()
                && connections.idle.is_empty()
                && connections.open >= self.max_open
            {
                return Err(StoreError::Busy(WAIT));
            }
        }
    }

    /// A connection of its own, outside the pool (the one that listens for notifications).
    pub(super) fn connect_dedicated(&self) -> Result<Client, StoreError> {
        Ok(self.config.connect(NoTls)?)
    }

    fn put_back(&self, connection: Connection) {
        let mut connections = self.lock();
        if connection.client.is_closed() {
            connections.open -= 1;
        } else {
            connections.idle.push(connection);
        }
        drop(connections);
        self.returned.notify_one();
    }
}

/// A connection lent by a [`Pool`], returned to it when dropped. Its `execute` and `query*`
/// run statements prepared once on this connection; the rest is the [`Client`]'s.
pub(super) struct Pooled<'a> {
    pool: &'a Pool,
    connection: Option<Connection>,
}

impl Pooled<'_> {
    fn connection(&mut self) -> &mut Connection {
        self.connection.as_mut().expect("a lent connection")
    }

    /// `sql` prepared on this connection (once).
    fn prepared(&mut self, sql: &str) -> Result<Statement, postgres::Error> {
        let Connection { client, statements } = self.connection();
        statements.get(sql, |sql| client.prepare(sql))
    }

    /// [`Client::execute`] of `sql`, prepared once on this connection.
    pub(super) fn execute(&mut self, sql: &str, params: &Params) -> Result<u64, postgres::Error> {
        let statement = self.prepared(sql)?;
        self.connection().client.execute(&statement, params)
    }

    /// [`Client::query`] of `sql`, prepared once on this connection.
    pub(super) fn query(
        &mut self,
        sql: &str,
        params: &Params,
    ) -> Result<Vec<Row>, postgres::Error> {
        let statement = self.prepared(sql)?;
        self.connection().client.query(&statement, params)
    }

    /// [`Client::query_opt`] of `sql`, prepared once on this connection.
    pub(super) fn query_opt(
        &mut self,
        sql: &str,
        params: &Params,
    ) -> Result<Option<Row>, postgres::Error> {
        let statement = self.prepared(sql)?;
        self.connection().client.query_opt(&statement, params)
    }

    /// [`Client::query_one`] of `sql`, prepared once on this connection.
    pub(super) fn query_one(&mut self, sql: &str, params: &Params) -> Result<Row, postgres::Error> {
        let statement = self.prepared(sql)?;
        self.connection().client.query_one(&statement, params)
    }

    /// A transaction on this connection whose statements are prepared once, as the
    /// connection's are.
    pub(super) fn transaction(&mut self) -> Result<PooledTransaction<'_>, postgres::Error> {
        let Connection { client, statements } = self.connection();
        Ok(PooledTransaction {
            transaction: client.transaction()?,
            statements,
        })
    }
}

impl Deref for Pooled<'_> {
    type Target = Client;

    fn deref(&self) -> &Client {
        &self.connection.as_ref().expect("a lent connection").client
    }
}

impl DerefMut for Pooled<'_> {
    fn deref_mut(&mut self) -> &mut Client {
        &mut self.connection().client
    }
}

impl Drop for Pooled<'_> {
    fn drop(&mut self) {
        if let Some(connection) = self.connection.take() {
            self.pool.put_back(connection);
        }
    }
}

/// A transaction on a lent connection: its `execute` and `query*` run statements prepared
/// once on the connection; dropped without [`Self::commit`], it rolls back.
pub(super) struct PooledTransaction<'a> {
    transaction: Transaction<'a>,
    statements: &'a mut Statements,
}

impl PooledTransaction<'_> {
    /// `sql` prepared on this transaction's connection (once).
    fn prepared(&mut self, sql: &str) -> Result<Statement, postgres::Error> {
        let Self {
            transaction,
            statements,
        } = self;
        statements.get(sql, |sql| transaction.prepare(sql))
    }

    /// [`Transaction::execute`] of `sql`, prepared once on the connection.
    pub(super) fn execute(&mut self, sql: &str, params: &Params) -> Result<u64, postgres::Error> {
        let statement = self.prepared(sql)?;
        self.transaction.execute(&statement, params)
    }

    /// [`Transaction::query`] of `sql`, prepared once on the connection.
    pub(super) fn query(
        &mut self,
        sql: &str,
        params: &Params,
    ) -> Result<Vec<Row>, postgres::Error> {
        let statement = self.prepared(sql)?;
        self.transaction.query(&statement, params)
    }

    /// [`Transaction::query_one`] of `sql`, prepared once on the connection.
    pub(super) fn query_one(&mut self, sql: &str, params: &Params) -> Result<Row, postgres::Error> {
        let statement = self.prepared(sql)?;
        self.transaction.query_one(&statement, params)
    }

    /// [`Transaction::batch_execute`]: statements as text, unprepared and without parameters.
    pub(super) fn batch_execute(&mut self, sql: &str) -> Result<(), postgres::Error> {
        self.transaction.batch_execute(sql)
    }

    pub(super) fn commit(self) -> Result<(), postgres::Error> {
        self.transaction.commit()
    }
}

impl Drop for Pool {
    /// Closes the idle connections on a thread of their own: each owns a small tokio runtime,
    /// which must not be dropped on a runtime thread (the last owner of the store may be one).
    fn drop(&mut self) {
        let idle = std::mem::take(&mut self.lock().idle);
        if !idle.is_empty() {
            std::thread::spawn(move || drop(idle));
        }
    }
}
