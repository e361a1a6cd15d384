//! `GET /`: the dashboard, one static page (no external resources): the job list
//! and a live force plot of the chosen job, fed by the SSE stream (read with
//! fetch, so that the token goes as a header; with auth on, open `/?token=TOKEN`).
use axum::response::Html;

pub const HTML: &str = include_str!("dashboard.html");

pub async fn page() -> Html<&'static str> {
    Html(HTML)
}
