"""Shared fixtures and the test tiers.

Plain ``pytest`` runs the default tier: every test not marked ``slow``, with the Hypothesis tests of
tests/test_fuzz.py at the ``fast`` profile.  ``pytest -m slow`` runs the slow tier (whole studies, kill
and resume, sweeps, Ray); ``--hypothesis-profile thorough`` gives the fuzz tests their full example
counts.  .ci/run runs the default tier, then ``-m "slow or fuzz" --hypothesis-profile thorough``.

The letters come from where a user's come from: the copy installed with the package
(``letters_data``, ``letters_file``); no test reads a file outside the repository and its own tmp_path.
Helpers to import live in tests/helpers.py.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from helpers import RECORDED_PLATFORM, pinned_platform, small_chain_setup

#: The Hypothesis profiles: fuzz counts are written for ``thorough`` (Hypothesis's own 100 examples a
#: test), and tests/test_fuzz.py scales them by the active profile's max_examples / 100.
_COMMON = {"derandomize": True, "database": None, "deadline": None, "print_blob": True,
           "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much]}
settings.register_profile("thorough", max_examples=100, **_COMMON)
settings.register_profile("fast", max_examples=5, **_COMMON)
settings.load_profile("fast")  # ``--hypothesis-profile NAME`` loads another after this file


def pytest_report_header(config: pytest.Config) -> str:
    """Which platform the bit-identity guard (tests/test_bit_identity.py) computes as, and how."""
    pinned, how = pinned_platform()
    if pinned is None:
        return f"bit identity: skipped, {how}"
    return f"bit identity: platform {RECORDED_PLATFORM}; pinned with {how}"


@pytest.fixture(scope="session")
def letters_file() -> Path:
    """The Character Trajectories file installed with fep-bullet, as ``load()`` finds it by default."""
    from fep_bullet import letters

    return letters.bundled_file()


@pytest.fixture(scope="session")
def letters_data(letters_file):
    """All 2858 letters, read once per session from ``letters_file``."""
    from fep_bullet import letters

    return letters.load(letters_file)


@pytest.fixture
def new_user(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The environment of a user who set nothing: no $FEP_BULLET_DATA and an empty cache folder (returned)."""
    monkeypatch.delenv("FEP_BULLET_DATA", raising=False)
    cache = tmp_path / "empty-cache"
    monkeypatch.setenv("XDG_CACHE_HOME", str(cache))
    return cache


@pytest.fixture
def small_chain():
    """``small_chain(n=6, T=40, seed=0, letters=("a", "b"))``: (cfg, repertoire, classifier) of
    helpers.small_chain_setup, for chaining on a real DrawingEnv without learning or data."""
    return small_chain_setup


@pytest.fixture
def write_urdf(tmp_path: Path):
    """Write URDF text to a file in tmp_path and return its path."""
    def write(text: str, name: str = "arm.urdf") -> Path:
        path = tmp_path / name
        path.write_text(text)
        return path
    return write


@pytest.fixture(scope="session")
def pybullet_two_joint() -> Path:
    """pybullet_data's TwoJointRobot_w_fixedJoints.urdf."""
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / "TwoJointRobot_w_fixedJoints.urdf"
