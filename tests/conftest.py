"""Fixtures shared by the test modules."""

import pytest


@pytest.fixture
def no_env(monkeypatch):
    """Make building any env of the trainers' tasks fail, to show a check came first."""
    from rrcc_torch.trainers import tasks

    def boom(seed):
        raise AssertionError("an env was built before the bad input was refused")

    for name, task in tasks.TASKS.items():
        monkeypatch.setitem(tasks.TASKS, name, tasks.Task(name, boom, task.cells, task.renders,
                                                          task.unit))
