"""SLAM kernels: the ahead-of-time build is used only when fresh; compiled code agrees with
the plain Python functions."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import numpy as np
import pytest

from server.slam import jit, tiles
from server.slam.grid import UNKNOWN
from server.slam.matcher import min_pyramid
from server.slam.tiles import TiledMap


def test_solve3_matches_lapack_with_and_without_pivoting() -> None:
    rng = np.random.default_rng(4)
    systems = [rng.normal(size=(3, 3)) + 3 * np.eye(3) for _ in range(20)]
    systems.append(np.array([[0.0, 2.0, 1.0], [1.0, 0.0, 3.0], [4.0, 1.0, 0.0]]))  # zero pivots
    for a in systems:
        b = rng.normal(size=3)
        np.testing.assert_allclose(tiles._solve3.py_func(a, b), np.linalg.solve(a, b), rtol=1e-10)


def _fake_build(digest: int) -> types.ModuleType:
    module = types.ModuleType(jit.AOT_MODULE)
    module.source_digest = lambda: digest  # type: ignore[attr-defined]
    return module


def test_a_stale_build_is_refused_and_a_fresh_one_taken(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, jit.AOT_MODULE, _fake_build(jit.source_digest() ^ 1))
    assert jit._load_aot() is None
    fresh = _fake_build(jit.source_digest())
    monkeypatch.setitem(sys.modules, jit.AOT_MODULE, fresh)
    assert jit._load_aot() is fresh


def test_the_digest_follows_the_kernel_sources(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    for name in jit.KERNEL_MODULES:
        (tmp_path / f"{name}.py").write_bytes((jit._HERE / f"{name}.py").read_bytes())
    monkeypatch.setattr(jit, "_HERE", tmp_path)
    before = jit.source_digest()
    (tmp_path / "tiles.py").write_text((tmp_path / "tiles.py").read_text() + "\n# edited\n")
    assert jit.source_digest() != before


def _box_rays() -> tuple[np.ndarray, np.ndarray]:
    """Hits of the walls of a 4 m x 3 m box from its centre, 360 beams, m."""
    angles = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, 2.0 / c, np.where(c < 0, -2.0 / c, np.inf))
        ty = np.where(s > 0, 1.5 / s, np.where(s < 0, -1.5 / s, np.inf))
    ranges = np.minimum(tx, ty)
    return ranges * c, ranges * s


def test_compiled_fit_agrees_with_python() -> None:
    """The Gauss-Newton fit (the kernel with the most code) as compiled and as Python."""
    ex, ey = _box_rays()
    room = TiledMap(0.05)
    zeros = np.zeros_like(ex)
    for _ in range(3):
        room.insert_rays(
            zeros,
            zeros,
            ex,
            ey,
            np.ones(ex.size, dtype=np.bool_),
            hole_width_m=0.1,
            quality=50,
            free_quality=50,
        )
    px, py = room.to_index_px(0.07, -0.04)  # the scan, 7 cm and 4 cm off, 2 degrees turned
    hx, hy = ex / 0.05, ey / 0.05
    args = (room.pool, room.index, hx, hy, px, py, 0.035, 10, 2.0, 10.0, 0.0, 0.0)
    compiled = tiles.tiles_refine(*args)
    assert jit.compiled_by() in ("aot", "jit")
    python = tiles.tiles_refine.py_func(*args)
    np.testing.assert_allclose(compiled, python, rtol=1e-9, atol=1e-9)
    centre = room.to_index_px(0.0, 0.0)
    # from 1.4 px and 0.8 px off to within half a cell of the truth
    assert abs(compiled[0] - centre[0]) < 0.5 and abs(compiled[1] - centre[1]) < 0.5
    assert abs(compiled[2]) < 0.5 * 0.035


def test_min_pyramid_is_the_minimum_over_each_window() -> None:
    """Level k at (x, y): the minimum over [x, x + 2^k) × [y, y + 2^k), UNKNOWN past the edge."""
    rng = np.random.default_rng(7)
    values = rng.integers(0, UNKNOWN, size=(13, 21)).astype(np.uint16)
    pyramid = min_pyramid(values, 4)
    padded = np.full((13 + 16, 21 + 16), UNKNOWN, dtype=np.uint16)
    padded[:13, :21] = values
    for k in range(5):
        size = 1 << k
        for y in range(13):
            for x in range(21):
                assert pyramid[k, y, x] == padded[y : y + size, x : x + size].min()


def test_rays_tiles_are_distinct_and_sorted_as_the_map_would_sort_them() -> None:
    """`insert_rays` allocates `tiles_along`'s tiles without sorting them again."""
    rng = np.random.default_rng(3)
    ox, oy = rng.uniform(-5, 5, 50), rng.uniform(-5, 5, 50)
    ex, ey = ox + rng.uniform(-8, 8, 50), oy + rng.uniform(-8, 8, 50)
    room = TiledMap(0.05)
    tiles_xy = room.tiles_along(ox, oy, ex, ey, 0.2)
    keys = (tiles_xy[:, 0] << 32) + (tiles_xy[:, 1] + (1 << 31))
    assert np.array_equal(keys, np.unique(keys))
    sorted_again = TiledMap(0.05)
    sorted_again.ensure_tiles(tiles_xy[::-1].copy())
    room.ensure_tiles(tiles_xy, distinct=True)
    assert room.tile_xy == sorted_again.tile_xy
    assert np.array_equal(room.index, sorted_again.index)


def test_a_build_is_cached_by_source_and_copied_for_the_same_source(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    from server.slam import aot

    builds: list[Path] = []

    def fake_build(out_dir: Path | None = None, cpu: str = "host") -> Path:
        assert out_dir is not None
        path = out_dir / f"_kernels_aot.{len(builds)}.so"
        path.write_bytes(b"kernels built from digest %d" % jit.source_digest())
        builds.append(path)
        return path

    monkeypatch.setenv("BOTLAB_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(aot, "build", fake_build)
    first_tree, second_tree = tmp_path / "clone1", tmp_path / "clone2"
    first_tree.mkdir()
    second_tree.mkdir()
    path, cached = aot.build_cached(first_tree, "generic")
    assert not cached and len(builds) == 1
    assert (
        aot.cache_dir() / aot.cache_key("generic") / path.name
    ).read_bytes() == path.read_bytes()
    again, cached = aot.build_cached(second_tree, "generic")
    assert cached and len(builds) == 1, "the same sources: copied, not compiled"
    assert again.parent == second_tree and again.read_bytes() == path.read_bytes()
    # a kernel edited: another key, compiled again
    key = aot.cache_key("generic")
    monkeypatch.setattr(jit, "source_digest", lambda: 12345)
    assert aot.cache_key("generic") != key
    _, cached = aot.build_cached(second_tree, "generic")
    assert not cached and len(builds) == 2
