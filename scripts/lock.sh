#!/usr/bin/env bash
# Regenerate environment.lock from pyproject.toml (runtime deps + the `test` extra).
#
#   scripts/lock.sh            (or: make lock)
#
# Target: CPython 3.11 on Linux x86-64, glibc >= 2.35 (manylinux_2_35: the oldest tag for
# which open3d-cpu 0.20 and pymeshlab 2025.x have wheels; with manylinux_2_28 the resolver
# falls back to open3d-cpu 0.18 / pymeshlab 2022.2, built for numpy 1). Every package is
# pinned with == and --hash. torch is overridden to the CPU build 2.13.0+cpu, whose wheel
# is not on PyPI: uv finds it in a local folder (TORCH_WHEEL_DIR, default /opt/wheels) and
# hashes that file, which is the file plain pip installs on these machines.
#
# Needs uv: $UV, else `uv` on PATH, else .venv/bin/uv, else it is pip-installed into a
# throw-away venv under ${TMPDIR:-/tmp}.
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

log() { printf '[lock] %s\n' "$*"; }
die() { printf 'error: %s\n' "$*" >&2; exit 1; }

wheel_dir=${TORCH_WHEEL_DIR:-/opt/wheels}
compgen -G "$wheel_dir/torch-2.13.0+cpu-cp311-cp311-*linux*x86_64.whl" >/dev/null ||
  die "no torch-2.13.0+cpu wheel for cp311 in $wheel_dir: set TORCH_WHEEL_DIR to the folder holding it"

uv=${UV:-}
if [[ -z "$uv" ]]; then
  if command -v uv >/dev/null 2>&1; then
    uv=$(command -v uv)
  elif [[ -x "$root/.venv/bin/uv" ]]; then
    uv="$root/.venv/bin/uv"
  else
    tools="${TMPDIR:-/tmp}/icrcage-lock-tools"
    if [[ ! -x "$tools/bin/uv" ]]; then
      log "installing uv into $tools"
      python3 -m venv "$tools"
      "$tools/bin/python" -m pip install -q uv 2>&1 | sed -e "/^WARNING: Location 'file:.*' is ignored/d"
    fi
    uv="$tools/bin/uv"
  fi
fi
log "using $("$uv" --version) at $uv"

tmp=$(mktemp "$root/.environment.lock.XXXXXX")
trap 'rm -f "$tmp"' EXIT
# uv keeps the pins of an existing output file where they still satisfy pyproject.toml: start from
# the current lock, so that adding a dependency adds its packages and moves no other pin
# (`uv pip compile --upgrade`, or deleting environment.lock first, re-resolves everything).
if [[ -f "$root/environment.lock" ]]; then
  cp "$root/environment.lock" "$tmp"
fi

log "resolving pyproject.toml (+ extra 'test') for CPython 3.11, x86_64-manylinux_2_35"
"$uv" pip compile pyproject.toml \
  --extra test \
  --generate-hashes \
  --python-version 3.11 \
  --python-platform x86_64-manylinux_2_35 \
  --find-links "$wheel_dir" \
  --override scripts/torch-cpu.txt \
  --custom-compile-command "scripts/lock.sh" \
  --quiet -o "$tmp" || die "uv pip compile failed (see above)"

bash "$root/scripts/check-lock.sh" "$tmp" || die "the new lock fails scripts/check-lock.sh (kept environment.lock as it was)"

mv "$tmp" "$root/environment.lock"
trap - EXIT
log "wrote environment.lock: $(grep -cE '^[A-Za-z0-9]' environment.lock) packages, torch $(sed -n 's/^torch==\([^ ]*\).*/\1/p' environment.lock)"
