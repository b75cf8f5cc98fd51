"""Blender's way of doing Relief's job, timed: Subdivision Surface + Displace
modifiers on a mesh with a 16-bit height map, then a binary PLY export.

    python scripts/peer_blender.py MESH.obj MAP.png LEVELS STRENGTH OUT.ply RUNS

Prints one JSON line: the triangle count, the modifier evaluation's seconds
(each run), the seconds Blender then takes to make the result's vertex
normals (which it makes only when asked, as its PLY export does; Relief's
pipeline makes its output's), and the whole script's seconds from its
first line.
Run by scripts/peer_blender.sh.
"""

import json
import sys
import time

started = time.perf_counter()

import bpy  # noqa: E402

mesh_path, map_path, levels, strength, out_path, runs = sys.argv[1:7]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.obj_import(filepath=mesh_path)
obj = bpy.context.scene.objects[0]
bpy.context.view_layer.objects.active = obj

image = bpy.data.images.load(map_path)
texture = bpy.data.textures.new("height", type="IMAGE")
texture.image = image
texture.extension = "REPEAT"

subsurf = obj.modifiers.new("subsurf", "SUBSURF")
subsurf.levels = int(levels)
subsurf.render_levels = int(levels)
# Catmull-Clark, the modifier's default: what a Blender user gets.
displace = obj.modifiers.new("displace", "DISPLACE")
displace.texture = texture
displace.texture_coords = "UV"
displace.strength = float(strength)
displace.mid_level = 0.5

seconds, normal_seconds = [], []
triangles = 0
for _ in range(int(runs)):
    obj.data.update()  # invalidate the evaluated mesh
    t0 = time.perf_counter()
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    result = evaluated.to_mesh()
    result.calc_loop_triangles()
    seconds.append(time.perf_counter() - t0)
    t1 = time.perf_counter()
    # One normal read makes them all (they are computed on first use).
    _ = result.vertex_normals[0].vector
    normal_seconds.append(time.perf_counter() - t1)
    triangles = len(result.loop_triangles)
    evaluated.to_mesh_clear()

bpy.ops.wm.ply_export(filepath=out_path, ascii_format=False, apply_modifiers=True, export_uv=True, export_normals=True)
print(json.dumps({"triangles": triangles, "evaluate_seconds": seconds, "normal_seconds": normal_seconds,
                  "whole_seconds": time.perf_counter() - started}))
