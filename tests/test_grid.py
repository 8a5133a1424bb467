"""Protocol-aligned output grids."""
import dataclasses

import numpy as np
import pytest

from oomech.datasets import grid
from oomech.fom import protocol


def test_points_per_segment_do_not_depend_on_the_diameter():
    rule = grid.GridRule(rate=1.0, min_points=16, hold_points=60, hold_first=0.05)
    nodes = grid.unit_nodes(protocol.relaxation(142.71), rule)
    assert [len(u) - 1 for u in nodes] == [17, 60]          # ceil(0.6 * 142.71 / 5.25) = 17
    for D in (120.0, 142.71, 160.0):
        p = protocol.relaxation(D)
        t = grid.times(p, nodes)
        bp = grid.breakpoint_index(nodes)
        np.testing.assert_allclose(t[bp], p.times, rtol=1e-13)
        assert np.all(np.diff(t) > 0)
        assert t[bp[1] + 1] - t[bp[1]] == pytest.approx(0.05, rel=1e-10)   # the hold's first interval
        h = np.diff(t[bp[1]:])
        np.testing.assert_allclose(h[1:] / h[:-1], h[1] / h[0], rtol=1e-8)  # geometric grading


def test_cyclic_grid_and_uniform_fallback():
    rule = grid.GridRule(rate=0.5, min_points=4, hold_points=3, hold_first=10.0)
    nodes = grid.unit_nodes(protocol.cyclic(100.0, rate=1.0, delta=0.2), rule)
    assert [len(u) - 1 for u in nodes] == [10, 10]
    # a hold too short for geometric grading falls back to equal intervals
    np.testing.assert_allclose(grid._geometric(3, 20.0, 10.0), [0, 1 / 3, 2 / 3, 1])


def test_sampling_steps_is_exact_for_piecewise_linear_data_and_stops_at_the_last_step():
    ts = np.array([0.0, 0.3, 1.0, 1.7, 2.0])
    vs = 2.0 * ts + 1.0
    out, n = grid.sample_steps(np.linspace(0, 3, 7), ts, vs)
    assert n == 5
    np.testing.assert_allclose(out[:5], 2 * np.linspace(0, 3, 7)[:5] + 1)
    assert np.all(np.isnan(out[5:]))


def test_grid_refine_splits_every_interval():
    t = np.array([0.0, 1.0, 3.0, 3.5])
    np.testing.assert_allclose(grid.refine(t, 2), [0.0, 0.5, 1.0, 2.0, 3.0, 3.25, 3.5])
    np.testing.assert_array_equal(grid.refine(t, 1), t)
    assert grid.refine(t, 5).size == 3 * 5 + 1


def test_graded_moving_segments_restart_small_and_grow():
    """move_first: a moving segment starts with that interval and grows by ``growth`` up to
    the equal length that fills the rest, with the segment's point count unchanged."""
    prot = protocol.cyclic(140.0)
    rule = grid.GridRule(rate=0.15, min_points=64, hold_points=10, move_first=0.05)
    nodes = grid.unit_nodes(prot, rule)
    t = grid.times(prot, nodes)
    (t0, t1, _), (_, t2, _) = prot.segments()
    n1 = len(nodes[0]) - 1
    assert n1 == max(64, int(np.ceil(0.15 * (t1 - t0)))) and t[n1] == pytest.approx(t1)
    h = np.diff(t[: n1 + 1])
    assert h[0] == pytest.approx(0.05) and h[1] == pytest.approx(0.075)
    assert np.all(np.diff(h) >= -1e-9) and np.ptp(h[-10:]) < 1e-9          # grows, then equal
    hb = np.diff(t[n1:])                                                      # the reversal restarts
    assert hb[0] == pytest.approx(0.05) and t[-1] == pytest.approx(t2)
    flat = grid.unit_nodes(prot, grid.GridRule(rate=0.15, min_points=64, hold_points=10))
    np.testing.assert_allclose(flat[0], np.linspace(0.0, 1.0, n1 + 1))


def test_slow_moving_segments_take_their_own_interval_count():
    """slow_rate / slow_points: the relaxation's ramp (0.037 /s at D = 142.71) keeps
    min_points, the cyclic legs (0.0014 /s) take slow_points; without slow_rate nothing is slow."""
    rule = grid.GridRule(rate=0.15, min_points=240, hold_points=80, move_first=0.05, slow_rate=0.005, slow_points=120)
    ramp = grid.unit_nodes(protocol.relaxation(142.71), rule)
    legs = grid.unit_nodes(protocol.cyclic(142.71), rule)
    assert [len(u) - 1 for u in ramp] == [240, 80]
    assert [len(u) - 1 for u in legs] == [120, 120]
    plain = grid.GridRule(rate=0.15, min_points=240, hold_points=80, move_first=0.05)
    assert [len(u) - 1 for u in grid.unit_nodes(protocol.cyclic(142.71), plain)] == [240, 240]
    # the rate bound is on |d delta / dt|: the same cycle at 50x the speed is not slow
    fast = grid.unit_nodes(protocol.cyclic(142.71, rate=10.0), rule)
    assert [len(u) - 1 for u in fast] == [240, 240]


def test_moving_segments_graded_at_both_ends():
    """move_last: a moving segment also ends with that interval, growing by last_growth
    away from the end; the point count is unchanged, and without move_last the grid is
    the one graded at the start only, point for point."""
    prot = protocol.relaxation(142.71)
    rule = grid.GridRule(rate=0.15, min_points=120, hold_points=120, hold_first=0.01, move_first=0.05,
                         move_last=0.01, last_growth=1.2)
    nodes = grid.unit_nodes(prot, rule)
    t = grid.times(prot, nodes)
    (t0, t1, _), (_, t2, _) = prot.segments()
    n1 = len(nodes[0]) - 1
    assert n1 == 120 and t[n1] == pytest.approx(t1) and t[-1] == pytest.approx(t2)
    h = np.diff(t[: n1 + 1])
    assert h[0] == pytest.approx(0.05) and h[1] == pytest.approx(0.075)
    assert h[-1] == pytest.approx(0.01) and h[-2] == pytest.approx(0.012)
    k = int(np.argmax(h))
    assert np.all(np.diff(h[: k + 1]) >= -1e-12) and np.all(np.diff(h[k:]) <= 1e-12)   # up, capped, down
    assert np.diff(t[n1:])[0] == pytest.approx(0.01)                                   # the hold's first
    start_only = grid.GridRule(rate=0.15, min_points=120, hold_points=120, hold_first=0.01, move_first=0.05)
    both = grid.unit_nodes(prot, grid.GridRule(**(dataclasses.asdict(start_only) | {"move_last": 0.0})))
    for a, b in zip(both, grid.unit_nodes(prot, start_only)):
        np.testing.assert_array_equal(a, b)
    # intervals too large to grade fall back to equal ones
    np.testing.assert_allclose(grid._graded_both(4, 1.0, 0.5, 0.5, 1.5, 1.5), np.linspace(0.0, 1.0, 5))
