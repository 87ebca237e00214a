"""The report's maths: the paper's tables, correlations, a darkening table.

Table 2 layout per yes/no question: for each object and the other factors, the number of
participants (per repetition) whose *first* "yes", i.e. at the lowest darkening level, falls on
each level, and the mean of those levels in % (the paper's "average of the above result": its
counts give 11.33, 13.33 and 16.67 %); Table 3 layout per scale question: the histogram from the
highest score down, the mean and the count; Pearson correlations between scale questions paired
by participant, condition and repetition; and a darkening table (:mod:`cave.model.darkening`)
from the question ``report.darkening_from`` names.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from cave.study.results import Results
from cave.study.studyfile import MAX_SCALE_POINTS, PAPER_OMEGA

# ------------------------------------------------------------------------------------------
# Report maths
# ------------------------------------------------------------------------------------------


def pearson(xs: Sequence[float], ys: Sequence[float]) -> float:
    """Pearson's r of paired values; nan with fewer than two pairs or no spread in either."""
    n = len(xs)
    if n != len(ys) or n < 2:
        return math.nan
    mx, my = sum(xs) / n, sum(ys) / n
    sxy = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True))
    sxx, syy = sum((x - mx) ** 2 for x in xs), sum((y - my) ** 2 for y in ys)
    return sxy / math.sqrt(sxx * syy) if sxx > 0 and syy > 0 else math.nan


@dataclass(frozen=True)
class Table2Row:
    """One row of the Table 2 layout: a yes/no question for one object (and other factors)."""

    question: str
    object: str
    reflectivity: float
    rest: str  # the other factors ("switch w6.28"), "" where they do not vary
    counts: dict[float, int]  # darkening level -> participants whose first yes is at it
    never: int  # participants (per repetition) who never said yes

    @property
    def mean_level(self) -> float:
        """The count-weighted mean of the levels (the paper's "average"), a fraction; nan if none."""
        total = sum(self.counts.values())
        return sum(k * v for k, v in self.counts.items()) / total if total else math.nan


def table2(answers: Iterable[dict[str, Any]]) -> list[Table2Row]:
    """Table 2 layout of every yes/no question asked at more than one darkening level."""
    groups: dict[tuple, dict[tuple[str, int], list[tuple[float, bool]]]] = {}
    levels: dict[tuple, set[float]] = {}
    for a in answers:
        f = a["factors"]
        if not isinstance(a["answer"], bool) or f.get("darkening") is None:
            continue
        rest = (f.get("switching", True), f.get("threshold_omega", PAPER_OMEGA))
        key = (a["question"], f["object"], float(f["reflectivity"]), rest)
        unit = (a["participant"], a["repetition"])
        groups.setdefault(key, {}).setdefault(unit, []).append((float(f["darkening"]), a["answer"]))
        levels.setdefault(key, set()).add(float(f["darkening"]))
    rests = {k[3] for k in groups}
    rows = []
    for key in sorted(groups, key=lambda k: (k[0], -k[2], k[1], k[3])):
        if len(levels[key]) < 2:
            continue
        counts = {lv: 0 for lv in sorted(levels[key])}
        never = 0
        for said in groups[key].values():
            yes = sorted(lv for lv, ans in said if ans)
            if yes:
                counts[yes[0]] += 1
            else:
                never += 1
        sw, omega = key[3]
        others = "" if len(rests) == 1 else ("switch" if sw else "noswitch") + (f" w{omega:g}" if sw else "")
        rows.append(Table2Row(key[0], key[1], key[2], others, counts, never))
    return rows


@dataclass(frozen=True)
class Table3Row:
    question: str
    lo: int
    hi: int
    counts: dict[int, int]  # score -> answers

    @property
    def n(self) -> int:
        return sum(self.counts.values())

    @property
    def mean(self) -> float:
        return sum(k * v for k, v in self.counts.items()) / self.n if self.n else math.nan


def table3(answers: Iterable[dict[str, Any]], scales: Mapping[str, tuple[int, int]] | None = None) -> list[Table3Row]:
    """Table 3 layout (score histograms) of every question answered with scores."""
    scores: dict[str, list[int]] = {}
    bounds = dict(scales or {})
    for a in answers:
        if not isinstance(a["answer"], bool):
            scores.setdefault(a["question"], []).append(int(a["answer"]))
            sc = a.get("scale")
            if isinstance(sc, list) and len(sc) == 2 and all(isinstance(v, int) for v in sc):
                bounds.setdefault(a["question"], (sc[0], sc[1]))
    rows = []
    for q, vals in scores.items():
        lo, hi = bounds.get(q, (min(min(vals), 1), max(max(vals), 7)))
        lo, hi = min(lo, min(vals)), max(hi, max(vals))
        # every score of the scale a column, the highest first; lines of one question with scales
        # far apart (each bounded by its own line) get the scores given alone, not a column per integer
        dense = hi - lo + 1 <= MAX_SCALE_POINTS
        counts = {s: 0 for s in (range(hi, lo - 1, -1) if dense else sorted(set(vals), reverse=True))}
        for v in vals:
            counts[v] = counts.get(v, 0) + 1
        rows.append(Table3Row(q, lo, hi, counts))
    return rows


def correlations(answers: Iterable[dict[str, Any]]) -> list[tuple[str, str, float, int]]:
    """Pearson's r between every two score questions, paired by participant, condition and
    repetition: (question a, question b, r, pairs)."""
    by: dict[str, dict[tuple[str, str, int], int]] = {}
    for a in answers:
        if not isinstance(a["answer"], bool):
            by.setdefault(a["question"], {})[(a["participant"], a["condition"], a["repetition"])] = int(a["answer"])
    names = list(by)
    out = []
    for i, qa in enumerate(names):
        for qb in names[i + 1:]:
            common = sorted(set(by[qa]) & set(by[qb]))
            xs, ys = [by[qa][k] for k in common], [by[qb][k] for k in common]
            out.append((qa, qb, pearson(xs, ys), len(common)))
    return out


def darkening_points(answers: Iterable[dict[str, Any]], question: str) -> tuple[tuple[float, float], ...]:
    """(reflectivity, mean first-yes level) for ``question``: the study's own Table 2 result.

    Reflectivities shown with several factor settings (switching on and off) are averaged over
    all their participants' first yes."""
    rows = [r for r in table2(answers) if r.question == question]
    acc: dict[float, list[float]] = {}
    for r in rows:
        for lv, n in r.counts.items():
            acc.setdefault(r.reflectivity, []).extend([lv] * n)
    return tuple(sorted((x, sum(v) / len(v)) for x, v in acc.items() if v))


def answers_from_table2(rows: Mapping[str, Mapping[str, Sequence[int]]], levels: Sequence[float],
                        reflectivity: Mapping[str, float]) -> list[dict[str, Any]]:  # fmt: skip
    """Synthetic answer lines that a Table 2 of counts stands for: for each question and object,
    ``counts[k]`` participants answer no below level k and yes from level k up (the paper's
    "at first"). Used to check the report against the paper's own table."""
    out: list[dict[str, Any]] = []
    for question, per_object in rows.items():
        for obj, counts in per_object.items():
            p = 0
            for k, count in enumerate(counts):
                for _ in range(count):
                    p += 1
                    for j, lv in enumerate(levels):
                        out.append({"type": "answer", "participant": f"P{p:02d}", "condition": f"{obj}-d{lv * 100:g}",
                                    "repetition": 1, "question": question, "answer": j >= k,
                                    "factors": {"object": obj, "reflectivity": reflectivity[obj], "darkening": lv,
                                                "switching": True, "threshold_omega": PAPER_OMEGA}})  # fmt: skip
    return out


def format_report(results: Results) -> str:
    """The tables as plain text (what ``cave study report`` prints and writes to report.md)."""
    lines = [f"# Study {results.header.get('study')!r} (design {results.header.get('design')})", ""]
    parts = sorted({a["participant"] for a in results.answers})
    lines.append(f"{len(results.answers)} answer(s) from {len(parts)} participant(s): {', '.join(parts)}")
    for d in results.dropped:
        lines.append(f"note: {d}")
    t2 = table2(results.answers)
    if t2:
        lv = sorted({k for r in t2 for k in r.counts})
        lines += ["", "## Table 2 layout: participants whose first yes is at each darkening level", "",
                  "| question | object | " + " | ".join(f"{v * 100:g} %" for v in lv) + " | never | mean |",
                  "|---|---|" + "---|" * (len(lv) + 2)]  # fmt: skip
        for r in t2:
            who = f"{r.object} ({r.reflectivity:g})" + (f" {r.rest}" if r.rest else "")
            cells = " | ".join(str(r.counts.get(v, "")) for v in lv)
            mean = "n/a" if math.isnan(r.mean_level) else f"{r.mean_level * 100:.2f} %"
            lines.append(f"| {r.question} | {who} | {cells} | {r.never} | {mean} |")
    t3 = table3(results.answers)
    if t3:
        for h in t3:
            lines += ["", f"## Table 3 layout: {h.question} (n {h.n}, mean {h.mean:.3f})", "",
                      "| " + " | ".join(str(s) for s in h.counts) + " |", "|" + "---|" * len(h.counts),
                      "| " + " | ".join(str(v) for v in h.counts.values()) + " |"]  # fmt: skip
    cs = correlations(results.answers)
    if cs:
        lines += ["", "## Correlations (Pearson, paired by participant, condition, repetition)", "",
                  "| a | b | r | pairs |", "|---|---|---|---|"]  # fmt: skip
        lines += [f"| {a} | {b} | {'n/a' if math.isnan(r) else f'{r:.3f}'} | {n} |" for a, b, r, n in cs]
    lines += _distance_lines(results)
    return "\n".join(lines) + "\n"


def _distance_lines(results: Results) -> list[str]:
    """Viewing distance per showing (head sensor to the object, m) and the viewer each showing had."""
    rows = []
    seen = set()
    for a in results.answers:
        key = (a["participant"], a["condition"], a["repetition"])
        d = a.get("distance_m")
        if key in seen or not isinstance(d, dict) or not all(isinstance(d.get(k), int | float) for k in ("mean", "min", "max")):
            continue
        seen.add(key)
        raw = a.get("viewer")
        ipd = raw.get("ipd") if isinstance(raw, dict) else None
        rows.append(f"| {key[0]} | {key[1]} | {key[2]} | {d['mean']:.3f} | {d['min']:.3f} … {d['max']:.3f} | "
                    f"{f'{ipd * 1000:.1f}' if isinstance(ipd, int | float) else '–'} |")  # fmt: skip
    if not rows:
        return []
    return ["", "## Viewing distance per trial (head sensor to the object)", "",
            "| participant | condition | repetition | mean m | range m | IPD mm |", "|---|---|---:|---:|---:|---:|", *rows]
