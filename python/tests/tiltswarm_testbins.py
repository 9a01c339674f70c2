"""Fixtures of the tiltswarm Python package tests, imported by the test modules (not a
conftest.py: tests/python's conftest is imported by name, `from conftest import ...`, and a second
one in the same pytest run would shadow it): the repository root and the Rust binaries (offboard,
the core_trajectory example) from $TILTSWARM_BIN_DIR (default target/release), which the agreement
tests compare the package against. A missing binary fails the test with what to build; it never
skips (a skipped agreement test would prove nothing)."""
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _bin_dirs():
    env = os.environ.get("TILTSWARM_BIN_DIR")
    return [Path(env)] if env else [REPO / "target" / "release"]


def rust_binary(rel, build):
    dirs = _bin_dirs()
    for d in dirs:
        p = d / rel
        if p.is_file() and os.access(p, os.X_OK):
            return p
    pytest.fail(f"{rel} not found in {', '.join(map(str, dirs))}: run `{build}` first (or set TILTSWARM_BIN_DIR)")


@pytest.fixture
def repo():
    return REPO


@pytest.fixture
def offboard_bin():
    return rust_binary("offboard", "cargo build --release -p offboard")


@pytest.fixture
def core_trajectory_bin():
    return rust_binary("examples/core_trajectory", "cargo build --release -p sitl --example core_trajectory")
