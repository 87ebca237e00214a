"""The application payload of a FRAME: one strict JSON object, bounded, checked against a schema.

``{"app": NAME, "v": payload_version, "clock": {"t", "dt", "seed"}, "state": {...}, "events":
[...]}`` of at most ``app.max_payload_bytes`` (the wire: :mod:`cave.wire.protocol`'s FRAME extension); never pickle.
A payload that does not fit is a :class:`~cave.app.events.PayloadError` naming the application,
the frame, the size, the limit and the largest parts of the state.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

from cave.app.events import Event, PayloadError

#: (t, dt, seed): the master's frame time and delta time (s) and the frame's random seed
Clock = tuple[float, float, int]
_SEED_LIMIT = 1 << 63


def encode_payload(app_name: str, version: int, state: Mapping[str, Any], events: list[Event],
                   limit: int, frame: int = -1, clock: Clock | None = None) -> bytes:  # fmt: skip
    """The payload bytes; :class:`PayloadError` when not strict JSON or longer than ``limit``."""
    return encode_parts(app_name, version, dump_state(state, app_name, frame), events, limit, frame, state, clock)


def dump_state(state: Mapping[str, Any], app_name: str = "", frame: int = -1) -> str:
    """The state as strict JSON text; :class:`PayloadError` when it is not JSON."""
    try:
        return json.dumps(state, allow_nan=False, separators=(",", ":"), ensure_ascii=False)
    except (TypeError, ValueError) as exc:
        where = not_json(state, "state") or "state"
        raise PayloadError(f"application {app_name!r}, frame {frame}: {where} is not strict JSON: {exc}", where) from None


def not_json(value: Any, path: str) -> str | None:
    """The path (``state.pos``, ``state.items[3]``) of the first part of ``value`` that is not
    strict JSON (a numpy array, NaN, a set, a non-string key...), or None when all of it is."""
    if value is None or isinstance(value, bool | str):
        return None
    if isinstance(value, int | float):
        return None if math.isfinite(value) else path
    if isinstance(value, list | tuple):
        return next((p for k, v in enumerate(value) if (p := not_json(v, f"{path}[{k}]"))), None)
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, str | int | float | bool) or k is None:
                return f"{path} (key {k!r})"
            if p := not_json(v, f"{path}.{k}"):
                return p
        return None
    return f"{path} ({type(value).__name__})"


def encode_parts(app_name: str, version: int, state_json: str, events: list[Event], limit: int, frame: int = -1,
                 state: Mapping[str, Any] | None = None, clock: Clock | None = None) -> bytes:  # fmt: skip
    """The payload from the state's JSON text (:func:`dump_state`) and the events; ``clock``: the
    frame's (t, dt, seed), written as ``"clock"`` (floats as ``repr`` writes them: every wall reads
    back the master's exact values)."""
    try:
        events_json = json.dumps([e.as_json() for e in events], allow_nan=False, separators=(",", ":"),
                                 ensure_ascii=False)  # fmt: skip
    except (TypeError, ValueError) as exc:
        raise PayloadError(f"application {app_name!r}, frame {frame}: a message is not strict JSON: {exc}") from None
    head_values: dict[str, Any] = {"app": app_name, "v": version}
    if clock is not None:
        t, dt, seed = clock
        head_values["clock"] = {"t": float(t), "dt": float(dt), "seed": int(seed)}
    try:
        head = json.dumps(head_values, ensure_ascii=False, separators=(",", ":"), allow_nan=False)[:-1]
    except ValueError:
        raise PayloadError(f"application {app_name!r}, frame {frame}: non-finite frame time {clock}") from None
    raw = f'{head},"state":{state_json},"events":{events_json}}}'.encode()
    if len(raw) > limit:
        state = state if state is not None else json.loads(state_json)
        raise PayloadError(
            f"application {app_name!r}, frame {frame}: payload of {len(raw)} bytes exceeds "
            f"app.max_payload_bytes {limit}{_largest(state, events)}", "size"
        )
    return raw


def _largest(state: Mapping[str, Any], events: list[Event]) -> str:
    def size(v: Any) -> int:  # as the payload writes it
        return len(json.dumps(v, default=str, separators=(",", ":"), ensure_ascii=False).encode("utf-8"))

    sizes = [(size(v), f"state.{k}") for k, v in state.items()]
    sizes += [(size(e.as_json()), f"event {e.kind}") for e in events]
    top = sorted(sizes, reverse=True)[:3]
    return ("; largest: " + ", ".join(f"{name} {n} B" for n, name in top)) if top else ""


_JSON_TYPES = {int: "an integer", float: "a number", str: "a string", bool: "true or false", list: "a list",
               dict: "an object", None: "null"}  # fmt: skip


def check_schema(state: Mapping[str, Any], schema: Mapping[str, Any] | None, app_name: str, frame: int) -> None:
    """:class:`PayloadError` naming the first key of ``state`` that ``schema`` does not allow."""
    if not schema:
        return
    for key in state:
        if key not in schema and key != "eye_switch":
            raise PayloadError(f"application {app_name!r}, frame {frame}: state.{key} is not in the application's "
                               f"state_schema ({', '.join(schema)})", f"schema {key}")  # fmt: skip
    for key, allowed in schema.items():
        if key not in state:
            raise PayloadError(f"application {app_name!r}, frame {frame}: state.{key} is missing (state_schema)",
                               f"schema {key}")  # fmt: skip
        kinds = allowed if isinstance(allowed, tuple) else (allowed,)
        value = state[key]
        ok = any((value is None) if k is None else
                 (isinstance(value, int | float) and not isinstance(value, bool)) if k is float else
                 (isinstance(value, int) and not isinstance(value, bool)) if k is int else
                 isinstance(value, k) for k in kinds)  # fmt: skip
        if not ok:
            want = " or ".join(_JSON_TYPES.get(k, str(k)) for k in kinds)
            raise PayloadError(f"application {app_name!r}, frame {frame}: state.{key} must be {want} "
                               f"(state_schema), got {type(value).__name__}", f"schema {key}")  # fmt: skip


def payload_clock(data: Any, frame: int) -> Clock | None:
    """The payload's ``clock`` (t, dt, seed), None when it has none (a payload of a master before
    issue 24); :class:`PayloadError` when it is malformed."""
    if not isinstance(data, dict) or "clock" not in data:
        return None
    c = data["clock"]
    ok = isinstance(c, dict) and set(c) == {"t", "dt", "seed"}
    if ok:
        t, dt, seed = c["t"], c["dt"], c["seed"]
        ok = (all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in (t, dt))
              and dt >= 0 and isinstance(seed, int) and not isinstance(seed, bool) and 0 <= seed < _SEED_LIMIT)  # fmt: skip
    if not ok:
        raise PayloadError(f"frame {frame}: payload clock must be {{t, dt >= 0, seed (0 <= seed < 2**63)}}, "
                           f"got {str(c)[:80]}")  # fmt: skip
    return float(t), float(dt), int(seed)


def decode_payload(data: Any, app_name: str, version: int, frame: int) -> tuple[dict, list[Event]]:
    """(state, events) from a parsed payload; :class:`PayloadError` for another app or version."""
    if not isinstance(data, dict):
        raise PayloadError(f"frame {frame}: payload is not a JSON object")
    if data.get("app") != app_name or data.get("v") != version:
        raise PayloadError(
            f"frame {frame}: payload of application {data.get('app')!r} version {data.get('v')!r}, "
            f"this wall runs {app_name!r} version {version}"
        )
    state = data.get("state", {})
    events = data.get("events", [])
    if not isinstance(state, dict) or not isinstance(events, list):
        raise PayloadError(f"frame {frame}: payload state must be an object and events a list")
    return state, [Event.from_json(e, frame) for e in events]
