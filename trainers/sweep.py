"""A list of :func:`~rrcc_torch.trainers.train` runs, each run to its end on a backend.

A :class:`Run` is one call of ``train`` (its settings) with two places: its folder in the
sweep's *storage* (``checkpoint.pt`` and ``curve.csv``, what a restart needs) and the path its
finished curve is copied to (the *ledger*: a run is done when that curve has the run's length).
:func:`run_all` trains the runs not done yet and copies each finished curve into place, so a
sweep stopped as a whole resumes with the same call: done runs are skipped, the others continue
from their last checkpoint (the trainer's resume is exact).

Backends:

- ``"local"``: a pool of ``workers`` processes on this machine (one: in this process).
- ``"ray"``: one Ray task per run (``num_cpus=1``), on a local Ray instance of ``workers`` CPUs
  or on the cluster at ``address``. A task whose worker process or node is lost is retried
  (up to :data:`RAY_RETRIES` times) on any node, where it continues from the run's last
  checkpoint in the storage, so a lost node costs each of its runs at most one checkpoint
  interval and the run's curve and checkpoint are those of an uninterrupted run.

The storage is a folder path (for Ray on several machines, one every node mounts at the same
path) or a URI that ``pyarrow.fs`` opens (``s3://bucket/prefix``, ``gs://...``,
``file:///...``). With a URI a run trains in a temporary folder of its node, fetches the run's
checkpoint and curve from the storage first, and uploads both after each checkpoint.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import queue
import socket
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rrcc_torch.checks import as_flag, as_int

__all__ = ["BACKENDS", "LOCK_WAIT", "RAY_EXTRA", "RAY_RETRIES", "BackendMissing", "Run", "Storage",
           "SweepError", "check_backend", "execute", "plan", "run_all", "state"]

BACKENDS = ("local", "ray")
RAY_RETRIES = 3  # a run's task is retried this many times after its worker or node is lost
RAY_EXTRA = "pip install 'rrcc-torch[ray]'"  # what installs Ray's backend
LOCK_WAIT = 120.0  # seconds a retried Ray run waits for its lost attempt's folder lock to lapse
SHIPPED = ("curve.csv", "checkpoint.pt")  # a run's files in the storage, in upload order
ATTEMPT = ".attempt"  # in a URI storage: the token of the attempt that owns the run


class SweepError(ValueError):
    """A sweep that would overwrite or mix finished runs (other lengths, other settings).

    Example:
        >>> import pathlib, tempfile
        >>> from rrcc_torch.trainers.paper.reproduce import run_sweep
        >>> from rrcc_torch.trainers.sweep import SweepError
        >>> results = pathlib.Path(tempfile.mkdtemp())
        >>> runs = results / "fig13" / "runs"
        >>> runs.mkdir(parents=True)
        >>> _ = (runs / "qlearning_seed0.csv").write_text(
        ...     "step,avg_reward,td_error,seconds\\n1000,0,0,1\\n2000,0,0,2\\n")
        >>> try:  # a sweep of 1000-step runs would replace this 2000-step run
        ...     run_sweep("fig13", seeds=1, steps=1000, labels=["qlearning"], results=results)
        ... except SweepError as err:
        ...     print("holds a run of 2,000 steps" in str(err))
        True
    """


class BackendMissing(ImportError):
    """A backend whose package is not installed; the message names the extra to install.

    Example:
        >>> from rrcc_torch.trainers.sweep import RAY_EXTRA, BackendMissing, check_backend
        >>> check_backend("local")  # no package needed; check_backend("ray") needs Ray
        >>> RAY_EXTRA, issubclass(BackendMissing, ImportError)
        ("pip install 'rrcc-torch[ray]'", True)
    """


def check_backend(backend: str, address: str | None = None) -> None:
    """``ValueError`` for an unknown backend or an ``address`` without Ray;
    :class:`BackendMissing` for Ray's backend without Ray installed."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {list(BACKENDS)}")
    if address is not None and backend != "ray":
        raise ValueError(f"address {address!r} joins a Ray cluster: it needs the ray backend "
                         "(backend='ray', --backend ray)")
    if backend == "ray":
        _import_ray()
        if address is not None:
            _check_reachable(address)


CONNECT_TIMEOUT = 5.0  # seconds to wait for a Ray cluster's address to answer


def _check_reachable(address: str) -> None:
    """``ValueError`` naming ``address`` (``"host:port"`` or ``"ray://host:port"``) when its
    port is not a number or nothing accepts a TCP connection there within
    :data:`CONNECT_TIMEOUT` seconds (Ray itself would retry for minutes); ``"auto"`` and other
    forms are left to Ray, which answers them at once. A port where another service listens
    passes this check, and Ray then retries as it does."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host:
        return
    if not port.isdigit():
        raise ValueError(f"address {address!r} has no port number after its last ':' (a Ray "
                         "address is 'auto', 'host:port' or 'ray://host:port')")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT).close()
    except OSError as err:
        raise ValueError(f"no Ray cluster answers at address {address!r} ({err}); start one "
                         "there (ray start --head) or pass another address ('auto' finds a "
                         "local one)") from None


@dataclass(frozen=True)
class Run:
    """One run of a sweep.

    Attributes:
        name: how logs name it (``"fig10 ngac-0.001 seed 0"``).
        key: its folder in the storage, a relative path (``"fig10/ngac-0.001_seed0"``).
        curve: where its finished curve is copied (a local path: the ledger).
        settings: :class:`~rrcc_torch.trainers.TrainConfig` fields for ``train`` (``task``,
            ``steps``, ``seed``, ...).

    Example:
        >>> import tempfile
        >>> from rrcc_torch.trainers.sweep import Run, Storage, plan, run_all
        >>> out = tempfile.mkdtemp()
        >>> run = Run("toy seed 0", "toy_seed0", f"{out}/runs/toy_seed0.csv",
        ...           {"task": "target-2", "steps": 200, "window": 100, "seed": 0})
        >>> storage = Storage(f"{out}/work")
        >>> [r.name for r in plan([run], storage)]
        ['toy seed 0']
        >>> _ = run_all([run], storage, workers=1, log=lambda line: None)
        >>> plan([run], storage)  # its curve has its steps: done
        []
    """

    name: str
    key: str
    curve: str
    settings: Mapping[str, Any] = field(compare=False, hash=False)

    @property
    def steps(self) -> int:
        from rrcc_torch.trainers.config import DEFAULTS

        return int(self.settings.get("steps", DEFAULTS["steps"]))


class Storage:
    """Where a sweep's runs keep their folders: a local path or a ``pyarrow.fs`` URI.

    Args:
        where: a folder (created when a run first writes) or a URI such as ``s3://bucket/x``
            or ``file:///shared/sweep`` (needs ``pyarrow``, which the ``ray`` extra installs).

    Example:
        >>> import tempfile
        >>> from rrcc_torch.trainers.sweep import Storage
        >>> storage = Storage(tempfile.mkdtemp())
        >>> storage.is_uri, storage.checkpoint("fig13/qlearning_seed0")
        (False, None)
    """

    def __init__(self, where: str | Path) -> None:
        self.where = str(where)
        self.is_uri = "://" in self.where
        if self.is_uri:
            try:
                from pyarrow import fs
            except ImportError as err:
                raise BackendMissing(f"storage {self.where!r} is a URI, which needs pyarrow: "
                                     f"{RAY_EXTRA}") from err
            try:
                self._fs, self._root = fs.FileSystem.from_uri(self.where)
            except (ValueError, OSError) as err:
                raise ValueError(f"storage {self.where!r} is not a URI that pyarrow.fs can "
                                 f"open: {err}") from err

    def __repr__(self) -> str:
        return f"Storage({self.where!r})"

    def __reduce__(self):  # to a worker: rebuilt there from its location
        return Storage, (self.where,)

    def _remote(self, key: str, name: str) -> str:
        return f"{self._root.rstrip('/')}/{key}/{name}"

    def read_bytes(self, key: str, name: str) -> bytes | None:
        """The file ``name`` of the run folder ``key``, or None where it does not exist."""
        if not self.is_uri:
            path = Path(self.where) / key / name
            return path.read_bytes() if path.is_file() else None
        from pyarrow import fs

        remote = self._remote(key, name)
        if self._fs.get_file_info(remote).type != fs.FileType.File:
            return None
        with self._fs.open_input_stream(remote) as stream:
            return stream.read()

    def checkpoint(self, key: str) -> dict[str, Any] | None:
        """The run folder ``key``'s checkpoint, loaded, or None where it has none."""
        from rrcc_torch.trainers.checkpoint import load_checkpoint

        if not self.is_uri:
            path = Path(self.where) / key / "checkpoint.pt"
            return load_checkpoint(path) if path.is_file() else None
        data = self.read_bytes(key, "checkpoint.pt")
        if data is None:
            return None
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "checkpoint.pt"
            path.write_bytes(data)
            return load_checkpoint(path)

    def _write(self, key: str, name: str, data: bytes) -> None:
        """One object whole or not at all: written aside under a name of its own, then moved
        over ``name``."""
        aside = self._remote(key, f".{name}.{uuid.uuid4().hex}.tmp")
        with self._fs.open_output_stream(aside) as out:
            out.write(data)
        self._fs.move(aside, self._remote(key, name))

    @contextlib.contextmanager
    def folder(self, key: str) -> Iterator[tuple[Path, Callable[[], None]]]:
        """A local folder to train the run ``key`` in, and the call that saves it to the
        storage (nothing to do for a path; for a URI, the curve and then the checkpoint are
        uploaded, each written aside and then moved over the old one).

        With a URI the folder's attempt is the run's owner: it writes a token of its own to
        ``ATTEMPT`` before training, and an upload finding another token there (a later
        attempt, started because this one was taken for lost) raises ``RuntimeError`` and
        writes nothing, so the newest attempt's files are the run's."""
        if not self.is_uri:
            yield Path(self.where) / key, lambda: None
            return
        with tempfile.TemporaryDirectory(prefix="rrcc-run-") as tmp:
            local = Path(tmp) / "run"
            local.mkdir()
            for name in SHIPPED:
                data = self.read_bytes(key, name)
                if data is not None:
                    (local / name).write_bytes(data)
            self._fs.create_dir(self._remote(key, ""), recursive=True)
            token = f"{socket.gethostname()} {os.getpid()} {uuid.uuid4().hex}".encode()
            self._write(key, ATTEMPT, token)

            def upload() -> None:
                if self.read_bytes(key, ATTEMPT) != token:
                    raise RuntimeError(f"{self.where}/{key} was taken over by another attempt "
                                       "of the run; this one stops without writing")
                for name in SHIPPED:
                    if (local / name).is_file():
                        self._write(key, name, (local / name).read_bytes())

            yield local, upload


def execute(run: Run, storage: Storage,
            on_window: Callable[[dict[str, float]], None] | None = None,
            lock_wait: float = 0.0) -> dict[str, Any]:
    """Train ``run`` to its end in its storage folder, continuing its checkpoint if it has one.

    ``lock_wait``: seconds to wait for another process's lock on the folder to lapse (a retry
    after a lost node: the lost attempt's lock goes when its process does, or when a network
    file system's lease on it expires) before ``RunFolderError``.

    Returns:
        ``{"name", "curve"`` (the finished curve's CSV file, bytes), ``"resumed_from"`` (the step it
        continued from, 0 for a fresh start), ``"host"``, ``"seconds"`` (this call's wall
        time)``}``; on Ray also ``"node"`` (the Ray node id).
    """
    from rrcc_torch.trainers.online import train  # runs on one torch thread itself

    start = time.perf_counter()
    with storage.folder(run.key) as (folder, upload):
        _wait_for_lock(folder, lock_wait)
        ckpt = folder / "checkpoint.pt"
        resume = ckpt.is_file()  # else: start afresh in the run's folder
        resumed_from = 0
        if resume:
            from rrcc_torch.trainers.checkpoint import load_checkpoint

            resumed_from = int(load_checkpoint(ckpt)["step"])
        train(out=folder, resume=resume, force=not resume, on_window=on_window,
              on_checkpoint=lambda _step: upload(), **run.settings)
        curve = (folder / "curve.csv").read_bytes()  # as the trainer wrote it (CRLF rows)
    return {"name": run.name, "curve": curve, "resumed_from": resumed_from,
            "host": socket.gethostname(), "seconds": time.perf_counter() - start}


def _wait_for_lock(folder: Path, seconds: float) -> None:
    from rrcc_torch.trainers.online import RunFolderError, check_not_in_use

    deadline = time.monotonic() + seconds
    while True:
        try:
            check_not_in_use(folder)
            return
        except RunFolderError:
            if time.monotonic() >= deadline:
                raise
            time.sleep(0.5)


def state(run: Run, storage: Storage) -> tuple[str, str]:
    """``("done" | "todo" | "conflict", why)`` for ``run``, from its curve in the ledger and its
    checkpoint in the storage: a curve longer than the run, of other windows, or a checkpoint of
    other settings or past the run's steps is a conflict (never overwritten)."""
    from rrcc_torch.trainers.checkpoint import CheckpointError
    from rrcc_torch.trainers.config import DEFAULTS, RUN_FIELDS
    from rrcc_torch.trainers.online import differing_settings, read_curve

    window = int(run.settings.get("window", DEFAULTS["window"]))
    rows = read_curve(Path(run.curve))
    done = False
    if rows:
        if [int(r["step"]) for r in rows] != [window * (i + 1) for i in range(len(rows))]:
            return "conflict", (f"{run.curve} is not a curve of {window}-step windows (steps "
                                f"{int(rows[0]['step'])}, ...)")
        reached = int(rows[-1]["step"])
        if reached > run.steps:
            return "conflict", f"{run.curve} holds a run of {reached:,} steps"
        done = reached == run.steps
    try:  # a finished run's too: a curve of the same label and length may be another run's
        saved = storage.checkpoint(run.key)
    except CheckpointError:
        if done:  # its curve is whole; the checkpoint that cannot be read checks nothing
            return "done", ""
        raise
    if saved is not None:
        other = [f"{k} {ran!r}" for k, ran in differing_settings(
            saved, {**DEFAULTS, **run.settings}, ("task", "algo", *RUN_FIELDS)).items()]
        where = f"{storage.where}/{run.key}/checkpoint.pt"
        if other:
            return "conflict", f"{where} is a checkpoint of another run ({', '.join(other)})"
        if int(saved["step"]) > run.steps:
            return "conflict", f"{where} is already at step {int(saved['step']):,}"
    return ("done" if done else "todo"), ""


def _write_curve(run: Run, data: bytes) -> None:
    """The finished curve into the ledger, whole or not at all."""
    path = Path(run.curve)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_bytes(data)
    tmp.replace(path)


def _clock(seconds: float) -> str:
    seconds = int(seconds)
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def plan(runs: Sequence[Run], storage: Storage, hint: str = "") -> list[Run]:
    """The runs of ``runs`` that are not done yet, in order.

    Raises:
        SweepError: before anything runs, naming the runs whose finished curve or checkpoint
            the sweep would overwrite (followed by ``hint``).
    """
    states = {run: state(run, storage) for run in runs}
    conflicts = [why for kind, why in states.values() if kind == "conflict"]
    if conflicts:
        shown = "; ".join(conflicts[:3]) + (f"; and {len(conflicts) - 3} more"
                                            if len(conflicts) > 3 else "")
        raise SweepError(f"{len(conflicts)} of {len(runs)} runs would overwrite finished "
                         f"work: {shown}{'. ' + hint if hint else ''}")
    return [run for run in runs if states[run][0] == "todo"]


def run_all(todo: Sequence[Run], storage: str | Path | Storage, backend: str = "local",
            workers: int = 2, address: str | None = None,
            log: Callable[[str], None] = print, progress: bool = False,
            on_finish: Callable[[Run, dict[str, Any]], None] | None = None) -> list[dict]:
    """Train each run of ``todo`` to its end (from its checkpoint where it has one) and copy
    each finished curve into place (:func:`plan` picks the runs not done yet).

    Args:
        todo: the runs to train, in the order they start in.
        storage: the runs' folders: a path or a URI (:class:`Storage`).
        backend: ``"local"`` (a process pool) or ``"ray"``.
        workers: local: processes side by side (1: in this process); Ray: the CPUs of the
            local Ray instance started when there is no ``address`` (ignored with one: the
            cluster's CPUs decide).
        address: Ray only: the cluster to join (``"auto"``, ``"ray://host:10001"``, a GCS
            address); None starts a local Ray instance, or uses the one already initialised.
        log: gets a line per finished run (and its end of training).
        progress: a bar over the sweep's decision steps.
        on_finish: called with each finished run and its :func:`execute` record, after its
            curve is in place.

    Returns:
        The :func:`execute` records of the runs, in the order they ended.

    Raises:
        ValueError: an unknown backend, an ``address`` without Ray, ``workers`` below 1.
        BackendMissing: ``backend="ray"`` without Ray installed (naming the extra).
    """
    check_backend(backend, address)
    workers = as_int(workers, "workers")
    progress = as_flag(progress, "progress")
    ray = _import_ray() if backend == "ray" else None
    storage = storage if isinstance(storage, Storage) else Storage(storage)
    if not todo:
        return []
    from tqdm import tqdm

    start = time.perf_counter()
    counted = {run.name: 0 for run in todo}  # what the bar counted of each run
    bar = tqdm(total=sum(run.steps for run in todo), unit="step", unit_scale=True,
               desc=f"0/{len(todo)} runs", disable=not progress, smoothing=0.05)
    records: list[dict] = []

    def say(line: str) -> None:
        if progress:
            with tqdm.external_write_mode():  # above the bar, which is redrawn below
                log(line)
        else:
            log(line)

    def advance(name: str, step: int) -> None:  # a run reports a window (or its resume point)
        bar.update(max(0, step - counted[name]))
        counted[name] = max(counted[name], step)

    def finish(run: Run, record: dict[str, Any]) -> None:
        _write_curve(run, record["curve"])
        records.append(record)
        advance(run.name, run.steps)
        bar.set_description_str(f"{len(records)}/{len(todo)} runs")
        from rrcc_torch.trainers.online import read_curve
        from rrcc_torch.trainers.paper.reproduce import tail_mean

        resumed = (f", resumed from step {record['resumed_from']:,}"
                   if record["resumed_from"] else "")
        if "node" in record:  # Ray: the node it finished on
            resumed += f", on node {record['node'][:8]}"
        say(f"finished {run.name}: {run.steps:,} steps, end of training "
            f"{tail_mean(read_curve(Path(run.curve))):.4f}{resumed} "
            f"({_clock(time.perf_counter() - start)} into the sweep)")
        if on_finish is not None:
            if progress:
                with tqdm.external_write_mode():  # its lines above the bar, too
                    on_finish(run, record)
            else:
                on_finish(run, record)

    try:
        if backend == "ray":
            _run_ray(ray, todo, storage, workers, address, advance, finish)
        elif workers <= 1:
            for run in todo:
                finish(run, execute(run, storage, lambda row, r=run: advance(
                    r.name, int(row["step"]))))
        else:
            _run_pool(todo, storage, workers, advance, finish)
    finally:
        bar.close()
    return records


_QUEUE = None  # in a pool worker: where its runs report each finished window


def _init_worker(progress_queue) -> None:
    global _QUEUE
    _QUEUE = progress_queue


def _pool_execute(run: Run, storage: Storage) -> dict[str, Any]:
    def on_window(row: dict[str, float]) -> None:
        _QUEUE.put((run.name, int(row["step"])))

    return execute(run, storage, on_window)


def _run_pool(todo: list[Run], storage: Storage, workers: int, advance, finish) -> None:
    ctx = mp.get_context("spawn")
    reports = ctx.Queue()
    # a worker that dies (killed, out of memory) breaks the pool: the sweep stops with
    # BrokenProcessPool instead of waiting for its run forever; rerun it to continue
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                             initargs=(reports,)) as pool:
        pending = {pool.submit(_pool_execute, run, storage): run for run in todo}
        try:
            while pending:
                try:
                    advance(*reports.get(timeout=0.5))
                except queue.Empty:
                    pass
                for future in [f for f in pending if f.done()]:
                    run = pending.pop(future)
                    finish(run, future.result())  # a run's error stops the sweep, with it
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)  # the queued runs never start
            raise


def _import_ray():
    try:
        import ray
    except ImportError as err:
        raise BackendMissing(f"backend 'ray' needs Ray, which is not installed: {RAY_EXTRA}"
                             ) from err
    return ray


def _run_ray(ray, todo: list[Run], storage: Storage, workers: int, address: str | None,
             advance, finish) -> None:
    """One Ray task per run; window reports through a small actor on the driver's node."""
    started = not ray.is_initialized()
    if started:
        if address is None:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    try:
        reports = _reports_actor(ray)
        # retried: a lost worker or node, and a failed write to the storage (OSError)
        task = ray.remote(num_cpus=1, max_retries=RAY_RETRIES,
                          retry_exceptions=[OSError])(_ray_execute)
        pending = {task.remote(run, storage, reports): run for run in todo}
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
                for name, step in _take(ray, reports):
                    advance(name, step)
                for ref in done:
                    run = pending.pop(ref)
                    finish(run, ray.get(ref))  # a run's error stops the sweep, with its cause
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)
    finally:
        if started:
            ray.shutdown()


class _Reports:
    """Ray actor: the windows the runs finished since the driver last asked."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, int]] = []

    def put(self, name: str, step: int) -> None:
        self.rows.append((name, step))

    def take(self) -> list[tuple[str, int]]:
        rows, self.rows = self.rows, []
        return rows


def _reports_actor(ray):
    """The progress actor, on the driver's node where it can be, restarted elsewhere (empty)
    if its node is lost."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    here = ray.get_runtime_context().get_node_id()
    return ray.remote(num_cpus=0, max_restarts=-1, max_task_retries=-1)(_Reports).options(
        scheduling_strategy=NodeAffinitySchedulingStrategy(here, soft=True)).remote()


def _take(ray, reports) -> list[tuple[str, int]]:
    """The windows reported since the last call; none while the actor is being restarted (a
    progress report never stops a sweep)."""
    try:
        return ray.get(reports.take.remote(), timeout=10)
    except (ray.exceptions.RayActorError, ray.exceptions.GetTimeoutError):
        return []


def _ray_execute(run: Run, storage: Storage, reports) -> dict[str, Any]:
    import ray

    record = execute(run, storage, lambda row: reports.put.remote(run.name, int(row["step"])),
                     lock_wait=LOCK_WAIT)
    return {**record, "node": ray.get_runtime_context().get_node_id()}

