"""pnlk.distributed on a local Ray instance with 2 workers: the results equal the serial ones."""

from __future__ import annotations

import numpy as np
import pytest

import pnlk
from conftest import apply, chair, need, rigid, save_xyz

try:
    import ray
except ImportError:  # pragma: no cover - the test command installs Ray
    ray = None


@pytest.fixture(scope="module")
def local_ray():
    need(ray is not None, "Ray is not installed (pip install ray)")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_ray_results_equal_the_serial_ones(local_ray, tmp_path):
    import pnlk.distributed

    pairs = []
    for i in range(6):
        g = rigid([1.0, 0.5 * i - 1, 0.3], 10 + 8 * i, [0.02 * i, 0, -0.03])
        pairs.append((apply(g, chair(800, 20 + i)), chair(900, 40 + i)))
    # Two pairs as files, read by the workers.
    pairs.append(
        (save_xyz(tmp_path / "s.xyz", pairs[0][0]), str(save_xyz(tmp_path / "t.xyz", pairs[0][1])))
    )
    serial = [pnlk.register(s, t, points=500, refine="icp") for s, t in pairs]
    remote = pnlk.distributed.register_pairs(pairs, points=500, refine="icp")
    assert len(remote) == len(pairs)
    for a, b in zip(serial, remote):
        assert np.array_equal(a.transform, b.transform)
        assert a.stages["lk"].iterations == b.stages["lk"].iterations
    assert np.abs(remote[-1].transform - remote[0].transform).max() < 1e-6


def test_ray_names_the_pair_that_fails_and_keeps_the_rest(local_ray):
    import pnlk.distributed

    good = (chair(400, 1), chair(400, 2))
    bad = good[0].copy()
    bad[3, 0] = np.inf
    with pytest.raises(pnlk.distributed.PairError) as e:
        pnlk.distributed.register_pairs([good, (bad, good[1]), good], points=300, max_iter=3)
    assert [i for i, _ in e.value.failures] == [1]
    assert "pair 1: ValueError: source: point 3 has a non-finite coordinate" in str(e.value)
    assert e.value.results[1] is None
    assert np.array_equal(e.value.results[0].transform, e.value.results[2].transform)
    with pytest.raises(TypeError):
        pnlk.distributed.register_pairs([good], max_iterations=3)
