"""The list of experiment subcommands the CLI offers (filled as modules land)."""

from __future__ import annotations

COMMANDS: list = []


def _load() -> None:
    from . import bench, chain, data, drawing, evaluate, learn, reproduce, sweep, verify

    COMMANDS.extend([learn.register, sweep.register, chain.register, evaluate.register, bench.register,
                     data.register, drawing.register, verify.register, reproduce.register])


_load()
