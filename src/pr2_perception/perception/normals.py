"""Surface normals in numpy: PCL's NormalEstimation (the seed's get_normals), one implementation for every backend.

A point's normal is the eigenvector of the smallest eigenvalue of its neighbourhood's covariance (itself and every
point within the radius, or its k nearest), solved in closed form for all points at once the way PCL's eigen33
does (the roots of the characteristic cubic, then the widest cross product of two rows of C - lambda*I), in
float64, and flipped to face the viewpoint. python-pcl's NormalEstimation gives the same normals to ~1e-6 (the test
compares them; Open3D's too), except at a point with 3-5 neighbours seen edge-on, where float32 or float64 decides
an arbitrary sign. Neighbourhoods come from one KD-tree pair search over every cluster of a frame, or from the pairs
the caller already has (the pipeline's clustering searches once for both), and never cross a cluster. Scene 3's
eight clusters at 640x480: python-pcl took 3.9 ms, one call per cluster; this takes 2.2 ms with its own search and
1.5 ms with the pipeline's pairs (measured around bench/callback_bench.py's callback).
"""
import numpy as np
from scipy.sparse import coo_matrix
from scipy.spatial import cKDTree

from ..head_camera import HEAD_CAMERA_XYZ
from .clustering import neighbour_pairs

# moments per point: count, x, y, z, xx, xy, xz, yy, yz, zz (coordinates centred per group)
_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def neighbourhood(radius_m, max_nn):
    """(radius_m, max_nn) for normal estimation, checked: exactly one must be set (FeatureConfig)."""
    radius_m, max_nn = float(radius_m or 0), int(max_nn or 0)
    if (radius_m > 0) == (max_nn > 0):
        raise ValueError(f"estimate_normals: set exactly one of radius_m ({radius_m}) and max_nn ({max_nn})")
    return radius_m, max_nn


def estimate_normals(points, radius_m=0.03, max_nn=0, viewpoint=HEAD_CAMERA_XYZ, groups=None, pairs=None):
    """(N,3) float32 unit normals of (N,3|4) points by PCA of each point's neighbourhood, facing `viewpoint`.

    The neighbourhood is the point and every point within radius_m (PCL's setRadiusSearch, the seed's 0.03 m), or,
    with radius_m 0, its max_nn nearest points, itself included (setKSearch). A point with fewer than 3 gets NaN,
    as in PCL; every other normal n at p has dot(n, viewpoint - p) >= 0 (PCL's flipNormalTowardsViewpoint).
    groups: (N,) ints, neighbourhoods stay within a group (a frame's clusters in one call). pairs: (P,2) index pairs
    (i, j), each once, of exactly the points of one group at most radius_m apart, when the caller has them (the
    pipeline's cluster_pairs); they are taken as given.
    """
    xyz = np.asarray(points)[:, :3].astype(np.float64)
    radius_m, max_nn = neighbourhood(radius_m, max_nn)
    n = len(xyz)
    if n == 0:
        return np.empty((0, 3), dtype=np.float32)
    groups = np.zeros(n, dtype=np.int64) if groups is None else np.asarray(groups, dtype=np.int64)
    centred = _centred(xyz, groups)
    if radius_m > 0:
        if pairs is None:
            pairs = neighbour_pairs(xyz, radius_m)
            pairs = pairs[groups[pairs[:, 0]] == groups[pairs[:, 1]]]
        moments = _moments_of_pairs(centred, pairs)
    else:
        moments = _moments_of_nearest(centred, groups, max_nn)
    normals = _smallest_eigenvectors(moments)
    towards = np.asarray(viewpoint, dtype=np.float64)[None, :] - xyz
    normals[np.einsum("ij,ij->i", normals, towards) < 0] *= -1
    return normals.astype(np.float32)


def _centred(xyz, groups):
    """Coordinates minus their group's mean: the covariances below are E[xx] - E[x]E[x], exact in float64 only
    near the origin."""
    count = np.bincount(groups)
    means = np.column_stack([np.bincount(groups, weights=xyz[:, k], minlength=len(count)) for k in range(3)])
    return xyz - (means / np.maximum(count, 1)[:, None])[groups]


def _point_moments(centred):
    """(N,10) moments of each point, column-major: a sparse product takes a matrix column by column, and
    contiguous columns spare it a copy of each (0.13 ms a frame, measured)."""
    moments = np.empty((len(centred), 10), order="F")
    moments[:, 0] = 1.0
    moments[:, 1:4] = centred
    for k, (i, j) in enumerate(_UPPER, start=4):
        np.multiply(centred[:, i], centred[:, j], out=moments[:, k])
    return moments


def _moments_of_pairs(centred, pairs):
    """(N,10) sums of _point_moments over each point's neighbourhood: itself and both ends of its pairs. A COO
    product with the pairs and one with its transpose need no sort (building CSR from 30k pairs: 2 ms; one COO
    of the pairs both ways: 0.3 ms more than two, measured)."""
    n = len(centred)
    own = _point_moments(centred)
    if not len(pairs):
        return own
    upper = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return own + upper @ own + upper.T @ own


def _moments_of_nearest(centred, groups, k):
    """(N,10) moment sums over each point's k nearest points of its own group (fewer if the group is smaller)."""
    moments = np.zeros((len(centred), 10))
    own = _point_moments(centred)
    for group in np.unique(groups):
        rows = np.flatnonzero(groups == group)
        kk = min(k, len(rows))
        _, nearest = cKDTree(centred[rows]).query(centred[rows], k=kk)
        moments[rows] = own[rows][np.asarray(nearest).reshape(len(rows), kk)].sum(axis=1)
    return moments


def _smallest_eigenvectors(moments):
    """(N,3) float64 unit eigenvectors of the smallest eigenvalue of each neighbourhood's covariance; NaN where
    the neighbourhood has fewer than 3 points. Closed form on columns of entries (PCL's eigen33; a batched
    np.linalg.eigh costs 2 ms for 2.7k points): the trigonometric root of the characteristic cubic, then the
    longest cross product of two rows of C - lambda*I; eigh only where that is degenerate (the two smallest
    eigenvalues equal: no direction is defined, any unit vector in their plane is as right as PCL's)."""
    count = moments[:, 0]
    valid = count >= 3
    # rows: contiguous columns below (moments come column-major: all valid, the transpose is one already)
    m = (moments.T if valid.all() else np.ascontiguousarray(moments[valid].T)) / count[valid]
    mx, my, mz = m[1], m[2], m[3]
    c00, c01, c02 = m[4] - mx * mx, m[5] - mx * my, m[6] - mx * mz
    c11, c12, c22 = m[7] - my * my, m[8] - my * mz, m[9] - mz * mz
    q = (c00 + c11 + c22) / 3
    b00, b11, b22 = c00 - q, c11 - q, c22 - q
    p = np.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2 * (c01 * c01 + c02 * c02 + c12 * c12)) / 6)
    det = b00 * (b11 * b22 - c12 * c12) - c01 * (c01 * b22 - c12 * c02) + c02 * (c01 * c12 - b11 * c02)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.clip(det / (2 * p ** 3), -1.0, 1.0)
    smallest = q + 2 * p * np.cos(np.arccos(np.nan_to_num(r)) / 3 + 2 * np.pi / 3)
    a00, a11, a22 = c00 - smallest, c11 - smallest, c22 - smallest
    # rows (a00, c01, c02), (c01, a11, c12), (c02, c12, a22): the longest of their three cross products, kept
    # column by column (np.where) rather than stacked and indexed: a third of the time
    vx, vy, vz = c01 * c12 - c02 * a11, c02 * c01 - a00 * c12, a00 * a11 - c01 * c01
    longest = vx * vx + vy * vy + vz * vz
    for cross in ((c01 * a22 - c02 * c12, c02 * c02 - a00 * a22, a00 * c12 - c01 * c02),
                  (a11 * a22 - c12 * c12, c12 * c02 - c01 * a22, c01 * c12 - a11 * c02)):
        length = cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2]
        longer = length > longest
        vx, vy, vz = (np.where(longer, new, old) for new, old in zip(cross, (vx, vy, vz)))
        longest = np.where(longer, length, longest)
    vectors = np.column_stack([vx, vy, vz])
    size = a00 * a00 + a11 * a11 + a22 * a22 + 2 * (c01 * c01 + c02 * c02 + c12 * c12)
    degenerate = ~(longest > 1e-12 * size * size)
    if degenerate.any():
        cov = np.stack([c00, c01, c02, c01, c11, c12, c02, c12, c22], axis=1)[degenerate].reshape(-1, 3, 3)
        vectors[degenerate] = np.linalg.eigh(cov)[1][:, :, 0]
        longest[degenerate] = 1.0
    out = np.full((len(count), 3), np.nan)
    out[valid] = vectors / np.sqrt(longest)[:, None]
    return out
