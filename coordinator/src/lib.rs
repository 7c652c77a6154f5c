//! phevlab's coordinator: campaigns posted over REST become jobs in a fenced-lease queue
//! (`store`), workers claim and report them (`api`), users query the assembled results. It never
//! loses or duplicates a result: every state change is one transaction, a completion needs the
//! current lease token, and results are deterministic so a repeated computation changes nothing.

pub mod api;
pub mod auth;
mod dashboard;
mod domain;
pub mod error;
pub mod guard;
pub mod kind;
pub mod metrics;
pub mod net;
mod openapi;
pub mod plan;
pub mod store;
mod trivial;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;

pub use kind::PlanLimits;

use crate::api::App;
use crate::auth::Tokens;
use crate::metrics::Metrics;
use crate::store::sqlite::SqliteStore;
use crate::store::{LeasePolicy, Store};

/// Request bodies over this are refused with 413 unless the operator says otherwise: a bundle of
/// a week of SUMO routes and measured maps fits with room to spare.
pub const DEFAULT_MAX_BODY_BYTES: usize = 16 << 20;

/// Everything the coordinator is started with.
#[derive(Debug, Clone)]
pub struct Config {
    pub db: PathBuf,
    pub listen: SocketAddr,
    pub tokens: Tokens,
    pub policy: LeasePolicy,
    /// Request bodies over this are refused with 413.
    pub max_body_bytes: usize,
    /// What a submission may plan (`trivial` test jobs, the work, per-job memory and
    /// planning-time budgets).
    pub limits: PlanLimits,
    /// Bounds of the connections (`net`).
    pub connections: net::ConnLimits,
    /// Requests handled at once (`guard::limit_in_flight`).
    pub max_in_flight: usize,
}

impl Config {
    pub fn new(db: PathBuf, listen: SocketAddr) -> Self {
        Self {
            db,
            listen,
            tokens: Tokens::default(),
            policy: LeasePolicy::default(),
            max_body_bytes: DEFAULT_MAX_BODY_BYTES,
            limits: PlanLimits::default(),
            connections: net::ConnLimits::default(),
            max_in_flight: guard::DEFAULT_MAX_IN_FLIGHT,
        }
    }

    /// A role without a token is open: that is allowed on loopback only.
    pub fn check_exposure(&self) -> anyhow::Result<()> {
        if !self.tokens.all_set() && !self.listen.ip().is_loopback() {
            anyhow::bail!(
                "refusing to listen on {} without both tokens: with a role left open the \
                 coordinator listens on loopback only; set PHEVLAB_SUBMIT_TOKEN and \
                 PHEVLAB_WORKER_TOKEN, or listen on 127.0.0.1",
                self.listen
            );
        }
        Ok(())
    }
}

/// A coordinator bound to its address and serving.
#[derive(Debug)]
pub struct Running {
    pub addr: SocketAddr,
    pub task: tokio::task::JoinHandle<anyhow::Result<()>>,
    /// The connection limit in force (the configured one, lowered to the descriptor limit).
    pub max_connections: usize,
}

/// Opens the database, binds the address and serves until `shutdown` resolves (in a task).
pub async fn start(
    config: Config,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> anyhow::Result<Running> {
    config.check_exposure()?;
    let store = SqliteStore::open(&config.db, config.policy)
        .await
        .with_context(|| format!("opening the database {}", config.db.display()))?;
    let listener = tokio::net::TcpListener::bind(config.listen)
        .await
        .with_context(|| format!("binding {}", config.listen))?;
    let addr = listener.local_addr()?;
    if !config.tokens.all_set() {
        tracing::warn!("no tokens configured for every role: listening on loopback only ({addr})");
    }
    let app = Arc::new(App::new(store, config.tokens.clone(), config.limits));
    let reaper = tokio::spawn(reap_forever(
        Arc::clone(&app),
        Duration::from_millis((config.policy.lease_ms / 4).clamp(50, 1000)),
    ));
    let connections = config.connections.fitted_to_descriptors();
    let stats = Arc::clone(&app.metrics.connections);
    let mut limits = api::RouterLimits::new(config.max_body_bytes);
    limits.in_flight = guard::InFlightLimit::new(config.max_in_flight.max(1));
    // With a role open, only this machine's own pages and programs are answered.
    limits.open_mode_port = (!config.tokens.all_set()).then_some(addr.port());
    let router = api::router(app, limits);
    let task = tokio::spawn(async move {
        let served = net::serve(listener, router, connections, stats, shutdown)
            .await
            .context("serving HTTP");
        reaper.abort();
        served
    });
    Ok(Running {
        addr,
        task,
        max_connections: connections.max_connections,
    })
}

/// Expires leases on a timer; wakes waiting claims when jobs went back to the queue.
async fn reap_forever<S: Store>(app: Arc<App<S>>, every: Duration) {
    let mut tick = tokio::time::interval(every);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        match app.store.reap_expired().await {
            Ok(0) => {}
            Ok(n) => {
                Metrics::inc(&app.metrics.lease_expiries, n);
                tracing::info!(expired = n, "leases ran out");
                app.wakeup.notify_waiters();
                app.changed();
            }
            Err(e) => tracing::error!(error = %e, "expiring leases"),
        }
    }
}
