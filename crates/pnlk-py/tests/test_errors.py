"""Bad input: a clear Python exception carrying pnlk's message, never a crash or NaN."""

from __future__ import annotations

import numpy as np
import pytest

import pnlk
from conftest import chair


@pytest.fixture
def good():
    return chair(300, 3)


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros((10, 2), np.float32), "shape (10, 2)"),
        (np.zeros(30, np.float32), "shape (30,)"),
        (np.zeros((10, 3), np.int64), "dtype int64"),
        (np.array([["a", "b", "c"]]), "dtype <U1"),
        (np.zeros((0, 3), np.float32), "empty"),
    ],
)
def test_bad_arrays_are_value_errors(good, bad, message):
    for source, template in ((bad, good), (good, bad)):
        with pytest.raises(ValueError, match=None) as e:
            pnlk.register(source, template)
        assert message in str(e.value)
    with pytest.raises(ValueError):
        pnlk.icp(bad, good)


def test_nan_names_the_cloud_and_the_point(good):
    bad = good.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match=r"source: point 7 has a non-finite coordinate"):
        pnlk.register(bad, good)
    with pytest.raises(ValueError, match=r"template: point 7"):
        pnlk.icp(good, bad)
    # skip_invalid drops the point instead.
    r = pnlk.register(bad, good, skip_invalid=True, max_iter=2)
    assert np.isfinite(r.transform).all()


def test_degenerate_clouds_are_value_errors(good):
    with pytest.raises(ValueError, match="zero extent"):
        pnlk.register(good, np.ones((50, 3), np.float32))
    line = np.outer(np.linspace(0, 1, 50), [1, 2, 3]).astype(np.float32)
    with pytest.raises(ValueError, match="source's points lie on a line"):
        pnlk.register(line, good)
    with pytest.raises(ValueError, match="template's points lie on a line"):
        pnlk.icp(good, line)


def test_files_that_cannot_be_read_are_os_errors(good, tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.ply"):
        pnlk.register(tmp_path / "missing.ply", good)
    broken = tmp_path / "broken.ply"
    broken.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n")
    with pytest.raises(OSError, match="broken.ply"):
        pnlk.read(broken)
    with pytest.raises(OSError, match="unknown file format"):
        (tmp_path / "x.bin").write_bytes(b"\x00\x01")
        pnlk.read(tmp_path / "x.bin")
    garbage = tmp_path / "m.safetensors"
    garbage.write_bytes(b"not a model")
    with pytest.raises(OSError, match="not a model file"):
        pnlk.Model.load(garbage)
    with pytest.raises(FileNotFoundError):
        pnlk.Model.load(tmp_path / "none.pth")


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"jacobian": "exact"}, "jacobian: \"exact\" is not one of"),
        ({"lk_steps": "x"}, "lk_steps"),
        ({"refine": "gicp"}, "refine"),
        ({"refine": "icp", "refine_method": "plane"}, "refine_method"),
        ({"points": -1}, "points: -1"),
        ({"max_iter": 2.5}, "max_iter"),
        ({"xtol": "small"}, "xtol"),
        ({"sensor": (1, 2)}, "sensor"),
        ({"lk_frames": 0}, "lk_frames: 0 frames: it takes 1 to 6"),
        ({"lk_frames": 7}, "lk_frames: 7 frames"),
    ],
)
def test_bad_settings_name_the_argument(good, kwargs, message):
    with pytest.raises(ValueError, match=None) as e:
        pnlk.register(good, good, **kwargs)
    assert message in str(e.value)


def test_icp_settings(good):
    with pytest.raises(ValueError, match="init"):
        pnlk.icp(good, good, init=np.eye(3))
    skew = np.eye(4)
    skew[0, 1] = 0.5
    with pytest.raises(ValueError, match="init: not a rigid transform"):
        pnlk.icp(good, good, init=skew)
    with pytest.raises(ValueError, match="method"):
        pnlk.icp(good, good, method="ndt")


def test_register_many_names_the_pair_and_the_keyword(good):
    with pytest.raises(ValueError, match="pair 1: template: shape"):
        pnlk.register_many([(good, good), (good, good[:, :2])])
    with pytest.raises(ValueError, match="pair 0: a"):
        pnlk.register_many([good])
    with pytest.raises(TypeError, match="max_iterations"):
        pnlk.register_many([(good, good)], max_iterations=3)
    with pytest.raises(ValueError, match="scan=True"):
        pnlk.register_many([(good, good)], scan=True)
    with pytest.raises(TypeError, match="model"):
        pnlk.register(good, good, model=3)
