"""The one executor (lyapmj.studies.executor): where the tasks run changes
no result, only the order ``as_done`` gives them in; failures are handled
in one place."""

import os

import pytest

from lyapmj.errors import ArgumentError
from lyapmj.studies import executor
from lyapmj.studies.executor import Where


def _square_and_pid(x):
    return x * x, os.getpid()


def _fails_at_three(x):
    if x == 3:
        raise ValueError("three")
    return x


TASKS = [(x,) for x in range(7)]


def test_in_order_gives_the_order_asked_for_here_and_in_processes():
    here = executor.in_order(_square_and_pid, TASKS)
    assert [r for r, _ in here] == [x * x for x in range(7)]
    assert {pid for _, pid in here} == {os.getpid()}        # jobs 1: this process, nothing forked
    there = executor.in_order(_square_and_pid, TASKS, Where(jobs=2))
    assert [r for r, _ in there] == [x * x for x in range(7)]
    assert os.getpid() not in {pid for _, pid in there}     # jobs 2: worker processes only


def test_as_done_names_each_result_by_its_task_and_each_is_given_once():
    got = list(executor.as_done(_square_and_pid, TASKS, Where(jobs=2)))
    assert sorted(i for i, _ in got) == list(range(7))
    assert all(r == i * i for i, (r, _) in got)
    assert list(executor.as_done(_square_and_pid, [], Where(jobs=2))) == []


def test_each_is_called_once_per_task():
    seen = []
    executor.in_order(_square_and_pid, TASKS, Where(jobs=2), each=lambda: seen.append(1))
    assert len(seen) == len(TASKS)


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_task_that_raises_raises_where_its_result_is_taken(jobs):
    with pytest.raises(ValueError, match="three"):
        executor.in_order(_fails_at_three, TASKS, Where(jobs=jobs))


def test_no_scheduler_is_refused_in_one_line_naming_dask(monkeypatch):
    monkeypatch.setattr(executor, "CONNECT_TIMEOUT", 1)        # (nothing listens there: no need to wait 30 s)
    with pytest.raises(ArgumentError) as e:
        list(executor.as_done(_square_and_pid, TASKS, Where(dask="tcp://127.0.0.1:9")))
    assert e.value.field == "--dask" and "no scheduler at 'tcp://127.0.0.1:9'" in e.value.detail
    assert "\n" not in str(e.value)


def test_a_cluster_gives_what_this_process_gives():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        keyed = executor.in_order(_square_and_pid, TASKS, Where(dask=cl.scheduler_address))
        by_key = dict(executor.as_done(_square_and_pid, TASKS, Where(dask=cl.scheduler_address),
                                       keys=[f"test-square-{x}" for x, in TASKS]))
    assert [r for r, _ in keyed] == [x * x for x in range(7)]
    assert [by_key[i][0] for i in range(7)] == [x * x for x in range(7)]
