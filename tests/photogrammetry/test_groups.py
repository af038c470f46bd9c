"""Frames SfM left in two groups with no point in common, one where an offset navigation put it: the tie through
the dense surfaces moves it back onto the other (photogrammetry/groups.py). The groups are every other frame of a
pass over the manifold, so that they see the same surfaces, as two passes do."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from auvpost.config import load_config
from auvpost.io.bag import DiveLog
from auvpost.photogrammetry.groups import frame_groups, tie_groups
from auvpost.photogrammetry.images import from_dive
from auvpost.photogrammetry.sfm import run_sfm
from tests.conftest import SAMPLE
from tests.photogrammetry.test_reconstruct import FAST

def _registered(work, window: tuple[float, float]):
    """6 s of a photo pass through SfM: the image set, its model and its config."""
    config = load_config(dive_dir=SAMPLE, overrides=FAST)
    rc = config.reconstruct
    rc.start, rc.stop = window
    with DiveLog(SAMPLE / "dive.mcap", options=config.ingest) as log:
        images = from_dive(log, work / "images", rc, region=None)
    return images, run_sfm(images, work, rc), rc


@pytest.fixture(scope="module")
def registered(tmp_path_factory):
    return _registered(tmp_path_factory.mktemp("groups"), (157.0, 163.0))  # 12 stereo pairs over the manifold


def _offset(sparse, group: set[str], turn_deg: float, shift: list[float]) -> np.ndarray:
    """A rigid move of the group about its own centre (new ← current)."""
    move = np.eye(4)
    move[:3, :3] = Rotation.from_euler("z", turn_deg, degrees=True).as_matrix()
    move[:3, 3] = shift
    about = np.eye(4)
    about[:3, 3] = np.mean([sparse.world_from_left[n][:3, 3] for n in group], axis=0)
    return about @ move @ np.linalg.inv(about)


def _split(sparse, names: list[str], later: set[str]):
    """The model with every SfM point that both groups' frames observe deleted."""
    rec = sparse.reconstruction
    frame_of = {im.image_id: im.name.split("/", 1)[-1] in later for im in rec.images.values()}
    for pid in [pid for pid, p in rec.points3D.items() if len({frame_of[e.image_id] for e in p.track.elements}) == 2]:
        rec.delete_point3D(pid)
    return sparse


def test_a_group_offset_by_the_navigation_is_tied_back(registered):
    images, sparse, rc = registered
    names = [n for n in images.names if n in sparse.world_from_left]
    assert len(frame_groups(sparse, names)) == 1
    later = set(names[1::2])
    split = _split(sparse.moved(np.eye(4)), names, later)  # a copy
    assert [len(g) for g in frame_groups(split, names)] == [len(names) - len(later), len(later)]
    # about the navigation's error between two passes
    shifted = split.frames_moved(later, _offset(sparse, later, 0.5, [0.08, -0.05, 0.03]))
    before = np.array([np.linalg.norm(shifted.world_from_left[n][:3, 3] - sparse.world_from_left[n][:3, 3]) for n in later])
    assert before.min() > 0.05
    tied, report = tie_groups(images, shifted, rc)
    assert report["groups"] == [len(names) - len(later), len(later)] and report["ties"][0]["tied"]
    after = np.array([np.linalg.norm(tied.world_from_left[n][:3, 3] - sparse.world_from_left[n][:3, 3]) for n in later])
    assert after.max() < 0.015, after
    # the moved frames' SfM points went with them: each still projects where its images observed it
    rec = tied.reconstruction
    errors = [np.linalg.norm(im.project_point(rec.points3D[p.point3D_id].xyz) - p.xy)
              for im in rec.images.values() for p in im.points2D if p.has_point3D()]
    assert np.median(errors) < 1.0


def test_a_tie_the_surfaces_do_not_fix_is_refused(tmp_path):
    """Two halves of a pass over bare seabed share a strip of it: ICP slides along it (each start ends elsewhere),
    so the later half keeps the navigation's placement."""
    images, sparse, rc = _registered(tmp_path, (150.0, 156.0))
    names = [n for n in images.names if n in sparse.world_from_left]
    later = set(names[len(names) // 2:])
    split = _split(sparse, names, later)
    shifted = split.frames_moved(later, _offset(split, later, 0.0, [0.08, -0.05, 0.03]))
    tied, report = tie_groups(images, shifted, rc)
    assert report["groups"] == [len(names) - len(later), len(later)]
    assert not report["ties"][0]["tied"] and report["ties"][0]["spread_m"] > 0.02
    assert all(np.allclose(tied.world_from_left[n], shifted.world_from_left[n]) for n in names)
