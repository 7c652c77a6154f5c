//! The SQLite adapter of `Store`. WAL journal, `synchronous = NORMAL`, a busy timeout, and one
//! writer connection owned by one task: every state change is a command sent to that task, which
//! runs all commands waiting at that moment in one `BEGIN IMMEDIATE` transaction (group commit),
//! so no deferred read-then-write transaction ever meets `SQLITE_BUSY_SNAPSHOT`, no transaction is
//! held across another task's `.await`, and a burst of claims and completions costs one commit.
//! Reads (status, results) go through a small pool of reader connections, which WAL never blocks.

use std::path::Path;
use std::time::Duration;

use sqlx::sqlite::{
    SqliteConnectOptions, SqliteConnection, SqliteJournalMode, SqlitePool, SqlitePoolOptions,
    SqliteSynchronous,
};
use sqlx::{Connection, Row};
use tokio::sync::{mpsc, oneshot};

use phevlab_protocol::queue::{
    CampaignCreated, CampaignState, CampaignStatus, FailDisposition, JobCounts, JobFailure,
    JobKind, JobRow, JobState, JobsPage, LeaseOutcome, LeasedJob, WorkCounts,
};

use super::{
    failure_signature, fresh_token, now_ms, DoneJob, JobInfo, LeasePolicy, MemoryReport, NewJob,
    QueueGauges, Store, StoreError, StoredSpec,
};

/// Most commands folded into one write transaction.
const MAX_BATCH: usize = 256;

/// Jobs inserted per write transaction when a campaign is submitted: a few milliseconds of
/// writing, so a heartbeat behind a million-job submission waits a tiny fraction of a lease.
const INSERT_CHUNK: usize = 2_000;

/// How a submission began.
#[derive(Debug)]
enum Begun {
    Resumed(CampaignCreated),
    New(i64),
}

/// The SQLite store; cheap to share behind an `Arc`.
#[derive(Debug)]
pub struct SqliteStore {
    writer: mpsc::Sender<WriteOp>,
    readers: SqlitePool,
}

type Reply<T> = oneshot::Sender<Result<T, StoreError>>;

#[derive(Debug)]
enum WriteOp {
    /// Finds the identical submission, or inserts the campaign, not yet ready.
    SubmitBegin {
        name: String,
        spec: StoredSpec,
        kind: JobKind,
        digest: String,
        reply: Reply<Begun>,
    },
    /// Inserts one chunk of a new campaign's jobs, numbered from `first_seq`.
    InsertJobs {
        campaign_id: i64,
        first_seq: usize,
        jobs: Vec<NewJob>,
        reply: Reply<()>,
    },
    /// Makes a campaign whose jobs are all in visible and claimable.
    SubmitFinish {
        campaign_id: i64,
        reply: Reply<()>,
    },
    /// Removes a campaign whose insertion failed part way.
    SubmitAbandon {
        campaign_id: i64,
        reply: Reply<()>,
    },
    Cancel {
        campaign_id: i64,
        reply: Reply<()>,
    },
    Retry {
        campaign_id: i64,
        reply: Reply<u64>,
    },
    Claim {
        worker: String,
        reply: Reply<Option<LeasedJob>>,
    },
    Heartbeat {
        job_id: i64,
        token: String,
        memory: MemoryReport,
        reply: Reply<LeaseOutcome>,
    },
    Complete {
        job_id: i64,
        token: String,
        result: String,
        duration_s: f64,
        reply: Reply<LeaseOutcome>,
    },
    Fail {
        job_id: i64,
        token: String,
        error: String,
        disposition: FailDisposition,
        reply: Reply<LeaseOutcome>,
    },
    Reap {
        reply: Reply<u64>,
    },
}

impl SqliteStore {
    /// Opens (creating if missing) the database at `path` and applies `migrations/`.
    pub async fn open(path: &Path, policy: LeasePolicy) -> Result<Self, StoreError> {
        let options = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .busy_timeout(Duration::from_secs(10))
            .foreign_keys(true);
        let mut writer = SqliteConnection::connect_with(&options).await?;
        sqlx::migrate!("../migrations").run(&mut writer).await?;
        recover(&mut writer, &policy).await?;
        let readers = SqlitePoolOptions::new()
            .max_connections(4)
            .connect_with(options)
            .await?;
        let (tx, rx) = mpsc::channel(4096);
        tokio::spawn(writer_loop(writer, rx, policy));
        Ok(Self {
            writer: tx,
            readers,
        })
    }

    async fn send<T>(&self, make: impl FnOnce(Reply<T>) -> WriteOp) -> Result<T, StoreError> {
        let (reply, answer) = oneshot::channel();
        self.writer
            .send(make(reply))
            .await
            .map_err(|_| StoreError::WriterGone)?;
        answer.await.map_err(|_| StoreError::WriterGone)?
    }
}

/// The one writer: takes every command waiting, runs them in one immediate transaction, commits,
/// then answers each. A database error rolls the whole batch back and is every command's answer.
async fn writer_loop(
    mut conn: SqliteConnection,
    mut rx: mpsc::Receiver<WriteOp>,
    policy: LeasePolicy,
) {
    let mut batch = Vec::with_capacity(MAX_BATCH);
    while rx.recv_many(&mut batch, MAX_BATCH).await > 0 {
        let mut answers: Vec<Answer> = Vec::with_capacity(batch.len());
        let mut db_error: Option<String> = None;
        if let Err(e) = sqlx::query("BEGIN IMMEDIATE").execute(&mut conn).await {
            db_error = Some(e.to_string());
        }
        for op in batch.drain(..) {
            if db_error.is_some() {
                answers.push(refuse(op));
                continue;
            }
            let answer = apply(&mut conn, op, &policy).await;
            if let Some(message) = answer.1 {
                db_error = Some(message);
            }
            answers.push(answer.0);
        }
        let outcome = match db_error {
            None => match sqlx::query("COMMIT").execute(&mut conn).await {
                Ok(_) => None,
                Err(e) => Some(e.to_string()),
            },
            Some(message) => Some(message),
        };
        if outcome.is_some() {
            let _ = sqlx::query("ROLLBACK").execute(&mut conn).await;
            tracing::error!(error = outcome.as_deref(), "write batch rolled back");
        }
        for answer in answers {
            answer(outcome.as_deref());
        }
    }
}

/// An answer to send once the batch's fate is known (`Some(message)`: rolled back).
type Answer = Box<dyn FnOnce(Option<&str>) + Send>;

fn deliver<T: Send + 'static>(reply: Reply<T>, result: Result<T, StoreError>) -> Answer {
    Box::new(move |rolled_back: Option<&str>| {
        let result = match rolled_back {
            Some(message) => Err(StoreError::Database(sqlx::Error::Protocol(format!(
                "write batch rolled back: {message}"
            )))),
            None => result,
        };
        let _ = reply.send(result);
    })
}

/// Answers `op` without running it (the transaction could not start; the batch's rollback
/// message replaces this error).
fn refuse(op: WriteOp) -> Answer {
    let error = StoreError::WriterGone;
    match op {
        WriteOp::SubmitBegin { reply, .. } => deliver(reply, Err(error)),
        WriteOp::InsertJobs { reply, .. }
        | WriteOp::SubmitFinish { reply, .. }
        | WriteOp::SubmitAbandon { reply, .. }
        | WriteOp::Cancel { reply, .. } => deliver(reply, Err(error)),
        WriteOp::Retry { reply, .. } | WriteOp::Reap { reply } => deliver(reply, Err(error)),
        WriteOp::Claim { reply, .. } => deliver(reply, Err(error)),
        WriteOp::Heartbeat { reply, .. }
        | WriteOp::Complete { reply, .. }
        | WriteOp::Fail { reply, .. } => deliver(reply, Err(error)),
    }
}

/// Runs one command inside the open transaction; the second value is a database error's text,
/// which dooms the batch.
async fn apply(
    conn: &mut SqliteConnection,
    op: WriteOp,
    policy: &LeasePolicy,
) -> (Answer, Option<String>) {
    fn split<T: Send + 'static>(
        reply: Reply<T>,
        result: Result<T, StoreError>,
    ) -> (Answer, Option<String>) {
        let db = match &result {
            Err(StoreError::Database(e)) => Some(e.to_string()),
            _ => None,
        };
        (deliver(reply, result), db)
    }
    match op {
        WriteOp::SubmitBegin {
            name,
            spec,
            kind,
            digest,
            reply,
        } => split(reply, submit_begin(conn, &name, &spec, kind, &digest).await),
        WriteOp::InsertJobs {
            campaign_id,
            first_seq,
            jobs,
            reply,
        } => split(
            reply,
            insert_jobs(conn, campaign_id, first_seq, &jobs, policy).await,
        ),
        WriteOp::SubmitFinish { campaign_id, reply } => {
            split(reply, submit_finish(conn, campaign_id).await)
        }
        WriteOp::SubmitAbandon { campaign_id, reply } => {
            split(reply, remove_campaign(conn, campaign_id).await)
        }
        WriteOp::Cancel { campaign_id, reply } => split(reply, cancel(conn, campaign_id).await),
        WriteOp::Retry { campaign_id, reply } => {
            split(reply, retry_failed(conn, campaign_id, policy).await)
        }
        WriteOp::Claim { worker, reply } => split(reply, claim(conn, &worker, policy).await),
        WriteOp::Heartbeat {
            job_id,
            token,
            memory,
            reply,
        } => split(reply, heartbeat(conn, job_id, &token, memory, policy).await),
        WriteOp::Complete {
            job_id,
            token,
            result,
            duration_s,
            reply,
        } => split(
            reply,
            complete(conn, job_id, &token, &result, duration_s).await,
        ),
        WriteOp::Fail {
            job_id,
            token,
            error,
            disposition,
            reply,
        } => split(
            reply,
            fail(conn, job_id, &token, &error, disposition, policy).await,
        ),
        WriteOp::Reap { reply } => split(reply, reap(conn, policy).await),
    }
}

/// A stored kind as the enum (a name this build does not know is a decode error).
fn job_kind(name: &str) -> Result<JobKind, StoreError> {
    JobKind::parse(name).ok_or_else(|| {
        StoreError::Database(sqlx::Error::Decode(
            format!("job kind `{name}` is unknown to this coordinator").into(),
        ))
    })
}

fn to_i64(v: u64) -> i64 {
    i64::try_from(v).unwrap_or(i64::MAX)
}

/// At start: a campaign whose insertion a crash interrupted is removed (its submitter got no
/// answer and posts again), and every running lease gets one lease period of grace from now, so
/// a coordinator outage longer than a lease costs no attempt and throws away no work: a worker
/// that kept computing heartbeats or completes within the grace.
async fn recover(conn: &mut SqliteConnection, policy: &LeasePolicy) -> Result<(), StoreError> {
    let mut tx = conn.begin().await?;
    sqlx::query("DELETE FROM jobs WHERE campaign_id IN (SELECT id FROM campaigns WHERE ready = 0)")
        .execute(&mut *tx)
        .await?;
    sqlx::query("DELETE FROM campaigns WHERE ready = 0")
        .execute(&mut *tx)
        .await?;
    sqlx::query(
        "UPDATE jobs SET lease_expires_ms = MAX(COALESCE(lease_expires_ms, 0), ?1)          WHERE state = 'running'",
    )
    .bind(now_ms() + to_i64(policy.lease_ms))
    .execute(&mut *tx)
    .await?;
    tx.commit().await?;
    Ok(())
}

async fn submit_begin(
    conn: &mut SqliteConnection,
    name: &str,
    spec: &StoredSpec,
    kind: JobKind,
    digest: &str,
) -> Result<Begun, StoreError> {
    let existing = sqlx::query(
        "SELECT id, ready FROM campaigns WHERE digest = ?1 AND cancelled = 0          ORDER BY id DESC LIMIT 1",
    )
    .bind(digest)
    .fetch_optional(&mut *conn)
    .await?;
    if let Some(row) = existing {
        let id: i64 = row.try_get("id")?;
        if row.try_get::<i64, _>("ready")? == 0 {
            return Err(StoreError::Conflict {
                campaign_id: id,
                reason: "the identical campaign is being submitted right now; post again when                          that submission has been answered"
                    .into(),
            });
        }
        let jobs = counts(&mut *conn, id).await?;
        return Ok(Begun::Resumed(CampaignCreated {
            id,
            name: name.to_owned(),
            resumed: true,
            jobs,
        }));
    }
    let files = serde_json::to_string(&spec.files)
        .map_err(|e| StoreError::Database(sqlx::Error::Encode(Box::new(e))))?;
    let id: i64 = sqlx::query_scalar(
        "INSERT INTO campaigns (name, spec, source, created_ms, format, files, digest, ready, kind) \
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, 0, ?8) RETURNING id",
    )
    .bind(name)
    .bind(&spec.spec)
    .bind(&spec.source)
    .bind(now_ms())
    .bind(spec.format.as_str())
    .bind(files)
    .bind(digest)
    .bind(kind.as_str())
    .fetch_one(&mut *conn)
    .await?;
    Ok(Begun::New(id))
}

async fn insert_jobs(
    conn: &mut SqliteConnection,
    campaign_id: i64,
    first_seq: usize,
    jobs: &[NewJob],
    policy: &LeasePolicy,
) -> Result<(), StoreError> {
    let now = now_ms();
    for (i, job) in jobs.iter().enumerate() {
        sqlx::query(
            "INSERT INTO jobs (campaign_id, seq, kind, key, payload, state, max_attempts, \
             available_ms, work) VALUES (?1, ?2, ?3, ?4, ?5, 'queued', ?6, ?7, ?8)",
        )
        .bind(campaign_id)
        .bind(i64::try_from(first_seq + i).unwrap_or(i64::MAX))
        .bind(job.kind.as_str())
        .bind(&job.key)
        .bind(&job.payload)
        .bind(i64::from(policy.max_attempts))
        .bind(now)
        .bind(to_i64(job.work))
        .execute(&mut *conn)
        .await?;
    }
    Ok(())
}

async fn submit_finish(conn: &mut SqliteConnection, campaign_id: i64) -> Result<(), StoreError> {
    sqlx::query("UPDATE campaigns SET ready = 1, created_ms = ?2 WHERE id = ?1")
        .bind(campaign_id)
        .bind(now_ms())
        .execute(&mut *conn)
        .await?;
    Ok(())
}

async fn remove_campaign(conn: &mut SqliteConnection, campaign_id: i64) -> Result<(), StoreError> {
    sqlx::query("DELETE FROM jobs WHERE campaign_id = ?1")
        .bind(campaign_id)
        .execute(&mut *conn)
        .await?;
    sqlx::query("DELETE FROM campaigns WHERE id = ?1 AND ready = 0")
        .bind(campaign_id)
        .execute(&mut *conn)
        .await?;
    Ok(())
}

async fn campaign_exists(conn: &mut SqliteConnection, id: i64) -> Result<(), StoreError> {
    let found: Option<i64> =
        sqlx::query_scalar("SELECT id FROM campaigns WHERE id = ?1 AND ready = 1")
            .bind(id)
            .fetch_optional(&mut *conn)
            .await?;
    found.map(|_| ()).ok_or(StoreError::NoCampaign(id))
}

async fn cancel(conn: &mut SqliteConnection, id: i64) -> Result<(), StoreError> {
    campaign_exists(conn, id).await?;
    sqlx::query(
        "UPDATE campaigns SET cancelled = 1, cancelled_ms = COALESCE(cancelled_ms, ?2) WHERE id = ?1",
    )
    .bind(id)
    .bind(now_ms())
    .execute(&mut *conn)
        .await?;
    sqlx::query(
        "UPDATE jobs SET state = 'cancelled', lease_token = NULL, lease_expires_ms = NULL \
         WHERE campaign_id = ?1 AND state IN ('queued', 'running')",
    )
    .bind(id)
    .execute(&mut *conn)
    .await?;
    Ok(())
}

async fn retry_failed(
    conn: &mut SqliteConnection,
    id: i64,
    policy: &LeasePolicy,
) -> Result<u64, StoreError> {
    campaign_exists(conn, id).await?;
    let cancelled: i64 = sqlx::query_scalar("SELECT cancelled FROM campaigns WHERE id = ?1")
        .bind(id)
        .fetch_one(&mut *conn)
        .await?;
    if cancelled != 0 {
        return Err(StoreError::Conflict {
            campaign_id: id,
            reason: "the campaign is cancelled; its failed jobs are not retried (submit it \
                     again to run it anew)"
                .into(),
        });
    }
    let done = sqlx::query(
        "UPDATE jobs SET state = 'queued', max_attempts = attempt + ?2, available_ms = ?3, \
         lease_token = NULL, lease_expires_ms = NULL, failed_ms = NULL \
         WHERE campaign_id = ?1 AND state = 'failed'",
    )
    .bind(id)
    .bind(i64::from(policy.max_attempts))
    .bind(now_ms())
    .execute(&mut *conn)
    .await?;
    Ok(done.rows_affected())
}

async fn claim(
    conn: &mut SqliteConnection,
    worker: &str,
    policy: &LeasePolicy,
) -> Result<Option<LeasedJob>, StoreError> {
    let now = now_ms();
    let token = fresh_token();
    let row = sqlx::query(
        "UPDATE jobs SET state = 'running', attempt = attempt + 1, lease_token = ?1, \
         lease_expires_ms = ?2, worker = ?3, claimed_ms = ?4, heartbeat_ms = ?4 \
         WHERE id = (SELECT id FROM jobs WHERE state = 'queued' AND available_ms <= ?4 \
                     AND campaign_id NOT IN (SELECT id FROM campaigns WHERE ready = 0) \
                     ORDER BY id LIMIT 1) \
         RETURNING id, campaign_id, kind, key, payload, attempt",
    )
    .bind(&token)
    .bind(now + to_i64(policy.lease_ms))
    .bind(worker)
    .bind(now)
    .fetch_optional(&mut *conn)
    .await?;
    let Some(row) = row else {
        return Ok(None);
    };
    let payload: String = row.try_get("payload")?;
    let attempt: i64 = row.try_get("attempt")?;
    Ok(Some(LeasedJob {
        job_id: row.try_get("id")?,
        campaign_id: row.try_get("campaign_id")?,
        kind: job_kind(&row.try_get::<String, _>("kind")?)?,
        key: row.try_get("key")?,
        payload: serde_json::from_str(&payload)
            .map_err(|e| StoreError::Database(sqlx::Error::Decode(Box::new(e))))?,
        attempt: u32::try_from(attempt).unwrap_or(u32::MAX),
        lease_token: token,
        lease_ms: policy.lease_ms,
    }))
}

/// Why a fenced update touched no row: the job is unknown, this delivery already finished it
/// (a repeat: no-op), or the token is not current.
async fn refusal(
    conn: &mut SqliteConnection,
    job_id: i64,
    token: &str,
) -> Result<LeaseOutcome, StoreError> {
    let row = sqlx::query("SELECT state, lease_token FROM jobs WHERE id = ?1")
        .bind(job_id)
        .fetch_optional(&mut *conn)
        .await?;
    let Some(row) = row else {
        return Err(StoreError::NoJob(job_id));
    };
    let state: String = row.try_get("state")?;
    let current: Option<String> = row.try_get("lease_token")?;
    let same_delivery = current.as_deref() == Some(token);
    if same_delivery && (state == "done" || state == "failed") {
        return Ok(LeaseOutcome::Duplicate);
    }
    let reason = match state.as_str() {
        "running" if same_delivery => "the lease expired".to_owned(),
        "running" => "the job was re-leased to another worker".to_owned(),
        "queued" => "the lease expired and the job is queued again".to_owned(),
        other => format!("the job is {other}"),
    };
    Err(StoreError::StaleLease { job_id, reason })
}

async fn heartbeat(
    conn: &mut SqliteConnection,
    job_id: i64,
    token: &str,
    memory: MemoryReport,
    policy: &LeasePolicy,
) -> Result<LeaseOutcome, StoreError> {
    let done = sqlx::query(
        "UPDATE jobs SET lease_expires_ms = ?3, heartbeat_ms = ?4, \
         rss_bytes = COALESCE(?5, rss_bytes), memory_limit_bytes = COALESCE(?6, memory_limit_bytes) \
         WHERE id = ?1 AND state = 'running' AND lease_token = ?2 AND lease_expires_ms >= ?4",
    )
    .bind(job_id)
    .bind(token)
    .bind(now_ms() + to_i64(policy.lease_ms))
    .bind(now_ms())
    .bind(memory.rss_bytes.map(to_i64))
    .bind(memory.limit_bytes.map(to_i64))
    .execute(&mut *conn)
    .await?;
    if done.rows_affected() == 1 {
        Ok(LeaseOutcome::Accepted)
    } else {
        refusal(conn, job_id, token).await
    }
}

async fn complete(
    conn: &mut SqliteConnection,
    job_id: i64,
    token: &str,
    result: &str,
    duration_s: f64,
) -> Result<LeaseOutcome, StoreError> {
    let done = sqlx::query(
        "UPDATE jobs SET state = 'done', result = ?3, duration_s = ?4, done_ms = ?5, \
         lease_expires_ms = NULL, error = NULL \
         WHERE id = ?1 AND state = 'running' AND lease_token = ?2 AND lease_expires_ms >= ?5",
    )
    .bind(job_id)
    .bind(token)
    .bind(result)
    .bind(duration_s)
    .bind(now_ms())
    .execute(&mut *conn)
    .await?;
    if done.rows_affected() == 1 {
        Ok(LeaseOutcome::Accepted)
    } else {
        refusal(conn, job_id, token).await
    }
}

async fn fail(
    conn: &mut SqliteConnection,
    job_id: i64,
    token: &str,
    error: &str,
    disposition: FailDisposition,
    policy: &LeasePolicy,
) -> Result<LeaseOutcome, StoreError> {
    let row = sqlx::query(
        "SELECT attempt, max_attempts, worker FROM jobs \
         WHERE id = ?1 AND state = 'running' AND lease_token = ?2 AND lease_expires_ms >= ?3",
    )
    .bind(job_id)
    .bind(token)
    .bind(now_ms())
    .fetch_optional(&mut *conn)
    .await?;
    let Some(row) = row else {
        return refusal(conn, job_id, token).await;
    };
    let attempt: i64 = row.try_get("attempt")?;
    let max_attempts: i64 = row.try_get("max_attempts")?;
    let worker: Option<String> = row.try_get("worker")?;
    let now = now_ms();
    if disposition == FailDisposition::Release {
        sqlx::query(
            "UPDATE jobs SET state = 'queued', attempt = attempt - 1, available_ms = ?2, \
             lease_token = NULL, lease_expires_ms = NULL, worker = NULL WHERE id = ?1",
        )
        .bind(job_id)
        .bind(now)
        .execute(&mut *conn)
        .await?;
        return Ok(LeaseOutcome::Accepted);
    }
    let same = record_failure(conn, job_id, attempt, worker.as_deref(), error, now).await?;
    // Only a fault the job caused counts towards failing it on several workers: a worker that
    // could not fetch the spec says nothing about the job.
    let elsewhere = disposition == FailDisposition::RetryElsewhere;
    let give_up = disposition == FailDisposition::Permanent
        || attempt >= max_attempts
        || (elsewhere && same.len() >= policy.same_failure_workers.max(1) as usize);
    if give_up {
        let error = if elsewhere && same.len() > 1 {
            format!(
                "failed the same way on {} workers ({}): {error}",
                same.len(),
                same.join(", ")
            )
        } else {
            error.to_owned()
        };
        sqlx::query(
            "UPDATE jobs SET state = 'failed', error = ?2, lease_expires_ms = NULL, failed_ms = ?3 \
             WHERE id = ?1",
        )
        .bind(job_id)
        .bind(super::truncated(&error, super::MAX_ERROR_BYTES))
        .bind(now)
        .execute(&mut *conn)
        .await?;
    } else {
        sqlx::query(
            "UPDATE jobs SET state = 'queued', error = ?2, available_ms = ?3, \
             lease_token = NULL, lease_expires_ms = NULL, worker = NULL WHERE id = ?1",
        )
        .bind(job_id)
        .bind(error)
        .bind(now + to_i64(policy.backoff_ms(u32::try_from(attempt).unwrap_or(u32::MAX))))
        .execute(&mut *conn)
        .await?;
    }
    Ok(LeaseOutcome::Accepted)
}

/// Keeps one failed delivery; returns the workers that have failed this job the same way
/// (this one included), by name.
async fn record_failure(
    conn: &mut SqliteConnection,
    job_id: i64,
    attempt: i64,
    worker: Option<&str>,
    error: &str,
    now: i64,
) -> Result<Vec<String>, StoreError> {
    let signature = failure_signature(error);
    sqlx::query(
        "INSERT INTO job_failures (job_id, attempt, worker, signature, error, at_ms) \
         VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
    )
    .bind(job_id)
    .bind(attempt)
    .bind(worker)
    .bind(&signature)
    .bind(error)
    .bind(now)
    .execute(&mut *conn)
    .await?;
    let workers: Vec<String> = sqlx::query_scalar(
        "SELECT DISTINCT COALESCE(worker, '(unknown worker)') FROM job_failures \
         WHERE job_id = ?1 AND signature = ?2 ORDER BY 1",
    )
    .bind(job_id)
    .bind(&signature)
    .fetch_all(&mut *conn)
    .await?;
    Ok(workers)
}

/// Whether a worker's last report puts it within 10 % of its memory limit.
fn near_memory_limit(rss: Option<i64>, limit: Option<i64>) -> bool {
    matches!((rss, limit), (Some(r), Some(l)) if l > 0 && r.saturating_mul(10) >= l.saturating_mul(9))
}

/// Why a lease ran out, as far as the coordinator knows: the worker stopped renewing it (it
/// crashed, was killed, or was cut off), with the memory it last reported.
fn expiry_reason(worker: Option<&str>, rss: Option<i64>, limit: Option<i64>) -> String {
    let who = worker.unwrap_or("the worker");
    let mib = |b: i64| b.max(0) / (1 << 20);
    let memory = match (rss, limit) {
        (Some(r), Some(l)) if near_memory_limit(rss, limit) => format!(
            "; its last heartbeat reported {} MiB resident of a {} MiB limit, so it was most \
             likely killed for memory",
            mib(r),
            mib(l)
        ),
        (Some(r), Some(l)) => format!(
            "; its last heartbeat reported {} MiB resident of a {} MiB limit",
            mib(r),
            mib(l)
        ),
        (Some(r), None) => format!("; its last heartbeat reported {} MiB resident", mib(r)),
        _ => String::new(),
    };
    format!(
        "lease expired: {who} stopped renewing it while running the job (it crashed, was \
         killed or was cut off from the coordinator){memory}"
    )
}

async fn reap(conn: &mut SqliteConnection, policy: &LeasePolicy) -> Result<u64, StoreError> {
    let now = now_ms();
    let expired = sqlx::query(
        "SELECT id, attempt, max_attempts, worker, error, rss_bytes, memory_limit_bytes \
         FROM jobs WHERE state = 'running' AND lease_expires_ms < ?1",
    )
    .bind(now)
    .fetch_all(&mut *conn)
    .await?;
    for row in &expired {
        let id: i64 = row.try_get("id")?;
        let attempt: i64 = row.try_get("attempt")?;
        let max_attempts: i64 = row.try_get("max_attempts")?;
        let worker: Option<String> = row.try_get("worker")?;
        let earlier: Option<String> = row.try_get("error")?;
        let (rss, limit) = (
            row.try_get("rss_bytes")?,
            row.try_get("memory_limit_bytes")?,
        );
        let reason = expiry_reason(worker.as_deref(), rss, limit);
        // The signature leaves the worker's name and numbers out. A lease lost near the
        // worker's memory limit counts towards failing the job for good on several workers (it
        // takes each of them down); a plain one only spends an attempt (a network can do that).
        let near_limit = near_memory_limit(rss, limit);
        let signature = if near_limit {
            "lease expired near the worker's memory limit"
        } else {
            "lease expired: the worker stopped renewing it"
        };
        let same = record_failure(conn, id, attempt, worker.as_deref(), signature, now).await?;
        let workers_lost = near_limit && same.len() >= policy.same_failure_workers.max(1) as usize;
        if attempt >= max_attempts || workers_lost {
            let why = if workers_lost && same.len() > 1 {
                format!(
                    "the lease ran out on {} workers ({}), each while running this job: it \
                     takes its worker down; last: {reason}",
                    same.len(),
                    same.join(", ")
                )
            } else {
                format!("{reason} (attempt {attempt} of {max_attempts})")
            };
            let error = match earlier {
                Some(e) => format!("{why} (earlier error: {e})"),
                None => why,
            };
            sqlx::query(
                "UPDATE jobs SET state = 'failed', error = ?2, failed_ms = ?3, \
                 lease_token = NULL, lease_expires_ms = NULL WHERE id = ?1",
            )
            .bind(id)
            .bind(super::truncated(&error, super::MAX_ERROR_BYTES))
            .bind(now)
            .execute(&mut *conn)
            .await?;
        } else {
            sqlx::query(
                "UPDATE jobs SET state = 'queued', error = ?2, \
                 available_ms = ?3 + min(?4 * (1 << min(attempt - 1, 20)), ?5), \
                 lease_token = NULL, lease_expires_ms = NULL, worker = NULL, \
                 rss_bytes = NULL, memory_limit_bytes = NULL WHERE id = ?1",
            )
            .bind(id)
            .bind(&reason)
            .bind(now)
            .bind(to_i64(policy.backoff_base_ms))
            .bind(to_i64(policy.backoff_max_ms))
            .execute(&mut *conn)
            .await?;
        }
    }
    Ok(expired.len() as u64)
}

/// Job counts of one campaign by state (cancelled jobs are not counted).
async fn counts<'e, E>(executor: E, campaign_id: i64) -> Result<JobCounts, StoreError>
where
    E: sqlx::Executor<'e, Database = sqlx::Sqlite>,
{
    let rows =
        sqlx::query("SELECT state, COUNT(*) AS n FROM jobs WHERE campaign_id = ?1 GROUP BY state")
            .bind(campaign_id)
            .fetch_all(executor)
            .await?;
    let mut counts = JobCounts::default();
    for row in rows {
        let state: String = row.try_get("state")?;
        let n: i64 = row.try_get("n")?;
        let n = u64::try_from(n).unwrap_or(0);
        match state.as_str() {
            "queued" => counts.queued = n,
            "running" => counts.running = n,
            "done" => counts.done = n,
            "failed" => counts.failed = n,
            _ => {}
        }
    }
    Ok(counts)
}

fn campaign_state(cancelled: bool, jobs: &JobCounts) -> CampaignState {
    if cancelled {
        CampaignState::Cancelled
    } else if jobs.queued + jobs.running > 0 {
        if jobs.running + jobs.done + jobs.failed == 0 {
            CampaignState::Queued
        } else {
            CampaignState::Running
        }
    } else if jobs.failed > 0 {
        CampaignState::Failed
    } else {
        CampaignState::Done
    }
}

impl SqliteStore {
    /// `NoCampaign` unless the campaign exists and is ready (read through the reader pool).
    async fn status_row_exists(&self, campaign_id: i64) -> Result<(), StoreError> {
        let found: Option<i64> =
            sqlx::query_scalar("SELECT id FROM campaigns WHERE id = ?1 AND ready = 1")
                .bind(campaign_id)
                .fetch_optional(&self.readers)
                .await?;
        found.map(|_| ()).ok_or(StoreError::NoCampaign(campaign_id))
    }

    /// A campaign's status with at most `failures` failures, each error at most `error_chars`
    /// characters.
    async fn status_limited(
        &self,
        campaign_id: i64,
        failures: u32,
        error_chars: u32,
    ) -> Result<CampaignStatus, StoreError> {
        let row = sqlx::query(
            "SELECT name, cancelled, created_ms, cancelled_ms FROM campaigns \
             WHERE id = ?1 AND ready = 1",
        )
        .bind(campaign_id)
        .fetch_optional(&self.readers)
        .await?
        .ok_or(StoreError::NoCampaign(campaign_id))?;
        let name: String = row.try_get("name")?;
        let cancelled: bool = row.try_get::<i64, _>("cancelled")? != 0;
        let created_ms: i64 = row.try_get("created_ms")?;
        let cancelled_ms: Option<i64> = row.try_get("cancelled_ms")?;
        let jobs = counts(&self.readers, campaign_id).await?;
        let timing = sqlx::query(
            "SELECT COALESCE(SUM(duration_s), 0.0) AS job_time_s, MAX(done_ms) AS last_done_ms, \
             COALESCE(SUM(work), 0) AS work_done \
             FROM jobs WHERE campaign_id = ?1 AND state = 'done'",
        )
        .bind(campaign_id)
        .fetch_one(&self.readers)
        .await?;
        let job_time_s: f64 = timing.try_get("job_time_s")?;
        let last_done_ms: Option<i64> = timing.try_get("last_done_ms")?;
        let sizes = sqlx::query(
            "SELECT COALESCE(SUM(work), 0) AS total, \
             COALESCE(SUM(CASE WHEN state IN ('queued', 'running') THEN work ELSE 0 END), 0) AS left, \
             MAX(failed_ms) AS last_failed_ms \
             FROM jobs WHERE campaign_id = ?1 AND state != 'cancelled'",
        )
        .bind(campaign_id)
        .fetch_one(&self.readers)
        .await?;
        let work_total: i64 = sizes.try_get("total")?;
        let last_failed_ms: Option<i64> = sizes.try_get("last_failed_ms")?;
        let work_left = u64::try_from(sizes.try_get::<i64, _>("left")?).unwrap_or(0);
        let work = WorkCounts {
            done: u64::try_from(timing.try_get::<i64, _>("work_done")?).unwrap_or(0),
            total: u64::try_from(work_total).unwrap_or(0),
        };
        let failures = sqlx::query(
            "SELECT id, key, attempt, substr(COALESCE(error, ''), 1, ?3) AS error FROM jobs \
             WHERE campaign_id = ?1 AND state = 'failed' ORDER BY id LIMIT ?2",
        )
        .bind(campaign_id)
        .bind(i64::from(failures))
        .bind(i64::from(error_chars))
        .fetch_all(&self.readers)
        .await?
        .into_iter()
        .map(|r| {
            Ok(JobFailure {
                job_id: r.try_get("id")?,
                key: r.try_get("key")?,
                attempts: u32::try_from(r.try_get::<i64, _>("attempt")?).unwrap_or(0),
                error: r.try_get("error")?,
            })
        })
        .collect::<Result<Vec<_>, sqlx::Error>>()?;
        let state = campaign_state(cancelled, &jobs);
        let unfinished = jobs.queued + jobs.running;
        // It ended when it was cancelled, or when its last job was done or failed.
        let finished_ms = if cancelled {
            Some(cancelled_ms.unwrap_or(created_ms).max(created_ms))
        } else if unfinished == 0 {
            Some(
                last_done_ms
                    .max(last_failed_ms)
                    .unwrap_or(created_ms)
                    .max(created_ms),
            )
        } else {
            None
        };
        let end_ms = finished_ms.unwrap_or_else(now_ms);
        // Work left at the rate the finished jobs were solved, over the running workers (a job's
        // work is its stage count, so a campaign whose first jobs are its largest is not
        // predicted to end early as a count of jobs would).
        let eta_s =
            (unfinished > 0 && work.done > 0 && job_time_s > 0.0 && !cancelled).then(|| {
                let s_per_stage = job_time_s / work.done as f64;
                work_left as f64 * s_per_stage / jobs.running.max(1) as f64
            });
        Ok(CampaignStatus {
            id: campaign_id,
            name,
            state,
            jobs,
            eta_s,
            work,
            elapsed_s: (end_ms - created_ms).max(0) as f64 / 1000.0,
            submitted_ms: created_ms,
            finished_ms,
            job_time_s,
            failures,
        })
    }
}

impl Store for SqliteStore {
    async fn submit(
        &self,
        name: &str,
        spec: &StoredSpec,
        kind: JobKind,
        jobs: Vec<NewJob>,
    ) -> Result<CampaignCreated, StoreError> {
        let digest = super::digest(spec);
        let (owned_name, owned_spec) = (name.to_owned(), spec.clone());
        let begun = self
            .send(|reply| WriteOp::SubmitBegin {
                name: owned_name,
                spec: owned_spec,
                kind,
                digest,
                reply,
            })
            .await?;
        let campaign_id = match begun {
            Begun::Resumed(created) => return Ok(created),
            Begun::New(id) => id,
        };
        let total = jobs.len() as u64;
        let inserted = async {
            let mut jobs = jobs;
            let mut first_seq = 0;
            while !jobs.is_empty() {
                let rest = jobs.split_off(jobs.len().min(INSERT_CHUNK));
                let chunk = std::mem::replace(&mut jobs, rest);
                let n = chunk.len();
                self.send(|reply| WriteOp::InsertJobs {
                    campaign_id,
                    first_seq,
                    jobs: chunk,
                    reply,
                })
                .await?;
                first_seq += n;
            }
            self.send(|reply| WriteOp::SubmitFinish { campaign_id, reply })
                .await
        }
        .await;
        if let Err(e) = inserted {
            let _ = self
                .send(|reply| WriteOp::SubmitAbandon { campaign_id, reply })
                .await;
            return Err(e);
        }
        Ok(CampaignCreated {
            id: campaign_id,
            name: name.to_owned(),
            resumed: false,
            jobs: JobCounts {
                queued: total,
                ..JobCounts::default()
            },
        })
    }

    async fn list(
        &self,
        offset: u64,
        limit: u64,
    ) -> Result<(Vec<CampaignStatus>, u64), StoreError> {
        let total: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM campaigns WHERE ready = 1")
            .fetch_one(&self.readers)
            .await?;
        let ids: Vec<i64> = sqlx::query_scalar(
            "SELECT id FROM campaigns WHERE ready = 1 ORDER BY id LIMIT ?1 OFFSET ?2",
        )
        .bind(to_i64(limit))
        .bind(to_i64(offset))
        .fetch_all(&self.readers)
        .await?;
        let mut out = Vec::with_capacity(ids.len());
        for id in ids {
            out.push(
                self.status_limited(id, super::LIST_FAILURES, super::LIST_ERROR_CHARS)
                    .await?,
            );
        }
        Ok((out, u64::try_from(total).unwrap_or(0)))
    }

    async fn status(&self, campaign_id: i64) -> Result<CampaignStatus, StoreError> {
        self.status_limited(
            campaign_id,
            super::STATUS_FAILURES,
            super::MAX_ERROR_BYTES as u32,
        )
        .await
    }
    async fn jobs(
        &self,
        campaign_id: i64,
        state: Option<JobState>,
        offset: u64,
        limit: u64,
    ) -> Result<JobsPage, StoreError> {
        self.status_row_exists(campaign_id).await?;
        let state = state.map(JobState::as_str);
        let total: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM jobs WHERE campaign_id = ?1 AND (?2 IS NULL OR state = ?2)",
        )
        .bind(campaign_id)
        .bind(state)
        .fetch_one(&self.readers)
        .await?;
        let rows = sqlx::query(
            "SELECT id, seq, key, state, attempt, max_attempts, work, worker, claimed_ms, \
             heartbeat_ms, lease_expires_ms, done_ms, failed_ms, duration_s, error FROM jobs \
             WHERE campaign_id = ?1 AND (?2 IS NULL OR state = ?2) ORDER BY seq LIMIT ?3 OFFSET ?4",
        )
        .bind(campaign_id)
        .bind(state)
        .bind(to_i64(limit))
        .bind(to_i64(offset))
        .fetch_all(&self.readers)
        .await?;
        let count = |v: i64| u32::try_from(v).unwrap_or(0);
        let jobs = rows
            .into_iter()
            .map(|r| {
                let state: String = r.try_get("state")?;
                Ok(JobRow {
                    job_id: r.try_get("id")?,
                    seq: r.try_get("seq")?,
                    key: r.try_get("key")?,
                    state: JobState::parse(&state).ok_or_else(|| {
                        sqlx::Error::Decode(format!("job state `{state}`").into())
                    })?,
                    attempts: count(r.try_get("attempt")?),
                    max_attempts: count(r.try_get("max_attempts")?),
                    work: u64::try_from(r.try_get::<i64, _>("work")?).unwrap_or(0),
                    worker: r.try_get("worker")?,
                    claimed_ms: r.try_get("claimed_ms")?,
                    heartbeat_ms: r.try_get("heartbeat_ms")?,
                    lease_expires_ms: r.try_get("lease_expires_ms")?,
                    done_ms: r.try_get("done_ms")?,
                    failed_ms: r.try_get("failed_ms")?,
                    duration_s: r.try_get("duration_s")?,
                    error: r.try_get("error")?,
                })
            })
            .collect::<Result<Vec<_>, sqlx::Error>>()?;
        Ok(JobsPage {
            total: u64::try_from(total).unwrap_or(0),
            offset,
            jobs,
        })
    }

    async fn spec(&self, campaign_id: i64) -> Result<StoredSpec, StoreError> {
        let row = sqlx::query(
            "SELECT spec, source, format, files FROM campaigns WHERE id = ?1 AND ready = 1",
        )
        .bind(campaign_id)
        .fetch_optional(&self.readers)
        .await?
        .ok_or(StoreError::NoCampaign(campaign_id))?;
        let decode = |e: serde_json::Error| StoreError::Database(sqlx::Error::Decode(Box::new(e)));
        let format: String = row.try_get("format")?;
        let files: String = row.try_get("files")?;
        Ok(StoredSpec {
            spec: row.try_get("spec")?,
            source: row.try_get("source")?,
            format: serde_json::from_value(serde_json::Value::String(format)).map_err(decode)?,
            files: serde_json::from_str(&files).map_err(decode)?,
        })
    }

    async fn kind(&self, campaign_id: i64) -> Result<JobKind, StoreError> {
        let kind: Option<String> =
            sqlx::query_scalar("SELECT kind FROM campaigns WHERE id = ?1 AND ready = 1")
                .bind(campaign_id)
                .fetch_optional(&self.readers)
                .await?;
        job_kind(&kind.ok_or(StoreError::NoCampaign(campaign_id))?)
    }

    async fn job(&self, job_id: i64) -> Result<JobInfo, StoreError> {
        let row = sqlx::query("SELECT campaign_id, kind, key, payload FROM jobs WHERE id = ?1")
            .bind(job_id)
            .fetch_optional(&self.readers)
            .await?
            .ok_or(StoreError::NoJob(job_id))?;
        Ok(JobInfo {
            campaign_id: row.try_get("campaign_id")?,
            kind: job_kind(&row.try_get::<String, _>("kind")?)?,
            key: row.try_get("key")?,
            payload: row.try_get("payload")?,
        })
    }

    async fn cancel(&self, campaign_id: i64) -> Result<(), StoreError> {
        self.send(|reply| WriteOp::Cancel { campaign_id, reply })
            .await
    }

    async fn retry_failed(&self, campaign_id: i64) -> Result<u64, StoreError> {
        self.send(|reply| WriteOp::Retry { campaign_id, reply })
            .await
    }

    async fn claim(&self, worker: &str) -> Result<Option<LeasedJob>, StoreError> {
        let worker = worker.to_owned();
        self.send(|reply| WriteOp::Claim { worker, reply }).await
    }

    async fn heartbeat(
        &self,
        job_id: i64,
        lease_token: &str,
        memory: MemoryReport,
    ) -> Result<LeaseOutcome, StoreError> {
        let token = lease_token.to_owned();
        self.send(|reply| WriteOp::Heartbeat {
            job_id,
            token,
            memory,
            reply,
        })
        .await
    }

    async fn complete(
        &self,
        job_id: i64,
        lease_token: &str,
        result: String,
        duration_s: f64,
    ) -> Result<LeaseOutcome, StoreError> {
        let token = lease_token.to_owned();
        self.send(|reply| WriteOp::Complete {
            job_id,
            token,
            result,
            duration_s,
            reply,
        })
        .await
    }

    async fn fail(
        &self,
        job_id: i64,
        lease_token: &str,
        error: &str,
        disposition: FailDisposition,
    ) -> Result<LeaseOutcome, StoreError> {
        let (token, error) = (lease_token.to_owned(), error.to_owned());
        self.send(|reply| WriteOp::Fail {
            job_id,
            token,
            error,
            disposition,
            reply,
        })
        .await
    }

    async fn reap_expired(&self) -> Result<u64, StoreError> {
        self.send(|reply| WriteOp::Reap { reply }).await
    }

    async fn done_jobs(&self, campaign_id: i64) -> Result<Vec<DoneJob>, StoreError> {
        let rows = sqlx::query(
            "SELECT seq, key, payload, result FROM jobs \
             WHERE campaign_id = ?1 AND state = 'done' ORDER BY seq",
        )
        .bind(campaign_id)
        .fetch_all(&self.readers)
        .await?;
        rows.into_iter()
            .map(|r| {
                Ok(DoneJob {
                    seq: r.try_get("seq")?,
                    key: r.try_get("key")?,
                    payload: r.try_get("payload")?,
                    result: r.try_get("result")?,
                })
            })
            .collect::<Result<Vec<_>, sqlx::Error>>()
            .map_err(StoreError::from)
    }

    async fn gauges(&self) -> Result<QueueGauges, StoreError> {
        let rows = sqlx::query("SELECT state, COUNT(*) AS n FROM jobs GROUP BY state")
            .fetch_all(&self.readers)
            .await?;
        let mut g = QueueGauges::default();
        for row in rows {
            let state: String = row.try_get("state")?;
            let n = u64::try_from(row.try_get::<i64, _>("n")?).unwrap_or(0);
            match state.as_str() {
                "queued" => g.queued = n,
                "running" => g.running = n,
                "done" => g.done = n,
                "failed" => g.failed = n,
                _ => {}
            }
        }
        Ok(g)
    }
}

#[cfg(test)]
mod tests;
