#!/usr/bin/env bash
# Quick start, command 2: set up (first time only) and run the test suite;
# extra arguments go to pytest (e.g. -m "not slow").
source "$(dirname "${BASH_SOURCE[0]}")/_setup.sh"
# System tools some tests use: Chromium (replay screenshot) and graphviz (dot).
if ! command -v chromium >/dev/null 2>&1 || ! command -v dot >/dev/null 2>&1; then
  if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
    echo "[setup] installing chromium and graphviz from Debian"
    (apt-get update -qq && apt-get install -y -qq chromium graphviz >/dev/null) \
      || echo "[setup] warning: could not install chromium/graphviz"
  fi
fi
# the house style first (pyproject.toml [tool.ruff]): a lint error fails the run like a test
ruff check --quiet . || { echo "[test] ruff check failed (run: ruff check .)"; exit 1; }
exec python -m pytest "$@"
