"""fourdp.forked: jobs in forked children see this process's state as it is, come back
in order, and a result that cannot travel (an exception, an unpicklable value) is made
here instead, so that nothing differs from running the jobs one after another."""

from __future__ import annotations

import os

import pytest

from fourdp.forked import forked_map


def test_children_inherit_the_state_and_results_keep_their_order():
    state = {"offset": 0}
    state["offset"] = 1000                # set after the job was defined: fork sees it
    home = os.getpid()

    def job(i):
        return i + state["offset"], os.getpid()

    out = forked_map(job, list(range(6)), workers=2)
    assert [v for v, _ in out] == [1000 + i for i in range(6)]
    assert all(pid != home for _, pid in out)          # every one ran in a child


def test_one_worker_or_one_job_runs_here():
    home = os.getpid()
    assert forked_map(lambda i: os.getpid(), [1, 2, 3], workers=1) == [home] * 3
    assert forked_map(lambda i: os.getpid(), [1], workers=2) == [home]


def test_a_job_that_raises_raises_here_as_it_would_without_workers():
    def job(i):
        if i == 2:
            raise KeyError(f"job {i}")
        return i

    with pytest.raises(KeyError, match="job 2"):
        forked_map(job, [0, 1, 2, 3], workers=2)


def test_an_unpicklable_result_is_made_here():
    home = os.getpid()
    out = forked_map(lambda i: (lambda: (i, os.getpid())), [0, 1], workers=2)
    assert [f() for f in out] == [(0, home), (1, home)]
