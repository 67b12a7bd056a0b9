"""evaluation.tuning and cli/tune_pipeline: the scoring on hand-made clusters with known truth, the search space,
the tuned YAML round trip, and a tiny end-to-end run (1 search scene, 1 held-out, a few trials, 320x240)."""
import argparse
import dataclasses
import re
import sys

import numpy as np
import pytest

from pr2_perception.cli import tune_pipeline
from pr2_perception.evaluation.clusters import score_clusters
from pr2_perception.evaluation.tuning import (CENTROID_COST_PER_MM, EXTRA_COST, SceneTruth, TuningError,
                                              base_params, config_of, config_yaml, load_optuna, pareto_front,
                                              score_scene, search_space, write_config)
from pr2_perception.perception.config import ConfigError, PipelineConfig
from pr2_perception.perception.pipeline import PipelineResult

# 20 input points: a (body 7) 0-7, b (body 8) 8-13, c (body 9) 14-17, table (body 2) 18-19
BODY = np.array([7] * 8 + [8] * 6 + [9] * 4 + [2] * 2)
POINTS = np.column_stack([np.arange(20, dtype=np.float32) * 0.01, np.zeros(20, np.float32),
                          np.full(20, 0.7, np.float32), np.zeros(20, np.float32)])


def _truth():
    names = {"a": 7, "b": 8, "c": 9}
    visible = {n: (POINTS[BODY == b, :3].astype(np.float64).mean(axis=0), int((BODY == b).sum()))
               for n, b in names.items()}
    return SceneTruth("hand-made", POINTS, BODY, names, visible, {n: v[1] for n, v in visible.items()})


def _result(groups):
    """A PipelineResult whose clusters stand for the given input points (one voxel representative each)."""
    groups = [np.asarray(g) for g in groups]
    return PipelineResult(clusters=[POINTS[g[:1]] for g in groups], cluster_sources=[g[:1] for g in groups],
                          cluster_members=groups, full_clusters=[POINTS[g] for g in groups])


A, B, C, TABLE = list(range(0, 8)), list(range(8, 14)), list(range(14, 18)), [18, 19]


def test_a_perfect_clustering_scores_100():
    score = score_scene(_result([A, B, C]), _truth())
    assert score.found == ["a", "b", "c"] and score.visible == 3 and score.extra == 0
    assert score.split == score.merged == score.partial == score.missing == []
    assert score.found_pct == 100.0 and score.quality() == pytest.approx(100.0)
    assert score.centroid_mm == pytest.approx(0.0, abs=1e-6)


def test_merge_split_extra_and_partial_are_counted():
    # a and c in one cluster (a 8:4, 67% pure): a merged, c missing; b in two halves: split; the table: extra
    score = score_scene(_result([A + C, B[:3], B[3:], TABLE]), _truth())
    assert score.found == [] and score.merged == ["a"] and score.missing == ["c"] and score.split == ["b"]
    assert score.extra == 1
    assert score.quality() == pytest.approx(100.0 * (0 - EXTRA_COST) / 3)
    # a pure cluster holding 3 of a's 8 points: partial; b found with one table point (6/7 < 0.9: merged)
    score = score_scene(_result([A[:3], B + [18], C]), _truth())
    assert score.partial == ["a"] and score.merged == ["b"] and score.found == ["c"]


def test_a_few_stray_points_and_a_centroid_offset_still_count_as_found():
    truth = _truth()
    moved = dataclasses.replace(truth, visible=dict(truth.visible, a=(truth.visible["a"][0] + [0.01, 0, 0], 8)))
    score = score_scene(_result([A[:5], B, C]), moved)  # 5 of 8 (>= 50%), pure
    assert score.found == ["a", "b", "c"]
    # a's cluster centroid is at x 20 mm, its moved truth at 35 + 10 mm: 25 mm off, a mean of 25/3 over 3 objects
    assert score.centroid_mm == pytest.approx(25.0 / 3, abs=1e-3)
    assert score.quality() == pytest.approx(100.0 - CENTROID_COST_PER_MM * score.centroid_mm)


def test_score_clusters_counts_full_resolution_members_when_asked():
    labels = np.where(BODY == 7, 1, 0)
    result = _result([A + TABLE])          # one representative (point 0) stands for a and the table
    assert score_clusters(result, labels, 1).clusters[0].purity == 1.0
    full = score_clusters(result, labels, 1, full_resolution=True).clusters[0]
    assert full.size == 10 and full.purity == 0.8 and full.label_counts == {0: 2, 1: 8}


def test_the_search_space_holds_the_base_config_exactly(default_config):
    space = search_space(default_config)
    assert {"voxel_grid.leaf_size_m", "voxel_grid.min_points_per_voxel", "plane.distance_threshold_m",
            "clustering.cluster_tolerance_m", "clustering.min_cluster_size", "clustering.max_cluster_size",
            "passthrough.z.min_m", "passthrough.y.max_m"} <= set(space)
    params = base_params(default_config, space)
    for name, value in params.items():
        assert space[name]["low"] <= value <= space[name]["high"], name
    assert config_of(default_config, space, params) == default_config
    changed = config_of(default_config, space, dict(params, **{"clustering.cluster_tolerance_m": 0.0105,
                                                               "passthrough.z.max_m": 1.05}))
    assert changed.clustering.cluster_tolerance_m == 0.0105 and changed.passthrough[0].max_m == 1.05
    assert changed.splitting == default_config.splitting and changed.object_filter == default_config.object_filter
    with pytest.raises(ConfigError):   # an invalid combination: a pruned trial
        config_of(default_config, space, dict(params, **{"passthrough.y.min_m": 0.6}))


def test_the_tuned_yaml_round_trips(default_config, tmp_path):
    space = search_space(default_config)
    tuned = config_of(default_config, space, dict(base_params(default_config, space),
                                                  **{"voxel_grid.leaf_size_m": 0.0085, "passthrough.y.min_m": -0.43}))
    path = write_config(tmp_path / "tuned.yaml", tuned, "made by a test\nsecond line")
    assert PipelineConfig.from_yaml(path) == tuned
    text = path.read_text()
    assert text.startswith("# made by a test\n# second line\n")
    assert "- {axis: z, min_m: 0.6, max_m: 1.1}" in text and "leaf_size_m: 0.0085" in text
    assert config_yaml(default_config).count("\n") > 20 and not list(tmp_path.glob(".*.tmp"))


def test_pareto_front():
    points = [(10.0, 90.0), (5.0, 80.0), (20.0, 95.0), (12.0, 85.0), (5.0, 70.0)]
    assert pareto_front(points) == [1, 0, 2]


def test_missing_optuna_is_one_clear_line(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "optuna", None)   # `import optuna` raises ImportError
    with pytest.raises(TuningError, match="apt-get install python3-optuna"):
        load_optuna()
    assert tune_pipeline.main(["--out", str(tmp_path / "t.yaml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "apt-get install python3-optuna" in err
    assert not (tmp_path / "t.yaml").exists()


def test_bad_options_exit_2(tmp_path, capsys):
    assert tune_pipeline.main(["--gaps", "x", "--out", str(tmp_path / "t.yaml")]) == 2
    assert "--gaps" in capsys.readouterr().err
    assert tune_pipeline.main(["--base-config", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "t.yaml")]) == 2
    assert "none.yaml" in capsys.readouterr().err


# --- end to end, tiny: a few seconds ---

TINY = ["--scenes", "1", "--held-out", "1", "--width", "320", "--height", "240", "--objects", "3", "--seed", "3"]


@pytest.fixture(scope="module")
def tiny_scene(default_config_path):
    pytest.importorskip("optuna")
    args = tune_pipeline.build_parser().parse_args(TINY)
    return tune_pipeline.render_scenes(argparse.Namespace(**dict(vars(args), held_out=0)),
                                       PipelineConfig.from_yaml(default_config_path), ["book", "snacks", "glue",
                                                                                       "soap", "biscuits"], [0.03])


def test_the_search_repeats_for_a_seed(tiny_scene, default_config):
    from pr2_perception.evaluation.tuning import run_search
    runs = [run_search(default_config, tiny_scene, 6, seed=5, backend="auto") for _ in range(2)]
    assert [(r.params, r.quality) for r in runs[0]] == [(r.params, r.quality) for r in runs[1]]
    assert runs[0][0].config == default_config            # trial 0: the base config itself
    assert len({tuple(sorted(r.params.items())) for r in runs[0]}) > 1


def test_main_writes_yaml_png_and_the_table(tmp_path, capsys):
    pytest.importorskip("optuna")
    out = tmp_path / "tuned.yaml"
    assert tune_pipeline.main(TINY + ["--trials", "2", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "held out (1 scene: seed 1001" in printed and "never searched on" in printed
    rows = [line.split()[0] for line in printed.splitlines() if re.match(r"(default|tuned) +\d", line)]
    assert rows == ["default", "tuned"] * 2           # search scenes, then held out
    assert "clustering.cluster_tolerance_m" in printed
    assert isinstance(PipelineConfig.from_yaml(out), PipelineConfig)
    png = tmp_path / "tuned_tradeoff.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*.tmp"))
    # the same seed again: the same YAML, byte for byte (time is not in the objective by default)
    again = tmp_path / "again.yaml"
    assert tune_pipeline.main(TINY + ["--trials", "2", "--out", str(again), "--no-png"]) == 0
    assert again.read_text() == out.read_text() and not (tmp_path / "again_tradeoff.png").exists()


def test_simplify_undoes_the_changes_that_make_no_difference(tiny_scene, default_config):
    from pr2_perception.evaluation.tuning import TrialResult, evaluate, simplify
    space = search_space(default_config)
    params = dict(base_params(default_config, space), **{"passthrough.z.max_m": 1.15,        # above every object
                                                         "clustering.max_cluster_size": 90000})  # none that big
    config = config_of(default_config, space, params)
    score = evaluate(config, tiny_scene, "auto")
    simplified, reverted = simplify(default_config, TrialResult(7, params, score.quality(), score, config),
                                    tiny_scene, "auto")
    assert reverted == ["clustering.max_cluster_size", "passthrough.z.max_m"]
    assert simplified.config == default_config and simplified.number == 7
    assert simplified.quality == pytest.approx(score.quality())
