# SPDX-License-Identifier: Apache-2.0
"""npt pose transfer for Blender: put the active mesh into the pose of an armature's action or
of another mesh, through the `npt` command line, as shape keys on a copy of the mesh.

The Blender modules are imported in register(), not here, so that `npt_blender.runner` and
`npt_blender.gltf_read` also load in a plain Python (the tests outside Blender use them).
"""

bl_info = {
    "name": "npt pose transfer",
    "author": "npt authors",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "View3D > Sidebar > npt",
    "description": "Neural pose transfer of human meshes with the npt command line",
    "category": "Animation",
}

_MODULES = ("properties", "operators", "panel")


def _modules():
    import importlib

    return [importlib.import_module(f"{__name__}.{m}") for m in _MODULES]


def register():
    try:
        import numpy  # noqa: F401 - checked here to fail with advice rather than a traceback
    except ImportError as e:
        raise ImportError(
            "npt pose transfer needs NumPy, as Blender's glTF add-on does "
            "(Debian/Ubuntu: apt-get install python3-numpy)"
        ) from e
    for m in _modules():
        m.register()


def unregister():
    for m in reversed(_modules()):
        m.unregister()
