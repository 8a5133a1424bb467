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
