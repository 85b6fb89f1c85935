#!/usr/bin/env python3
"""Times pnlk's ICP against Open3D's registration_icp on the same pairs, in one run.

Needs a release build of pnlk (cargo build --release) and Open3D in a throwaway virtual
environment (it is not a dependency of pnlk):

    python3 -m venv /tmp/o3d && /tmp/o3d/bin/pip install open3d
    /tmp/o3d/bin/python scripts/compare_open3d.py

For each N the script samples a shape with `pnlk sample`, makes a 20° pair with `pnlk perturb`,
and times both libraries on the same files: point-to-point and point-to-plane, 10 and 50
iterations with early stopping off, every pair used (a correspondence distance larger than
the cloud). Times exclude file reading; both include the kd-tree build. Medians of --repeats.
"""
import argparse, json, os, statistics, subprocess, tempfile, time

import numpy as np
import open3d as o3d

here = os.path.dirname(os.path.abspath(__file__))
pnlk = os.path.join(here, "..", "target", "release", "pnlk")


def run(*args):
    return subprocess.run([pnlk, *args], check=True, capture_output=True, text=True).stdout


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="1000,10000,100000")
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    tmp = tempfile.mkdtemp()
    # A mesh of our own making: pnlk writes an asymmetric assembly via the demo shapes? Use a
    # sphere-free box assembly written as OFF here.
    mesh = os.path.join(tmp, "shape.off")
    with open(mesh, "w") as f:
        # Two boxes and a slab: asymmetric enough for a unique answer.
        boxes = [((0, 0, 0), (1.0, 0.6, 0.08)), ((0.42, -0.22, -0.39), (0.1, 0.1, 0.7)), ((-0.3, 0.1, 0.2), (0.3, 0.2, 0.3))]
        verts, faces = [], []
        for (cx, cy, cz), (sx, sy, sz) in boxes:
            b = len(verts)
            for i in range(8):
                verts.append((cx + (sx / 2 if i & 1 else -sx / 2), cy + (sy / 2 if i & 2 else -sy / 2), cz + (sz / 2 if i & 4 else -sz / 2)))
            for q in [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]:
                faces.append((b + q[0], b + q[1], b + q[2]))
                faces.append((b + q[0], b + q[2], b + q[3]))
        f.write(f"OFF\n{len(verts)} {len(faces)} 0\n")
        f.writelines(f"{x} {y} {z}\n" for x, y, z in verts)
        f.writelines(f"3 {i} {j} {k}\n" for i, j, k in faces)
    rows = []
    for n in [int(s) for s in a.sizes.split(",")]:
        tpl = os.path.join(tmp, f"t{n}.ply")
        src = os.path.join(tmp, f"s{n}.ply")
        run("sample", mesh, "-n", str(n), "--out", tpl, "--seed", "1")
        run("perturb", tpl, "--angle", "20", "--seed", "2", "--out", src, "--max-translation", "0.1", "--resample", str(n))
        s = o3d.io.read_point_cloud(src)
        t = o3d.io.read_point_cloud(tpl)
        for method in ["point-to-point", "point-to-plane"]:
            for iters in [10, 50]:
                est = (o3d.pipelines.registration.TransformationEstimationPointToPoint() if method == "point-to-point"
                       else o3d.pipelines.registration.TransformationEstimationPointToPlane())
                target = t  # both read the template's normals (pnlk sample writes face normals)
                crit = o3d.pipelines.registration.ICPConvergenceCriteria(relative_fitness=0.0, relative_rmse=0.0, max_iteration=iters)
                times = []
                for _ in range(a.repeats):
                    t0 = time.perf_counter()
                    o3d.pipelines.registration.registration_icp(s, target, 10.0, np.eye(4), est, crit)
                    times.append((time.perf_counter() - t0) * 1e3)
                o3d_ms = statistics.median(times)
                ours = []
                for _ in range(a.repeats):
                    out = json.loads(run("icp", src, tpl, "--method", method, "--max-iter", str(iters), "--tolerance=-1", "--json"))
                    ours.append(out["elapsed_ms"])
                pnlk_ms = statistics.median(ours)
                rows.append((n, method, iters, pnlk_ms, o3d_ms))
                print(f"N={n:>7} {method:>14} {iters:>2} it: pnlk {pnlk_ms:9.2f} ms, Open3D {o3d_ms:9.2f} ms, Open3D/pnlk {o3d_ms / pnlk_ms:5.2f}x", flush=True)


if __name__ == "__main__":
    main()
