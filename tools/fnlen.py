#!/usr/bin/env python3
"""List functions and files in src/ over the size limits (docs/architecture.md, "Size limits").

A function's length is the number of lines from its `fn` line to its closing brace, the body of
any nested function or closure included. Test modules count like any other code. The numeric
kernels (src/nets/kernels/) are exempt from the function limit: a fused forward and backward pass
reads best as one piece beside the equation it computes.

Exit status 1 when anything is over, listing it. Usage:
    python3 tools/fnlen.py [--max-fn 80] [--max-file 700] [--all] [src]
"""
import os
import re
import sys

EXEMPT_FN = (os.path.join("nets", "kernels") + os.sep,)


def strip(text):
    """Blank out comments, strings and char literals, keeping line breaks."""
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(" " * (j - i))
            i = j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append(re.sub(r"[^\n]", " ", text[i:j]))
            i = j
        elif c == '"' or (c in "rb" and re.match(r'(b?r#*"|b")', text[i:i + 4])):
            m = re.match(r'b?(r(#*))?"', text[i:])
            hashes = m.group(2) or ""
            raw = m.group(1) is not None
            j = i + m.end()
            while j < n:
                if not raw and text[j] == "\\":
                    j += 2
                    continue
                if text[j] == '"' and text.startswith(hashes, j + 1):
                    j += 1 + len(hashes)
                    break
                j += 1
            out.append(re.sub(r"[^\n]", " ", text[i:j]))
            i = j
        elif c == "'" and re.match(r"'(\\.|[^\\'])'", text[i:i + 4]):
            m = re.match(r"'(\\.|[^\\'])'", text[i:])
            out.append(" " * m.end())
            i += m.end()
        else:
            out.append(c)
            i += 1
    return "".join(out)


def functions(text):
    """(name, first line, length in lines) of every fn with a body."""
    code = strip(text)
    found = []
    for m in re.finditer(r"\bfn\s+([A-Za-z_]\w*)", code):
        # The body starts at the first `{` after the signature; a `;` first means no body.
        j = m.end()
        depth = 0
        while j < len(code):
            ch = code[j]
            if ch in "(<[":
                depth += 1
            elif ch in ")>]":
                depth -= 1
            elif ch == ";" and depth <= 0:
                j = -1
                break
            elif ch == "{" and depth <= 0:
                break
            j += 1
        if j < 0 or j >= len(code):
            continue
        braces, k = 0, j
        while k < len(code):
            if code[k] == "{":
                braces += 1
            elif code[k] == "}":
                braces -= 1
                if braces == 0:
                    break
            k += 1
        first = code.count("\n", 0, m.start()) + 1
        last = code.count("\n", 0, k) + 1
        found.append((m.group(1), first, last - first + 1))
    return found


def main():
    args = sys.argv[1:]
    max_fn, max_file, show_all = 80, 700, "--all" in args
    if "--max-fn" in args:
        max_fn = int(args[args.index("--max-fn") + 1])
    if "--max-file" in args:
        max_file = int(args[args.index("--max-file") + 1])
    paths = [a for a in args if not a.startswith("--") and not a.isdigit()]
    src = paths[0] if paths else os.path.join(os.path.dirname(__file__), "..", "src")
    src = os.path.normpath(src)
    over = []
    for d, _, names in sorted(os.walk(src)):
        for name in sorted(names):
            if not name.endswith(".rs"):
                continue
            path = os.path.join(d, name)
            rel = os.path.relpath(path, src)
            text = open(path, encoding="utf-8").read()
            lines = text.count("\n")
            if lines > max_file or (show_all and lines > max_file * 3 // 4):
                over.append((lines > max_file, f"{rel}: file of {lines} lines"))
            if rel.startswith(EXEMPT_FN):
                continue
            for fname, first, length in functions(text):
                if length > max_fn or (show_all and length > max_fn * 3 // 4):
                    over.append((length > max_fn, f"{rel}:{first}: fn {fname} of {length} lines"))
    bad = [msg for is_over, msg in over if is_over]
    for is_over, msg in over:
        if is_over or show_all:
            print(("over  " if is_over else "near  ") + msg)
    if bad:
        print(f"{len(bad)} over the limits (functions {max_fn} lines, files {max_file} lines)")
        return 1
    print(f"every function within {max_fn} lines and every file within {max_file} lines")
    return 0


if __name__ == "__main__":
    sys.exit(main())
