"""One USD stage per house (usd-core): geometry, materials, lights, viewpoints, the graph and the rooms.

Layout of ``scenes/<scan>.usdc`` (z up, metres, defaultPrim /World):
  /World/Geometry/<name>    Mesh prims bound to /World/Looks/<name> (UsdPreviewSurface, textured)
  /World/Lights/            a dome light and a sphere light under each ceiling light (or room)
  /World/Viewpoints/<vp>    Xform at the viewpoint with a Camera child looking along heading 0
                            (panoramas are world-aligned), its panorama as asset attributes,
                            its room or, for a key node, the rooms it joins; a guide marker
  /World/NavGraph           BasisCurves, one linear segment per edge (purpose guide)
  /World/Rooms/<room>       Scope per partition room: its id, members and the key nodes beside it;
                            /World/Rooms lists every key node, highest betweenness first
Houses with a mesh (``meshes/<scan>.glb``) export it with its texture files. Houses without one
(generated houses) get their panoramas lifted into one surface (``stages.export.lift``): a
double-sided piece per viewpoint textured by its own panorama, each surface point in the piece
of the nearest viewpoint that sees it. Helpers that are not the scene (graph, markers) have
purpose "guide", so renderers leave them out. Per-viewpoint ids that are not valid prim names are
kept verbatim in ``envdream:`` attributes.
"""
from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from schemas.connectivity import ConnectivityEntry
from schemas.layout import LAYOUT
from stages.export.trainer_files import edge_index, viewpoint_rooms

VFOV_DEG = 60.0
METERS_PER_UNIT = 1.0
LENS_UNITS_PER_MM = 1.0 / (100.0 * METERS_PER_UNIT)
"""USD gives focal length and apertures in tenths of a scene unit: with metres, 1 mm is 0.01."""
H_APERTURE = 20.955 * LENS_UNITS_PER_MM  # USD's default 20.955 mm filmback; 4:3 views, vertical FOV 60 deg
V_APERTURE = H_APERTURE * 3 / 4
FOCAL = V_APERTURE / 2 / math.tan(math.radians(VFOV_DEG / 2))
LIGHT_RADIUS = 0.1
LIGHT_INTENSITY = 250.0
"""Sphere light radiance (UsdLux nits): about 100 W from a 10 cm bulb, a room light."""
DOME_INTENSITY = 0.3
"""A dim sky, so that a view of the house from outside is not black either."""
MARKER_RADIUS = 0.08


@dataclass
class SceneInputs:
    scan: str
    entries: list[ConnectivityEntry]
    house: dict | None = None
    """houses/<scan>.json (ground-truth rooms per viewpoint), when present."""
    rooms: dict | None = None
    """rooms/<scan>.json (the partition), when present."""
    mesh: Path | None = None
    panos_rel: str = "../panos"
    """Panorama directory relative to the scene file."""
    panos_dir: Path | None = None
    """Where the panoramas are on disk, for the back-projected mesh."""
    lift_width: int = 0
    """The back-projected mesh takes every k-th pixel, k = the panorama's width // this (0: every
    pixel; ``stages.export.lift.lift_stride``)."""


def prim_name(prefix: str, ident: str) -> str:
    from pxr import Tf

    return Tf.MakeValidIdentifier(f"{prefix}{ident}")


def write_scene(usd_path: Path, inp: SceneInputs, texture_dir: Path | None = None,
                texture_rel: str | None = None) -> dict:
    """Write the house's stage to ``usd_path``; texture files of a mesh go to ``texture_dir``."""
    from pxr import Sdf, Usd, UsdGeom

    stage = Usd.Stage.CreateNew(str(usd_path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, METERS_PER_UNIT)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    world.GetPrim().CreateAttribute("envdream:scanId", Sdf.ValueTypeNames.String, custom=True).Set(inp.scan)
    UsdGeom.Scope.Define(stage, "/World/Looks")
    UsdGeom.Scope.Define(stage, "/World/Geometry")
    from stages.lib.graphlib import Graph

    graph = Graph.from_connectivity(inp.entries, file=LAYOUT.connectivity_path(inp.scan).name)
    stats = {"meshes": 0, "triangles": 0}
    if inp.mesh is not None and inp.mesh.is_file():
        stats.update(_glb_geometry(stage, inp.mesh, texture_dir, texture_rel))
    elif inp.panos_dir is not None:
        stats.update(_pano_geometry(stage, graph, inp))
    stats["lights"] = _lights(stage, inp)
    vp_prims = _viewpoints(stage, inp, graph)
    stats["edges"] = _nav_graph(stage, graph)
    stats["rooms"] = _rooms(stage, inp, vp_prims, graph)
    stats["viewpoints"] = len(vp_prims)
    stage.GetRootLayer().Save()
    return stats


# ---------------------------------------------------------------- materials and meshes


def _material(stage, name: str, texture: str | None, color=(0.7, 0.7, 0.7), wrap: str = "repeat"):
    from pxr import Sdf, UsdShade

    path = f"/World/Looks/{name}"
    mat = UsdShade.Material.Define(stage, path)
    pbr = UsdShade.Shader.Define(stage, f"{path}/PreviewSurface")
    pbr.CreateIdAttr("UsdPreviewSurface")
    pbr.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.8)
    pbr.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
    mat.CreateSurfaceOutput().ConnectToSource(pbr.ConnectableAPI(), "surface")
    diffuse = pbr.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f)
    if texture is None:
        diffuse.Set(tuple(float(c) for c in color[:3]))
        return mat
    reader = UsdShade.Shader.Define(stage, f"{path}/TexCoordReader")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    tex = UsdShade.Shader.Define(stage, f"{path}/DiffuseTexture")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(texture)
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.ConnectableAPI(), "result")
    tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set(wrap)
    tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("clamp" if wrap != "repeat" else wrap)
    tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
    tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    diffuse.ConnectToSource(tex.ConnectableAPI(), "rgb")
    return mat


def _mesh(stage, name: str, points: np.ndarray, faces: np.ndarray, uvs: np.ndarray | None, material,
          double_sided: bool) -> int:
    from pxr import UsdGeom, UsdShade, Vt

    mesh = UsdGeom.Mesh.Define(stage, f"/World/Geometry/{name}")
    mesh.CreateDoubleSidedAttr(double_sided)
    pts = Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(points, dtype=np.float32))
    mesh.CreatePointsAttr(pts)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(faces), 3, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.ascontiguousarray(faces.reshape(-1), dtype=np.int32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateExtentAttr(UsdGeom.PointBased.ComputeExtent(pts))
    if uvs is not None:
        st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", _type("TexCoord2fArray"), UsdGeom.Tokens.vertex)
        st.Set(Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(uvs, dtype=np.float32)))
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)
    return len(faces)


def _type(name: str):
    from pxr import Sdf

    return getattr(Sdf.ValueTypeNames, name)


def _glb_geometry(stage, glb: Path, texture_dir: Path | None, texture_rel: str | None) -> dict:
    """The house mesh: one Mesh and one Material per glTF mesh, its texture as a PNG file."""
    import trimesh

    scene = trimesh.load(str(glb), force="scene", process=False)
    meshes = tris = 0
    names: set[str] = set()
    for node in sorted(scene.graph.nodes_geometry):
        transform, geom_name = scene.graph[node]
        geom = scene.geometry[geom_name]
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        name = prim_name("", str(geom_name))
        while name in names:
            name += "_"
        names.add(name)
        # The world stage writes the glb in world coordinates (z up), as trimesh keeps them.
        verts = trimesh.transform_points(geom.vertices, transform)
        texture, uvs, color = None, None, (0.7, 0.7, 0.7)
        visual = geom.visual
        material = getattr(visual, "material", None)
        image = _material_image(material)
        if image is not None and getattr(visual, "uv", None) is not None and texture_dir is not None:
            texture_dir.mkdir(parents=True, exist_ok=True)
            buf = io.BytesIO()
            image.convert("RGB").save(buf, format="PNG")
            (texture_dir / f"{name}.png").write_bytes(buf.getvalue())
            texture = f"{texture_rel}/{name}.png"
            uvs = np.asarray(visual.uv, dtype=np.float32)
        elif material is not None:
            color = _material_color(material)
        # the procedural houses' glTF is closed solids, one-sided unless its material says otherwise
        double_sided = bool(getattr(material, "doubleSided", False))
        tris += _mesh(stage, name, verts, np.asarray(geom.faces), uvs, _material(stage, name, texture, color), double_sided)
        meshes += 1
    return {"meshes": meshes, "triangles": tris}


def _material_image(material):
    for attr in ("baseColorTexture", "image"):
        img = getattr(material, attr, None)
        if img is not None:
            return img
    return None


def _material_color(material) -> tuple[float, float, float]:
    for attr in ("baseColorFactor", "main_color", "diffuse"):
        c = getattr(material, attr, None)
        if c is not None:
            c = np.asarray(c, dtype=np.float64)[:3]
            return tuple(c / 255.0 if c.max() > 1.0 else c)
    return (0.7, 0.7, 0.7)


def _pano_geometry(stage, graph, inp: SceneInputs) -> dict:
    """The included viewpoints' panoramas lifted into one surface, a piece per owning viewpoint."""
    from pxr import Sdf

    from stages.export.lift import View, lift, lift_stride

    views = []
    for i, vp in enumerate(graph.ids):
        depth_path = inp.panos_dir / f"{vp}.depth.png"
        if depth_path.is_file() and (inp.panos_dir / f"{vp}.rgb.jpg").is_file():
            views.append(View(vp, graph.positions[i], read_depth(depth_path)))
    meshes = tris = 0
    stride = lift_stride(views[0].depth.shape, inp.lift_width) if views else 1
    for piece in lift(views, stride):
        name = prim_name("pano_", piece.name)
        mat = _material(stage, name, f"{inp.panos_rel}/{inp.scan}/{piece.name}.rgb.jpg", wrap="repeat")
        # seen from both sides: a piece is one sheet, and viewers that cull back faces would open holes
        tris += _mesh(stage, name, piece.points, piece.faces, piece.uv, mat, double_sided=True)
        stage.GetPrimAtPath(f"/World/Geometry/{name}").CreateAttribute(
            "envdream:viewpointId", Sdf.ValueTypeNames.String, custom=True).Set(piece.name)
        meshes += 1
    return {"meshes": meshes, "triangles": tris}


def read_depth(path: Path) -> np.ndarray:
    """Depth in metres (0 = nothing hit) from a 16-bit millimetre PNG."""
    import cv2

    from schemas.errors import DataError

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype != np.uint16 or img.ndim != 2:
        raise DataError(path, path.name.split(".")[0], None, "depth must be a 16-bit single-channel PNG")
    return img.astype(np.float64) / 1000.0


# ---------------------------------------------------------------- lights


def _lights(stage, inp: SceneInputs) -> int:
    """A dim dome, and a sphere light under each ceiling light of the house record (or, in a room
    without one, under the middle of its ceiling), so that the stage renders lit as it is."""
    from pxr import Gf, UsdGeom, UsdLux

    UsdGeom.Scope.Define(stage, "/World/Lights")
    UsdLux.DomeLight.Define(stage, "/World/Lights/Sky").CreateIntensityAttr(DOME_INTENSITY)
    spots = _light_positions(inp)
    for k, p in enumerate(spots):
        light = UsdLux.SphereLight.Define(stage, f"/World/Lights/light_{k}")
        light.CreateRadiusAttr(LIGHT_RADIUS)
        light.CreateIntensityAttr(LIGHT_INTENSITY)
        light.AddTranslateOp().Set(Gf.Vec3d(*p))
    return 1 + len(spots)


def _light_positions(inp: SceneInputs) -> list[tuple[float, float, float]]:
    house = inp.house
    if not house or not inp.entries:
        return []
    floor = min(e.position[2] for e in inp.entries) - float(house["camera_height"])
    ceiling = floor + float(house["ceiling_height"])
    out, lit = [], set()
    for o in house.get("objects", []):
        if o["category"] == "ceiling_light":
            x, y, z = o["center"]
            out.append((x, y, min(z - o["size"][2] / 2, ceiling) - 1.5 * LIGHT_RADIUS))
            lit.add(o["room"])
    for r in house.get("rooms", []):
        if r["id"] not in lit:
            x0, y0, x1, y1 = r["bbox"]
            out.append(((x0 + x1) / 2, (y0 + y1) / 2, ceiling - 3 * LIGHT_RADIUS))
    return [tuple(float(v) for v in p) for p in out]


# ---------------------------------------------------------------- viewpoints, graph, rooms


def _viewpoints(stage, inp: SceneInputs, graph) -> dict[str, object]:
    from pxr import Gf, Sdf, UsdGeom

    UsdGeom.Scope.Define(stage, "/World/Viewpoints")
    truth = viewpoint_rooms(inp.house)
    room_type = {str(r["id"]): r["type"] for r in (inp.house or {}).get("rooms", [])}
    rooms = (inp.rooms or {}).get("rooms", [])
    part_room = {vp: k for k, room in enumerate(rooms) for vp in room}
    keys = set((inp.rooms or {}).get("key_nodes", []))
    betweenness = (inp.rooms or {}).get("betweenness", {})
    prims = {}
    for e in inp.entries:
        path = f"/World/Viewpoints/{prim_name('vp_', e.image_id)}"
        xf = UsdGeom.Xform.Define(stage, path)
        xf.AddTranslateOp().Set(Gf.Vec3d(*e.position))
        prim = xf.GetPrim()
        attr = lambda name, kind: prim.CreateAttribute(f"envdream:{name}", _type(kind), custom=True)  # noqa: E731
        attr("viewpointId", "String").Set(e.image_id)
        attr("included", "Bool").Set(bool(e.included))
        attr("height", "Double").Set(float(e.height))
        attr("pose", "Matrix4d").Set(Gf.Matrix4d(*[float(x) for x in e.pose]).GetTranspose())
        attr("panorama", "Asset").Set(Sdf.AssetPath(f"{inp.panos_rel}/{inp.scan}/{e.image_id}.rgb.jpg"))
        if inp.panos_dir is not None and (inp.panos_dir / f"{e.image_id}.depth.png").is_file():
            attr("depth", "Asset").Set(Sdf.AssetPath(f"{inp.panos_rel}/{inp.scan}/{e.image_id}.depth.png"))
        if e.image_id in betweenness:
            attr("betweenness", "Double").Set(float(betweenness[e.image_id]))
        if e.image_id in part_room:
            attr("roomIndex", "Int").Set(part_room[e.image_id])
        if inp.rooms:
            attr("keyNode", "Bool").Set(e.image_id in keys)
        if e.image_id in keys:
            # a key node is in no room: it joins the rooms of its neighbours
            attr("joinsRooms", "IntArray").Set(_joined_rooms(graph, e.image_id, part_room))
        if e.image_id in truth:
            room = str(truth[e.image_id])
            attr("truthRoom", "String").Set(room)
            if room_type.get(room):
                attr("truthRoomType", "String").Set(str(room_type[room]))
        cam = UsdGeom.Camera.Define(stage, f"{path}/Camera")
        # A USD camera looks down its -Z with +Y up; turning it 90 degrees about X makes it look
        # along world +y (heading 0) with +z up, the orientation of the panorama's centre column.
        cam.AddRotateXOp().Set(90.0)
        cam.CreateFocalLengthAttr(FOCAL)
        cam.CreateHorizontalApertureAttr(H_APERTURE)
        cam.CreateVerticalApertureAttr(V_APERTURE)
        cam.CreateClippingRangeAttr(Gf.Vec2f(0.05, 100.0))
        marker = UsdGeom.Sphere.Define(stage, f"{path}/Marker")
        marker.CreateRadiusAttr(MARKER_RADIUS)
        marker.CreateExtentAttr([(-MARKER_RADIUS,) * 3, (MARKER_RADIUS,) * 3])
        marker.CreatePurposeAttr(UsdGeom.Tokens.guide)
        marker.CreateDisplayColorAttr([(0.9, 0.5, 0.1) if e.image_id in keys else (0.1, 0.5, 0.9)])
        prims[e.image_id] = prim
    return prims


def _joined_rooms(graph, vp: str, part_room: dict[str, int]) -> list[int]:
    if vp not in graph.index:
        return []
    return sorted({part_room[n] for n in graph.neighbors(vp) if n in part_room})


def _nav_graph(stage, graph) -> int:
    from pxr import Sdf, UsdGeom, Vt

    edges = edge_index(graph)
    curves = UsdGeom.BasisCurves.Define(stage, "/World/NavGraph")
    curves.CreatePurposeAttr(UsdGeom.Tokens.guide)  # at camera height it would cross every view
    curves.CreateTypeAttr(UsdGeom.Tokens.linear)
    curves.CreateWrapAttr(UsdGeom.Tokens.nonperiodic)
    pts = graph.positions[edges.reshape(-1)] if len(edges) else np.zeros((0, 3))
    vpts = Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(pts, dtype=np.float32))
    curves.CreatePointsAttr(vpts)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(edges), 2, dtype=np.int32)))
    curves.CreateWidthsAttr(Vt.FloatArray([0.03]))
    curves.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    curves.CreateExtentAttr(UsdGeom.PointBased.ComputeExtent(vpts) if len(edges) else [(0, 0, 0), (0, 0, 0)])
    curves.CreateDisplayColorAttr([(0.1, 0.8, 0.2)])
    prim = curves.GetPrim()
    ids = [graph.ids[k] for k in edges.reshape(-1)]
    prim.CreateAttribute("envdream:edgeViewpoints", Sdf.ValueTypeNames.StringArray, custom=True).Set(ids)
    return len(edges)


def _rooms(stage, inp: SceneInputs, vp_prims: dict[str, object], graph) -> int:
    """The partition: a Scope per room with its members and the key nodes beside it (key nodes
    are in no room: they are the doorways and corridors that join rooms)."""
    from pxr import Sdf, UsdGeom

    scope = UsdGeom.Scope.Define(stage, "/World/Rooms").GetPrim()
    if not inp.rooms:
        return 0
    keys = list(inp.rooms.get("key_nodes", []))
    scope.CreateAttribute("envdream:keyNodes", Sdf.ValueTypeNames.StringArray, custom=True).Set(keys)
    scope.CreateAttribute("envdream:keyNodeFraction", Sdf.ValueTypeNames.Double, custom=True).Set(
        float(inp.rooms.get("key_node_fraction", 0.0)))
    scope.CreateRelationship("envdream:keyNodeViewpoints", custom=True).SetTargets(
        [vp_prims[vp].GetPath() for vp in keys if vp in vp_prims])
    part_room = {vp: k for k, room in enumerate(inp.rooms.get("rooms", [])) for vp in room}
    beside: dict[int, list[str]] = {}
    for vp in keys:  # highest betweenness first, as the partition lists them
        for k in _joined_rooms(graph, vp, part_room):
            beside.setdefault(k, []).append(vp)
    for k, members in enumerate(inp.rooms.get("rooms", [])):
        prim = UsdGeom.Scope.Define(stage, f"/World/Rooms/room_{k}").GetPrim()
        prim.CreateAttribute("envdream:roomId", Sdf.ValueTypeNames.Int, custom=True).Set(k)
        prim.CreateAttribute("envdream:viewpoints", Sdf.ValueTypeNames.StringArray, custom=True).Set(list(members))
        prim.CreateAttribute("envdream:keyNodes", Sdf.ValueTypeNames.StringArray, custom=True).Set(beside.get(k, []))
        rel = prim.CreateRelationship("envdream:members", custom=True)
        rel.SetTargets([vp_prims[vp].GetPath() for vp in members if vp in vp_prims])
        prim.CreateRelationship("envdream:keyNodeViewpoints", custom=True).SetTargets(
            [vp_prims[vp].GetPath() for vp in beside.get(k, []) if vp in vp_prims])
    return len(inp.rooms.get("rooms", []))


def validate_scene(path: Path) -> list[str]:
    """Messages of every error pxr's validators (UsdValidation, all registered) find in the stage."""
    from pxr import Usd, UsdValidation

    stage = Usd.Stage.Open(str(path))
    if stage is None:
        return [f"{path}: cannot open"]
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    return [f"{e.GetValidator().GetMetadata().name}: {e.GetMessage()}" for e in errors
            if e.GetType() == UsdValidation.ValidationErrorType.Error]
