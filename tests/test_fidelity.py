"""The flight-fidelity metric (seed paper Eqs 18-20) and the track pipeline it reads."""

import numpy as np
import pytest

from taichi_insect.analysis import fidelity as F


def test_identical_samples_score_zero_and_disjoint_supports_one():
    x = np.random.default_rng(0).normal(size=500)
    assert F.metric_error(x, x) == 0.0
    assert F.metric_error(x, x + 100.0) == pytest.approx(1.0)
    r = F.fidelity({"a": x, "b": x}, {"a": x, "b": x + 100.0})
    assert r["errors"] == pytest.approx({"a": 0.0, "b": 1.0}) and r["E"] == pytest.approx(0.5)


def test_the_error_does_not_depend_on_sample_order_and_is_symmetric():
    g = np.random.default_rng(1)
    a, b = g.normal(size=400), g.normal(0.5, 1.2, size=300)
    e = F.metric_error(a, b)
    assert F.metric_error(g.permutation(a), g.permutation(b)) == e
    assert F.metric_error(b, a) == pytest.approx(e)
    assert 0.0 < e < 1.0


def test_freedman_diaconis_bin_count_on_known_data():
    """1,000 evenly spread values on [0, 1]: IQR 0.5, width 2 x 0.5 x 1000^(-1/3) = 0.1: 10 bins."""
    x = np.linspace(0.0, 1.0, 1000)
    assert F.freedman_diaconis_bins(x) == 10
    assert F.freedman_diaconis_bins(np.ones(10)) == 1


def test_only_shared_metrics_are_compared():
    x = np.arange(10.0)
    r = F.fidelity({"speed": x, "rate": x}, {"speed": x})
    assert list(r["errors"]) == ["speed"]
    with pytest.raises(ValueError, match="share no metric"):
        F.fidelity({"a": x}, {"b": x})


@pytest.mark.parametrize("step_s, smooth_s, tol", [(0.01, 0.0, 1e-3), (0.02, F.SMOOTH_S, 3e-2)])
def test_derivative_pipeline_on_a_helix(step_s, smooth_s, tol):
    """x = R cos(w t), y = R sin(w t), z = c t sampled at 100 Hz (or at 50 Hz, resampled and
    smoothed like the mosquito tracks): speed sqrt(R^2 w^2 + c^2), acceleration R w^2,
    turning rate R w^2 / speed (the velocity direction turns at |v x a| / |v|^2), away from
    the ends."""
    R, w, c = 0.1, 2 * np.pi, 0.05
    t = np.arange(0.0, 3.0, step_s)
    pos = np.stack([R * np.cos(w * t), R * np.sin(w * t), c * t], 1)
    m, _ = F.track_metrics(t, pos, smooth_s=smooth_s)
    mid = slice(30, -30)
    speed = np.sqrt((R * w) ** 2 + c**2)
    # resampling 50 Hz linearly shortens the chord a little, and smoothing damps the curve
    assert np.allclose(m["speed_m_s"][mid], speed, rtol=tol)
    assert np.allclose(m["acceleration_m_s2"][mid], R * w**2, rtol=5 * tol)
    assert np.allclose(m["turn_rate_rad_s"][mid], R * w**2 / speed, rtol=5 * tol)


def test_flight_mask_keeps_fast_runs_away_from_the_walls():
    n = 100
    speed = np.full(n, 0.5)
    speed[40:45] = 0.01  # a pause splits the run
    pos = np.zeros((n, 3))
    pos[:, 0] = np.linspace(0.0, 1.0, n)
    keep = F.flight_mask(speed, pos, np.array([-0.0, -1.0, -1.0]), np.array([1.0, 1.0, 1.0]))
    assert not keep[40:45].any()
    assert not keep[:2].any() and not keep[-2:].any()  # within EDGE_M of x = 0 and x = 1
    assert keep[10:35].all() and keep[50:90].all()


def test_track_csv_errors_name_the_file(tmp_path):
    from taichi_insect.errors import DataFileError

    p = tmp_path / "t.csv"
    p.write_text("id,t\n1,2\n")
    with pytest.raises(DataFileError, match=r"t\.csv.*obj_id or track_id"):
        F.load_tracks(p)


@pytest.fixture(scope="module")
def tracks():
    if not F.DATASETS["flydra"].exists() or not F.DATASETS["mosquito"].exists():
        pytest.skip("the shared track datasets are absent (../shared/data); they live beside the checkout")
    return F.load_tracks("flydra"), F.load_tracks("mosquito")


def test_the_scale_of_E_on_real_tracks(tracks):
    """Two halves of the fly tracks score about 0.89 (the ceiling a perfect fly model can reach
    on this data); the mosquito against the fly about 0.60 (what a different species scores)."""
    halves, _, _ = F.compare("flydra", halves=True, bootstrap_samples=20)
    other, _, _ = F.compare("flydra", "mosquito", bootstrap_samples=20)
    assert halves["E"] > other["E"] + 0.2
    assert 0.8 < halves["E"] < 0.95 and 0.5 < other["E"] < 0.7
    assert halves["flight_samples"]["real"] > 3000 and other["flight_samples"]["candidate"] > 10000
    assert set(halves["errors"]) == set(F.METRICS)


def test_the_bootstrap_gives_each_metric_its_interval(tracks):
    """Each Eq 19 error gets its own percentile interval beside E's; with one track on each side
    every resample is the same pair, so each interval closes on the point estimate."""
    fly = tracks[0]
    halves, _, _ = F.compare("flydra", halves=True, bootstrap_samples=20)
    b = halves["bootstrap"]
    for m in F.METRICS:
        assert 0.0 <= b["errors_2.5"][m] < b["errors_97.5"][m] <= 1.0, (m, b)
    volume = F.tracked_volume(fly)
    flown = [k for k in sorted(set(fly.ids)) if len(F.flight_samples(fly, [k], volume)["speed_m_s"])]
    one_a, one_b = flown[:2]
    point = F.fidelity(F.flight_samples(fly, [one_a], volume), F.flight_samples(fly, [one_b], volume))
    b = F.bootstrap(fly, fly, [one_a], [one_b], samples=4, volume=volume, candidate_volume=volume)
    assert b["E_2.5"] == pytest.approx(point["E"]) and b["E_97.5"] == pytest.approx(point["E"])
    for m in F.METRICS:
        assert b["errors_2.5"][m] == pytest.approx(point["errors"][m]) == b["errors_97.5"][m]


def test_a_split_of_the_real_tracks_keeps_only_its_ids():
    """`flydra:test` scores against the held-out ids of the track task's split only."""
    from taichi_insect.rl.env.trajectories import split_ids

    if not F.DATASETS["flydra"].exists():
        pytest.skip("the flydra tracks live in ../shared beside the checkout")
    all_tracks = F.load_tracks("flydra")
    parts = split_ids(all_tracks.ids)
    assert set(parts["train"]) | set(parts["test"]) == set(all_tracks.ids)
    assert not set(parts["train"]) & set(parts["test"])
    res, _, _ = F.compare("flydra:test", "flydra", bootstrap_samples=5)
    assert res["tracks"]["real"] == len(parts["test"])
    assert res["tracks"]["candidate"] == len(set(all_tracks.ids))
    with pytest.raises(ValueError, match="split 'dev' unknown"):
        F.compare("flydra:dev", "flydra", bootstrap_samples=5)
    # a split on the simulated side too: the same split scores 1 exactly (both sides take the
    # dataset's tracked volume), the training ids against the held-out ones near the halves
    same, _, _ = F.compare("flydra:test", "flydra:test", bootstrap_samples=3)
    assert same["E"] == 1.0 and same["tracks"]["candidate"] == len(parts["test"])
    held, _, _ = F.compare("flydra:test", "flydra:train", bootstrap_samples=3)
    assert held["tracks"]["candidate"] == len(parts["train"]) and 0.8 < held["E"] < 0.95


def test_eval_writes_its_flights_as_tracks_that_fidelity_reads(tmp_path, capsys):
    """`eval --tracks-out`: one track per episode at the control steps, ending with it."""
    import json

    from taichi_insect.apps.rl_cli import main

    run = tmp_path / "run"
    assert main(["train", "--task", "altitude", "--num-envs", "4", "--total-timesteps", "32", "--num-steps",
                 "8", "--run-dir", str(run), "--no-progress", "--json"]) == 0
    capsys.readouterr()
    csv = tmp_path / "tracks.csv"
    assert main(["eval", str(run), "--episodes", "3", "--tracks-out", str(csv), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    tracks = F.load_tracks(csv)
    assert sorted(set(tracks.ids)) == [0, 1, 2]
    for t, _pos in tracks.tracks:
        assert len(t) <= res["mean_length_steps"] * 3 and np.allclose(np.diff(t), 0.05)  # DT of the stand-in
    assert res["tracks_out"] == str(csv)


def test_ablation_scores_each_variant_and_the_real_reference_on_the_held_out_flights(tmp_path, capsys):
    """`ablation` at a tiny size: every variant trained on the real training flights, flown on
    the held-out ones and scored; the real training flights scored beside them; the table,
    the JSON and one figure per variant written."""
    import json

    from taichi_insect.apps.rl_cli import main

    if not F.DATASETS["flydra"].exists():
        pytest.skip("the flydra tracks live in ../shared beside the checkout")
    run = tmp_path / "ab"
    tiny = ["--set", "env.num_envs=2", "--set", "ppo.total_timesteps=16", "--set", "ppo.num_steps=8",
            "--set", "ppo.num_minibatches=1",
            "--set", "env.task_options.track_bound_body_lengths=100000",  # flown to the references' ends
            "--set", "env.task_options.track_spawn_moving=false",  # spawned at trim in level flight:
            "--set", 'env.spawn_speed_m_s={"drosophila": 0.3}']  # flight segments at once
    assert main(["ablation", "--variants", "full,qs", *tiny, "--run-dir", str(run), "--episodes", "8",
                 "--bootstrap", "3", "--no-progress", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])  # after anything Taichi prints
    assert set(out["variants"]) == {"full", "qs"} and out["real"] == "flydra:test"
    for name, row in out["variants"].items():
        assert 0.0 <= row["E"] <= 1.0 and set(row["errors"]) == set(F.METRICS)
        assert row["tracks"]["candidate"] >= 1 and (run / f"fidelity_{name}.png").stat().st_size > 0
        assert row["tracking"]["episodes_scored"] == 8
        assert 0 < row["tracking"]["reference_time_flown_fraction"] <= 1
    cfg = json.loads((run / "qs" / "1_track" / "config.json").read_text())
    assert cfg["env"]["model"] == "qs"
    ref = out["reference"]
    assert ref["tracks"] == "flydra:train" and 0.8 < ref["E"] < 0.95
    table = (run / "ablation.md").read_text()
    assert "| full |" in table and "| qs |" in table and "real flights (flydra:train)" in table


def test_the_scale_report_writes_a_table_and_a_picture_per_comparison(tmp_path, tracks):
    """demo --extras' fidelity/: the real-data comparisons, each with E, its table row and picture."""
    rows = F.scale_report(tmp_path, bootstrap_samples=3)
    assert set(rows) == {name for name, *_ in F.SCALE_COMPARISONS}
    assert rows["halves"]["E"] > rows["fly_vs_mosquito"]["E"] + 0.2
    assert 0.8 < rows["train_vs_test"]["E"] < 0.95
    table = (tmp_path / "scale.md").read_text()
    for name, row in rows.items():
        assert (tmp_path / f"{name}.png").stat().st_size > 0 and f"{row['E']:.3f}" in table
    # every candidate here is real: the sides are named by their data, not "sim"
    assert rows["fly_vs_mosquito"]["sides"] == {"real": "flydra", "candidate": "mosquito"}
    assert rows["train_vs_test"]["sides"] == {"real": "flydra:test", "candidate": "flydra:train"}
    assert "err_speed_m_s" in table and "E_speed" not in table and "sim" not in table


def test_tables_call_the_score_E_and_the_per_metric_errors_err():
    """E is the score of Eq 18 (higher is better); a metric's discrepancy of Eq 19 (lower is
    better) is err_<metric>, never E_<metric>."""
    header, rule = F.table_header("candidate", ["speed_m_s"], "eval success")
    assert "| E (Eq 18, higher is better) |" in header and "err_speed_m_s (Eq 19, lower is better)" in header
    assert "E_speed" not in header and rule.count("---") == 5
    row = F.table_row("x", 0.9, {"E_2.5": 0.8, "E_97.5": 0.95}, {"speed_m_s": 0.1}, ["speed_m_s"], "1.0")
    assert row == "| x | 0.900 | 0.800-0.950 | 0.100 | 1.0 |"


def _write_segments(path, segments, offsets):
    rows = ["obj_id,time_s,x_m,y_m,z_m"]
    for k, (seg, off) in enumerate(zip(segments, offsets)):
        for t, p in zip(seg["time_s"], seg["position_m"] + off):
            rows.append(f"{k},{t:.6f},{p[0]:.9f},{p[1]:.9f},{p[2]:.9f}")
    path.write_text("\n".join(rows) + "\n")


def test_paired_track_flights_take_no_wall_cut_so_their_spawn_draw_cannot_move_the_score(tmp_path):
    """The held-out flight segments, each moved to its own random point as `eval` on `track`
    moves them to the spawn, written with their references beside them (SIM.reference.csv): two
    draws of the points score the same E and errors, and with the wall cut at the flights' own
    extent (no reference file beside) they did not (the artefact paired_flights removes)."""
    from taichi_insect.rl.env.trajectories import real_flight_segments

    if not F.DATASETS["flydra"].exists():
        pytest.skip("the flydra tracks live in ../shared beside the checkout")
    segments = real_flight_segments("flydra:test")
    scores, unpaired = [], []
    for seed in (1, 2):
        offsets = np.random.default_rng(seed).uniform(-0.1, 0.1, (len(segments), 3))
        flights = tmp_path / f"draw{seed}.csv"
        _write_segments(flights, segments, offsets)
        bare, _, _ = F.compare("flydra:test", str(flights), bootstrap_samples=1)
        unpaired.append(bare)
        _write_segments(tmp_path / f"draw{seed}.reference.csv", segments, offsets)
        res, _, _ = F.compare("flydra:test", str(flights), bootstrap_samples=1)
        assert not res["candidate_wall_cut"] and bare["candidate_wall_cut"]
        scores.append(res)
    assert scores[0]["E"] == pytest.approx(scores[1]["E"], abs=1e-12)
    for m in F.METRICS:
        assert scores[0]["errors"][m] == pytest.approx(scores[1]["errors"][m], abs=1e-12)
    assert scores[0]["E"] > 0.9  # the held-out paths themselves, flown perfectly
    assert max(abs(unpaired[0]["errors"][m] - unpaired[1]["errors"][m]) for m in F.METRICS) > 1e-3
