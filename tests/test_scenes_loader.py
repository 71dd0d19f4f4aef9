"""Scene files: built-in scenes load, generators are seeded, bad files are refused clearly."""

import numpy as np
import pytest

from taichi_insect.errors import DataFileError
from taichi_insect.kernels import sdf_layout as L
from taichi_insect.scenes import builtin_scene_names, load_scene

GOOD = """
[scene]
name = "t"
[bounds]
min_m = [-2.0, -2.0, 0.0]
max_m = [2.0, 2.0, 2.0]
[ground]
height_m = 0.0
[[obstacle]]
kind = "sphere"
center_m = [0.0, 0.0, 1.0]
radius_m = 0.2
[[obstacle]]
kind = "cylinder"
base_m = [1.0, 0.0, 0.0]
radius_m = 0.1
height_m = 1.0
"""


def test_builtin_scenes():
    assert {"empty", "pillars", "garden", "forest"} <= set(builtin_scene_names())
    pillars = load_scene("pillars")
    assert set(np.unique(pillars.kinds)) == {L.BOX, L.CYLINDER}
    garden = load_scene("garden")
    assert set(np.unique(garden.kinds)) == {L.TREE, L.FLOWER}
    forest = load_scene("forest")
    assert forest.n_obstacles >= 2000
    assert load_scene("empty").n_obstacles == 0
    for s in (pillars, garden, forest):
        assert np.all(s.boxes[:, 0] >= s.bounds_min - 1e-9) and np.all(s.boxes[:, 1] <= s.bounds_max + 1e-9)
        assert len(s.spawns) and len(s.goals)


def test_generators_are_seeded():
    a, b = load_scene("pillars"), load_scene("pillars")
    np.testing.assert_array_equal(a.params, b.params)
    assert a.origin[0] == "generate[0]"


def test_hand_written_scene(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text(GOOD)
    s = load_scene(path)
    assert s.n_obstacles == 2 and s.origin == ("obstacle[0]", "obstacle[1]")
    np.testing.assert_allclose(s.boxes[1], [[0.9, -0.1, 0.0], [1.1, 0.1, 1.0]])


@pytest.mark.parametrize("edit, field, words", [
    (('kind = "sphere"', 'kind = "teapot"'), "obstacle[0].kind", "unknown obstacle kind"),
    (("radius_m = 0.2", "radius_m = -0.2"), "obstacle[0].radius_m", "out of range"),
    (("height_m = 1.0", "height_m = nan"), "obstacle[1].height_m", "not finite"),
    (("base_m = [1.0, 0.0, 0.0]", "base_m = [1.95, 0.0, 0.0]"), "obstacle[1].base_m",
     "outside the scene bounds"),
    (("radius_m = 0.2", "radius_m = 0.2\ncolour = 3"), "obstacle[0].colour", "unknown key"),
    (('name = "t"', 'name = "t'), None, "not valid TOML"),
])
def test_bad_files_are_refused(tmp_path, edit, field, words):
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace(*edit, 1))
    with pytest.raises(DataFileError) as info:
        load_scene(path)
    msg = str(info.value)
    assert str(path) in msg and words in msg
    if field:
        assert info.value.field == field and field in msg


def test_unknown_name_lists_builtins():
    with pytest.raises(DataFileError, match="built-in scenes: empty"):
        load_scene("atlantis")


def test_open_course_is_the_pillars_course_without_obstacles():
    open_course, pillars = load_scene("open_course"), load_scene("pillars")
    assert len(open_course.kinds) == 0 and len(pillars.kinds) > 0
    for key in ("goals", "spawns"):
        np.testing.assert_array_equal(getattr(open_course, key), getattr(pillars, key))
    np.testing.assert_array_equal(open_course.bounds_min, pillars.bounds_min)
    np.testing.assert_array_equal(open_course.bounds_max, pillars.bounds_max)
