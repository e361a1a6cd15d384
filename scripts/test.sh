#!/usr/bin/env bash
# Runs every check on a fresh machine: installs what the tests need, then
# rustfmt, clippy (warnings are errors) and cargo test, all against Cargo.lock.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tests/setup.sh
cargo fmt --all --check
cargo clippy --locked --workspace --all-targets -- -D warnings
ROCKCUT_E2E_STRICT=1 cargo test --locked --workspace --no-fail-fast 2>&1
