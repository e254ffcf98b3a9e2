#!/usr/bin/env python3
"""Lists import circles between the source files of src/ (ARCHITECTURE.md: "no import circle").

A file depends on another when it names an item there: `use crate::a::b::Item;`, `super::x`,
or a path `crate::a::b::f(...)` in code. Paths into a `mod.rs` are followed through its
`pub use` re-exports to the file that defines the item. Edges between a module and its own
ancestors or descendants are not counted (a parent re-exporting or dispatching to its
children, a child using its parent's types, is the layout working as meant); test-only files
and `#[cfg(test)]` blocks are left out. Prints each strongly connected group of more than
one file and exits 1 if there is any.

Usage: python3 tools/import_cycles.py [SRC_DIR]   (default: src)
"""

import os
import re
import sys

SRC = sys.argv[1] if len(sys.argv) > 1 else "src"


def module_of(rel):
    parts = rel[:-3].split("/")
    if parts[-1] in ("mod", "lib"):
        parts = parts[:-1]
    return tuple(parts)


files = {}
for root, _, names in os.walk(SRC):
    for n in names:
        if n.endswith(".rs"):
            rel = os.path.relpath(os.path.join(root, n), SRC)
            if rel == "main.rs" or "test" in os.path.basename(rel):
                continue
            files[module_of(rel)] = rel


def strip(source):
    source = re.sub(r"//[^\n]*", "", source)
    source = re.sub(r"/\*.*?\*/", "", source, flags=re.S)
    source = re.sub(r'"(\\.|[^"\\])*"', '""', source)
    i = source.find("#[cfg(test)]")
    return source if i < 0 else source[:i]


def expand(tree):
    """'a::{b, c::{d, e}}' -> ['a::b', 'a::c::d', 'a::c::e']."""
    tree = tree.strip()
    m = re.match(r"^([\w:]*?)(::)?\{(.*)\}$", tree, re.S)
    if not m:
        return [re.sub(r"\s+as\s+\w+$", "", tree)]
    prefix, body = m.group(1), m.group(3)
    items, depth, cur = [], 0, ""
    for ch in body:
        if ch == "{":
            depth += 1
        elif ch == "}":
            depth -= 1
        if ch == "," and depth == 0:
            items.append(cur)
            cur = ""
        else:
            cur += ch
    items.append(cur)
    out = []
    for it in items:
        it = it.strip()
        if not it:
            continue
        for e in expand(it):
            out.append(prefix + "::" + e if prefix else e)
    return out


code = {m: strip(open(os.path.join(SRC, f)).read()) for m, f in files.items()}


def absolute(mod, is_dir_module, path):
    segs = path.split("::")
    if segs[0] == "crate":
        return tuple(segs[1:])
    base = list(mod)
    if segs[0] == "self":
        return tuple(base + segs[1:])
    if segs[0] == "super":
        while segs and segs[0] == "super":
            base = base[:-1]
            segs = segs[1:]
        return tuple(base + segs)
    return None


def reexports(mod):
    """name -> absolute path of `pub use` items in module `mod`; globs as ('*', path)."""
    out, globs = {}, []
    src = code.get(mod, "")
    for m in re.finditer(r"pub(?:\(crate\))?\s+use\s+([^;]+);", src):
        for p in expand(m.group(1)):
            a = absolute(mod, True, p) if p.split("::")[0] in ("crate", "self", "super") else tuple(list(mod) + p.split("::"))
            if a is None:
                continue
            if a[-1] == "*":
                globs.append(a[:-1])
            else:
                out[a[-1]] = a
    return out, globs


def defines(mod, name):
    return re.search(r"pub(?:\([\w:]+\))?\s+(?:fn|struct|enum|type|const|static|trait|mod)\s+" + re.escape(name) + r"\b", code.get(mod, "")) is not None


def resolve(path, depth=0):
    """The module (file) that holds the item at absolute `path`."""
    for k in range(len(path), 0, -1):
        if path[:k] in files:
            mod, rest = path[:k], path[k:]
            break
    else:
        return None
    if not rest or depth > 8 or defines(mod, rest[0]):
        return mod
    named, globs = reexports(mod)
    if rest[0] in named and named[rest[0]] != path[: k] + (rest[0],):
        target = resolve(named[rest[0]] + rest[1:], depth + 1)
        return target or mod
    for g in globs:
        target = resolve(g + rest, depth + 1)
        if target and target != mod:
            return target
    return mod


def related(a, b):
    return a[: len(b)] == b or b[: len(a)] == a


edges = {m: set() for m in files}
for mod, src in code.items():
    paths = []
    for m in re.finditer(r"\buse\s+([^;]+);", src):
        paths += expand(m.group(1))
    paths += re.findall(r"\b(?:crate|super|self)(?:::\w+)+", src)
    for p in paths:
        head = p.split("::")[0]
        if head not in ("crate", "self", "super"):
            continue
        a = absolute(mod, True, p)
        if a is None:
            continue
        t = resolve(a)
        if t is not None and t != mod and not related(t, mod):
            edges[mod].add(t)

# Tarjan's strongly connected components.
index, low, stack, on, sccs, counter = {}, {}, [], set(), [], [0]
sys.setrecursionlimit(10000)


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
            sccs.append(comp)


for v in files:
    if v not in index:
        visit(v)
for comp in sccs:
    names = sorted(files[m] for m in comp)
    print(f"circle of {len(names)} files: " + ", ".join(names))
    for m in sorted(comp):
        inside = sorted(files[t] for t in edges[m] if t in comp)
        print(f"  {files[m]} -> {', '.join(inside)}")
print(f"{len(sccs)} import circle(s) among {len(files)} files")
sys.exit(1 if sccs else 0)
