"""A later day's starting turn is picked from a grid by silhouette overlap (`refine_surface`'s start):
an oval turned 25 or -12 deg starts at the grid's nearest turn, and where no turn changes the overlap
(a round fruit) the start is kept."""

import jax.numpy as jnp
import numpy as np
import pytest
import trimesh

import fitting
from data_synthetic import make_silhouette_targets as mst
from fitting.photos._refine_surface import TURN_SEARCH_DEG, _start_turns


@pytest.mark.parametrize("stretch, planted, expected", [(1.4, 25.0, 25.0), (1.4, -12.0, -10.0), (1.1, 40.0, 40.0)])
def test_start_turn_is_the_best_overlap(stretch, planted, expected):
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    v = np.asarray(sphere.vertices) * [stretch, 1.0, 1.0]
    faces = np.asarray(sphere.faces, np.int32)
    frame = fitting.Registration((), pivot=(0.0, 0.0, 0.0)).frame(v)
    cams = mst.cameras(96, 3)

    def posed(yaw):
        return np.asarray(fitting.silhouettes.apply_pose(jnp.asarray(v), jnp.asarray([yaw, 0.0, 0.0, 0.0]), jnp.asarray(frame)))

    day0 = [np.asarray(fitting.silhouettes.hard_silhouette(v, faces, c, cull_backfaces=True)) for c in cams]
    day1 = [np.asarray(fitting.silhouettes.hard_silhouette(posed(planted), faces, c, cull_backfaces=True)) for c in cams]
    slot = np.array([-1] * 3 + [0] * 3)

    def placed(z, k):
        return v if slot[k] < 0 else posed(float(z[1]))

    z = _start_turns(np.zeros(5), placed, faces, cams + cams, day0 + day1, slot, [1])
    assert z[1] == expected and expected in (0.0, *TURN_SEARCH_DEG)
    assert np.array_equal(z[[0, 2, 3, 4]], np.zeros(4))  # the other components are left alone


def test_a_turn_that_changes_nothing_keeps_its_start():
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    v, faces = np.asarray(sphere.vertices), np.asarray(sphere.faces, np.int32)
    cams = mst.cameras(64, 2)
    masks = [np.asarray(fitting.silhouettes.hard_silhouette(v, faces, c, cull_backfaces=True)) for c in cams]
    z0 = np.array([0.0, 7.0, 0.0, 0.0, 0.0])
    z = _start_turns(z0, lambda z, k: v, faces, cams, masks, np.array([0, 0]), [1])
    assert z[1] == 7.0
