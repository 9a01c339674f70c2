"""conftest's missing_tool, the one way a test reports an absent tool: with TILTSWARM_STRICT=1 (what
tests/run.sh sets) it is a failure naming the tool; without it a loud skip. Checked by running a
throwaway test file in a child pytest, both ways."""
import os
import subprocess
import sys

from conftest import REPO


def child(tmp_path, strict):
    (tmp_path / "test_needs_tool.py").write_text(
        "from conftest import missing_tool\n\n\ndef test_needs_tool():\n    missing_tool('frobnicator (apt-get install frobnicator)')\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("TILTSWARM_STRICT", "CI")}
    if strict:
        env["TILTSWARM_STRICT"] = "1"
    env["PYTHONPATH"] = str(REPO / "tests" / "python")
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", str(tmp_path / "test_needs_tool.py")],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)


def test_strict_mode_turns_a_missing_tool_into_a_failure_naming_it(tmp_path):
    out = child(tmp_path, strict=True)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "1 failed" in out.stdout and "missing tool: frobnicator" in out.stdout, out.stdout


def test_without_strict_mode_it_is_a_loud_skip(tmp_path):
    out = child(tmp_path, strict=False)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "1 skipped" in out.stdout and "SKIPPED (not a pass): frobnicator" in out.stdout, out.stdout
