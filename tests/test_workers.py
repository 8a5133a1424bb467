"""oomech.workers: a batch on worker processes gives what a serial loop gives, in order."""
import operator

import pytest

from oomech.errors import InputError
from oomech.workers import Workers


def test_a_parallel_batch_keeps_the_order_and_the_processes():
    with Workers(2) as w:
        got = w.map(operator.sub, [5, 7, 9], [1, 2, 3])
        pool = w._pool
        again = w.map(pow, [2, 3], [3, 2])
        assert pool is not None and w._pool is pool
    assert got == [4, 5, 6] and again == [8, 9]
    assert w._pool is None


def test_one_worker_or_one_job_runs_here():
    w = Workers(1)
    assert w.map(operator.neg, [1, 2]) == [-1, -2] and w._pool is None
    w2 = Workers(2)
    assert w2.map(operator.neg, [3]) == [-3] and w2._pool is None


@pytest.mark.parametrize("n", [0, -1, 1.5, "2"])
def test_a_worker_count_that_is_not_a_whole_number_is_refused(n):
    with pytest.raises(InputError, match="workers"):
        Workers(n)
