"""``cave study`` for a study with a ``procedure:`` (cave.study.procedures): adaptive runs and fits.

``cave study run STUDY.yaml --participant P`` runs each condition as a track of the procedure
(staircase or QUEST+), interleaved round robin; each trial shows the condition at the track's
next level (2AFC: two intervals, the level and the reference, in a seeded order) and asks the
procedure's question. ``--answer-with observer --observer threshold=0.12,slope=3,lapse=0.02,seed=7``
answers from a known psychometric function (:class:`cave.study.psychometric.Observer`); with
``--show none`` nothing is shown (no walls start), so many simulated participants run in
seconds, and the same seeds give the same results file byte for byte (an observer's answers
carry no clock times). A resumed session continues every track where its answers stop.

``cave study report RESULTS… --out DIR`` fits a psychometric function per participant ×
condition (maximum likelihood; 95 % parametric bootstrap interval) and writes
``DIR/report.json`` (one entry per participant × condition: participant, condition, object,
reflectivity, threshold, ci95, slope, trials), ``DIR/fits/<participant>_<condition>.png`` and
a Table 2 built from the thresholds (mean per reflectivity: ``DIR/darkening.yaml``).
"""

from __future__ import annotations

import argparse
import json
import math
import random
import statistics
import time
import zlib
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from cave.files.numbers import finite
from cave.model.darkening import darkening_table_text
from cave.study import Question, Results, ResultsWriter, Study, StudyError, Trial, design, factors_of
from cave.study.procedures import Procedure, TrackState, next_track, state
from cave.study.psychometric import Observer, bootstrap, fit, psi

#: bootstrap resamples per fit
BOOTSTRAP = 200


class ObserverAnswers:
    """Answers from a simulated observer; :attr:`current` (level, target interval) is set before each question."""

    def __init__(self, observer: Observer, procedure: Procedure, participant: str):
        self.observer, self.procedure, self.participant = observer, procedure, participant
        self.current: tuple[float, int | None] = (0.0, None)

    def begin(self, config_path: Path, replay_log: str, logs: Path) -> None:
        """Nothing to open."""

    def end(self) -> None:
        """Nothing to close."""

    def ask(self, trial: Trial, question: Question) -> bool | int:
        level, target = self.current
        key = f"{self.participant}/{trial.condition}/{trial.repetition}"
        if self.procedure.task == "adjust":  # steps toward where it sees the match, with a seeded jitter
            import zlib

            o, step = self.observer, self.procedure.steps[0]
            jitter = np.random.default_rng([o.seed, zlib.crc32(key.encode())]).normal(0.0, 0.5 * o.threshold / o.slope)
            steps = round((o.threshold + jitter - level) / step)
            return int(min(max(steps, question.scale.lo), question.scale.hi))
        yes = self.observer.answer(level, self.procedure.guess, key)
        if target is None:
            return yes
        return target if yes else 3 - target


def _correct(p: Procedure, rec: dict[str, Any]) -> Any:
    """What a track's history holds of an answer: yes / correct, or an adjustment's steps."""
    if p.task == "adjust":
        return int(rec["answer"])
    return bool(rec["answer"]) if p.task == "yes_no" else rec["answer"] == rec["procedure"]["target"]


def track_seed(participant: str, track: str) -> int:
    """The seed of a track's random starts (an adjustment's)."""
    return zlib.crc32(f"{participant}/{track}".encode())


def histories(p: Procedure, results: Results, participant: str) -> tuple[dict[str, list[tuple[float, Any]]], str | None]:
    """Per track (condition id): its (level, correct) answers in trial order; and the last track answered."""
    hist: dict[str, list[tuple[int, float, Any]]] = {}
    last = None
    for rec in results.answers:
        if rec["participant"] != participant or rec["question"] != p.question or "procedure" not in rec:
            continue
        hist.setdefault(rec["condition"], []).append((rec["repetition"], rec["procedure"]["level"], _correct(p, rec)))
        last = rec["condition"]
    return {t: [(lv, ok) for _, lv, ok in sorted(h)] for t, h in hist.items()}, last


def target_interval(study: Study, participant: str, track: str, trial: int) -> int:
    """2AFC: the interval (1 or 2) that shows the level, seeded by study, participant, track and trial."""
    seed = (study.seed * 1_000_003 + zlib.crc32(f"{participant}/{track}".encode())) * 1009 + trial
    return random.Random(seed).choice((1, 2))


def run_adaptive(study: Study, a: argparse.Namespace, answers: Any, writer: ResultsWriter, show,
                 viewer: dict[str, Any] | None = None, keep=lambda cid: True) -> int:  # fmt: skip
    """The participant's tracks to the end of the procedure; ``show(condition, folder)`` runs one
    showing on the walls and returns its record (None: ``--show none``); ``viewer`` goes into
    every line; ``keep(condition id)`` says which conditions are the participant's (between
    subjects). Returns the exit status."""
    p = study.procedure
    question = next(q for q in study.questions if q.id == p.question)
    order: list[str] = []
    for t in design(study, a.participant):
        if t.condition not in order and keep(t.condition):
            order.append(t.condition)
    hist, last = histories(p, writer.results, a.participant)
    states: dict[str, TrackState] = {t: state(p, hist.setdefault(t, []), track_seed(a.participant, t)) for t in order}
    observer = isinstance(answers, ObserverAnswers)
    print(f"cave study: {study.name}, participant {a.participant}: {p.kind} on {p.factor}, {len(order)} track(s), "
          f"{sum(s.trials for s in states.values())} trial(s) answered")  # fmt: skip
    while (track := next_track(order, states, last)) is not None:
        st = states[track]
        k = st.trials + 1
        condition = study.condition(track)
        target = target_interval(study, a.participant, track, k) if p.task == "2afc" else None
        levels = [st.level] if target is None else ([st.level, p.reference] if target == 1 else [p.reference, st.level])
        trial = Trial(track, k)
        proc: dict[str, Any] = {"kind": p.kind, "task": p.task, "level": st.level}
        if target is not None:
            proc["target"] = target
        common = {"participant": a.participant, "condition": track, "repetition": k,
                  "factors": factors_of(study, replace(condition, darkening=st.level)), "procedure": proc,
                  "viewer": viewer}  # fmt: skip
        folder = Path(a.out) / a.participant / f"{track}_t{k}"
        for i, level in enumerate(levels, 1):
            shown = show(replace(condition, darkening=level), folder / f"interval{i}" if target else folder)
            if shown is not None:  # the factors of what this interval showed (2AFC: the level or the reference)
                writer.showing({**common, "factors": factors_of(study, replace(condition, darkening=level)),
                                "interval": i, **shown})  # fmt: skip
        if not observer:
            print(f"[{track} trial {k}] level {st.level:g}", flush=True)
        if observer:
            answers.current = (st.level, target)
        answers.begin(folder / "run_config.yaml", "", folder / "logs")
        try:
            asked = time.time()
            value = answers.ask(trial, question)
        finally:
            answers.end()
        if value is None:  # the wand's timeout: the trial is shown again next time
            print(f"cave study: no answer within {study.answer_timeout_s:g} s; run the same command to go on")
            return 1
        scale = None if question.scale.kind == "yes_no" else [question.scale.lo, question.scale.hi]
        times = {"asked": None, "answered": None} if observer else {"asked": round(asked, 3), "answered": round(time.time(), 3)}
        rec = {**common, "question": question.id, "answer": value, "scale": scale, **times}
        writer.answer(rec)
        hist[track].append((st.level, _correct(p, {**rec, "type": "answer"})))
        states[track] = state(p, hist[track], track_seed(a.participant, track))
        last = track
        if states[track].done:
            print(f"  track {track}: done after {states[track].trials} trials", flush=True)
    print(f"cave study: participant {a.participant} done ({len(writer.results.answers)} answers in {writer.path})")
    return 0


# ------------------------------------------------------------------------------------------
# Report: thresholds
# ------------------------------------------------------------------------------------------


def _procedure_of(header: dict[str, Any], where: str) -> Procedure:
    """The procedure a results header records, checked (:meth:`Procedure.from_header`)."""
    p = Procedure.from_header(header.get("procedure"))
    if p is None:
        raise StudyError([f"{where}: the header's procedure is not one cave study writes: "
                          f"{json.dumps(header.get('procedure'))[:200]}"])  # fmt: skip
    return p


def threshold_rows(results: Results, where: str) -> tuple[Procedure, list[dict[str, Any]]]:
    """One fit per participant × condition of the procedure's question (sorted by both)."""
    p = _procedure_of(results.header, where)
    trials: dict[tuple[str, str], list[tuple[float, bool]]] = {}
    meta: dict[tuple[str, str], dict[str, Any]] = {}
    for rec in results.answers:
        if rec["question"] != p.question:
            continue
        proc = rec.get("procedure")
        proc = proc if isinstance(proc, dict) else {}
        level = finite(proc.get("level"))
        if level is None or not 0 <= level <= 1 or (p.task == "2afc" and proc.get("target") not in (1, 2)):
            raise StudyError([f"{where}: {rec['participant']} {rec['condition']}#{rec['repetition']}: procedure: "
                              f"expected a level in [0, 1]{' and a target 1 or 2' if p.task == '2afc' else ''}, "
                              f"got {json.dumps(proc)[:120]}"])  # fmt: skip
        key = (rec["participant"], rec["condition"])
        trials.setdefault(key, []).append((level, _correct(p, rec)))
        meta[key] = rec["factors"]
    rows = []
    for key in sorted(trials):
        if p.task == "adjust":
            row = _adjustment_row(key, trials[key], meta[key])
            if row is not None:
                rows.append(row)
            continue
        levels, yes = zip(*trials[key], strict=True)
        best = fit(levels, yes, *p.range, p.guess, p.lapse, p.function)
        seed = zlib.crc32("/".join(key).encode())
        lo, hi = bootstrap(levels, best, *p.range, p.guess, p.lapse, p.function, BOOTSTRAP, seed)
        rows.append({"participant": key[0], "condition": key[1], "object": meta[key].get("object"),
                     "reflectivity": meta[key].get("reflectivity"), "threshold": round(best.threshold, 6),
                     "ci95": [round(lo, 6), round(hi, 6)], "slope": round(best.slope, 4), "trials": len(levels),
                     "levels": [round(v, 6) for v in levels], "answers": list(yes)})  # fmt: skip
    return p, rows


def _adjustment_row(key: tuple[str, str], trials: list[tuple[float, Any]], factors: dict[str, Any]) -> dict[str, Any] | None:
    """An adjustment track's matches (the levels answered 0): their mean and a 95 % bootstrap
    interval of the mean (2000 resamples, seeded by the track); None without a match."""
    matches = [lv for lv, steps in trials if int(steps) == 0]
    if not matches:
        return None
    m = np.asarray(matches)
    rng = np.random.default_rng(zlib.crc32("/".join(key).encode()))
    means = m[rng.integers(0, len(m), (2000, len(m)))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return {"participant": key[0], "condition": key[1], "object": factors.get("object"),
            "reflectivity": factors.get("reflectivity"), "threshold": round(float(m.mean()), 6),
            "ci95": [round(float(lo), 6), round(float(hi), 6)], "slope": None, "trials": len(trials),
            "levels": [round(v, 6) for v, _ in trials], "answers": [int(st) for _, st in trials], "matches": matches}  # fmt: skip


def threshold_points(rows: list[dict[str, Any]]) -> tuple[tuple[float, float], ...]:
    """(reflectivity, mean threshold over participants and conditions): Table 2 from thresholds."""
    acc: dict[float, list[float]] = {}
    for r in rows:
        if isinstance(r.get("reflectivity"), int | float):
            acc.setdefault(float(r["reflectivity"]), []).append(r["threshold"])
    return tuple(sorted((x, round(statistics.fmean(v), 6)) for x, v in acc.items()))


def threshold_text(p: Procedure, rows: list[dict[str, Any]]) -> str:
    """The report's text: one line per fit, then Table 2 from the thresholds."""
    lines = [f"# {p.kind} on {p.factor}, question {p.question!r} ({p.task}; {p.function}, lapse {p.lapse:g})", "",
             "| participant | condition | threshold | 95 % interval | slope | trials |", "|---|---|---:|---:|---:|---:|"]
    lines += [f"| {r['participant']} | {r['condition']} | {r['threshold']:.4f} | {r['ci95'][0]:.4f} … {r['ci95'][1]:.4f} "
              f"| {'–' if r['slope'] is None else format(r['slope'], '.2f')} | {r['trials']} |" for r in rows]  # fmt: skip
    points = threshold_points(rows)
    if points:
        lines += ["", "## Table 2 from thresholds (mean threshold per reflectivity)", "",
                  "| reflectivity | darkening threshold |", "|---:|---:|"]  # fmt: skip
        lines += [f"| {x:g} | {y * 100:.2f} % |" for x, y in points]
    return "\n".join(lines) + "\n"


def plot_fit(p: Procedure, row: dict[str, Any], path: Path) -> None:
    """The answers (proportion per level, size by count), the fitted curve and the threshold's interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    if row["slope"] is None:  # an adjustment: the level cycle by cycle, the matches and their mean
        fig, ax = plt.subplots(figsize=(5, 3.4), dpi=100)
        ax.plot(range(1, len(row["levels"]) + 1), row["levels"], marker=".", color="C0")
        hits = [k + 1 for k, st in enumerate(row["answers"]) if st == 0]
        ax.scatter(hits, [row["levels"][k - 1] for k in hits], color="C1", zorder=3, label="match")
        ax.axhspan(*row["ci95"], color="C1", alpha=0.15, label="95 % interval of the mean")
        ax.set(xlabel="cycle", ylabel=p.factor, title=f"{row['participant']} {row['condition']}: {row['threshold']:.3f}")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(path)
        plt.close(fig)
        return
    counts: dict[float, list[bool]] = {}
    for lv, ok in zip(row["levels"], row["answers"], strict=True):
        counts.setdefault(lv, []).append(ok)
    xs = np.linspace(*p.range, 200)
    fig, ax = plt.subplots(figsize=(5, 3.4), dpi=100)
    ax.plot(xs, psi(xs, row["threshold"], row["slope"], p.guess, p.lapse, p.function), color="C0")
    ax.scatter(list(counts), [sum(v) / len(v) for v in counts.values()], s=[12 * len(v) for v in counts.values()],
               color="C1", alpha=0.7, label="answers (size: trials)")  # fmt: skip
    ax.axvspan(*row["ci95"], color="C0", alpha=0.15, label="95 % interval")
    ax.axvline(row["threshold"], color="C0", lw=0.8)
    ax.set(xlabel=p.factor, ylabel="P(yes)" if p.task == "yes_no" else "P(correct)", ylim=(-0.02, 1.02),
           title=f"{row['participant']} {row['condition']}: threshold {row['threshold']:.3f}")  # fmt: skip
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_threshold_report(p: Procedure, rows: list[dict[str, Any]], out: Path, source: str) -> list[Path]:
    """``report.json``, ``report.md``, a PNG per fit and ``darkening.yaml`` in ``out``; the files written."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "fits").mkdir(exist_ok=True)
    keep = ("participant", "condition", "object", "reflectivity", "threshold", "ci95", "slope", "trials")
    entries = [{k: r[k] for k in keep} for r in rows]
    written = [out / "report.json", out / "report.md"]
    written[0].write_text(json.dumps(entries, indent=1) + "\n", encoding="utf-8")
    written[1].write_text(threshold_text(p, rows), encoding="utf-8")
    for r in rows:
        png = out / "fits" / f"{r['participant']}_{r['condition']}.png"
        plot_fit(p, r, png)
        written.append(png)
    points = threshold_points(rows)
    if points and all(0 <= y <= 1 and math.isfinite(y) for _, y in points):
        written.append(out / "darkening.yaml")
        written[-1].write_text(darkening_table_text(points, source=source), encoding="utf-8")
    return written
