"""Imports meshes Relief wrote into Blender (the `bpy` module) and prints
the triangle count Blender sees for each, next to the count Relief reports.

    python scripts/blender_import.py OUT.obj OUT.glb OUT.ply ...

Run by scripts/blender_check.sh, which sets up the virtual environment.
"""

import sys

import bpy


def import_file(path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if path.endswith(".obj"):
        bpy.ops.wm.obj_import(filepath=path)
    elif path.endswith(".ply"):
        bpy.ops.wm.ply_import(filepath=path)
    elif path.endswith((".glb", ".gltf")):
        bpy.ops.import_scene.gltf(filepath=path)
    else:
        raise SystemExit(f"{path}: not a format this script imports")
    triangles, vertices, materials = 0, 0, set()
    for obj in bpy.context.scene.objects:
        if obj.type != "MESH":
            continue
        mesh = obj.data
        mesh.calc_loop_triangles()
        triangles += len(mesh.loop_triangles)
        vertices += len(mesh.vertices)
        materials.update(m.name for m in mesh.materials if m)
    return triangles, vertices, sorted(materials)


for path in sys.argv[1:]:
    triangles, vertices, materials = import_file(path)
    print(f"{path}: Blender {bpy.app.version_string} sees {triangles} triangles, {vertices} vertices, materials {materials}")
