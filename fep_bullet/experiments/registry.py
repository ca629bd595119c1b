"""The list of experiment subcommands the CLI offers (filled as modules land)."""

from __future__ import annotations

COMMANDS: list = []


def _load() -> None:
    from . import learn

    COMMANDS.append(learn.register)


_load()
