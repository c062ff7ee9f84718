"""The one executor (lyapmj.studies.executor): where the tasks run changes
no result, only the order ``as_done`` gives them in; failures are handled
in one place."""

import os
import time
from pathlib import Path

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


def _sleep_then_give(seconds, x):
    time.sleep(seconds)
    return x


def _mark_then_fail_first(folder, x):
    Path(folder, f"started-{x}").touch()
    if x == 0:
        raise ValueError("the first")
    time.sleep(0.5)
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


def test_in_processes_as_done_gives_them_as_they_finish_and_in_order_as_asked():
    # the first task sleeps longest: it finishes last of the two running
    tasks = [(0.6, "slow"), (0.0, "quick")]
    assert [r for _, r in executor.as_done(_sleep_then_give, tasks, Where(jobs=2))] == ["quick", "slow"]
    assert executor.in_order(_sleep_then_give, tasks, Where(jobs=2)) == ["slow", "quick"]


def test_a_failing_task_drops_the_tasks_not_started(tmp_path):
    tasks = [(str(tmp_path), x) for x in range(12)]
    with pytest.raises(ValueError, match="the first"):
        executor.in_order(_mark_then_fail_first, tasks, Where(jobs=2))
    started = len(list(tmp_path.glob("started-*")))
    assert 1 <= started < len(tasks)          # (12 tasks of 0.5 s on 2 workers: most never start)


def test_keys_are_one_per_task_and_each_once():
    with pytest.raises(ValueError, match="2 keys for 3 tasks"):
        list(executor.as_done(_square_and_pid, [(1,), (2,), (3,)], keys=["a", "b"]))
    with pytest.raises(ValueError, match="a key twice"):
        list(executor.as_done(_square_and_pid, [(1,), (2,)], keys=["a", "a"]))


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
    with pytest.raises(ArgumentError):                   # with nothing to run too: the address is checked
        list(executor.as_done(_square_and_pid, [], Where(dask="tcp://127.0.0.1:9")))


def test_a_cluster_gives_what_this_process_gives():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        keyed = executor.in_order(_square_and_pid, TASKS, Where(dask=cl.scheduler_address))
        by_key = dict(executor.as_done(_square_and_pid, TASKS, Where(dask=cl.scheduler_address),
                                       keys=[f"test-square-{x}" for x, in TASKS]))
    assert [r for r, _ in keyed] == [x * x for x in range(7)]
    assert [by_key[i][0] for i in range(7)] == [x * x for x in range(7)]
