"""A judge that reads drawings on the chaining canvas as a person does: which of the 20 letters, or none.

It never sees a planner's model.  ``Judge.default().read(images)`` gives each drawing's ``read_as`` (a
letter or None), ``confidence`` and ``legible(letter)``.  Run time is numpy only (:mod:`.model`); the
drawings it learns from are in :mod:`.drawings`, its training in :mod:`.train`, the drawings labelled by
eye and the agreement with them in :mod:`.labelled`; docs/judge.md tells how it was built.
"""

from .model import CLASSES, MODEL_PATH, NONE, Judge, Reading, Readings, features

__all__ = ["CLASSES", "MODEL_PATH", "NONE", "Judge", "Reading", "Readings", "features"]
