//! Starting the HTTP server: the store, the job workers, the listener, and
//! the shutdown that checkpoints running jobs first.

use super::*;

/// Serve until SIGINT or SIGTERM, then checkpoint the running jobs and stop.
pub fn serve(args: ServeArgs) -> Result<(), String> {
    std::fs::create_dir_all(args.data.join("jobs"))
        .map_err(|e| format!("{}: {e}", args.data.display()))?;
    // Nodes of a shared store share the data directory: no lock of one server.
    let shared = args.store.as_deref().is_some_and(|u| !u.trim().is_empty());
    let mut data_lock = match shared {
        true => None,
        false => Some(crate::datalock::DataLock::acquire(
            &args.data,
            &args.bind.to_string(),
        )?),
    };
    let store = Store::open_for(&args.data, args.store.as_deref())?;
    let cores = crate::default_threads();
    let workers = if store.is_shared() {
        args.jobs
    } else {
        args.jobs.max(1)
    };
    let cfg = JobsConfig {
        workers,
        exec: crate::execute::ExecConfig {
            threads: args
                .threads_per_job
                .unwrap_or((cores / workers.max(1)).max(1)),
            checkpoint_every_s: Some(args.checkpoint_interval_s).filter(|s| *s > 0.0),
            checkpoint_every_intervals: args.checkpoint_every_samples,
            limits: Some(args.limits.clone()),
            calibrations: Some(crate::calibration::CalibrationStore::in_data_dir(
                &args.data,
            )),
        },
        max_crashes: args.max_job_crashes,
        retain_s: args.retain_days.filter(|d| *d > 0.0).map(|d| d * 86_400.0),
    };
    let auth_on = args.auth == AuthMode::On;
    tracing::info!(
        "auth {} (bind {}); limits: {:?}; {:?}",
        if auth_on {
            "on: every route but /healthz needs a bearer token"
        } else {
            "off: every request acts as the admin `local`"
        },
        args.bind,
        args.limits,
        args.http
    );
    tracing::info!(
        "{workers} concurrent job(s), {} thread(s) each, data in {}",
        cfg.exec.threads,
        args.data.display()
    );
    let store = Arc::new(store);
    let jobs = if store.is_shared() {
        Jobs::start_shared(
            store.clone(),
            args.data.clone(),
            cfg,
            args.node.shared_node(),
        )
    } else {
        Jobs::start(store.clone(), args.data.clone(), cfg)
    }
    .map_err(|e| e.to_string())?;
    // Token lookups get a connection of their own: a worker's write never delays them.
    let auth_store = Store::open_for(&args.data, args.store.as_deref())?;
    let cookie = CookiePolicy {
        max_age_s: args.session_max_age_s,
        secure: args.behind_tls,
    };
    let mut state = AppState::new(
        jobs.clone(),
        Arc::new(Auth::new(auth_on, Arc::new(auth_store))),
        args.limits.clone(),
        &args.http,
        cookie,
    );
    state.downloads = Arc::new(crate::downloads::Downloads::new(&args.downloads));
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    let served: Result<(), String> = rt.block_on(async {
        let listener = tokio::net::TcpListener::bind(args.bind)
            .await
            .map_err(|e| format!("bind {}: {e}", args.bind))?;
        let addr = listener.local_addr().map_err(|e| e.to_string())?;
        if let Some(lock) = data_lock.as_mut() {
            lock.note_bind(&addr.to_string())?;
        }
        println!("rockcut-server listening on http://{addr}");
        use std::io::Write;
        let _ = std::io::stdout().flush();
        tokio::select! {
            _ = crate::net::serve(listener, app(state), args.http.clone()) => Ok(()),
            _ = shutdown_signal() => Ok(()),
        }
    });
    rt.shutdown_timeout(std::time::Duration::from_secs(1));
    tracing::info!("shutting down: checkpointing running jobs");
    jobs.shutdown();
    served
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
}
