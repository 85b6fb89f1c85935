"""pnlk.register / register_many / icp / read: known poses found, the CLI's transforms given."""

from __future__ import annotations

import json
import pickle
import subprocess
import threading
import time

import numpy as np
import pytest

import pnlk
from conftest import apply, chair, pose_error, rigid, save_xyz


def test_register_recovers_a_known_pose(pair):
    source, template, truth = pair
    r = pnlk.register(source, template)
    rot, trans = pose_error(r.transform, truth)
    assert rot < 3.0 and trans < 0.02, (rot, trans)
    assert r.transform.shape == (4, 4) and r.transform.dtype == np.float64
    assert r.iterations > 0 and r.elapsed_ms > 0 and np.isfinite(r.residual)
    assert 0.5 < r.confidence <= 1.0 and r.inlier_fraction > 0.9, r
    assert r.status != "kept-start"
    # float64 and float32 arrays of the same points give the same answer.
    r64 = pnlk.register(source.astype(np.float64), template.astype(np.float64))
    assert np.array_equal(r.transform, r64.transform)


def test_refine_icp_keeps_both_stages_and_improves_the_pose(pair):
    source, template, truth = pair
    r = pnlk.register(source, template, refine="icp")
    lk, icp = r.stages["lk"], r.stages["icp"]
    assert isinstance(lk, pnlk.Registration) and isinstance(icp, pnlk.IcpResult)
    assert np.array_equal(r.transform, icp.transform)
    assert icp.method == "point-to-plane" and 0.9 < icp.fitness <= 1.0
    rot, trans = pose_error(r.transform, truth)
    assert rot < 2.0 and trans < 0.01, (rot, trans)


def cli_json(pnlk_bin, *args):
    out = subprocess.run([pnlk_bin, *map(str, args), "--json"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_transforms_equal_the_clis(pnlk_bin, pair, tmp_path):
    source, template, _ = pair
    s = save_xyz(tmp_path / "s.xyz", source)
    t = save_xyz(tmp_path / "t.xyz", template)
    # The files hold the arrays' values to float32 precision: the arrays give the same.
    from_files = pnlk.register(s, t, points=600, seed=3)
    from_arrays = pnlk.register(
        pnlk.read(s).points, pnlk.read(t).points, points=600, seed=3
    )
    cli = cli_json(pnlk_bin, "register", s, t, "--points", 600, "--seed", 3)
    assert np.abs(from_files.transform - np.array(cli["transform"])).max() < 1e-6
    assert np.abs(from_arrays.transform - from_files.transform).max() < 1e-6
    assert from_files.iterations == cli["iterations"] and from_files.status == cli["status"]

    refined = pnlk.register(s, t, refine="icp", refine_method="point-to-point", seed=1)
    cli = cli_json(
        pnlk_bin, "register", s, t, "--refine", "icp", "--refine-method", "point-to-point",
        "--seed", 1,
    )
    assert np.abs(refined.transform - np.array(cli["transform"])).max() < 1e-6
    assert refined.stages["icp"].iterations == cli["stages"]["icp"]["iterations"]

    icp = pnlk.icp(s, t, method="point-to-point", max_iter=30, init=from_files)
    init = tmp_path / "init.json"
    init.write_text(json.dumps({"transform": from_files.transform.tolist()}))
    cli = cli_json(
        pnlk_bin, "icp", s, t, "--method", "point-to-point", "--max-iter", 30, "--init", init
    )
    assert np.abs(icp.transform - np.array(cli["transform"])).max() < 1e-6
    assert icp.iterations == cli["iterations"]


def test_scan_onto_a_model_equals_the_cli(pnlk_bin, tmp_path):
    # A scan: the half of a chair sample nearer a sensor at the origin (the paper's mean-depth
    # model), in the sensor's frame; the model is the whole chair, 2 units away.
    model = chair(4000, 5)
    to_sensor = rigid([0.2, 1.0, 0.1], 10.0, [0.3, 0.2, 2.0])
    seen = apply(to_sensor, chair(3000, 6))
    depth = np.linalg.norm(seen, axis=1)
    scan = seen[depth < depth.mean()]
    s = save_xyz(tmp_path / "scan.xyz", scan)
    m = save_xyz(tmp_path / "model.xyz", model)
    r = pnlk.register(s, m, scan=True, refine="icp", visibility="mean-depth")
    assert isinstance(r, pnlk.ScanRegistration) and r.passes >= 1 and r.visible > 0
    assert set(r.stages) == {"lk", "icp"}
    cli = cli_json(
        pnlk_bin, "register", s, m, "--scan", "--refine", "icp", "--visibility", "mean-depth"
    )
    assert np.abs(r.transform - np.array(cli["transform"])).max() < 1e-6
    assert r.passes == cli["passes"]
    assert r.searched == cli["searched"]
    rot, trans = pose_error(r.transform, np.linalg.inv(to_sensor))
    assert rot < 5.0 and trans < 0.05, (rot, trans)


def test_scan_to_model_icp_with_turned_starts_equals_the_cli(pnlk_bin, tmp_path):
    # The chair scan of the test above, turned 150°: beyond the visibility passes' basin, so
    # ICP alone stays far off and its turned starts (search="auto") find it.
    model = chair(4000, 5)
    to_sensor = rigid([0.2, 1.0, 0.1], 150.0, [0.3, 0.2, 2.0])
    seen = apply(to_sensor, chair(3000, 6))
    depth = np.linalg.norm(seen, axis=1)
    s = save_xyz(tmp_path / "scan.xyz", seen[depth < depth.mean()])
    m = save_xyz(tmp_path / "model.xyz", model)
    flags = dict(method="point-to-plane", trim=0.2, max_iter=3, visibility="mean-depth")
    local = pnlk.icp(s, m, scan=True, **flags)
    found = pnlk.icp(s, m, scan=True, search="auto", **flags)
    assert isinstance(found, pnlk.ScanRegistration) and found.searched and not local.searched
    truth = np.linalg.inv(to_sensor)
    assert pose_error(local.transform, truth)[0] > 20.0
    rot, trans = pose_error(found.transform, truth)
    assert rot < 2.0 and trans < 0.05, (rot, trans)
    cli = cli_json(
        pnlk_bin, "icp", s, m, "--scan", "--search", "auto", "--method", "point-to-plane",
        "--trim", 0.2, "--max-iter", 3, "--visibility", "mean-depth",
    )
    assert np.abs(found.transform - np.array(cli["transform"])).max() < 1e-6
    assert found.passes == cli["passes"] and cli["searched"]
    with pytest.raises(ValueError, match="scan=True"):
        pnlk.icp(s, m, search="auto")


def test_a_registration_that_would_end_worse_keeps_its_start():
    # The source already lies on the template; a loop with a useless Jacobian walks away.
    source, template = chair(1500, 6), chair(1500, 5)
    broken = dict(delta=3.0, max_iter=5, lk_steps="plain", lk_frames=1, points=0)
    away = pnlk.register(source, template, keep_start=False, **broken)
    kept = pnlk.register(source, template, **broken)
    assert away.confidence < kept.confidence, (away, kept)
    assert kept.status == "kept-start" and np.array_equal(kept.transform, np.eye(4))
    icp = pnlk.icp(source, template, init=np.eye(4), max_iter=0)
    assert icp.confidence == pytest.approx(kept.confidence, abs=0.05)


def test_register_many_equals_register_pair_by_pair(pair):
    source, template, _ = pair
    other = (apply(rigid([1, 0, 0], 15, [0, 0, 0.1]), chair(900, 7)), chair(1100, 8))
    pairs = [(source, template), other]
    many = pnlk.register_many(pairs, points=700, seed=2, refine="icp")
    for (s, t), m in zip(pairs, many):
        one = pnlk.register(s, t, points=700, seed=2, refine="icp")
        assert np.abs(one.transform - m.transform).max() < 1e-9
        assert one.stages["lk"].iterations == m.stages["lk"].iterations


def test_read_gives_points_normals_and_faces(tmp_path):
    cube = tmp_path / "cube.off"
    v = [(x, y, z) for x in (0, 1) for y in (0, 1) for z in (0, 1)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    cube.write_text(
        "OFF\n8 6 0\n"
        + "".join(f"{x} {y} {z}\n" for x, y, z in v)
        + "".join("4 " + " ".join(map(str, q)) + "\n" for q in quads)
    )
    d = pnlk.read(cube)
    assert d.format == "off" and d.points.dtype == np.float32
    assert np.array_equal(d.points, np.array(v, dtype=np.float32))
    assert d.faces.shape == (12, 3) and d.faces.dtype == np.uint32 and d.faces.max() == 7
    assert d.normals is None
    xyz = save_xyz(tmp_path / "p.xyz", np.array([[1, 2, 3], [4, 5, 6.5]]))
    assert np.array_equal(pnlk.read(xyz).points, np.array([[1, 2, 3], [4, 5, 6.5]], "f4"))
    assert pnlk.read(xyz).faces is None


def test_results_and_models_pickle(pair, tmp_path):
    source, template, _ = pair
    r = pnlk.register(source, template, refine="icp", trajectory=True)
    back = pickle.loads(pickle.dumps(r))
    assert np.array_equal(back.transform, r.transform)
    assert back.stages["icp"].fitness == r.stages["icp"].fitness
    assert len(back.trajectory) == r.iterations + 1
    model = pickle.loads(pickle.dumps(pnlk.Model.builtin()))
    assert model.pooling == "max"
    assert model.precision == pnlk.Model.builtin().precision in ("bf16", "f32")
    # f32 on request, kept through pickling; it registers as the default does, within
    # bf16's rounding (tests/engine.rs holds the two to 0.3° / 0.003 on other pairs).
    exact = pickle.loads(pickle.dumps(pnlk.Model.builtin(precision="f32")))
    assert exact.precision == "f32"
    rot, trans = pose_error(pnlk.register(source, template, model=exact).transform, r.stages["lk"].transform)
    assert rot < 0.5 and trans < 0.005 * np.ptp(template, axis=0).max(), (rot, trans)
    with pytest.raises(ValueError, match="precision"):
        pnlk.Model.builtin(precision="f16")
    again = pnlk.register(source, template, model=model, refine="icp")
    assert np.array_equal(again.transform, r.transform)
    # A model file written from a model loads back as the same network.
    f = tmp_path / "m.safetensors"
    f.write_bytes(model.to_bytes())
    loaded = pnlk.Model.load(f)
    assert loaded.name == str(f)
    assert np.array_equal(pnlk.register(source, template, model=f).transform, r.stages["lk"].transform)


def test_registration_releases_the_gil(pair):
    # While a registration runs in one thread, Python code in another keeps running.
    source, template, _ = pair
    ticks = 0
    running = threading.Event()
    done = threading.Event()

    def count():
        nonlocal ticks
        running.set()
        while not done.is_set():
            ticks += 1
            time.sleep(0)

    t = threading.Thread(target=count)
    t.start()
    running.wait()
    start = ticks
    pnlk.register(source, template, points=1500)
    during = ticks - start
    done.set()
    t.join()
    assert during > 100, f"the other thread ran {during} times during the registration"


def test_two_views_go_through_the_overlap_stage_as_on_the_cli(pnlk_bin, tmp_path):
    # Two views of one chair from sensors 70° apart (each the half of its own sample nearer
    # its sensor), the second turned 20° about its centroid: a partial overlap.
    def view(seed, degrees):
        pts = chair(2400, seed)
        a = np.radians(degrees)
        sensor = 2.0 * np.array([np.cos(a), np.sin(a), 0.3])
        d = np.linalg.norm(pts - sensor, axis=1)
        return pts[d < d.mean()]

    template = view(11, 0.0)
    seen = view(12, 70.0)
    c = seen.mean(axis=0)
    turn = rigid([0.3, 1.0, -0.2], 20.0, [0.0, 0.0, 0.0])
    turn[:3, 3] = c - turn[:3, :3] @ c
    source = apply(turn, seen)
    truth = np.linalg.inv(turn)
    r = pnlk.register(source, template)
    assert r.overlap is not None and r.overlap["from"] in ("identity", "pointnetlk", "turned")
    rot, tr = pose_error(r.transform, truth)
    assert rot < 2.0 and tr < 0.01, (rot, tr)
    off = pnlk.register(source, template, overlap="off")
    assert off.overlap is None
    with pytest.raises(ValueError, match="overlap"):
        pnlk.register(source, template, overlap="sometimes")
    s = save_xyz(tmp_path / "s.xyz", source)
    t = save_xyz(tmp_path / "t.xyz", template)
    cli = cli_json(pnlk_bin, "register", s, t)
    mine = pnlk.register(s, t)
    assert np.abs(mine.transform - np.array(cli["transform"])).max() < 1e-6
    assert cli["overlap"]["from"] == mine.overlap["from"]


def test_a_pair_turned_by_150_degrees_is_found_by_the_search_as_on_the_cli(pnlk_bin, tmp_path):
    # An independent sample of the chair, turned 150° about an oblique axis through its
    # centroid: beyond PointNetLK's basin.
    template = chair(1000, 21)
    seen = chair(1000, 22)
    c = seen.mean(axis=0)
    turn = rigid([0.4, -0.7, 0.6], 150.0, [0.0, 0.0, 0.0])
    turn[:3, 3] = c - turn[:3, :3] @ c + np.array([0.1, 0.0, 0.05])
    source = apply(turn, seen)
    truth = np.linalg.inv(turn)
    off = pnlk.register(source, template, search="off", overlap="off")
    assert off.search is None
    assert pose_error(off.transform, truth)[0] > 30.0
    r = pnlk.register(source, template, overlap="off")
    assert r.search is not None and r.search["won"], r.search
    assert r.search["hypotheses"] == pnlk._pnlk.defaults()["search_grid"] + 4
    rot, tr = pose_error(r.transform, truth)
    assert rot < 5.0 and tr < 0.02, (rot, tr)
    with pytest.raises(ValueError, match="search"):
        pnlk.register(source, template, search="everywhere")
    with pytest.raises(ValueError, match="search grid"):
        pnlk.register(source, template, search="full", search_grid=0)
    s = save_xyz(tmp_path / "s.xyz", source)
    t = save_xyz(tmp_path / "t.xyz", template)
    cli = cli_json(pnlk_bin, "register", s, t, "--overlap", "off")
    mine = pnlk.register(s, t, overlap="off")
    assert np.abs(mine.transform - np.array(cli["transform"])).max() < 1e-6
    assert cli["search"]["won"] == mine.search["won"]
