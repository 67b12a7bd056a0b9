"""training.fit: the --search grid ranks candidates by cross-validated accuracy (a grid whose points really differ,
so a wrong ranking shows), and its option parsing."""
import numpy as np
import pytest

from pr2_perception.perception.config import ConfigError
from pr2_perception.perception.features import FeatureConfig
from pr2_perception.training.fit import SearchGrid, search
from pr2_perception.training.training_set import TrainingSet

CONFIG = FeatureConfig(color_bins=2, normal_bins=2)   # 12 features


def _overlapping_classes(seed=0, n=30):
    """Two classes 1.2 sigma apart in every feature: a smooth boundary generalises, a very narrow RBF (gamma 1000,
    one bump per training point) cannot, so the grid's points score clearly differently."""
    rng = np.random.default_rng(seed)
    X = np.vstack([rng.normal(0.0, 1.0, (n, CONFIG.n_features)), rng.normal(1.2, 1.0, (n, CONFIG.n_features))])
    y = np.repeat(["soap", "glue"], n)
    return TrainingSet(X, y, CONFIG, ["soap", "glue"], [n, n], [0, 0], [0, 0])


def test_search_ranks_by_cross_validated_accuracy():
    data = _overlapping_classes()
    grid = SearchGrid(kernels=("rbf",), C=(1.0,), gamma=(1000.0, "scale"), color_bins=(2,), normal_bins=(2,),
                      shape=(False,))
    ranked = search(data, CONFIG, grid, current=("rbf", 1.0, 1000.0), folds=3, seed=0, log=lambda *_: None)
    assert [c.gamma for c in ranked] == ["scale", 1000.0]   # the current setting is first in the grid, yet loses
    assert ranked[0].mean > ranked[1].mean + 0.2
    assert all(a.mean >= b.mean for a, b in zip(ranked, ranked[1:]))


def test_search_covers_the_whole_grid_and_ties_keep_the_current_settings():
    data = _overlapping_classes()
    grid = SearchGrid(kernels=("linear", "rbf"), C=(10.0, 1.0), gamma=("scale",), color_bins=(2,), normal_bins=(2,),
                      shape=(False,))
    ranked = search(data, CONFIG, grid, current=("linear", 1.0, "scale"), folds=3, seed=0, log=lambda *_: None)
    assert sorted((c.kernel, c.C) for c in ranked) == [("linear", 1.0), ("linear", 10.0), ("rbf", 1.0),
                                                      ("rbf", 10.0)]
    best = [c for c in ranked if c.mean == ranked[0].mean and c.std == ranked[0].std]
    assert best[0] is ranked[0]
    if any((c.kernel, c.C) == ("linear", 1.0) for c in best):  # a tie with the current settings keeps them
        assert (ranked[0].kernel, ranked[0].C) == ("linear", 1.0)


def test_grid_from_option_strings():
    grid = SearchGrid.from_strings(kernels="linear, rbf", C="1,10", gamma="scale,0.5", shape="on,off")
    assert grid.kernels == ("linear", "rbf") and grid.C == (1.0, 10.0) and grid.gamma == ("scale", 0.5)
    assert grid.shape == (True, False) and grid.color_bins == SearchGrid().color_bins
    for bad in ({"C": ""}, {"gamma": "-1"}, {"shape": "maybe"}, {"color_bins": "a"}):
        with pytest.raises(ConfigError, match="search|gamma"):
            SearchGrid.from_strings(**bad)
