"""USD scenes: pxr's validators pass, and the stage holds what docs/design.md says it holds."""
import shutil

import numpy as np

from stages.export.usd import validate_scene
from tests.stages.export import export_fixtures as fx


def test_every_scene_passes_the_validators(exported):
    for scan in fx.SCANS:
        assert validate_scene(exported / "scenes" / f"{scan}.usdc") == [], scan


def test_the_validators_catch_a_missing_texture(exported, tmp_path):
    copy = tmp_path / "ds"
    shutil.copytree(exported / "scenes", copy / "scenes")
    shutil.copytree(exported / "panos", copy / "panos")
    (copy / "scenes" / "textures" / "srcA" / "walls.png").unlink()
    errors = validate_scene(copy / "scenes" / "srcA.usdc")
    assert errors and "walls.png" in errors[0]


def test_scene_structure(exported):
    from pxr import Gf, Usd, UsdGeom, UsdShade

    stage = Usd.Stage.Open(str(exported / "scenes" / "srcA.usdc"))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetDefaultPrim().GetPath() == "/World"
    conn = fx.connectivity("srcA")
    cams = [p for p in stage.Traverse() if p.IsA(UsdGeom.Camera)]
    assert len(cams) == len(conn)
    cache = UsdGeom.XformCache()
    for cam in cams:
        vp = cam.GetParent()
        entry = next(e for e in conn if e["image_id"] == vp.GetAttribute("envdream:viewpointId").Get())
        m = cache.GetLocalToWorldTransform(cam)
        assert np.allclose(m.ExtractTranslation(), [entry["pose"][3], entry["pose"][7], entry["pose"][11]])
        forward = m.TransformDir(Gf.Vec3d(0, 0, -1))  # a USD camera looks down its -Z
        up = m.TransformDir(Gf.Vec3d(0, 1, 0))
        assert np.allclose(forward, [0, 1, 0], atol=1e-9) and np.allclose(up, [0, 0, 1], atol=1e-9)
        pano = vp.GetAttribute("envdream:panorama").Get()
        assert pano.path == f"../panos/srcA/{entry['image_id']}.rgb.jpg" and (exported / "panos" / "srcA" / f"{entry['image_id']}.rgb.jpg").is_file()
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/NavGraph"))
    assert len(curves.GetCurveVertexCountsAttr().Get()) == 7  # the 3 x 2 grid has 7 edges
    rooms = [p for p in stage.GetPrimAtPath("/World/Rooms").GetChildren()]
    assert [r.GetAttribute("envdream:roomId").Get() for r in rooms] == [0, 1]
    assert len(rooms[0].GetRelationship("envdream:members").GetTargets()) == 4  # rooms_record's first room
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Geometry/walls"))
    mat = UsdShade.MaterialBindingAPI(mesh.GetPrim()).ComputeBoundMaterial()[0]
    tex = stage.GetPrimAtPath(mat.GetPath().AppendChild("DiffuseTexture"))
    assert tex.GetAttribute("inputs:file").Get().path == "./textures/srcA/walls.png"


def test_generated_house_mesh_lies_on_its_surfaces(exported):
    """The panoramas lifted by their depth land on the room's walls, floor and ceiling."""
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(exported / "scenes" / "gen-0000.usdc"))
    meshes = [UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) == 6  # one textured piece per included viewpoint
    pts = np.concatenate([np.array(m.GetPointsAttr().Get()) for m in meshes])
    lo, hi = np.array(fx.ROOM[:3]), np.array(fx.ROOM[3:])
    to_surface = np.minimum(np.abs(pts - lo), np.abs(pts - hi)).min(axis=1)
    assert np.percentile(to_surface, 99) < 0.05
    # Each piece keeps only the surface nearer to its own viewpoint than to any other, so the
    # six pieces do not overlap.
    vps = {e["image_id"]: np.array([e["pose"][3], e["pose"][7], e["pose"][11]]) for e in fx.connectivity("gen-0000")[:6]}
    ids, centres = list(vps), np.stack(list(vps.values()))
    for mesh in meshes:
        own = mesh.GetPrim().GetName().removeprefix("pano_")
        p = np.array(mesh.GetPointsAttr().Get())
        nearest = np.linalg.norm(p[:, None] - centres[None], axis=-1).argmin(1)
        assert (np.array(ids)[nearest] == own).all(), own
