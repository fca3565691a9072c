# Sourced by the quick-start scripts: creates ./.venv and installs the package
# (with its test extra) when pyproject.toml changed since the last install.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"
PY="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv with $($PY --version)"
  "$PY" -m venv .venv
fi
stamp=".venv/.setup-stamp"
want="$(sha1sum pyproject.toml | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "[setup] installing scenex_drake and its dependencies into .venv"
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -m pip install --quiet -e ".[test]"
  echo "$want" > "$stamp"
fi
# Only Meshcat (bound to localhost by our code) may use the network; remote packages
# stay off. 'none' would also disable Meshcat, and in pydrake 1.51 even a plain
# Parser() throws under it (scenex_drake.sim.models.make_parser copes with both).
export DRAKE_ALLOW_NETWORK=meshcat
export PATH="$REPO/.venv/bin:$PATH"
