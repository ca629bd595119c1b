"""``fep-bullet reproduce``: the verdict rules on cases with known answers, and the whole pipeline at smoke scale."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from fep_bullet.experiments import reproduce as rp

from helpers import assert_png_drawn, assert_user_error, run_main


# --------------------------------------------------------------------------
# Verdict rules
# --------------------------------------------------------------------------


def _evaluation(diffs: dict[int, float], p: float) -> dict:
    per_size = {str(n): {"mean_difference": d, "learned": {"mean": 2.0 - 0.5 * i}, "random": {"mean": 1.0}}
                for i, (n, d) in enumerate(diffs.items())}
    pooled = {"mean_difference": float(np.mean(list(diffs.values()))), "sign_flip_p": p}
    return {"sizes": list(diffs), "statistics": {"complexity": {"per_size": per_size, "pooled": pooled}}}


@pytest.mark.parametrize("diffs, p, verdict", [
    ({10: -0.3, 20: -0.2, 30: -0.1}, 0.01, "reproduces"),
    ({10: -0.3, 20: -0.2, 30: +0.05}, 0.01, "partly: pooled learned lower, not at every size"),
    ({10: -0.3, 20: -0.2, 30: -0.1}, 0.06, "not reproduced: no pooled difference at the 5% level"),
    ({10: +0.3, 20: +0.2, 30: +0.1}, 0.01, "reversed: random lower"),
])
def test_r4_verdict(diffs, p, verdict):
    v = rp.r4_verdict(_evaluation(diffs, p))
    assert v["verdict"] == verdict
    assert v["size_trend_rho"] == pytest.approx(-1.0)  # learned means fall with n by construction


def _run(final: dict, history: dict | None = None, measures: dict | None = None) -> dict:
    return {"final": final, "initial": {"complexity": 100.0}, "history": history or {}, "measures": measures or {}}


def test_r1_verdict_sees_the_late_climb():
    flat = {"inaccuracy_at_0.6E": 48.0, "inaccuracy_last_4pct": 30.0, "complexity_first_4pct": 60.0,
            "complexity_last_4pct": 5.0, "inaccuracy_lowest_bin_after_0.6E": 29.0}
    climb = {**flat, "inaccuracy_last_4pct": 35.0, "inaccuracy_lowest_bin_after_0.6E": 20.0}  # 35 / 20 > 1.1
    assert rp.r1_verdict([_run({}, flat)] * 3)["verdict"] == "reproduces"
    v = rp.r1_verdict([_run({}, flat), _run({}, climb)])
    assert v["verdict"] == "partly"  # falls on the mean and the worst seed, but one seed climbs again
    assert v["checks"][2]["worst"] == pytest.approx(1.75) and not v["checks"][2]["pass_worst"]
    rising = {**flat, "inaccuracy_last_4pct": 60.0, "inaccuracy_lowest_bin_after_0.6E": 40.0}
    assert rp.r1_verdict([_run({}, rising)] * 2)["verdict"] == "not reproduced"


def test_r3_verdict():
    def m(R, p):
        return {"learned": {"topology_alignment": R, "topology_p_value": p, "topology_direction": 1},
                "random_mean": {"topology_alignment": 0.16}}
    assert rp.r3_verdict([_run({}, measures=m(0.8, 0.001)), _run({}, measures=m(0.6, 0.002))])["verdict"] == \
        "reproduces"
    assert rp.r3_verdict([_run({}, measures=m(0.3, 0.001)), _run({}, measures=m(0.4, 0.01))])["verdict"] == "partly"
    assert rp.r3_verdict([_run({}, measures=m(0.8, 0.001)), _run({}, measures=m(0.6, 0.2))])["verdict"] == \
        "not reproduced"


def _sweep(curves):  # curves[seed] = index errors for betas 1/4, 1/2, 1, 8
    betas = (0.25, 0.5, 1.0, 8.0)
    return {"seeds": list(range(len(curves))), "betas": {
        f"{b:g}": {"beta": b, "runs": [{"seed": s, "mean_index_error": c[i]} for s, c in enumerate(curves)],
                   "mean": {"mean_index_error": float(np.mean([c[i] for c in curves]))}}
        for i, b in enumerate(betas)}}


def test_r2_verdict_uses_the_mean_curve_and_every_seed():
    sweep = _sweep
    assert rp.r2_verdict(sweep([[5, 4, 3, 1], [6, 5, 2, 1]]))["verdict"] == "reproduces"
    assert rp.r2_verdict(sweep([[9, 5, 1, 1], [3, 4, 3.5, 1]]))["verdict"] == "partly"  # mean falls, one seed not
    assert rp.r2_verdict(sweep([[1, 2, 3, 1], [1, 2, 3, 1]]))["verdict"] == "not reproduced"


def test_step_scaling_decision_follows_its_rule():
    def runs(fe):
        return [{"final": {"free_energy": f, "complexity": 0.0, "inaccuracy": f, "mean_index_error": 0.0},
                 "history": {"late_climb_nats": 0.0}, "measures": {"learned": {"topology_alignment": 0.5}}}
                for f in fe]
    ev = {"sizes": [10], "letters": ["h", "r"], "per_letter": {"10": {"h": {"learned": [2.0]},
                                                                      "r": {"learned": [0.5]}}}}
    base = {"unit_step": runs([30, 31, 32]), "paper_order": runs([30, 31, 32])}
    lower_everywhere = rp.controls(dict(base, probe_step=runs([29, 30, 31.9])), {"paper_letters": ev,
                                                                                 "ambiguity_none": ev})
    assert lower_everywhere["step_scaling_decision"] == "probe"
    one_higher = rp.controls(dict(base, probe_step=runs([20, 20, 32.1])), {"paper_letters": ev, "ambiguity_none": ev})
    assert one_higher["step_scaling_decision"] == "unit"
    assert one_higher["ambiguity"]["h_minus_r_tempered"] == 1.5 and not one_higher["ambiguity"]["explains_h"]


def _study_run(fe: float, alignment: float) -> dict:
    """A learning run's record with every number build_report reads: R1's history falls and plateaus."""
    history = {"inaccuracy_at_0.6E": 48.0, "inaccuracy_last_4pct": 30.0, "complexity_first_4pct": 60.0,
               "complexity_last_4pct": 5.0, "inaccuracy_lowest_bin_after_0.6E": 29.0, "late_climb_nats": 0.0}
    learned = {"topology_alignment": alignment, "topology_p_value": 0.001, "topology_direction": 1,
               "mean_pairwise_iou": 0.1, "direction_spread": 1.0}
    return {"final": {"free_energy": fe, "complexity": 0.5, "inaccuracy": fe, "mean_index_error": 0.1,
                      "distinct_winners": 6},
            "initial": {"complexity": 100.0}, "history": history,
            "measures": {"learned": learned, "random_mean": {"topology_alignment": 0.16, "mean_pairwise_iou": 0.2,
                                                            "direction_spread": 1.0}}}


def test_the_report_gives_each_claim_the_verdict_of_its_own_data():
    # Each claim gets data with a different answer, so that data fed to the wrong claim changes a verdict:
    # R3's ring alignment 0.3 is below its threshold (partly); the goal sweep rises with beta (not reproduced);
    # the other letters' random repertoires chain better (reversed).
    learning = {v: [_study_run(30.0 + i, alignment=0.3) for i in range(2)] for v in rp.VARIANTS}
    letters = {"letters": ["h", "r"],
               "per_letter": {n: {"h": {"learned": [2.0]}, "r": {"learned": [0.5]}} for n in ("10", "20", "30")}}
    chaining = {"paper_letters": {**_evaluation({10: -0.3, 20: -0.2, 30: -0.1}, 0.01), **letters},
                "other_letters": _evaluation({10: +0.3, 20: +0.2, 30: +0.1}, 0.01),
                "ambiguity_none": {**_evaluation({10: -0.3, 20: -0.2, 30: +0.05}, 0.01), **letters}}
    sweeps = {"winner": _sweep([[5, 4, 3, 1], [6, 5, 2, 1]]), "goal": _sweep([[1, 2, 3, 1], [1, 2, 3, 1]])}
    report = rp.build_report(rp.SCALES["smoke"], learning, sweeps, chaining)
    assert {claim: v["verdict"] for claim, v in report["verdicts"].items()} == {
        "R1": "reproduces", "R2_winner": "reproduces", "R2_goal": "not reproduced", "R3": "partly",
        "R4": "reproduces", "R4_other_letters": "reversed: random lower"}
    assert report["chaining_controls"]["ambiguity_none"]["verdict"] == "partly: pooled learned lower, not at every size"
    assert report["default_variant"] == "probe_step" and report["scale"]["name"] == "smoke"


# --------------------------------------------------------------------------
# The pipeline, end to end, at smoke scale
# --------------------------------------------------------------------------


def _reproduce(out, *extra):
    return subprocess.run([sys.executable, "-m", "fep_bullet", "reproduce", "--scale", "smoke", "--workers", "1",
                           "--out", str(out), *extra], capture_output=True, text=True, timeout=1200)


@pytest.mark.slow
def test_reproduce_smoke_writes_the_report_and_resumes(tmp_path):
    out = tmp_path / "study"
    proc = _reproduce(out)
    assert proc.returncode == 0, proc.stderr
    assert "[1/10]" in proc.stderr and "[10/10]" in proc.stderr  # progress, stage by stage
    report = json.loads((out / "report.json").read_text())
    assert set(report["verdicts"]) == {"R1", "R2_winner", "R2_goal", "R3", "R4", "R4_other_letters"}
    # Each verdict is its rule applied to the report's own numbers (the rules' answers are tested above);
    # compared as JSON text, where NaN (a rho of one size) equals itself.
    learned = report["learning"][report["default_variant"]]
    recomputed = {"R1": rp.r1_verdict(learned), "R2_winner": rp.r2_verdict(report["sweeps"]["winner"]),
                  "R2_goal": rp.r2_verdict(report["sweeps"]["goal"]), "R3": rp.r3_verdict(learned),
                  "R4": rp.r4_verdict(report["chaining"]["paper_letters"]),
                  "R4_other_letters": rp.r4_verdict(report["chaining"]["other_letters"])}
    assert json.dumps(report["verdicts"], sort_keys=True) == json.dumps(recomputed, sort_keys=True)
    assert report["targets"] == rp.TARGETS and report["scale"]["name"] == "smoke"
    assert report["default_variant"] == rp.default_variant()
    assert [r["seed"] for r in report["learning"][rp.default_variant()]] == [0, 1]
    assert len(report["learning"]["probe_step"][0]["measures"]["random_draws"]) == 2
    assert report["chaining"]["other_letters"]["letters"] == ["e", "g", "n", "o", "q"]
    assert report["chaining"]["ambiguity_none"]["ambiguity"] == "none"
    md = (out / "report.md").read_text()
    assert md.startswith("# fep-bullet") and "fep-bullet reproduce --out" in md and "| R3," in md
    for name in ("beta_sweep", "late_climb", "training_curves_seed0", "primitives_seed1", "chaining_paper_letters",
                 "chaining_other_letters", "chaining_ambiguity_none", "chaining_letter_size_0.5"):
        assert_png_drawn(out / "figures" / f"{name}.png")

    # Run again: every run is finished with the same config, so nothing is learned again.
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("metrics.json")}
    first = {name: (out / name).read_bytes() for name in ("report.json", "report.md")}
    again = _reproduce(out)
    assert again.returncode == 0, again.stderr
    assert {p: p.stat().st_mtime_ns for p in out.rglob("metrics.json")} == stamps
    assert {name: (out / name).read_bytes() for name in first} == first  # the resumed study reports the same bytes

    # Another scale in the same folder is refused with one sentence naming the differing key.
    other = _reproduce(out, "--chain-iterations", "70")
    assert other.returncode == 2 and "Traceback" not in other.stderr
    assert "differs at search.iterations (60 there, 70 asked for)" in other.stderr


@pytest.mark.parametrize("args, sentence", [
    (["--seeds", "1"], "--seeds must be >= 2, got 1."),
    (["--methods", "fep,bogus"], "unknown method 'bogus' in --methods; choose among"),
])
def test_bad_values_are_refused_before_the_folder_is_made(tmp_path, capsys, args, sentence):
    result = run_main(capsys, "reproduce", "--scale", "smoke", "--workers", "1", "--out", str(tmp_path / "s"), *args)
    assert_user_error(result, sentence)
    assert result.stderr.count("\n") == 1 and not (tmp_path / "s").exists()
