"""``cave calibrate``: measure ``tracker_to_cave``, ``wand_to_tip``, ``head_to_eyes`` and the outputs' gamma.

Four jobs (the maths is :mod:`cave.geometry.fit` and :mod:`cave.projectors.photometric`; the
procedure is docs/calibration.md)::

    cave calibrate tracker --points POINTS (--log LOG | --live) [--write NEW.yaml]
    cave calibrate pivot   --log LOG [--write NEW.yaml]
    cave calibrate eyes    --log LOG --eyes X,Y,Z [--write NEW.yaml]
    cave calibrate photometric --readings FILE [--write NEW.yaml]   (tools/photometric.py)

``tracker``: a sensor held still at each known CAVE point in turn (at least 4, listed in a
YAML or CSV points file, metres in the CAVE frame). From a recorded log (``cave track
--record``) each point is one *still stretch* of the sensor (within ``--radius`` m for at
least ``--still`` s), in the order of the file; ``--live`` reads the tracker itself and takes
a point when Enter or a button of the sensor is pressed, averaging the next ``--average`` s.
A log recorded through a calibration (``frame: cave``) is taken to have gone through the
``--config``'s current ``tracker_to_cave``, and the fit is composed with it; a raw log
(``frame: tracker``) and the live source give the calibration directly.

``pivot``: the wand turned about its tip held in a fixed dimple; every wand sample of the log
is one pose. ``eyes``: the head sensor worn and held still, and the eye midpoint measured in
the CAVE frame (``--eyes``); the longest still stretch of the head gives its pose.

The result is printed (residual per point and RMS, in mm; outliers flagged; a fit with an
RMS above ``--max-rms`` mm, 20 by default, or with outliers is refused unless
``--keep-outliers``) and, with
``--write NEW.yaml``, written into a copy of the configuration (``dump_config``); the file
read is never changed, and an existing file is never overwritten.
"""

from __future__ import annotations

import argparse
import csv
import math
import select
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO, Any

import numpy as np
import yaml

from cave.config import Calibration as CalibrationConfig
from cave.config import Config, default_config_path, dump_config, load_config, load_config_or_report
from cave.errors import CaveError
from cave.files.yamlfile import MAX_DIGITS
from cave.geometry.fit import (
    OUTLIER_FACTOR,
    FitError,
    compose,
    eyes_offset,
    fit_pivot,
    fit_similarity,
    matrix_from_rotate_deg,
    mean_quaternion,
    rotate_deg_from_matrix,
    still_stretches,
)
from cave.geometry.poses import quat_to_matrix
from cave.geometry.samples import TrackerSample
from cave.wire.tracklog import read_header, read_log
from tools import options
from tracking.calibration import Calibration


class CalibrateError(CaveError, ValueError):
    """A points file, log or option from which no calibration can be taken."""


# ------------------------------------------------------------------------------ points file
@dataclass(frozen=True)
class Point:
    name: str
    at: tuple[float, float, float]  # m, CAVE frame


def _xyz(values: Any, where: str) -> tuple[float, float, float]:
    ok = isinstance(values, list | tuple) and len(values) == 3
    ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
    try:
        xyz = tuple(float(v) for v in values) if ok else ()
    except OverflowError:  # an integer too large for a float
        xyz = ()
    if len(xyz) != 3 or not all(math.isfinite(v) for v in xyz):
        raise CalibrateError(f"{where}: expected 3 finite numbers [x, y, z] in metres, got {str(values)[:60]}")
    return (xyz[0], xyz[1], xyz[2])


def read_points(path: str | Path) -> list[Point]:
    """The known CAVE points of a ``.csv`` (``name,x,y,z`` or ``x,y,z`` rows) or YAML file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CalibrateError(f"{path}: cannot read the points file: {getattr(exc, 'strerror', None) or exc}") from None
    points = _csv_points(path, text) if path.suffix.lower() == ".csv" else _yaml_points(path, text)
    if not points:
        raise CalibrateError(f"{path}: no points")
    return points


def _csv_points(path: Path, text: str) -> list[Point]:
    out: list[Point] = []
    for number, row in enumerate(csv.reader(text.splitlines()), 1):
        cells = [c.strip() for c in row]
        if not cells or not any(cells) or cells[0].startswith("#"):
            continue
        if not out and [c.lower() for c in cells] in (["name", "x", "y", "z"], ["x", "y", "z"]):
            continue  # the header
        where = f"{path}:{number}"
        if len(cells) not in (3, 4):
            raise CalibrateError(f"{where}: expected x,y,z or name,x,y,z, got {len(cells)} fields")
        try:
            xyz = [float(c) for c in cells[-3:]]
        except ValueError:
            raise CalibrateError(f"{where}: x, y, z must be numbers (metres), got {','.join(cells[-3:])[:60]}") from None
        name = cells[0] if len(cells) == 4 else f"point {len(out) + 1}"
        out.append(Point(name, _xyz(xyz, where)))
    return out


def _yaml_points(path: Path, text: str) -> list[Point]:
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        raise CalibrateError(f"{path}{line}: not YAML: {getattr(exc, 'problem', None) or exc}") from None
    except RecursionError:  # lists nested deeper than the interpreter's stack
        raise CalibrateError(f"{path}: not YAML: lists or mappings nested too deeply") from None
    except ValueError:  # an integer of more digits than Python converts
        raise CalibrateError(f"{path}: not YAML: a number of more than {MAX_DIGITS} digits") from None
    if isinstance(data, dict) and set(data) == {"points"}:
        data = data["points"]
    if not isinstance(data, list):
        raise CalibrateError(f"{path}: expected a list of points (or 'points:' with one)")
    out = []
    for i, item in enumerate(data):
        where = f"{path}: points[{i}]"
        if isinstance(item, dict):
            unknown = set(item) - {"name", "at"}
            if unknown or "at" not in item:
                raise CalibrateError(f"{where}: expected {{name: ..., at: [x, y, z]}}, got keys {sorted(map(str, item))}")
            out.append(Point(str(item.get("name", f"point {i + 1}")), _xyz(item["at"], f"{where}.at")))
        else:
            out.append(Point(f"point {i + 1}", _xyz(item, where)))
    return out


# ------------------------------------------------------------------------------ readings
def _sensor_samples(log_path: str, sensor: str) -> tuple[list[TrackerSample], bool]:
    """The sensor's samples of a log and whether the log is calibrated (CAVE frame)."""
    try:
        header = read_header(log_path)
        samples, _ = read_log(log_path)
    except (CaveError, OSError) as exc:
        raise CalibrateError(f"{log_path}: {exc}") from None
    mine = [s for s in samples if s.sensor == sensor]
    if not mine:
        names = sorted({s.sensor for s in samples})
        raise CalibrateError(f"{log_path}: no samples of sensor {sensor!r} (the log has {', '.join(names) or 'none'})")
    return mine, header.get("frame", "cave") == "cave"


def _point_of(s_pos, s_quat, tip, scale: float) -> np.ndarray:
    """The measured point of one averaged pose: the sensor, or the wand tip ``tip`` (m) off it."""
    p = np.asarray(s_pos, dtype=np.float64)
    return p if tip is None else p + quat_to_matrix(s_quat) @ np.asarray(tip, dtype=np.float64) / scale


def log_readings(samples: list[TrackerSample], radius: float, still: float, count: int, tip, scale: float,
                 log_path: str) -> list[np.ndarray]:  # fmt: skip
    """One reading per still stretch (its middle 80 %, averaged); exactly ``count`` of them."""
    t = np.array([s.t for s in samples])
    p = np.array([s.pos for s in samples])
    found = still_stretches(t, p, radius, still)
    if len(found) != count:
        when = ", ".join(f"{t[a]:.1f}-{t[b - 1]:.1f} s" for a, b in found[:12])
        raise CalibrateError(f"{log_path}: {len(found)} still stretches of at least {still:g} s within {radius:g} m "
                             f"({when or 'none'}), but {count} points: one stretch per point, in order")  # fmt: skip
    out = []
    for a, b in found:
        cut = (b - a) // 10
        part = samples[a + cut : b - cut]
        pos = np.mean([s.pos for s in part], axis=0)
        out.append(_point_of(pos, mean_quaternion([s.quat for s in part]), tip, scale))
    return out


def live_readings(source: Any, points: list[Point], sensor: str, average: float, radius: float, tip, scale: float,
                  stream_out: IO[str], stdin: IO[str] | None) -> list[np.ndarray]:  # fmt: skip
    """Read the live source: per point, wait for Enter (``stdin``) or a button press of the
    sensor, then average the next ``average`` s of its samples (sample time) if it held still."""
    out: list[np.ndarray] = []

    def events():  # the sensor's samples, and None for each Enter
        nonlocal stdin
        while True:
            if stdin is not None and select.select([stdin], [], [], 0)[0]:
                if stdin.readline():
                    yield None
                else:
                    stdin = None  # end of input: only buttons from now on
            batch = source.read(0.05)
            if not batch and source.finished:
                raise CalibrateError(f"the tracking source ended after {len(out)} of {len(points)} points")
            yield from (s for s in batch if s.sensor == sensor)

    stream, buttons = events(), 0
    while len(out) < len(points):
        point = points[len(out)]
        x, y, z = point.at
        print(f"point {len(out) + 1}/{len(points)} {point.name!r} at ({x:.3f}, {y:.3f}, {z:.3f}) m: "
              "hold the sensor there and press Enter or a button", file=stream_out, flush=True)  # fmt: skip
        for s in stream:
            if s is None:
                break
            pressed, buttons = s.buttons & ~buttons, s.buttons
            if pressed:
                break
        taken: list[TrackerSample] = []
        for s in stream:
            if s is not None:
                buttons = s.buttons
                taken.append(s)
                if s.t - taken[0].t >= average:
                    break
        pos = np.array([s.pos for s in taken])
        moved = float(np.linalg.norm(pos - pos.mean(axis=0), axis=1).max())
        if moved > radius:
            print(f"  the sensor moved {moved * 1000:.1f} mm while measuring (limit {radius * 1000:g} mm): "
                  "hold it still and press again", file=stream_out, flush=True)  # fmt: skip
            continue
        out.append(_point_of(pos.mean(axis=0), mean_quaternion([s.quat for s in taken]), tip, scale))
        print(f"  taken: {len(taken)} samples, spread {moved * 1000:.1f} mm", file=stream_out, flush=True)
    return out


def _stdin() -> IO[str] | None:
    """Standard input if it can be waited on (a terminal or a pipe), else None."""
    try:
        sys.stdin.fileno()
    except (AttributeError, OSError, ValueError):
        return None
    return sys.stdin


# ------------------------------------------------------------------------------ writing
def write_copy(config: Config, path: str, changed: Config) -> None:
    """``changed`` as a new file ``path`` (never the config read, never an existing file)."""
    target = Path(path)
    if target.exists():
        raise CalibrateError(f"{path} exists; --write makes a new file and never overwrites one")
    if config.path and Path(config.path).resolve() == target.resolve():
        raise CalibrateError(f"{path} is the configuration read; --write makes a copy")
    try:
        target.write_text(dump_config(changed), encoding="utf-8")
    except OSError as exc:
        raise CalibrateError(f"cannot write {path}: {exc.strerror or exc}") from None
    again = load_config(target)  # what was written must read back to the same calibration
    if again.tracking != changed.tracking or again.viewer != changed.viewer or again.walls != changed.walls:
        raise CalibrateError(f"{path}: the written file does not read back to the same calibration")


def _vec(v, digits: int = 3) -> str:
    return "(" + ", ".join(f"{float(x):+.{digits}f}" for x in v) + ")"


def _plain(v, digits: int = 6) -> tuple[float, float, float]:
    a, b, c = (round(float(x), digits) + 0.0 for x in v)
    return (a, b, c)


# ------------------------------------------------------------------------------ jobs
def run_tracker(a: argparse.Namespace, config: Config, out: IO[str]) -> Config | None:
    points = read_points(a.points)
    if a.drop:
        bad = [n for n in a.drop if not 1 <= n <= len(points)]
        if bad:
            raise CalibrateError(f"--drop {bad[0]}: the points file has points 1 to {len(points)}")
    old = config.tracking.tracker_to_cave
    scale0 = old.scale
    tip = config.tracking.wand_to_tip if a.tip else None
    if a.live:
        from tracking.sources import open_source

        raw = replace(config, tracking=replace(config.tracking, tracker_to_cave=CalibrationConfig(scale=1.0)))
        try:
            source = open_source(raw, a.source, a.port, a.replay, a.speed)
        except (CaveError, OSError) as exc:
            raise CalibrateError(f"cannot open the tracking source: {exc}") from None
        try:
            readings = live_readings(source, points, a.sensor, a.average, a.radius, tip, scale0, sys.stderr, _stdin())
        finally:
            source.close()
        through = False
    else:
        samples, through = _sensor_samples(a.log, a.sensor)
        readings = log_readings(samples, a.radius, a.still, len(points), tip, 1.0 if through else scale0, a.log)
    keep = [i for i in range(len(points)) if i + 1 not in set(a.drop or ())]
    src = np.array([readings[i] for i in keep])
    dst = np.array([points[i].at for i in keep])
    fit = fit_similarity(src, dst, fit_scale=a.fit_scale, scale=1.0 if through else scale0, outlier_m=a.outlier_m)
    if through:  # the readings went through the current calibration: the new one includes it
        rotation, translate, scale = compose(fit, matrix_from_rotate_deg(old.rotate_deg), old.translate, old.scale)
    else:
        rotation, translate, scale = fit.rotation, fit.translate, fit.scale
    what = "the wand tip" if a.tip else f"sensor {a.sensor!r}"
    source_name = "live" if a.live else a.log
    print(f"tracker_to_cave from {len(keep)} points ({what}, {source_name}):", file=out)
    head = f"  {'#':>2}  {'name':<16} {'CAVE point (m)':>26}  {'fitted (m)':>26}  {'residual':>9}  {'left out':>9}"
    print(head, file=out)
    mapped = fit.apply(src)
    for row, i in enumerate(keep):
        flag = "  <- outlier" if row in fit.outliers else ""
        print(f"  {i + 1:>2}  {points[i].name[:16]:<16} {_vec(points[i].at):>26}  {_vec(mapped[row]):>26}  "
              f"{fit.residuals[row] * 1000:>6.1f} mm  {fit.left_out[row] * 1000:>6.1f} mm{flag}", file=out)  # fmt: skip
    median = float(np.median(fit.residuals))
    print(f"  RMS {fit.rms * 1000:.1f} mm, median {median * 1000:.1f} mm, largest {fit.residuals.max() * 1000:.1f} mm",
          file=out)  # fmt: skip
    deg = rotate_deg_from_matrix(rotation)
    result = CalibrationConfig(_plain(translate), _plain(deg, 4), round(float(scale), 9))
    print(f"tracking.tracker_to_cave: translate {list(result.translate)}, rotate_deg {list(result.rotate_deg)}, "
          f"scale {result.scale:g}", file=out)  # fmt: skip
    if fit.outliers:
        names = ", ".join(f"{keep[k] + 1} ({points[keep[k]].name})" for k in fit.outliers)
        limit = (f"residual above {a.outlier_m * 1000:g} mm" if a.outlier_m is not None
                 else f"left-out residual above {OUTLIER_FACTOR:g} x the RMS of the others' fit")  # fmt: skip
        print(f"warning: outliers ({limit}): point {names}; measure them again, or leave them "
              "out with --drop, or accept them with --keep-outliers", file=sys.stderr)  # fmt: skip
        if not a.keep_outliers:
            return None
    if fit.rms * 1000 > a.max_rms and not a.keep_outliers:
        print(f"error: RMS residual {fit.rms * 1000:.1f} mm is above --max-rms {a.max_rms:g} mm: the points or "
              "the readings are wrong (check the points file); not written (--keep-outliers accepts it)",
              file=sys.stderr)  # fmt: skip
        return None
    return replace(config, tracking=replace(config.tracking, tracker_to_cave=result))


def _cave_samples(a: argparse.Namespace, config: Config) -> list[TrackerSample]:
    samples, through = _sensor_samples(a.log, a.sensor)
    if not through:
        calibration = Calibration.from_config(config.tracking)
        samples = [calibration.to_cave(s) for s in samples]
    return samples


def run_pivot(a: argparse.Namespace, config: Config, out: IO[str]) -> Config:
    samples = _cave_samples(a, config)
    fit = fit_pivot(quat_to_matrix(np.array([s.quat for s in samples])), np.array([s.pos for s in samples]))
    r = fit.residuals * 1000
    print(f"wand_to_tip from {len(samples)} poses of sensor {a.sensor!r} turned by up to {fit.spread_deg:.0f} deg:",
          file=out)  # fmt: skip
    print(f"  tip {_vec(fit.tip, 4)} m in the sensor's frame, pivot {_vec(fit.pivot)} m (CAVE frame)", file=out)
    print(f"  residual RMS {fit.rms * 1000:.1f} mm, 95th percentile {np.percentile(r, 95):.1f} mm, "
          f"largest {r.max():.1f} mm", file=out)  # fmt: skip
    if a.outlier_m is not None and fit.residuals.max() > a.outlier_m:
        raise CalibrateError(f"pivot residual {r.max():.1f} mm exceeds --outlier-m: did the tip slip?")
    print(f"tracking.wand_to_tip: {list(_plain(fit.tip))}", file=out)
    return replace(config, tracking=replace(config.tracking, wand_to_tip=_plain(fit.tip)))


def run_eyes(a: argparse.Namespace, config: Config, out: IO[str]) -> Config:
    samples = _cave_samples(a, config)
    t = np.array([s.t for s in samples])
    found = still_stretches(t, np.array([s.pos for s in samples]), a.radius, a.still)
    if not found:
        raise CalibrateError(f"{a.log}: sensor {a.sensor!r} never holds still for {a.still:g} s within {a.radius:g} m")
    start, stop = max(found, key=lambda ab: t[ab[1] - 1] - t[ab[0]])
    part = samples[start:stop]
    pos = np.mean([s.pos for s in part], axis=0)
    quat = mean_quaternion([s.quat for s in part])
    offset = eyes_offset(pos, quat_to_matrix(quat), a.eyes)
    print(f"head_to_eyes from {len(part)} still samples of sensor {a.sensor!r} ({t[start]:.1f}-{t[stop - 1]:.1f} s):",
          file=out)  # fmt: skip
    print(f"  head sensor at {_vec(pos)} m, eye midpoint at {_vec(a.eyes)} m", file=out)
    print(f"viewer.head_to_eyes: {list(_plain(offset))}", file=out)
    return replace(config, viewer=replace(config.viewer, head_to_eyes=_plain(offset)))


# ------------------------------------------------------------------------------ command line
def _xyz_option(text: str) -> tuple[float, float, float]:
    try:
        a, b, c = (float(v) for v in text.replace(" ", "").split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z in metres, got {text!r}") from None
    if not all(math.isfinite(v) for v in (a, b, c)):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return (a, b, c)


def _common(p: argparse.ArgumentParser, sensor: str) -> None:
    p.add_argument("--config", default=str(default_config_path()), help="walls.yaml to start from (never changed)")
    p.add_argument("--write", type=options.output_file, metavar="NEW.yaml",
                   help="write the configuration with the result into this new file")  # fmt: skip
    p.add_argument("--sensor", default=sensor, help="the sensor's role in the log / source")
    p.add_argument("--radius", type=options.positive_float, default=0.005,
                   help="m: a sensor within this of its mean counts as still")  # fmt: skip
    p.add_argument("--still", type=options.positive_float, default=1.0, help="s: shortest still stretch")
    p.add_argument("--outlier-m", type=options.positive_float,
                   help="m: flag residuals above this (default: a point whose residual, fitted without it, "
                   "is above 6 x the others' RMS and 3 mm)")  # fmt: skip


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = options.parser("cave calibrate", "Measure tracker_to_cave, wand_to_tip, head_to_eyes and the outputs' gamma "
                       "(docs/calibration.md).")  # fmt: skip
    sub = p.add_subparsers(dest="job", required=True, metavar="JOB")
    t = sub.add_parser("tracker", help="tracker_to_cave from a sensor held at known CAVE points",
                       formatter_class=options.DefaultsFormatter)  # fmt: skip
    t.add_argument("--points", required=True, type=options.input_file, help="YAML or CSV file of the CAVE points (m)")
    how = t.add_mutually_exclusive_group(required=True)
    how.add_argument("--log", type=options.input_file, help="recorded log (cave track --record), one still stretch per point")
    how.add_argument("--live", action="store_true", help="read the tracker; Enter or a button takes each point")
    t.add_argument("--fit-scale", action="store_true", help="fit the scale too (else the config's scale is kept)")
    t.add_argument("--tip", action="store_true", help="the points are touched with the wand tip (tracking.wand_to_tip)")
    t.add_argument("--drop", type=options.positive_int, action="append", metavar="N",
                   help="leave point N (1-based) out of the fit; repeatable")  # fmt: skip
    t.add_argument("--keep-outliers", action="store_true",
                   help="write the result even with outliers flagged or the RMS above --max-rms")  # fmt: skip
    t.add_argument("--max-rms", type=options.positive_float, default=20.0, metavar="MM",
                   help="mm: refuse a fit whose RMS residual is above this")  # fmt: skip
    t.add_argument("--average", type=options.positive_float, default=1.0, help="--live: s of samples per point")
    t.add_argument("--source", help="--live: tracker kind (default: tracking.source of the config)")
    t.add_argument("--port", help="--live: the device's port or address (default: the config's)")
    t.add_argument("--replay", type=options.input_file, help="--live with --source replay: the log to replay")
    t.add_argument("--speed", type=options.nonnegative_float, default=1.0, help="--live replay speed (0 = fast)")
    _common(t, "wand")
    v = sub.add_parser("pivot", help="wand_to_tip from the wand turned about its fixed tip",
                       formatter_class=options.DefaultsFormatter)  # fmt: skip
    v.add_argument("--log", required=True, type=options.input_file, help="log of the wand pivoting about its tip")
    _common(v, "wand")
    e = sub.add_parser("eyes", help="head_to_eyes from the worn head sensor and the measured eye midpoint",
                       formatter_class=options.DefaultsFormatter)  # fmt: skip
    e.add_argument("--log", required=True, type=options.input_file, help="log with the head held still")
    e.add_argument("--eyes", required=True, type=_xyz_option, metavar="X,Y,Z", help="eye midpoint, m, CAVE frame")
    _common(e, "head")
    from tools.photometric import add_parser

    add_parser(sub)
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    a = parse_args(list(sys.argv[1:] if argv is None else argv))
    config = load_config_or_report(a.config)
    if config is None:
        return 2
    from tools.photometric import run_photometric

    job = {"tracker": run_tracker, "pivot": run_pivot, "eyes": run_eyes, "photometric": run_photometric}[a.job]
    try:
        result = job(a, config, sys.stdout)
        if result is None:
            return 1
        if a.write:
            write_copy(config, a.write, result)
            print(f"wrote {a.write} (a copy of {config.path} with the new calibration)")
        else:
            print("(not written: give --write NEW.yaml to write a copy of the configuration with it)")
    except (CalibrateError, FitError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
