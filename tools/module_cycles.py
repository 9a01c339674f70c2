#!/usr/bin/env python3
"""Module-dependency cycles of a Rust crate, from its `crate::` paths.

Usage: python3 tools/module_cycles.py offboard/src [--depth 1]

Every `crate::a::b` path in a file (use lines and inline paths, comments and doc links
skipped) is an edge from the file's module to `a` (depth 1: the top-level layer) or `a::b`.
lib.rs (the crate root's re-exports) is not a layer and is skipped. Prints the strongly
connected components with more than one module and exits 1 if there is any, else prints
"no module cycle" and exits 0.
"""
import os
import re
import sys


def module_of(root, path, depth):
    rel = os.path.relpath(path, root)[:-3].split(os.sep)
    if rel[-1] == "mod":
        rel = rel[:-1]
    return "::".join(rel[:depth])


def edges(root, depth):
    g = {}
    for d, _, files in os.walk(root):
        for f in files:
            if not f.endswith(".rs"):
                continue
            p = os.path.join(d, f)
            if os.path.relpath(p, root) == "lib.rs" or os.path.relpath(p, root).startswith("bin"):
                continue
            m = module_of(root, p, depth)
            g.setdefault(m, set())
            in_tests = False
            for line in open(p, encoding="utf-8"):
                s = line.strip()
                if s.startswith("//"):
                    continue
                if s.startswith("#[cfg(test)]"):
                    in_tests = True
                if in_tests:
                    continue
                for hit in re.findall(r"crate::((?:\w+::)*\w+)", s):
                    parts = [x for x in hit.split("::") if not x[:1].isupper()]
                    target = "::".join(parts[:depth])
                    if target and target != m:
                        g[m].add(target)
    return g


def sccs(g):
    index, low, stack, on, out, n = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = n[0]
        n[0] += 1
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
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
            out.append(comp)

    for v in list(g):
        if v not in index:
            visit(v)
    return out


def main():
    root = sys.argv[1]
    depth = int(sys.argv[sys.argv.index("--depth") + 1]) if "--depth" in sys.argv else 1
    g = edges(root, depth)
    cycles = [c for c in sccs(g) if len(c) > 1]
    for c in cycles:
        print("cycle:", " <-> ".join(sorted(c)))
    if cycles:
        return 1
    print(f"no module cycle among {len(g)} modules (depth {depth})")
    for m in sorted(g):
        print(f"  {m} -> {', '.join(sorted(g[m])) or '-'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
