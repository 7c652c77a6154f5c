//! Middleware that bounds what one request may hold and keeps browsers of other sites out.
//!
//! - [`limit_in_flight`]: at most `max_in_flight` requests are being handled at once (every path
//!   but `/healthz`); beyond, a 503 with `Retry-After` answers at once.
//! - [`read_body_within`]: a body must keep coming — no gap between chunks longer than
//!   [`BodyLimits::gap`], and all of it within [`BodyLimits::grace`] plus its size at
//!   [`BodyLimits::min_bytes_per_s`] — and may not exceed the body limit (checked on the
//!   declared length before anything is read, and on the bytes as they arrive). A slow body is
//!   answered 408, a large one 413.
//! - [`open_mode_only_from_this_machine`]: where a role is open (no token), only requests a
//!   browser cannot forge from another site: a `Host` that is a loopback name (DNS rebinding
//!   sends the attacker's name), an `Origin`, where one is sent, that is this coordinator's own,
//!   no `Sec-Fetch-Site: cross-site`, and POSTs only with a media type a cross-site form or
//!   `fetch` cannot send without a CORS preflight (which this server never grants; other write
//!   methods are always preflighted). Each refusal names the header at fault.

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::body::{Body, Bytes};
use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, Method};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use http_body_util::BodyExt as _;
use tokio::sync::Semaphore;

use crate::error::AppError;

/// Bounds of a request body's arrival.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyLimits {
    pub max_bytes: usize,
    /// The longest wait for the next chunk.
    pub gap: Duration,
    /// The time any body may take, on top of its size at `min_bytes_per_s`.
    pub grace: Duration,
    pub min_bytes_per_s: u64,
}

impl BodyLimits {
    pub fn new(max_bytes: usize) -> BodyLimits {
        BodyLimits {
            max_bytes,
            gap: Duration::from_secs(10),
            grace: Duration::from_secs(10),
            min_bytes_per_s: 64 << 10,
        }
    }

    /// When a body of `bytes` bytes must have arrived, from its start.
    fn allowed(&self, bytes: u64) -> Duration {
        self.grace + Duration::from_secs_f64(bytes as f64 / self.min_bytes_per_s.max(1) as f64)
    }
}

/// The in-flight limit's permits.
#[derive(Debug, Clone)]
pub struct InFlightLimit {
    pub permits: Arc<Semaphore>,
    pub max: usize,
}

impl InFlightLimit {
    pub fn new(max: usize) -> InFlightLimit {
        InFlightLimit {
            permits: Arc::new(Semaphore::new(max)),
            max,
        }
    }
}

/// Requests handled at once by default.
pub const DEFAULT_MAX_IN_FLIGHT: usize = 1_024;

pub async fn limit_in_flight(
    State(limit): State<InFlightLimit>,
    request: Request,
    next: Next,
) -> Response {
    let Ok(permit) = Arc::clone(&limit.permits).try_acquire_owned() else {
        return busy(format!(
            "the coordinator is handling its limit of {} requests at once; retry in a second",
            limit.max
        ));
    };
    let response = next.run(request).await;
    drop(permit);
    response
}

fn busy(message: String) -> Response {
    let mut response = AppError::Unavailable(message).into_response();
    response
        .headers_mut()
        .insert(header::RETRY_AFTER, header::HeaderValue::from_static("1"));
    response
}

pub async fn read_body_within(
    State(limits): State<BodyLimits>,
    request: Request,
    next: Next,
) -> Response {
    let declared = request
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok());
    if declared.is_some_and(|n| n > limits.max_bytes as u64) {
        return AppError::TooLarge(format!(
            "the body declares {} bytes; this coordinator takes at most {} (--max-body-bytes)",
            declared.unwrap_or(0),
            limits.max_bytes
        ))
        .into_response();
    }
    if declared == Some(0)
        || (declared.is_none() && matches!(*request.method(), Method::GET | Method::HEAD))
    {
        return next.run(request).await;
    }
    let (parts, mut body) = request.into_parts();
    let started = Instant::now();
    let mut bytes: Vec<u8> = Vec::new();
    loop {
        let elapsed = started.elapsed();
        let expected = declared
            .unwrap_or(bytes.len() as u64)
            .max(bytes.len() as u64);
        let left = limits.allowed(expected).saturating_sub(elapsed);
        let wait = left.min(limits.gap);
        let frame = match tokio::time::timeout(wait, body.frame()).await {
            Err(_) => {
                return AppError::RequestTimeout(format!(
                    "the body stopped arriving: {} bytes in {:.1} s (a body must come at {} KiB/s \
                     after {} s, with no pause over {} s)",
                    bytes.len(),
                    started.elapsed().as_secs_f64(),
                    limits.min_bytes_per_s >> 10,
                    limits.grace.as_secs(),
                    limits.gap.as_secs()
                ))
                .into_response()
            }
            Ok(None) => break,
            Ok(Some(Err(e))) => {
                return AppError::BadRequest(format!("reading the body: {e}")).into_response()
            }
            Ok(Some(Ok(frame))) => frame,
        };
        if let Ok(data) = frame.into_data() {
            if bytes.len() + data.len() > limits.max_bytes {
                return AppError::TooLarge(format!(
                    "the body is over this coordinator's limit of {} bytes (--max-body-bytes)",
                    limits.max_bytes
                ))
                .into_response();
            }
            bytes.extend_from_slice(&data);
        }
    }
    let request = Request::from_parts(parts, Body::from(Bytes::from(bytes)));
    next.run(request).await
}

/// Whether `host` (a `Host` header's value or an origin's host, with or without a port) names
/// this machine's loopback interface.
pub fn is_loopback_name(host: &str) -> bool {
    let name = host_without_port(host);
    let name = name.trim_end_matches('.').to_ascii_lowercase();
    if name == "localhost" || name.ends_with(".localhost") {
        return true;
    }
    let bare = name.trim_start_matches('[').trim_end_matches(']');
    bare.parse::<std::net::IpAddr>()
        .is_ok_and(|ip| ip.is_loopback())
}

fn host_without_port(host: &str) -> &str {
    if let Some(rest) = host.strip_prefix('[') {
        // [v6]:port
        return rest.split(']').next().unwrap_or("");
    }
    match host.rsplit_once(':') {
        Some((name, port)) if !name.contains(':') && port.bytes().all(|b| b.is_ascii_digit()) => {
            name
        }
        _ => host,
    }
}

fn port_of(host: &str) -> Option<u16> {
    let after = match host.rfind(']') {
        Some(i) => &host[i + 1..],
        None if host.matches(':').count() == 1 => &host[host.find(':').unwrap_or(0)..],
        None => "",
    };
    after.strip_prefix(':').and_then(|p| p.parse().ok())
}

/// Media types a browser sends cross-site without asking first (CORS "simple" requests).
fn is_simple_media_type(mime: &str) -> bool {
    matches!(
        mime,
        "text/plain" | "application/x-www-form-urlencoded" | "multipart/form-data"
    )
}

/// The open-mode check of one request against the coordinator's own port.
pub fn check_open_request(
    method: &Method,
    headers: &HeaderMap,
    own_port: u16,
) -> Result<(), AppError> {
    let refuse = |field: &str, message: String| AppError::ForbiddenHeader {
        field: field.to_owned(),
        message,
    };
    let host = headers
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    if !is_loopback_name(host) {
        return Err(refuse(
            "Host",
            format!(
                "this coordinator runs without tokens, so it answers only requests addressed to \
                 a loopback name (localhost, 127.0.0.1, [::1]); Host `{}` is not one (set \
                 PHEVLAB_SUBMIT_TOKEN and PHEVLAB_WORKER_TOKEN to serve other names)",
                clip(host)
            ),
        ));
    }
    if let Some(origin) = headers.get(header::ORIGIN) {
        let origin = origin.to_str().unwrap_or("");
        let own = origin
            .strip_prefix("http://")
            .filter(|rest| !rest.contains('/'))
            .is_some_and(|rest| is_loopback_name(rest) && port_of(rest) == Some(own_port));
        if !own {
            return Err(refuse(
                "Origin",
                format!(
                    "this coordinator runs without tokens and answers no other site's pages; \
                     Origin `{}` is not http://localhost:{own_port}",
                    clip(origin)
                ),
            ));
        }
    }
    if headers
        .get("sec-fetch-site")
        .is_some_and(|v| v.as_bytes().eq_ignore_ascii_case(b"cross-site"))
    {
        return Err(refuse(
            "Sec-Fetch-Site",
            "this coordinator runs without tokens and answers no cross-site request".into(),
        ));
    }
    // A cross-site DELETE or PUT is always preflighted; a POST is not when its media type is
    // one a form can send.
    if *method == Method::POST {
        let mime = headers
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.split(';').next())
            .map(|v| v.trim().to_ascii_lowercase())
            .unwrap_or_default();
        if mime.is_empty() || is_simple_media_type(&mime) {
            return Err(refuse(
                "Content-Type",
                format!(
                    "this coordinator runs without tokens, so a write must be sent as \
                     application/json, {} or application/yaml (a type another site's page \
                     cannot send without asking); got `{}`",
                    phevlab_protocol::queue::BUNDLE_MEDIA_TYPE,
                    if mime.is_empty() { "none" } else { &mime }
                ),
            ));
        }
    }
    Ok(())
}

fn clip(text: &str) -> String {
    text.chars().take(100).collect()
}

/// The state of [`open_mode_only_from_this_machine`]: the port the coordinator listens on.
#[derive(Debug, Clone, Copy)]
pub struct OwnPort(pub u16);

pub async fn open_mode_only_from_this_machine(
    State(OwnPort(port)): State<OwnPort>,
    request: Request,
    next: Next,
) -> Response {
    if let Err(e) = check_open_request(request.method(), request.headers(), port) {
        return e.into_response();
    }
    next.run(request).await
}

#[cfg(test)]
mod tests {
    use super::*;

    fn headers(pairs: &[(&str, &str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (k, v) in pairs {
            h.insert(
                header::HeaderName::from_bytes(k.as_bytes()).unwrap(),
                v.parse().unwrap(),
            );
        }
        h
    }

    #[test]
    fn loopback_names_are_told_from_others_with_or_without_a_port() {
        for ok in [
            "localhost",
            "localhost:8080",
            "127.0.0.1:1",
            "127.8.9.10",
            "[::1]:80",
            "::1",
            "app.localhost:3",
            "LOCALHOST.",
        ] {
            assert!(is_loopback_name(ok), "{ok}");
        }
        for bad in [
            "evil.com",
            "evil.com:8080",
            "10.0.0.1",
            "localhost.evil.com",
            "127.0.0.1.nip.io",
            "",
            "[::2]:80",
        ] {
            assert!(!is_loopback_name(bad), "{bad}");
        }
        assert_eq!(port_of("localhost:8080"), Some(8080));
        assert_eq!(port_of("[::1]:81"), Some(81));
        assert_eq!(port_of("localhost"), None);
    }

    #[test]
    fn open_mode_refuses_foreign_hosts_origins_and_simple_writes_naming_the_header() {
        let field_of = |r: Result<(), AppError>| match r {
            Err(AppError::ForbiddenHeader { field, .. }) => field,
            other => panic!("expected a refused header, got {other:?}"),
        };
        let get = Method::GET;
        let post = Method::POST;
        assert!(check_open_request(&get, &headers(&[("host", "127.0.0.1:9")]), 9).is_ok());
        assert_eq!(
            field_of(check_open_request(
                &get,
                &headers(&[("host", "attacker.example:9")]),
                9
            )),
            "Host"
        );
        assert_eq!(
            field_of(check_open_request(
                &get,
                &headers(&[("host", "localhost:9"), ("origin", "http://evil.example")]),
                9
            )),
            "Origin"
        );
        assert_eq!(
            field_of(check_open_request(
                &get,
                &headers(&[("host", "localhost:9"), ("origin", "http://localhost:10")]),
                9
            )),
            "Origin"
        );
        assert!(check_open_request(
            &get,
            &headers(&[("host", "localhost:9"), ("origin", "http://localhost:9")]),
            9
        )
        .is_ok());
        assert_eq!(
            field_of(check_open_request(
                &post,
                &headers(&[("host", "localhost:9"), ("content-type", "text/plain")]),
                9
            )),
            "Content-Type"
        );
        assert_eq!(
            field_of(check_open_request(
                &post,
                &headers(&[("host", "localhost:9")]),
                9
            )),
            "Content-Type"
        );
        assert!(check_open_request(
            &post,
            &headers(&[
                ("host", "localhost:9"),
                ("content-type", "application/json")
            ]),
            9
        )
        .is_ok());
        assert_eq!(
            field_of(check_open_request(
                &get,
                &headers(&[("host", "localhost:9"), ("sec-fetch-site", "cross-site")]),
                9
            )),
            "Sec-Fetch-Site"
        );
    }
}
