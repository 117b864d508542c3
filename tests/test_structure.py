"""The layout of the code: imports run one way, every stage where the registry says, every
dataset path named once (schemas/layout.py's ``Dataset``). Read from the source with ``ast``:
nothing here imports a stage."""
from __future__ import annotations

import ast
import re
from pathlib import Path

from stages import REGISTRY

REPO = Path(__file__).resolve().parent.parent


def _modules(*globs: str) -> list[Path]:
    return sorted(p for g in globs for p in REPO.glob(g))


def _imports(path: Path) -> list[tuple[int, str, str | None]]:
    """(line, module, enclosing function or None) of every absolute import in the file, those
    inside functions too."""
    out = []

    def visit(node: ast.AST, func: str | None) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import):
                out.extend((child.lineno, a.name, func) for a in child.names)
            elif isinstance(child, ast.ImportFrom) and child.level == 0 and child.module:
                out.append((child.lineno, child.module, func))
            visit(child, child.name if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)) else func)

    visit(ast.parse(path.read_text(encoding="utf-8")), None)
    return out


# ---------------------------------------------------------------- import direction


def _is_stages(mod: str, allowed: str | None = None) -> bool:
    inside = mod == "stages" or mod.startswith("stages.")
    return inside and not (allowed and (mod == allowed or mod.startswith(allowed + ".")))


PENDING_IMPORTS: set[tuple[str, str, str]] = set()
"""(file, module, function): imports the test lets pass while a change is under way."""


def test_schemas_and_the_library_import_no_stage():
    """schemas/ imports nothing of stages/ (the file contracts stand alone); stages/lib/, the
    shared library, imports only itself."""
    bad = [f"{p.relative_to(REPO)}:{line}: {mod}" for p in _modules("schemas/**/*.py")
           for line, mod, func in _imports(p)
           if _is_stages(mod) and (str(p.relative_to(REPO)), mod, func) not in PENDING_IMPORTS]
    bad += [f"{p.relative_to(REPO)}:{line}: {mod}" for p in _modules("stages/lib/**/*.py")
            for line, mod, _ in _imports(p) if _is_stages(mod, "stages.lib")]
    assert not bad, "imports of the stages from below them:\n" + "\n".join(bad)


# ---------------------------------------------------------------- the registry


def _section_of(stage: str) -> str:
    """A stage's config section: its name without ``train-``; ``validate``'s is ``validation``, as a
    pydantic field named ``validate`` would shadow ``BaseModel.validate``."""
    return "validation" if stage == "validate" else stage.removeprefix("train-")


def _class_attrs(path: Path, name: str) -> dict[str, object] | None:
    """Constant class attributes of class ``name`` in ``path`` (None: no such class)."""
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.ClassDef) and node.name == name:
            return {t.id: stmt.value.value for stmt in node.body if isinstance(stmt, ast.Assign)
                    for t in stmt.targets if isinstance(t, ast.Name) and isinstance(stmt.value, ast.Constant)}
    return None


def _imported_names(path: Path) -> set[str]:
    """Names a module binds by a top-level ``from ... import``."""
    return {a.asname or a.name for node in ast.parse(path.read_text(encoding="utf-8")).body
            if isinstance(node, ast.ImportFrom) for a in node.names}


def test_every_stage_is_a_class_in_its_package_stage_module():
    problems = []
    for name, section, stage_ref, config_ref in REGISTRY:
        for ref in (stage_ref, config_ref):
            module, cls = ref.split(":")
            parts = module.split(".")
            if len(parts) != 3 or parts[0] != "stages" or parts[2] != "stage":
                problems.append(f"{name}: {ref} is not in stages/<pkg>/stage.py")
                continue
            module_path = REPO / "stages" / parts[1] / "stage.py"
            attrs = _class_attrs(module_path, cls)
            if ref == config_ref and attrs is None and cls in _imported_names(module_path):
                continue  # a config model the stage module imports (stages/dreamer/config.py's)
            if attrs is None:
                problems.append(f"{name}: no class {cls} in stages/{parts[1]}/stage.py")
            elif ref == stage_ref and (attrs.get("name"), attrs.get("config_key")) != (name, section):
                problems.append(f"{name}: {cls} has name {attrs.get('name')!r}, config_key {attrs.get('config_key')!r}")
        if section != _section_of(name):
            problems.append(f"{name}: section {section!r}, expected {_section_of(name)!r}")
    assert not problems, "\n".join(problems)


# ---------------------------------------------------------------- dataset paths

FOLDERS = ("connectivity", "panos", "houses", "rooms", "meshes", "annotations", "features", "scenes",
           "checkpoints", "qa", "trajectories", "shards", "sim", "validate", ".state")
"""The top-level folders of a dataset (docs/design.md; schemas/layout.py names each)."""
EXTS = (".json", ".hdf5", ".pt", ".tsv", ".mcap", ".usda", ".usdc", ".npz", ".glb")
_PATHLIKE = re.compile(r"^[\w.{}<>*/-]+$")

ALLOWED = {
    # Not a dataset's files: names other formats fix.
    ("stages/clip/model.py", "preprocessor_config.json"): "a transformers model directory's file",
    ("stages/encoders/clip_vit.py", "preprocessor_config.json"): "a transformers model directory's file",
    ("stages/clip/stage.py", "config.json"): "a transformers model directory's file (clip.external_path)",
    ("stages/world/sources/mp3d.py", "R2R_{}.json"): "a file of the R2R download (world.r2r), not of the dataset",
    ("stages/export/mcap_shards.py", "{}.json"): "the repository's MCAP schemas (schemas/mcap/)",
    ("stages/world/phrasebook.py", "r2r_phrases.json"): "the repository's data/language/",
    ("stages/qa/metrics.py", "r2r_reference.json"): "the repository's data/language/",
    ("stages/qa/sections/realism.py", "data/reference/mp3d_r2r.json"): "the repository's data/reference/",
    ("stages/nav/knowledge.py", "graph.json"): "the repository's data/knowledge/",
    ("stages/nav/knowledge.py", "sentences.json"): "the repository's data/knowledge/",
    # Not under the dataset's layout: the runner's and the tasks' own files.
    ("pipeline/runner.py", "{}.json"): "a task's marker inside Dataset.state_dir (the runner's own format)",
    ("stages/clip/stage.py", "resume.pt"): "the task's scratch folder",
    ("stages/speaker/stage.py", "resume.pt"): "the task's scratch folder",
    ("stages/dreamer/train.py", "{}.pt"): "the task's scratch folder",
    ("stages/filter/stage.py", "speaker_round{}.pt"): "the task's scratch folder",
    ("stages/nav/episodes.py", "{}.json"): "a folder the caller names (object-goal episodes out_dir)",
}
"""(file, literal) -> why it is no dataset path. Keep it short."""

PENDING: dict[tuple[str, str], str] = {}
"""Literals left in files another change is restructuring; delete each entry as it goes."""


def _text(node: ast.AST) -> str | None:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr):  # an f-string, its fields as {}
        return "".join(v.value if isinstance(v, ast.Constant) else "{}" for v in node.values)
    return None


def _looks_like_path(s: str) -> bool:
    if s.startswith("*") and "/" not in s:
        return False  # a glob pattern within a folder a Dataset method names ("*.json")
    return bool(_PATHLIKE.match(s)) and (s.endswith(EXTS) or ("/" in s and s.split("/")[0] in FOLDERS))


def path_literals(path: Path) -> list[tuple[int, str]]:
    """(line, text) of the strings in ``path`` that look like a dataset path: a file name with a
    dataset extension or a path under a dataset folder, and a dataset folder joined with ``/``.
    Docstrings, f-string pieces and glob patterns are not paths."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip: set[int] = set()
    joined: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Expr):  # docstrings, attribute docstrings
            skip.add(id(node.value))
        elif isinstance(node, ast.JoinedStr):
            skip.update(id(v) for v in node.values)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in ("glob", "rglob"):
            skip.update(id(a) for a in node.args)
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div):
            joined.add(id(node.right))
    out = []
    for node in ast.walk(tree):
        s = _text(node)
        if s is None or id(node) in skip:
            continue
        if _looks_like_path(s) or (id(node) in joined and s in FOLDERS):
            out.append((node.lineno, s))
    return sorted(out)


def test_dataset_paths_are_named_in_the_layout_only():
    found = {(str(p.relative_to(REPO)), line, s) for p in _modules("stages/**/*.py", "pipeline/**/*.py")
             for line, s in path_literals(p)}
    bad = sorted(f"{f}:{line}: {s!r}" for f, line, s in found if (f, s) not in ALLOWED and (f, s) not in PENDING)
    assert not bad, "dataset paths outside schemas/layout.py (add a Dataset method):\n" + "\n".join(bad)
    stale = sorted({*ALLOWED, *PENDING} - {(f, s) for f, _, s in found})
    assert not stale, f"allow-list entries that match nothing any more (delete them): {stale}"


def test_the_path_check_finds_what_it_should(tmp_path):
    """The scanner itself: what it flags and what it leaves."""
    src = tmp_path / "m.py"
    src.write_text('"""docs: features/clip.hdf5"""\n'
                   'A = "checkpoints/clip.pt"\n'
                   'B = root / "houses" / f"{scan}.json"\n'
                   'C = f"annotations/R2R_{split}.json"\n'
                   'D = sorted(d.glob("*.json"))\n'
                   'E = "a sentence about rooms/ and houses/"\n'
                   'F = root / "textures"\n')
    assert [s for _, s in path_literals(src)] == ["checkpoints/clip.pt", "houses", "{}.json", "annotations/R2R_{}.json"]
