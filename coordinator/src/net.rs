//! The accept loop: HTTP/1.1 over hyper with every connection bounded, so no client — with or
//! without a token — can hold the coordinator's sockets or file descriptors.
//!
//! - A request's head must arrive within [`ConnLimits::header_read_timeout`] of the connection
//!   opening or of the previous response (hyper's timer), and within
//!   [`ConnLimits::max_header_bytes`].
//! - A connection with no request in flight for [`ConnLimits::idle_timeout`] is closed.
//! - At most [`ConnLimits::max_connections`] are open. A new connection beyond that closes the
//!   connection that has been idle longest (a slowloris head counts as idle: no request has
//!   reached a handler), so an attacker's idle sockets make room for real requests instead of
//!   locking them out; when every connection is busy the newcomer gets a 503 and is closed.
//! - An accept error (EMFILE, ENFILE, ENOBUFS, a connection reset before it was accepted) never
//!   stops the loop: it frees an idle connection when descriptors ran out and goes on.
//!
//! Bodies are bounded by `guard::read_body_within` (time and size), requests in flight by
//! `guard::limit_in_flight`.

use std::collections::HashMap;
use std::future::Future;
use std::io;
use std::pin::pin;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::Router;
use hyper::server::conn::http1;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::io::AsyncWriteExt as _;
use tokio::net::TcpListener;
use tokio::sync::{watch, Notify};
use tokio::task::JoinSet;
use tower::ServiceExt as _;

/// Bounds of the connections (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConnLimits {
    pub max_connections: usize,
    pub header_read_timeout: Duration,
    pub idle_timeout: Duration,
    pub max_header_bytes: usize,
    /// How long a shutdown waits for requests in flight (a long-polled claim answers within 30 s).
    pub shutdown_grace: Duration,
}

/// Connections allowed by default, where the descriptor limit allows as many.
pub const DEFAULT_MAX_CONNECTIONS: usize = 4_096;

/// Descriptors kept for everything but client connections: the database, the listener,
/// refusals being written, files.
const RESERVED_FDS: u64 = 128;

/// Refusals (503 to a connection over the cap) being written at once; beyond, a connection is
/// closed without an answer.
const MAX_REFUSING: usize = 64;

impl Default for ConnLimits {
    fn default() -> Self {
        ConnLimits {
            max_connections: DEFAULT_MAX_CONNECTIONS,
            header_read_timeout: Duration::from_secs(10),
            idle_timeout: Duration::from_secs(60),
            max_header_bytes: 64 << 10,
            shutdown_grace: Duration::from_secs(35),
        }
    }
}

impl ConnLimits {
    /// `max_connections` lowered to what the process's descriptor limit leaves, after raising
    /// the soft limit to the hard one (as most servers do at start).
    pub fn fitted_to_descriptors(mut self) -> ConnLimits {
        if let Some(fds) = descriptor_limit() {
            let fit = fds.saturating_sub(RESERVED_FDS).max(16);
            self.max_connections = self.max_connections.min(fit as usize);
        }
        self
    }
}

/// The soft limit of open descriptors, raised to the hard limit first where it is lower.
#[cfg(unix)]
fn descriptor_limit() -> Option<u64> {
    use rustix::process::{getrlimit, setrlimit, Resource};
    let limit = getrlimit(Resource::Nofile);
    let mut soft = limit.current;
    if let (Some(current), Some(max)) = (limit.current, limit.maximum) {
        if current < max {
            let raised = rustix::process::Rlimit {
                current: Some(max),
                maximum: Some(max),
            };
            if setrlimit(Resource::Nofile, raised).is_ok() {
                soft = Some(max);
            }
        }
    }
    soft
}

#[cfg(not(unix))]
fn descriptor_limit() -> Option<u64> {
    None
}

/// What the loop counts, for `/metrics` and the tests.
#[derive(Debug, Default)]
pub struct ConnStats {
    pub open: AtomicUsize,
    pub accepted: AtomicU64,
    /// Idle connections closed to make room for a new one, or because descriptors ran out.
    pub evicted: AtomicU64,
    /// Connections answered 503 because every open one was busy.
    pub refused: AtomicU64,
    /// Connections closed after `idle_timeout` without a request.
    pub idle_closed: AtomicU64,
    pub accept_errors: AtomicU64,
}

/// One open connection.
#[derive(Debug)]
struct Conn {
    in_flight: AtomicUsize,
    /// When its last request ended (or it opened), ms since the loop started.
    idle_since_ms: AtomicU64,
    close: Notify,
}

#[derive(Debug)]
struct Registry {
    started: Instant,
    conns: Mutex<HashMap<u64, Arc<Conn>>>,
    stats: Arc<ConnStats>,
}

impl Registry {
    fn now_ms(&self) -> u64 {
        u64::try_from(self.started.elapsed().as_millis()).unwrap_or(u64::MAX)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<u64, Arc<Conn>>> {
        self.conns
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn add(&self, id: u64) -> Arc<Conn> {
        let conn = Arc::new(Conn {
            in_flight: AtomicUsize::new(0),
            idle_since_ms: AtomicU64::new(self.now_ms()),
            close: Notify::new(),
        });
        let mut conns = self.lock();
        conns.insert(id, Arc::clone(&conn));
        self.stats.open.store(conns.len(), Ordering::Relaxed);
        conn
    }

    fn remove(&self, id: u64) {
        let mut conns = self.lock();
        conns.remove(&id);
        self.stats.open.store(conns.len(), Ordering::Relaxed);
    }

    fn len(&self) -> usize {
        self.lock().len()
    }

    /// Closes the connection idle longest (none in flight); false when every one is busy.
    fn evict_idle(&self) -> bool {
        let mut conns = self.lock();
        let oldest = conns
            .iter()
            .filter(|(_, c)| c.in_flight.load(Ordering::Acquire) == 0)
            .min_by_key(|(_, c)| c.idle_since_ms.load(Ordering::Relaxed))
            .map(|(id, _)| *id);
        let Some(id) = oldest else {
            return false;
        };
        if let Some(conn) = conns.remove(&id) {
            conn.close.notify_one();
        }
        self.stats.open.store(conns.len(), Ordering::Relaxed);
        self.stats.evicted.fetch_add(1, Ordering::Relaxed);
        true
    }
}

/// A request in flight on a connection; its end makes the connection idle again.
struct InFlight {
    conn: Arc<Conn>,
    registry: Arc<Registry>,
}

impl InFlight {
    fn enter(conn: &Arc<Conn>, registry: &Arc<Registry>) -> InFlight {
        conn.in_flight.fetch_add(1, Ordering::AcqRel);
        InFlight {
            conn: Arc::clone(conn),
            registry: Arc::clone(registry),
        }
    }
}

impl Drop for InFlight {
    fn drop(&mut self) {
        self.conn
            .idle_since_ms
            .store(self.registry.now_ms(), Ordering::Relaxed);
        self.conn.in_flight.fetch_sub(1, Ordering::AcqRel);
    }
}

/// Serves `router` on `listener` until `shutdown` resolves, then lets requests in flight end
/// within `limits.shutdown_grace`.
pub async fn serve(
    listener: TcpListener,
    router: Router,
    limits: ConnLimits,
    stats: Arc<ConnStats>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> io::Result<()> {
    let registry = Arc::new(Registry {
        started: Instant::now(),
        conns: Mutex::new(HashMap::new()),
        stats,
    });
    let (stop_tx, stop_rx) = watch::channel(false);
    let refusing = Arc::new(AtomicUsize::new(0));
    let mut tasks = JoinSet::new();
    let mut shutdown = pin!(shutdown);
    let mut next_id = 0u64;
    loop {
        while tasks.try_join_next().is_some() {}
        let accepted = tokio::select! {
            a = listener.accept() => a,
            () = &mut shutdown => break,
        };
        let stream = match accepted {
            Ok((stream, _peer)) => stream,
            Err(e) => {
                registry.stats.accept_errors.fetch_add(1, Ordering::Relaxed);
                if out_of_descriptors(&e) {
                    // Free one so the next real request finds room, and do not spin.
                    registry.evict_idle();
                    tracing::warn!(error = %e, "accept: out of descriptors; closed the connection idle longest");
                    tokio::time::sleep(Duration::from_millis(10)).await;
                } else if !is_connection_error(&e) {
                    tracing::warn!(error = %e, "accept");
                    tokio::time::sleep(Duration::from_millis(10)).await;
                }
                continue;
            }
        };
        registry.stats.accepted.fetch_add(1, Ordering::Relaxed);
        if registry.len() >= limits.max_connections && !registry.evict_idle() {
            registry.stats.refused.fetch_add(1, Ordering::Relaxed);
            if refusing.load(Ordering::Relaxed) < MAX_REFUSING {
                refusing.fetch_add(1, Ordering::Relaxed);
                let refusing = Arc::clone(&refusing);
                tasks.spawn(async move {
                    refuse(stream, limits.max_connections).await;
                    refusing.fetch_sub(1, Ordering::Relaxed);
                });
            }
            continue;
        }
        let _ = stream.set_nodelay(true);
        next_id += 1;
        let conn = registry.add(next_id);
        tasks.spawn(serve_connection(
            stream,
            router.clone(),
            next_id,
            conn,
            Arc::clone(&registry),
            limits,
            stop_rx.clone(),
        ));
    }
    drop(listener);
    let _ = stop_tx.send(true);
    let drained = tokio::time::timeout(limits.shutdown_grace, async {
        while tasks.join_next().await.is_some() {}
    })
    .await;
    if drained.is_err() {
        tasks.abort_all();
    }
    Ok(())
}

/// EMFILE, ENFILE, ENOBUFS, ENOMEM: the process or the system ran out of something a
/// connection needs.
fn out_of_descriptors(e: &io::Error) -> bool {
    matches!(
        e.raw_os_error(),
        Some(libc::EMFILE | libc::ENFILE | libc::ENOBUFS | libc::ENOMEM)
    )
}

/// Errors of one connection that failed before it was accepted: nothing to do.
fn is_connection_error(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionRefused
            | io::ErrorKind::ConnectionAborted
            | io::ErrorKind::ConnectionReset
    )
}

/// A 503 to a connection over the cap, written within a second, then closed.
async fn refuse(mut stream: tokio::net::TcpStream, max: usize) {
    let body = serde_json::to_vec(&crate::error::problem(
        axum::http::StatusCode::SERVICE_UNAVAILABLE,
        format!(
            "the coordinator has its limit of {max} connections open, all of them busy; retry in \
             a second"
        ),
        None,
    ))
    .unwrap_or_default();
    let head = format!(
        "HTTP/1.1 503 Service Unavailable\r\ncontent-type: {}\r\nretry-after: 1\r\n\
         connection: close\r\ncontent-length: {}\r\n\r\n",
        crate::error::PROBLEM_JSON,
        body.len()
    );
    let _ = tokio::time::timeout(Duration::from_secs(1), async {
        stream.write_all(head.as_bytes()).await?;
        stream.write_all(&body).await?;
        stream.shutdown().await
    })
    .await;
}

async fn serve_connection(
    stream: tokio::net::TcpStream,
    router: Router,
    id: u64,
    conn: Arc<Conn>,
    registry: Arc<Registry>,
    limits: ConnLimits,
    mut stop: watch::Receiver<bool>,
) {
    let service = {
        let (conn, registry) = (Arc::clone(&conn), Arc::clone(&registry));
        hyper::service::service_fn(move |request: hyper::Request<hyper::body::Incoming>| {
            let guard = InFlight::enter(&conn, &registry);
            let answer = router.clone().oneshot(request.map(axum::body::Body::new));
            async move {
                let response = answer.await;
                drop(guard);
                response
            }
        })
    };
    let mut builder = http1::Builder::new();
    builder
        .timer(TokioTimer::new())
        .header_read_timeout(limits.header_read_timeout)
        .max_buf_size(limits.max_header_bytes.max(8192))
        .keep_alive(true);
    let connection = builder.serve_connection(TokioIo::new(stream), service);
    let mut connection = pin!(connection);
    let mut tick = tokio::time::interval(Duration::from_millis(500));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let idle_ms = u64::try_from(limits.idle_timeout.as_millis()).unwrap_or(u64::MAX);
    let mut closing = false;
    loop {
        tokio::select! {
            served = connection.as_mut() => {
                if let Err(e) = served {
                    tracing::debug!(error = %e, "connection ended");
                }
                break;
            }
            () = conn.close.notified() => break,
            changed = stop.changed(), if !closing => {
                let _ = changed;
                closing = true;
                connection.as_mut().graceful_shutdown();
            }
            _ = tick.tick() => {
                let idle = conn.in_flight.load(Ordering::Acquire) == 0
                    && registry.now_ms().saturating_sub(conn.idle_since_ms.load(Ordering::Relaxed)) >= idle_ms;
                if idle {
                    registry.stats.idle_closed.fetch_add(1, Ordering::Relaxed);
                    break;
                }
            }
        }
    }
    registry.remove(id);
}
