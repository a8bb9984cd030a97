"""Moves top-level functions/classes between modules verbatim (issue 35's CLI split; run once).

``extract(src, names, dst, doc)``: the definitions named (with the comments directly above them) leave
``src`` and are appended to ``dst`` (created with docstring ``doc``); ``dst`` gets ``src``'s import
block, and every name it still needs from ``src`` imported from there; ruff then drops what is unused.
"""

from __future__ import annotations

import ast
import json
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _module(path: Path) -> str:
    return ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")


def _segments(text: str, names: set[str]) -> tuple[list[tuple[int, int]], ast.Module]:
    tree = ast.parse(text)
    lines = text.splitlines()
    out = []
    for node in tree.body:
        name = getattr(node, "name", None)
        if name is None and isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            name = node.targets[0].id
        if name in names:
            start = (node.decorator_list[0].lineno if getattr(node, "decorator_list", None) else node.lineno) - 1
            while start > 0 and lines[start - 1].startswith("#"):
                start -= 1
            out.append((start, node.end_lineno))
    return out, tree


def _import_block(tree: ast.Module, text: str) -> str:
    lines = text.splitlines()
    keep = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    return "\n".join("\n".join(lines[n.lineno - 1:n.end_lineno]) for n in keep)


def extract(src: str, names: list[str], dst: str, doc: str) -> None:
    sp, dp = ROOT / src, ROOT / dst
    text = sp.read_text()
    segs, tree = _segments(text, set(names))
    found = len(segs)
    if found != len(names):
        raise SystemExit(f"{src}: found {found} of {names}")
    lines = text.splitlines(keepends=True)
    moved = "".join("".join(lines[a:b]).rstrip() + "\n\n\n" for a, b in sorted(segs))
    for a, b in sorted(segs, reverse=True):
        del lines[a:b]
    rest = "".join(lines)
    while "\n\n\n\n" in rest:
        rest = rest.replace("\n\n\n\n", "\n\n\n")
    sp.write_text(rest)
    imports = _import_block(tree, text)
    if dp.exists():
        body = dp.read_text().rstrip() + "\n\n\n" + moved
        dp.write_text(body)
    else:
        dp.parent.mkdir(parents=True, exist_ok=True)
        dp.write_text(f'"""{doc}"""\n\n{imports}\n\n\n{moved}')
    # names the moved code still needs from the source module
    defined = {getattr(n, "name", None) for n in ast.parse(rest).body} | {
        t.id for n in ast.parse(rest).body if isinstance(n, ast.Assign) for t in n.targets if isinstance(t, ast.Name)}
    out = subprocess.run(["ruff", "check", "--select", "F821", "--output-format", "json", str(dp)],
                         capture_output=True, text=True).stdout
    need = sorted({e["message"].split("`")[1] for e in json.loads(out or "[]")} & defined)
    if need:
        t = dp.read_text()
        i = t.index('"""', 3) + 3
        t = t[:i] + f"\n\nfrom {_module(sp)} import {', '.join(need)}\n" + t[i:]
        dp.write_text(t)
    subprocess.run(["ruff", "check", "--fix", "-q", "--select", "F401,I", str(dp), str(sp)], capture_output=True)
    print(f"{src} -> {dst}: {', '.join(names)}" + (f" (imports {need} from the source)" if need else ""))
