"""Where a stage's heavy work runs: this machine's processes (``local``) or a Ray cluster (``ray``).

Every parallel stage is one *ordered map*: a list of work items (episodes of a collect, row
ranges of a convert, episode ranges of an agent evaluation, batches of a vision evaluation,
seeds of a training sweep) goes through ``task(state, item)`` in worker processes, and the
results come back **in item order** whatever order they finish in, so the stage writes exactly
what it would write alone (:func:`ordered_map`). ``state`` is what ``setup(*setup_args)``
builds once per worker process (a simulator and its EGL context, a loaded retina or model).

- ``local``: one worker is the calling process itself; more are a ``spawn`` process pool
  (workers must not inherit a PyBullet client or GL context).
- ``ray``: every worker is a Ray actor (its own process and state, ``num_cpus`` / ``num_gpus``
  reserved for it). The setup arguments go into the object store once. An actor whose process
  dies is restarted (``setup`` runs again) and its unfinished tasks are retried, up to
  ``max_retries`` times each: the work is deterministic, so a retried item gives the same
  result and the artifact has no row missing or doubled. Workers run in the driver's working
folder (where it exists on their machine), so the paths a stage passes mean the same there:
inputs and checkpoint folders must be on storage every node sees. They take the driver's
retina path (``RETINAKIT_RETINA_BACKEND`` set to the driver's choice, native or torch): a
worker importing a copy of retinakit without the C extension would otherwise take torch and
round some uint8 values to neighbouring levels; it refuses instead, in one line.

At most ``window`` items (2 per worker) are in flight: results that finish early wait in the
object store, memory stays flat however many items there are. An exception in a worker
surfaces as one :class:`WorkerError` line that names the item (``describe(item)``: "episode 12
(rows 120-129)"). The driver (the calling process) holds the artifact; when it is killed the
workers go with it and ``--resume`` continues the partial file, on either backend.

Ray is optional (``pip install 'retinakit[ray]'``); without it, or without a reachable cluster,
``--backend ray`` fails in one line.
"""

from __future__ import annotations

import os
import socket
import sys
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sized
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from retinakit.config import require
from retinakit.errors import ConfigError, RetinakitError

BACKENDS = ("local", "ray")
#: What ``--backend ray`` says when ray cannot be imported.
RAY_MISSING = "--backend ray needs ray: pip install 'retinakit[ray]'"
#: Tests only: "MARKER:INDEX" makes the worker running item INDEX of a Ray map exit at once
#: (``os._exit(1)``, as a killed process), once: it creates MARKER first and never fires again.
FAULT_ENV = "RETINAKIT_INJECT_WORKER_FAULT"
#: Ray's setting of its workers' niceness (added to the raylet's; Ray's default 15).
WORKER_NICENESS_ENV = "RAY_worker_niceness"
#: Seconds to wait for a HOST:PORT to answer before calling it unreachable.
CONNECT_TIMEOUT_S = 5.0


class WorkerError(RetinakitError):
    """A work item failed in a worker (the message names the item)."""


@dataclass
class Backend:
    """How a stage runs its work items (none of it changes what is written)."""

    #: "local" (this machine's processes) or "ray" (a Ray cluster).
    name: str = "local"
    #: Ray: "auto" (the cluster started on this machine by ``ray start``), HOST:PORT or
    #: ray://HOST:PORT; None: ``RAY_ADDRESS``, else a Ray instance started for this run.
    address: str | None = None
    #: Ray workers (actors); 0: as many as the cluster's CPUs (GPUs) allow. Local process
    #: counts are the stage's own (``collect --workers``).
    workers: int = 0
    #: Resources reserved per Ray worker.
    num_cpus: float = 1.0
    num_gpus: float = 0.0
    #: Ray: restarts of a dead worker and retries of each of its tasks.
    max_retries: int = 3

    def validate(self) -> None:
        require(self.name in BACKENDS,
                f"--backend: expected one of {', '.join(BACKENDS)}, found {self.name!r}")
        require(isinstance(self.workers, int) and self.workers >= 0,
                f"--workers: expected an integer >= 1, found {self.workers!r}")
        require(self.num_cpus >= 0, f"--task-cpus: expected >= 0, found {self.num_cpus!r}")
        require(self.num_gpus >= 0, f"--task-gpus: expected >= 0, found {self.num_gpus!r}")
        require(self.num_cpus > 0 or self.num_gpus > 0,
                "--task-cpus/--task-gpus: a worker must reserve some CPU or GPU, found 0 and 0")
        require(self.max_retries >= 0,
                f"max_retries: expected >= 0, found {self.max_retries!r}")
        require(self.name == "ray" or self.address is None,
                f"--ray-address {self.address}: only used with --backend ray")

    @property
    def is_ray(self) -> bool:
        return self.name == "ray"


LOCAL = Backend()


def with_backend(config: dict[str, Any], backend: Backend | None) -> dict[str, Any]:
    """``config`` (a stored config dict) with the backend that ran it (not compared on resume:
    see :data:`retinakit.artifacts.RUN_ONLY_KEYS`)."""
    return {**config, "backend": (backend or LOCAL).name}


# --------------------------------------------------------------------------------------------
# Ray: import and connect
# --------------------------------------------------------------------------------------------


def import_ray() -> Any:
    """The ``ray`` module, or ConfigError :data:`RAY_MISSING`."""
    try:
        import ray
    except ImportError:
        raise ConfigError(RAY_MISSING) from None
    return ray


def _probe(address: str) -> None:
    """Fail in one line when HOST:PORT does not answer (``ray.init`` would retry for minutes)."""
    target = address.split("://", 1)[-1]
    host, _, port = target.rpartition(":")
    require(bool(host) and port.isdigit(),
            f"--ray-address: expected auto, HOST:PORT or ray://HOST:PORT, found {address!r}")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), CONNECT_TIMEOUT_S):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise ConfigError(f"--ray-address {address}: no Ray cluster answers there ({reason}); "
                          "start one with `ray start --head` or fix the address") from None


def connect(backend: Backend) -> Any:
    """The ``ray`` module, connected to ``backend.address`` (or ``RAY_ADDRESS``, else a Ray
    instance started here); a session already connected (tests, notebooks) is used as is."""
    ray = import_ray()
    if ray.is_initialized():
        return ray
    address = backend.address or os.environ.get("RAY_ADDRESS") or None
    if address is not None and address != "auto":
        _probe(address)
    if address is None:
        # Ray runs its workers at niceness +15 by default; the instance started for this run
        # runs them at the driver's priority, as the local backend's processes are
        os.environ.setdefault(WORKER_NICENESS_ENV, "0")
    # ray's progress bars would replace builtins.print in this process; retinakit has its own
    os.environ.setdefault("RAY_TQDM_PATCH_PRINT", "0")
    import logging

    try:
        ray.init(address=address, include_dashboard=False if address is None else None,
                 logging_level=logging.WARNING, configure_logging=True,
                 log_to_driver=False)  # worker output goes to the Ray logs
    except (ConnectionError, RuntimeError, ValueError) as exc:
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"--ray-address {address}: cannot connect to a Ray cluster "
                          f"({text})") from None
    return ray


def prepare(backend: Backend | None) -> Backend:
    """Check ``backend`` (and for Ray: import it and connect) before a stage makes any file, so
    a missing ray or an unreachable cluster fails in one line with nothing left behind."""
    backend = backend or LOCAL
    backend.validate()
    if backend.is_ray:
        connect(backend)
    return backend


def _ray_workers(ray: Any, backend: Backend, items: Iterable[Any]) -> int:
    if backend.workers:
        count = backend.workers
    else:
        resources = ray.cluster_resources()
        fits = []
        if backend.num_cpus > 0:
            fits.append(int(resources.get("CPU", 1) // backend.num_cpus))
        if backend.num_gpus > 0:
            fits.append(int(resources.get("GPU", 0) // backend.num_gpus))
        count = min(fits) if fits else 1
        if backend.num_gpus > 0 and count < 1:
            raise ConfigError(f"--task-gpus {backend.num_gpus}: the Ray cluster has "
                              f"{resources.get('GPU', 0):g} GPUs")
    if isinstance(items, Sized):
        count = min(count, len(items))
    return max(1, count)


# --------------------------------------------------------------------------------------------
# The ordered map
# --------------------------------------------------------------------------------------------


def _describe_error(what: str, exc: BaseException) -> str:
    if isinstance(exc, RetinakitError):
        return f"{what}: {exc}"
    text = str(exc).strip().splitlines()
    return f"{what}: {type(exc).__name__}" + (f": {text[0]}" if text else "")


def ordered_map(
    task: Callable[[Any, Any], Any],
    items: Iterable[Any],
    *,
    backend: Backend | None = None,
    setup: Callable[..., Any] | None = None,
    setup_args: tuple = (),
    teardown: Callable[[Any], None] | None = None,
    describe: Callable[[Any], str] = str,
    workers: int | None = None,
) -> Iterator[Any]:
    """``task(state, item)`` for every item, yielded in item order (see the module docstring).

    ``task``, ``setup`` and ``teardown`` must be module-level functions (they are sent to
    worker processes by name). ``workers``: the local process count (default 1: in this
    process); Ray uses ``backend.workers``, else as many as the cluster holds.
    ``items`` may be a generator: it is read only as the window advances.
    """
    backend = backend or LOCAL
    backend.validate()
    if backend.is_ray:
        yield from _ray_map(task, items, backend, setup, setup_args, describe)
        return
    count = workers or 1
    if count == 1:
        state = setup(*setup_args) if setup is not None else None
        try:
            for item in items:
                yield task(state, item)
        finally:
            if teardown is not None:
                teardown(state)
        return
    yield from _pool_map(task, items, count, setup, setup_args, describe)


_pool_state: Any = None


def _pool_init(setup: Callable[..., Any] | None, setup_args: tuple) -> None:
    global _pool_state
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _pool_state = setup(*setup_args) if setup is not None else None


def _pool_call(job: tuple[Callable[[Any, Any], Any], Any]) -> Any:
    task, item = job
    return task(_pool_state, item)


def _pool_map(task, items, count, setup, setup_args, describe) -> Iterator[Any]:
    import multiprocessing as mp

    # spawn: workers must not inherit a parent's PyBullet client or GL context.
    context = mp.get_context("spawn")
    window = 2 * count
    with context.Pool(count, initializer=_pool_init, initargs=(setup, setup_args)) as pool:
        pending: deque = deque()
        todo = iter(items)
        for item in todo:
            pending.append((item, pool.apply_async(_pool_call, ((task, item),))))
            if len(pending) >= window:
                break
        while pending:
            item, result = pending.popleft()
            try:
                value = result.get()
            except Exception as exc:  # noqa: BLE001 - any failure in a worker, one line
                raise WorkerError(_describe_error(describe(item), exc)) from None
            nxt = next(todo, None)
            if nxt is not None:
                pending.append((nxt, pool.apply_async(_pool_call, ((task, nxt),))))
            yield value


class _RayWorker:
    """One Ray actor: the state ``setup`` built, and the tasks run on it one at a time.

    The state is built by the first task (and again by the first task after a restart): each
    task carries ``setup`` and the object-store references of its arguments, which the driver
    keeps alive for the whole map.
    """

    def __init__(self) -> None:
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        self.ready = False
        self.state: Any = None

    def run(self, setup: Callable[..., Any] | None, shared: list[Any], cwd: str,
            task: Callable[[Any, Any], Any], item: Any, fault: str | None,
            retina_env: tuple[str, str]) -> Any:
        if not self.ready:
            import ray

            if os.path.isdir(cwd):  # the driver's: its relative paths mean the same here
                os.chdir(cwd)
            name, choice = retina_env  # the driver's retina path (see _retina_env)
            os.environ[name] = choice
            args = ray.get(shared) if shared else []
            self.state = setup(*args) if setup is not None else None
            self.ready = True
        if fault is not None and not Path(fault).exists():
            Path(fault).touch()
            sys.stderr.flush()
            os._exit(1)  # an injected fault (tests): the process dies mid-task
        return task(self.state, item)


def _fault_for(index: int) -> str | None:
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return None
    marker, _, at = spec.rpartition(":")
    return marker if at.isdigit() and int(at) == index else None


def _retina_env() -> tuple[str, str]:
    """(``retinakit.retina.fast.BACKEND_ENV``, "native" or "torch"): the retina path this
    driver's ``backend="auto"`` takes, which every Ray worker is given (native: demanded, so a
    worker that cannot take it refuses). Passed as a pair so a worker sets it before importing
    anything (a stage without a retina does not import torch there)."""
    from retinakit.retina import fast

    return fast.BACKEND_ENV, fast.auto_choice()


#: Ray: tasks queued on one worker at a time (one running, one waiting: no idle gap).
RAY_DEPTH = 2
#: Ray: items in flight or finished but not yet yielded, per worker (a worker that is slower
#: than the others holds the head of the order back only once this many are done).
RAY_WINDOW_PER_WORKER = 4


def _ray_map(task, items, backend: Backend, setup, setup_args, describe) -> Iterator[Any]:
    """The Ray ordered map: a task goes to a worker as soon as it has room (the one with the
    fewest queued), whichever item finishes first; results are yielded in item order."""
    ray = connect(backend)
    items = list(items) if isinstance(items, Sized) else items
    count = _ray_workers(ray, backend, items)
    args = [ray.put(a) for a in setup_args]  # once, whatever the number of workers
    cwd = os.getcwd()
    retina_env = _retina_env()
    actor_class = ray.remote(_RayWorker).options(
        num_cpus=backend.num_cpus, num_gpus=backend.num_gpus,
        max_restarts=backend.max_retries, max_task_retries=backend.max_retries)
    actors = [actor_class.remote() for _ in range(count)]
    load = [0] * count
    window = RAY_WINDOW_PER_WORKER * count
    todo = enumerate(iter(items))
    submitted: dict[int, tuple[Any, Any]] = {}   # index -> (item, ref), not yet yielded
    running: dict[Any, tuple[int, int]] = {}     # ref -> (index, worker), not yet finished
    head = 0            # the next index to yield
    exhausted = False

    def fill() -> None:
        nonlocal exhausted
        while not exhausted and len(submitted) < window and min(load) < RAY_DEPTH:
            nxt = next(todo, None)
            if nxt is None:
                exhausted = True
                return
            index, item = nxt
            k = min(range(count), key=load.__getitem__)
            load[k] += 1
            ref = actors[k].run.remote(setup, args, cwd, task, item, _fault_for(index),
                                       retina_env)
            submitted[index] = (item, ref)
            running[ref] = (index, k)

    def value_of(item: Any, ref: Any) -> Any:
        try:
            return ray.get(ref)
        except ray.exceptions.RayTaskError as exc:
            cause = exc.cause if getattr(exc, "cause", None) is not None else exc
            raise WorkerError(_describe_error(describe(item), cause)) from None
        except ray.exceptions.RayActorError as exc:
            text = str(exc).strip().splitlines()
            raise WorkerError(
                f"{describe(item)}: its Ray worker died {backend.max_retries + 1} times"
                + (f" ({text[0]})" if text else "")) from None

    try:
        fill()
        while submitted:
            item, ref = submitted[head]
            if ref in running:  # wait for any task, so a free worker gets the next at once
                done, _ = ray.wait(list(running), num_returns=1)
                for finished in done:
                    _, k = running.pop(finished)
                    load[k] -= 1
                fill()
                continue
            del submitted[head]
            head += 1
            value = value_of(item, ref)
            fill()
            yield value
    finally:
        for actor in actors:
            ray.kill(actor, no_restart=True)
