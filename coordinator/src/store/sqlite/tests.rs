//! The SQLite store in process, on a fresh temporary database per test (zero2prod's habit),
//! beside the child-process tests in `tests/it/service.rs` that kill things: fencing, the
//! same-failure rule, lease expiry and its reason, paging, resumption, the stored kind.

use std::time::Duration;

use phevlab_protocol::queue::{CampaignState, FailDisposition, JobKind, LeaseOutcome, SpecFormat};

use super::SqliteStore;
use crate::store::{LeasePolicy, MemoryReport, NewJob, Store, StoreError, StoredSpec};

async fn store(policy: LeasePolicy) -> (SqliteStore, tempfile::TempDir) {
    let dir = tempfile::tempdir().expect("temp dir");
    let s = SqliteStore::open(&dir.path().join("q.sqlite"), policy)
        .await
        .expect("open");
    (s, dir)
}

fn fast() -> LeasePolicy {
    LeasePolicy {
        lease_ms: 200,
        max_attempts: 5,
        backoff_base_ms: 0,
        backoff_max_ms: 0,
        same_failure_workers: 2,
    }
}

fn spec(text: &str) -> StoredSpec {
    StoredSpec {
        spec: text.to_owned(),
        format: SpecFormat::Yaml,
        source: "t.yaml".to_owned(),
        files: Default::default(),
    }
}

fn jobs(n: usize) -> Vec<NewJob> {
    (0..n)
        .map(|i| NewJob {
            kind: JobKind::Trivial,
            key: format!("k{i}"),
            payload: format!("{{\"index\": {i}, \"work_ms\": 0, \"fail\": false}}"),
            work: 1,
        })
        .collect()
}

#[tokio::test]
async fn a_completion_needs_the_current_lease_and_a_repeat_is_a_no_op() {
    let (s, _dir) = store(fast()).await;
    let c = s
        .submit("c", &spec("a"), JobKind::Trivial, jobs(1))
        .await
        .unwrap();
    assert_eq!(s.kind(c.id).await.unwrap(), JobKind::Trivial);
    let job = s.claim("w1").await.unwrap().expect("a job");
    assert_eq!(job.kind, JobKind::Trivial);
    let wrong = s
        .complete(job.job_id, "not-the-token", "{}".into(), 0.1)
        .await;
    assert!(
        matches!(wrong, Err(StoreError::StaleLease { .. })),
        "{wrong:?}"
    );
    let done = s
        .complete(job.job_id, &job.lease_token, "{}".into(), 0.1)
        .await;
    assert_eq!(done.unwrap(), LeaseOutcome::Accepted);
    let again = s
        .complete(job.job_id, &job.lease_token, "{}".into(), 0.1)
        .await;
    assert_eq!(again.unwrap(), LeaseOutcome::Duplicate);
    assert_eq!(s.status(c.id).await.unwrap().state, CampaignState::Done);
    assert!(s.claim("w2").await.unwrap().is_none());
}

#[tokio::test]
async fn the_same_failure_on_two_workers_fails_a_job_for_good_naming_them() {
    let (s, _dir) = store(fast()).await;
    let c = s
        .submit("c", &spec("b"), JobKind::Trivial, jobs(1))
        .await
        .unwrap();
    for worker in ["alpha", "beta"] {
        let job = s.claim(worker).await.unwrap().expect("a job");
        s.fail(
            job.job_id,
            &job.lease_token,
            &format!("needs {} MiB, budget 16 MiB", 100 + job.attempt),
            FailDisposition::RetryElsewhere,
        )
        .await
        .unwrap();
    }
    let st = s.status(c.id).await.unwrap();
    assert_eq!(st.jobs.failed, 1, "{st:?}");
    let error = &st.failures[0].error;
    assert!(
        error.contains("same way on 2 workers (alpha, beta)") && error.contains("budget 16 MiB"),
        "{error}"
    );
}

#[tokio::test]
async fn one_worker_failing_the_same_way_again_only_spends_attempts() {
    let (s, _dir) = store(fast()).await;
    let c = s
        .submit("c", &spec("b2"), JobKind::Trivial, jobs(1))
        .await
        .unwrap();
    for _ in 0..2 {
        let job = s.claim("alpha").await.unwrap().expect("a job");
        s.fail(
            job.job_id,
            &job.lease_token,
            "panicked",
            FailDisposition::RetryElsewhere,
        )
        .await
        .unwrap();
    }
    let st = s.status(c.id).await.unwrap();
    assert_eq!((st.jobs.queued, st.jobs.failed), (1, 0), "{st:?}");
}

#[tokio::test]
async fn an_expired_lease_says_why_and_near_the_memory_limit_counts_towards_the_rule() {
    let (s, _dir) = store(fast()).await;
    let c = s
        .submit("c", &spec("d"), JobKind::Trivial, jobs(1))
        .await
        .unwrap();
    for worker in ["alpha", "beta"] {
        let job = s.claim(worker).await.unwrap().expect("a job");
        let near = MemoryReport {
            rss_bytes: Some(950 << 20),
            limit_bytes: Some(1000 << 20),
        };
        assert_eq!(
            s.heartbeat(job.job_id, &job.lease_token, near)
                .await
                .unwrap(),
            LeaseOutcome::Accepted
        );
        tokio::time::sleep(Duration::from_millis(300)).await;
        assert_eq!(s.reap_expired().await.unwrap(), 1);
    }
    let st = s.status(c.id).await.unwrap();
    assert_eq!(st.jobs.failed, 1, "{st:?}");
    let error = &st.failures[0].error;
    assert!(
        error.contains("ran out on 2 workers") && error.contains("killed for memory"),
        "{error}"
    );
}

#[tokio::test]
async fn a_plain_lease_expiry_requeues_with_its_reason_and_spends_an_attempt() {
    let (s, _dir) = store(fast()).await;
    let c = s
        .submit("c", &spec("e"), JobKind::Trivial, jobs(1))
        .await
        .unwrap();
    let job = s.claim("alpha").await.unwrap().expect("a job");
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(s.reap_expired().await.unwrap(), 1);
    let late = s
        .complete(job.job_id, &job.lease_token, "{}".into(), 0.1)
        .await;
    assert!(
        matches!(late, Err(StoreError::StaleLease { .. })),
        "{late:?}"
    );
    let page = s.jobs(c.id, None, 0, 10).await.unwrap();
    let row = &page.jobs[0];
    assert_eq!(row.attempts, 1);
    assert!(
        row.error
            .as_deref()
            .unwrap_or("")
            .contains("alpha stopped renewing it"),
        "{row:?}"
    );
    let again = s.claim("beta").await.unwrap().expect("requeued");
    assert_eq!(again.attempt, 2);
}

#[tokio::test]
async fn an_identical_submission_resumes_and_the_list_is_paged() {
    let (s, _dir) = store(fast()).await;
    for i in 0..5 {
        s.submit(
            &format!("c{i}"),
            &spec(&format!("spec {i}")),
            JobKind::Trivial,
            jobs(2),
        )
        .await
        .unwrap();
    }
    let again = s
        .submit("c0", &spec("spec 0"), JobKind::Trivial, jobs(2))
        .await
        .unwrap();
    assert!(again.resumed);
    let (page, total) = s.list(1, 2).await.unwrap();
    assert_eq!(total, 5);
    assert_eq!(
        page.iter().map(|c| c.name.as_str()).collect::<Vec<_>>(),
        ["c1", "c2"]
    );
}

#[tokio::test]
async fn a_cancelled_campaigns_leases_stop_being_current() {
    let (s, _dir) = store(fast()).await;
    let c = s
        .submit("c", &spec("f"), JobKind::Trivial, jobs(2))
        .await
        .unwrap();
    let job = s.claim("alpha").await.unwrap().expect("a job");
    s.cancel(c.id).await.unwrap();
    let hb = s
        .heartbeat(job.job_id, &job.lease_token, MemoryReport::default())
        .await;
    assert!(matches!(hb, Err(StoreError::StaleLease { .. })), "{hb:?}");
    assert!(s.claim("beta").await.unwrap().is_none());
    assert_eq!(
        s.status(c.id).await.unwrap().state,
        CampaignState::Cancelled
    );
}
