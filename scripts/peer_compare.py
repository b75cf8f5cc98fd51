"""Relief against Blender's Subdivision Surface + Displace modifiers on the
same job, in the same command: Suzanne (968 triangles) and a 16-bit height
map to ~1.5M triangles (subdivision level 5), written as binary PLY.

    .venv-bpy/bin/python scripts/peer_compare.py [RUNS]

Relief runs three ways: in its default error mode at a tolerance found to
give Blender's triangle count within 5%, with --budget set to that count,
and in the seed's derivative mode at a tolerance found the same way; then
in uniform subdivision at levels 5 and 6 (991 232 and 3 964 928
triangles: no level gives Blender's count, so triangles per second).
Prints medians and ratios: in-process (Blender's modifier evaluation
against Relief's pipeline, cold from a fresh process's --report stages,
and warm as Blender's evaluations are timed: runs in one process that
keeps freed memory, `relief bench pipeline --warm`, reduced by Blender's
statistic for the job; Blender's evaluation makes no normals of its
result until asked, where Relief's pipeline makes its output's, so
Blender is also timed with its result's vertex normals) and whole
process (start to the written file).

Then a larger job: Blender one level finer (~5.9M triangles) against
Relief's uniform levels 6 and 7, which bracket its count, per triangle.

Then subdivision alone, five times 1-to-4 (991 232 triangles): libigl's
`upsample` and Open3D's `subdivide_midpoint` in process
(scripts/peer_subdivide.py), against Relief's uniform mode at level 5, its
subdivision stages and its whole pipeline (which also displaces and makes
normals). Run by scripts/peer_blender.sh.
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
relief = os.path.join(root, "target/dist/relief")
python = sys.executable
out = tempfile.mkdtemp()
strength, level = "0.05", "5"


def blender(evaluations, levels=level):
    """Blender's job with `evaluations` timed modifier evaluations before
    the export. The whole process is timed with none: the export evaluates
    the modifiers itself, as it does for a user (each evaluation timed
    before it adds ~0.5 s, which the whole-process figure must not count)."""
    t0 = time.perf_counter()
    line = subprocess.run(
        [python, os.path.join(root, "scripts/peer_blender.py"), mesh, height, levels, strength, f"{out}/blender.ply",
         str(evaluations)],
        check=True, capture_output=True, text=True,
    ).stdout.strip().splitlines()[-1]
    result = json.loads(line)
    result["process_seconds"] = time.perf_counter() - t0
    return result


def relief_run(flags, threads=None):
    args = [relief] + (["--threads", str(threads)] if threads else [])
    args += ["displace", mesh, "--map", height, "--strength", strength] + flags
    args += ["-o", f"{out}/relief.ply", "--report", f"{out}/report.json", "-q"]
    t0 = time.perf_counter()
    subprocess.run(args, check=True)
    seconds = time.perf_counter() - t0
    report = json.load(open(f"{out}/report.json"))
    io = {"read mesh", "read map", "write"}
    pipeline = sum(v for k, v in report["stages"].items() if k not in io)
    subdivision = sum(report["stages"].get(k, 0.0) for k in ("prepare", "edges", "refine", "balance", "subdivide"))
    return {"triangles": report["output_triangles"], "pipeline_seconds": pipeline, "process_seconds": seconds,
            "subdivision_seconds": subdivision}


def relief_warm(flags, evaluations, pick):
    """Relief's pipeline as Blender's modifiers are timed: `evaluations`
    runs in one process that keeps freed memory for the next (`relief bench
    pipeline --warm`), reduced by `pick` (Blender's statistic for the job:
    the median of three, or the faster of two)."""
    args = [relief, "bench", "pipeline", mesh, "--map", height, "--strength", strength] + flags
    args += ["--runs", str(evaluations), "--warm", "--json"]
    report = json.loads(subprocess.run(args, check=True, capture_output=True, text=True).stdout)
    return pick(report["seconds"])


def subdivision_peers(runs):
    """Per library of scripts/peer_subdivide.py: triangles and the median
    of `runs` in-process runs."""
    line = subprocess.run(
        [python, os.path.join(root, "scripts/peer_subdivide.py"), mesh, level, str(runs)],
        check=True, capture_output=True, text=True,
    ).stdout.strip().splitlines()[-1]
    return {name: (r["triangles"], statistics.median(r["seconds"])) for name, r in json.loads(line).items()}


def tolerance_for(target, start, flags=()):
    """The tolerance giving `target` triangles within 5%: the count goes
    about as 1 / tolerance, so a few corrections land there."""
    tolerance = start
    for _ in range(12):
        got = relief_run(list(flags) + ["--tolerance", f"{tolerance:.6g}"])["triangles"]
        if abs(got - target) <= 0.05 * target:
            break
        tolerance *= got / target
    return f"{tolerance:.6g}"


first = blender(1)
target = first["triangles"]
derivative = ["--refine", "derivative"]
modes = {
    "error": ["--tolerance", tolerance_for(target, 1e-4)],
    "budget": ["--budget", str(target)],
    # The seed's own split test (largest derivative times area).
    "derivative": derivative + ["--tolerance", tolerance_for(target, 0.02, derivative)],
}
b_eval, b_norm, b_proc = [], [], []
r_pipe = {m: [] for m in modes}
r_warm = {m: [] for m in modes}
r_proc = {m: [] for m in modes}
r_tris = {}
uniform = ["--refine", "uniform", "--max-level", level]
uniform6 = ["--refine", "uniform", "--max-level", str(int(level) + 1)]
peers, u_sub, u_pipe, u_proc, u1_sub, u1_pipe, u6_pipe, u6_proc = {}, [], [], [], [], [], [], []
u_warm, u6_warm = [], []
for _ in range(runs):
    timed = blender(3)
    b_eval.append(statistics.median(timed["evaluate_seconds"]))
    b_norm.append(statistics.median(map(sum, zip(timed["evaluate_seconds"], timed["normal_seconds"]))))
    b_proc.append(blender(0)["process_seconds"])
    for m, flags in modes.items():
        r = relief_run(flags)
        r_pipe[m].append(r["pipeline_seconds"])
        r_proc[m].append(r["process_seconds"])
        r_tris[m] = r["triangles"]
        r_warm[m].append(relief_warm(flags, 3, statistics.median))
    u_warm.append(relief_warm(uniform, 3, statistics.median))
    u6_warm.append(relief_warm(uniform6, 3, statistics.median))
    for name, (n, seconds) in subdivision_peers(3).items():
        peers.setdefault(name, (n, []))[1].append(seconds)
    r = relief_run(uniform)
    u_tris = r["triangles"]
    u_sub.append(r["subdivision_seconds"])
    u_pipe.append(r["pipeline_seconds"])
    u_proc.append(r["process_seconds"])
    r = relief_run(uniform6)
    u6_tris = r["triangles"]
    u6_pipe.append(r["pipeline_seconds"])
    u6_proc.append(r["process_seconds"])
    # The peers' subdivision runs on one core.
    r = relief_run(uniform, threads=1)
    u1_sub.append(r["subdivision_seconds"])
    u1_pipe.append(r["pipeline_seconds"])
med = statistics.median
version = subprocess.run([python, "-c", "import bpy; print(bpy.app.version_string)"], capture_output=True, text=True)
print(f"date: {time.strftime('%Y-%m-%d')}, machine: {os.cpu_count()} cores ({platform.machine()}), Blender {version.stdout.strip()}")
print(f"job: Suzanne (968 triangles) + 16-bit DEM map, strength {strength}, Blender Subdivision Surface level {level} + Displace "
      f"-> {target} triangles")
print(f"Blender: modifiers {med(b_eval):.3f} s in process ({target / med(b_eval) / 1e6:.2f} M tris/s; the median of "
      f"three evaluations in one process), with the result's vertex normals (which Relief's pipeline makes) "
      f"{med(b_norm):.3f} s ({target / med(b_norm) / 1e6:.2f} M tris/s); whole process to binary PLY {med(b_proc):.3f} s")
print("Relief's pipeline: cold, a fresh process's (--report's stages less reading and writing); warm, as Blender's "
      "modifiers are timed (bench pipeline --warm: the median of three runs in one process)")
for m, flags in modes.items():
    n = r_tris[m]
    print(f"Relief {' '.join(flags)} -> {n} triangles ({100 * n / target:.1f}%): pipeline cold {med(r_pipe[m]):.3f} s "
          f"({n / med(r_pipe[m]) / 1e6:.2f} M tris/s, {med(b_eval) / med(r_pipe[m]):.2f}x Blender's modifiers), "
          f"warm {med(r_warm[m]):.3f} s ({med(b_eval) / med(r_warm[m]):.2f}x; {med(b_norm) / med(r_warm[m]):.2f}x with "
          f"Blender's normals), "
          f"whole process {med(r_proc[m]):.3f} s ({med(b_proc) / med(r_proc[m]):.2f}x Blender's)")
# Uniform subdivision makes 4^level triangles per triangle, Blender's
# Catmull-Clark 1.5x as many at its level: no level matches its count, so
# these compare triangles per second (the job one level finer is above
# 2M triangles).
b_rate, b_norm_rate, b_proc_rate = target / med(b_eval), target / med(b_norm), target / med(b_proc)
for flags, n, pipe, warm, proc in [(uniform, u_tris, u_pipe, u_warm, u_proc),
                                   (uniform6, u6_tris, u6_pipe, u6_warm, u6_proc)]:
    rate, warm_rate, proc_rate = n / med(pipe), n / med(warm), n / med(proc)
    print(f"Relief {' '.join(flags)} -> {n} triangles: pipeline cold {med(pipe):.3f} s ({rate / 1e6:.2f} M tris/s, "
          f"{rate / b_rate:.2f}x Blender's modifiers per triangle), warm {med(warm):.3f} s ({warm_rate / 1e6:.2f} M tris/s, "
          f"{warm_rate / b_rate:.2f}x; {warm_rate / b_norm_rate:.2f}x with Blender's normals), whole process {med(proc):.3f} s "
          f"({proc_rate / 1e6:.2f} M tris/s, {proc_rate / b_proc_rate:.2f}x Blender's whole process per triangle)")
print(f"(medians of {runs} runs, interleaved)")

# A larger job, for throughput at film-like sizes: Blender one level finer
# (~5.9M triangles; two warm evaluations, once), against Relief's uniform
# levels 6 and 7 (3 964 928 and 15 859 712 triangles), which bracket its
# count: per triangle, medians of 3 runs.
large = str(int(level) + 1)
uniform7 = ["--refine", "uniform", "--max-level", str(int(level) + 2)]
large_runs = {tuple(uniform6): [], tuple(uniform7): []}
large_warm = {flags: [] for flags in large_runs}
large_tris = {}
for _ in range(3):
    for flags in large_runs:
        r = relief_run(list(flags))
        large_runs[flags].append(r["pipeline_seconds"])
        large_tris[flags] = r["triangles"]
        large_warm[flags].append(relief_warm(list(flags), 2, min))
# Blender's after Relief's: right after Blender's level-6 run, Relief's
# level 6 took 0.245 s against 0.186 s in the main loop, most likely
# because this virtual machine hands freed memory back to its host and
# the next process's fresh pages must be backed again.
big = blender(2, large)
big_tris, big_eval = big["triangles"], min(big["evaluate_seconds"])
big_norm = min(map(sum, zip(big["evaluate_seconds"], big["normal_seconds"])))
print(f"Blender level {large}: {big_tris} triangles, modifiers {big_eval:.3f} s in process "
      f"({big_tris / big_eval / 1e6:.2f} M tris/s; the faster of two warm evaluations), with the result's vertex "
      f"normals {big_norm:.3f} s ({big_tris / big_norm / 1e6:.2f} M tris/s)")
for flags, seconds in large_runs.items():
    n, rate = large_tris[flags], large_tris[flags] / med(seconds)
    warm = med(large_warm[flags])
    print(f"Relief {' '.join(flags)} -> {n} triangles: pipeline cold {med(seconds):.3f} s ({rate / 1e6:.2f} M tris/s, "
          f"{rate / (big_tris / big_eval):.2f}x Blender's level-{large} modifiers per triangle), warm (the faster of "
          f"two runs in one process, as Blender's) {warm:.3f} s ({n / warm / 1e6:.2f} M tris/s, "
          f"{n / warm / (big_tris / big_eval):.2f}x; {n / warm / (big_tris / big_norm):.2f}x with Blender's normals)")
print(f"subdivision alone, Suzanne {level} times 1-to-4, in process:")
for name, (n, seconds) in peers.items():
    print(f"  {name}: {n} triangles in {med(seconds):.3f} s ({n / med(seconds) / 1e6:.2f} M tris/s)")
print(f"  Relief {' '.join(uniform)}: {u_tris} triangles, subdivision stages {med(u_sub):.3f} s "
      f"({u_tris / med(u_sub) / 1e6:.2f} M tris/s), whole pipeline with displacement and normals {med(u_pipe):.3f} s "
      f"({u_tris / med(u_pipe) / 1e6:.2f} M tris/s)")
print(f"  the same, --threads 1: subdivision stages {med(u1_sub):.3f} s ({u_tris / med(u1_sub) / 1e6:.2f} M tris/s), "
      f"whole pipeline {med(u1_pipe):.3f} s ({u_tris / med(u1_pipe) / 1e6:.2f} M tris/s)")
