"""The built-in objects beyond the course's eight (sim.procedural): distractors and the look-alike pair."""
import glob
import os

import numpy as np
import pytest

p = pytest.importorskip("pybullet")

from pr2_perception.manipulation.pick_list import read_pick_list  # noqa: E402
from pr2_perception.perception.cloud import rgb_to_hsv  # noqa: E402
from pr2_perception.resources import config_path  # noqa: E402
from pr2_perception.sim import procedural  # noqa: E402
from pr2_perception.sim.models import ModelLibrary  # noqa: E402

EXTRA = {**procedural.DISTRACTORS, **procedural.LOOKALIKES}


@pytest.fixture(scope="module")
def builtin(tmp_path_factory):
    return ModelLibrary(cache_dir=str(tmp_path_factory.mktemp("model-cache")))


@pytest.fixture
def client():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


@pytest.mark.parametrize("name", list(EXTRA))
def test_extra_object_stands_on_the_table_at_its_size(builtin, client, name):
    info = builtin.info(name)
    np.testing.assert_allclose(info.extents, EXTRA[name].size, atol=1e-4)
    lo, hi = np.asarray(info.bounds)
    np.testing.assert_allclose((lo[:2] + hi[:2]) / 2, 0, atol=1e-6)   # footprint centred on the origin
    assert lo[2] == pytest.approx(0, abs=1e-6)                          # origin at the bottom
    body = builtin.spawn(client, name, (0.6, 0.0, 0.61))
    aabb_lo, aabb_hi = (np.asarray(v) for v in p.getAABB(body, physicsClientId=client))
    # the collision hull (the mug's: its body, not the handle) within pybullet's ~1 mm margin of the model
    assert aabb_lo[2] == pytest.approx(0.61, abs=0.0015)
    assert aabb_hi[2] - aabb_lo[2] == pytest.approx(EXTRA[name].size[2], abs=0.003)


def test_distractors_are_in_no_pick_list():
    """A distractor is there to be rejected: no shipped pick list names one (so the default training never does)."""
    named = {item.name for path in glob.glob(os.path.join(config_path(), "pick_list_*.yaml"))
             for item in read_pick_list(path)}
    assert named and not named & set(procedural.DISTRACTORS) and not named & set(procedural.LOOKALIKES)


def test_look_alikes_differ_only_by_the_label_band():
    plain, honey = (np.asarray(procedural.object_texture(n), dtype=np.int16) for n in procedural.LOOKALIKES)
    assert plain.shape == honey.shape
    differs = (np.abs(plain - honey) > 30).any(axis=2)
    assert 0.1 < differs.mean() < 0.3                                    # a band, not another print
    hue, sat, _ = rgb_to_hsv(honey[differs].astype(np.uint8)).T
    band = procedural.LOOKALIKES["oats_honey"].patch
    assert np.median(hue) * 360 == pytest.approx(band[0], abs=5) and np.median(sat) > 0.8
    # outside the band the textures are the same print (up to the grain)
    assert np.abs(plain - honey)[~differs].mean() < 1.0
