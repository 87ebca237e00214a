"""Small GL test scenes: configs built in memory, meshes made from arrays, frames from poses."""

from __future__ import annotations

import numpy as np
import yaml

from cave.config import parse_config
from cave.geometry.meshes import make_mesh
from cave.model.highlight import prepare, table2_darkening
from cave.wire.protocol import Frame, ObjectState
from tests.integration.helpers import ROOT
from wall_node.compute import SceneItem, WallComputer


def config(walls=("front",), resolution=(64, 48), stereo="quad_buffer", objects=None, lights=None, msaa=0,
           highlight=None):  # fmt: skip
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["walls"] = [
        dict(w, resolution=list(resolution), stereo=stereo) for w in data["walls"] if w["name"] in walls
    ]
    data["render"]["msaa"] = msaa
    data["scene"]["objects"] = objects or [{"name": "o", "mesh": "builtin:sphere"}]
    if lights is not None:
        data["scene"]["lights"] = lights
    if highlight:
        data["highlight"].update(highlight)
    return parse_config(data, base=ROOT / "config")


def items_for(cfg, meshes):
    out = []
    for i, (o, mesh) in enumerate(zip(cfg.scene.objects, meshes)):
        dark = cfg.highlight.darkening
        centre, radius = mesh.bounding_sphere
        out.append(SceneItem(i, o, mesh, prepare(mesh), radius,
                             table2_darkening(o.material.diffuse) if dark is None else dark, tuple(centre)))  # fmt: skip
    return out


def quads(rects) -> object:
    """A mesh of flat rectangles, each (corner, u-edge, v-edge)."""
    verts, faces = [], []
    for c, u, v in rects:
        c, u, v = (np.asarray(x, float) for x in (c, u, v))
        k = len(verts)
        verts += [c, c + u, c + u + v, c + v]
        faces += [[k, k + 1, k + 2], [k, k + 2, k + 3]]
    return make_mesh(verts, faces)


def frame(cfg, left, right, models, suppressed=None, parity=0):
    suppressed = suppressed or ["none"] * len(models)
    objs = tuple(ObjectState(tuple(np.asarray(m, float).ravel()), s) for m, s in zip(models, suppressed))
    left, right = tuple(map(float, left)), tuple(map(float, right))
    mid = tuple((a + b) / 2 for a, b in zip(left, right))
    return Frame(0.0, mid, (0.0, 0.0, 0.0, 1.0), left, right, parity=parity, objects=objs)


def compute(cfg, wall, items, fr, number=0):
    return WallComputer(cfg, cfg.wall(wall), items).compute(number, fr)


def translate(x, y, z, scale=1.0):
    m = np.eye(4)
    m[:3, :3] *= scale
    m[:3, 3] = (x, y, z)
    return m
