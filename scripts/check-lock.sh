#!/usr/bin/env bash
# Sanity checks on a lock file (default: environment.lock): every package pinned with == and
# at least one --hash, torch is the 2.13.0 CPU build, and nothing CUDA (nvidia-*, pycuda,
# triton, cuda-*) is in it. Prints one line per problem; exit 1 if there is any.
set -euo pipefail

lock="${1:-$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/environment.lock}"
[[ -f "$lock" ]] || { echo "error: lock file not found: $lock" >&2; exit 1; }

awk '
  function flush() {
    if (name != "" && !hashed) { printf "error: %s: %s has no --hash\n", FILENAME, name; bad = 1 }
    name = ""; hashed = 0
  }
  /^[[:space:]]*#/ || /^[[:space:]]*$/ { next }
  /^--/ { next }                                  # global pip options (none expected)
  /^[[:space:]]+--hash=sha256:[0-9a-f][0-9a-f]*/ { hashed = 1; next }
  /^[A-Za-z0-9]/ {
    flush()
    req = $1
    if (req !~ /^[A-Za-z0-9._-]+(\[[A-Za-z0-9,._-]+\])?==[^=<>!~*]+$/) {
      printf "error: %s: not pinned with ==: %s\n", FILENAME, req; bad = 1
    }
    name = tolower(req); sub(/[][=<>!~;].*/, "", name)
    n++
    if (name ~ /^(nvidia-|cuda-|pycuda$|triton$)/) {
      printf "error: %s: CUDA package in the lock: %s\n", FILENAME, req; bad = 1
    }
    if (name == "torch") {
      torch = req
      if (req != "torch==2.13.0+cpu") {
        printf "error: %s: torch must be the CPU build torch==2.13.0+cpu, found %s\n", FILENAME, req; bad = 1
      }
    }
    if (name == "icrcage") { printf "error: %s: the project itself is in the lock\n", FILENAME; bad = 1 }
    next
  }
  { next }
  END {
    flush()
    if (torch == "") { printf "error: %s: no torch line\n", FILENAME; bad = 1 }
    if (n == 0) { printf "error: %s: no packages\n", FILENAME; bad = 1 }
    exit bad
  }
' "$lock" >&2
