"""The path model (controllers/tracing.py), its planner (controllers.planning.trace_chain), the letter templates
(fep_bullet/templates.py) and the legibility rule (fep_bullet/experiments/legibility.py), on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.errors import ParameterError
from controllers.planning import trace_chain
from controllers.tracing import PathModel, resample
from fep_bullet.experiments.legibility import decide, t_interval
from fep_bullet.templates import typicality_order

H = 0.01     # template spacing, m
SIGMA = 0.02


def line_model(points: int = 30, window: int = 40, min_steps: int = 1) -> PathModel:
    """A straight template along +u: P_i = (i H, 0)."""
    return PathModel(np.stack([np.arange(points) * H, np.zeros(points)], axis=1), H, SIGMA, 1.0, window, min_steps)


def test_resample_spaces_points_evenly_and_keeps_the_ends():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    p = resample(path, 0.3)
    # ceil(2 / 0.3) = 7 equal pieces of the polyline's length 2: arc positions k * 2/7, on one leg or the other.
    arc = np.where(p[:, 1] == 0.0, p[:, 0], 1.0 + p[:, 1])
    assert len(p) == 8 and np.allclose(arc, np.arange(8) * 2.0 / 7.0)
    assert np.allclose(p[0], [0, 0]) and np.allclose(p[-1], [1, 1])


def test_surprise_of_a_pen_on_the_template_is_minus_kappa_per_point():
    model = line_model()
    pen = model.points[:5][None]                       # exactly along P_0 .. P_4
    g = model.surprise(pen, 0)
    assert g.shape == (1, 5, 30)                      # progress 0 .. 29: the template's end is in the window
    assert g[0, 4, 4] == pytest.approx(-4.0)           # nothing missed, no stray ink, 4 points written
    assert g[0, 4, 2] == pytest.approx(-2.0 + sum((s - 2) ** 2 * H ** 2 / (2 * SIGMA ** 2) for s in (3, 4)))


def test_surprise_of_a_pen_offset_by_sigma_pays_half_a_nat_per_point_and_step():
    model = line_model()
    pen = (model.points[:5] + [0.0, SIGMA])[None]      # parallel to the template, one sigma away
    g = model.surprise(pen, 0)
    # missed: 4 points at 0.5 nats; stray: 4 steps of one point's ink at 0.5 nats; written: -4.
    assert g[0, 4, 4] == pytest.approx(4 * 0.5 + 4 * 0.5 - 4.0)


def test_surprise_counts_ink_on_the_letter_already_written_as_free():
    model = line_model()
    pen = model.points[[10, 9, 8, 7]][None]            # going back over written points from j = 10
    g = model.surprise(pen, 10)
    assert g[0, 3, 0] == pytest.approx(0.0)


def test_steps_below_min_steps_cannot_be_chosen():
    model = line_model(min_steps=3)
    g = model.surprise(model.points[:6][None], 0)
    assert np.all(np.isinf(g[0, :3])) and np.isfinite(g[0, 3:]).all()


def test_options_give_the_best_durations_apart_and_where_the_pen_is():
    model = line_model()
    pen = model.points[:21][None]                      # 20 steps along the template, to P_20
    # Least surprise runs on to P_22 (P_21 and P_22 lie within sqrt(2) sigma of the pen: each costs less
    # than it gains), but the pen is at P_20, and so is the progress and its surprise.
    assert np.argmin(model.surprise(pen, 0)[0, 20]) == 22
    (opts,) = model.options(pen, 0, count=2, apart=10)
    assert opts == [(pytest.approx(-20.0), 20, 20), (pytest.approx(-10.0), 10, 10)]


def progress_at(model: PathModel, pen: np.ndarray, j: int = 0) -> int:
    return int(model.progress(pen[None], j)[0][0, -1])


def test_a_pen_that_comes_back_along_the_letter_is_where_the_letter_has_come_back_to():
    # Out along +u to P_20, then back along the same line to P_40, which lies where P_0 does.
    out = np.stack([np.arange(21) * H, np.zeros(21)], axis=1)
    model = PathModel(np.concatenate([out, out[-2::-1]]), H, SIGMA, 1.0, 60, 1)
    assert progress_at(model, model.points[:31]) == 30       # not P_10, which lies at the same place


def test_a_stretch_passed_badly_still_counts_as_passed():
    # 3 points on the letter, 6 points 4 sigma beside it, then back onto it at P_12.
    model = line_model()
    pen = model.points[:13].copy()
    pen[3:9, 1] = 4 * SIGMA
    where, g = model.progress(pen[None], 0)
    # held at P_2 while off the letter, back on at the nearest point of the next 3 sigma of arc (P_8)
    assert where[0].tolist() == [0, 1, 2] + [2] * 6 + [8, 10, 11, 12]
    assert g[0, -1] == pytest.approx(model.surprise(pen[None], 0)[0, -1, 12])


@pytest.mark.parametrize("bad", [dict(points=np.zeros((1, 2))), dict(sigma=0.0), dict(window=0),
                                 dict(points=np.full((3, 2), np.nan))])
def test_bad_model_settings_name_the_field(bad):
    kwargs = dict(points=np.zeros((3, 2)), spacing=H, sigma=SIGMA) | bad
    with pytest.raises(ParameterError, match="tracing"):
        PathModel(**kwargs)


class PointWorld:
    """A pen that moves by the commands: a command row (du, dv) moves it that far (m); rewinds exactly."""

    def __init__(self) -> None:
        self.pen, self.ink, self.snaps = np.zeros(2), [], {}

    def snapshot(self):
        key = len(self.snaps) + 1000 * len(self.ink)
        self.snaps[key] = (self.pen.copy(), list(self.ink))
        return key

    def restore(self, snap) -> None:
        pen, ink = self.snaps[snap]
        self.pen, self.ink = pen.copy(), list(ink)

    def release(self, snap) -> None:
        del self.snaps[snap]

    def run(self, commands):
        return self.run_path(commands)[0]

    def run_path(self, commands):
        path = self.pen + np.concatenate([np.zeros((1, 2)), np.cumsum(commands, axis=0)])
        self.pen = path[-1].copy()
        self.ink.append(path)
        image = np.zeros(16)
        image[len(self.ink) % 16] = 1.0
        return image, path


def corner_template():
    """Along +u for 0.2 m, then along +v for 0.2 m."""
    return resample(np.array([[0.0, 0.0], [0.2, 0.0], [0.2, 0.2]]), H)


def test_trace_chain_writes_a_corner_with_primitives_that_go_right_and_up():
    A = np.zeros((3, 30, 2))
    A[0, :, 0] = 0.01          # right, 1 cm a step
    A[1, :, 1] = 0.01          # up
    A[2, :, :] = -0.01         # down-left: never useful
    model = PathModel(corner_template(), H, SIGMA, 1.0, 40, 3)
    world = PointWorld()
    r = trace_chain(world, A, model, max_steps=10, width=2)
    assert r.written and r.ks.tolist() == [0, 1] and r.durations.tolist() == [20, 20]
    assert r.progress.tolist() == [20, 40] and r.rewind_exact.all()
    assert np.allclose(world.pen, [0.2, 0.2])          # the world is left after the chosen plan
    assert r.efe.tolist() == [pytest.approx(-20.0), pytest.approx(-20.0)]   # along the letter: nothing missed
    assert not world.snaps                              # every snapshot released


def test_trace_chain_stops_when_nothing_pays_and_keeps_the_best_prefix():
    A = np.zeros((1, 30, 2))
    A[0, :, :] = -0.01                                  # only a primitive that leaves the letter
    r = trace_chain(PointWorld(), A, PathModel(corner_template(), H, SIGMA, 1.0, 40, 3), max_steps=5)
    assert len(r.ks) == 0 and not r.written and r.images.shape[0] == 0


def test_trace_chain_refuses_bad_counts():
    with pytest.raises(ParameterError, match="width"):
        trace_chain(PointWorld(), np.zeros((1, 5, 2)), line_model(), width=0)


def test_typicality_order_puts_the_middle_image_first():
    size = 8
    images = np.zeros((3, size * size))
    for i, col in enumerate((1, 3, 6)):                  # vertical strokes at columns 1, 3 and 6
        images[i].reshape(size, size)[:, col] = 1.0
    assert typicality_order(images, size).tolist() == [1, 0, 2]


def test_t_interval_of_a_known_case():
    low, high = t_interval(np.array([1.0, 2.0, 3.0]))
    half = 4.302652729911275 / math.sqrt(3)             # t(0.975, 2) x sd 1 / sqrt(3)
    assert (low, high) == (pytest.approx(2 - half), pytest.approx(2 + half))


def test_decide_applies_the_rule_written_before_the_runs():
    cand = np.array([10, 11, 12, 10, 9])
    better = cand + np.array([2, 1, 2, 3, 2])
    assert decide(cand, better, costlier=False)["replaces"]
    assert decide(cand, better, costlier=True)["replaces"]          # it gains 2 letters per repertoire
    slight = cand + np.array([1, 0, 1, 1, 0])
    assert not decide(cand, slight, costlier=True)["replaces"]      # costlier, less than 1 letter gained
    assert decide(cand, slight, costlier=False)["replaces"] is False or decide(cand, slight, False)["t95_low"] > 0
    assert not decide(cand, cand + np.array([3, -2, 1, -1, 2]), costlier=False)["replaces"]   # interval spans 0


def test_evaluate_chaining_with_the_path_model_reports_legibility_paired_over_repertoires(tmp_path):
    from fep_bullet.config import RunConfig
    from fep_bullet.experiments.evaluate import ChainStudy, evaluate_chaining
    from fep_bullet.experiments.path_chain import PathSettings

    base = RunConfig().replace(search={"iterations": 20, "steps": 40})
    study = ChainStudy(sizes=(4,), repertoires=2, letters=("c", "l"), path=PathSettings(width=1, exemplars=1,
                                                                                        max_steps=3))
    rep = evaluate_chaining(base, study, tmp_path)
    saved = __import__("json").loads((tmp_path / "chaining.json").read_text())
    assert saved["model"] == "path" and saved["study"]["path"]["width"] == 1
    assert len(saved["chains"]) == 2 * 2 * 2                      # (learned, random) x 2 repertoires x 2 letters
    for c in saved["chains"]:
        assert set(c) >= {"legible", "read_as", "confidence", "written", "steps", "ink"} and c["steps"] <= 3
    st = saved["statistics"]["legible"]
    learned = [np.mean([c["legible"] for c in saved["chains"] if c["kind"] == "learned" and c["repertoire"] == r])
               for r in range(2)]
    random = [np.mean([c["legible"] for c in saved["chains"] if c["kind"] == "random" and c["repertoire"] == r])
              for r in range(2)]
    assert st["per_size"]["4"]["learned"]["per_repertoire"] == learned
    assert st["pooled"]["mean_difference"] == pytest.approx(np.mean(np.subtract(learned, random)))
    assert (tmp_path / "drawings.png").is_file() and rep["chaining_time"]["workers"] == 1
