"""The full configuration of a run: one frozen dataclass per component, read from and written to TOML.

``config.toml`` in every run folder repeats the run.  This is the edge where
settings are checked: unknown sections or keys and values of the wrong type
or range are refused with a sentence naming the key (:class:`ConfigError`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from controllers.free_energy import FreeEnergyConfig
from controllers.kohonen import KohonenConfig
from controllers.random_search import SearchConfig
from controllers.reservoir import ReservoirConfig

from .canvas import CanvasConfig
from .errors import PARAMETER_ERRORS, ConfigError, ParameterError, is_count
from .sim import SimConfig

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["ArmConfig", "RunConfig", "from_dict", "load_config", "read_toml", "to_toml"]


@dataclass(frozen=True)
class ArmConfig:
    """Which arm, and how it draws; an empty or unset field means the arm's own choice
    (:meth:`fep_bullet.arm.Arm.from_urdf`): the default arm, the pen link, the start posture,
    :attr:`~fep_bullet.arm.Arm.default_joint_speed` (rad/s for a command of 1) and the first joint's
    axis as the canvas normal.
    """

    urdf: str = ""
    pen_frame: str = ""
    initial_posture: tuple[float, ...] = ()
    max_joint_speed: float | None = None
    # Written to TOML only when set, so that earlier runs' config text stays the same.
    canvas_normal: tuple[float, ...] = field(default=(), metadata={"omit_default": True})


@dataclass(frozen=True)
class RunConfig:
    """Everything that decides a learning run."""

    seed: int = 0
    arm: ArmConfig = field(default_factory=ArmConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    # canvas.extent unset: the arm's reach (Arm.default_extent, 2.0 m for the default arm).
    canvas: CanvasConfig = field(default_factory=lambda: CanvasConfig(extent=None))
    reservoir: ReservoirConfig = field(default_factory=ReservoirConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    kohonen: KohonenConfig = field(default_factory=KohonenConfig)
    free_energy: FreeEnergyConfig = field(default_factory=FreeEnergyConfig)

    def __post_init__(self) -> None:
        if not is_count(self.seed, 0):
            raise ParameterError(f"seed must be an integer >= 0, got {self.seed!r}.")

    def replace(self, **sections: dict[str, Any]) -> "RunConfig":
        """A copy with some fields changed: ``cfg.replace(search={"iterations": 100}, seed=3)``."""
        out = {name: value if name == "seed" else dataclasses.replace(getattr(self, name), **value)
               for name, value in sections.items()}
        return dataclasses.replace(self, **out)


_SECTIONS = [f.name for f in dataclasses.fields(RunConfig) if f.name != "seed"]

def _show(value: Any, depth: int = 3, width: int = 80) -> str:
    """A value read from TOML as TOML spells it (``true``, ``"text"``, ``[1, 2]``, ``{a = 1}``), on one line of
    at most about ``width`` characters; safe for values nested thousands deep (TOML dotted keys make them)."""
    if isinstance(value, (list, dict)):
        if depth == 0:
            text = "[...]" if isinstance(value, list) else "{...}"
        elif isinstance(value, list):
            text = "[" + ", ".join(_show(v, depth - 1, width) for v in value[:10]) + (", ...]" if len(value) > 10
                                                                                        else "]")
        else:
            items = [f"{_toml_key(k)} = {_show(v, depth - 1, width)}" for k, v in list(value.items())[:10]]
            text = "{" + ", ".join(items) + (", ...}" if len(value) > 10 else "}")
    elif isinstance(value, int) and value.bit_length() > 256:  # wider than the line; str() may refuse it
        text = f"an integer of {value.bit_length()} bits"
    elif hasattr(value, "isoformat"):  # TOML's dates and times
        text = value.isoformat()
    else:
        try:
            text = _toml_value(value)  # repr() of a float is TOML's spelling, inf and nan included
        except TypeError:  # not a TOML value (from_dict called from Python)
            text = repr(value)
    return text if len(text) <= width else text[:width - 3] + "..."


def _toml_key(key: str) -> str:
    """A table key as TOML writes it: bare when it can be, else quoted."""
    return key if key and all(c.isascii() and (c.isalnum() or c in "-_") for c in key) else _toml_value(key)


def _finite(value: int | float) -> bool:
    """math.isfinite that also takes integers too large for a float (TOML has them)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _coerce(section: str, key: str, default: Any, value: Any, annotation: str) -> Any:
    where = f"{section}.{key}" if section else key
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"config key {where} must be true or false, got {_show(value)}.")
        return value
    if isinstance(default, int) and "float" not in annotation:
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(f"config key {where} must be an integer, got {_show(value)}.")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and _finite(v) for v in value):
            raise ConfigError(f"config key {where} must be a list of numbers, got {_show(value)}.")
        return tuple(float(v) for v in value)
    if isinstance(default, float) or "float" in annotation:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config key {where} must be a number, got {_show(value)}.")
        if not _finite(value):
            raise ConfigError(f"config key {where} must be finite, got {_show(value)}.")
        return float(value)
    if not isinstance(value, str):  # every other default is a string
        raise ConfigError(f"config key {where} must be a string, got {_show(value)}.")
    return value


def from_dict(data: dict[str, Any], source: str = "config") -> RunConfig:
    """Build a :class:`RunConfig` from a TOML-shaped dict; unknown keys are refused."""
    kwargs: dict[str, Any] = {}
    defaults = RunConfig()
    for key, value in data.items():
        if key == "seed":
            kwargs["seed"] = _coerce("", "seed", 0, value, "int")
            continue
        if key not in _SECTIONS:
            raise ConfigError(f"{source}: unknown section or key {key!r} (known: seed, {', '.join(_SECTIONS)}).")
        if not isinstance(value, dict):
            raise ConfigError(f"{source}: {key!r} must be a [{key}] table, got {_show(value)}.")
        current = getattr(defaults, key)
        fields = {f.name: f for f in dataclasses.fields(current)}
        values: dict[str, Any] = {}
        for k, v in value.items():
            if k not in fields:
                name = f"{key}.{k}" if k.isprintable() else repr(f"{key}.{k}")  # one line, whatever the key
                raise ConfigError(f"{source}: unknown key {name} (known: {', '.join(fields)}).")
            default = getattr(current, k)
            if default is None:  # optional numbers: 0 or absent means "unset" in TOML
                values[k] = _coerce(key, k, 1.0, v, "float")
            else:
                values[k] = _coerce(key, k, default, v, str(fields[k].type))
        try:
            kwargs[key] = dataclasses.replace(current, **values)
        except PARAMETER_ERRORS as exc:
            raise ConfigError(f"{source}: {exc}") from None
    try:
        return RunConfig(**kwargs)
    except PARAMETER_ERRORS as exc:
        raise ConfigError(f"{source}: {exc}") from None


def load_config(path: str | os.PathLike) -> RunConfig:
    """Read a TOML config file."""
    return from_dict(read_toml(path), str(path))


def read_toml(path: str | os.PathLike) -> dict[str, Any]:
    """The raw table of a TOML config file."""
    path = Path(path)
    if not os.path.isfile(path):  # False, not OSError, for a name too long for the file system
        raise ConfigError(f"config file {path} is a folder, not a file." if os.path.isdir(path)
                          else f"config file {path} does not exist.")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except ValueError as exc:  # TOMLDecodeError, UnicodeDecodeError, or an integer of more than 4300 digits
        raise ConfigError(f"config file {path} is not valid TOML ({exc}).") from None
    except RecursionError:
        raise ConfigError(f"config file {path} nests arrays or tables too deeply to be read.") from None
    return data


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"')
        escaped = "".join(f"\\u{ord(c):04x}" if c < " " or c == "\x7f" else c for c in escaped)  # control chars
        return f'"{escaped}"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def to_toml(cfg: RunConfig) -> str:
    """The config as TOML text; :func:`from_dict` of it gives ``cfg`` back."""
    lines = ["# fep-bullet run configuration: `fep-bullet learn --config THIS_FILE` repeats the run.",
             f"seed = {cfg.seed}", ""]
    for section in _SECTIONS:
        obj = getattr(cfg, section)
        lines.append(f"[{section}]")
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if f.metadata.get("omit_default") and value == f.default:
                continue
            lines.append(f"# {f.name} is unset (default)" if value is None else f"{f.name} = {_toml_value(value)}")
        lines.append("")
    return "\n".join(lines)
