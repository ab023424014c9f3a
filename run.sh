#!/usr/bin/env bash
# The two commands:  ./run.sh demo   (the main job)   ·   ./run.sh test   (the test suite)
# Both set the machine up first (scripts/setup.sh; quick once done). Extra arguments go to the command.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cmd="${1:-demo}"; shift || true
bash "$ROOT/scripts/setup.sh"
case "$cmd" in
  test) cd "$ROOT" && exec "$ROOT/.venv/bin/python" -m pytest -q "$@" ;;
  *)    cd "$ROOT" && exec "$ROOT/.venv/bin/pbrl" "$cmd" "$@" ;;
esac
