#!/usr/bin/env python3
"""Report import cycles among the crate's source files.

Each file under src/ is one node (`src/nets/smode.rs` is `nets::smode`, `src/nets/mod.rs` is
`nets`). A file depends on another when it names a path into it: `crate::a::b::Item`,
`super::Item`, `self::child::Item`, or (in a parent module) `child::Item`. Paths are resolved to
the longest prefix that is a file. `mod child;` declarations are not dependencies; a parent's
`pub use child::X` is, so a trait that children implement must live in its own file rather than
in the parent that re-exports them.

Comments and string literals are stripped before scanning. Exit status 1 when a cycle exists,
with each strongly connected component printed; `--graph` prints every edge.

Usage: python3 tools/modcycles.py [--graph] [path/to/src]
"""
import os
import re
import sys


def module_of(rel):
    parts = rel[:-3].split(os.sep)
    if parts[-1] == "mod":
        parts = parts[:-1]
    if parts in (["lib"], ["main"]):
        return ()
    return tuple(parts)


def strip(text):
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    text = re.sub(r"//[^\n]*", " ", text)
    text = re.sub(r"b?r#*\"(?:[^\"\\]|\\.)*\"#*", '""', text)
    text = re.sub(r"'(?:[^'\\]|\\.)'", "' '", text)
    return text


def expand_groups(text):
    """`use a::{b, c::d};` -> `a::b a::c::d` so nested paths resolve."""
    def repl(m):
        prefix, body = m.group(1), m.group(2)
        depth, cur, items = 0, "", []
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
        return " ".join(prefix + "::" + i.strip() for i in items if i.strip())

    pat = re.compile(r"([A-Za-z_][\w:]*)::\{([^{}]*)\}")
    for _ in range(4):
        text = pat.sub(repl, text)
    return text


def inline_mods(text):
    """Byte ranges of the bodies of inline `mod name { .. }` blocks."""
    out = []
    for m in re.finditer(r"\bmod\s+[A-Za-z_]\w*\s*\{", text):
        depth, i = 0, m.end() - 1
        while i < len(text):
            if text[i] == "{":
                depth += 1
            elif text[i] == "}":
                depth -= 1
                if depth == 0:
                    break
            i += 1
        out.append((m.end(), i))
    return out


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    show = "--graph" in sys.argv
    src = args[0] if args else os.path.join(os.path.dirname(__file__), "..", "src")
    src = os.path.normpath(src)
    files = {}
    for d, _, names in os.walk(src):
        for n in names:
            if n.endswith(".rs"):
                rel = os.path.relpath(os.path.join(d, n), src)
                files[module_of(rel)] = os.path.join(d, n)
    mods = set(files)
    bin_root = files.get(())

    def resolve(path):
        for k in range(len(path), 0, -1):
            if tuple(path[:k]) in mods:
                return tuple(path[:k])
        return None

    edges = {m: set() for m in mods}
    ident = r"[A-Za-z_]\w*"
    for mod, path in files.items():
        if mod == ():
            continue
        text = expand_groups(strip(open(path, encoding="utf-8").read()))
        children = {m[-1] for m in mods if len(m) == len(mod) + 1 and m[: len(mod)] == mod}
        inline = inline_mods(text)
        for m in re.finditer(r"(?<![\w:])((?:%s::)+%s)" % (ident, ident), text):
            segs = m.group(1).split("::")
            if segs[0] == "crate":
                target = resolve(segs[1:])
            elif segs[0] == "super":
                base = list(mod)
                # Inside an inline `mod tests { .. }` the first `super` is the file itself.
                depth = sum(1 for a, b in inline if a < m.start() < b)
                while segs and segs[0] == "super" and depth > 0:
                    depth -= 1
                    segs = segs[1:]
                while segs and segs[0] == "super":
                    base = base[:-1]
                    segs = segs[1:]
                target = resolve(base + segs)
            elif segs[0] == "self":
                target = resolve(list(mod) + segs[1:])
            elif segs[0] in children:
                target = resolve(list(mod) + segs)
            else:
                target = None
            if target is not None and target != mod and target != ():
                edges[mod].add(target)
    # Tarjan's strongly connected components.
    index, low, stack, on, sccs, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(edges[v]):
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
                sccs.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in sorted(mods):
        if v not in index and v != ():
            visit(v)
    name = lambda m: "::".join(m)
    if show:
        for m in sorted(edges):
            for t in sorted(edges[m]):
                print(f"{name(m)} -> {name(t)}")
    if sccs:
        for comp in sccs:
            print(f"cycle of {len(comp)} modules: " + ", ".join(name(c) for c in comp))
        return 1
    print(f"no import cycles among {len(mods) - (1 if bin_root else 0)} modules")
    return 0


if __name__ == "__main__":
    sys.exit(main())
