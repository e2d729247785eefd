"""Where an evaluation's episodes run: an engine's run(specs, episode_fn)
yields (spec, record) as each episode finishes, in any order."""

from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
import multiprocessing
import time

from tbas_drake.experiments.evaluation.worker import (
    execute_spec,
    worker_failed,
)

ENGINES = ("local", "dask")
# A local worker process is replaced after this many episodes (each
# leaves its diagram behind in memory).
EPISODES_PER_WORKER = 10


class LocalEngine:
    """`workers` worker processes (the "spawn" start method: fork is unsafe
    with Drake's and VTK's threads), each a single-process pool given one
    episode at a time. A worker that dies (a crash in C++) takes only its
    own episode with it, recorded as an error, and is replaced. Each
    worker is also replaced after `episodes_per_worker` episodes: pydrake
    never frees a diagram holding Python LeafSystems (their bound-method
    callbacks keep them alive), about 16 MB per episode, so a long-lived
    worker would grow without bound. (ProcessPoolExecutor's own
    max_tasks_per_child deadlocks on Python 3.11, CPython gh-115634.)"""

    def __init__(self, workers: int,
                 episodes_per_worker: int = EPISODES_PER_WORKER):
        self.workers = workers
        self.episodes_per_worker = episodes_per_worker

    def run(self, specs, episode_fn):
        context = multiprocessing.get_context("spawn")
        queue = list(specs)
        running = {}  # future -> (pool, spec, episodes the pool has run)
        idle = []  # (pool, episodes run) that can take another
        try:
            while queue or running:
                while queue and len(running) < self.workers:
                    pool, used = idle.pop() if idle else (
                        ProcessPoolExecutor(max_workers=1,
                                            mp_context=context), 0)
                    spec = queue.pop(0)
                    future = pool.submit(execute_spec, spec, episode_fn)
                    running[future] = (pool, spec, used + 1)
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    pool, spec, used = running.pop(future)
                    try:
                        record = future.result()
                    except BrokenProcessPool as e:
                        record = worker_failed(spec, e)
                        used = self.episodes_per_worker  # it is gone
                    except Exception as e:  # noqa: BLE001 (unpicklable)
                        record = worker_failed(spec, e)
                    if used >= self.episodes_per_worker:
                        pool.shutdown()
                    else:
                        idle.append((pool, used))
                    yield spec, record
        finally:
            for pool, _ in idle:
                pool.shutdown()
            for pool, _, _ in running.values():
                pool.shutdown(cancel_futures=True)


class InlineEngine:
    """In this process, one after another (tests, debugging)."""

    workers = 1

    def run(self, specs, episode_fn):
        for spec in specs:
            yield spec, execute_spec(spec, episode_fn)


class DaskEngine:
    """The workers of a Dask distributed cluster: the one at `scheduler`
    (tcp://host:port), or a LocalCluster of `workers` single-threaded
    worker processes started here and closed at the end. Each worker must
    have this package installed (and the tool files it is given)."""

    def __init__(self, workers: int, scheduler: str | None = None):
        self.workers = workers
        self.scheduler = scheduler

    def _client(self):
        """A client of the scheduler, or of a new LocalCluster (returned
        too, to be closed; else None)."""
        from distributed import Client, LocalCluster

        if self.scheduler is not None:
            return Client(self.scheduler), None
        cluster = LocalCluster(
            n_workers=self.workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            memory_limit=0,
        )
        return Client(cluster), cluster

    def run(self, specs, episode_fn):
        from distributed import as_completed

        client, cluster = self._client()
        try:
            futures = {}
            for spec in specs:
                # pure=False: two submissions are two runs; key by episode.
                future = client.submit(
                    execute_spec,
                    spec,
                    episode_fn,
                    pure=False,
                    key=f"tbas-{spec.episode_id}-{time.time_ns()}",
                )
                futures[future.key] = (future, spec)
            for future in as_completed([f for f, _ in futures.values()]):
                _, spec = futures[future.key]
                try:
                    record = future.result()
                except Exception as e:  # noqa: BLE001 (KilledWorker etc.)
                    record = worker_failed(spec, e)
                yield spec, record
                future.release()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


def make_engine(engine: str, workers: int, scheduler: str | None = None,
                episodes_per_worker: int = EPISODES_PER_WORKER):
    """The engine named `engine` ("local", "dask", or "inline")."""
    if engine == "local":
        return LocalEngine(workers, episodes_per_worker)
    if engine == "dask":
        return DaskEngine(workers, scheduler)
    if engine == "inline":
        return InlineEngine()
    raise ValueError(f"unknown engine {engine!r} (known: {ENGINES})")
