"""Run independent tasks as Ray tasks, on a local Ray instance or an existing cluster.

Install the extra: ``pip install 'fep-bullet[ray]'``.  Every node of a
cluster needs fep-bullet installed in the same Python environment (Ray ships
the task, not the package).  Point a sweep at a cluster with
``fep-bullet sweep-beta --backend ray --address ray://HEAD:10001 ...`` (Ray
client) or ``--address auto`` on a cluster node.  Without ``--address`` a
local Ray instance with ``--workers`` CPUs is started and stopped again.

Each task builds its own pybullet client and takes its seed from its own
config, so the results equal those of the process backend.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..errors import ConfigError


def map_ray(fn: Callable[[Any], Any], tasks: list, address: str | None = None,
            workers: int | None = None) -> list:
    """``[fn(t) for t in tasks]`` computed as Ray tasks (one CPU each), in task order."""
    try:
        import ray
    except ImportError:
        raise ConfigError("--backend ray needs Ray: pip install 'fep-bullet[ray]'.") from None
    started = False
    if not ray.is_initialized():
        options = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
        if address:
            ray.init(address=address, **options)
        else:
            ray.init(num_cpus=workers, **options)
        started = True
    try:
        remote = ray.remote(num_cpus=1)(fn)
        return ray.get([remote.remote(t) for t in tasks])
    finally:
        if started:
            ray.shutdown()
