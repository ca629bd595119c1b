"""Run independent tasks as Ray tasks (``pip install 'fep-bullet[ray]'``), locally or on a cluster.

``--address ray://HEAD:10001`` (Ray client) or ``--address auto`` on a
cluster node, whose every node needs fep-bullet in the same environment;
without ``--address`` a local instance with ``--workers`` CPUs is started and
stopped.  Each task builds its own pybullet client and takes its seed from
its config, so the results equal the process backend's.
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
