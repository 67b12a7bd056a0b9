"""ObjectRecognizer: pipeline + classifier per cloud; low-confidence clusters become 'unknown'."""
import numpy as np
import pytest

from pr2_perception.perception.classifier import ObjectClassifier
from pr2_perception.perception.features import FeatureConfig, extract_features
from pr2_perception.perception.pipeline import PerceptionPipeline
from pr2_perception.perception.recognition import ObjectRecognizer
from pr2_perception.sim.synthetic import render_tabletop

CONFIG = FeatureConfig(include_shape=True)


@pytest.fixture(scope="module")
def trained():
    """A classifier trained on synthetic clusters labelled by ground truth (fine in a test), plus a held-out frame."""
    pipe = PerceptionPipeline()
    X, y = [], []
    for seed in range(4):
        frame = render_tabletop(seed=seed)
        result = pipe.run(frame.points)
        for cluster, source in zip(result.clusters, result.cluster_sources):
            label = np.bincount(frame.labels[source][frame.labels[source] > 0]).argmax()
            X.append(extract_features(cluster, CONFIG, pipe.backend))
            y.append(frame.objects[label - 1].name)
    return pipe, ObjectClassifier(CONFIG).fit(np.array(X), np.array(y)), render_tabletop(seed=11)


def test_recognizes_every_object_of_a_new_frame(trained):
    pipe, clf, frame = trained
    rec = ObjectRecognizer(pipe, clf, min_confidence=0.0).recognize(frame.points)
    assert sorted(rec.labels) == sorted(o.name for o in frame.objects)
    for obj in rec.objects:
        assert all(isinstance(v, float) for v in obj.centroid)
        np.testing.assert_allclose(obj.centroid, obj.full_cluster[:, :3].astype(np.float64).mean(axis=0))
        assert len(obj.full_cluster) > len(obj.cluster)
    assert {"features", "classify", "total"} <= set(rec.timings)


def test_below_the_threshold_is_unknown(trained):
    pipe, clf, frame = trained
    rec = ObjectRecognizer(pipe, clf, min_confidence=1.01).recognize(frame.points)  # nothing can be that sure
    assert rec.labels and set(rec.labels) == {"unknown"}


def test_empty_cloud_gives_no_objects(trained):
    pipe, clf, _ = trained
    rec = ObjectRecognizer(pipe, clf).recognize(np.zeros((0, 4), np.float32))
    assert rec.objects == [] and rec.pipeline.reason


def test_a_cloud_without_colour_gives_no_confident_label(trained):
    """Depth only (or colour the node could not read): every cluster is unknown at confidence 0, whatever the
    classifier would have guessed from the shape and normals alone."""
    pipe, clf, frame = trained
    rec = ObjectRecognizer(pipe, clf, min_confidence=0.0).recognize(frame.points[:, :3])
    assert len(rec.objects) == len(frame.objects)
    assert set(rec.labels) == {"unknown"} and all(o.confidence == 0.0 for o in rec.objects)


class _JoinsAnything:
    """A splitter whose classifier would accept any two clusters as one object of the named one's label."""

    def neighbours(self, cluster, others):
        return list(range(len(others)))

    def joined(self, full_a, full_b, label):
        from pr2_perception.perception.splitting import Part
        both = np.concatenate([full_a, full_b])
        return Part(label, 0.9, both, np.arange(len(both)))


def _object(label, probabilities, x):
    from pr2_perception.perception.recognition import _recognized
    cloud = np.array([[x, 0.0, 0.7, 0.0], [x + 0.01, 0.0, 0.7, 0.0]], dtype=np.float32)
    return _recognized(label, 0.0 if label == "unknown" else 0.9, cloud, cloud, np.arange(2),
                       probabilities=probabilities)


def test_an_unknown_cluster_joins_a_neighbour_only_when_likeliest_its_label():
    """A piece the SVM finds likeliest `book` (too unsure to name) is a piece of the book beside it and joins it; one
    likeliest `glue` is another object seen too little, and stays apart, whatever the join would say."""
    from pr2_perception.perception.recognition import _fragments_joined
    book = _object("book", {"book": 0.9, "glue": 0.1}, 0.5)
    for odds in ({"book": 0.4, "glue": 0.3, "soap": 0.3}, None):
        joined = _fragments_joined([book, _object("unknown", odds, 0.55)], _JoinsAnything())
        assert [(o.label, len(o.full_cluster)) for o in joined] == [("book", 4)], odds
    for odds in ({"book": 0.3, "glue": 0.4, "soap": 0.3}, {"glue": 0.45}):
        apart = _fragments_joined([book, _object("unknown", odds, 0.55)], _JoinsAnything())
        assert [(o.label, len(o.full_cluster)) for o in apart] == [("book", 2), ("unknown", 2)], odds
