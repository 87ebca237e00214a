"""Designs: the order of a study's conditions per participant.

Conditions are identified by a text id (``A-d10``: the factors that vary, darkening in %,
or the condition's ``label``) and a repetition number (1, 2, ...). :func:`design` orders them
per participant: ``fixed`` as listed, ``random`` shuffled with ``seed`` and the participant id
(reproducible, so a resumed session continues the same order), ``latin_square`` by a balanced
(Williams) Latin square whose row is the participant's position in ``participants``.
:func:`condition_config` is walls.yaml as one condition shows it.
"""

from __future__ import annotations

import dataclasses
import random
import zlib
from dataclasses import dataclass
from typing import Any

from cave.config import Config, Material, SceneObject
from cave.study.studyfile import NO_SWITCHING_OMEGA, Condition, Study, StudyError

# ------------------------------------------------------------------------------------------
# Designs: the order of conditions per participant
# ------------------------------------------------------------------------------------------


def williams_rows(n: int) -> list[list[int]]:
    """A balanced Latin square (Williams 1949): every condition once per row and per column and,
    for even ``n``, every ordered pair adjacent exactly once; odd ``n`` needs 2n rows (the
    square and its mirror)."""
    if n < 1:
        return []
    first, lo, hi = [0], 1, n - 1
    for j in range(1, n):
        if j % 2:
            first.append(lo)
            lo += 1
        else:
            first.append(hi)
            hi -= 1
    rows = [[(v + r) % n for v in first] for r in range(n)]
    if n % 2:
        rows += [list(reversed(row)) for row in rows]
    return rows


@dataclass(frozen=True)
class Trial:
    """One showing: a condition and its repetition (1, 2, ...)."""

    condition: str
    repetition: int

    @property
    def key(self) -> tuple[str, int]:
        return (self.condition, self.repetition)


def design(study: Study, participant: str) -> list[Trial]:
    """The trials of ``participant`` in the order they are shown (deterministic; see module doc)."""
    ids = [c.id for c in study.conditions]
    trials: list[Trial] = []
    if study.order == "latin_square":
        if participant not in study.participants:
            raise StudyError([f"{study.path}: participants: {participant!r} is not listed; a Latin square "
                              "takes each participant's row from their position in that list"])  # fmt: skip
        rows = williams_rows(len(ids))
        index = study.participants.index(participant)
        for rep in range(1, study.repetitions + 1):
            row = rows[(index + rep - 1) % len(rows)]
            trials += [Trial(ids[k], rep) for k in row]
        return trials
    for rep in range(1, study.repetitions + 1):
        block = list(ids)
        if study.order == "random":
            seed = (study.seed * 1_000_003 + zlib.crc32(participant.encode())) * 101 + rep
            random.Random(seed).shuffle(block)
        trials += [Trial(cid, rep) for cid in block]
    return trials


def condition_config(base: Config, study: Study, condition: Condition) -> Config:
    """The configuration one condition runs with: the study object alone in the scene, the
    condition's darkening (auto keeps the base config's own), and switching on at the
    condition's threshold or off (:data:`NO_SWITCHING_OMEGA`)."""
    o = study.objects[condition.object]
    material = Material(diffuse=o.diffuse, specular=o.specular, shininess=o.shininess, ambient=o.ambient)
    obj = SceneObject(name=o.label, mesh=o.mesh, position=o.position, rotate_deg=o.rotate_deg, scale=o.scale,
                      material=material)  # fmt: skip
    h = base.highlight
    dark = h.darkening if condition.darkening is None else condition.darkening
    omega = condition.threshold_omega if condition.switching else NO_SWITCHING_OMEGA
    highlight = dataclasses.replace(h, darkening=dark, threshold_omega=omega, mode=condition.mode)
    return dataclasses.replace(base, scene=dataclasses.replace(base.scene, objects=(obj,)), highlight=highlight)


def factors_of(study: Study, condition: Condition) -> dict[str, Any]:
    """What an answer line records about its condition (enough for the report alone)."""
    return {"object": condition.object, "reflectivity": study.objects[condition.object].reflectivity,
            "darkening": condition.darkening, "switching": condition.switching,
            "threshold_omega": condition.threshold_omega, "mode": condition.mode}  # fmt: skip


def between_level(study: Study, participant: str, taken: dict[str, Any]) -> Any:
    """The level of the study's between-subject factor ``participant`` sees: the one they were
    given before (in ``taken``: participant -> level, from the results), else the level with the
    fewest participants so far (ties: the first in the conditions' order); :class:`StudyError`
    when every level has its cap of participants. None for a study without ``between``."""
    if study.between is None:
        return None
    factor, cap = study.between
    if participant in taken:
        return taken[participant]
    levels: list[Any] = []
    for c in study.conditions:
        if c.factor(factor) not in levels:
            levels.append(c.factor(factor))
    counts = {lv: sum(1 for v in taken.values() if v == lv) for lv in levels}
    open_ = [lv for lv in levels if counts[lv] < cap]
    if not open_:
        raise StudyError([f"{study.path}: between: every level of {factor} has its {cap} participants "
                          f"({', '.join(f'{lv}: {counts[lv]}' for lv in levels)}); raise between.cap to add more"])  # fmt: skip
    return min(open_, key=lambda lv: (counts[lv], levels.index(lv)))
