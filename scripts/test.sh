#!/usr/bin/env bash
# Runs every test on a fresh machine: installs what the tests need, then cargo test.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tests/setup.sh
ROCKCUT_E2E_STRICT=1 cargo test --workspace --no-fail-fast 2>&1
