"""An animated GLB: every body a node moved by rotation and translation channels.

The solids are written in their bodies' flat-pattern frames (metres, as
:func:`laminate.io.mesh.to_glb`) under one node per body; the body nodes carry the
pose at the last keyframe as their rest transform and a glTF animation (LINEAR
samplers, times in seconds) through every keyframe's poses.

>>> import numpy as np
>>> q = quaternion(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
>>> np.round(q, 6).tolist()   # 90 degrees about z, glTF's (x, y, z, w)
[0.0, 0.0, 0.707107, 0.707107]
"""

from __future__ import annotations

import json
import struct
from collections.abc import Mapping, Sequence

import numpy as np

from laminate.io.mesh import GLTF_SCALE, Solid
from laminate.io.meshfile import add_instance, instances

_JSON, _BIN = 0x4E4F534A, 0x004E4942
_FLOAT = 5126  # glTF componentType FLOAT


def quaternion(r: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(x, y, z, w)`` of a 3x3 rotation (Shepperd's method, stable everywhere)."""
    m = np.asarray(r, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    out = np.asarray(q)
    return out / np.linalg.norm(out)


def split_glb(data: bytes) -> tuple[dict, bytes]:
    """The JSON document and the binary chunk of a GLB."""
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != b"glTF" or version != 2 or length != len(data):
        raise ValueError("not a glTF 2.0 binary")
    n, kind = struct.unpack_from("<II", data, 12)
    if kind != _JSON:
        raise ValueError("GLB without a JSON chunk first")
    doc = json.loads(data[20:20 + n])
    rest = 20 + n
    binary = b""
    if rest < len(data):
        m, kind = struct.unpack_from("<II", data, rest)
        if kind == _BIN:
            binary = data[rest + 8:rest + 8 + m]
    return doc, binary


def join_glb(doc: dict, binary: bytes) -> bytes:
    """A GLB of ``doc`` and ``binary`` (chunks padded to 4 bytes as the spec asks)."""
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    if doc.get("buffers"):
        doc["buffers"][0]["byteLength"] = len(binary)
        text = json.dumps(doc, separators=(",", ":")).encode()
        text += b" " * (-len(text) % 4)
    chunks = struct.pack("<II", len(text), _JSON) + text
    if binary:
        chunks += struct.pack("<II", len(binary), _BIN) + binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def _trs(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """glTF translation (metres) and rotation quaternion of a 4x4 rigid motion in mm."""
    return np.asarray(t[:3, 3], dtype=float) * GLTF_SCALE, quaternion(t[:3, :3])


def body_glb(solids: Sequence[Solid]) -> bytes:
    """GLB of ``solids`` (flat-pattern frames, metres) with one node per body, named as
    it, holding its layers' nodes ``body/layer``: a viewer poses a body by its node."""
    import trimesh
    from trimesh.exchange.gltf import export_glb

    bodies = list(dict.fromkeys(s.body for s in solids))
    sc = trimesh.Scene()
    for body in bodies:
        sc.graph.update(frame_from=sc.graph.base_frame, frame_to=body, matrix=np.eye(4))
    for s, name, mesh, offset in instances(solids, GLTF_SCALE):  # every layer's node under its body's node
        add_instance(sc, s.name, name, mesh, trimesh.transformations.translation_matrix(offset), parent=s.body)
    return export_glb(sc, include_normals=False)


def animated_glb(solids: Sequence[Solid], frames: Sequence[Mapping[str, np.ndarray]],
                 times: Sequence[float], name: str = "fold") -> bytes:
    """GLB of ``solids`` (flat-pattern frames) with one node per body, animated through
    ``frames`` (body -> 4x4 pose, mm) at ``times`` (seconds, increasing)."""
    if len(frames) != len(times) or len(frames) < 2:
        raise ValueError(f"an animation needs two or more frames with a time each, got {len(frames)} / {len(times)}")
    bodies = list(dict.fromkeys(s.body for s in solids))
    doc, binary = split_glb(body_glb(solids))
    index = {n.get("name"): i for i, n in enumerate(doc["nodes"])}
    missing = [b for b in bodies if b not in index]
    if missing:
        raise ValueError(f"the glTF scene lost body nodes {missing}")
    doc.setdefault("bufferViews", [])
    doc.setdefault("accessors", [])
    blob = bytearray(binary)

    def add(values: np.ndarray, kind: str, bounds: bool = False) -> int:
        data = np.ascontiguousarray(values, dtype="<f4")
        blob.extend(b"\0" * (-len(blob) % 4))
        doc["bufferViews"].append({"buffer": 0, "byteOffset": len(blob), "byteLength": data.nbytes})
        blob.extend(data.tobytes())
        acc = {"bufferView": len(doc["bufferViews"]) - 1, "componentType": _FLOAT,
               "count": int(data.shape[0]), "type": kind}
        if bounds:
            acc["min"] = data.min(axis=0).reshape(-1).tolist()
            acc["max"] = data.max(axis=0).reshape(-1).tolist()
        doc["accessors"].append(acc)
        return len(doc["accessors"]) - 1

    t = np.asarray(times, dtype=float)
    if np.any(np.diff(t) <= 0.0) or t[0] < 0.0:
        raise ValueError("animation times must be increasing seconds from zero")
    time_acc = add(t.reshape(-1, 1), "SCALAR", bounds=True)
    samplers, channels = [], []
    for body in bodies:
        moves = [_trs(np.asarray(f[body])) for f in frames]
        tr = np.array([m[0] for m in moves])
        rot = np.array([m[1] for m in moves])
        for k in range(1, len(rot)):  # the short way between keyframes: slerp takes it
            if rot[k] @ rot[k - 1] < 0.0:
                rot[k] = -rot[k]
        node = doc["nodes"][index[body]]
        node.pop("matrix", None)  # an animated node carries TRS only (glTF 2.0, 3.8.4)
        node["translation"], node["rotation"] = tr[-1].tolist(), rot[-1].tolist()
        for path, values, kind in (("translation", tr, "VEC3"), ("rotation", rot, "VEC4")):
            samplers.append({"input": time_acc, "output": add(values, kind), "interpolation": "LINEAR"})
            channels.append({"sampler": len(samplers) - 1, "target": {"node": index[body], "path": path}})
    doc.setdefault("animations", []).append({"name": name, "samplers": samplers, "channels": channels})
    if not doc.get("buffers"):
        doc["buffers"] = [{"byteLength": 0}]
    return join_glb(doc, bytes(blob))


__all__ = ["animated_glb", "body_glb", "join_glb", "quaternion", "split_glb"]
