"""The named motions of a Simulation's groups (what programmes call) write the boundary data
the kernel reads: the same arrays as the raw ``prescribe`` with integrate's kinds."""

import functools
import math
from types import SimpleNamespace

import numpy as np

from sdec_cli.kernels import integrate
from sdec_cli.simulation import Simulation, free_boundary


def fake(n_groups=3):
    sim = SimpleNamespace(bc=free_boundary(n_groups))
    sim.prescribe = functools.partial(Simulation.prescribe, sim)
    return sim


def same(a, b):
    for name in ("kind", "params", "dirn"):
        np.testing.assert_array_equal(getattr(a.bc, name), getattr(b.bc, name))


def test_each_motion_is_its_prescription():
    cases = [
        (lambda s: Simulation.fix(s, 1), (1, integrate.RAMP, [0.0, 0.0, math.inf])),
        (lambda s: Simulation.ramp_to(s, 2, -0.03, 1e-4),
         (2, integrate.RAMP, [-0.03, 1e-4, math.inf])),
        (lambda s: Simulation.follow_table(s, 1, 2), (1, integrate.TABLE, [2])),
        (lambda s: Simulation.bar_input(s, 1, 5.0e4, 1), (1, integrate.BAR_INPUT, [5.0e4, 1])),
        (lambda s: Simulation.bar_output(s, 2, 5.0e4), (2, integrate.BAR_OUTPUT, [5.0e4])),
        (lambda s: Simulation.dashpot(s, 2, 7.0e2, (2.0, 0.0, 0.0)),
         (2, integrate.BAR_OUTPUT, [7.0e2], (1.0, 0.0, 0.0))),
    ]
    for motion, (group, kind, params, *direction) in cases:
        a, b = fake(), fake()
        motion(a)
        b.prescribe(group, kind, params, *direction)
        same(a, b)
    a, b = fake(), fake()
    Simulation.fix(a, 1)
    Simulation.ramp_to(a, 1, 0.5, 1e-4)
    assert not np.array_equal(a.bc.params, b.bc.params)  # the comparison can fail


def test_a_servo_setting_and_a_hold_change_only_the_speed_and_the_stop():
    sim = fake()
    Simulation.ramp_to(sim, 2, 0.01, 1e-4)
    Simulation.set_speed(sim, 2, -0.2)
    assert list(sim.bc.params[2]) == [-0.2, 0.0, math.inf, 0.0]
    Simulation.hold(sim, 2, 3e-3)
    assert list(sim.bc.params[2]) == [-0.2, 0.0, 3e-3, 0.0]
    assert sim.bc.kind[2] == integrate.RAMP
    assert list(sim.bc.params[1]) == [0.0, 0.0, math.inf, 0.0]  # the other group untouched
