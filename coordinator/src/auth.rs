//! Bearer tokens with two roles: `submit` (submit and query campaigns) and `worker` (claim and
//! report jobs). Tokens come from configuration or the environment and are compared in constant
//! time. A role without a token is open, which `Config::check_exposure` allows on loopback only.

use subtle::ConstantTimeEq;

use crate::error::AppError;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Submit,
    Worker,
    /// `/metrics`, when the operator set a token for it.
    Metrics,
}

impl Role {
    fn action(self) -> &'static str {
        match self {
            Self::Submit => "submit or query campaigns",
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
    /// `None`: `/metrics` is open.
    pub metrics: Option<String>,
}

impl std::fmt::Debug for Tokens {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tokens")
            .field("submit", &self.submit.as_ref().map(|_| "<set>"))
            .field("worker", &self.worker.as_ref().map(|_| "<set>"))
            .field("metrics", &self.metrics.as_ref().map(|_| "<set>"))
            .finish()
    }
}

impl Tokens {
    /// `PHEVLAB_SUBMIT_TOKEN`, `PHEVLAB_WORKER_TOKEN` and `PHEVLAB_METRICS_TOKEN`, where set
    /// and non-empty.
    pub fn from_env() -> Self {
        let read = |name: &str| std::env::var(name).ok().filter(|t| !t.is_empty());
        Self {
            submit: read("PHEVLAB_SUBMIT_TOKEN"),
            worker: read("PHEVLAB_WORKER_TOKEN"),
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
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tokens() -> Tokens {
        Tokens {
            submit: Some("s3cret".into()),
            worker: Some("w0rker".into()),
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
    fn a_role_without_a_token_is_open() {
        let t = Tokens::default();
        assert!(t.check(Role::Worker, None).is_ok());
    }
}
