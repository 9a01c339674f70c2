#!/usr/bin/env bash
# Preflight of the test command (tests/run.sh): every tool some test needs must be present, so
# that no test can pass by skipping. Prints one line per missing tool, naming it, and exits 1.
# Usage: tests/preflight.sh PYTHON   (the interpreter pytest runs with; its venv holds the tools)
# Uses only shell builtins, so a test can run it with a PATH that hides one tool.
set -u
py=${1:?usage: tests/preflight.sh PYTHON}
bin=${py%/*}
missing=()
"$py" -c "import mavsdk" >/dev/null 2>&1 || missing+=("MAVSDK (python: import mavsdk failed; pip install -r tests/requirements.txt)")
[ -e "$bin/mavproxy.py" ] || command -v mavproxy.py >/dev/null 2>&1 || missing+=("MAVProxy (mavproxy.py; pip install -r tests/requirements.txt)")
[ -e "$bin/mavlogdump.py" ] || missing+=("mavlogdump (mavlogdump.py from pymavlink, next to $py)")
command -v tmux >/dev/null 2>&1 || missing+=("tmux (apt-get install tmux)")
if [ ${#missing[@]} -gt 0 ]; then
  for m in "${missing[@]}"; do
    echo "tests/preflight.sh: missing: $m" >&2
  done
  exit 1
fi
