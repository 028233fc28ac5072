"""Run by tests/fake_cuda/run.sh under the fake driver: the cuda back-end through the real PyCUDA
(context, nvcc-compiled SourceModules, allocations, copies, prepared launches) == reference."""

import sys

import numpy as np

from icrcage.icr import cuda, from_mesh, run_icr
from icrcage.mesh.primitives import ico_sphere

reason = cuda.unavailable_reason()
assert reason is None, reason
dev = cuda.device()
assert isinstance(dev, cuda.PyCudaDevice) and dev.name == "Fake GPU (host emulation)", dev
failures = 0
for grid in (4, 8):
    vertices, faces = ico_sphere(grid)
    cases = [from_mesh(vertices, faces)]
    if grid == 8:  # an open mesh: a boundary loop
        centres = vertices[faces].mean(axis=1)
        cases.append(from_mesh(vertices, faces[centres[:, 2] < 0.6]))
    for el in cases:
        for theta in (10.0, 15.0, 20.0):
            ref = run_icr(el, theta, backend="reference")
            res = run_icr(el, theta, backend="cuda", triplets=True)
            cpu = run_icr(el, theta, backend="cpu", threads=1, triplets=True)
            same = (res.backend == "cuda" and res.levels == ref.levels and res.best == ref.best
                    and res.saturated == ref.saturated
                    and np.array_equal(res.element_q, ref.element_q)
                    and all(np.array_equal(res.triplets[k], cpu.triplets[k]) for k in "hij"))
            failures += not same
            print(f"n={el.n} theta={theta:g}: {'same' if same else 'DIFFERENT'} "
                  f"({len(res.levels)} levels, best {res.best and (res.best['h'], res.best['n1'])})")
auto = run_icr(from_mesh(*ico_sphere(4)), 20.0, backend="auto")
assert auto.backend == "cuda", auto.backend
print("auto ran", auto.backend)
sys.exit(1 if failures else 0)
