#!/usr/bin/env bash
# Create benchmarks/peers/.venv with the peer simulators of the matched benchmark (idempotent).
#   bash benchmarks/peers/setup.sh
# IR-SIM's PyPI name is `ir-sim` (imported as `irsim`); navground's is `navground`.
# A peer that cannot be installed is reported (with pip's error text, saved to
# benchmarks/peers/.venv/install-<name>.log) and the other one is still set up.
set -u
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
VENV="$HERE/.venv"
PYTHON="${PYTHON:-python3}"
PY="$VENV/bin/python"

if [ ! -x "$PY" ]; then
    "$PYTHON" -m venv "$VENV" || { echo "setup.sh: cannot create $VENV" >&2; exit 1; }
    "$PY" -m pip install --quiet --upgrade pip
fi

install() {  # install NAME SPEC...
    local name="$1"; shift
    if "$PY" -m pip install --quiet "$@" >"$VENV/install-$name.log" 2>&1; then
        echo "setup.sh: $name OK"
        return 0
    fi
    echo "setup.sh: $name FAILED to install; pip said:" >&2
    tail -n 20 "$VENV/install-$name.log" >&2
    return 1
}

status=0
install numpy numpy || status=1
install irsim "ir-sim==2.12.0" || status=1
install navground "navground==0.7.0" || status=1

echo "setup.sh: installed in $VENV:"
"$PY" -m pip list 2>/dev/null | grep -i -E '^(numpy|ir-sim|irsim|navground|shapely|matplotlib|scipy) ' || true
MPLBACKEND=Agg "$PY" - <<'PYEOF' 2>&1 | grep -v -i "backend"
import importlib
from importlib.metadata import version
for mod, dist in (("numpy", "numpy"), ("irsim", "ir-sim"), ("navground.sim", "navground")):
    try:
        importlib.import_module(mod)
        print(f"setup.sh: import {mod}: OK ({dist} {version(dist)})")
    except Exception as exc:  # report and go on: the other peer may still work
        print(f"setup.sh: import {mod}: FAILED: {type(exc).__name__}: {exc}")
PYEOF
exit $status
