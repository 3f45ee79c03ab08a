#!/usr/bin/env python3
"""The automatic trace's peer: scikit-image thinning plus a skeleton-graph longest path (what
skan's tip-to-tip branch is), measured on the same synthetic paintings as sprig's gates.

    SPRIG_TRACE_PEER_DIR=DIR cargo test --test trace_auto -- --ignored   # writes the cases
    benches/trace_peers.py DIR                                          # measures the peer

Needs numpy, scipy, scikit-image and pillow (e.g. in a venv under /tmp); writes nothing.
Per case: interior (the path with one width trimmed at each end) mean / max distance to the true
spine, the worse end's distance to the true end, the width as twice the Euclidean distance
transform (mean, standard deviation, worst error), the path length against the true length, and
the median time of thinning + path over 5 runs (no file IO).
"""

import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree
from skimage.morphology import skeletonize


def longest_path(skeleton):
    """Pixel centres (x, y) of the longest shortest 8-connected path, and its length."""
    ys, xs = np.nonzero(skeleton)
    index = -np.ones(skeleton.shape, dtype=np.int64)
    index[ys, xs] = np.arange(len(xs))
    rows, cols, weights = [], [], []
    height, width = skeleton.shape
    for dy, dx in [(0, 1), (1, 0), (1, 1), (1, -1)]:
        ny, nx = ys + dy, xs + dx
        ok = (ny >= 0) & (ny < height) & (nx >= 0) & (nx < width)
        ok[ok] &= skeleton[ny[ok], nx[ok]]
        rows.append(index[ys[ok], xs[ok]])
        cols.append(index[ny[ok], nx[ok]])
        weights.append(np.full(ok.sum(), math.sqrt(2.0) if dx and dy else 1.0))
    n = len(xs)
    graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    graph = graph.tocsr()
    distance = dijkstra(graph, directed=False, indices=0)
    a = int(np.nanargmax(np.where(np.isfinite(distance), distance, -1)))
    distance, previous = dijkstra(graph, directed=False, indices=a, return_predecessors=True)
    b = int(np.nanargmax(np.where(np.isfinite(distance), distance, -1)))
    path = []
    current = b
    while current >= 0:
        path.append((xs[current] + 0.5, ys[current] + 0.5))
        current = previous[current]
    return np.array(path), float(distance[b])


def measure(folder, name, method):
    rgba = np.asarray(Image.open(folder / f"{name}.tga").convert("RGBA"))
    truth = json.loads((folder / f"{name}.curve.json").read_text())
    width, true_length = truth["width"], truth["length"]
    curve = np.array(truth["points"])
    # Densify the true curve to 0.05 px so point distances are segment distances.
    dense = [curve[0]]
    for p, q in zip(curve[:-1], curve[1:]):
        steps = max(1, int(math.ceil(np.hypot(*(q - p)) / 0.05)))
        dense.extend(p + (q - p) * (t / steps) for t in range(1, steps + 1))
    tree = cKDTree(np.array(dense))
    mask = rgba[:, :, 3] >= 128

    times = []
    for _ in range(5):
        start = time.perf_counter()
        skeleton = skeletonize(mask, method=method)
        path, length = longest_path(skeleton)
        times.append(time.perf_counter() - start)

    walked = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
    interior = (walked >= width) & (walked <= walked[-1] - width)
    distances, _ = tree.query(path[interior])
    ends_truth = (curve[0], curve[-1])
    d = lambda u, v: float(np.hypot(*(u - v)))
    end_error = min(
        max(d(path[0], ends_truth[0]), d(path[-1], ends_truth[1])),
        max(d(path[0], ends_truth[1]), d(path[-1], ends_truth[0])),
    )
    edt = ndimage.distance_transform_edt(mask)
    pixels = path[interior].astype(int)
    widths = 2.0 * edt[pixels[:, 1] - 0, pixels[:, 0] - 0] if len(pixels) else np.array([0.0])
    return {
        "case": name,
        "method": method,
        "interior_mean": float(distances.mean()) if len(distances) else float("nan"),
        "interior_max": float(distances.max()) if len(distances) else float("nan"),
        "end_error": end_error,
        "width_2edt_mean": float(widths.mean()),
        "width_2edt_std": float(widths.std()),
        "width_2edt_max_error": float(np.abs(widths - width).max()),
        "path_length": length,
        "true_length": true_length,
        "median_seconds": statistics.median(times),
    }


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    folder = Path(sys.argv[1])
    names = sorted(p.name[: -len(".curve.json")] for p in folder.glob("*.curve.json"))
    for name in names:
        for method in ["zhang", "lee"]:
            print(json.dumps(measure(folder, name, method)))


if __name__ == "__main__":
    main()
