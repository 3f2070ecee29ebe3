"""The house as drawn: which package may import which, and no import cycles.

Every import of every module (top level and inside functions, absolute and relative) is read
with ``ast``. Layers, lowest first; a module may import its own layer and those below:

    continuum  <  harness.dem  <  harness.run  <  harness.tracks  <  harness.measure
               <  harness.rheology  <  harness.report  <  harness.campaign  <  harness.video
               <  harness.bench  <  harness.cli

``continuum`` never imports ``harness``.
"""
from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
LAYERS = ["continuum", "harness.dem", "harness.run", "harness.tracks", "harness.measure",
          "harness.rheology", "harness.report", "harness.campaign", "harness.video",
          "harness.bench", "harness.cli"]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports_of(path: Path) -> set[str]:
    """Project modules imported by a file (resolved to the deepest existing module)."""
    name = module_name(path)
    pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                base = ".".join(up + ([base] if base else []))
            targets = [f"{base}.{a.name}" for a in node.names] + [base]
        else:
            continue
        for t in targets:
            if t.split(".")[0] in ("harness", "continuum"):
                out.add(_existing(t))
    out.discard(name)
    return out


def _existing(mod: str) -> str:
    parts = mod.split(".")
    while parts:
        p = REPO.joinpath(*parts)
        if p.with_suffix(".py").is_file() or (p / "__init__.py").is_file():
            return ".".join(parts)
        parts = parts[:-1]
    return mod


def layer(mod: str) -> int:
    best = -1
    for i, L in enumerate(LAYERS):
        if mod == L or mod.startswith(L + "."):
            best = i
    return best


def graph() -> dict[str, set[str]]:
    files = [p for pkg in ("harness", "continuum") for p in (REPO / pkg).rglob("*.py")]
    return {module_name(p): imports_of(p) for p in files}


def test_every_module_imports_only_its_layer_and_below():
    bad = []
    for mod, deps in sorted(graph().items()):
        if mod == "harness":                 # the public API re-exports lazily by name
            continue
        lm = layer(mod)
        assert lm >= 0, f"{mod} belongs to no layer: add it to LAYERS"
        for d in sorted(deps):
            if d == "harness" or layer(d) > lm:
                bad.append(f"{mod} -> {d}")
    assert not bad, "imports against the layering:\n" + "\n".join(bad)


def test_no_import_cycles():
    g = graph()
    state: dict[str, int] = {}
    cycles = []

    def visit(m, stack):
        state[m] = 1
        for d in sorted(g.get(m, ())):
            if d not in g:
                continue
            if state.get(d) == 1:
                cycles.append(" -> ".join(stack[stack.index(d):] + [d]))
            elif d not in state:
                visit(d, stack + [d])
        state[m] = 2

    for m in sorted(g):
        if m not in state:
            visit(m, [m])
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_the_checker_sees_a_violation(tmp_path):
    """The reader resolves function-level and relative imports (so the test above can fail)."""
    deps = imports_of(REPO / "harness" / "report" / "compare.py")
    assert "harness.tracks.from_dem" in deps and "continuum.tools.io" in deps
    assert layer("harness.cli.tracks") > layer("harness.report.compare")
    deps_c = imports_of(REPO / "continuum" / "response.py")
    assert "continuum.bdf" in deps_c and "continuum.params" in deps_c


def test_public_api_resolves():
    import harness
    for name in harness.__all__:
        assert getattr(harness, name) is not None


def test_nothing_but_the_run_reader_and_the_store_opens_spec_or_status():
    """harness.run (and the store it sits on, harness.dem) is the one reader of spec.toml and
    status.json: no other module, the continuum's included, reads or opens a path built from
    those names (the continuum gets the flow-state schema: continuum.dem_input)."""
    names = {"spec.toml", "status.json"}
    bad = []
    for p in sorted([*(REPO / "harness").rglob("*.py"), *(REPO / "continuum").rglob("*.py")]):
        mod = module_name(p)
        if mod == "harness.run" or mod.startswith("harness.dem"):
            continue
        for node in ast.walk(ast.parse(p.read_text(), str(p))):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and node.func.attr in ("read_text", "read_bytes", "open")):
                lits = {n.value for n in ast.walk(node.func.value) if isinstance(n, ast.Constant)}
                if lits & names:
                    bad.append(f"{mod}:{node.lineno}")
    assert not bad, f"read spec.toml/status.json outside harness.run: {bad}"


def test_no_module_imports_another_modules_private_names():
    """``from X import _name`` across project modules is a hidden coupling: a name used
    elsewhere is public and named so (dunder names and the compiled-kernel module aside)."""
    bad = []
    for p in sorted(p for pkg in ("harness", "continuum") for p in (REPO / pkg).rglob("*.py")):
        for node in ast.walk(ast.parse(p.read_text(), str(p))):
            if not isinstance(node, ast.ImportFrom):
                continue
            mod = node.module or ""
            if not (node.level or mod.split(".")[0] in ("harness", "continuum")):
                continue
            if mod.endswith("_aot_kernels"):
                continue
            for a in node.names:
                if a.name.startswith("_") and not a.name.startswith("__"):
                    bad.append(f"{module_name(p)}:{node.lineno} imports {mod}.{a.name}")
    assert not bad, "private names imported across modules:\n" + "\n".join(bad)


def test_one_gravity():
    """g is defined once (continuum.params.G); no other module writes 9.81 as a number."""
    bad = []
    for p in sorted(p for pkg in ("harness", "continuum") for p in (REPO / pkg).rglob("*.py")):
        for node in ast.walk(ast.parse(p.read_text(), str(p))):
            if isinstance(node, ast.Constant) and isinstance(node.value, float) \
                    and abs(node.value - 9.81) < 1e-12 and module_name(p) != "continuum.params":
                bad.append(f"{module_name(p)}:{node.lineno}")
    assert not bad, f"9.81 written outside continuum.params: {bad}"


def test_one_json_writer():
    """JSON files are written by continuum.tools.io.write_json alone (atomic, NaN -> null):
    no module passes json.dumps(...) to a text writer of its own."""
    bad = []
    for p in sorted(p for pkg in ("harness", "continuum") for p in (REPO / pkg).rglob("*.py")):
        if module_name(p) == "continuum.tools.io":
            continue
        for node in ast.walk(ast.parse(p.read_text(), str(p))):
            if not isinstance(node, ast.Call):
                continue
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            if name not in ("write_text", "atomic_write_text", "write"):
                continue
            for a in node.args:
                for n in ast.walk(a):
                    if (isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)
                            and n.func.attr == "dumps" and getattr(n.func.value, "id", "") == "json"):
                        bad.append(f"{module_name(p)}:{node.lineno}")
    assert not bad, f"JSON written around the one writer: {bad}"


def test_no_python_one_liners_in_the_docs():
    """Every roll-up a README or doc shows is a ``drumrheo`` command, not ``python -c`` (the
    canned test data's provenance notes under tests/data are records, not roll-ups)."""
    hits = []
    for p in REPO.rglob("*.md"):
        rel = p.relative_to(REPO)
        if rel.parts[0] in (".venv", "runs", ".git") or rel.parts[:2] == ("tests", "data"):
            continue
        for i, ln in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            if "python -c" in ln or "python3 -c" in ln:
                hits.append(f"{rel}:{i}")
    assert not hits, hits
