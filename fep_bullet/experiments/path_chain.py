"""Chaining with the path model, ``chain``'s default: the agent traces a human sample of the letter.

:class:`PathSettings` sets the model (:class:`controllers.tracing.PathModel`, lengths in canvas pixels) and
its planner (:func:`controllers.planning.trace_chain`).  :func:`trace_letter` traces each of the letter's
most typical templates (:func:`fep_bullet.templates.letter_templates`) and keeps the trace that wrote the
most of its template, then the one of least ``G`` per template point: the way of writing the letter that the
agent expects to write best.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers.errors import check_number
from controllers.planning import TraceResult, trace_chain
from controllers.tracing import PathModel, resample

from ..canvas import CanvasConfig
from ..classifier import letter_scale
from ..env import DrawingEnv
from ..letters import CharacterTrajectories
from ..templates import letter_templates
from .world import EnvWorld

__all__ = ["PathSettings", "LetterTrace", "path_model", "trace_letter", "trace_summary"]


@dataclass(frozen=True)
class PathSettings:
    """The path model and its planner: the pen's tolerance ``sigma_px``, the template's point spacing
    ``spacing_px`` and how far one action may advance along it, ``window_px`` (canvas pixels); ``kappa``
    (nats per template point written); ``width`` (plans kept), ``max_steps`` (the most actions a chain may
    take), ``per_primitive`` (durations kept per primitive tried), ``patience`` (actions in a row that may
    not pay), ``exemplars`` (the letter's most typical templates, each traced) and ``whole_primitives`` (every
    action runs its primitive to the end: the planner then chooses only which primitive comes next)."""

    sigma_px: float = 1.0
    spacing_px: float = 0.5
    window_px: float = 20.0
    kappa: float = 1.0
    width: int = 4
    max_steps: int = 30
    per_primitive: int = 2
    patience: int = 2
    exemplars: int = 3
    whole_primitives: bool = False

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.type != "bool":
                check_number(f"path.{f.name}", getattr(self, f.name), integer=f.type == "int")


def path_model(template: np.ndarray, canvas: CanvasConfig, settings: PathSettings, steps: int) -> PathModel:
    """The path model of one template ((T + 1, 2) canvas metres) on ``canvas``, for primitives of ``steps``
    control steps."""
    px = float(canvas.extent) / canvas.size
    spacing = settings.spacing_px * px
    return PathModel(resample(template, spacing), spacing, settings.sigma_px * px, settings.kappa,
                     max(1, int(round(settings.window_px / settings.spacing_px))),
                     steps if settings.whole_primitives else PathModel.min_steps)


@dataclass(frozen=True)
class LetterTrace:
    """A traced letter: the planner's result, the template traced ((T + 1, 2) canvas metres), its rank among
    the letter's templates (0: the most typical), how much of it was written (0 to 1), and the seconds taken."""

    result: TraceResult
    template: np.ndarray
    exemplar: int
    written: float
    seconds: float
    model: PathModel


def trace_letter(env: DrawingEnv, commands: np.ndarray, data: CharacterTrajectories, letter: str,
                 letter_size: float, settings: PathSettings = PathSettings()) -> LetterTrace:
    """Reset ``env`` and trace ``letter`` with the primitives' ``commands`` (n, T, n_joints) in [-1, 1]; the
    env is left after the kept trace.  ``letter_size``: the data set's median letter size on the canvas, m."""
    t0 = time.perf_counter()
    scale = letter_scale(data, letter_size)
    canvas = env.canvas.config
    world = EnvWorld(env)
    best = None
    for rank, template in enumerate(letter_templates(data, letter, scale, settings.exemplars, canvas)):
        model = path_model(template, canvas, settings, commands.shape[1])
        env.reset()
        result = trace_chain(world, commands, model, settings.max_steps, settings.width, settings.per_primitive,
                             settings.patience)
        written = float(result.progress[-1]) / model.end if len(result.ks) else 0.0
        key = (-written, float(result.efe.sum()) / model.end)
        if best is None or key < best[0]:
            best = (key, result, template, rank, written, model)
    _, result, template, rank, written, model = best
    env.reset()  # leave the env after the kept trace, which need not be the last one tried
    for k, t in zip(result.ks, result.durations):
        env.run(commands[int(k)][:int(t)])
    return LetterTrace(result, template, rank, written, time.perf_counter() - t0, model)


def trace_summary(trace: LetterTrace, letter: str, settings: PathSettings) -> dict[str, Any]:
    """The JSON-ready record of a traced letter."""
    r = trace.result
    return {"letter": letter, "model": "path", "steps": int(len(r.ks)), "ks": r.ks.tolist(),
            "durations": r.durations.tolist(), "efe": r.efe.tolist(), "efe_total": float(r.efe.sum()),
            "progress": r.progress.tolist(), "template_points": int(trace.model.end), "written": trace.written,
            "template_rank": trace.exemplar, "rewind_exact": bool(np.all(r.rewind_exact)),
            "ms_per_step": 1e3 * r.seconds_per_step, "seconds": trace.seconds, "settings": dataclasses.asdict(settings)}
