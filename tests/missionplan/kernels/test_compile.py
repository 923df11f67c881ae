"""The numba kernel front (missionplan._kernels.compile): one specialisation, serial = parallel, warm-up.

The slow test runs a plan on a fresh (empty) numba cache in a child process and
checks that, once the declared signatures are warmed up, the stages themselves
compile nothing: the declared signatures are the ones the package calls.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from numba import prange

from missionplan._kernels import compile as kc
from paths import DATA


@kc.kernel(sig="f8[:] f8[:]", parallel=0.0, writes=("out",))
def _scaled_sum(x, out):  # noqa: ANN001, ANN202
    """out[i] = 2 x[i] + 1; returns the float sum of x (sequential)."""
    total = 0.0
    for i in prange(x.shape[0]):
        out[i] = 2.0 * x[i] + 1.0
    for i in range(x.shape[0]):
        total += x[i]
    return total


@pytest.fixture(autouse=True, scope="module")
def _unregister():  # type: ignore[no-untyped-def]
    yield
    kc._REGISTRY.pop(_scaled_sum.name, None)


def test_kernel__serial_and_parallel_versions_agree_bit_for_bit() -> None:
    x = np.random.default_rng(0).normal(size=10_001)
    out_s, out_p = np.empty_like(x), np.empty_like(x)
    s = _scaled_sum.serial(x, out_s)
    p = _scaled_sum.parallel(x, out_p)
    assert s == p == pytest.approx(float(np.sum(x)))
    np.testing.assert_array_equal(out_s, out_p)
    np.testing.assert_array_equal(out_s, 2.0 * x + 1.0)


def test_kernel__writable_readonly_and_strided_inputs_share_one_specialisation() -> None:
    x = np.arange(20, dtype=np.float64)
    frozen = x.copy()
    frozen.flags.writeable = False
    strided = np.stack([x, -x], axis=1)[:, 0]  # the same values, not contiguous
    both = (_scaled_sum.serial, _scaled_sum.parallel)
    results, counts = [], []
    for arg in (x, frozen, strided):
        out = np.empty(20)
        results.append((_scaled_sum(arg, out), out.copy()))  # `out` (in writes) is written in place
        counts.append(sum(len(d.overloads) for d in both))
    assert all(r[0] == results[0][0] for r in results)
    for _, out in results:
        np.testing.assert_array_equal(out, 2.0 * x + 1.0)
    assert counts[0] == counts[1] == counts[2], "a read-only or strided input compiled another specialisation"
    assert x.flags.writeable  # the caller's array is left as it was


def test_kernel__bad_declarations_are_refused() -> None:
    def f(a, b):  # noqa: ANN001, ANN202
        return a

    with pytest.raises(ValueError, match="writes names unknown parameters"):
        kc.Kernel(f, parallel=None, writes=("c",), sig="f8 f8", stages=(), compile_s=1.0)
    with pytest.raises(ValueError, match="parallel must be"):
        kc.Kernel(f, parallel=-1.0, writes=(), sig="f8 f8", stages=(), compile_s=1.0)


def test_kernels__stage_selection_and_unknown_names() -> None:
    grid = {k.name for k in kc.kernels("grid")}
    assert "geometry.points_mesh_distance" in grid and "geometry.segments_keep_clearance" in grid
    assert all("ga" in k.stages or "graph" in k.stages for k in kc.kernels("ga"))
    with pytest.raises(ValueError, match="unknown kernel stage or name 'gird'"):
        kc.kernels("gird")


_CHILD = textwrap.dedent(
    """
    import json, sys
    import numba.core.event as ev
    from missionplan._kernels.compile import _CompileWatch, _watching
    from missionplan.planning.pipeline import warm_stage_kernels
    import missionplan
    from missionplan.site import load_site

    ticks = []
    report = {}
    from missionplan._kernels.compile import warm_kernels
    r = warm_kernels(["grid", "visibility", "safety", "ga"], progress=lambda label, f: ticks.append(f))
    report["warm_compiled"] = list(r.compiled)
    site = load_site(sys.argv[1], {"optimizer.method": "ga", "optimizer.ga.generations": 3,
                                   "optimizer.ga.population": 30})
    watch = _CompileWatch()
    with _watching(watch):
        missionplan.plan(site)
    report["stage_compiled"] = sorted(set(n for n in watch.compiled if n.startswith("missionplan.")))
    report["ticks"] = ticks
    print(json.dumps(report))
    """
)


@pytest.mark.slow
def test_warm_kernels__on_a_cold_cache_the_stages_compile_nothing_more(tmp_path) -> None:  # type: ignore[no-untyped-def]
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), NUMBA_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", _CHILD, str(DATA / "e2e" / "tiny" / "site.toml")],
                         env=env, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report["warm_compiled"], "a fresh cache must compile the declared kernels"
    assert report["ticks"] == sorted(report["ticks"]) and report["ticks"][-1] == 1.0
    # only undeclared helpers may still compile (none today): every public kernel came from the warm-up
    assert report["stage_compiled"] == [], report["stage_compiled"]
