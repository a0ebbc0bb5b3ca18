"""``generate.backend: ray``: the shards of :func:`hatraj.data.generate.run_generate` as Ray
tasks, on the cluster named by ``RAY_ADDRESS`` or on a local Ray instance.

Each task runs :func:`hatraj.data.generate.generate_shard` in a fresh worker process
(``max_calls=1``: a worker that dies takes one shard with it; the shard resets OMPL's seed
generator first, as in the local pool's reused workers), so a shard's content depends only
on the params and the shard id, whatever the backend, the worker count
or the node. A worker that dies (killed, out of memory, node lost) is retried up to
``generate.max_retries`` times by Ray; a shard that still fails, or raises, is reported by id
(:class:`ShardFailedError`) after the other shards have finished, never dropped. Ray is an
optional extra (``pip install -e ".[ray]"``), imported only here.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Mapping
from typing import Any

from hatraj.core.config import ConfigError, Params
from hatraj.robot.collision import RobotCapsules

__all__ = ["ShardFailedError", "ray_shards"]

INSTALL = "pip install -e '.[ray]'  (or: pip install ray)"


class ShardFailedError(RuntimeError):
    """Shards that failed on every try: ``failed`` maps shard id -> last error."""

    def __init__(self, failed: Mapping[int, str]) -> None:
        self.failed = dict(sorted(failed.items()))
        ids = ", ".join(str(s) for s in self.failed)
        first = next(iter(self.failed.values()))
        super().__init__(
            f"generate: shard(s) {ids} failed on every try (generate.max_retries); the "
            f"finished shards are kept, rerun to resume. First error: {first}"
        )


def _import_ray():
    try:
        import ray
    except ImportError as exc:
        raise ConfigError(
            f"params.yaml: generate.backend = 'ray' needs Ray, which is not installed: {INSTALL}"
        ) from exc
    return ray


def ray_shards(
    params: Params,
    shards: list[int],
    out_dir: str,
    caps: RobotCapsules,
    workers: int,
    max_retries: int,
    task_fn: Callable[..., dict[str, Any]],
) -> Iterator[dict[str, Any]]:
    """Yield the stats of each shard of ``shards`` as its task finishes (any order).

    Connects to ``RAY_ADDRESS`` when set (the cluster decides the parallelism); otherwise
    starts a local Ray instance with ``workers`` CPUs (0 = all cores) and stops it at the
    end. Raises :class:`ShardFailedError` naming the shards that failed on every try.
    ``task_fn(params, shard, out_dir, caps)``: the task, ``generate``'s shard function
    (passed in: this backend does not import ``generate``)."""
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        address = os.environ.get("RAY_ADDRESS") or None
        kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is None:
            kw["num_cpus"] = workers or os.cpu_count() or 1
        ray.init(address=address, **kw)
        started = True
    try:
        task = ray.remote(num_cpus=1, max_calls=1, max_retries=max_retries)(task_fn)
        p_ref, c_ref = ray.put(params), ray.put(caps)
        pending = {task.remote(p_ref, s, str(out_dir), c_ref): s for s in shards}
        failed: dict[int, str] = {}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            shard = pending.pop(done[0])
            try:
                stats = ray.get(done[0])
            except (ray.exceptions.RayError, OSError) as exc:  # died on every try, or raised
                last = (str(exc).strip().splitlines() or [""])[-1]
                failed[shard] = f"{type(exc).__name__}: {last}"
                continue
            yield stats
        if failed:
            raise ShardFailedError(failed)
    finally:
        if started:
            ray.shutdown()
