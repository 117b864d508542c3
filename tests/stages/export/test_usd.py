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
    assert 1 <= len(meshes) <= 6  # at most one textured piece per included viewpoint
    pts = np.concatenate([np.array(m.GetPointsAttr().Get()) for m in meshes])
    lo, hi = np.array(fx.ROOM[:3]), np.array(fx.ROOM[3:])
    to_surface = np.minimum(np.abs(pts - lo), np.abs(pts - hi)).min(axis=1)
    assert np.percentile(to_surface, 99) < 0.05


def test_generated_house_pieces_cover_the_room_once(exported):
    """Each surface point is in one viewpoint's piece (bar a thin overlap along their borders):
    the pieces' area is the box's, not six times it."""
    from stages.export.view_check import stage_triangles

    tris = stage_triangles(exported / "scenes" / "gen-0000.usdc")
    area = np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1).sum() / 2
    x0, y0, z0, x1, y1, z1 = fx.ROOM
    box = 2 * ((x1 - x0) * (y1 - y0) + (x1 - x0) * (z1 - z0) + (y1 - y0) * (z1 - z0))
    assert box * 0.99 < area < box * 1.15


def test_generated_house_reproduces_each_view(exported):
    from schemas.connectivity import load_connectivity
    from stages.export.view_check import view_errors

    _, entries = load_connectivity(exported / "connectivity" / "gen-0000_connectivity.json")
    total, per_vp = view_errors(exported / "scenes" / "gen-0000.usdc", exported / "panos" / "gen-0000", entries)
    assert len(per_vp) == 6 and total.rays == 6 * fx.PANO_W * fx.PANO_H  # the included viewpoints
    # a ray that grazes a piece's very edge may slip past it (5 of 49,152 on one 2-core machine,
    # 1.02e-4; the count differs between CPUs); nothing is seen through
    assert total.rate("holes") < 3e-4 and total.see_through == 0 and total.rate("in_front") < 1e-3, vars(total)


def test_lifted_meshes_are_double_sided(exported):
    """A piece is one sheet: viewers that cull back faces (usdview, glTF, three.js) must not."""
    from pxr import Usd, UsdGeom

    for scan, sided in (("gen-0000", True), ("srcA", False)):  # srcA: the glTF's closed box, one-sided
        stage = Usd.Stage.Open(str(exported / "scenes" / f"{scan}.usdc"))
        meshes = [UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
        assert meshes and all(m.GetDoubleSidedAttr().HasAuthoredValue() for m in meshes), scan
        assert all(m.GetDoubleSidedAttr().Get() is sided for m in meshes), scan


def test_camera_lens_is_in_tenths_of_a_scene_unit(exported):
    """60 degrees vertical on a 4:3 filmback, with the physical values of a 36 mm-class lens:
    USD's focal length and apertures are tenths of a scene unit (metres here), not millimetres."""
    from pxr import Gf, Usd, UsdGeom

    stage = Usd.Stage.Open(str(exported / "scenes" / "srcA.usdc"))
    mm_per_lens_unit = 0.1 * UsdGeom.GetStageMetersPerUnit(stage) * 1000
    cams = [UsdGeom.Camera(p) for p in stage.Traverse() if p.IsA(UsdGeom.Camera)]
    assert cams
    for cam in cams:
        gf = cam.GetCamera(Usd.TimeCode.Default())
        assert abs(gf.GetFieldOfView(Gf.Camera.FOVVertical) - 60.0) < 1e-4
        assert abs(gf.horizontalAperture / gf.verticalAperture - 4 / 3) < 1e-6
        assert abs(gf.horizontalAperture * mm_per_lens_unit - 20.955) < 1e-4  # USD's default filmback, in mm
        assert 10 < gf.focalLength * mm_per_lens_unit < 30  # 13.6 mm; the raw 13.6 of before read as 1.36 m


def test_key_nodes_are_in_the_scene(exported):
    """Key nodes are in no room: the stage lists them, marks their viewpoints and gives each room
    the key nodes beside it (rooms_record: key node (5, 3) joins room 0 via (5, 1) and room 1 via (3, 3))."""
    from pxr import Usd

    stage = Usd.Stage.Open(str(exported / "scenes" / "srcA.usdc"))
    key = fx.vp_id("srcA", 5)
    rooms = stage.GetPrimAtPath("/World/Rooms")
    assert list(rooms.GetAttribute("envdream:keyNodes").Get()) == [key]
    [target] = rooms.GetRelationship("envdream:keyNodeViewpoints").GetTargets()
    vp = stage.GetPrimAtPath(target)
    assert vp.GetAttribute("envdream:viewpointId").Get() == key and vp.GetAttribute("envdream:keyNode").Get()
    assert list(vp.GetAttribute("envdream:joinsRooms").Get()) == [0, 1]
    assert not vp.GetAttribute("envdream:roomIndex").HasAuthoredValue()
    for k in (0, 1):
        room = stage.GetPrimAtPath(f"/World/Rooms/room_{k}")
        assert list(room.GetAttribute("envdream:keyNodes").Get()) == [key]
        assert room.GetRelationship("envdream:keyNodeViewpoints").GetTargets() == [target]
    member = stage.GetPrimAtPath(f"/World/Viewpoints/vp_{fx.vp_id('srcA', 0)}")
    assert member.GetAttribute("envdream:keyNode").Get() is False and member.GetAttribute("envdream:roomIndex").Get() == 0


def test_helpers_are_guides(exported):
    """Only the house renders: the graph's curves (at camera height, across every view) and the
    viewpoint markers are guides, which renderers skip."""
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(exported / "scenes" / "gen-0000.usdc"))
    gprims = [p for p in stage.Traverse() if p.IsA(UsdGeom.Gprim)]
    helpers = [p for p in gprims if not p.GetPath().HasPrefix("/World/Geometry")]
    assert stage.GetPrimAtPath("/World/NavGraph") in helpers
    assert sum(p.GetName() == "Marker" for p in helpers) == len(fx.connectivity("gen-0000"))
    assert all(UsdGeom.Imageable(p).ComputePurpose() == UsdGeom.Tokens.guide for p in helpers)
    assert all(UsdGeom.Imageable(p).ComputePurpose() == UsdGeom.Tokens.default_ for p in gprims if p not in helpers)


def test_the_stage_has_lights(exported):
    """Rendered as it is, the house is lit: a sphere light under the ceiling of each room (the
    fixture has no ceiling-light objects) and a dim dome."""
    from pxr import Gf, Usd, UsdGeom, UsdLux

    stage = Usd.Stage.Open(str(exported / "scenes" / "gen-0000.usdc"))
    domes = [p for p in stage.Traverse() if p.IsA(UsdLux.DomeLight)]
    spheres = [UsdLux.SphereLight(p) for p in stage.Traverse() if p.IsA(UsdLux.SphereLight)]
    assert len(domes) == 1 and len(spheres) == 2
    cache = UsdGeom.XformCache()
    lo, hi = np.array(fx.ROOM[:3]), np.array(fx.ROOM[3:])
    for light in spheres:
        assert light.GetIntensityAttr().Get() > 0 and light.GetRadiusAttr().Get() > 0
        p = np.array(cache.GetLocalToWorldTransform(light.GetPrim()).Transform(Gf.Vec3d(0, 0, 0)))
        assert (p > lo).all() and (p < hi).all() and p[2] > fx.CAMERA_Z  # inside, under the ceiling
