"""Collision map: table + surroundings + objects, the pick target removed."""
from types import SimpleNamespace

import numpy as np

from pr2_perception.manipulation.collision_map import LOOK_AROUND_YAWS, CollisionMap, dense, thin


def blob(centre, n=500, seed=0):
    rng = np.random.default_rng(seed)
    pts = np.zeros((n, 4), np.float32)
    pts[:, :3] = rng.normal(centre, 0.02, size=(n, 3))
    return pts


def recognition():
    objects = [SimpleNamespace(label="soap", confidence=0.9, full_cluster=blob((0.5, 0.0, 0.7))),
               SimpleNamespace(label="glue", confidence=0.8, full_cluster=blob((0.6, 0.2, 0.7), seed=1)),
               SimpleNamespace(label="soap", confidence=0.7, full_cluster=blob((0.4, -0.2, 0.7), seed=2))]
    table = np.zeros((2000, 4), np.float32)
    table[:, 0] = np.linspace(0.33, 0.87, 2000)
    table[:, 2] = 0.61
    return SimpleNamespace(pipeline=SimpleNamespace(table=table), objects=objects)


def test_target_removed_others_kept():
    cmap = CollisionMap()
    cmap.set_scene(recognition())
    everything = cmap.without("nothing_by_that_name")
    no_soap = cmap.without("soap")
    near = lambda pts, c: (np.linalg.norm(pts[:, :3] - np.array(c), axis=1) < 0.06).sum()  # noqa: E731
    assert near(everything, (0.5, 0, 0.7)) > 0 and near(no_soap, (0.5, 0, 0.7)) == 0   # the confident soap goes
    assert near(no_soap, (0.4, -0.2, 0.7)) > 0        # the other "soap" is still an obstacle
    assert near(no_soap, (0.6, 0.2, 0.7)) > 0
    assert (np.abs(no_soap[:, 2] - 0.61) < 1e-6).sum() > 0   # the table is in it


def test_surroundings_drop_floor_and_far_points_and_are_thinned():
    cmap = CollisionMap(leaf_size_m=0.02)
    side = blob((0.0, 0.7, 0.4), n=5000)
    floor = blob((0.0, 0.7, 0.0), n=100)
    floor[:, 2] = 0.0
    far = blob((4.0, 0.0, 0.5), n=100)
    cmap.add_surroundings(np.vstack([side, floor, far]))
    pts = cmap.surroundings
    assert len(pts) < len(side) and (pts[:, 2] > 0.05).all() and (np.linalg.norm(pts[:, :2], axis=1) < 3).all()
    assert len(np.unique(np.floor(pts[:, :3] / 0.02).astype(int), axis=0)) == len(pts)   # one per voxel


def test_thin_empty():
    assert thin(np.zeros((0, 4)), 0.02).shape == (0, 4)


def test_dense_drops_the_scattered_noise():
    rng = np.random.default_rng(3)
    surface = np.column_stack([rng.uniform(0, 0.2, 4000), rng.uniform(0, 0.2, 4000), np.full(4000, 0.61)])
    noise = np.column_stack([rng.uniform(-1, 1, 200), rng.uniform(-1, 1, 200), rng.uniform(0.6, 1.5, 200)])
    kept = dense(np.vstack([surface, noise]), 0.02, 6)
    assert len(kept) >= 0.95 * len(surface) and (kept[:, 2] > 0.62).sum() <= 2


def test_surroundings_over_the_table_count_only_from_the_latest_recognition():
    """A look-around cloud shows objects on the table too; once picked, they must not stay in the map."""
    cmap = CollisionMap()
    rec = recognition()
    x, y = np.meshgrid(np.linspace(0.33, 0.87, 60), np.linspace(-0.45, 0.45, 90))
    rec.pipeline.table = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 0.61), np.zeros(x.size)])
    cmap.set_scene(rec)
    old_object = blob((0.7, -0.1, 0.7), n=2000)             # on the table when the robot looked around
    side_table = blob((0.0, 0.7, 0.61), n=2000)
    cmap.add_surroundings(np.vstack([old_object, side_table]))
    pts = cmap.without("soap")
    near = lambda c: (np.linalg.norm(pts[:, :3] - np.array(c), axis=1) < 0.05).sum()  # noqa: E731
    assert near((0.7, -0.1, 0.7)) == 0 and near((0.0, 0.7, 0.61)) > 0


def test_surroundings_in_a_hole_of_the_latest_table_are_dropped_too():
    """Where an object stood, and in the shadow of the one in front of it, the latest look shows no table: a snack
    box seen looking around, picked since, must not stay there (10 cm from the nearest table point seen). What
    stands beside the table (a side table's dropbox) stays."""
    cmap = CollisionMap()
    rec = recognition()
    x, y = np.meshgrid(np.arange(0.33, 0.87, 0.005), np.arange(-0.45, 0.45, 0.005))
    hole = (np.abs(x - 0.65) < 0.1) & (np.abs(y - 0.05) < 0.1)
    rec.pipeline.table = np.column_stack([x[~hole], y[~hole], np.full((~hole).sum(), 0.61),
                                          np.zeros((~hole).sum())])
    cmap.set_scene(rec)
    cmap.add_surroundings(np.vstack([blob((0.65, 0.05, 0.75), n=2000), blob((0.0, 0.7, 0.7), n=2000, seed=1)]))
    pts = cmap.without("soap")
    near = lambda c: (np.linalg.norm(pts[:, :3] - np.array(c), axis=1) < 0.05).sum()  # noqa: E731
    assert near((0.65, 0.05, 0.75)) == 0 and near((0.0, 0.7, 0.7)) > 0


def test_look_around_yaws_face_both_side_tables():
    assert len(LOOK_AROUND_YAWS) == 2 and LOOK_AROUND_YAWS[0] > 0 > LOOK_AROUND_YAWS[1]


def test_the_robots_own_base_seen_in_a_look_is_not_an_obstacle():
    """The head camera sees the top of the base (z 0.31, |x|, |y| < 0.335 in the robot's frame) in every look;
    turned away later, those points would stand where the base sweeps. Cut at the look's heading only: the same
    place seen from another heading, or a table edge just beyond the footprint, stays."""
    base = blob((0.28, 0.0, 0.31), n=3000)
    base[:, 1] = np.linspace(-0.32, 0.32, len(base))
    table_edge = blob((0.40, 0.0, 0.61), n=3000)
    cmap = CollisionMap()
    turned = 0.95
    c, s = np.cos(turned), np.sin(turned)
    seen_turned = base.copy()
    seen_turned[:, 0], seen_turned[:, 1] = c * base[:, 0] - s * base[:, 1], s * base[:, 0] + c * base[:, 1]
    cmap.add_surroundings(np.vstack([seen_turned, table_edge]), turned)
    pts = cmap.surroundings
    assert (pts[:, 2] < 0.45).sum() == 0 and (pts[:, 2] > 0.55).sum() > 0
    other = CollisionMap()
    other.add_surroundings(seen_turned, 0.0)      # the same points, said to be seen facing ahead: not its base
    assert (np.abs(other.surroundings[:, 2] - 0.31) < 0.1).sum() > 0


def test_each_area_keeps_its_latest_look():
    """Looks at two headings both stay (the wing behind the robot is still there); a new look at one heading
    replaces that heading's last one only (an object picked there is gone)."""
    cmap = CollisionMap()
    left_table, right_table = blob((0.0, 0.7, 0.55), n=2000), blob((0.0, -0.7, 0.55), n=2000, seed=4)
    left_table[:, 2] = right_table[:, 2] = 0.55                # flat tops
    cmap.set_seen(left_table, [("book", 0.9, blob((0.0, 0.7, 0.62), seed=5))], area=90)
    cmap.set_seen(right_table, [("soap", 0.9, blob((0.0, -0.7, 0.62), seed=6))], area=-90)
    near = lambda pts, c: (np.linalg.norm(pts[:, :3] - np.array(c), axis=1) < 0.03).sum()  # noqa: E731
    pts = cmap.without("nothing")
    assert near(pts, (0.0, 0.7, 0.62)) > 0 and near(pts, (0.0, -0.7, 0.62)) > 0
    assert [label for label, _, _ in cmap.objects] == ["book", "soap"]
    cmap.set_seen(left_table, [], area=90)                    # the book picked
    pts = cmap.without("nothing")
    assert near(pts, (0.0, 0.7, 0.62)) == 0 and near(pts, (0.0, -0.7, 0.62)) > 0
    assert near(pts, (0.0, 0.7, 0.55)) > 0                    # its table stays
