#!/usr/bin/env python3
"""Each crate's import graph between its source files, and any circles in it.

Usage: python3 tools/import_graph.py [--dot] [SRC_DIR ...]

The crates of the workspace are layers, and Cargo refuses a crate that imports one above it
(docs/architecture.md). What Cargo does not check is the order inside a crate: modules of one
crate may name each other in a circle. This script draws that graph for every crate (the root's
`src/` and each `crates/*/src`, or the directories given) and exits 1 when one has a circle.

An edge a -> b means a file of the crate names the module of file b (`use crate::b`,
`crate::b::item`, `super::b` inside a directory module). Parent modules that only declare and
re-export their children (`mod x; pub use x::...`) count as pointing down to them, and a child's
`super::` reaching back to its facade is an edge up. Names of other crates are not edges here.
"""
import pathlib
import re
import sys

HERE = pathlib.Path(__file__).resolve().parent.parent


def crate_dirs():
    given = [pathlib.Path(a) for a in sys.argv[1:] if not a.startswith("--")]
    return given or [HERE / "src"] + sorted(p / "src" for p in (HERE / "crates").iterdir() if (p / "src").is_dir())


def module_of(root, path):
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "mod":
        parts = parts[:-1]
    if parts in (["lib"], ["main"]):
        return parts[0]
    return "::".join(parts)


def files(root):
    return sorted(root.rglob("*.rs"))


def strip(text):
    text = re.sub(r"//[^\n]*", "", text)
    # Unit tests may reach anywhere; they are not part of the layering.
    cut = re.search(r"#\[cfg\(test\)\]\s*mod tests", text)
    return text[: cut.start()] if cut else text


def graph(root):
    mods = {module_of(root, p): p for p in files(root)}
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
            if target and target != m and m not in ("lib", "main"):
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
    failed = False
    dot = "--dot" in sys.argv
    if dot:
        print("digraph workspace {")
    for root in crate_dirs():
        name = root.parent.name if root.parent != HERE else "tissue-ecs"
        edges = graph(root)
        if dot:
            for a in sorted(edges):
                for b in sorted(edges[a]):
                    print(f'  "{name}::{a}" -> "{name}::{b}";')
        else:
            print(f"# {name}")
            for a in sorted(edges):
                print(f"{a:24s} -> {', '.join(sorted(edges[a])) or '-'}")
        for c in cycles(edges):
            print(f"circle in {name}:", " <-> ".join(c), file=sys.stderr)
            failed = True
    if dot:
        print("}")
    if not failed:
        print("no circles", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
