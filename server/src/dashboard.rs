//! `GET /`: the dashboard, one static page (no external resources): the job list
//! and a live force plot of the chosen job, fed by the SSE stream (read with
//! fetch, so that the token goes as a header). With auth on, open `/?token=TOKEN`
//! once: the answer sets a cookie that lets the page itself load again (reload,
//! bookmark); the API accepts the token only as a header.
use axum::http::{header, Uri};
use axum::response::{Html, IntoResponse, Response};

pub const HTML: &str = include_str!("dashboard.html");

/// The cookie that opens the dashboard page (and nothing else) with auth on.
pub const TOKEN_COOKIE: &str = "rockcut_token";

pub async fn page(uri: Uri) -> Response {
    let token = uri.query().and_then(|q| {
        form_urlencoded::parse(q.as_bytes())
            .find(|(k, _)| k == "token")
            .map(|(_, v)| v.into_owned())
    });
    // Only token characters go into the header (authenticate accepted it already).
    match token.filter(|t| {
        !t.is_empty()
            && t.bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
    }) {
        Some(t) => (
            [(
                header::SET_COOKIE,
                format!("{TOKEN_COOKIE}={t}; Path=/; HttpOnly; SameSite=Strict"),
            )],
            Html(HTML),
        )
            .into_response(),
        None => Html(HTML).into_response(),
    }
}
