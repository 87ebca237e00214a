"""The configuration reference (``tools/reference.py`` -> ``docs/config-reference.md``).

The committed page must be what the generator makes from today's schema (so schema and
reference cannot disagree); every key the loader accepts must have a row; the extraction of
types, defaults, bounds, units and meanings is checked on a small schema defined here.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import get_type_hints

import yaml

from cave.config import Config, load_config, model
from cave.config.bundled import default_config_path
from cave.config.sections import keys_of
from tools import reference

ROOT = Path(__file__).resolve().parents[2]
COMMITTED = ROOT / "docs" / "config-reference.md"


def test_committed_reference_is_what_the_schema_generates():
    generated = reference.render()
    committed = COMMITTED.read_text(encoding="utf-8")
    if committed != generated:
        old, new = set(committed.splitlines()), set(generated.splitlines())
        stale = sorted(old - new)[:5]
        missing = sorted(new - old)[:5]
        raise AssertionError(
            "docs/config-reference.md disagrees with cave/config/model.py; regenerate it with "
            f"`python -m tools.reference > docs/config-reference.md`.\nonly in the page: {stale}\n"
            f"only in the schema: {missing}"
        )


def _schema_paths(cls: type, prefix: str = "") -> set[str]:
    """Every dotted key path the loader accepts, walked from the schema independently."""
    hints = get_type_hints(cls)
    paths = set()
    for name in keys_of(cls):
        path = f"{prefix}.{name}" if prefix else name
        paths.add(path)
        hint = hints[name]
        args = getattr(hint, "__args__", ())
        if dataclasses.is_dataclass(hint):
            paths |= _schema_paths(hint, path)
        elif len(args) == 2 and args[1] is Ellipsis and dataclasses.is_dataclass(args[0]):
            paths |= _schema_paths(args[0], path + "[]")
    return paths


def test_every_key_of_the_schema_has_exactly_one_row():
    rows = [r.path for _, _, table in reference.rows() for r in table]
    assert len(rows) == len(set(rows))
    assert set(rows) == _schema_paths(Config)
    page = COMMITTED.read_text(encoding="utf-8")
    for path in ("tracking.vrpn.buttons", "walls[].stereo", "scene.objects[].material.shininess"):
        assert f"| `{path}` |" in page


def test_defaults_in_the_reference_are_the_defaults_a_minimal_file_gets():
    """Each scalar default the page prints is what a file that leaves the key out reads."""
    data = yaml.safe_load(default_config_path().read_text(encoding="utf-8"))
    cfg = load_config(default_config_path())
    by_path = {r.path: r for _, _, table in reference.rows() for r in table}
    checked = 0
    for name in ("outside_margin",):  # a key walls.yaml leaves out
        assert name not in data["viewer"]
        assert by_path[f"viewer.{name}"].default == f"`{getattr(cfg.viewer, name)!r}`"
        checked += 1
    for name in ("predict_s", "watchdog_s", "stale_s", "silent_warn_s", "reconnect_max_s", "udp_port"):
        assert name not in data["tracking"]
        assert by_path[f"tracking.{name}"].default == f"`{getattr(cfg.tracking, name)!r}`"
        checked += 1
    assert by_path["highlight.darkening"].default == "`auto`"
    assert checked == 7


def test_fields_without_a_meaning_are_listed():
    """A report, not a failure: these keys print "—" until model.py gives them a comment or doc."""
    missing = reference.undocumented()
    by_path = {r.path: r for _, _, table in reference.rows() for r in table}
    for path in missing:
        assert by_path[path].meaning == ""
    assert "tracking.vrpn.buttons" not in missing  # it has a comment
    if missing:
        warnings.warn(f"{len(missing)} config keys have no meaning in cave/config/model.py: "
                      + ", ".join(missing), stacklevel=1)  # fmt: skip


# --------------------------------------------------------------------------------------------
# The extraction, on a schema of its own
# --------------------------------------------------------------------------------------------


class Mode(StrEnum):
    FAST = "fast"  # skips the slow part
    SLOW = "slow"


@dataclass(frozen=True)
class Inner:
    """The inner section. Second sentence.

    A second paragraph that is not used.
    """

    # the distance the probe
    # travels, comment lines above the field
    reach: float = field(default=1.5, metadata={"lo": 0.0, "hi": 3.0})  # m
    label: str = "a # not a comment"  # the label (with a "#" in the string)


@dataclass(frozen=True)
class Outer:
    rate: float = field(default=60.0, metadata={"positive": True})  # Hz
    delay_ms: float = 5.0
    mode: Mode = Mode.FAST
    kind: str = field(default="x", metadata={"choices": ("x", "y")})  # which kind
    offset: model.Vec3 = field(default=(0.0, 1.0, 0.0), metadata={"lo": -1.0, "hi": 1.0})  # start, m
    file: str = field(default="", metadata={"path": True, "doc": "from metadata", "unit": "bytes"})
    inner: Inner = Inner()
    items: tuple[Inner, ...] = ()
    window: tuple[int, int] | None = None  # x, y (pixels); None = anywhere
    hidden: int = field(default=0, metadata={"yaml": False})


def _by_path(root: type) -> dict[str, reference.Row]:
    return {r.path: r for _, _, table in reference.rows(root) for r in table}


def test_extraction_of_types_defaults_bounds_units_and_meanings():
    rows = _by_path(Outer)
    assert "hidden" not in rows
    assert (rows["rate"].type, rows["rate"].default, rows["rate"].unit, rows["rate"].bounds) == (
        "number", "`60.0`", "Hz", "> 0")  # fmt: skip
    assert rows["rate"].meaning == ""
    assert (rows["delay_ms"].unit, rows["delay_ms"].meaning) == ("ms", "")
    assert rows["mode"].bounds == "one of `fast`, `slow`"
    assert rows["mode"].meaning == "`fast`: skips the slow part"
    assert (rows["kind"].bounds, rows["kind"].meaning) == ("one of `x`, `y`", "which kind")
    assert (rows["offset"].type, rows["offset"].default) == ("[3 numbers]", "`[0.0, 1.0, 0.0]`")
    assert (rows["offset"].unit, rows["offset"].bounds, rows["offset"].meaning) == (
        "m",
        "each -1 … 1",
        "start",
    )
    assert (rows["file"].unit, rows["file"].meaning) == ("bytes", "from metadata")
    assert rows["file"].bounds == "a path, relative to the config file"
    assert rows["window"].type == "[2 integers] or null"
    assert (rows["window"].unit, rows["window"].meaning) == ("pixels", "x, y; None = anywhere")
    assert rows["inner"].section and rows["inner"].default == "its keys' defaults"
    assert rows["inner"].meaning.startswith("The inner section. Second sentence")
    assert "second paragraph" not in rows["inner"].meaning
    assert rows["items"].type == "list of mappings" and rows["items"].default == "`[]`"
    assert rows["inner.reach"].meaning == "the distance the probe travels, comment lines above the field"
    assert (rows["inner.reach"].unit, rows["inner.reach"].bounds) == ("m", "0 … 3")
    assert rows["inner.label"].meaning == 'the label (with a "#" in the string)'
    assert rows["inner.label"].default == "`a # not a comment`"
    assert set(rows) >= {"items[].reach", "items[].label"}
    assert reference.undocumented(Outer) == ["rate", "delay_ms"]


def test_rendered_table_escapes_markdown_and_marks_missing_meanings():
    text = reference.render(Outer)
    assert "## inner" in text and "## items[]" in text
    line = next(ln for ln in text.splitlines() if ln.startswith("| `rate` |"))
    assert line.endswith("| — |")
    line = next(ln for ln in text.splitlines() if ln.startswith("| `delay_ms` |"))
    assert line.count(" | ") == 5  # six cells, no stray pipe


def test_check_option_reports_an_out_of_date_page(tmp_path, capsys):
    stale = tmp_path / "ref.md"
    stale.write_text(reference.render().replace("| `tracking.vrpn.buttons` |", "| `tracking.vrpn.button` |"))
    assert reference.main(["--check", str(stale)]) == 1
    assert "out of date" in capsys.readouterr().err
    assert reference.main(["--check", str(COMMITTED)]) == 0
    assert reference.main(["--check", str(tmp_path / "absent.md")]) == 2
