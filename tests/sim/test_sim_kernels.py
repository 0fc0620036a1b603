"""The numba kernels: the BE step solves its equations, and the on-disk cache is not stale."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from daq.sim import lugre, main_stage, two_stage
from daq.sim.params import load_params
from daq.sim.plant import make_plant

P = lugre.spool_vector(load_params(), 0)
H = 1e-4


@settings(max_examples=300, deadline=None)
@given(x0=st.floats(-2e-3, 2e-3), v0=st.floats(-0.2, 0.2), z0=st.floats(-5e-5, 5e-5),
       force=st.floats(-500.0, 500.0), at_centre=st.booleans())
def test_spool_step_solves_backward_euler_with_set_valued_preload(
        x0: float, v0: float, z0: float, force: float, at_centre: bool) -> None:
    x0, v0 = (0.0, 0.0) if at_centre else (x0, v0)
    x1, v1, z1, ff, vm = lugre.spool_step(P, 0.0, x0, v0, z0, force, 0.0, H)
    fs, fc, vs, s2 = lugre.friction_row(P, v0, 0.0)
    a = abs(v0) / lugre.g_of_v(v0, fs, fc, vs, P[lugre.S0])
    assert (v1, vm) == (pytest.approx(vm, abs=1e-15), pytest.approx((x1 - x0) / H, abs=1e-12))
    assert z1 == pytest.approx(z0 + H * (v1 - a * z1), rel=1e-9, abs=1e-18)
    assert ff == pytest.approx(P[lugre.S0] * z1 + P[lugre.S1] * (v1 - a * z1) + s2 * v1,
                               rel=1e-9, abs=1e-9)
    # momentum balance; the preload's sign s must lie in sign(x1) (any of [-1, 1] at x1 = 0)
    rest = force - P[lugre.KSPR] * x1 - ff - P[lugre.MASS] * (v1 - v0) / H
    s = rest / P[lugre.PRELOAD]
    if x1 == 0.0:
        assert -1.0 - 1e-9 <= s <= 1.0 + 1e-9
    else:
        assert s == pytest.approx(math.copysign(1.0, x1), abs=1e-6)


@pytest.mark.parametrize("module,fidelity", [(main_stage, "main_stage"), (two_stage, "two_stage")])
def test_cached_kernel_matches_its_python_source(module, fidelity: str) -> None:
    """numba does not invalidate a cached kernel when a callee in another file (lugre.py)
    changes; this catches a stale cache (fix: delete daq/sim/__pycache__/*.nb[ic])."""
    plant = make_plant(load_params(), fidelity=fidelity)
    for i in (0.4, -0.7, 1.2):
        plant.step(i, True, 7e-3)
    st0 = plant._st.copy()
    fast, slow = st0.copy(), st0.copy()
    module.run(fast, plant._p, 0.9, 10, H)
    module.run.py_func(slow, plant._p, 0.9, 10, H)
    np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-15)
    assert not np.array_equal(fast, st0)
