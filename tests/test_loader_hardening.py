"""Data-file loaders under bad input: every problem is one clean DataFileError, never another
exception, a hang or a silent acceptance (read_toml, species files, scene files, generators)."""

import glob
import hashlib
import math
import os
import re
import threading
from pathlib import Path

import numpy as np
import pytest
import scene_refs as ref

from taichi_insect import validation
from taichi_insect.errors import DataFileError
from taichi_insect.kernels import sdf_layout as L
from taichi_insect.physics.species import MAX_PEAK_TO_PEAK_DEG, load_species
from taichi_insect.scenes import builtin_scene_names, generators, load_scene, obstacles, scene_from_dict
from taichi_insect.validation import Field, read_toml, validate

DATA = Path(__file__).resolve().parents[1] / "taichi_insect" / "data"
HOVERFLY = (DATA / "species" / "hoverfly.toml").read_text()
BUMBLEBEE = (DATA / "species" / "bumblebee.toml").read_text()


def refused(loader, path, field=None, *words):
    """Load `path`, expect a one-line DataFileError naming the file (and field, words)."""
    with pytest.raises(DataFileError) as info:
        loader(path)
    msg = str(info.value)
    assert "\n" not in msg, msg
    assert str(path) in msg, msg
    if field is not None:
        assert info.value.field == field and f"'{field}'" in msg, msg
    for word in words:
        assert word in msg, msg
    return msg


def edited(tmp_path, text, old, new, name="bad.toml"):
    """Write `text` with the regex `old` (one line, must match) replaced by `new`."""
    assert re.search(old, text, flags=re.M), old
    path = tmp_path / name
    path.write_text(re.sub(old, new, text, count=1, flags=re.M))
    return path


# ---------------------------------------------------------------- read_toml


@pytest.mark.parametrize("loader", [load_species, load_scene])
def test_non_utf8_file_names_the_file(tmp_path, loader):
    path = tmp_path / "latin1.toml"
    path.write_bytes('[species]\nname = "caf\u00e9"\n'.encode("latin-1"))
    refused(loader, path, None, "not UTF-8 text", "offset")


def test_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbfa = 1\n")
    assert read_toml(path) == {"a": 1}


@pytest.mark.parametrize("text", ["x = " + "[" * 5000 + "]" * 5000,
                                  "x = " + "{a = " * 3000 + "1" + "}" * 3000])
def test_deep_nesting_is_refused(tmp_path, text):
    path = tmp_path / "deep.toml"
    path.write_text(text)
    refused(read_toml, path, None, "nested too deeply")


def test_integer_of_too_many_digits_is_refused(tmp_path):
    path = tmp_path / "digits.toml"
    path.write_text("x = " + "7" * 5000 + "\n")
    refused(read_toml, path, None, "too many digits")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes on this platform")
def test_named_pipe_is_refused_without_reading(tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    result = {}

    def load():
        try:
            read_toml(fifo)
        except DataFileError as exc:
            result["error"] = str(exc)

    worker = threading.Thread(target=load, daemon=True)
    worker.start()
    worker.join(10.0)
    if worker.is_alive():  # unblock the reader so the test process can end
        with open(fifo, "w"):
            pass
        worker.join(5.0)
        pytest.fail("read_toml blocked on a named pipe")
    assert "named pipe" in result["error"] and str(fifo) in result["error"]


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero")
def test_device_is_refused():
    refused(read_toml, "/dev/zero", None, "character device", "regular")


def test_directory_and_missing_file_are_refused(tmp_path):
    refused(read_toml, tmp_path, None, "directory")
    refused(read_toml, tmp_path / "absent.toml", None, "cannot read file")
    refused(load_scene, str(tmp_path / ("x" * 300 + ".toml")), None, "cannot read file")


def test_size_limit_is_checked_before_reading(tmp_path, monkeypatch):
    monkeypatch.setattr(validation, "MAX_DATA_FILE_BYTES", 100)
    ok = tmp_path / "ok.toml"
    ok.write_text("a = 1\n" + "#" * 94)  # 100 bytes
    assert read_toml(ok) == {"a": 1}
    big = tmp_path / "big.toml"
    big.write_text("a = 1\n" + "#" * 95)  # 101 bytes
    refused(read_toml, big, None, "101 bytes", "at most 100 bytes")


def test_default_size_limit_refuses_a_huge_file(tmp_path):
    assert validation.MAX_DATA_FILE_BYTES == 4 * 1024 * 1024
    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:
        fh.truncate(validation.MAX_DATA_FILE_BYTES + 1)
    refused(load_species, big, None, "4 MiB")


def test_odd_builtin_names_are_refused_cleanly():
    for loader in (load_species, load_scene):
        for name in ("x" * 5000, "hover\x00fly", ""):
            with pytest.raises(DataFileError, match="built-in"):
                loader(name)


# ---------------------------------------------------------------- numbers and kinds


@pytest.mark.parametrize("value, words", [
    (True, "got bool"), ({"a": 1}, "got dict"), ("1.0", "got str"), ([1.0], "got list"),
    (float("nan"), "not finite"), (float("inf"), "not finite"), (-float("inf"), "not finite"),
    (10**400, "out of range"), (-(10**400), "out of range"),
])
def test_check_number_refuses_non_numbers(value, words):
    with pytest.raises(DataFileError) as info:
        validate({"x": value}, {"x": Field("number", lo=0.0, hi=1.0)}, "f.toml")
    assert words in str(info.value) and info.value.field == "x"
    assert len(str(info.value)) < 300


def test_huge_integers_without_bounds_and_as_ints():
    with pytest.raises(DataFileError, match="too large"):
        validate({"x": 10**400}, {"x": Field("number")}, "f.toml")
    with pytest.raises(DataFileError, match="out of range"):
        validate({"n": 10**400}, {"n": Field("int", lo=0, hi=10)}, "f.toml")
    with pytest.raises(DataFileError, match="expected an integer"):
        validate({"n": 3.0}, {"n": Field("int", lo=0, hi=10)}, "f.toml")
    assert validate({"x": 10**20}, {"x": Field("number")}, "f.toml") == {"x": 1e20}


def test_long_values_and_odd_keys_stay_on_one_line():
    with pytest.raises(DataFileError) as info:
        validate({"name": list(range(100000))}, {"name": Field("str")}, "f.toml")
    assert len(str(info.value)) < 200
    with pytest.raises(DataFileError) as info:
        validate({"bad\nkey": 1}, {"name": Field("str")}, "f.toml")
    assert "\n" not in str(info.value) and "unknown key" in str(info.value)


@pytest.mark.parametrize("old, new, field, words", [
    (r"^mass_kg = 1.0e-4$", "mass_kg = true", "body.mass_kg", "got bool"),
    (r"^mass_kg = 1.0e-4$", "mass_kg = {value = 1.0e-4}", "body.mass_kg", "expected a number"),
    (r"^mass_kg = 1.0e-4$", "mass_kg = " + "9" * 400, "body.mass_kg", "out of range"),
    (r"^length_m = 0.014$", "length_m = inf", "body.length_m", "not finite"),
    (r"^hinge_left_m = .*$", "hinge_left_m = [0.0, nan, 0.0]", "wing_pair[0].hinge_left_m[1]", "not finite"),
    (r"^blade_elements = 16$", "blade_elements = 16.5", "wing_pair[0].blade_elements", "integer"),
])
def test_species_wrong_types_are_refused(tmp_path, old, new, field, words):
    refused(load_species, edited(tmp_path, HOVERFLY, old, new), field, words)


# ---------------------------------------------------------------- species limits


@pytest.mark.parametrize("path", sorted(glob.glob(str(DATA / "species" / "*.toml")))
                         + sorted(glob.glob(str(DATA / "species" / "legacy" / "v1" / "*.toml"))))
def test_shipped_species_pass_the_new_limits(path):
    sp = load_species(path)
    lo, hi = sp.frequency_range_hz
    assert lo <= sp.baseline_frequency_hz <= hi
    assert sp.amplitude_range_rad[0] - 1e-9 <= sp.baseline_amplitude_rad <= sp.amplitude_range_rad[1] + 1e-9


def test_a_779_degree_stroke_is_refused(tmp_path):
    path = edited(tmp_path, HOVERFLY, r"^a = \[-48.567, -0.955, -1.160\]$", "a = [-180.0, 0.0, -180.0]")
    path.write_text(path.read_text().replace("b = [-3.498, 2.604, 0.519]", "b = [-180.0, 0.0, 180.0]"))
    msg = refused(load_species, path, "wing_pair[0].stroke_deg", "peak to peak", "at most 200 deg")
    assert float(re.search(r"sweeps ([0-9.]+) deg", msg).group(1)) > 700


@pytest.mark.parametrize("half_amplitude, ok", [(99.0, True), (101.0, False)])
def test_stroke_limit_is_200_degrees_peak_to_peak(tmp_path, half_amplitude, ok):
    text = HOVERFLY.replace("amplitude_range_deg = [60.0, 140.0]", "amplitude_range_deg = [60.0, 200.0]")
    path = edited(tmp_path, text, r"^a = \[-48.567, -0.955, -1.160\]$", f"a = [{half_amplitude}, 0.0, 0.0]")
    path.write_text(path.read_text().replace("b = [-3.498, 2.604, 0.519]", "b = [0.0, 0.0, 0.0]"))
    if ok:
        sp = load_species(path)
        assert math.degrees(sp.baseline_amplitude_rad) == pytest.approx(2 * half_amplitude, rel=1e-6)
    else:
        refused(load_species, path, "wing_pair[0].stroke_deg", "at most 200 deg")


@pytest.mark.parametrize("old, new, field", [
    (r"^a = \[6.095, -2.980, 0.072\]$", "a = [95.0, 0.0, 0.0]", "wing_pair[0].deviation_deg"),
    (r"^b = \[-58.827, 2.702, -10.530\]$", "b = [-110.0, 2.702, -10.530]", "wing_pair[0].rotation_deg"),
])
def test_deviation_and_rotation_limits(tmp_path, old, new, field):
    limit = MAX_PEAK_TO_PEAK_DEG[field.split(".")[1][:-4]]
    assert limit == 180.0
    refused(load_species, edited(tmp_path, HOVERFLY, old, new), field, "at most 180 deg")


def test_baseline_frequency_outside_its_range_is_refused(tmp_path):
    path = edited(tmp_path, HOVERFLY, r"^baseline_frequency_hz = 186.0$", "baseline_frequency_hz = 1000.0")
    refused(load_species, path, "wingbeat.baseline_frequency_hz", "100 to 272 Hz")


def test_baseline_amplitude_outside_its_range_is_refused(tmp_path):
    path = edited(tmp_path, HOVERFLY, r"^amplitude_range_deg = .*$", "amplitude_range_deg = [110.0, 140.0]")
    refused(load_species, path, "wing_pair[0].stroke_deg", "100.00 deg", "110 to 140 deg")


def test_amplitude_range_cannot_exceed_the_stroke_limit(tmp_path):
    path = edited(tmp_path, HOVERFLY, r"^amplitude_range_deg = .*$", "amplitude_range_deg = [60.0, 300.0]")
    refused(load_species, path, "wingbeat.amplitude_range_deg[1]", "out of range", "200")


@pytest.mark.parametrize("old, new, field, words", [
    (r"^a0 = 0.594557593733011$", "a0 = 0.0", "wing_pair[0].planform.a0", "positive"),
    (r"^center = .*$", "center = [-0.1, -1.5]", "wing_pair[0].planform", "inboard of the hinge"),
])
def test_degenerate_fourier_outlines_are_refused(tmp_path, old, new, field, words):
    refused(load_species, edited(tmp_path, BUMBLEBEE, old, new), field, words)


def test_zero_fourier_outline_is_refused(tmp_path):
    text = re.sub(r"^a0 = 0.594557593733011\na = \[.*\]\nb = \[.*\]$", "a0 = 0.0\na = [0.0]\nb = [0.0]",
                  BUMBLEBEE, count=1, flags=re.M)
    assert text != BUMBLEBEE
    path = tmp_path / "zero.toml"
    path.write_text(text)
    refused(load_species, path, "wing_pair[0].planform.a0", "positive")


def test_sliver_wing_is_refused(tmp_path):
    chord = re.search(r"^chord_m = \[(.*)\]$", HOVERFLY, flags=re.M).group(1)
    tiny = ", ".join(f"{float(c) * 1e-4:.6g}" for c in chord.split(","))
    path = edited(tmp_path, HOVERFLY, r"^chord_m = .*$", f"chord_m = [{tiny}]")
    refused(load_species, path, "wing_pair[0].planform", "aspect ratio")


# ---------------------------------------------------------------- scenes: spawns, ground, goals

SCENE = """
[scene]
name = "t"
[bounds]
min_m = [-4.0, -4.0, 0.0]
max_m = [4.0, 4.0, 3.0]
[ground]
height_m = 0.0
[[spawn]]
min_m = [-3.5, -1.0, 0.8]
max_m = [-3.0, 1.0, 1.2]
[[goal]]
center_m = [3.5, 0.0, 1.0]
radius_m = 0.4
[[obstacle]]
kind = "sphere"
center_m = [0.0, 0.0, 1.0]
radius_m = 0.3
"""


def scene_file(tmp_path, old=None, new=None, extra=""):
    text = SCENE if old is None else SCENE.replace(old, new, 1)
    assert old is None or text != SCENE, old
    path = tmp_path / "scene.toml"
    path.write_text(text + extra)
    return path


def test_the_scene_of_these_tests_loads(tmp_path):
    s = load_scene(scene_file(tmp_path))
    assert s.n_obstacles == 1 and len(s.spawns) == 1 and len(s.goals) == 1


@pytest.mark.parametrize("old, new, field, words", [
    ("max_m = [-3.0, 1.0, 1.2]", "max_m = [-3.0, 1.0, 3.5]", "spawn[0].max_m", "outside the bounds"),
    ("min_m = [-3.5, -1.0, 0.8]", "min_m = [-4.5, -1.0, 0.8]", "spawn[0].min_m", "outside the bounds"),
    ("min_m = [-3.5, -1.0, 0.8]", "min_m = [-3.5, -1.0, -0.2]", "spawn[0].min_m", "outside the bounds"),
    ("height_m = 0.0", "height_m = 1.0", "spawn[0].min_m", "below the ground"),
    ("height_m = 0.0", "height_m = 3.5", "ground.height_m", "below the top of the bounds"),
    ("height_m = 0.0", "height_m = 3.0", "ground.height_m", "below the top of the bounds"),
    ("center_m = [3.5, 0.0, 1.0]", "center_m = [4.5, 0.0, 1.0]", "goal[0].center_m", "outside the bounds"),
])
def test_spawns_goals_and_ground_must_fit_the_scene(tmp_path, old, new, field, words):
    refused(load_scene, scene_file(tmp_path, old, new), field, words)


def test_ground_below_the_bounds_is_still_allowed(tmp_path):
    assert load_scene(scene_file(tmp_path, "height_m = 0.0", "height_m = -20.0")).ground_height == -20.0


@pytest.mark.parametrize("obstacle", [
    # the spawn box wholly inside a sphere, then a box, a cylinder and a capsule through part of it
    'kind = "sphere"\ncenter_m = [-3.25, 0.0, 1.0]\nradius_m = 0.2',
    'kind = "box"\ncenter_m = [-3.25, 0.9, 1.0]\nhalf_size_m = [0.1, 0.2, 0.1]\nyaw_deg = 30.0',
    'kind = "cylinder"\nbase_m = [-2.95, 0.5, 0.0]\nradius_m = 0.1\nheight_m = 0.9',
    'kind = "capsule"\nstart_m = [-3.8, -0.5, 0.5]\nend_m = [-2.5, -0.5, 1.5]\nradius_m = 0.05',
    'kind = "tree"\nbase_m = [-2.7, 0.0, 0.0]\ntrunk_height_m = 1.5\ntrunk_radius_m = 0.05\n'
    'canopy_radius_m = 0.2\nbranches = 2\nbranch_length_m = 0.5\nbranch_radius_m = 0.03\nyaw_deg = 180.0',
])
def test_spawn_overlapping_an_obstacle_is_refused(tmp_path, obstacle):
    path = scene_file(tmp_path, extra="[[obstacle]]\n" + obstacle + "\n")
    refused(load_scene, path, "spawn[0]", "overlaps obstacle 1")


def test_spawn_near_but_clear_of_an_obstacle_loads(tmp_path):
    # the yawed box's bounding box reaches into the spawn box, the box itself does not
    box = 'kind = "box"\ncenter_m = [-2.8, 1.2, 1.0]\nhalf_size_m = [0.3, 0.02, 0.1]\nyaw_deg = -45.0\n'
    path = scene_file(tmp_path, extra="[[obstacle]]\n" + box)
    s = load_scene(path)
    assert np.all(s.boxes[1, 0] < s.spawns[0, 1]) and np.all(s.boxes[1, 1] > s.spawns[0, 0])


def tree_sdf(p, row):
    """Independent signed distance of a tree row (scene_refs shapes) at points p (..., 3)."""
    base, h, tr, cr, n, bl, br, yaw = row[:3], *row[3:10]
    d = np.minimum(ref.cylinder_vertical(p, base, tr, h), ref.sphere(p, base + [0, 0, h], cr))
    root = base + np.array([0.0, 0.0, L.BRANCH_HEIGHT * h])
    for tip in ref.spokes(root, int(n), bl, yaw, L.BRANCH_ELEVATION):
        d = np.minimum(d, ref.capsule(p, root, tip, br))
    return d


def shape_sdf(kind, row, p):
    if kind == L.SPHERE:
        return ref.sphere(p, row[:3], row[3])
    if kind == L.BOX:
        return ref.box(p, row[:3], row[3:6], row[6])
    if kind == L.CYLINDER:
        return ref.cylinder_vertical(p, row[:3], row[3], row[4])
    if kind == L.CAPSULE:
        return ref.capsule(p, row[:3], row[3:6], row[6])
    return tree_sdf(p, row)


@pytest.mark.parametrize("kind", [L.SPHERE, L.BOX, L.CYLINDER, L.CAPSULE, L.TREE])
def test_overlaps_box_agrees_with_dense_sampling(kind):
    """Random boxes near a random obstacle: a sampled point inside the obstacle means overlap,
    and an overlap means the sampled distance is within the sampling step."""
    rng = np.random.default_rng(kind)
    row = np.zeros(L.N_PARAMS)
    agree = hits = 0
    for _ in range(150):
        if kind == L.SPHERE:
            row[:4] = [*rng.uniform(-0.5, 0.5, 3), rng.uniform(0.1, 0.5)]
        elif kind == L.BOX:
            row[:7] = [*rng.uniform(-0.5, 0.5, 3), *rng.uniform(0.05, 0.5, 3), rng.uniform(-3, 3)]
        elif kind == L.CYLINDER:
            row[:5] = [*rng.uniform(-0.5, 0.5, 3), rng.uniform(0.05, 0.4), rng.uniform(0.1, 1.0)]
        elif kind == L.CAPSULE:
            row[:7] = [*rng.uniform(-0.8, 0.8, 6), rng.uniform(0.02, 0.2)]
        else:
            row[:10] = [*rng.uniform(-0.3, 0.3, 2), -0.5, rng.uniform(0.5, 1.2), rng.uniform(0.02, 0.1),
                        rng.uniform(0.1, 0.3), rng.integers(0, 7), rng.uniform(0.2, 0.7), 0.03,
                        rng.uniform(-3, 3)]
        lo = rng.uniform(-1.0, 0.6, 3)
        hi = lo + rng.uniform(0.02, 0.5, 3)
        axes = [np.linspace(lo[k], hi[k], 25) for k in range(3)]
        pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        d = shape_sdf(kind, row, pts).min()
        step = np.linalg.norm((hi - lo) / 24)
        hit = obstacles.overlaps_box(kind, row, lo, hi)
        if d < 0:
            assert hit, (row, lo, hi, d)
        if hit:
            assert d < step, (row, lo, hi, d)
        agree += hit == (d < 0)
        hits += hit
    assert hits >= 10 and agree >= 130  # both outcomes occur; most draws are far from the surface


# ---------------------------------------------------------------- scenes: generators

PILLARS = """
[scene]
name = "gen"
[bounds]
min_m = [-60.0, -60.0, 0.0]
max_m = [60.0, 60.0, 5.0]
[ground]
height_m = 0.0
[[spawn]]
min_m = [-0.5, -0.5, 0.8]
max_m = [0.5, 0.5, 1.2]
[[generate]]
kind = "pillars"
seed = 5
count = 30
region_min_m = [-2.5, -3.5]
region_max_m = [2.5, 3.5]
min_spacing_m = 0.6
radius_range_m = [0.05, 0.15]
height_range_m = [1.5, 2.9]
"""

EXTRA_FIELDS = {"trees": {"trunk_height_range_m": [0.8, 1.6], "trunk_radius_range_m": [0.04, 0.08],
                          "canopy_radius_range_m": [0.35, 0.7]},
                "flowers": {"stem_height_range_m": [0.2, 0.6], "head_radius_range_m": [0.02, 0.05]},
                "pillars": {"radius_range_m": [0.05, 0.15], "height_range_m": [1.5, 2.9]}}


def generator_scene(generator, **changes):
    """A scene dict with one [[generate]] table of kind `generator` (changes override its fields)."""
    gen = {"kind": generator, "seed": 5, "count": 20, "region_min_m": [-3.0, -3.0],
           "region_max_m": [3.0, 3.0], "min_spacing_m": 0.3, **EXTRA_FIELDS[generator], **changes}
    return {"scene": {"name": "gen"}, "bounds": {"min_m": [-5.0, -5.0, 0.0], "max_m": [5.0, 5.0, 4.0]},
            "ground": {"height_m": 0.0}, "generate": [gen]}


@pytest.mark.parametrize("kind, key", [(k, f) for k, schema in generators.SCHEMAS.items()
                                       for f in schema if f.endswith("_range_m")])
def test_every_reversed_range_is_refused(kind, key):
    assert scene_from_dict(generator_scene(kind)).n_obstacles == 20
    lo, hi = EXTRA_FIELDS[kind][key]
    with pytest.raises(DataFileError) as info:
        scene_from_dict(generator_scene(kind, **{key: [hi, lo]}), "gen.toml")
    assert info.value.field == f"generate[0].{key}" and "min <= max" in str(info.value)


@pytest.mark.parametrize("value", [{"a": 1}, ["pillars"], 3, True])
def test_non_string_kinds_are_refused(value):
    raw = generator_scene("pillars", kind=value)
    with pytest.raises(DataFileError, match="unknown generator"):
        scene_from_dict(raw, "gen.toml")
    raw = generator_scene("pillars")
    raw["obstacle"] = [{"kind": value, "center_m": [0.0, 0.0, 1.0], "radius_m": 0.1}]
    with pytest.raises(DataFileError) as info:
        scene_from_dict(raw, "gen.toml")
    assert info.value.field == "obstacle[0].kind"


def test_impossible_count_is_refused_before_sampling():
    spec = validate(generator_scene("pillars", count=100000, min_spacing_m=0.6)["generate"][0],
                    generators.SCHEMAS["pillars"], "gen.toml", "generate[0].")
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    with pytest.raises(DataFileError) as info:
        generators._places(spec, rng, [], "gen.toml", "generate[0]")
    msg = str(info.value)
    assert info.value.field == "generate[0].count" and "at most about" in msg
    estimate = int(re.search(r"at most about (\d+)", msg).group(1))
    # a 6 m x 6 m region holds at most 1.155 / spacing^2 centres per m^2 (hexagonal packing)
    assert 50 < estimate < 1.155 * 6.6**2 / 0.36
    assert rng.bit_generator.state == state  # refused without a single draw


def test_keep_clear_covering_the_region_is_refused():
    raw = generator_scene("pillars", region_min_m=[-0.2, -0.2], region_max_m=[0.2, 0.2])
    raw["spawn"] = [{"min_m": [-0.5, -0.5, 0.8], "max_m": [0.5, 0.5, 1.2]}]
    with pytest.raises(DataFileError, match="keep-clear discs .* cover the whole region"):
        scene_from_dict(raw, "gen.toml")
    raw["generate"][0]["keep_clear"] = False
    raw["generate"][0]["count"] = 1
    raw["spawn"] = []
    assert scene_from_dict(raw, "gen.toml").n_obstacles == 1


def test_count_near_the_estimate_still_ends_with_a_clean_error():
    raw = generator_scene("pillars", min_spacing_m=1.0, count=60, region_min_m=[-4.5, -4.5],
                          region_max_m=[4.5, 4.5])
    raw["bounds"] = {"min_m": [-6.0, -6.0, 0.0], "max_m": [6.0, 6.0, 4.0]}
    # 0.75 x 10 m x 10 m / 1 m^2 = 75 may be asked for; random placement jams near 0.66 x 100
    with pytest.raises(DataFileError, match=r"only \d+ of 74 obstacles fit"):
        raw["generate"][0]["count"] = 74
        scene_from_dict(raw, "gen.toml")
    raw["generate"][0]["count"] = 60
    assert scene_from_dict(raw, "gen.toml").n_obstacles == 60


def reference_places(spec, rng, clear):
    """One try at a time, spacing against every placed centre (the placement's definition)."""
    lo, hi = np.asarray(spec["region_min_m"], float), np.asarray(spec["region_max_m"], float)
    out = np.zeros((spec["count"], 2))
    n = 0
    while n < spec["count"]:
        c = rng.uniform(lo, hi)
        s = spec["min_spacing_m"]
        if s > 0 and n and np.min(np.sum((out[:n] - c) ** 2, axis=1)) < s**2:
            continue
        if spec["keep_clear"] and any(np.sum((c - cc) ** 2) < rr**2 for cc, rr in clear):
            continue
        out[n] = c
        n += 1
    return out


@pytest.mark.parametrize("count, spacing, keep_clear", [(1, 0.0, True), (40, 0.0, True), (300, 0.25, True),
                                                        (80, 0.5, False), (700, 0.18, True)])
def test_placement_matches_one_try_at_a_time(count, spacing, keep_clear):
    """Same centres, bit for bit, and the generator left in the same state (so the sizes drawn
    after placement are the same too)."""
    spec = validate(generator_scene("trees", count=count, min_spacing_m=spacing, keep_clear=keep_clear)
                    ["generate"][0], generators.SCHEMAS["trees"], "gen.toml", "generate[0].")
    clear = [(np.array([0.3, -0.2]), 0.9), (np.array([-2.0, 2.5]), 0.6)]
    a, b = np.random.default_rng(7), np.random.default_rng(7)
    got = generators._places(spec, a, clear, "gen.toml", "generate[0]")
    want = reference_places(spec, b, clear)
    np.testing.assert_array_equal(got, want)
    assert a.bit_generator.state == b.bit_generator.state
    assert a.uniform() == b.uniform()


SHIPPED_SCENE_SHA256 = {  # sha256 of kinds (int32) + params (float64): the obstacles before hardening
    "empty": "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855",
    "forest": "799eac2b044ed3698687616a4472059802f833f24b8cff58bcadc070ff799e1f",
    "garden": "8a3ef16a9f5d8e55f42ec53928c02b26ce98eac99737c77538e32721fcc3b3aa",
    "open_course": "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855",
    "pillars": "37887f6a0b20028c450d513d8f1cc811aeef9fd35cf777324c7f26c61a89eb7b",
}


@pytest.mark.parametrize("name", sorted(SHIPPED_SCENE_SHA256))
def test_shipped_scenes_keep_their_obstacles(name):
    """Editing a shipped scene's obstacles on purpose means updating its digest here."""
    assert name in builtin_scene_names()
    s = load_scene(name)
    digest = hashlib.sha256(np.ascontiguousarray(s.kinds, "<i4").tobytes()
                            + np.ascontiguousarray(s.params, "<f8").tobytes()).hexdigest()
    assert digest == SHIPPED_SCENE_SHA256[name]


def test_twenty_thousand_obstacles_load_in_near_linear_work(tmp_path, monkeypatch):
    """Placement work grows linearly: each try compares a candidate with the centres of its 3 x 3
    grid cells only, so the comparisons per obstacle stay bounded as the count grows (counted,
    not timed: the time is `bench`'s, and this test's outcome must not depend on the machine's
    load)."""
    import math

    from taichi_insect.scenes import generators

    work = {"tries": 0, "compared": 0}
    too_close = generators._too_close

    def counting(cells, x, y, cell, spacing_sq):
        i, j = math.floor(x / cell), math.floor(y / cell)
        work["tries"] += 1
        work["compared"] += sum(len(cells.get((i + di, j + dj), ())) for di in (-1, 0, 1)
                                for dj in (-1, 0, 1))
        return too_close(cells, x, y, cell, spacing_sq)

    monkeypatch.setattr(generators, "_too_close", counting)
    text = PILLARS.replace("count = 30", "count = 20000")
    text = text.replace("min_spacing_m = 0.6", "min_spacing_m = 0.3")
    text = text.replace("region_min_m = [-2.5, -3.5]", "region_min_m = [-55.0, -55.0]")
    text = text.replace("region_max_m = [2.5, 3.5]", "region_max_m = [55.0, 55.0]")
    path = tmp_path / "many.toml"
    path.write_text(text)
    s = load_scene(path)
    assert s.n_obstacles == 20000
    # a quadratic placement would compare each try with all placed centres (about 10^4 each)
    assert work["compared"] <= 20 * work["tries"] and work["tries"] <= 10 * 20000, work
    centres = s.params[:, :2]
    # spacing holds: sort by x and compare neighbours within one spacing in x
    order = np.argsort(centres[:, 0])
    c = centres[order]
    for shift in range(1, 400):
        close_x = (c[shift:, 0] - c[:-shift, 0]) < 0.3
        d2 = np.sum((c[shift:] - c[:-shift]) ** 2, axis=1)
        assert not np.any(close_x & (d2 < 0.09))
