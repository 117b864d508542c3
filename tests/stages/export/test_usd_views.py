"""Each exported scene shows every viewpoint what its own depth panorama says it sees.

Rays from each viewpoint in the directions of its depth panorama's pixels, cast into the USD
stage's meshes (stages/export/view_check.py), on houses the pipeline made: two procedural houses
with their meshes and a house dreamt from them (no mesh: its panoramas are lifted).
"""
from __future__ import annotations

import shutil

import pytest

from schemas.connectivity import load_connectivity
from stages.export.view_check import view_errors
from tests.stages.export import export_fixtures as fx


@pytest.fixture(scope="module")
def dreamt(tmp_path_factory):
    return fx.dreamt_dataset(tmp_path_factory.mktemp("dreamt"))


def errors(root, scan, scene=None):
    _, entries = load_connectivity(root / "connectivity" / f"{scan}_connectivity.json")
    return view_errors(scene or root / "scenes" / f"{scan}.usdc", root / "panos" / scan, entries)


def test_generated_house_reproduces_each_view(dreamt):
    [scan] = [p.stem for p in (dreamt / "houses").glob("dream*.json")]
    assert not (dreamt / "meshes" / f"{scan}.glb").exists()
    total, per_vp = errors(dreamt, scan)
    assert len(per_vp) >= 10 and total.rays == sum(v.rays for v in per_vp.values()) > 0
    assert total.rate("holes") < 0.02 and total.rate("see_through") < 0.01, vars(total)
    assert total.rate("right") > 0.98, vars(total)
    for vp, v in per_vp.items():  # no viewpoint is left looking through a wall
        assert v.rate("holes") < 0.02 and v.rate("see_through") < 0.01, (vp, vars(v))


def test_procedural_houses_reproduce_each_view_exactly(dreamt):
    scans = sorted(p.stem for p in (dreamt / "meshes").glob("*.glb"))
    assert len(scans) == 2
    for scan in scans:
        total, _ = errors(dreamt, scan)
        # Exact but for rounding at silhouettes: a ray that grazes an edge can fall either side of
        # it in the two casts (on 2026-12-25: one of 147,456 rays at a sofa's edge, and 13 of
        # 180,224 in a column along a door jamb's edge, seen edge-on from one viewpoint); a
        # missing or misplaced piece gives thousands (test_the_check_sees_a_missing_piece).
        assert total.rays > 0 and total.holes == 0, (scan, vars(total))
        assert total.see_through + total.in_front <= 1e-4 * total.rays, (scan, vars(total))


def test_the_check_sees_a_missing_piece(dreamt, tmp_path):
    """Without one viewpoint's piece, that viewpoint looks through the house: the check says so."""
    from pxr import Usd, UsdGeom

    [scan] = [p.stem for p in (dreamt / "houses").glob("dream*.json")]
    scene = tmp_path / "scenes" / f"{scan}.usdc"
    scene.parent.mkdir()
    shutil.copy(dreamt / "scenes" / f"{scan}.usdc", scene)
    stage = Usd.Stage.Open(str(scene))
    piece = next(p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    vp = piece.GetAttribute("envdream:viewpointId").Get()
    piece.SetActive(False)
    stage.GetRootLayer().Save()
    _, per_vp = errors(dreamt, scan, scene)
    assert per_vp[vp].rate("holes") + per_vp[vp].rate("see_through") > 0.05
