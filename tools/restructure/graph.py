"""Module import graph of quavmj (all imports, function-level included): its cycles."""
import ast
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
def file_mod(p):
    parts = list(p.relative_to(ROOT).with_suffix('').parts)
    if parts[0] == 'controllers': parts = ['quavmj'] + parts
    if parts[-1] == '__init__': parts = parts[:-1]
    return '.'.join(parts)
mods = {}
for top in ('quavmj', 'controllers'):
    for p in (ROOT / top).rglob('*.py'):
        mods[file_mod(p)] = p
def resolve(n):
    while n and n not in mods: n = n.rpartition('.')[0]
    return n
g = {}
for m, p in mods.items():
    out = set()
    for node in ast.walk(ast.parse(p.read_text())):
        if isinstance(node, ast.Import): names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module + '.' + a.name for a in node.names]
        else: continue
        for n in names:
            if n.startswith('quavmj'):
                r = resolve(n)
                if r and r != m and r != 'quavmj': out.add(r)
    g[m] = out
# Tarjan
idx = {}; low = {}; st = []; on = set(); sccs = []; c = [0]
sys.setrecursionlimit(10000)
def sc(v):
    idx[v] = low[v] = c[0]; c[0] += 1; st.append(v); on.add(v)
    for w in g[v]:
        if w not in idx: sc(w); low[v] = min(low[v], low[w])
        elif w in on: low[v] = min(low[v], idx[w])
    if low[v] == idx[v]:
        s = []
        while True:
            w = st.pop(); on.discard(w); s.append(w)
            if w == v: break
        if len(s) > 1: sccs.append(s)
for v in g:
    if v not in idx: sc(v)
for s in sccs:
    print(len(s), sorted(s))
    for a in s:
        print('   ', a, '->', sorted(x for x in g[a] if x in s))
