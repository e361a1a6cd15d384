#!/bin/sh
# Install what the end-to-end tests need, idempotently (Debian/Ubuntu, as root or with sudo):
#   - python3 with the official MCAP reader (`pip install mcap`), VTK's readers
#     (`pip install vtk`, the ParaView series check) and pandas + numpy + pyarrow
#     (the Python client's test, which pip-installs client/python itself)
#   - Debian's `chromium` for the dashboard test (headless)
#   - schemathesis (`pip install schemathesis`) for the time-bounded API fuzz test
#   - Debian's PostgreSQL (15 on bookworm) for the shared store's tests and the
#     multi-node e2e test; tests/pg.sh starts a throw-away cluster of it
# Then run the tests with ROCKCUT_E2E_STRICT=1 so that a missing tool fails them
# instead of skipping:
#   ROCKCUT_E2E_STRICT=1 cargo test --workspace
set -eu

SUDO=""
if [ "$(id -u)" != "0" ] && command -v sudo >/dev/null 2>&1; then SUDO="sudo"; fi

if ! python3 -c 'import mcap.reader' >/dev/null 2>&1; then
    python3 -m pip install --quiet mcap || python3 -m pip install --quiet --break-system-packages mcap
fi

pip_install() {
    python3 -m pip install --quiet "$@" || python3 -m pip install --quiet --break-system-packages "$@"
}
python3 -c 'import vtk' >/dev/null 2>&1 || pip_install vtk
python3 -c 'import pandas, numpy' >/dev/null 2>&1 || pip_install pandas numpy
# pyarrow: pandas' Parquet reader (the client's `format="parquet"`).
python3 -c 'import pyarrow' >/dev/null 2>&1 || pip_install pyarrow

if ! command -v schemathesis >/dev/null 2>&1; then
    python3 -m pip install --quiet schemathesis || python3 -m pip install --quiet --break-system-packages schemathesis
    # pyenv installs console scripts behind shims that need a rehash.
    if command -v pyenv >/dev/null 2>&1; then pyenv rehash || true; fi
fi

if ! command -v chromium >/dev/null 2>&1 && ! command -v chromium-browser >/dev/null 2>&1; then
    $SUDO apt-get update -q
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends chromium
fi

if ! ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 && ! command -v initdb >/dev/null 2>&1; then
    $SUDO apt-get update -q
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends postgresql
fi

python3 -c 'import mcap.reader; print("python mcap ok")'
python3 -c 'import vtk, pandas; print("python vtk", vtk.vtkVersion.GetVTKVersion(), "pandas", pandas.__version__)'
schemathesis --version
(chromium --version || chromium-browser --version)
ls /usr/lib/postgresql/*/bin/initdb 2>/dev/null || command -v initdb
