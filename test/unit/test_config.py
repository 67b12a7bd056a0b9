"""pr2_perception.perception.config: typed PipelineConfig from YAML / dict, with validation naming the offending key."""
import copy
import dataclasses
from pathlib import Path

import pytest
import yaml

from pr2_perception.perception.config import (
    BACKENDS, FILTER_STAGES, ClusteringConfig, ConfigError, OutlierRemovalConfig, PassthroughLimit, PipelineConfig,
    PlaneConfig, VoxelGridConfig, flat_parameters, from_flat, to_flat,
)

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"
DEFAULT_CONFIG = CONFIG_DIR / "perception.yaml"
SEED_CONFIG = CONFIG_DIR / "perception_seed.yaml"


def _plain(value):
    """Tuples -> lists, recursively, so to_dict() compares with parsed YAML."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _leaves(tree, prefix=""):
    """{'voxel_grid.leaf_size_m': 0.01, 'passthrough': [...], ...}: sections flattened one level."""
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_leaves(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


@pytest.mark.parametrize("path", [DEFAULT_CONFIG, SEED_CONFIG], ids=["perception", "perception_seed"])
def test_shipped_yaml_loads_and_matches_file(path):
    cfg = PipelineConfig.from_yaml(path)
    assert isinstance(cfg, PipelineConfig)
    with open(path) as f:
        raw = yaml.safe_load(f)
    loaded = _leaves(_plain(cfg.to_dict()))
    defaults = _leaves(_plain(PipelineConfig().to_dict()))
    file_leaves = _leaves(raw)
    assert set(file_leaves) <= set(loaded)
    for key, value in file_leaves.items():  # every value in the file arrives
        assert loaded[key] == value, key
    for key in set(loaded) - set(file_leaves):  # everything else keeps the dataclass default
        assert loaded[key] == defaults[key], key
    assert isinstance(cfg.filter_order, tuple) and isinstance(cfg.passthrough, tuple)
    assert all(isinstance(p, PassthroughLimit) for p in cfg.passthrough)


def test_default_yaml_equals_dataclass_defaults():
    """PipelineConfig() is the tuned default, and perception.yaml spells out exactly those values."""
    cfg = PipelineConfig.from_yaml(DEFAULT_CONFIG)
    assert cfg == PipelineConfig()
    assert cfg.voxel_grid.min_points_per_voxel == 3  # the stage that drops lone noise points


def test_seed_yaml_values():
    cfg = PipelineConfig.from_yaml(SEED_CONFIG)
    assert cfg.filter_order == ("outlier_removal", "voxel_grid", "passthrough")
    assert cfg.outlier_removal == OutlierRemovalConfig(True, 3, 0.00001)
    assert cfg.clustering == ClusteringConfig(0.05, 10, 2000)
    assert cfg.max_input_points == PipelineConfig().max_input_points  # not in the file: default


def test_partial_dict_keeps_defaults():
    cfg = PipelineConfig.from_dict({"voxel_grid": {"leaf_size_m": 0.02}, "clustering": {"min_cluster_size": 5}})
    assert cfg.voxel_grid == VoxelGridConfig(leaf_size_m=0.02)
    assert cfg.clustering == ClusteringConfig(min_cluster_size=5)
    assert cfg.plane == PlaneConfig() and cfg.outlier_removal == OutlierRemovalConfig()
    assert cfg.passthrough == PipelineConfig().passthrough
    assert PipelineConfig.from_dict(None) == PipelineConfig() == PipelineConfig.from_dict({})


def test_types_are_coerced():
    cfg = PipelineConfig.from_dict({"voxel_grid": {"leaf_size_m": 1}, "outlier_removal": {"mean_k": 10},
                                    "passthrough": [{"axis": "z", "min_m": 0, "max_m": 1}]})
    assert type(cfg.voxel_grid.leaf_size_m) is float and type(cfg.outlier_removal.mean_k) is int
    with pytest.raises(ConfigError, match=r"outlier_removal\.mean_k = 10\.0: expected a whole number"):
        PipelineConfig.from_dict({"outlier_removal": {"mean_k": 10.0}})  # strict: a float is not a count
    assert cfg.passthrough == (PassthroughLimit("z", 0.0, 1.0),)
    assert type(cfg.passthrough[0].min_m) is float


def test_config_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        PipelineConfig().backend = "pcl"


def _default_dict():
    with open(DEFAULT_CONFIG) as f:
        return yaml.safe_load(f)


def _with(path, value):
    """The shipped defaults as a dict, with one value set; path like ('passthrough', 1, 'min_m')."""
    data = copy.deepcopy(_default_dict())
    node = data
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    return data


BAD = {
    # id: (path into the dict, bad value, key path the message must name, extra text the message must contain)
    "unknown-top-level": (("voxel_gird",), {"leaf_size_m": 0.01}, "voxel_gird", "unknown key"),
    "unknown-nested": (("voxel_grid", "leaf_size"), 0.01, "voxel_grid.leaf_size", "unknown key"),
    "unknown-passthrough-key": (("passthrough", 0, "minimum"), 0.1, "passthrough[0].minimum", "unknown key"),
    "negative-leaf": (("voxel_grid", "leaf_size_m"), -0.01, "voxel_grid.leaf_size_m", "> 0"),
    "zero-leaf": (("voxel_grid", "leaf_size_m"), 0, "voxel_grid.leaf_size_m", "> 0"),
    "min-cluster-gt-max": (("clustering", "min_cluster_size"), 30000, "clustering.min_cluster_size",
                           "max_cluster_size"),
    "passthrough-min-eq-max": (("passthrough", 1, "min_m"), 0.5, "passthrough[1].min_m", "max_m"),
    "passthrough-min-gt-max": (("passthrough", 1, "min_m"), 0.7, "passthrough[1].min_m", "max_m"),
    "bad-axis": (("passthrough", 0, "axis"), "w", "passthrough[0].axis", "one of x, y, z"),
    "unknown-backend": (("backend",), "cuda", "backend", "auto"),
    "non-integer-mean_k": (("outlier_removal", "mean_k"), 10.5, "outlier_removal.mean_k", "whole number"),
    "infinite-mean_k": (("outlier_removal", "mean_k"), float("inf"), "outlier_removal.mean_k", ""),
    "nan-mean_k": (("outlier_removal", "mean_k"), float("nan"), "outlier_removal.mean_k", ""),
    "string-mean_k": (("outlier_removal", "mean_k"), "10", "outlier_removal.mean_k", "whole number"),
    "bool-for-float": (("voxel_grid", "leaf_size_m"), True, "voxel_grid.leaf_size_m", "number"),
    "bool-for-int": (("plane", "max_iterations"), False, "plane.max_iterations", "whole number"),
    "nan-for-float": (("plane", "distance_threshold_m"), float("nan"), "plane.distance_threshold_m", "finite"),
    "number-for-bool": (("outlier_removal", "enabled"), 1, "outlier_removal.enabled", "true or false"),
    "number-for-axis": (("passthrough", 0, "axis"), 2, "passthrough[0].axis", "string"),
    "mean_k-zero": (("outlier_removal", "mean_k"), 0, "outlier_removal.mean_k", ">= 1"),
    "min-inliers-2": (("plane", "min_inliers"), 2, "plane.min_inliers", ">= 3"),
    "max-input-zero": (("max_input_points",), 0, "max_input_points", ">= 1"),
    "unknown-stage": (("filter_order",), ["passthrough", "median", "voxel_grid"], "filter_order", "median"),
    "duplicated-stage": (("filter_order",), ["passthrough", "voxel_grid", "passthrough"], "filter_order", "twice"),
    "filter-order-not-list": (("filter_order",), "passthrough", "filter_order", "list"),
    "passthrough-not-list": (("passthrough",), {"axis": "z"}, "passthrough", "list"),
    "passthrough-item-not-mapping": (("passthrough", 0), "z", "passthrough[0]", "mapping"),
    "section-not-mapping": (("plane",), [0.01], "plane", "mapping"),
}


@pytest.mark.parametrize("case", list(BAD.values()), ids=list(BAD))
def test_bad_value_raises_naming_key(case):
    path, value, key, text = case
    with pytest.raises(ConfigError) as info:
        PipelineConfig.from_dict(_with(path, value))
    message = str(info.value)
    assert key in message
    assert text in message


def test_passthrough_limit_missing_field():
    data = _with(("passthrough", 0), {"axis": "z", "min_m": 0.6})
    with pytest.raises(ConfigError, match=r"passthrough\[0\]\.max_m"):
        PipelineConfig.from_dict(data)


@pytest.mark.parametrize("data", [["backend", "pcl"], "backend: pcl", 3], ids=["list", "str", "int"])
def test_non_mapping_dict_input_raises_config_error(data):
    with pytest.raises(ConfigError, match="mapping"):
        PipelineConfig.from_dict(data)


def test_configs_built_in_code_are_checked_too():
    """A config is checked when it is made, in code as from a file: an invalid one cannot exist."""
    with pytest.raises(ConfigError, match=r"leaf_size_m = -1\.0: must be > 0"):
        VoxelGridConfig(leaf_size_m=-1)
    with pytest.raises(ConfigError, match=r"axis = 'q': must be one of x, y, z"):
        PassthroughLimit("q", 0, 1)
    with pytest.raises(ConfigError, match="min_m = 1.0: must be < max_m"):
        PassthroughLimit("z", 1, 0)
    with pytest.raises(ConfigError, match="filter_order"):
        PipelineConfig(filter_order=("passthrough", "passthrough"))
    with pytest.raises(ConfigError, match=r"passthrough\[0\]: expected a mapping, got 'z'"):
        PipelineConfig(passthrough=("z",))


def test_constants():
    assert set(PipelineConfig().filter_order) == set(FILTER_STAGES)
    assert PipelineConfig().backend in BACKENDS


# --- YAML files ---

def test_invalid_yaml_file_names_path(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("voxel_grid: {leaf_size_m: 0.01\nplane: [\n")
    with pytest.raises(ConfigError) as info:
        PipelineConfig.from_yaml(path)
    assert str(path) in str(info.value) and "YAML" in str(info.value)


def test_missing_file_names_path(tmp_path):
    path = tmp_path / "nope" / "perception.yaml"
    with pytest.raises(ConfigError) as info:
        PipelineConfig.from_yaml(path)
    assert str(path) in str(info.value)


def test_yaml_top_level_not_mapping(tmp_path):
    path = tmp_path / "list.yaml"
    path.write_text("- backend: pcl\n")
    with pytest.raises(ConfigError, match="mapping") as info:
        PipelineConfig.from_yaml(path)
    assert str(path) in str(info.value)


def test_yaml_bad_value_names_path_and_key(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("passthrough:\n  - {axis: z, min_m: 0.6, max_m: 1.1}\n  - {axis: y, min_m: 0.5, max_m: -0.5}\n")
    with pytest.raises(ConfigError) as info:
        PipelineConfig.from_yaml(path)
    assert str(path) in str(info.value) and "passthrough[1].min_m" in str(info.value)


def test_empty_yaml_file_is_defaults(tmp_path):
    path = tmp_path / "empty.yaml"
    path.write_text("# nothing\n")
    assert PipelineConfig.from_yaml(path) == PipelineConfig()


# --- the flat view (dynamic_reconfigure) ---

@pytest.mark.parametrize("path", [DEFAULT_CONFIG, SEED_CONFIG], ids=["perception", "perception_seed"])
def test_flat_view_round_trips(path):
    config = PipelineConfig.from_yaml(path)
    flat = to_flat(config)
    assert set(flat) == {name for name, *_ in flat_parameters()}
    assert from_flat(flat) == config
    assert {type(flat[name]) for name, kind, *_ in flat_parameters() if kind is float} == {float}


def test_flat_defaults_are_the_config_defaults():
    defaults = {name: default for name, _, default, _ in flat_parameters()}
    assert from_flat(defaults) == PipelineConfig()


@pytest.mark.parametrize("change, message", [
    ({"voxel_grid_leaf_size_m": -0.01}, "voxel_grid_leaf_size_m = -0.01: must be > 0"),
    ({"clustering_min_cluster_size": 30000}, "clustering_min_cluster_size = 30000: must be <= max_cluster_size"),
    ({"filter_stages": "passthrough,median"}, "filter_stages = 'median'"),
    ({"backend": "cuda"}, "backend = 'cuda': must be one of"),
    ({"plane_max_iterations": 2.5}, "plane_max_iterations = 2.5: expected a whole number"),
    ({"passthrough_z_min_m": 2.0}, "passthrough_z_min_m = 2.0: must be < max_m"),
    ({"passthrough_y_max_m": float("nan")}, "passthrough_y_max_m = nan: expected a finite number"),
    ({"passthrough_x_enabled": 1}, "passthrough_x_enabled = 1: expected true or false"),
])
def test_flat_values_are_checked_naming_the_flat_parameter(change, message):
    flat = dict(to_flat(PipelineConfig()), **change)
    with pytest.raises(ConfigError) as info:
        from_flat(flat)
    assert message in str(info.value)


def test_flat_passthrough_axes():
    flat = dict(to_flat(PipelineConfig()), passthrough_x_enabled=True, passthrough_x_min_m=0.2,
                passthrough_x_max_m=0.9, passthrough_y_enabled=False)
    assert from_flat(flat).passthrough == (PassthroughLimit("z", 0.6, 1.1), PassthroughLimit("x", 0.2, 0.9))
    with pytest.raises(ConfigError, match="max_input_points is required"):
        from_flat({k: v for k, v in flat.items() if k != "max_input_points"})
