#!/usr/bin/env bash
# Check the cuda back-end's PyCUDA code without a GPU: the real pycuda (built with
# scripts/install-gpu.sh), real nvcc compiling the kernels for SourceModule, and a fake libcuda.so.1
# (fake_libcuda.c) whose kernel launches run the host emulation of the same kernels.
#
#   tests/fake_cuda/run.sh PYTHON     PYTHON: an interpreter with pycuda, numpy and numba
#                                     (e.g. a scratch venv: python3.11 -m venv /tmp/gv;
#                                     /tmp/gv/bin/pip install numpy numba setuptools;
#                                     CUDA_DRIVER_LIB_DIR=<dir of a libcuda.so with the driver's
#                                     symbols> scripts/install-gpu.sh /tmp/gv/bin/python)
# Not part of the test suite (pycuda is not in environment.lock).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/../.." && pwd)
py=${1:?usage: tests/fake_cuda/run.sh PYTHON}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

drv=$("$py" -c 'import glob, os, pycuda; print(glob.glob(os.path.join(os.path.dirname(pycuda.__file__), "_driver*.so"))[0])')
defined=$(sed -n 's/^CUresult \(cu[A-Za-z0-9_]*\)(.*/\1/p' "$here/fake_libcuda.c" | sort -u)
nm -D --undefined-only "$drv" | awk '{print $2}' | grep '^cu' | sort -u |
  comm -23 - <(echo "$defined") | sed 's/.*/int &(void) { return 801; }/' >"$tmp/stubs.c"
gcc -shared -fPIC -Wl,-soname,libcuda.so.1 -o "$tmp/libcuda.so.1" "$here/fake_libcuda.c" "$tmp/stubs.c" -ldl
kernels=$(PYTHONPATH="$root/src" "$py" -c 'from icrcage.icr import cuda_emulator; print(cuda_emulator.build(3, 3))')
cd "$root"
mkdir -p "$tmp/pycuda-cache"
LD_LIBRARY_PATH="$tmp${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" ICR_FAKE_CUDA_KERNELS="$kernels" \
  PYTHONPATH="$root/src" PYCUDA_CACHE_DIR="$tmp/pycuda-cache" "$py" "$here/check.py"
