//! A small pool of synchronous PostgreSQL connections for [`super::PgStore`].
//!
//! The store's calls run on tokio's blocking threads (like the SQLite store's), so a
//! synchronous client fits them: each call takes a connection, runs its statements and puts
//! the connection back. At most [`Pool::max_open`] connections are open at once; a caller
//! waits up to [`WAIT`] for one, then fails (a 503 `store-unavailable`, never a hang).
//!
//! Each connection keeps the statements prepared on it, by their SQL text: `postgres` prepares
//! a statement given as text again at every call (a round trip of its own), so the lent
//! connection's and its transaction's `execute` / `query*` ([`Prepared`]) take the text and
//! prepare it only the first time this connection runs it ([`Statements`]).

use std::collections::HashMap;
use std::sync::{Condvar, Mutex};
use std::time::Duration;

use postgres::types::ToSql;
use postgres::{Client, Config, GenericClient, NoTls, Row, Statement, Transaction};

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

/// Runs statements prepared once per connection, by their SQL text: a lent connection
/// ([`Pooled`]) or a transaction on one ([`PooledTransaction`]).
pub(super) trait Prepared {
    type Client: GenericClient;

    /// The client to run statements on and the statements prepared on its connection.
    fn parts(&mut self) -> (&mut Self::Client, &mut Statements);

    /// `sql` prepared on this connection (once).
    fn prepared(&mut self, sql: &str) -> Result<Statement, postgres::Error> {
        let (client, statements) = self.parts();
        statements.get(sql, |sql| client.prepare(sql))
    }

    /// [`GenericClient::execute`] of `sql`, prepared once on the connection.
    fn execute(&mut self, sql: &str, params: &Params) -> Result<u64, postgres::Error> {
        let statement = self.prepared(sql)?;
        self.parts().0.execute(&statement, params)
    }

    /// [`GenericClient::query`] of `sql`, prepared once on the connection.
    fn query(&mut self, sql: &str, params: &Params) -> Result<Vec<Row>, postgres::Error> {
        let statement = self.prepared(sql)?;
        self.parts().0.query(&statement, params)
    }

    /// [`GenericClient::query_opt`] of `sql`, prepared once on the connection.
    fn query_opt(&mut self, sql: &str, params: &Params) -> Result<Option<Row>, postgres::Error> {
        let statement = self.prepared(sql)?;
        self.parts().0.query_opt(&statement, params)
    }

    /// [`GenericClient::query_one`] of `sql`, prepared once on the connection.
    fn query_one(&mut self, sql: &str, params: &Params) -> Result<Row, postgres::Error> {
        let statement = self.prepared(sql)?;
        self.parts().0.query_one(&statement, params)
    }
}

/// A connection lent by a [`Pool`], returned to it when dropped. Its statements run
/// prepared once ([`Prepared`]); [`Self::client`] is the connection itself.
pub(super) struct Pooled<'a> {
    pool: &'a Pool,
    connection: Option<Connection>,
}

impl Pooled<'_> {
    fn connection(&mut self) -> &mut Connection {
        self.connection.as_mut().expect("a lent connection")
    }

    /// The connection's client, for what runs unprepared (migrations, simple queries).
    pub(super) fn client(&mut self) -> &mut Client {
        &mut self.connection().client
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

impl Prepared for Pooled<'_> {
    type Client = Client;

    fn parts(&mut self) -> (&mut Client, &mut Statements) {
        let Connection { client, statements } = self.connection();
        (client, statements)
    }
}

impl Drop for Pooled<'_> {
    fn drop(&mut self) {
        if let Some(connection) = self.connection.take() {
            self.pool.put_back(connection);
        }
    }
}

/// A transaction on a lent connection, its statements prepared once on the connection
/// ([`Prepared`]); dropped without [`Self::commit`], it rolls back.
pub(super) struct PooledTransaction<'a> {
    transaction: Transaction<'a>,
    statements: &'a mut Statements,
}

impl PooledTransaction<'_> {
    pub(super) fn commit(self) -> Result<(), postgres::Error> {
        self.transaction.commit()
    }
}

impl<'a> Prepared for PooledTransaction<'a> {
    type Client = Transaction<'a>;

    fn parts(&mut self) -> (&mut Transaction<'a>, &mut Statements) {
        (&mut self.transaction, &mut *self.statements)
    }
}
