"""Size and build time of Baxter's viewer meshes per decimation ratio.

    .venv/bin/python bench/meshes.py [--ratios 1.0 0.25 0.1] [--flat]

For each ratio: bytes one viewer receives (every mesh node, arms sent twice) and the unique
bytes held in memory, vertices and faces, the cold build time (empty cache directory) and the
warm start time (memory caches dropped, blobs read back from disk). --flat measures the variant
without normals (meshes.SMOOTH_NORMALS = False): smaller, shaded flat (faceted) by three.js.
"""

from __future__ import annotations

import sys
from pathlib import Path

# Run as a script, this file's folder comes first on the path, where bench/planners.py and
# bench/http.py would hide the planners package and the standard library's http.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

from planners import meshes  # noqa: E402

DEFAULT_RATIOS = (1.0, 0.25, 0.1)


def _forget_memory() -> None:
    # What a new process starts with: no cached visuals, no source hash.
    meshes._cached_visuals.cache_clear()
    meshes._source_digest.cache_clear()


def bench(ratio: float, cache_dir: str) -> dict[str, float]:
    _forget_memory()
    start = time.perf_counter()
    visuals = meshes.robot_visuals(ratio=ratio, cache_dir=cache_dir)
    cold = time.perf_counter() - start

    _forget_memory()
    start = time.perf_counter()
    warm_visuals = meshes.robot_visuals(ratio=ratio, cache_dir=cache_dir)
    warm = time.perf_counter() - start
    if [v.glb for v in warm_visuals] != [v.glb for v in visuals]:
        raise RuntimeError("warm start returned different bytes")

    stats = meshes.summary(visuals)
    return {
        "ratio": ratio,
        "mb": stats.glb_bytes / 1e6,
        "unique_mb": stats.unique_glb_bytes / 1e6,
        "vertices": stats.vertices,
        "faces": stats.faces,
        "cold_s": cold,
        "warm_s": warm,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ratios", type=float, nargs="+", default=list(DEFAULT_RATIOS))
    parser.add_argument("--flat", action="store_true", help="GLBs without normals")
    args = parser.parse_args()
    meshes.SMOOTH_NORMALS = not args.flat  # part of the cache key
    header = (
        f"{'ratio':>6} {'sent MB':>8} {'unique MB':>9} {'vertices':>9} {'faces':>8} "
        f"{'cold s':>7} {'warm s':>7}"
    )
    print(header)
    with tempfile.TemporaryDirectory(prefix="mesh_bench_") as cache_dir:
        for ratio in args.ratios:
            r = bench(ratio, cache_dir)
            print(
                f"{r['ratio']:>6.2f} {r['mb']:>8.2f} {r['unique_mb']:>9.2f} "
                f"{r['vertices']:>9,d} {r['faces']:>8,d} {r['cold_s']:>7.2f} "
                f"{r['warm_s']:>7.3f}"
            )


if __name__ == "__main__":
    main()
