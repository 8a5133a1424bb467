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


def test_a_worker_whose_parent_is_killed_exits(tmp_path):
    """A process that started workers and is then killed leaves no worker behind."""
    import os
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "parent.py"
    script.write_text(
        "import time\n"
        "from oomech.workers import Workers\n"
        "if __name__ == '__main__':\n"
        "    w = Workers(2)\n"
        "    w.map(time.sleep, [0.01, 0.01])\n"
        "    print(' '.join(str(p.pid) for p in w._pool._processes.values()), flush=True)\n"
        "    w.map(time.sleep, [60, 60, 60, 60])\n")
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    kids = [int(x) for x in proc.stdout.readline().split()]
    assert len(kids) == 2
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    t0 = time.time()
    alive = kids
    while alive and time.time() - t0 < 15:
        time.sleep(0.2)
        alive = [k for k in kids if _alive(k)]
    assert not alive, f"workers {alive} outlived their parent"


def _alive(pid: int) -> bool:
    import os
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:          # a zombie has ended
        return f.read().split(")")[-1].split()[0] != "Z"
