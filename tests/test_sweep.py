"""fjr_pin.sweep / grid: a grid of settings run in worker processes, results in order.

The reference for every parallel sweep is the same function called in a plain loop
in this process; a real gain sweep of a flexible-joint run must give the same
numbers from the workers as from the serial loop (the runs are deterministic).
"""

from __future__ import annotations

import numpy as np
import pytest

import fjr_pin as fp
from fjr_pin import DivergenceError, ParameterError, PointError, SweepError


def test_grid_is_the_cartesian_product_last_axis_fastest():
    pts = fp.grid(kp=[1.0, 2.0], kd=[0.1, 0.2, 0.3])
    assert len(pts) == 6
    assert pts[0] == {"kp": 1.0, "kd": 0.1} and pts[2] == {"kp": 1.0, "kd": 0.3}
    assert pts[3] == {"kp": 2.0, "kd": 0.1}


@pytest.mark.parametrize(
    "axes, match",
    [({}, "at least one"), ({"kp": []}, "empty"), ({"kp": 3.0}, "list of values"),
     ({"kp": "abc"}, "list of values")],
)  # fmt: skip
def test_grid_refuses_bad_axes(axes, match):
    with pytest.raises(ParameterError, match=match):
        fp.grid(**axes)


def test_parallel_sweep_equals_the_serial_loop_on_a_gain_sweep(pendulum):
    """MotorPD gains on the flexible pendulum: forked workers (the closure over the plant
    is inherited, not pickled) give bit-identical final states to the loop here."""
    plant = fp.FlexibleJointPlant(pendulum, fp.FlexibleJoints(500.0, 0.05))

    def final_q(kp, kd):
        r = fp.simulate(plant, fp.MotorPD(kp, kd, [0.3]), 0.3, 1e-3)
        return r.q[-1].copy()

    points = fp.grid(kp=[5.0, 10.0, 20.0], kd=[0.5, 1.0])
    serial = [final_q(**p) for p in points]
    parallel = fp.sweep(final_q, points, workers=2)
    assert len(parallel) == len(points)
    for a, b in zip(serial, parallel, strict=True):
        np.testing.assert_array_equal(a, b)
    # the runs differ from each other: the order of the results matters
    assert len({float(x[0]) for x in serial}) == len(points)


def _fails_at_two(a):
    if a == 2:
        raise DivergenceError("diverged at t = 0.1 s", time=0.1, signal="dq")
    return a * 10


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_point_is_recorded_or_raised_with_its_setting(workers):
    out = fp.sweep(_fails_at_two, fp.grid(a=[1, 2, 3]), workers=workers, errors="record")
    assert out[0] == 10 and out[2] == 30
    assert isinstance(out[1], PointError) and out[1].type == "DivergenceError"
    assert out[1].point == {"a": 2} and "diverged at t = 0.1 s" in str(out[1])
    with pytest.raises(SweepError, match=r"\{'a': 2\}.*DivergenceError") as info:
        fp.sweep(_fails_at_two, fp.grid(a=[1, 2, 3]), workers=workers)
    assert info.value.point == {"a": 2}
    assert isinstance(info.value.__cause__, DivergenceError)
    assert info.value.__cause__.time == 0.1  # the error survived the trip back intact


def test_sweep_input_checks():
    with pytest.raises(ParameterError, match="callable"):
        fp.sweep(3, [{"a": 1}])
    with pytest.raises(ParameterError, match="workers"):
        fp.sweep(abs, [{"x": 1}], workers=0)
    with pytest.raises(ParameterError, match="errors"):
        fp.sweep(abs, [{"x": 1}], errors="ignore")
    assert fp.sweep(abs, [], workers=2) == []
