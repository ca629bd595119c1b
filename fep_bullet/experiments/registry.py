"""The list of experiment subcommands the CLI offers (filled as modules land)."""

from __future__ import annotations

COMMANDS: list = []
