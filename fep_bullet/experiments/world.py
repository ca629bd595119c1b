"""The world factory as the commands use it: every command builds its arm and env through
:mod:`fep_bullet.world`, which the Gymnasium environments and the Python API share."""

from __future__ import annotations

from ..world import EnvWorld, PrimitiveWorld, chain_env, make_arm, make_env, resolve

__all__ = ["EnvWorld", "PrimitiveWorld", "chain_env", "make_arm", "make_env", "resolve"]
