"""Sweeps on Ray: a local cluster of a head and a worker node (one CPU each) on this machine,
against the local backend, through the loss of a node, and without Ray installed."""

import sys
import threading
import time

import pytest
import torch

from rrcc_torch.trainers.grid import run_grid
from rrcc_torch.trainers.online import read_curve
from rrcc_torch.trainers.sweep import BackendMissing, Storage

GRID = {"alpha_p": [0.001, 0.01]}
RUN = {"task": "target-2", "window": 100, "log": lambda line: None}


@pytest.fixture(scope="module")
def cluster():
    ray = pytest.importorskip("ray", reason="the ray extra (in dev) runs these tests")
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True,
                      head_node_args={"num_cpus": 1, "include_dashboard": False})
    cluster.add_node(num_cpus=1)
    ray.init(address=cluster.address, log_to_driver=False)
    cluster.wait_for_nodes()
    yield cluster
    ray.shutdown()
    cluster.shutdown()


def _same_results(ours, reference, keys):
    """Curves equal in every column but wall-clock seconds; checkpoints equal in every entry
    but the seconds."""
    for key in keys:
        a, b = read_curve(ours / "runs" / f"{key}.csv"), read_curve(reference / "runs" /
                                                                     f"{key}.csv")
        assert a and [{k: r[k] for k in r if k != "seconds"} for r in a] == [
            {k: r[k] for k in r if k != "seconds"} for r in b], key
        x = torch.load(ours / "work" / key / "checkpoint.pt", weights_only=False)
        y = torch.load(reference / "work" / key / "checkpoint.pt", weights_only=False)
        assert set(x) == set(y)
        for entry in x:
            if entry != "seconds":
                _equal(x[entry], y[entry], f"{key} {entry}")


def _equal(a, b, where):
    if isinstance(a, dict):
        assert set(a) == set(b), where
        for k in a:
            _equal(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, torch.Tensor):
        assert torch.equal(a, b), where
    else:
        assert a == b, where


def test_a_grid_on_two_nodes_gives_the_local_backend_s_curves_and_checkpoints(cluster,
                                                                             tmp_path):
    settings = {**RUN, "steps": 400, "checkpoint_every": 100}
    run_grid(GRID, seeds=2, results=tmp_path / "local", workers=1, **settings)
    lines = []
    summary = run_grid(GRID, seeds=2, results=tmp_path / "ray", backend="ray",
                       **{**settings, "log": lines.append})
    keys = [f"alpha_p={a}_seed{s}" for s in range(2) for a in GRID["alpha_p"]]
    _same_results(tmp_path / "ray", tmp_path / "local", keys)
    assert summary.read_text() == (tmp_path / "local" / "summary.csv").read_text()
    finished = [line for line in lines if line.startswith("finished ")]
    assert len(finished) == 4
    assert len({line.split(", on node ")[1][:8] for line in finished}) == 2  # both nodes ran


def test_a_grid_that_loses_a_node_finishes_every_run_from_its_last_checkpoint(cluster,
                                                                            tmp_path):
    """A third node joins (warmed up, so that its run starts with the others); once the three
    running runs have each checkpointed it is removed: its run restarts on another node from
    its checkpoint, and every curve and checkpoint equals an uninterrupted run's. The storage is
    a ``file://`` URI, so the runs go through pyarrow's file system as with ``s3://``."""
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    steps, every = 3000, 100
    settings = {**RUN, "steps": steps, "checkpoint_every": every}
    doomed = cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()

    @ray.remote(num_cpus=1)
    def warm_up():
        from rrcc_torch.trainers import train

        train(task="target-2", steps=100, window=100)

    ray.get(warm_up.options(scheduling_strategy=NodeAffinitySchedulingStrategy(
        doomed.node_id, soft=False)).remote())
    storage = Storage(f"file://{tmp_path / 'ray' / 'work'}")
    keys = [f"alpha_p={a}_seed{s}" for s in range(2) for a in GRID["alpha_p"]]
    lines, failed = [], []

    def sweep():
        try:
            run_grid(GRID, seeds=2, results=tmp_path / "ray", storage=storage.where,
                     backend="ray", **{**settings, "log": lines.append})
        except BaseException as err:  # the main thread reports it
            failed.append(err)

    thread = threading.Thread(target=sweep)
    thread.start()
    deadline, at_loss = time.monotonic() + 120, None
    while time.monotonic() < deadline and thread.is_alive():
        steps_now = {}
        for key in keys:
            saved = storage.checkpoint(key)
            if saved is not None:
                steps_now[key] = saved["step"]
        running = [k for k, s in steps_now.items() if 0 < s < steps]
        if len(running) == 3 and len(steps_now) == 3:  # one per node, none finished yet
            at_loss = steps_now
            cluster.remove_node(doomed)
            break
        time.sleep(0.05)
    thread.join(timeout=300)
    assert not thread.is_alive(), "the sweep did not finish within 5 minutes of the loss"
    assert not failed, failed
    assert at_loss is not None, "the three runs never ran side by side before one finished"
    resumed = [line for line in lines if "resumed from step" in line]
    assert len(resumed) == 1, lines  # the lost node's run, and only it, restarted
    key = next(k for k in keys if k.replace("_seed", " seed ") in resumed[0])
    restart = int(resumed[0].split("resumed from step ")[1].split(" ")[0].replace(",", ""))
    assert at_loss[key] <= restart < steps  # nothing lost before its last checkpoint
    assert f"on node {doomed.node_id[:8]}" not in resumed[0]  # it finished elsewhere

    run_grid(GRID, seeds=2, results=tmp_path / "local", workers=1, **settings)
    _same_results(tmp_path / "ray", tmp_path / "local", keys)


def test_ray_backend_without_ray_names_the_extra_and_writes_nothing(tmp_path, monkeypatch,
                                                                   capsys):
    from rrcc_torch.trainers.cli import main

    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    with pytest.raises(BackendMissing, match=r"rrcc-torch\[ray\]"):
        run_grid(GRID, seeds=1, results=tmp_path / "grid", backend="ray", **RUN, steps=100)
    with pytest.raises(SystemExit) as exit_info:
        main(["reproduce", "fig13", "--seeds", "1", "--steps", "1000", "--backend", "ray",
              "--results", str(tmp_path / "sweep")])
    assert exit_info.value.code == 2
    assert "pip install 'rrcc-torch[ray]'" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_an_address_where_no_cluster_answers_is_named_at_once_and_nothing_is_written(tmp_path,
                                                                                     capsys):
    import socket

    from rrcc_torch.trainers.cli import main

    pytest.importorskip("ray", reason="the ray extra (in dev) runs these tests")
    with socket.socket() as free:  # a port nothing listens on once this socket closes
        free.bind(("127.0.0.1", 0))
        port = free.getsockname()[1]
    for address in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}"):
        with pytest.raises(ValueError, match=f"no Ray cluster answers at address '{address}'"):
            run_grid(GRID, seeds=1, results=tmp_path / "grid", backend="ray", address=address,
                     **RUN, steps=100)
    with pytest.raises(ValueError, match="has no port number after its last ':'"):
        run_grid(GRID, seeds=1, results=tmp_path / "grid", backend="ray",
                 address="localhost:notaport", **RUN, steps=100)
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", "--env", "target-2", "--steps", "100", "--seeds", "1", "--backend",
              "ray", "--address", f"127.0.0.1:{port}", "--results", str(tmp_path / "sweep")])
    assert exit_info.value.code == 2
    assert f"no Ray cluster answers at address '127.0.0.1:{port}'" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
