//! `GET /`: the dashboard, one static page (no external resources): the job list
//! and a live force plot of the chosen job, fed by the SSE stream (read with
//! fetch, so that the token goes as a header). With auth on, open `/?token=TOKEN`
//! once: the page keeps the token in local storage and sends it as a header;
//! the answer sets a session cookie that lets the page itself load again
//! (reload, bookmark) and opens nothing else. The cookie holds a random session
//! id, not the token: the store keeps its hash, it expires after
//! `--session-max-age-s`, and revoking the token ends it.
use crate::api::AppState;
use crate::auth::Credential;
use axum::extract::{Extension, State};
use axum::http::header;
use axum::response::{Html, IntoResponse, Response};

pub const HTML: &str = include_str!("dashboard.html");

/// The cookie that opens the dashboard page (and nothing else) with auth on.
pub const SESSION_COOKIE: &str = "rockcut_session";

/// How the session cookie is set.
#[derive(Clone, Copy, Debug)]
pub struct CookiePolicy {
    pub max_age_s: u64,
    /// Add `Secure` (the server is reached over TLS through a proxy).
    pub secure: bool,
}

impl CookiePolicy {
    pub fn header(&self, session: &str) -> String {
        format!(
            "{SESSION_COOKIE}={session}; Path=/; Max-Age={}; HttpOnly; SameSite=Strict{}",
            self.max_age_s,
            if self.secure { "; Secure" } else { "" }
        )
    }
}

/// The page; opened with `?token=` (already accepted by `authenticate`), also
/// a new session cookie.
pub async fn page(
    State(st): State<AppState>,
    credential: Option<Extension<Credential>>,
) -> Response {
    let Some(Extension(Credential::Header(authorization))) = credential else {
        return Html(HTML).into_response();
    };
    if !st.auth.enabled {
        return Html(HTML).into_response();
    }
    let auth = st.auth.clone();
    let max_age = st.cookie.max_age_s;
    let opened =
        tokio::task::spawn_blocking(move || auth.open_session(&authorization, max_age)).await;
    match opened {
        Ok(Ok(session)) => (
            [(header::SET_COOKIE, st.cookie.header(&session))],
            Html(HTML),
        )
            .into_response(),
        Ok(Err(e)) => {
            tracing::error!("dashboard session: {e:?}");
            Html(HTML).into_response()
        }
        Err(e) => {
            tracing::error!("dashboard session: {e}");
            Html(HTML).into_response()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cookie_has_max_age_and_secure_when_behind_tls() {
        let plain = CookiePolicy {
            max_age_s: 3600,
            secure: false,
        };
        let h = plain.header("rcs_abc");
        assert_eq!(
            h,
            "rockcut_session=rcs_abc; Path=/; Max-Age=3600; HttpOnly; SameSite=Strict"
        );
        let tls = CookiePolicy {
            secure: true,
            ..plain
        };
        assert!(tls.header("x").ends_with("; Secure"));
    }
}
