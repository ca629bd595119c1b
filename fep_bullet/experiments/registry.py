"""The list of experiment subcommands the CLI offers (filled as modules land)."""

from __future__ import annotations

COMMANDS: list = []


def _load() -> None:
    from . import bench, chain, data, evaluate, learn, reproduce, sweep

    COMMANDS.extend([learn.register, sweep.register, chain.register, evaluate.register, bench.register,
                     data.register, reproduce.register])


_load()
