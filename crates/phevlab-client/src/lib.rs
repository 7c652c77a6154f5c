//! The coordinator's HTTP client, for workers (`/v1/jobs/...`) and for users (`/v1/campaigns...`).
//! A network fault is `Unreachable` and a 5xx is `Server` (both worth retrying with jittered
//! back-off within one bound: see the worker's `RetryPolicy`); any other refusal is `Refused`
//! with the status and the server's message. Idle pooled connections are dropped before the
//! coordinator's own idle timeout (60 s) would close them under a request.

use std::time::Duration;

use reqwest::StatusCode;
use serde::de::DeserializeOwned;
use serde::Serialize;

use phevlab_protocol::queue::{
    ApiErrorBody, CampaignBundle, CampaignCreated, CampaignStatus, ClaimRequest, CompleteRequest,
    FailDisposition, FailRequest, HeartbeatRequest, LeaseAnswer, LeaseOutcome, LeasedJob,
    BUNDLE_MEDIA_TYPE,
};

#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error("coordinator unreachable: {0}")]
    Unreachable(String),
    /// The coordinator answered with a server error.
    #[error("coordinator failed ({status}): {message}")]
    Server { status: u16, message: String },
    #[error("coordinator refused ({status}): {message}")]
    Refused { status: u16, message: String },
    #[error("coordinator sent a body this client does not understand: {0}")]
    Protocol(String),
}

impl ClientError {
    pub fn is_transient(&self) -> bool {
        matches!(self, Self::Unreachable(_) | Self::Server { .. })
    }

    /// The status of a refusal (409: the lease is not current).
    pub fn status(&self) -> Option<u16> {
        match self {
            Self::Refused { status, .. } => Some(*status),
            _ => None,
        }
    }
}

#[derive(Debug, Clone)]
pub struct Client {
    http: reqwest::Client,
    base: String,
    token: Option<String>,
}

/// How long a non-polling call may take.
const CALL_TIMEOUT: Duration = Duration::from_secs(60);

impl Client {
    /// `base` is the coordinator's URL, e.g. `http://127.0.0.1:8080`.
    pub fn new(base: &str, token: Option<String>) -> Result<Self, ClientError> {
        let http = reqwest::Client::builder()
            .connect_timeout(Duration::from_secs(5))
            .pool_idle_timeout(Duration::from_secs(30))
            .build()
            .map_err(|e| ClientError::Protocol(format!("building the HTTP client: {e}")))?;
        Ok(Self {
            http,
            base: base.trim_end_matches('/').to_owned(),
            token,
        })
    }

    pub fn base(&self) -> &str {
        &self.base
    }

    fn request(
        &self,
        method: reqwest::Method,
        path: &str,
        timeout: Duration,
    ) -> reqwest::RequestBuilder {
        let mut r = self
            .http
            .request(method, format!("{}{path}", self.base))
            .timeout(timeout);
        if let Some(t) = &self.token {
            r = r.bearer_auth(t);
        }
        r
    }

    async fn send(
        &self,
        request: reqwest::RequestBuilder,
    ) -> Result<reqwest::Response, ClientError> {
        let response = request
            .send()
            .await
            .map_err(|e| ClientError::Unreachable(error_chain(&e)))?;
        let status = response.status();
        if status.is_success() {
            return Ok(response);
        }
        let text = response.text().await.unwrap_or_default();
        let message = serde_json::from_str::<ApiErrorBody>(&text)
            .map(|b| b.detail)
            .unwrap_or(text);
        if status.is_server_error() {
            Err(ClientError::Server {
                status: status.as_u16(),
                message,
            })
        } else {
            Err(ClientError::Refused {
                status: status.as_u16(),
                message,
            })
        }
    }

    async fn json<T: DeserializeOwned>(response: reqwest::Response) -> Result<T, ClientError> {
        response
            .json()
            .await
            .map_err(|e| ClientError::Protocol(error_chain(&e)))
    }

    async fn post_json<B: Serialize, T: DeserializeOwned>(
        &self,
        path: &str,
        body: &B,
    ) -> Result<T, ClientError> {
        let r = self
            .request(reqwest::Method::POST, path, CALL_TIMEOUT)
            .json(body);
        Self::json(self.send(r).await?).await
    }

    async fn get_json<T: DeserializeOwned>(&self, path: &str) -> Result<T, ClientError> {
        let r = self.request(reqwest::Method::GET, path, CALL_TIMEOUT);
        Self::json(self.send(r).await?).await
    }

    pub async fn get_text(&self, path: &str) -> Result<String, ClientError> {
        let r = self.request(reqwest::Method::GET, path, CALL_TIMEOUT);
        self.send(r)
            .await?
            .text()
            .await
            .map_err(|e| ClientError::Unreachable(error_chain(&e)))
    }

    pub async fn get_bytes(&self, path: &str) -> Result<Vec<u8>, ClientError> {
        let r = self.request(reqwest::Method::GET, path, CALL_TIMEOUT);
        self.send(r)
            .await?
            .bytes()
            .await
            .map(|b| b.to_vec())
            .map_err(|e| ClientError::Unreachable(error_chain(&e)))
    }

    // ---- worker calls ----

    /// Long-polls for a job for up to `wait`.
    pub async fn claim(
        &self,
        worker: &str,
        wait: Duration,
    ) -> Result<Option<LeasedJob>, ClientError> {
        let body = ClaimRequest {
            worker: worker.to_owned(),
            wait_ms: u64::try_from(wait.as_millis()).unwrap_or(u64::MAX),
        };
        let r = self
            .request(
                reqwest::Method::POST,
                "/v1/jobs/claim",
                wait + Duration::from_secs(30),
            )
            .json(&body);
        let response = self.send(r).await?;
        if response.status() == StatusCode::NO_CONTENT {
            return Ok(None);
        }
        Self::json(response).await.map(Some)
    }

    /// Renews a lease; `memory` is (resident bytes, the worker's per-job limit) where known.
    pub async fn heartbeat(
        &self,
        job_id: i64,
        lease_token: &str,
        memory: (Option<u64>, Option<u64>),
    ) -> Result<LeaseOutcome, ClientError> {
        let body = HeartbeatRequest {
            lease_token: lease_token.to_owned(),
            rss_bytes: memory.0,
            memory_limit_bytes: memory.1,
        };
        let answer: LeaseAnswer = self
            .post_json(&format!("/v1/jobs/{job_id}/heartbeat"), &body)
            .await?;
        Ok(answer.outcome)
    }

    pub async fn complete(
        &self,
        job_id: i64,
        body: &CompleteRequest,
    ) -> Result<LeaseOutcome, ClientError> {
        let answer: LeaseAnswer = self
            .post_json(&format!("/v1/jobs/{job_id}/complete"), body)
            .await?;
        Ok(answer.outcome)
    }

    pub async fn fail(
        &self,
        job_id: i64,
        lease_token: &str,
        error: &str,
        disposition: FailDisposition,
    ) -> Result<LeaseOutcome, ClientError> {
        let body = FailRequest {
            lease_token: lease_token.to_owned(),
            error: error.to_owned(),
            disposition,
        };
        let answer: LeaseAnswer = self
            .post_json(&format!("/v1/jobs/{job_id}/fail"), &body)
            .await?;
        Ok(answer.outcome)
    }

    /// The campaign as submitted: its spec and every file it names.
    pub async fn spec(&self, campaign_id: i64) -> Result<CampaignBundle, ClientError> {
        self.get_json(&format!("/v1/campaigns/{campaign_id}/spec"))
            .await
    }

    // ---- user calls ----

    /// Posts a bare spec that names no files, as YAML (which reads JSON too): the format is
    /// never guessed from the text, so a flow-style YAML spec (`{...}`) stays YAML.
    pub async fn submit(&self, spec: &str) -> Result<CampaignCreated, ClientError> {
        let r = self
            .request(reqwest::Method::POST, "/v1/campaigns", CALL_TIMEOUT)
            .header(reqwest::header::CONTENT_TYPE, "application/yaml")
            .body(spec.to_owned());
        Self::json(self.send(r).await?).await
    }

    /// Posts a campaign with every file it names (`shared::campaign::Campaign::bundle_file`
    /// makes one): the coordinator and its workers need nothing else.
    pub async fn submit_bundle(
        &self,
        bundle: &CampaignBundle,
    ) -> Result<CampaignCreated, ClientError> {
        let r = self
            .request(reqwest::Method::POST, "/v1/campaigns", CALL_TIMEOUT)
            .header(reqwest::header::CONTENT_TYPE, BUNDLE_MEDIA_TYPE)
            .json(bundle);
        Self::json(self.send(r).await?).await
    }

    pub async fn status(&self, campaign_id: i64) -> Result<CampaignStatus, ClientError> {
        self.get_json(&format!("/v1/campaigns/{campaign_id}")).await
    }

    pub async fn summary(&self, campaign_id: i64) -> Result<serde_json::Value, ClientError> {
        self.get_json(&format!("/v1/campaigns/{campaign_id}/summary"))
            .await
    }

    /// The names of a finished campaign's output files (`summary.json`, `variations.csv`,
    /// `regions.csv`, `sample.csv`, `figures/*.svg|png`).
    pub async fn file_names(&self, campaign_id: i64) -> Result<Vec<String>, ClientError> {
        self.get_json(&format!("/v1/campaigns/{campaign_id}/files"))
            .await
    }

    /// One output file of a finished campaign, byte for byte what `phevlab run` writes.
    pub async fn file(&self, campaign_id: i64, name: &str) -> Result<Vec<u8>, ClientError> {
        self.get_bytes(&format!("/v1/campaigns/{campaign_id}/files/{name}"))
            .await
    }
}

fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut source = e.source();
    while let Some(cause) = source {
        let text = cause.to_string();
        if !s.contains(&text) {
            s.push_str(": ");
            s.push_str(&text);
        }
        source = cause.source();
    }
    s
}
