//! The client binary without a server: usage errors and unreachable servers give
//! the documented exit codes. (This integration test also makes `cargo test`
//! build the `rockcut` binary that the end-to-end tests in tests/ drive.)
use std::process::Command;

fn rockcut(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rockcut"))
        .args(args)
        .env_remove("ROCKCUT_SERVER")
        .output()
        .unwrap()
}

#[test]
fn help_lists_every_command() {
    let out = rockcut(&["--help"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for c in [
        "submit", "list", "status", "watch", "forces", "cancel", "download", "plot", "schema",
    ] {
        assert!(text.contains(c), "--help lacks {c}");
    }
}

#[test]
fn exit_codes() {
    assert_eq!(
        rockcut(&["frobnicate"]).status.code(),
        Some(2),
        "usage error"
    );
    let out = rockcut(&["--server", "http://127.0.0.1:9", "list"]);
    assert_eq!(out.status.code(), Some(3), "unreachable server");
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot reach the server"));
    let out = rockcut(&["--server", "ftp://x", "list"]);
    assert_eq!(out.status.code(), Some(1));
    let out = Command::new(env!("CARGO_BIN_EXE_rockcut"))
        .args(["list"])
        .env("ROCKCUT_SERVER", "http://127.0.0.1:9")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3), "ROCKCUT_SERVER is used");
    let out = rockcut(&["download", "1"]);
    assert_eq!(out.status.code(), Some(2), "download needs -o or --vtk");
}
