#!/usr/bin/env bash
# The docker-compose cluster run for real, on loopback (issue 12; docs/deployment.md §5.4):
# up, train, --scale actor=3, a learner crash and a `docker kill`, the budget, down, MCAP read back.
#
#   deploy/compose-smoke.sh                   # builds the image first if it is missing; JSON to $TMPDIR
#   deploy/compose-smoke.sh --out bench/results/faults/compose_smoke.json   # the committed record
#   deploy/compose-smoke.sh --steps 20000     # any option of bench/compose_smoke.py
#
# Needs a Docker engine (docs/deployment.md §5.1) and docker-compose or the compose plugin.
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
PY="$ROOT/.venv/bin/python"
[[ -x "$PY" ]] || PY="$(command -v python3)"
docker info >/dev/null 2>&1 || { echo "compose-smoke.sh: no Docker engine answers (docs/deployment.md §5.1)" >&2; exit 1; }
docker image inspect lesc:latest >/dev/null 2>&1 || "$ROOT/deploy/build-image.sh"
cd "$ROOT"
exec "$PY" bench/compose_smoke.py "$@"
