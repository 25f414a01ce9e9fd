#!/usr/bin/env bash
# Create the project virtual environment .venv with everything armlab needs (pinned by
# constraints.txt). Works with a bare Debian python3: if the venv module has no ensurepip
# (Debian without python3-venv) pip is bootstrapped from its PyPI wheel.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv="$root/.venv"
py=${PYTHON:-python3}
if [ ! -x "$venv/bin/python" ]; then
  echo "armlab: creating $venv"
  if ! "$py" -m venv "$venv" 2>/dev/null; then
    rm -rf "$venv"
    "$py" -m venv --without-pip "$venv"
  fi
fi
if ! "$venv/bin/python" -m pip --version >/dev/null 2>&1; then
  echo "armlab: bootstrapping pip from PyPI"
  "$venv/bin/python" - <<'PY'
import json, os, subprocess, sys, tempfile, urllib.request
meta = json.load(urllib.request.urlopen("https://pypi.org/pypi/pip/26.3/json", timeout=60))
url = next(u["url"] for u in meta["urls"] if u["filename"].endswith(".whl"))
d = tempfile.mkdtemp()
whl = os.path.join(d, url.rsplit("/", 1)[1])
urllib.request.urlretrieve(url, whl)
subprocess.check_call([sys.executable, whl + "/pip", "install", "--no-index", whl])
PY
fi
"$venv/bin/python" -m pip install -q --disable-pip-version-check "pip==26.3"
echo "armlab: installing dependencies (first run ~1 min)"
"$venv/bin/python" -m pip install -q --disable-pip-version-check -r "$root/requirements.txt" -c "$root/constraints.txt"
# The ros2 front-end, unless a real ros2cli is on PATH (it must never be shadowed).
real=$(PATH=$(echo "$PATH" | tr ':' '\n' | grep -vxF "$venv/bin" | paste -sd:) command -v ros2 || true)
if [ -z "$real" ]; then
  install -m 0755 "$root/tools/ros2" "$venv/bin/ros2"
else
  echo "armlab: using the installed ros2cli at $real"
  rm -f "$venv/bin/ros2"
fi
