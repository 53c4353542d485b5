#!/usr/bin/env python3
"""The crate's import graph between source files, and any circles in it.

Usage: python3 tools/import_graph.py [--dot] [SRC_DIR]

An edge a -> b means a file of the library names the module of file b (`use crate::b`,
`crate::b::item`, `super::b` inside a directory module). Parent modules that only declare and
re-export their children (`mod x; pub use x::...`) count as pointing down to them, and a child's
`super::` reaching back to its facade is an edge up.

Every module belongs to one layer of LAYERS (the table of docs/architecture.md), a module may
import only its own layer and the layers below it, and a folder's modules are all of its layer.
Exits 1 when the graph has a circle, when an import runs up a layer, when a module is in no layer
or when a folder holds two layers.
"""
import pathlib
import re
import sys

ROOT = next((pathlib.Path(a) for a in sys.argv[1:] if not a.startswith("--")),
            pathlib.Path(__file__).resolve().parent.parent / "src")


# Top to bottom; a module imports its own layer and those below. A module listed by a prefix
# (`analysis`) covers its children unless a child is listed itself.
LAYERS = [
    ("run", ["sweep", "sweep::runner", "sweep::search", "slurm", "render", "export"]),
    ("driver", ["sim", "lock"]),
    ("scene", ["scene", "check", "ronpath", "sweep_plan", "boundary", "init"]),
    ("step", ["schedule", "systems", "topology", "state", "checkpoint", "overlap"]),
    ("analysis", ["analysis"]),
    ("data model", ["tissue", "observe", "growth"]),
    ("kernels", ["kernels", "neighbour"]),
    ("vector", ["simd"]),
    ("leaves", ["loops", "geometry", "manifest", "output", "par", "params", "trigger", "shipped"]),
]


def layer_of(module):
    """Index into LAYERS (0 = top) of the longest listed name that is `module` or its parent."""
    best = None
    for k, (_, mods) in enumerate(LAYERS):
        for m in mods:
            if (module == m or module.startswith(m + "::")) and (best is None or len(m) > best[1]):
                best = (k, len(m))
    return None if best is None else best[0]


def layer_violations(edges):
    """Imports that run up a layer, and modules in no layer."""
    out = []
    for a in sorted(edges):
        la = layer_of(a)
        if la is None and a != "lib":
            out.append(f"{a} is in no layer of LAYERS")
            continue
        for b in sorted(edges[a]):
            lb = layer_of(b)
            if la is not None and lb is not None and lb < la:
                out.append(f"{a} ({LAYERS[la][0]}) imports {b} ({LAYERS[lb][0]}), a layer above")
    # A folder (a module with children) holds one layer: its children are in its own.
    for a in sorted(edges):
        parent = a.rsplit("::", 1)[0] if "::" in a else None
        la, lp = layer_of(a), layer_of(parent) if parent else None
        if la is not None and lp is not None and la != lp:
            out.append(f"{a} ({LAYERS[la][0]}) sits in the folder of {parent} ({LAYERS[lp][0]})")
    return out


def module_of(path):
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "mod":
        parts = parts[:-1]
    if parts in (["lib"], ["main"]):
        return parts[0]
    return "::".join(parts)


def files():
    return [p for p in ROOT.rglob("*.rs") if not p.relative_to(ROOT).parts[0] == "cli" and p.name != "main.rs"]


def strip(text):
    text = re.sub(r"//[^\n]*", "", text)
    # Unit tests may reach anywhere; they are not part of the layering.
    cut = re.search(r"#\[cfg\(test\)\]\s*mod tests", text)
    return text[: cut.start()] if cut else text


def graph():
    mods = {module_of(p): p for p in files()}
    names = sorted(mods, key=len, reverse=True)
    edges = {m: set() for m in mods}
    for m, p in mods.items():
        text = strip(p.read_text())
        parent = m.rsplit("::", 1)[0] if "::" in m else None
        refs = set()
        for path in re.findall(r"crate::((?:[a-z_][a-z0-9_]*::)*[a-z_][a-z0-9_]*)", text):
            refs.add(path)
        for path in re.findall(r"\bsuper::((?:[a-z_][a-z0-9_]*::)*[a-z_][a-z0-9_]*)", text):
            refs.add(f"{parent}::{path}" if parent else path)
        for path in re.findall(r"\b(?:pub(?:\(crate\))? )?mod ([a-z_][a-z0-9_]*);", text):
            refs.add(f"{m}::{path}" if m != "lib" else path)
        # `use` groups: crate::{a, b::c}
        for group in re.findall(r"crate::\{([^}]*)\}", text):
            for item in group.split(","):
                item = item.strip()
                if item:
                    refs.add(item.split(" ")[0])
        for r in refs:
            target = next((n for n in names if r == n or r.startswith(n + "::")), None)
            if target and target != m and m != "lib":
                edges[m].add(target)
    return edges


def cycles(edges):
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in edges:
        if v not in index:
            visit(v)
    return out


def main():
    edges = graph()
    if "--dot" in sys.argv:
        print("digraph crate {")
        for a in sorted(edges):
            for b in sorted(edges[a]):
                print(f'  "{a}" -> "{b}";')
        print("}")
    else:
        for a in sorted(edges):
            print(f"{a:24s} -> {', '.join(sorted(edges[a])) or '-'}")
    found = cycles(edges)
    for c in found:
        print("circle:", " <-> ".join(c), file=sys.stderr)
    if not found:
        print("no circles", file=sys.stderr)
    up = layer_violations(edges)
    for v in up:
        print("layer:", v, file=sys.stderr)
    if not up:
        print("every import runs down the layers", file=sys.stderr)
    return 1 if found or up else 0


if __name__ == "__main__":
    sys.exit(main())
