#!/usr/bin/env bash
# The GPU check of the cuda back-end: one prepared script for a machine with an NVIDIA GPU.
#
#   benchmarks/gpu_check.sh --prepare [DIR]   here, with network and the project's .venv
#   benchmarks/gpu_check.sh OUTDIR            on the GPU machine (works offline)
#
# Phase 1, --prepare DIR (default .gpucheck/, git-ignored), fills DIR with what a GPU machine
# without network cannot fetch (a few MB; carry DIR there):
#   DIR/wheels/  pycuda's source distribution and the wheels of environment.gpu.lock, plus trimesh
#                (environment.lock's pin), for CPython $GPU_CHECK_PY (default "3.12 3.11");
#                checked against the locks' hashes when they are installed;
#   DIR/meshes/  the Table 1 meshes ($GPU_CHECK_OBJECTS, default the ten of
#                benchmarks/icr_backends.py) and banana_2000.ply (the mesh of the CPU equality
#                tests), prepared by the mesh stage (~3 s per YCB object).
#
# Phase 2, OUTDIR, on the GPU machine:
#   1. the environment, with the GPU extra built against the machine's CUDA (scripts/install-gpu.sh;
#      pycuda compiles from source: nvcc, cuda.h, g++, Python headers and the driver's libcuda are
#      needed, ~1-2 min):
#      - default, offline: the machine's python3 ($PYTHON) with its own numpy, numba, scipy,
#        pandas, tabulate and pytest (the workplace's CUDA image has them, with Python 3.12);
#        trimesh and the GPU extra go from DIR/wheels into a private folder (pip --target
#        --no-index --require-hashes), put first on PYTHONPATH with src/;
#      - GPU_CHECK_ENV=full: a venv from environment.lock + environment.gpu.lock (needs python3.11
#        and pip access to every package of the lock: an index, or PIP_FIND_LINKS);
#   2. the tests: pytest tests/test_icr_cuda.py (cuda == reference on the CPU equality meshes,
#      cuda == cpu on the 20480-triangle sphere; banana_2000 from DIR/meshes) -> OUTDIR/tests.log;
#   3. Table 1 on this machine: benchmarks/icr_backends.py --variants cpu-t<cores> cuda-t1
#      --baseline cpu-t<cores> at theta = $GPU_CHECK_THETAS (default 20, the slowest) on
#      DIR/meshes -> OUTDIR/table1.csv, table1.md;
#   OUTDIR/timings.json: every row's times, the speed-ups, the issue's targets met or not, the
#   phases' durations; OUTDIR/environment.txt: GPU, driver, nvcc, versions; OUTDIR/gpu_check.log.
#   Budget: under 8 minutes on one H100 (phase limits GPU_CHECK_BUILD_S, _TESTS_S, _BENCH_S).
# Exit status 0 when the build, the tests and the benchmark (all variants agree) pass.
#
# With this workplace's device tool (the GPU machine sees the working tree, not the network):
#   here: benchmarks/gpu_check.sh --prepare; then run(command="bash benchmarks/gpu_check.sh $OUT",
#   carry=[".gpucheck"], timeout_s=540); the results come back from $OUT.
set -uo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
objects=${GPU_CHECK_OBJECTS:-"sphere cube banana pitcher_base cup tomato_soup_can mustard_bottle bleach_cleanser orange power_drill"}

die() { printf 'error: %s\n' "$*" >&2; exit 1; }

# ------------------------------------------------------------------------------------------------
prepare() {
  local dir=${1:-$root/.gpucheck}
  local py=$root/.venv/bin/python
  [[ -x "$py" ]] || die "no $py: run make venv first"
  mkdir -p "$dir/wheels" "$dir/meshes"
  local pins pin v
  pins=$(grep -oE '^[A-Za-z0-9._-]+==[^ ]+' "$root/environment.gpu.lock" | grep -v '^pycuda==')
  pins+=" $(grep -oE '^trimesh==[^ ]+' "$root/environment.lock")"
  for v in ${GPU_CHECK_PY:-3.12 3.11}; do
    for pin in $pins; do
      "$py" -m pip download -q --no-deps --only-binary=:all: --dest "$dir/wheels" \
        --python-version "$v" --implementation cp \
        --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
        --platform manylinux_2_28_x86_64 --platform manylinux_2_34_x86_64 --platform any \
        "$pin" 2>&1 | grep -v "is ignored: it is neither" || true
      local name=${pin%%==*}
      ls "$dir/wheels" | grep -qi "^${name//-/_}-${pin##*==}-" ||
        die "pip download found no wheel of $pin for CPython $v"
    done
  done
  "$py" -m pip download -q --no-deps --no-build-isolation --no-binary pycuda --dest "$dir/wheels" \
    "$(grep -oE '^pycuda==[^ ]+' "$root/environment.gpu.lock")" 2>&1 | grep -v "is ignored: it is neither" || true
  ls "$dir/wheels"/pycuda-*.tar.gz >/dev/null 2>&1 || die "pip download found no pycuda sdist"
  (cd "$root" && "$py" - "$dir/meshes" $objects <<'EOF') || die "could not prepare the meshes"
import logging, sys
from pathlib import Path
sys.path.insert(0, "benchmarks")
logging.basicConfig(level=logging.WARNING)
from icr_backends import mesh_path
out = Path(sys.argv[1])
for name in sys.argv[2:]:
    print(mesh_path(name, out), flush=True)
print(mesh_path("banana", out, target=2000), flush=True)
EOF
  rm -f "$dir/meshes"/*.json.tmp 2>/dev/null || true
  printf '[gpu_check] prepared %s (%s): carry it to the GPU machine, then run benchmarks/gpu_check.sh OUTDIR\n' \
    "$dir" "$(du -sh "$dir" | cut -f1)"
}

# ------------------------------------------------------------------------------------------------
check() {
  local out=$1
  mkdir -p "$out" || die "cannot create $out"
  out=$(cd "$out" && pwd)
  local dir=${GPU_CHECK_DIR:-$root/.gpucheck}
  local tmp status=0 t0=$SECONDS py cores
  tmp=$(mktemp -d)
  trap 'rm -rf "$tmp"' RETURN
  exec > >(tee -a "$out/gpu_check.log") 2>&1
  log() { printf '[gpu_check %3ds] %s\n' "$((SECONDS - t0))" "$*"; }
  phase() { printf '%s %d\n' "$1" "$((SECONDS - $2))" >>"$tmp/phases"; }
  cd "$root"
  export NUMBA_CACHE_DIR="$tmp/numba" PYTHONUNBUFFERED=1

  { echo "# nvidia-smi"; nvidia-smi --query-gpu=name,driver_version,memory.total,memory.free --format=csv 2>&1
    echo "# nvcc"; nvcc --version 2>&1 | tail -n 2
    echo "# cpu"; nproc; grep -m1 'model name' /proc/cpuinfo
    echo "# commit"; git rev-parse --short HEAD 2>/dev/null; git status --short 2>/dev/null | head -n 20
  } >"$out/environment.txt"
  log "GPU: $(nvidia-smi --query-gpu=name,driver_version --format=csv,noheader 2>&1 | head -n1)"

  # 1. environment + GPU extra ---------------------------------------------------------------
  local t=$SECONDS
  if [[ ${GPU_CHECK_ENV:-system} == full ]]; then
    local venv=${GPU_CHECK_VENV:-/tmp/icrcage-gpu-venv}
    log "environment: venv $venv from environment.lock + environment.gpu.lock"
    python3.11 -m venv --clear "$venv" &&
      "$venv/bin/python" -m pip install -q --require-hashes -r environment.lock &&
      "$venv/bin/python" -m pip install -q --no-deps --no-build-isolation -e . &&
      timeout "${GPU_CHECK_BUILD_S:-200}" bash scripts/install-gpu.sh "$venv/bin/python" ||
      die "could not build the environment (see above)"
    py=$venv/bin/python
  else
    py=${PYTHON:-python3}
    local site=${GPU_CHECK_SITE:-/tmp/icrcage-gpu-site}
    [[ -d "$dir/wheels" ]] || die "no $dir/wheels: run benchmarks/gpu_check.sh --prepare here, with network, and carry $dir (or set GPU_CHECK_DIR)"
    log "environment: $("$py" -c 'import sys; print(sys.executable, sys.version.split()[0])') + $site (wheels from $dir/wheels)"
    "$py" -c 'import numpy, numba, scipy, pandas, pytest' ||
      die "$py lacks numpy, numba, scipy, pandas or pytest (offline mode uses the machine's own)"
    mkdir -p "$site"
    export PYTHONPATH="$site:$root/src${PYTHONPATH:+:$PYTHONPATH}"
    if ! "$py" -c 'import trimesh' 2>/dev/null; then
      awk '/^trimesh==/{p=1} p&&/^[A-Za-z0-9]/&&!/^trimesh==/{p=0} p&&!/^ *#/' environment.lock >"$tmp/trimesh.txt"
      "$py" -m pip install -q --no-deps --no-index --find-links "$dir/wheels" --target "$site" \
        --require-hashes -r "$tmp/trimesh.txt" || die "could not install trimesh from $dir/wheels"
    fi
    timeout "${GPU_CHECK_BUILD_S:-200}" bash scripts/install-gpu.sh "$py" --no-index \
      --find-links "$dir/wheels" --target "$site" || die "could not build the GPU extra (see above)"
  fi
  phase environment "$t"
  { echo "# python packages"
    "$py" -c 'import sys, numpy, numba, pycuda, pycuda.driver as d; d.init(); print(sys.version.split()[0], "numpy", numpy.__version__, "numba", numba.__version__, "pycuda", pycuda.VERSION_TEXT, "CUDA driver", d.get_driver_version(), "device", d.Device(0).name())' 2>&1
  } >>"$out/environment.txt"
  cores=$("$py" -c 'import numba; print(numba.config.NUMBA_NUM_THREADS)')
  log "$(tail -n 1 "$out/environment.txt"); cpu threads $cores"

  # 2. tests ------------------------------------------------------------------------------
  t=$SECONDS
  log "tests: pytest tests/test_icr_cuda.py"
  ICRCAGE_TEST_MESHES="$dir/meshes" timeout "${GPU_CHECK_TESTS_S:-120}" \
    "$py" -m pytest -q -rfEs -p no:cacheprovider tests/test_icr_cuda.py >"$out/tests.log" 2>&1
  local rc_tests=$?
  tail -n 25 "$out/tests.log"
  [[ $rc_tests -eq 0 ]] || { log "tests FAILED (exit $rc_tests)"; status=1; }
  grep -q "no usable CUDA device" "$out/tests.log" && { log "GPU tests were SKIPPED: no usable device"; status=1; }
  phase tests "$t"

  # 3. Table 1 on this machine ------------------------------------------------------------
  t=$SECONDS
  local have=() o
  for o in $objects; do [[ -f "$dir/meshes/$o.ply" ]] && have+=("$o"); done
  [[ ${#have[@]} -gt 0 ]] || die "no meshes in $dir/meshes"
  local thetas=${GPU_CHECK_THETAS:-20}
  log "Table 1: ${have[*]} at theta $thetas, cpu-t$cores vs cuda-t1"
  timeout "${GPU_CHECK_BENCH_S:-120}" "$py" benchmarks/icr_backends.py --objects "${have[@]}" \
    --thetas $thetas --variants "cpu-t$cores" cuda-t1 --baseline "cpu-t$cores" --repeats 3 \
    --meshes "$dir/meshes" --out "$tmp/bench" >"$tmp/bench.log" 2>&1
  local rc_bench=$?
  tail -n 20 "$tmp/bench.log"
  [[ $rc_bench -eq 0 ]] || { log "benchmark FAILED (exit $rc_bench)"; status=1; }
  phase benchmark "$t"
  [[ -f "$tmp/bench/icr_backends.csv" ]] && cp "$tmp/bench/icr_backends.csv" "$out/table1.csv"
  [[ -f "$tmp/bench/icr_backends.md" ]] && cp "$tmp/bench/icr_backends.md" "$out/table1.md"

  "$py" - "$tmp/bench/icr_backends.json" "$tmp/phases" "$out/timings.json" "cpu-t$cores" \
    "$rc_tests" "$rc_bench" "$((SECONDS - t0))" <<'EOF' || status=1
import json, sys
from pathlib import Path
bench, phases, out, cpu, rc_tests, rc_bench, total = sys.argv[1:]
data = json.loads(Path(bench).read_text()) if Path(bench).exists() else {"summary": {}, "rows": []}
rows = []
for r in data["rows"]:
    row = {k: r.get(k) for k in ("object", "triangles", "theta_deg", "best_h", "best_n1", "best_n2",
                                 "levels", "agree")}
    row.update(cpu_variant=cpu, cpu_ms=r.get(f"{cpu}_ms"), cuda_ms=r.get("cuda-t1_ms"),
               cuda_s0_ms=r.get("cuda-t1_s0_ms"), cuda_runs_ms=r.get("cuda-t1_runs_ms"),
               cpu_runs_ms=r.get(f"{cpu}_runs_ms"), speedup_cuda_vs_cpu=r.get("speedup_cuda-t1"))
    rows.append(row)
def target(rows, pick, limit, key):
    sel = [r for r in rows if pick(r) and r.get(key) is not None]
    return {"limit": limit, "met": bool(sel) and all(
        (r[key] <= limit) if key.endswith("_ms") else (r[key] >= limit) for r in sel),
        "values": {r["object"]: r[key] for r in sel}}
targets = {
    "sphere_20480_theta20_cuda_ms": target(rows, lambda r: r["object"] == "sphere", 100.0, "cuda_ms"),
    "20k_meshes_theta20_cuda_ms": target(rows, lambda r: r["object"] != "sphere", 20.0, "cuda_ms"),
    "20k_meshes_speedup_vs_cpu": target(rows, lambda r: True, 10.0, "speedup_cuda_vs_cpu"),
}
out_data = {
    "summary": data["summary"], "rows": rows, "targets": targets,
    "tests_exit": int(rc_tests), "benchmark_exit": int(rc_bench),
    "phases_s": {line.split()[0]: int(line.split()[1])
                 for line in Path(phases).read_text().splitlines()} if Path(phases).exists() else {},
    "total_s": int(total),
    "note": "times: median of 3 runs of run_icr's timing_s.total (S0 + levels, host<->device "
            "copies included, kernel compilation excluded), same machine for both variants",
}
Path(out).write_text(json.dumps(out_data, indent=2) + "\n")
print(json.dumps(targets, indent=2))
EOF
  log "done in $((SECONDS - t0)) s, exit $status; results in $out"
  return $status
}

case "${1:-}" in
  --prepare) prepare "${2:-}" ;;
  ""|-h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "${BASH_SOURCE[0]}"; exit 2 ;;
  *) check "$1" ;;
esac
