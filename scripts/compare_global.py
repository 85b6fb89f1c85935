#!/usr/bin/env python3
"""Whole shapes from any initial orientation: `pnlk register --search auto` (and with
`--refine icp`) against Open3D's FPFH + RANSAC + point-to-plane ICP and Open3D's
point-to-plane ICP alone, on the same 1000-point pairs, in one run.

Needs a release build of pnlk (cargo build --release) and Open3D in a throwaway virtual
environment (it is not a dependency of pnlk):

    python3 -m venv /tmp/o3d && /tmp/o3d/bin/pip install open3d
    /tmp/o3d/bin/python scripts/compare_global.py MESH [MESH ...]

For each mesh, angle and trial: the template is 1000 points sampled from the surface (both
samples moved so that its centroid is the origin), the source 1000 points of an independent
10 000-point sample, turned by the angle about a random axis and shifted by U[0, 0.3]³ × the
template's extent (`pnlk perturb`). Success: rotation
error < 5° and translation error < 0.01 of the template's extent; and, judging symmetric
shapes fairly, ADD-S < 0.02 of the extent (as `pnlk eval`). pnlk's time is the
library's own (`elapsed_ms` of its JSON: no process start, no file reading); Open3D's is
measured around its calls, normals and features included. Medians over all pairs.
"""
import argparse, json, os, statistics, subprocess, tempfile, time

import numpy as np
import open3d as o3d

here = os.path.dirname(os.path.abspath(__file__))
pnlk = os.path.join(here, "..", "target", "release", "pnlk")


def run(*args, binary=None):
    return subprocess.run([binary or pnlk, *args], check=True, capture_output=True, text=True).stdout


def rotation_deg(a, b):
    r = a[:3, :3].T @ b[:3, :3]
    return float(np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))))


def add_s(source, g, gt):
    """The mean distance from each source point moved by `g` to the nearest source point moved
    by the truth `gt` (symmetric solutions cost nothing)."""
    moved = source @ g[:3, :3].T + g[:3, 3]
    truth = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(source @ gt[:3, :3].T + gt[:3, 3]))
    tree = o3d.geometry.KDTreeFlann(truth)
    return float(np.mean([np.sqrt(tree.search_knn_vector_3d(p, 1)[2][0]) for p in moved]))


def fpfh_ransac_icp(s, t, extent):
    """Open3D's global registration pipeline (its tutorial's settings, scaled to the shape)."""
    voxel = 0.03 * extent
    start = time.perf_counter()
    feats = []
    for c in (s, t):
        c.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
        feats.append(
            o3d.pipelines.registration.compute_fpfh_feature(
                c, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100)
            )
        )
    dist = 1.5 * voxel
    reg = o3d.pipelines.registration
    g = reg.registration_ransac_based_on_feature_matching(
        s, t, feats[0], feats[1], True, dist,
        reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(dist)],
        reg.RANSACConvergenceCriteria(100000, 0.999),
    )
    r = reg.registration_icp(s, t, dist, g.transformation, reg.TransformationEstimationPointToPlane())
    return r.transformation, time.perf_counter() - start


def icp_plane(s, t, extent):
    start = time.perf_counter()
    s.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(20))
    t.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(20))
    init = np.eye(4)
    init[:3, 3] = np.asarray(t.points).mean(0) - np.asarray(s.points).mean(0)
    reg = o3d.pipelines.registration
    r = reg.registration_icp(s, t, 0.1 * extent, init, reg.TransformationEstimationPointToPlane(),
                             reg.ICPConvergenceCriteria(max_iteration=50))
    return r.transformation, time.perf_counter() - start


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("meshes", nargs="+")
    ap.add_argument("--angles", default="0,30,60,90,120,150,180")
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--baseline", metavar="PNLK", help="another pnlk binary (say an older build): its "
                    "--search auto and --search off rows too, on the same pairs")
    ap.add_argument("--pnlk-args", default="", help="extra flags for this build's pnlk rows (say "
                    "'--lk-frames 3'; the baseline's rows run without them)")
    ap.add_argument("--misses", action="store_true", help="print each pair a pnlk row misses by 5° / 0.01 "
                    "(mesh, angle, trial, rotation and translation errors)")
    a = ap.parse_args()
    tmp = tempfile.mkdtemp()
    angles = [float(x) for x in a.angles.split(",")]
    own = a.pnlk_args.split()
    runs = [("pnlk --search auto", None, own), ("pnlk --search auto --refine icp", None, ["--refine", "icp", *own]),
            ("pnlk --search off", None, ["--search", "off", *own])]
    if a.baseline:
        runs += [("baseline --search auto", a.baseline, []), ("baseline --search off", a.baseline, ["--search", "off"])]
    methods = [m for m, _, _ in runs] + ["Open3D FPFH + RANSAC + ICP", "Open3D ICP point-to-plane"]
    ok = {(m, ang): [] for m in methods for ang in angles}
    ok_s = {(m, ang): [] for m in methods for ang in angles}
    secs = {m: [] for m in methods}
    secs_near = {m: [] for m in methods}
    for mi, mesh in enumerate(a.meshes):
        tpl = os.path.join(tmp, f"t{mi}.ply")
        dense = os.path.join(tmp, f"d{mi}.ply")
        run("sample", mesh, "-n", "1000", "--out", tpl, "--seed", str(a.seed))
        run("sample", mesh, "-n", "10000", "--out", dense, "--seed", str(a.seed + 1))
        t_pts = np.asarray(o3d.io.read_point_cloud(tpl).points)
        extent = float((t_pts.max(0) - t_pts.min(0)).max())
        # Both samples moved so that the template's centroid is the origin, as `pnlk eval`
        # centres its shapes: a mesh stored far from its origin (ModelNet's stool lies 1.4
        # extents away) would otherwise turn a 1° rotation error into a translation error of
        # 0.024 of the extent, though the points lie as close (its ADD-S 0.003).
        centre = t_pts.mean(0)
        for f in (tpl, dense):
            c = o3d.io.read_point_cloud(f)
            c.translate(-centre)
            o3d.io.write_point_cloud(f, c)
        for ang in angles:
            for k in range(a.trials):
                src = os.path.join(tmp, "s.ply")
                seed = a.seed * 1000 + mi * 100 + int(ang) * 7 + k
                truth = json.loads(run("perturb", dense, "--angle", str(ang), "--seed", str(seed), "--out", src,
                                       "--max-translation", str(0.3 * extent), "--resample", "1000"))
                gt = np.array(truth["transform"])
                src_pts = np.asarray(o3d.io.read_point_cloud(src).points)

                def judge(m, g, seconds):
                    good = rotation_deg(g, gt) < 5 and np.linalg.norm(g[:3, 3] - gt[:3, 3]) < 0.01 * extent
                    ok[(m, ang)].append(good)
                    ok_s[(m, ang)].append(add_s(src_pts, g, gt) < 0.02 * extent)
                    secs[m].append(seconds)
                    if ang <= 60:
                        secs_near[m].append(seconds)

                for m, binary, extra in runs:
                    r = json.loads(run("register", src, tpl, "--json", "--overlap", "off", *extra, binary=binary))
                    g = np.array(r["transform"])
                    judge(m, g, r["elapsed_ms"] / 1e3)
                    if a.misses and not ok[(m, ang)][-1]:
                        print(f"miss: {m}, {os.path.basename(mesh)} at {ang:.0f}° (trial {k}): "
                              f"{rotation_deg(g, gt):.2f}°, translation "
                              f"{np.linalg.norm(g[:3, 3] - gt[:3, 3]) / extent:.4f}", flush=True)
                s = o3d.io.read_point_cloud(src)
                t = o3d.io.read_point_cloud(tpl)
                g, sec = fpfh_ransac_icp(s, t, extent)
                judge("Open3D FPFH + RANSAC + ICP", g, sec)
                s = o3d.io.read_point_cloud(src)
                t = o3d.io.read_point_cloud(tpl)
                g, sec = icp_plane(s, t, extent)
                judge("Open3D ICP point-to-plane", g, sec)
    n = len(a.meshes) * a.trials
    print(f"{len(a.meshes)} meshes × {a.trials} trials = {n} pairs per angle, 1000 points each; success = rotation < 5° and translation < 0.01 of the extent")
    print("| method | " + " | ".join(f"{x:.0f}°" for x in angles) + " | median time | median time to 60° |")
    print("|---" * (len(angles) + 3) + "|")
    for m in methods:
        cells = [f"{100 * sum(ok[(m, x)]) / len(ok[(m, x)]):.0f}%" for x in angles]
        print(f"| {m} | " + " | ".join(cells) + f" | {1e3 * statistics.median(secs[m]):.1f} ms | {1e3 * statistics.median(secs_near[m]) if secs_near[m] else float('nan'):.1f} ms |")
    print("\nSuccess by ADD-S < 0.02 of the extent (symmetric solutions count):")
    print("| method | " + " | ".join(f"{x:.0f}°" for x in angles) + " |")
    print("|---" * (len(angles) + 1) + "|")
    for m in methods:
        cells = [f"{100 * sum(ok_s[(m, x)]) / len(ok_s[(m, x)]):.0f}%" for x in angles]
        print(f"| {m} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
