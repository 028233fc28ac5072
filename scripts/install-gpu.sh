#!/usr/bin/env bash
# Install the GPU extra (environment.gpu.lock: pycuda and what it needs) into a Python environment.
#
#   scripts/install-gpu.sh                      (make gpu: into .venv)
#   scripts/install-gpu.sh PYTHON [PIP_ARGS...] (another interpreter/venv; extra pip arguments,
#                                                e.g. --no-index --find-links WHEELHOUSE offline)
#
# pycuda ships only as a source distribution, so pip compiles it here, against this machine's
# CUDA toolkit and NVIDIA driver. It needs:
#   - nvcc on PATH (the CUDA toolkit; CUDA_ROOT may name the toolkit's folder instead), with the
#     toolkit's include/cuda.h;
#   - the driver library libcuda to link against: the toolkit's lib64/stubs/libcuda.so, or the
#     NVIDIA driver's libcuda.so.1 (found through ldconfig; CUDA_DRIVER_LIB_DIR may name its folder);
#   - gcc/g++ and the Python headers of PYTHON (Debian/Ubuntu: python3.11-dev);
#   - numpy and setuptools in PYTHON (both in environment.lock): the build runs without build
#     isolation, so pip fetches nothing unpinned.
# Every package is checked against the hashes of environment.gpu.lock (pip --require-hashes).
# Running the kernels later also needs an NVIDIA GPU and its driver; nvcc compiles them at run time.
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
py=${1:-$root/.venv/bin/python}
[[ $# -gt 0 ]] && shift
lock=${GPU_LOCK:-$root/environment.gpu.lock}

log() { printf '[gpu] %s\n' "$*"; }
die() { printf 'error: %s\n' "$*" >&2; exit 1; }

[[ -f "$lock" ]] || die "$lock not found"
[[ -x "$py" ]] || die "no Python at $py (make venv builds .venv first)"

# --- the CUDA toolkit -------------------------------------------------------------------------
cuda_root=${CUDA_ROOT:-}
if [[ -z "$cuda_root" ]]; then
  command -v nvcc >/dev/null 2>&1 ||
    die "nvcc is not on PATH: install the CUDA toolkit and put its bin/ on PATH (or set CUDA_ROOT)"
  # nvcc may be a wrapper script: ask it where it lives (_HERE_ is the toolkit's bin/).
  here=$(nvcc --dryrun -c -x cu /dev/null -o /dev/null 2>&1 | sed -n 's/^#\$ _HERE_=//p' | head -n1)
  [[ -n "$here" ]] || here=$(dirname "$(command -v nvcc)")
  cuda_root=$(cd "$here/.." && pwd)
fi
[[ -x "$cuda_root/bin/nvcc" ]] || die "no nvcc in $cuda_root/bin (set CUDA_ROOT to the CUDA toolkit's folder)"
[[ -f "$cuda_root/include/cuda.h" ]] || die "no $cuda_root/include/cuda.h: the CUDA toolkit's headers are missing"

# --- the driver library to link against -----------------------------------------------------
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
drv_dir=${CUDA_DRIVER_LIB_DIR:-}
if [[ -z "$drv_dir" ]]; then
  for d in "$cuda_root/lib64/stubs" "$cuda_root/lib/stubs" "$cuda_root/targets/x86_64-linux/lib/stubs" \
           "$cuda_root/lib64" /usr/lib/x86_64-linux-gnu /usr/lib64 /usr/local/nvidia/lib64; do
    if [[ -e "$d/libcuda.so" ]]; then drv_dir=$d; break; fi
  done
fi
if [[ -z "$drv_dir" ]]; then
  # Only the driver's versioned library (libcuda.so.1): link through a private libcuda.so link.
  so1=$( (ldconfig -p 2>/dev/null || true) | sed -n 's/^[[:space:]]*libcuda\.so\.1 (.*x86-64.*) => //p' | head -n1)
  [[ -z "$so1" && -e /usr/local/nvidia/lib64/libcuda.so.1 ]] && so1=/usr/local/nvidia/lib64/libcuda.so.1
  [[ -n "$so1" ]] || die "libcuda not found (neither the toolkit's lib64/stubs/libcuda.so nor the NVIDIA driver's libcuda.so.1): install the NVIDIA driver, or set CUDA_DRIVER_LIB_DIR"
  mkdir -p "$tmp/lib"
  ln -s "$so1" "$tmp/lib/libcuda.so"
  drv_dir="$tmp/lib"
elif [[ ! -e "$drv_dir/libcuda.so" ]]; then
  die "CUDA_DRIVER_LIB_DIR=$drv_dir holds no libcuda.so"
fi

# --- compiler and headers ---------------------------------------------------------------------
command -v g++ >/dev/null 2>&1 || die "g++ is not on PATH (Debian/Ubuntu: apt-get install g++)"
inc=$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
[[ -f "$inc/Python.h" ]] || die "no Python.h in $inc: install the Python headers (Debian/Ubuntu: python3-dev for $("$py" -c 'import sys; print("python%d.%d" % sys.version_info[:2])'))"
"$py" -c 'import numpy, setuptools' 2>/dev/null ||
  die "$py lacks numpy or setuptools, which the pycuda build uses (make venv installs both)"

# pycuda's setup reads its options from ~/.aksetup-defaults.py: a private HOME for the build holds
# them (toolkit, driver library, no cuRAND / OpenGL wrappers: the ICR kernels use neither).
cat >"$tmp/.aksetup-defaults.py" <<EOF
CUDA_ROOT = '$cuda_root'
CUDA_INC_DIR = ['$cuda_root/include']
CUDADRV_LIB_DIR = ['$drv_dir']
CUDA_ENABLE_CURAND = False
CUDA_ENABLE_GL = False
USE_SHIPPED_BOOST = True
EOF

log "building pycuda against $cuda_root ($("$cuda_root/bin/nvcc" --version | sed -n 's/.*release \([0-9.]*\).*/CUDA \1/p')), libcuda from $drv_dir"
if ! HOME="$tmp" PATH="$cuda_root/bin:$PATH" PIP_CACHE_DIR="${PIP_CACHE_DIR:-$tmp/pip-cache}" \
    "$py" -m pip --disable-pip-version-check --no-input install --require-hashes --no-build-isolation \
    "$@" -r "$lock" 2>&1 | sed -u -e "/^WARNING: Location 'file:.*' is ignored/d"; then
  die "pip could not install $lock (see above)"
fi
"$py" -c 'import pycuda, pytools; print("[gpu] pycuda", pycuda.VERSION_TEXT, "installed")' ||
  die "pycuda was installed but does not import"
