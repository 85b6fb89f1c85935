#!/usr/bin/env python3
"""Partial scans onto whole shapes (the paper's Section 4.3): the peers on the very pairs of
`pnlk eval partial`, side by side with pnlk's rows from the same run.

`pnlk eval partial --save-pairs` writes every pair it registers (the scan, the model, where the
sensor was, the true transform) to OUT/pairs/; this script registers each with Open3D's
point-to-plane ICP and small_gicp's GICP (both from the centroid alignment, as pnlk's
two-cloud ICP row starts) and with Open3D's FPFH + RANSAC + point-to-plane ICP (global, no
start), and prints per group the success by 5° / 0.01 at each angle beside pnlk's methods read
from OUT/trials.csv. Open3D's RANSAC draws differ from run to run (seeded or not: its
threads), so that row varies by a few pairs. The peers are not dependencies of pnlk: use a
throwaway virtual environment.

    cargo build --release
    target/release/pnlk eval partial --trials 20 --shapes 2 \
        --data procedural modelnet40=../shared/data/modelnet --model partial --save-pairs --out runs/partial
    python3 -m venv /tmp/peers && /tmp/peers/bin/pip install open3d small_gicp numpy
    /tmp/peers/bin/python scripts/compare_partial.py runs/partial

Open3D needs libusb-1.0 on Linux (Debian: `apt-get install libusb-1.0-0`).
"""
import argparse, csv, os, statistics, sys, time
from collections import defaultdict

import numpy as np
import open3d as o3d
import small_gicp

import compare_global  # this folder: the whole-shape comparison, whose helpers these reuse

GROUPS = ["unseen", "modelnet40 seen", "modelnet40 unseen", "seen"]
# pnlk's test pairs: shapes and categories training never saw, and ModelNet (the paper's).
TEST_GROUPS = GROUPS[:3]


def cloud(points):
    c = o3d.geometry.PointCloud()
    c.points = o3d.utility.Vector3dVector(points)
    return c


def centroid_start(scan, model):
    g = np.eye(4)
    g[:3, 3] = model.mean(0) - scan.mean(0)
    return g


def icp_plane(scan, model, extent):
    s, t = cloud(scan), cloud(model)
    t.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(20))
    reg = o3d.pipelines.registration
    r = reg.registration_icp(s, t, 0.1 * extent, centroid_start(scan, model),
                             reg.TransformationEstimationPointToPlane(),
                             reg.ICPConvergenceCriteria(max_iteration=50))
    return np.asarray(r.transformation)


def gicp(scan, model, extent):
    # A downsampling finer than the points' spacing keeps them all.
    r = small_gicp.align(model, scan, centroid_start(scan, model), registration_type="GICP",
                         downsampling_resolution=0.002 * extent, max_correspondence_distance=0.1 * extent,
                         num_threads=1, max_iterations=50)
    return np.asarray(r.T_target_source)


def fpfh_ransac_icp(scan, model, extent):
    """Open3D's global registration pipeline, as scripts/compare_global.py runs it."""
    return np.asarray(compare_global.fpfh_ransac_icp(cloud(scan), cloud(model), extent)[0])


PEERS = [
    ("Open3D ICP point-to-plane", icp_plane),
    ("small_gicp GICP", gicp),
    ("Open3D FPFH + RANSAC + ICP", fpfh_ransac_icp),
]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", help="the folder of `pnlk eval partial --save-pairs --out OUT`")
    ap.add_argument("--max-rotation-deg", type=float, default=5.0)
    ap.add_argument("--max-translation", type=float, default=0.01, help="unit box, as pnlk eval")
    a = ap.parse_args()
    pairs_csv = os.path.join(a.out, "pairs", "pairs.csv")
    if not os.path.isfile(pairs_csv):
        sys.exit(f"{pairs_csv} is missing: run `pnlk eval partial --save-pairs --out {a.out}` first")
    ok = defaultdict(list)  # (method, group, angle) -> [success]
    secs = defaultdict(list)
    angles = set()
    with open(pairs_csv) as f:
        rows = list(csv.DictReader(f))
    for i, p in enumerate(rows):
        scan = np.asarray(o3d.io.read_point_cloud(os.path.join(a.out, "pairs", p["scan"])).points)
        model = np.asarray(o3d.io.read_point_cloud(os.path.join(a.out, "pairs", p["model"])).points)
        truth = np.eye(4)
        truth[:3] = np.array([float(p[k]) for k in
                              ["r00", "r01", "r02", "t0", "r10", "r11", "r12", "t1", "r20", "r21", "r22", "t2"]]
                             ).reshape(3, 4)
        extent = float((model.max(0) - model.min(0)).max())
        key = (p["group"], float(p["angle_deg"]))
        angles.add(key[1])
        for name, method in PEERS:
            start = time.perf_counter()
            g = method(scan, model, extent)
            secs[name].append(time.perf_counter() - start)
            good = (compare_global.rotation_deg(g, truth) < a.max_rotation_deg
                    and np.linalg.norm(g[:3, 3] - truth[:3, 3]) < a.max_translation)
            ok[(name,) + key].append(good)
        if sys.stderr.isatty():
            print(f"\r{i + 1}/{len(rows)} pairs", end="", file=sys.stderr)
    if sys.stderr.isatty():
        print(file=sys.stderr)
    pnlk_methods = []
    with open(os.path.join(a.out, "trials.csv")) as f:
        for r in csv.DictReader(f):
            m = r["method"]
            if m not in pnlk_methods:
                pnlk_methods.append(m)
            ok[(m, r["group"], float(r["angle_deg"]))].append(r["success"] == "1")
            secs[m].append(float(r["seconds"]))
    angles = sorted(angles)
    groups = [g for g in GROUPS if any((PEERS[0][0], g, x) in ok for x in angles)]
    methods = pnlk_methods + [n for n, _ in PEERS]
    print(f"Success (rotation < {a.max_rotation_deg}°, translation < {a.max_translation}) per initial angle "
          + "/".join(f"{x:g}°" for x in angles) + f", {len(rows)} pairs from {a.out}:\n")
    print("| method | " + " | ".join(groups) + " | test pairs placed | median s |")
    print("|---|" + "---|" * (len(groups) + 2))
    for m in methods:
        cells = []
        for g in groups:
            cells.append("/".join(
                f"{100 * sum(ok[(m, g, x)]) / len(ok[(m, g, x)]):.0f}" if ok[(m, g, x)] else "–" for x in angles))
        test = [s for g in groups if g in TEST_GROUPS for x in angles for s in ok[(m, g, x)]]
        print(f"| {m} | " + " | ".join(cells) + f" | {sum(test)} of {len(test)} | {statistics.median(secs[m]):.3f} |")


if __name__ == "__main__":
    main()
