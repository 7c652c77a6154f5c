//! Bearer tokens with three roles: `submit` (submit, cancel, retry and query campaigns), `read`
//! (query campaigns, their jobs and results: the dashboard's watchers; the submit token reads
//! too) and `worker` (claim and report jobs). Tokens come from configuration or the environment
//! and are compared in constant time. A role without a token is open, which
//! `Config::check_exposure` allows on loopback only; reading is open only when submitting is (a
//! read token alone adds a second way in, never an open one).

use phevlab_protocol::queue::AccessRole;
use subtle::ConstantTimeEq;

use crate::error::AppError;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Submit,
    /// Reading campaigns: the read token or the submit token.
    Read,
    Worker,
    /// `/metrics`, when the operator set a token for it.
    Metrics,
}

impl Role {
    fn action(self) -> &'static str {
        match self {
            Self::Submit => "submit, cancel or retry campaigns",
            Self::Read => "read campaigns",
            Self::Worker => "claim or report jobs",
            Self::Metrics => "read the metrics",
        }
    }
}

/// The configured tokens; `None` leaves that role open.
#[derive(Clone, Default)]
pub struct Tokens {
    pub submit: Option<String>,
    pub worker: Option<String>,
    /// A token that reads campaigns but changes nothing; `None`: only the submit token reads.
    pub read: Option<String>,
    /// `None`: `/metrics` is open.
    pub metrics: Option<String>,
}

impl std::fmt::Debug for Tokens {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tokens")
            .field("submit", &self.submit.as_ref().map(|_| "<set>"))
            .field("worker", &self.worker.as_ref().map(|_| "<set>"))
            .field("read", &self.read.as_ref().map(|_| "<set>"))
            .field("metrics", &self.metrics.as_ref().map(|_| "<set>"))
            .finish()
    }
}

impl Tokens {
    /// `PHEVLAB_SUBMIT_TOKEN`, `PHEVLAB_WORKER_TOKEN`, `PHEVLAB_READ_TOKEN` and
    /// `PHEVLAB_METRICS_TOKEN`, where set and non-empty.
    pub fn from_env() -> Self {
        let read = |name: &str| std::env::var(name).ok().filter(|t| !t.is_empty());
        Self {
            submit: read("PHEVLAB_SUBMIT_TOKEN"),
            worker: read("PHEVLAB_WORKER_TOKEN"),
            read: read("PHEVLAB_READ_TOKEN"),
            metrics: read("PHEVLAB_METRICS_TOKEN"),
        }
    }

    pub fn all_set(&self) -> bool {
        self.submit.is_some() && self.worker.is_some()
    }

    /// Checks the `Authorization` header value against the role's token: 401 when a token is
    /// needed and none was sent, 403 when the one sent is not this role's.
    pub fn check(&self, role: Role, authorization: Option<&str>) -> Result<(), AppError> {
        let expected = match role {
            Role::Submit => &self.submit,
            Role::Worker => &self.worker,
            Role::Metrics => &self.metrics,
            Role::Read => {
                return match self.check(Role::Submit, authorization) {
                    Ok(()) => Ok(()),
                    Err(AppError::Unauthorized) => Err(AppError::Unauthorized),
                    Err(_) => match &self.read {
                        Some(read) if sent_is(authorization, read) => Ok(()),
                        _ => Err(AppError::Forbidden(role.action())),
                    },
                };
            }
        };
        let Some(expected) = expected else {
            return Ok(());
        };
        let sent = authorization
            .and_then(|h| h.strip_prefix("Bearer "))
            .map(str::trim)
            .ok_or(AppError::Unauthorized)?;
        if bool::from(sent.as_bytes().ct_eq(expected.as_bytes())) {
            Ok(())
        } else {
            Err(AppError::Forbidden(role.action()))
        }
    }

    /// What a user's token may do: submit (the submit token, or none where submitting is
    /// open), read (the read token); 401 without a token where one is needed, 403 for any other.
    pub fn access(&self, authorization: Option<&str>) -> Result<AccessRole, AppError> {
        match self.check(Role::Submit, authorization) {
            Ok(()) => Ok(AccessRole::Submit),
            Err(AppError::Unauthorized) => Err(AppError::Unauthorized),
            Err(_) => self
                .check(Role::Read, authorization)
                .map(|()| AccessRole::Read),
        }
    }
}

/// Whether the header carries exactly `expected` as its bearer token (constant time).
fn sent_is(authorization: Option<&str>, expected: &str) -> bool {
    authorization
        .and_then(|h| h.strip_prefix("Bearer "))
        .map(str::trim)
        .is_some_and(|sent| bool::from(sent.as_bytes().ct_eq(expected.as_bytes())))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tokens() -> Tokens {
        Tokens {
            submit: Some("s3cret".into()),
            worker: Some("w0rker".into()),
            read: Some("r3ad".into()),
            metrics: None,
        }
    }

    #[test]
    fn a_missing_token_is_401_and_a_wrong_or_other_roles_token_is_403() {
        let t = tokens();
        assert!(matches!(
            t.check(Role::Submit, None),
            Err(AppError::Unauthorized)
        ));
        assert!(matches!(
            t.check(Role::Submit, Some("Bearer nope")),
            Err(AppError::Forbidden(_))
        ));
        assert!(matches!(
            t.check(Role::Submit, Some("Bearer w0rker")),
            Err(AppError::Forbidden(_))
        ));
        assert!(t.check(Role::Submit, Some("Bearer s3cret")).is_ok());
        assert!(t.check(Role::Worker, Some("Bearer w0rker")).is_ok());
    }

    #[test]
    fn the_read_token_reads_but_does_not_submit_and_the_submit_token_does_both() {
        let t = tokens();
        assert!(t.check(Role::Read, Some("Bearer r3ad")).is_ok());
        assert!(t.check(Role::Read, Some("Bearer s3cret")).is_ok());
        assert!(matches!(
            t.check(Role::Submit, Some("Bearer r3ad")),
            Err(AppError::Forbidden(_))
        ));
        assert!(matches!(
            t.check(Role::Read, Some("Bearer w0rker")),
            Err(AppError::Forbidden(_))
        ));
        assert!(matches!(
            t.check(Role::Read, None),
            Err(AppError::Unauthorized)
        ));
        assert_eq!(t.access(Some("Bearer r3ad")).ok(), Some(AccessRole::Read));
        assert_eq!(
            t.access(Some("Bearer s3cret")).ok(),
            Some(AccessRole::Submit)
        );
        assert!(matches!(
            t.access(Some("Bearer w0rker")),
            Err(AppError::Forbidden(_))
        ));
    }

    #[test]
    fn reading_is_open_only_where_submitting_is() {
        let read_only = Tokens {
            read: Some("r3ad".into()),
            ..Tokens::default()
        };
        // Submitting is open (loopback without tokens): so is reading, with any token or none.
        assert!(read_only.check(Role::Read, None).is_ok());
        let guarded = Tokens {
            submit: Some("s3cret".into()),
            ..Tokens::default()
        };
        assert!(matches!(
            guarded.check(Role::Read, None),
            Err(AppError::Unauthorized)
        ));
        assert!(matches!(
            guarded.check(Role::Read, Some("Bearer anything")),
            Err(AppError::Forbidden(_))
        ));
    }

    #[test]
    fn a_role_without_a_token_is_open() {
        let t = Tokens::default();
        assert!(t.check(Role::Worker, None).is_ok());
    }
}
