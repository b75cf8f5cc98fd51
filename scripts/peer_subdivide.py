"""Plain midpoint subdivision by other libraries, timed in process: libigl's
`upsample` and Open3D's `subdivide_midpoint`, each `LEVELS` times 1-to-4 on
a mesh (no displacement, no normals: subdivision alone).

    python scripts/peer_subdivide.py MESH.obj LEVELS RUNS

Prints one JSON line: per library, the output triangle count and the
seconds of each run. A library that does not import is left out (Open3D
needs the system's libusb-1.0). Run by scripts/peer_compare.py.
"""

import json
import sys
import time

mesh_path, levels, runs = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
result = {}

try:
    import igl

    v, f = igl.read_triangle_mesh(mesh_path)
    seconds = []
    for _ in range(runs):
        t0 = time.perf_counter()
        _, faces = igl.upsample(v, f, levels)
        seconds.append(time.perf_counter() - t0)
    result["libigl upsample"] = {"triangles": len(faces), "seconds": seconds}
except ImportError as e:
    print(f"libigl left out: {e}", file=sys.stderr)

try:
    import igl
    import open3d as o3d

    v, f = igl.read_triangle_mesh(mesh_path)
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f))
    seconds = []
    for _ in range(runs):
        t0 = time.perf_counter()
        out = mesh.subdivide_midpoint(number_of_iterations=levels)
        seconds.append(time.perf_counter() - t0)
    result["Open3D subdivide_midpoint"] = {"triangles": len(out.triangles), "seconds": seconds}
except ImportError as e:
    print(f"Open3D left out: {e}", file=sys.stderr)

print(json.dumps(result))
