#!/usr/bin/env bash
# Build the `lesc` image without Docker Hub (issue 12; docs/deployment.md).
#
#   deploy/build-image.sh                       # Debian base by debootstrap, torch wheel from /opt/wheels
#   deploy/build-image.sh --base python:3.11-slim --wheels ~/wheels --tag lesc:dev
#
# Options:
#   --base IMAGE      build FROM this image (needs python3 with venv and useradd); default: make
#                     lesc-base:<suite> from Debian packages with debootstrap (root; once, then reused)
#   --wheels DIR      local wheels, at least torch==2.13.0's CPU wheel (default /opt/wheels if it exists);
#                     without one the build takes torch from https://download.pytorch.org/whl/cpu
#   --tag TAG         image name (default lesc:latest)
#   --suite S         Debian suite for the base (default bookworm: Python 3.11, as torch's cp311 wheel)
#   --mirror URL      Debian mirror (default http://deb.debian.org/debian)
#   --rebuild-base    make the Debian base again even if it exists
#   --ca-bundle FILE  CA certificates pip trusts during the build (default: pip's own `global.cert`, else
#                     /etc/ssl/certs/ca-certificates.crt): needed behind a TLS-inspecting proxy. Build stage
#                     only; the image keeps Debian's CA set.
#
# The build context is a small staging directory (not the work tree): requirements.txt from
# pyproject.toml, constraints.txt from this checkout's .venv (the versions the tests passed with), the
# wheels, and project/ with only what the image needs. The build runs with --network host (the engine
# here is started with --bridge=none), so pip reaches PyPI directly. Prints the build time and image size.
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
BASE="" WHEELS="" TAG="lesc:latest" SUITE="bookworm" MIRROR="http://deb.debian.org/debian" REBUILD_BASE=0 CA=""
[[ -d /opt/wheels ]] && WHEELS=/opt/wheels
while [[ $# -gt 0 ]]; do
  case "$1" in
    --base) BASE="$2"; shift 2 ;;
    --wheels) WHEELS="$2"; shift 2 ;;
    --tag) TAG="$2"; shift 2 ;;
    --suite) SUITE="$2"; shift 2 ;;
    --mirror) MIRROR="$2"; shift 2 ;;
    --rebuild-base) REBUILD_BASE=1; shift ;;
    --ca-bundle) CA="$2"; shift 2 ;;
    -h|--help) sed -n '2,24p' "$0"; exit 0 ;;
    *) echo "build-image.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
docker info >/dev/null 2>&1 || { echo "build-image.sh: no Docker engine answers (docs/deployment.md: start dockerd)" >&2; exit 1; }
PY="$(command -v python3)"
[[ -x "$ROOT/.venv/bin/python" ]] && PY="$ROOT/.venv/bin/python"
t0=$(date +%s)

# ------------------------------------------------------------------ base image from Debian packages
if [[ -z "$BASE" ]]; then
  BASE="lesc-base:$SUITE"
  if [[ $REBUILD_BASE == 1 ]] || ! docker image inspect "$BASE" >/dev/null 2>&1; then
    command -v debootstrap >/dev/null || { echo "build-image.sh: needs debootstrap (apt-get install debootstrap) or --base IMAGE" >&2; exit 1; }
    [[ $(id -u) == 0 ]] || { echo "build-image.sh: debootstrap needs root (or pass --base IMAGE)" >&2; exit 1; }
    rootfs="$(mktemp -d /tmp/lesc-rootfs.XXXXXX)"
    trap 'rm -rf "$rootfs"' EXIT
    echo "== base: debootstrap --variant=minbase $SUITE ($MIRROR)"
    debootstrap --variant=minbase --include=python3,python3-venv,ca-certificates "$SUITE" "$rootfs" "$MIRROR" >/dev/null
    # documentation, locales and package lists: not needed at run time
    rm -rf "$rootfs"/usr/share/{doc,man,info,locale}/* "$rootfs"/var/lib/apt/lists/* "$rootfs"/var/cache/apt/*.bin \
      "$rootfs"/var/log/*
    tar -C "$rootfs" --numeric-owner -c . | docker import -c 'CMD ["/bin/bash"]' - "$BASE" >/dev/null
    rm -rf "$rootfs"; trap - EXIT
  fi
  echo "== base: $BASE ($(docker image inspect -f '{{.Size}}' "$BASE" | awk '{printf "%.0f MB", $1/1e6}'))"
fi

# ------------------------------------------------------------------ staging context
ctx="$(mktemp -d /tmp/lesc-context.XXXXXX)"
trap 'rm -rf "$ctx"' EXIT
mkdir -p "$ctx/wheels" "$ctx/project"
"$PY" - "$ROOT/pyproject.toml" > "$ctx/requirements.txt" <<'PYEOF'
import sys, tomllib
print("\n".join(tomllib.load(open(sys.argv[1], "rb"))["project"]["dependencies"]))
PYEOF
if [[ -x "$ROOT/.venv/bin/pip" ]]; then
  "$ROOT/.venv/bin/pip" freeze --exclude-editable | grep -v '^-e ' | grep -iv '^lesc' > "$ctx/constraints.txt" || true
else
  : > "$ctx/constraints.txt"
fi
if [[ -z "$CA" ]]; then
  CA="$(pip config get global.cert 2>/dev/null || true)"
  [[ -f "$CA" ]] || CA=/etc/ssl/certs/ca-certificates.crt
fi
if [[ -f "$CA" ]]; then cp "$CA" "$ctx/build-ca.crt"; else : > "$ctx/build-ca.crt"; fi
if [[ -n "$WHEELS" ]]; then
  # hard links where possible (same file system), else copies; only what the requirements can use
  for w in "$WHEELS"/*.whl; do [[ -e "$w" ]] && { ln "$w" "$ctx/wheels/" 2>/dev/null || cp "$w" "$ctx/wheels/"; }; done
fi
ls "$ctx"/wheels/torch-2.13.0* >/dev/null 2>&1 \
  || echo "== no torch 2.13.0 wheel in '${WHEELS:-none}': the build takes it from download.pytorch.org/whl/cpu"
(cd "$ROOT" && cp -r pyproject.toml README.md lesc_core services deploy configs "$ctx/project/")
find "$ctx/project" \( -name '__pycache__' -o -name '*.egg-info' -o -name secrets \) -prune -exec rm -rf {} +

# ------------------------------------------------------------------ build
echo "== docker build -t $TAG (FROM $BASE)"
DOCKER_BUILDKIT=0 docker build --network host --build-arg "BASE=$BASE" -f "$ROOT/deploy/Dockerfile" -t "$TAG" "$ctx"
t1=$(date +%s)
size=$(docker image inspect -f '{{.Size}}' "$TAG")
echo "== built $TAG in $((t1 - t0)) s: $(awk -v s="$size" 'BEGIN {printf "%.0f MB", s/1e6}')"
