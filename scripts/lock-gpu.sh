#!/usr/bin/env bash
# Regenerate environment.gpu.lock (the GPU extra: pycuda and what it needs) from
# scripts/gpu-requirements.in, constrained by environment.lock so that every package the two
# locks share keeps the base lock's version.
#
#   scripts/lock-gpu.sh
#
# Same target as scripts/lock.sh (CPython 3.11, x86_64-manylinux_2_35); every package pinned
# with == and --hash (uv writes the hashes of every file of each pinned version, so the lock
# also verifies the wheels of other CPython versions, e.g. a wheelhouse for benchmarks/gpu_check.sh).
# Needs uv: $UV, else `uv` on PATH, else .venv/bin/uv.
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

die() { printf 'error: %s\n' "$*" >&2; exit 1; }

uv=${UV:-}
if [[ -z "$uv" ]]; then
  if command -v uv >/dev/null 2>&1; then uv=$(command -v uv)
  elif [[ -x "$root/.venv/bin/uv" ]]; then uv="$root/.venv/bin/uv"
  else die "uv not found: set UV=/path/to/uv or pip install uv"
  fi
fi

tmp=$(mktemp "$root/.environment.gpu.lock.XXXXXX")
trap 'rm -f "$tmp"' EXIT
"$uv" pip compile scripts/gpu-requirements.in \
  --constraint environment.lock \
  --generate-hashes \
  --python-version 3.11 \
  --python-platform x86_64-manylinux_2_35 \
  --custom-compile-command "scripts/lock-gpu.sh" \
  --quiet -o "$tmp" || die "uv pip compile failed (see above)"
grep -q '^pycuda==' "$tmp" || die "the new lock has no pycuda line"
mv "$tmp" environment.gpu.lock
trap - EXIT
printf '[lock-gpu] wrote environment.gpu.lock: %s packages, %s\n' \
  "$(grep -cE '^[A-Za-z0-9]' environment.gpu.lock)" "$(grep -o '^pycuda==[^ ]*' environment.gpu.lock)"
