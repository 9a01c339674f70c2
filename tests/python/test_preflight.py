"""tests/preflight.sh, the check tests/run.sh makes before running anything: with a tool hidden
it fails (exit 1) naming that tool, and only that one; nothing is uninstalled (a PATH without
tmux, a stand-in interpreter that cannot import mavsdk and has no pymavlink scripts beside it)."""
import shutil
import subprocess
import sys

from conftest import REPO

SCRIPT = REPO / "tests" / "preflight.sh"
BASH = shutil.which("bash") or "/bin/bash"


def preflight(python, path):
    return subprocess.run([BASH, str(SCRIPT), str(python)], env={"PATH": str(path)}, capture_output=True, text=True, timeout=60)


def missing(out):
    return [line.split("missing: ", 1)[1].split(" ", 1)[0] for line in out.stderr.splitlines() if "missing: " in line]


def test_preflight_names_tmux_when_path_hides_it(tmp_path):
    empty = tmp_path / "empty-bin"
    empty.mkdir()
    out = preflight(sys.executable, empty)
    # This interpreter has MAVSDK, MAVProxy and mavlogdump (tests/requirements.txt), so tmux is
    # the only thing this PATH hides.
    assert out.returncode == 1, out
    assert missing(out) == ["tmux"], out.stderr


def test_preflight_names_the_python_tools_when_the_interpreter_lacks_them(tmp_path):
    fake = tmp_path / "bin" / "python"
    fake.parent.mkdir()
    fake.write_text("#!/bin/sh\nexit 1\n")
    fake.chmod(0o755)
    out = preflight(fake, fake.parent)
    assert out.returncode == 1, out
    assert missing(out) == ["MAVSDK", "MAVProxy", "mavlogdump", "tmux"], out.stderr


def test_preflight_passes_with_everything_present():
    # The boundary: the same check with nothing hidden (the environment tests/run.sh makes).
    tmux = shutil.which("tmux")
    assert tmux, "tmux is needed by the suite (apt-get install tmux)"
    out = preflight(sys.executable, f"{shutil.which('tmux').rsplit('/', 1)[0]}")
    assert out.returncode == 0 and out.stderr == "", out
