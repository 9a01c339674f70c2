#!/usr/bin/env bash
# The house style (STYLE.md), checked with warnings denied: formatting (rustfmt.toml), clippy's
# default lints plus the workspace's [workspace.lints] (missing docs, unsafe code) over every
# target, and rustdoc (broken intra-doc links). tests/run.sh runs it before anything long, so a
# style failure fails in minutes; it also runs alone: `bash tests/style.sh`.
# The release profile shares the build scripts and proc macros with tests/run.sh's release build;
# the python crate's PyO3 needs an interpreter to configure (PYO3_PYTHON, default python3).
set -euo pipefail
cd "$(dirname "$0")/.."
export PYO3_PYTHON="${PYO3_PYTHON:-$(command -v python3)}"

cargo fmt --all --check
cargo clippy --release --workspace --all-targets --features offboard/sdp -- -D warnings
RUSTDOCFLAGS="-D warnings" cargo doc --release --workspace --no-deps --features offboard/sdp
