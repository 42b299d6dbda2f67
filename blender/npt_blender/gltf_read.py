# SPDX-License-Identifier: Apache-2.0
"""Read the few things the add-on needs from a .glb file: vertex positions, morph targets, times.

Blender's own importer would rebuild the file as a new object with its own vertex order and
materials; the add-on instead needs npt's vertex order (the identity's, as Blender's exporter
wrote it) to put each result vertex back on the Blender vertex it came from. No `bpy` here.
"""

from __future__ import annotations

import json
import struct

import numpy as np

from .runner import NptError

GLB_MAGIC = 0x46546C67  # "glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942
FLOAT = 5126
TRIANGLES = 4
COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


class GltfError(NptError):
    """A file this reader cannot use; the message names the file and the problem."""


class Glb:
    def __init__(self, path: str):
        self.path = path
        with open(path, "rb") as f:
            data = f.read()
        if len(data) < 20:
            raise GltfError(f"{path}: too short for a .glb file")
        magic, version, length = struct.unpack_from("<III", data, 0)
        if magic != GLB_MAGIC or version != 2:
            raise GltfError(f"{path}: not a binary glTF 2.0 file")
        self.doc: dict = {}
        self.bin = b""
        offset = 12
        while offset + 8 <= min(length, len(data)):
            size, kind = struct.unpack_from("<II", data, offset)
            chunk = data[offset + 8 : offset + 8 + size]
            if kind == CHUNK_JSON:
                self.doc = json.loads(chunk.decode("utf-8"))
            elif kind == CHUNK_BIN:
                self.bin = chunk
            offset += 8 + size
        if not self.doc:
            raise GltfError(f"{path}: no JSON chunk")
        if any("uri" in b for b in self.doc.get("buffers", [])):
            raise GltfError(f"{path}: buffers outside the .glb are not supported")

    def accessor(self, index: int) -> np.ndarray:
        """A float32 accessor as an (count, components) array."""
        acc = self.doc["accessors"][index]
        if acc.get("componentType") != FLOAT or acc.get("normalized", False):
            raise GltfError(
                f"{self.path}: accessor {index} is not float32 (componentType "
                f"{acc.get('componentType')}); npt writes float32 with --compress none"
            )
        if "sparse" in acc:
            raise GltfError(f"{self.path}: accessor {index} is sparse, which is not supported")
        n = COMPONENTS[acc["type"]]
        count = acc["count"]
        if "bufferView" not in acc:
            return np.zeros((count, n), dtype=np.float32)
        view = self.doc["bufferViews"][acc["bufferView"]]
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        stride = view.get("byteStride", 4 * n)
        end = start + stride * (count - 1) + 4 * n if count else start
        if end > len(self.bin):
            raise GltfError(f"{self.path}: accessor {index} runs past the binary chunk")
        raw = np.frombuffer(self.bin, dtype=np.uint8, count=end - start, offset=start)
        if stride == 4 * n:
            return raw.view("<f4").reshape(count, n).astype(np.float32)
        rows = np.lib.stride_tricks.as_strided(raw, shape=(count, 4 * n), strides=(stride, 1))
        return rows.copy().view("<f4").reshape(count, n).astype(np.float32)

    def mesh(self, index: int = 0) -> dict:
        meshes = self.doc.get("meshes", [])
        if index >= len(meshes):
            raise GltfError(f"{self.path}: no mesh {index}")
        return meshes[index]

    def position_accessors(self, mesh_index: int = 0) -> list[int]:
        """POSITION accessors of a mesh's triangle primitives, each once, in first-use order.

        This is the order npt merges primitives in (npt_mesh::gltf::read, `append`), so
        vertex i of npt's result is row i of these accessors stacked.
        """
        seen: list[int] = []
        for prim in self.mesh(mesh_index)["primitives"]:
            if prim.get("mode", TRIANGLES) != TRIANGLES:
                continue
            a = prim["attributes"].get("POSITION")
            if a is None:
                raise GltfError(f"{self.path}: a primitive has no POSITION")
            if a not in seen:
                seen.append(a)
        if not seen:
            raise GltfError(f"{self.path}: mesh {mesh_index} has no triangle primitives")
        return seen

    def positions(self, mesh_index: int = 0) -> np.ndarray:
        """All vertex positions of a mesh (its own space), in npt's order."""
        return np.concatenate([self.accessor(a) for a in self.position_accessors(mesh_index)])


def read_result(path: str) -> tuple[np.ndarray, list[np.ndarray], np.ndarray | None]:
    """npt's output: (base positions, one array of positions per frame, frame times or None).

    A single pose gives a plain mesh: the base is the result and there are no frames. An
    animation gives the identity as the base and one morph target per frame, named
    `frame_NNNNN`, with the times from its animation's sampler.
    """
    g = Glb(path)
    transform = ("matrix", "rotation", "scale", "translation")
    for node in g.doc.get("nodes", []):
        if "mesh" in node and any(k in node for k in transform):
            # npt writes a transform only for quantized output (--compress quantize).
            raise GltfError(
                f"{path}: the result node has a transform; run npt with --compress none"
            )
    mesh = g.mesh(0)
    accessors = g.position_accessors(0)
    if len(accessors) != 1:
        raise GltfError(
            f"{path}: npt's result should share one vertex array, found {len(accessors)}"
        )
    base = g.accessor(accessors[0])
    prim = next(p for p in mesh["primitives"] if p["attributes"].get("POSITION") == accessors[0])
    targets = prim.get("targets", [])
    names = mesh.get("extras", {}).get("targetNames", [])
    frames: list[tuple[int, np.ndarray]] = []
    for i, t in enumerate(targets):
        name = names[i] if i < len(names) else ""
        # Normal-only companions ("frame_00003_normals") move no vertex.
        if not name.startswith("frame_") or not name[6:].isdigit() or "POSITION" not in t:
            continue
        frames.append((int(name[6:]), base + g.accessor(t["POSITION"])))
    frames.sort(key=lambda kv: kv[0])
    if [k for k, _ in frames] != list(range(len(frames))):
        raise GltfError(f"{path}: morph targets are not frames 0..{len(frames) - 1}")
    times = None
    anims = g.doc.get("animations", [])
    if frames and anims:
        times = g.accessor(anims[0]["samplers"][0]["input"])[:, 0]
    return base, [f for _, f in frames], times
