"""Fuzzing the file and payload readers (issue 21): every document someone else can write.

Each *surface* is a reader and the documented error it raises for a bad input:

=============================  ===========================================  ======================
surface                        reader                                       documented error
=============================  ===========================================  ======================
application payload            ``cave.wire.protocol.parse_payload`` then a       ``ProtocolError``,
                               wall's ``WallAppHost.receive``               ``PayloadError`` (kept
                                                                            as "payload ignored")
FRAME extension                ``cave.wire.protocol.decode`` (+ ``encode``)      ``ProtocolError``
session files                  ``cave.wire.session.read_session``                ``SessionError``
study files                    ``cave.study.load_study``                    ``StudyError``
study results + report         ``read_results`` then ``format_report`` and  ``StudyError``
                               ``darkening_points``
walls.yaml                     ``cave.config.load_config``                  ``ConfigError``
PFM warp maps                  ``cave.projectors.read_warp_map``                  ``WarpError``
blend PNG                      ``check_blend_mask`` then ``read_blend_image``  ``WarpError``
calibration points (csv/yaml)  ``tools.calibrate.read_points``               ``CalibrateError``
tracking-log files             ``cave.wire.tracklog.read_log``                   ``TrackLogError``
MPCDI packages                 ``cave.projectors.read_package`` then its    ``WarpError``
                               maps' ``read_png_map``
=============================  ===========================================  ======================

A document is a seed (a real file of that kind) changed by one of: nothing (10 %: the reader
must still accept it), byte edits, numbers replaced by hostile ones (400- and 5000-digit
integers, ``1e999``, ``nan``, ``.inf``, values out of every range, the wrong JSON/YAML type),
lines deleted, doubled, swapped or cut, deep nesting, or random bytes. A reader that runs longer
than :data:`HANG_S` on one document counts as an other exception ("hang"). Seeded: the same
seed gives the same documents. :func:`run` returns one :class:`Row` per surface;
``benchmarks/bench_fuzz.py`` prints them, the tests run them with small counts.
"""

from __future__ import annotations

import io
import json
import random
import re
import signal
import struct
import tempfile
import time
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
HANG_S = 5.0  # one document may take this long before it counts as a hang

HOSTILE_NUMBERS = ("9" * 400, "-" + "9" * 400, "1" + "0" * 5000, "1e999", "-1e999", "nan", "NaN", ".nan",
                   ".inf", "-.inf", "Infinity", "0", "-1", "-0", "4294967296", "18446744073709551616",
                   "1e-400", "2147483648", "-2147483649", "0.5", "1e20", "100000000000000000000", "true",
                   "null", '"x"', "[]", "{}", "[1, 2]", "1.5", "65536", "-1e308", "1e308")  # fmt: skip
_NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


class HangError(Exception):
    """A reader that took longer than :data:`HANG_S` on one document."""


@dataclass
class Row:
    """One surface's outcome: documents in, refused with the documented error, accepted, others."""

    target: str
    inputs: int = 0
    bytes: int = 0
    refused: int = 0
    accepted: int = 0
    other: int = 0
    examples: list[str] = field(default_factory=list)  # the first few other exceptions
    seconds: float = 0.0


# ------------------------------------------------------------------------------ documents
#: Bytes a mutation inserts half the time in text documents (JSON and YAML punctuation, digits).
TEXT_BYTES = b"0123456789-.e[]{}:,\" \n\t"


def mutate(data: bytes, rng: random.Random, edits: int, alphabet: bytes = b"") -> bytes:
    """``edits`` random byte edits (replace 40 %, delete 30 %, insert 30 %); an insert takes a
    byte of ``alphabet`` half the time when one is given, else any byte (benchmarks/bench_fuzz.py
    mutates binary streams with none)."""
    b = bytearray(data)
    for _ in range(edits):
        if not b:
            break
        k = rng.randrange(len(b))
        op = rng.random()
        if op < 0.4:
            b[k] = rng.randrange(256)
        elif op < 0.7:
            del b[k]
        else:
            b.insert(k, rng.choice(alphabet) if alphabet and rng.random() < 0.5 else rng.randrange(256))
    return bytes(b)


def hostile_numbers(data: bytes, rng: random.Random, count: int) -> bytes:
    """``data`` with ``count`` of its numbers replaced by hostile values."""
    spans = [m.span() for m in _NUMBER.finditer(data)]
    if not spans:
        return data
    out = data
    for start, end in sorted(rng.sample(spans, min(count, len(spans))), reverse=True):
        out = out[:start] + rng.choice(HOSTILE_NUMBERS).encode() + out[end:]
    return out


def lines_changed(data: bytes, rng: random.Random) -> bytes:
    lines = data.split(b"\n")
    if len(lines) < 2:
        return data[: rng.randrange(len(data) + 1)]
    k, j = rng.randrange(len(lines)), rng.randrange(len(lines))
    op = rng.random()
    if op < 0.3:
        del lines[k]
    elif op < 0.55:
        lines.insert(k, lines[j])
    elif op < 0.8:
        lines[k], lines[j] = lines[j], lines[k]
    else:
        return data[: rng.randrange(len(data) + 1)]  # cut anywhere: a torn file
    return b"\n".join(lines)


def nested(data: bytes, rng: random.Random) -> bytes:
    """A number of ``data`` replaced by a deeply nested list of it."""
    spans = [m.span() for m in _NUMBER.finditer(data)]
    if not spans:
        return data
    start, end = rng.choice(spans)
    depth = rng.choice((50, 300, 1500))  # beyond the interpreter's recursion limit, and within it
    return data[:start] + b"[" * depth + data[start:end] + b"]" * depth + data[end:]


def documents(seeds: list[bytes], rng: random.Random) -> Iterator[bytes]:
    """Endless documents made from ``seeds`` (module docstring)."""
    while True:
        doc = rng.choice(seeds)
        r = rng.random()
        if r < 0.10:
            yield doc
        elif r < 0.35:
            yield mutate(doc, rng, rng.randrange(1, 9), TEXT_BYTES)
        elif r < 0.75:
            yield hostile_numbers(doc, rng, rng.randrange(1, 4))
        elif r < 0.92:
            yield lines_changed(doc, rng)
        elif r < 0.95:
            yield nested(doc, rng)  # few: a pure-Python YAML parser takes 0.1 s for one
        else:
            yield bytes(rng.randrange(256) for _ in range(rng.randrange(0, 400)))


@contextmanager
def _deadline(seconds: float) -> Iterator[None]:
    """:class:`HangError` when the block runs longer than ``seconds`` (SIGALRM; main thread only)."""
    usable = hasattr(signal, "setitimer")
    if usable:
        try:
            old = signal.signal(signal.SIGALRM, _hang)
        except ValueError:  # not the main thread: no deadline
            usable = False
    if usable:
        signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        if usable:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old)


def _hang(signum: int, frame: Any) -> None:
    raise HangError(f"no result within {HANG_S} s")


def run_surface(target: str, docs: Iterator[bytes], read: Callable[[bytes], Any], documented: tuple[type[Exception], ...],
                count: int, max_bytes: int | None = None) -> Row:  # fmt: skip
    """``read`` documents until ``count`` of them, or ``max_bytes`` bytes, went in."""
    row = Row(target)
    start = time.perf_counter()
    while row.inputs < count and (max_bytes is None or row.bytes < max_bytes):
        doc = next(docs)
        row.inputs += 1
        row.bytes += len(doc)
        try:
            with _deadline(HANG_S):
                read(doc)
            row.accepted += 1
        except documented:
            row.refused += 1
        except Exception as exc:  # noqa: BLE001 - counting what escapes is the point
            row.other += 1
            if len(row.examples) < 5:
                row.examples.append(f"{type(exc).__name__}: {str(exc)[:160]} <- {doc[:120]!r}")
    row.seconds = time.perf_counter() - start
    return row


# ------------------------------------------------------------------------------ seeds
def _payload_seeds() -> list[bytes]:
    from cave.app import Event, encode_payload

    events = [Event("press", 1.25, "wand", button=0, seq=0), Event("axis", 1.5, "wand", axis=1, value=-0.5, seq=1),
              Event("message", 2.0, data={"gate": 3, "pos": [0.1, 1.2, -0.4]}, seq=2)]  # fmt: skip
    states = [{"level": 3, "pos": [0.0, 1.5, -0.3], "name": "x"}, {"score": 12.5, "items": [[1, 2], [3, 4]]}, {}]
    return [encode_payload("Keeper", 1, s, events[: k + 1], 65536) for k, s in enumerate(states)]


def _extension_seeds() -> list[bytes]:
    from cave.wire.protocol import IDENTITY, Frame, Message, ObjectState, ViewerObject, ViewerState, encode

    model = tuple(float(v) for v in (1, 0, 0, 0, 0, 1, 0, 1.2, 0, 0, 1, -0.5, 0, 0, 0, 1))
    nav = tuple(float(v) for v in (1, 0, 0, 0.5, 0, 1, 0, 0, 0, 0, 1, -1, 0, 0, 0, 1))
    viewer = ViewerState("guest", (-0.03, 1.5, 0.2), (0.03, 1.5, 0.2), True, (ViewerObject("left", True, 7.0),))
    out = []
    for app, viewers, navigation in ((_payload_seeds()[0], (viewer,), nav), (b"", (viewer, viewer), IDENTITY),
                                     (_payload_seeds()[1], (), nav)):  # fmt: skip
        f = Frame(1.0, (0, 1.6, 0.3), (0, 0, 0, 1), (-0.03, 1.5, 0.3), (0.03, 1.5, 0.3),
                  objects=(ObjectState(model),), navigation=navigation, viewers=viewers, app=app)  # fmt: skip
        out.append(encode(Message(f, frame=5)))
    return out


def _session_seed(folder: Path) -> bytes:
    from cave.wire.protocol import Frame, Message, Swap, encode
    from cave.wire.session import SessionWriter

    path = folder / "seed_session.jsonl"
    clock = iter(k * 0.016 for k in range(1000))
    w = SessionWriter(path, ROOT / "config" / "walls.yaml", clock=lambda: next(clock))
    for k in range(6):
        f = Frame(0.016 * k, (0, 1.6, 0.3), (0, 0, 0, 1), (-0.03, 1.5, 0.3), (0.03, 1.5, 0.3), app=_payload_seeds()[0])
        w.write(encode(Message(f, frame=k)))
        w.write(encode(Message(Swap(), frame=k)))
    w.close()
    return path.read_bytes()


STUDY_SEED = b"""kind: cave study
version: 1
name: fuzz
duration_s: 20
repetitions: 2
order: latin_square
seed: 7
participants: [P1, P2, P3]
objects:
  A: {mesh: builtin:sphere, scale: 0.06, diffuse: [0.7, 0.7, 0.7], position: [0, 1.2, -0.5]}
  C: {mesh: builtin:torus, scale: 0.3, diffuse: [0.3, 0.3, 0.3], rotate_deg: [0, 90, 0], shininess: 60}
conditions:
  object: [A, C]
  darkening: [0.05, 0.10, 0.15]
  switching: [true]
  threshold_omega: [6.283185307]
questions:
  - {id: emphasized, text: Do you feel the highlight emphasized?, scale: yes_no}
  - {id: metallic, text: How metallic?, scale: {min: 1, max: 7, labels: {1: "not at all", 7: "very"}}, when: {darkening: [0.1]}}
report: {darkening_from: emphasized}
answer_buttons: {"yes": 1, "no": 2, confirm: 1}
answer_timeout_s: 30
"""


def _results_seed(folder: Path) -> bytes:
    from cave.files.yamlfile import read_yaml
    from cave.study import ResultsWriter, factors_of, parse_study

    (folder / "seed_study.yaml").write_bytes(STUDY_SEED)
    study = parse_study(read_yaml(folder / "seed_study.yaml", "the study"), "seed_study.yaml", folder)
    path = folder / "seed_results.jsonl"
    w = ResultsWriter(path, study)
    for p in ("P1", "P2"):
        for c in study.conditions:
            w.showing({"participant": p, "condition": c.id, "repetition": 1, "factors": factors_of(study, c),
                       "from": 1.0, "to": 21.0, "head": {"samples": 3, "mean": [0, 1.6, 0.2], "path_m": 0.4}})  # fmt: skip
            for q in study.questions_for(c):
                yes = (c.darkening or 0) >= (0.1 if p == "P1" else 0.15)
                w.answer({"participant": p, "condition": c.id, "repetition": 1, "question": q.id,
                          "answer": yes if q.scale.kind == "yes_no" else 5, "factors": factors_of(study, c),
                          "scale": None if q.scale.kind == "yes_no" else [q.scale.lo, q.scale.hi],
                          "asked": 22.0, "answered": 23.5})  # fmt: skip
    w.close()
    return path.read_bytes()


def _png(size: tuple[int, int], mode: str) -> bytes:
    from PIL import Image

    b = io.BytesIO()
    img = Image.linear_gradient("L").resize(size) if mode == "L" else Image.new(mode, size)
    img.save(b, "PNG")
    return b.getvalue()


def _png_lies(data: bytes, rng: random.Random) -> bytes:
    """The IHDR chunk's width / height replaced (CRC recomputed, so only the size lies)."""
    if len(data) < 33 or data[12:16] != b"IHDR":
        return data
    body = bytearray(data[16:29])
    body[0:8] = struct.pack(">II", rng.choice((0, 1, 2**31 - 1, 2**32 - 1, 65535, 20000, 100000)),
                            rng.choice((0, 1, 2**31 - 1, 48, 20000, 100000)))  # fmt: skip
    if rng.random() < 0.3:
        body[8] = rng.choice((1, 2, 4, 8, 16, 32))  # bit depth
    crc = struct.pack(">I", zlib.crc32(b"IHDR" + bytes(body)))
    return data[:16] + bytes(body) + crc + data[33:]


# ------------------------------------------------------------------------------ the surfaces
def _file_reader(folder: Path, name: str, read: Callable[[Path], Any]) -> Callable[[bytes], Any]:
    path = folder / name

    def go(doc: bytes) -> Any:
        path.write_bytes(doc)
        return read(path)

    return go


POINTS_CSV = b"name,x,y,z\nfront-ll,-1.5,0,-1.5\nfront-lr,1.5,0,-1.5\nfront-ul,-1.5,2.4,-1.5\nfloor,0,0,0\n"
POINTS_YAML = (b"points:\n  - {name: front-ll, at: [-1.5, 0, -1.5]}\n  - {name: front-lr, at: [1.5, 0.0, -1.5]}\n"
               b"  - {name: front-ul, at: [-1.5, 2.4, -1.5]}\n  - [0, 0, 0]\n")  # fmt: skip


def _payload_reader() -> Callable[[bytes], None]:
    """An application payload as a wall takes it: parsed, then received by the front wall's
    application host; one it ignores (logged once, the state kept) raises ``PayloadError``."""
    from cave.app import Application, PayloadError
    from cave.config import load_config
    from cave.wire.protocol import Frame, parse_payload
    from wall_node.app_host import WallAppHost

    class Keeper(Application):
        payload_version = 1
        state_schema = None

    config = load_config(ROOT / "config" / "walls.yaml")
    host = WallAppHost(config, "front", Keeper())
    number = [0]

    def payload(doc: bytes) -> None:
        data = parse_payload(doc)  # ProtocolError, as the wire decoder raises it
        number[0] += 1
        before = host.ignored_payloads
        host.receive(number[0], Frame(0.0, (0, 1.6, 0), (0, 0, 0, 1), (-0.03, 1.6, 0), (0.03, 1.6, 0), app=doc,
                                      app_data=data))  # fmt: skip
        if host.ignored_payloads > before:
            raise PayloadError("ignored")  # the wall logged it once and kept its state

    return payload


def _extension(doc: bytes) -> None:
    from cave.wire.protocol import decode, encode

    encode(decode(doc))  # what decodes is a valid message: it re-encodes


def _results(path: Path) -> None:
    from cave.study import darkening_points, format_report, read_results

    res = read_results(path)
    format_report(res)
    darkening_points(res.answers, "emphasized")


def _blend(path: Path) -> None:
    from cave.projectors import check_blend_mask

    check_blend_mask(path, (64, 48))
    try:
        from wall_node.gl.present import read_blend_image
    except ImportError:  # no GL stack: the header check is what the wall's host has
        return
    read_blend_image(path, (64, 48))


def _walls_seeds() -> list[bytes]:
    """The bundled CAVEs, their demo log named by its absolute path."""
    walls = [(ROOT / "config" / n).read_bytes() for n in ("walls.yaml", "five_sided.yaml", "two_projectors.yaml")]
    return [w.replace(b"log: demo_tracklog.jsonl", f"log: {ROOT / 'config' / 'demo_tracklog.jsonl'}".encode())
            for w in walls]  # fmt: skip


def _pfm_seeds(folder: Path) -> list[bytes]:
    """A warp map, a plain PFM, and a big-endian header over little-endian data (written in ``folder``)."""
    from cave.projectors import mesh_from_homography, write_pfm, write_warp_map

    mesh = mesh_from_homography(__import__("numpy").eye(3), (9, 7))
    write_warp_map(folder / "seed.pfm", mesh)
    write_pfm(folder / "seed1.pfm", __import__("numpy").zeros((4, 5, 3)) + 0.25)
    pfm_seeds = [(folder / "seed.pfm").read_bytes(), (folder / "seed1.pfm").read_bytes()]
    pfm_seeds.append(pfm_seeds[0].replace(b"-1.0", b"1.0"))  # big-endian header over little-endian data
    return pfm_seeds


def _png_seeds() -> list[bytes]:
    return [_png((64, 48), "L"), _png((32, 24), "I;16"), _png((64, 48), "RGB"), _png((8, 6), "L")]


def _mpcdi_seeds() -> list[bytes]:
    """A package of one region (warp, alpha and beta maps), deflated and stored."""
    import zipfile

    import numpy as np

    from cave.projectors.mpcdi import package_xml, png_grey16
    from cave.projectors.warpmap import cell_centre_grid, pfm_bytes

    uv = cell_centre_grid((8, 6))[::-1]
    nodes = np.stack([uv[..., 0], 1.0 - uv[..., 1], np.zeros(uv.shape[:2])], axis=-1)
    region = {"id": "r", "size": (16, 12), "rect": (0.0, 0.0, 1.0, 1.0), "warp": "r/warp.pfm", "alpha": "r/a.png",
              "alpha_gamma": 2.2, "beta": "r/b.png"}  # fmt: skip
    members = {"mpcdi.xml": package_xml("b", (16, 12), [region]), "r/warp.pfm": pfm_bytes(nodes),
               "r/a.png": png_grey16(np.full((12, 16), 0.5)), "r/b.png": png_grey16(np.full((12, 16), 0.01))}  # fmt: skip
    seeds = []
    for method in (zipfile.ZIP_DEFLATED, zipfile.ZIP_STORED):
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", method) as z:
            for name, body in members.items():
                z.writestr(name, body)
        seeds.append(buf.getvalue())
    return seeds


def _mpcdi_members(data: bytes, rng: random.Random) -> bytes:
    """One member of a package edited as text (the XML) or bytes, and the package zipped again."""
    import zipfile

    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            members = {n: z.read(n) for n in z.namelist()}
    except Exception:  # noqa: BLE001 - a document the byte edits broke already: keep it
        return data
    name = rng.choice(sorted(members))
    members[name] = mutate(members[name], rng, rng.randrange(1, 6), TEXT_BYTES if name.endswith(".xml") else b"")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for n, body in members.items():
            z.writestr(n, body)
    return buf.getvalue()


def _mpcdi(path: Path) -> None:
    from cave.projectors import read_package

    region = read_package(path, "r")
    try:
        from wall_node.gl.present import read_png_map
    except ImportError:  # no GL stack: the package's checks are what the wall's host has
        return
    for m in (region.alpha, region.beta):
        if m is not None:
            m.light(read_png_map, region.size)


def surfaces(folder: Path) -> list[tuple[str, list[bytes], Callable[[bytes], Any], tuple[type[Exception], ...], Callable | None]]:
    """(target, seeds, read, documented errors, extra mutation or None) per surface."""
    from cave.app import PayloadError
    from cave.config import ConfigError, load_config
    from cave.projectors import WarpError, read_warp_map
    from cave.study import StudyError, load_study
    from cave.wire.protocol import ProtocolError
    from cave.wire.session import SessionError, read_session
    from cave.wire.tracklog import TrackLogError, read_log
    from tools.calibrate import CalibrateError, read_points

    payload = _payload_reader()
    walls, pfm_seeds, png_seeds = _walls_seeds(), _pfm_seeds(folder), _png_seeds()
    tracklog = (ROOT / "config" / "demo_tracklog.jsonl").read_bytes().split(b"\n")
    tracklog_seed = b"\n".join(tracklog[:40]) + b"\n"

    return [
        ("application payload", _payload_seeds(), payload, (ProtocolError, PayloadError), None),
        ("FRAME extension", _extension_seeds(), _extension, (ProtocolError,), None),
        ("session files", [_session_seed(folder)], _file_reader(folder, "s.jsonl", read_session), (SessionError,), None),
        ("study files", [STUDY_SEED], _file_reader(folder, "study.yaml", load_study), (StudyError,), None),
        ("study results + report", [_results_seed(folder)], _file_reader(folder, "r.jsonl", _results), (StudyError,), None),
        ("walls.yaml", walls, _file_reader(folder, "walls.yaml", load_config), (ConfigError,), None),
        ("PFM warp maps", pfm_seeds, _file_reader(folder, "w.pfm", read_warp_map), (WarpError,), None),
        ("blend PNG", png_seeds, _file_reader(folder, "m.png", _blend), (WarpError,), _png_lies),
        ("calibration points (csv)", [POINTS_CSV], _file_reader(folder, "p.csv", read_points), (CalibrateError,), None),
        ("calibration points (yaml)", [POINTS_YAML], _file_reader(folder, "p.yaml", read_points), (CalibrateError,),
         None),
        ("tracking-log files", [tracklog_seed], _file_reader(folder, "t.jsonl", read_log), (TrackLogError,), None),
        ("MPCDI packages", _mpcdi_seeds(), _file_reader(folder, "p.mpcdi", _mpcdi), (WarpError,), _mpcdi_members),
    ]


def run(count: int, seed: int, max_bytes: int | None = None, only: str | None = None) -> list[Row]:
    """One :class:`Row` per surface (``only``: the surfaces whose name starts so), ``count``
    documents each (or fewer where ``max_bytes`` bytes went in first), seeded."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="cave-fuzz-") as tmp:
        for k, (target, seeds, read, documented, extra) in enumerate(surfaces(Path(tmp))):
            if only and not target.startswith(only):
                continue
            rng = random.Random(seed * 1000 + k)
            docs = documents(seeds, rng)
            if extra is not None:
                docs = _with(docs, extra, rng)
            rows.append(run_surface(target, docs, read, documented, count, max_bytes))
    return rows


def _with(docs: Iterator[bytes], extra: Callable[[bytes, random.Random], bytes], rng: random.Random) -> Iterator[bytes]:
    for doc in docs:
        yield extra(doc, rng) if rng.random() < 0.2 else doc


def as_json(rows: list[Row]) -> str:
    return json.dumps([r.__dict__ for r in rows], indent=1)
