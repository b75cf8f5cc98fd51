"""Relief against Blender's Subdivision Surface + Displace modifiers on the
same job, in the same command: Suzanne (968 triangles) and a 16-bit height
map to ~1.5M triangles (subdivision level 5), written as binary PLY.

    .venv-bpy/bin/python scripts/peer_compare.py [RUNS]

Relief gets the triangle count Blender makes (--budget), so the outputs
match within 1%. Prints medians and ratios: in-process (Blender's modifier
evaluation against Relief's pipeline stages, from --report) and whole
process (start to the written file). Run by scripts/peer_blender.sh.
"""

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

runs = int(sys.argv[1]) if len(sys.argv) > 1 else 5
root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
mesh = os.path.join(root, "crates/relief-cli/tests/data/suzanne/suzanne_blender_tri.obj")
height = os.path.join(root, "crates/relief/tests/data/dem_jacksboro_u16.png")
relief = os.path.join(root, "target/release/relief")
python = sys.executable
out = tempfile.mkdtemp()
strength, level = "0.05", "5"


def blender():
    t0 = time.perf_counter()
    line = subprocess.run(
        [python, os.path.join(root, "scripts/peer_blender.py"), mesh, height, level, strength, f"{out}/blender.ply", "3"],
        check=True, capture_output=True, text=True,
    ).stdout.strip().splitlines()[-1]
    result = json.loads(line)
    result["process_seconds"] = time.perf_counter() - t0
    return result


def relief_run(triangles, threads=None):
    args = [relief] + (["--threads", str(threads)] if threads else [])
    args += ["displace", mesh, "--map", height, "--strength", strength, "--budget", str(triangles),
             "-o", f"{out}/relief.ply", "--report", f"{out}/report.json", "-q"]
    t0 = time.perf_counter()
    subprocess.run(args, check=True)
    seconds = time.perf_counter() - t0
    report = json.load(open(f"{out}/report.json"))
    io = {"read mesh", "read map", "write"}
    pipeline = sum(v for k, v in report["stages"].items() if k not in io)
    return {"triangles": report["output_triangles"], "pipeline_seconds": pipeline, "process_seconds": seconds}


first = blender()
target = first["triangles"]
b_eval, b_proc, r_pipe, r_proc = [], [], [], []
for _ in range(runs):
    b = blender()
    b_eval.append(statistics.median(b["evaluate_seconds"]))
    b_proc.append(b["process_seconds"])
    r = relief_run(target)
    r_pipe.append(r["pipeline_seconds"])
    r_proc.append(r["process_seconds"])
med = statistics.median
print(f"date: {time.strftime('%Y-%m-%d')}, machine: {os.cpu_count()} cores, {platform.processor() or platform.machine()}, "
      f"Blender {json.loads(subprocess.run([python, '-c', 'import bpy, json; print(json.dumps(bpy.app.version_string))'], capture_output=True, text=True).stdout)}")
print(f"job: Suzanne 968 triangles + 16-bit DEM map, strength {strength}; Blender level {level} -> {target} triangles, "
      f"Relief --budget {target} -> {r['triangles']} triangles ({100 * r['triangles'] / target:.2f}%)")
print(f"in-process: Blender modifiers {med(b_eval):.3f} s ({target / med(b_eval) / 1e6:.2f} M tris/s), "
      f"Relief pipeline {med(r_pipe):.3f} s ({r['triangles'] / med(r_pipe) / 1e6:.2f} M tris/s): {med(b_eval) / med(r_pipe):.2f}x")
print(f"whole process (to binary PLY): Blender {med(b_proc):.3f} s, Relief {med(r_proc):.3f} s: {med(b_proc) / med(r_proc):.2f}x")
print(f"(medians of {runs} runs, interleaved)")
