//! A small pool of synchronous PostgreSQL connections for [`super::PgStore`].
//!
//! The store's calls run on tokio's blocking threads (like the SQLite store's), so a
//! synchronous client fits them: each call takes a connection, runs its statements and puts
//! the connection back. At most [`Pool::max_open`] connections are open at once; a caller
//! waits up to [`WAIT`] for one, then fails (a 503 `store-unavailable`, never a hang).

use std::ops::{Deref, DerefMut};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

use postgres::{Client, Config, NoTls};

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
    idle: Vec<Client>,
    open: usize,
}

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
            if let Some(client) = connections.idle.pop() {
                if client.is_closed() {
                    connections.open -= 1;
                    continue;
                }
                return Ok(Pooled {
                    pool: self,
                    client: Some(client),
                });
            }
            if connections.open < self.max_open {
                connections.open += 1;
                drop(connections);
                return match self.config.connect(NoTls) {
                    Ok(client) => Ok(Pooled {
                        pool: self,
                        client: Some(client),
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

    fn put_back(&self, client: Client) {
        let mut connections = self.lock();
        if client.is_closed() {
            connections.open -= 1;
        } else {
            connections.idle.push(client);
        }
        drop(connections);
        self.returned.notify_one();
    }
}

/// A connection lent by a [`Pool`], returned to it when dropped.
pub(super) struct Pooled<'a> {
    pool: &'a Pool,
    client: Option<Client>,
}

impl Deref for Pooled<'_> {
    type Target = Client;

    fn deref(&self) -> &Client {
        self.client.as_ref().expect("a lent connection")
    }
}

impl DerefMut for Pooled<'_> {
    fn deref_mut(&mut self) -> &mut Client {
        self.client.as_mut().expect("a lent connection")
    }
}

impl Drop for Pooled<'_> {
    fn drop(&mut self) {
        if let Some(client) = self.client.take() {
            self.pool.put_back(client);
        }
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
