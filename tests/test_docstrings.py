"""Every public class has a docstring with a runnable example, and the examples run."""

import doctest
import importlib
import inspect
import pkgutil

import pytest

import rrcc_torch
import rrcc_torch.envs
import rrcc_torch.trainers


def _modules():
    names = []
    for package in (rrcc_torch, rrcc_torch.envs, rrcc_torch.trainers):
        names.append(package.__name__)
        for info in pkgutil.walk_packages(package.__path__, prefix=package.__name__ + "."):
            names.append(info.name)
    return sorted(set(names))


@pytest.mark.parametrize("name", _modules())
def test_module_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


def test_every_public_class_has_a_runnable_example():
    missing = []
    for name in _modules():
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", []):
            obj = getattr(module, attr)
            if inspect.isclass(obj) and ">>>" not in (obj.__doc__ or ""):
                missing.append(f"{name}.{attr}")
    assert not missing, f"classes without an example: {missing}"
