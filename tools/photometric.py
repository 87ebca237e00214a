"""``cave calibrate photometric``: each output's gamma, peak white and black from photometer readings.

Show ``cave pattern --kind ramps`` on the walls, read the luminance (cd/m²) of each of the 16
grey steps of every output with a photometer, and write them into a readings file (YAML)::

    levels: ramp                 # the ramp's 16 steps (k * 17 / 255); or a list of signals 0..1
    outputs:
      front/left_projector: [0.41, 0.62, 1.9, ...]   # WALL/OUTPUT: one reading per level
      left: [0.38, 0.58, ...]                          # WALL: its only output (or the whole wall)

``cave calibrate photometric --readings FILE [--write NEW.yaml]`` fits each output's transfer
curve (:func:`cave.projectors.photometric.fit_transfer`), prints gamma, peak, black, contrast
and the fit's residual per output, and with ``--write`` writes a copy of the configuration
with every measured output's ``gamma`` and ``luminance`` (peak white, black; cd/m²) set (a wall
without ``outputs`` gets its one output, ``main``, written out), so blending and the colour maths
work in the display's own light, and study results record the display (``display`` in their header).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import IO, Any

from cave.config import Config, Output, default_config_path
from cave.files.yamlfile import YamlFileError, read_yaml
from cave.projectors import WHOLE_WALL, WarpError
from cave.projectors.photometric import RAMP_LEVELS, Transfer, fit_transfer
from tools import options


class PhotometricError(ValueError):
    """A readings file that cannot be used (one line naming file and key)."""


def read_readings(path: str, config: Config) -> tuple[tuple[float, ...], dict[tuple[str, str], list[float]]]:
    """(levels, {(wall, output): readings}) of a readings file, checked against the configuration."""
    try:
        data = read_yaml(path, "the photometer readings")
    except YamlFileError as exc:
        raise PhotometricError(str(exc)) from None
    if not isinstance(data, dict) or not isinstance(data.get("outputs"), dict) or not data["outputs"]:
        raise PhotometricError(f"{path}: expected a mapping with outputs: {{WALL/OUTPUT: [cd/m², ...]}}")
    raw_levels = data.get("levels", "ramp")
    if raw_levels == "ramp":
        levels = RAMP_LEVELS
    elif isinstance(raw_levels, list) and all(isinstance(v, int | float) and not isinstance(v, bool) for v in raw_levels):
        levels = tuple(float(v) for v in raw_levels)
    else:
        raise PhotometricError(f"{path}: levels: expected ramp or a list of signals 0..1, got {raw_levels!r:.60}")
    out: dict[tuple[str, str], list[float]] = {}
    for key, values in data["outputs"].items():
        wall_name, _, output = str(key).partition("/")
        wall = next((w for w in config.walls if w.name == wall_name), None)
        if wall is None:
            raise PhotometricError(f"{path}: outputs.{key}: no wall {wall_name!r} in {config.path}")
        names = [o.name for o in wall.outputs] or [WHOLE_WALL]
        if not output and len(names) != 1:
            raise PhotometricError(f"{path}: outputs.{key}: wall {wall_name!r} has outputs {', '.join(names)}: "
                                   f"name one as {wall_name}/OUTPUT")  # fmt: skip
        output = output or names[0]
        if output not in names:
            raise PhotometricError(f"{path}: outputs.{key}: wall {wall_name!r} has no output {output!r} ({', '.join(names)})")
        if not isinstance(values, list) or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
            raise PhotometricError(f"{path}: outputs.{key}: expected a list of readings (cd/m²), got {values!r:.60}")
        if len(values) != len(levels):
            raise PhotometricError(f"{path}: outputs.{key}: {len(values)} readings for {len(levels)} levels")
        out[(wall_name, output)] = [float(v) for v in values]
    return levels, out


def fit_all(path: str, config: Config) -> dict[tuple[str, str], Transfer]:
    """Every output's transfer curve (:class:`PhotometricError` for a reading set that makes none)."""
    levels, readings = read_readings(path, config)
    fits = {}
    for (wall, output), values in readings.items():
        try:
            fits[(wall, output)] = fit_transfer(levels, values, f"{path}: outputs.{wall}/{output}")
        except WarpError as exc:
            raise PhotometricError(str(exc)) from None
    return fits


def with_gammas(config: Config, fits: dict[tuple[str, str], Transfer]) -> Config:
    """``config`` with every measured output's gamma (a wall without outputs gets its ``main``)."""
    walls = []
    for w in config.walls:
        outputs = list(w.outputs) or ([Output(WHOLE_WALL)] if (w.name, WHOLE_WALL) in fits else [])
        outputs = [replace(o, gamma=round(fits[(w.name, o.name)].gamma, 4),
                           luminance=(round(fits[(w.name, o.name)].peak, 3), round(fits[(w.name, o.name)].black, 4)))
                   if (w.name, o.name) in fits else o for o in outputs]  # fmt: skip
        walls.append(replace(w, outputs=tuple(outputs)))
    return replace(config, walls=tuple(walls))


def run_photometric(a: argparse.Namespace, config: Config, out: IO[str]) -> Config | None:
    """The ``photometric`` job of ``cave calibrate``: the fits printed; the changed config."""
    try:
        fits = fit_all(a.readings, config)
    except PhotometricError as exc:
        print(f"error: {exc}", file=out)
        return None
    out.write(f"{'output':<24} {'gamma':>6} {'peak cd/m2':>11} {'black cd/m2':>12} {'contrast':>9} {'rms %':>6}\n")
    for (wall, output), t in fits.items():
        contrast = f"{t.contrast:9.0f}" if t.contrast != float("inf") else f"{'inf':>9}"
        out.write(f"{wall + '/' + output:<24} {t.gamma:6.3f} {t.peak:11.2f} {t.black:12.4f} {contrast} "
                  f"{100 * t.rms_relative:6.2f}\n")  # fmt: skip
    bad = [f"{w}/{o}" for (w, o), t in fits.items() if not 1.0 < t.gamma < 4.0 or t.rms_relative > 0.1]
    if bad and not a.keep_outliers:
        print(f"error: {', '.join(bad)}: the fit is poor (gamma at the edge of 1..4 or residuals above 10 %); "
              "check the readings, or --keep-outliers", file=out)  # fmt: skip
        return None
    return with_gammas(config, fits)


def add_parser(sub: Any) -> None:
    """The ``photometric`` subcommand of ``cave calibrate``."""
    f = sub.add_parser("photometric", help="each output's gamma, peak and black from photometer readings of "
                       "cave pattern --kind ramps", formatter_class=options.DefaultsFormatter)  # fmt: skip
    f.add_argument("--readings", required=True, type=options.input_file, help="YAML: cd/m² per grey step per output")
    f.add_argument("--keep-outliers", action="store_true", help="write the result even when a fit is poor")
    f.add_argument("--config", default=str(default_config_path()), help="walls.yaml to start from (never changed)")
    f.add_argument("--write", type=options.output_file, metavar="NEW.yaml",
                   help="write the configuration with the measured gammas into this new file")  # fmt: skip
