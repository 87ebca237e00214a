"""The application API: what an author writes to put their own scene and logic on the walls.

An application is a Python class derived from :class:`Application`, named in walls.yaml
(``app: {name: "mymodule:MyApp"}`` or ``"path/to/file.py:MyApp"``, ``options: {...}``) or on the
command line (``--app``). The same class runs in every process of the CAVE, in the style of SGCT
and Vrui: one instance in the master, one in every wall.

On the master only (the place for application logic; ``master`` is a :class:`MasterContext`):

* ``start(master)`` once, before the first frame;
* ``update(master, update)`` once per frame with the frame's newest tracker samples, the button
  and joystick events since the last frame (:class:`Event`), the sample time and ``dt``;
* ``stop(master)`` once, after the last frame.

Whatever the master side puts in ``master.state`` (JSON values; checked against the class's
optional ``state_schema``) travels to every wall in the frame's application payload;
``master.send(data)`` adds an application event to this frame; ``master.eye_switch(name,
centre)`` runs the paper's eye switch for an object of the application's own.

On every wall (``wall`` is a :class:`WallContext` made by the wall node, holding its moderngl
context and its name):

* ``gl_setup(wall)`` once, with the wall's GL context current;
* ``frame(wall, app_frame)`` once per frame the wall draws, before its eyes, with the frame's
  state and its events (:class:`AppFrame`); events of frames the wall skipped (a slow wall
  draws only the newest frame) are delivered too, in order, so every wall sees every event;
* ``draw(wall, eye)`` per eye (an :class:`EyeDraw`: the eye's projection and view, the
  navigation, ``eye.draw_scene()`` for the walls.yaml scene and ``eye.draw_mesh(mesh, model)`` for
  the application's own meshes, both shaded with the emphasised highlight model);
* ``overlay(wall, overlay)`` per eye after ``draw``: 2-D drawing in pixels of the eye's image;
* ``gl_cleanup(wall)`` once at the end.

The built-in emphasised-highlight viewer is :class:`HighlightViewer`: its ``draw`` is
``eye.draw_scene()``. An application that also wants the walls.yaml scene derives from it and
calls ``super().draw(wall, eye)``.

The payload (wire: ``cave.wire.protocol`` FRAME extension) is one strict JSON object
``{"app": NAME, "v": payload_version, "clock": {"t", "dt", "seed"}, "state": {...}, "events":
[...]}`` of at most ``app.max_payload_bytes``; never pickle. The ``clock`` is the master's frame
time, delta time and the frame's random seed (:func:`frame_seed` of the session's seed and the
frame number), so every wall's ``AppFrame.t``, ``dt`` and ``rng()`` are the master's. A
payload that does not fit is a :class:`PayloadError` naming the application, the frame, the
size, the limit and the largest parts of the state; the master then sends the last state that fitted with this frame's input events (application
messages of that frame are dropped and counted), so the walls lose nothing that was already good.
A wall that receives a payload of another application or version ignores its state and says so
once.

This package is pure (no GL, no sockets): the wall node supplies the GL parts of
:class:`WallContext` and :class:`EyeDraw`. Its modules, whose names this package re-exports
(``from cave.app import Application``):

* :mod:`~cave.app.api` -- what an author writes: :class:`Application`, :class:`HighlightViewer`,
  :class:`MasterContext`, :class:`Update`, :class:`AppFrame`;
* :mod:`~cave.app.events` -- :class:`Event`, :class:`InputEvents`, :class:`AppError`,
  :class:`PayloadError`;
* :mod:`~cave.app.payload` -- the FRAME's application payload: encode, decode, the state schema;
* :mod:`~cave.app.loading` -- :func:`load_application`, ``--app`` (:func:`with_app`,
  :func:`configured`) and :class:`Callbacks`, which runs one process's callbacks.

May import: :mod:`cave.errors`, :mod:`cave.files`, :mod:`cave.geometry` and :mod:`cave.model`
(the eye switch an application runs for its own objects).
"""

from cave.app.api import (
    AppFrame,
    Application,
    HighlightViewer,
    MasterContext,
    Update,
    frame_seed,
    seeded_rng,
)
from cave.app.events import (
    AXIS_STEP,
    MAX_AXIS,
    MAX_BUTTON,
    MAX_SEQ,
    AppError,
    Event,
    InputEvents,
    PayloadError,
)
from cave.app.loading import (
    Callbacks,
    configured,
    load_application,
    raised_at,
    with_app,
)
from cave.app.payload import (
    check_schema,
    decode_payload,
    dump_state,
    encode_parts,
    encode_payload,
    not_json,
    payload_clock,
)

__all__ = [
    "AXIS_STEP",
    "AppError",
    "AppFrame",
    "Application",
    "Callbacks",
    "Event",
    "HighlightViewer",
    "InputEvents",
    "MAX_AXIS",
    "MAX_BUTTON",
    "MAX_SEQ",
    "MasterContext",
    "PayloadError",
    "Update",
    "check_schema",
    "configured",
    "decode_payload",
    "dump_state",
    "encode_parts",
    "encode_payload",
    "frame_seed",
    "load_application",
    "not_json",
    "payload_clock",
    "raised_at",
    "seeded_rng",
    "with_app",
]
