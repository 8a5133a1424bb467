import importlib
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_folders_are_subpackages_of_oomech():
    for name in ("fom", "rom", "surrogate", "datasets", "reports"):
        mod = importlib.import_module(f"oomech.{name}")
        assert Path(mod.__file__).resolve().parent == ROOT / name


def test_no_top_level_import_names_taken(tmp_path):
    # run outside the source tree: the installed project must not provide these names
    code = ("import importlib.util, sys\n"
            "for n in ('datasets', 'surrogate', 'reports', 'fom', 'rom'):\n"
            "    s = importlib.util.find_spec(n)\n"
            f"    assert s is None or not str(s.origin or '').startswith({str(ROOT)!r}), n\n"
            "import oomech.datasets, oomech.surrogate, oomech.reports\n")
    subprocess.run([sys.executable, "-c", code], cwd=tmp_path, check=True)


PACKAGES = ("fom", "datasets", "rom", "surrogate", "calibration", "discrepancy", "reports", "oomech")


def test_no_private_name_is_imported_across_packages():
    """``from oomech.<other package>... import _name`` couples a package to another's
    internals; within a package it is fine."""
    import ast

    bad = []
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if not (isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("oomech.")):
                    continue
                parts = node.module.split(".")
                other = parts[1] if parts[1] in PACKAGES else "oomech"
                if other == pkg:
                    continue
                names = [a.name for a in node.names] + [p for p in parts[2:]]
                bad += [f"{path.relative_to(ROOT)}:{node.lineno} {node.module}.{n}" for n in names
                        if n.startswith("_")]
    assert not bad, bad


#: imported inside functions on purpose: optional dependencies (the ``ml``, ``campaign``,
#: ``screen``, ``fast`` and ``cli`` extras) and the compiled kernels that need them
OPTIONAL_IMPORTS = {"torch", "sklearn", "threadpoolctl", "dask", "distributed", "SALib", "numba", "pymetis", "rich"}
COMPILED_KERNELS = {"oomech.fom._ooplasm_jit", "oomech.fom._zona_jit", "oomech.surrogate._warp_jit"}


def test_imports_sit_at_module_level_except_optional_ones():
    """Inside a function only an optional dependency (or a compiled kernel built on one) is
    imported, so the package graph is readable from each module's head. The command line's
    verb modules are the one exception: their handlers import the stage they call, so that
    ``oomech --help`` does not load every stage."""
    import ast

    bad = []
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            if path.is_relative_to(ROOT / "oomech" / "cli"):
                continue
            for fn in ast.walk(ast.parse(path.read_text())):
                if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    continue
                for node in ast.walk(fn):
                    if isinstance(node, ast.Import):
                        names = [a.name for a in node.names]
                    elif isinstance(node, ast.ImportFrom):
                        names = [f"{node.module}.{a.name}" for a in node.names]
                    else:
                        continue
                    bad += [f"{path.relative_to(ROOT)}:{node.lineno} {n}" for n in names
                            if n.split(".")[0] not in OPTIONAL_IMPORTS and n not in COMPILED_KERNELS]
    assert not bad, bad


def test_every_relative_link_in_the_readme_and_docs_resolves():
    """A manual whose links point nowhere is not one: every relative Markdown link of the
    README and docs/ names a file or folder that exists."""
    import re
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent
    bad = []
    for md in [root / "README.md", *sorted((root / "docs").rglob("*.md"))]:
        for m in re.finditer(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", md.read_text()):
            target = m.group(1)
            if not target.startswith(("http://", "https://", "mailto:")) and not (md.parent / target).exists():
                bad.append(f"{md.relative_to(root)}: {target}")
    assert not bad, bad
