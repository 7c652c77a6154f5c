//! The dashboard: the pages a person watches campaigns in, served under `/ui/` from assets
//! compiled into the binary (`include_str!` of `coordinator/ui/`: no CDN, no file read at run
//! time, nothing fetched from outside). Every page is the same shell; its script reads the
//! path and asks the API for the data, with the token the user typed (kept in the browser's
//! session storage, sent as a bearer header, never put in a URL). The shells and assets hold no
//! data, so they are served without a token. Every answer here carries a Content-Security-Policy
//! that allows scripts, styles and connections to this origin only and no inline script or
//! style: text from a spec reaches the page through `textContent`, and even an injected tag
//! could not run.

use std::sync::Arc;

use axum::extract::Path;
use axum::http::{header, HeaderName, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Redirect, Response};
use axum::routing::get;
use axum::Router;

use crate::api::App;
use crate::error::AppError;
use crate::store::Store;

/// The policy of every page and asset: this origin only, no inline script or style, images
/// also from `blob:` (figures are fetched with the token and shown from a blob), no framing.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'none'; script-src 'self'; \
     style-src 'self'; img-src 'self' blob:; connect-src 'self'; form-action 'none'; \
     base-uri 'none'; frame-ancestors 'none'";

/// The page shell: every dashboard path answers it, and its script draws the page.
const SHELL: &str = include_str!("../ui/index.html");

/// (name, media type, text) of every asset under `/ui/assets/`.
const ASSETS: &[(&str, &str, &str)] = &[
    (
        "app.css",
        "text/css; charset=utf-8",
        include_str!("../ui/app.css"),
    ),
    ("app.js", JS, include_str!("../ui/app.js")),
    ("api.js", JS, include_str!("../ui/api.js")),
    ("ui.js", JS, include_str!("../ui/ui.js")),
    ("list.js", JS, include_str!("../ui/list.js")),
    ("campaign.js", JS, include_str!("../ui/campaign.js")),
    ("variation.js", JS, include_str!("../ui/variation.js")),
    ("submit.js", JS, include_str!("../ui/submit.js")),
    ("icon.svg", "image/svg+xml", include_str!("../ui/icon.svg")),
];

const JS: &str = "text/javascript; charset=utf-8";

pub fn router<S: Store>() -> Router<Arc<App<S>>> {
    Router::new()
        .route("/", get(root))
        .route("/ui", get(ui))
        .route("/ui/", get(shell))
        .route("/ui/submit", get(submit_shell))
        .route("/ui/campaigns/{id}", get(campaign_shell))
        .route("/ui/campaigns/{id}/sample", get(sample_shell))
        .route("/ui/campaigns/{id}/variations/{n}", get(variation_shell))
        .route("/ui/assets/{name}", get(asset))
}

/// Headers every dashboard answer carries.
fn guarded(media_type: &'static str, body: &'static str) -> Response {
    let mut response = (StatusCode::OK, body).into_response();
    let headers = response.headers_mut();
    let mut set = |name: HeaderName, value: &'static str| {
        headers.insert(name, HeaderValue::from_static(value));
    };
    set(header::CONTENT_TYPE, media_type);
    set(header::CONTENT_SECURITY_POLICY, CONTENT_SECURITY_POLICY);
    set(header::X_CONTENT_TYPE_OPTIONS, "nosniff");
    set(header::REFERRER_POLICY, "no-referrer");
    set(header::X_FRAME_OPTIONS, "DENY");
    // Small, and a new binary may bring new assets: revalidate rather than cache blindly.
    set(header::CACHE_CONTROL, "no-cache");
    response
}

#[utoipa::path(get, path = "/", summary = "redirects to the dashboard",
    responses((status = 303, description = "to /ui/"), (status = 200, description = "the dashboard, where redirects are followed")))]
pub(crate) async fn root() -> Redirect {
    Redirect::to("/ui/")
}

#[utoipa::path(get, path = "/ui", summary = "redirects to the dashboard",
    responses((status = 303, description = "to /ui/"), (status = 200, description = "the dashboard, where redirects are followed")))]
pub(crate) async fn ui() -> Redirect {
    Redirect::to("/ui/")
}

/// The page shells: text/html without data; each page's script asks the API with the user's
/// token. One operation a path in the document (`shell_paths`).
#[utoipa::path(get, path = "/ui/", summary = "a dashboard page: the page shell (text/html, no data; the page's script asks the API with the user's token)",
    responses((status = 200, description = "text/html")))]
pub(crate) async fn shell() -> Response {
    guarded("text/html; charset=utf-8", SHELL)
}

/// The shell of a campaign's page; the id must be a whole number (400 otherwise), its
/// existence is the API's business.
#[utoipa::path(get, path = "/ui/submit", summary = "a dashboard page: the page shell (text/html, no data; the page's script asks the API with the user's token)",
    responses((status = 200, description = "text/html")))]
pub(crate) async fn submit_shell() -> Response {
    shell().await
}

#[utoipa::path(get, path = "/ui/campaigns/{id}/sample", summary = "a dashboard page: the page shell (text/html, no data; the page's script asks the API with the user's token)",
    params(("id" = i64, Path)),
    responses((status = 200, description = "text/html")))]
pub(crate) async fn sample_shell(id: Path<i64>) -> Response {
    campaign_shell(id).await
}

#[utoipa::path(get, path = "/ui/campaigns/{id}", summary = "a dashboard page: the page shell (text/html, no data; the page's script asks the API with the user's token)",
    params(("id" = i64, Path)),
    responses((status = 200, description = "text/html")))]
pub(crate) async fn campaign_shell(Path(_id): Path<i64>) -> Response {
    shell().await
}

/// The shell of a variation's page: a whole number id and a variation number in 0..=i64::MAX
/// (as the API's), 400 otherwise.
#[utoipa::path(get, path = "/ui/campaigns/{id}/variations/{n}", summary = "a dashboard page: the page shell (text/html, no data; the page's script asks the API with the user's token)",
    params(("id" = i64, Path), ("n" = u64, Path)),
    responses((status = 200, description = "text/html")))]
pub(crate) async fn variation_shell(
    Path((_id, n)): Path<(i64, i64)>,
) -> Result<Response, AppError> {
    if n < 0 {
        return Err(AppError::BadRequest(format!(
            "variation {n}: variations are numbered from 0"
        )));
    }
    Ok(shell().await)
}

#[utoipa::path(get, path = "/ui/assets/{name}", summary = "a dashboard asset compiled into the binary (script, stylesheet, icon)",
    params(("name" = String, Path)),
    responses((status = 200, description = "the asset"), (status = 404, description = "no such asset")))]
pub(crate) async fn asset(Path(name): Path<String>) -> Result<Response, AppError> {
    ASSETS
        .iter()
        .find(|(n, _, _)| *n == name)
        .map(|&(_, media_type, text)| guarded(media_type, text))
        .ok_or_else(|| AppError::NotFound(format!("no dashboard asset `{name}`")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_page_or_script_has_inline_script_style_or_a_remote_url() {
        let mut texts: Vec<(&str, &str)> = vec![("index.html", SHELL)];
        texts.extend(ASSETS.iter().map(|&(n, _, t)| (n, t)));
        for (name, text) in texts {
            for banned in [
                "http://",
                "https://",
                "innerHTML",
                "outerHTML",
                "insertAdjacentHTML",
                "document.write",
                "eval(",
                "new Function",
                " style=",
                "<style",
            ] {
                // The SVG icon names its XML namespace; nothing is fetched from it.
                if name == "icon.svg" && banned == "http://" {
                    continue;
                }
                assert!(!text.contains(banned), "{name} contains `{banned}`");
            }
        }
        // The shell's only script is an external module.
        assert_eq!(SHELL.matches("<script").count(), 1);
        assert!(SHELL.contains(r#"<script type="module" src="/ui/assets/app.js"></script>"#));
    }

    #[test]
    fn every_module_the_scripts_import_is_served() {
        for &(name, _, text) in ASSETS {
            for import in text
                .split("from \"./")
                .skip(1)
                .chain(text.split("import(\"./").skip(1))
            {
                let module = import.split('"').next().unwrap_or("");
                assert!(
                    ASSETS.iter().any(|(n, _, _)| *n == module),
                    "{name} imports {module}, which is not served"
                );
            }
        }
    }
}
