#!/usr/bin/env bash
# The one test command (README "Tests"): builds everything, makes a local Python venv from
# tests/requirements.txt, runs every Rust test and then the pytest suite against the real binaries.
# Strict mode: no test may skip here; a missing tool or binary is a failure that names it.
set -euo pipefail
cd "$(dirname "$0")/.."
export TILTSWARM_STRICT=1

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/requirements.txt
.venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps -r tests/requirements-nodeps.txt

# Formatting, clippy and rustdoc with warnings denied, before the long build and tests.
export PYO3_PYTHON="$PWD/.venv/bin/python"
bash tests/style.sh

# System packages the build and the tests need, installed once if missing (needs root or sudo):
# Debian's libopenblas-dev (offboard's `sdp` feature links the system OpenBLAS, with LAPACK, for
# Clarabel's SDP cones in the NI-constrained identification) and tmux (test_monitor.py drives the
# terminal UI).
missing=()
ldconfig -p | grep libopenblas >/dev/null || missing+=(libopenblas-dev)
command -v tmux >/dev/null || missing+=(tmux)
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update && $SUDO apt-get install -y "${missing[@]}"
fi

# Every tool a test needs (MAVSDK, MAVProxy, mavlogdump, tmux), or stop here naming what is missing.
bash tests/preflight.sh .venv/bin/python

# One profile for everything: the cross-process tests fly real-time vehicles, so they want
# optimised binaries, and building a second profile would double the build on 2 cores.
# First the default build (no system library): its own refusal of SDP requests, and the
# identification of a real vehicle without the SDP. Then the full feature set for everything.
cargo build --release --workspace --bins
cargo test --release -p offboard --test ident_default_build --test ident_sitl
cargo build --release --workspace --bins --features offboard/sdp
cargo test --release --workspace --features offboard/sdp
# The Python package (python/, docs/python.md), built into target/ beside the workspace so only
# PyO3 and the binding compile here; its tests (python/tests) run with the pytest suite.
.venv/bin/python -m pip install --quiet --disable-pip-version-check ./python

export TILTSWARM_BIN_DIR="$PWD/target/release"
set +e
.venv/bin/python -m pytest tests/python python/tests -q -p no:cacheprovider "$@"
rc=$?
set -e
# pytest exits 5 when it collected nothing; that is a failure of this command, not a pass.
exit $rc
