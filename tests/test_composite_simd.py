"""The compositing kernel (src/core/composite_slice*.{h,cpp}): its fast 1 - exp(-x)
against the exact value, and the same bits from every instruction-set variant (the
baseline x86-64 one included, which CI would otherwise never run on a machine with AVX2)."""
import hashlib
import os
import subprocess
import sys

import numpy as np
import pytest

from hybridvr import _core

LEVELS = ["baseline", "avx2", "avx512"]
AVAILABLE = LEVELS[: LEVELS.index(_core.simd_level()) + 1]


def test_one_minus_exp_neg_is_within_its_bound():
    # The bound stated in composite_slice_kernel.h: 4e-7 relative (float's rounding is 6e-8).
    x = np.concatenate([np.logspace(-30, 2, 20001), np.linspace(0, 100, 10001), [0.0, 87.9, 88.0, 1e-45]])
    x = x.astype(np.float32)
    got = _core.one_minus_exp_neg(x).astype(np.float64)
    exact = -np.expm1(-x.astype(np.float64))
    relative = np.abs(got - exact) / np.where(exact > 0, exact, 1.0)
    assert relative.max() <= 4e-7, (relative.max(), x[relative.argmax()])
    assert np.all(got[x == 0] == 0.0)
    assert np.all(np.diff(got[: 20001]) >= 0)  # monotone where x grows


def test_one_minus_exp_neg_catches_a_planted_error():
    # The same check would fail for a 1e-6 relative error (the budget) in either direction.
    x = np.logspace(-8, 1, 1000).astype(np.float32)
    exact = -np.expm1(-x.astype(np.float64))
    for wrong in (exact * (1 + 1e-6), exact * (1 - 1e-6)):
        assert (np.abs(wrong - exact) / exact).max() > 4e-7


SCENES = r"""
import hashlib, sys
import numpy as np
import hybridvr
from hybridvr import _core
from hybridvr.demo import demo_tets, demo_points, demo_grid

def digest(result):
    return hashlib.sha256(np.ascontiguousarray(result.rgba).tobytes()).hexdigest()[:16]

out = [_core.simd_level()]
d = demo_tets(target_tets=3000, seed=1)
values = d["point_data"]["density"].copy()
values[::97] = np.nan  # NaN samples are left out and counted
mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data={"density": values})
lo, hi = np.nanmin(values), np.nanmax(values)
# An opaque entry (opacity 1) sends its neighbours through the exact formula.
tf = hybridvr.TransferFunction(opacity=[(lo, 0.0), (0.5 * (lo + hi), 0.2), (hi, 1.0)], unit_distance=0.05)
r = hybridvr.render(mesh, "density", transfer_function=tf, width=45, height=37, samples=160)
out += [digest(r), r.stats["samples_nan"], r.stats["samples_composited"]]
depth = np.full((37, 45), np.inf)
depth[10:20, 5:30] = 4.0
r = hybridvr.render(mesh, "density", transfer_function=tf, width=45, height=37, samples=160,
                    background_depth=depth, early_termination=0.6)
out.append(digest(r))
cloud = demo_points(2000, seed=3)
r = hybridvr.render(cloud, width=40, height=33, samples=120)  # kernel: totals, fade
out.append(digest(r))
grid = demo_grid(24)
r = hybridvr.render(grid, width=41, height=35, samples=130)
out.append(digest(r))
# Clip planes: each ray composites a run of slices [ray_begin, ray_end).
r = hybridvr.render(grid, width=41, height=35, samples=130, clip_planes=[((0.1, 0, 0), (1, 0.2, 0.1)),
                                                                         ((0, 0, 0.3), (0, -0.3, -1))])
out.append(digest(r))
print(" ".join(map(str, out)))
"""


def run_scenes(level):
    env = dict(os.environ, HYBRIDVR_SIMD=level, OMP_NUM_THREADS="2")
    done = subprocess.run([sys.executable, "-c", SCENES], env=env, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout.splitlines()[-1].split()  # (an editable install may print its rebuild first)


@pytest.mark.skipif(len(AVAILABLE) < 2, reason="this processor has only the baseline variant")
def test_every_variant_gives_the_same_bits():
    results = {level: run_scenes(level) for level in AVAILABLE}
    for level, words in results.items():
        assert words[0] == level  # the cap took effect
    reference = results[AVAILABLE[0]][1:]
    assert int(reference[1]) > 0  # the scene has NaN samples
    for level in AVAILABLE[1:]:
        assert results[level][1:] == reference, level
