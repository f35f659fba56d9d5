#!/usr/bin/env python3
"""The layout rules of src/: no import circle between modules, no file over 800 lines,
no function of the HTTP layer (src/api) over 60 lines.

Import circles, between the modules of the library crate:

Every file is a module (src/a/b.rs and src/a/b/mod.rs are a::b). A module depends on
another when it names it or something in it: a `use` (re-exports included) or a path
written in the code (`crate::…`, `super::…`, `self::…`, or a child module's name). A
path to an item resolves to the module that holds it as written: `crate::geometry::Mat3`
is a dependency on `geometry`, where the name is looked up. A circle is a set of modules
that reach each other (a strongly connected component of more than one module, or a
module that names itself through a parent). Prints every breach of a rule; exits 1 if
there is one.

    python3 .ci/layout.py [src]
"""
import os
import re
import sys


def modules(root):
    """Module path (tuple) -> file, for the library crate under `root`."""
    out = {}
    for dirpath, _, files in os.walk(root):
        for f in files:
            if not f.endswith(".rs"):
                continue
            rel = os.path.relpath(os.path.join(dirpath, f), root)
            parts = rel[:-3].split(os.sep)
            if parts == ["main"]:
                continue  # the binary, not the library
            if parts == ["lib"]:
                parts = []
            elif parts[-1] == "mod":
                parts = parts[:-1]
            out[tuple(parts)] = os.path.join(dirpath, f)
    return out


def strip(text):
    """The code without comments, string and char literals (lifetimes kept), in one scan."""
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            i = n if j < 0 else j + 2
            out.append(" ")
        elif c in "rb" and not (i and (text[i - 1].isalnum() or text[i - 1] == "_")) and re.match(r"b?r#*\"", text[i:]):
            m = re.match(r"b?r(#*)\"", text[i:])
            close = "\"" + m.group(1)
            j = text.find(close, i + len(m.group(0)))
            out.append('""')
            i = n if j < 0 else j + len(close)
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            out.append('""')
            i = j + 1
        elif c == "'":
            if text.startswith("\\", i + 1):
                j = text.find("'", i + 3)
                out.append("' '")
                i = n if j < 0 else j + 1
            elif i + 2 < n and text[i + 2] == "'":
                out.append("' '")
                i += 3
            else:
                out.append(c)  # a lifetime
                i += 1
        else:
            out.append(c)
            i += 1
    return "".join(out)


def use_paths(tree):
    """Every path a use tree names: `a::{b, c::{self, d}}` -> a::b, a::c, a::c::d."""
    tree = re.sub(r"\s+", "", tree)
    out = []

    def parse(s, i, prefix):
        # a path, then optionally ::{list}
        m = re.match(r"((?:\w+::)*)(\w+|\*|\{)", s[i:])
        if not m:
            return i
        segs = [p for p in m.group(1).split("::") if p]
        head = m.group(2)
        i += len(m.group(1))
        if head == "{":
            i += 1
            base = prefix + segs
            while i < len(s) and s[i] != "}":
                i = parse(s, i, base)
                if i < len(s) and s[i] == ",":
                    i += 1
            out.append(base)
            return i + 1
        i += len(head)
        if head == "*":
            out.append(prefix + segs)
        elif head == "self":
            out.append(prefix + segs)
        else:
            out.append(prefix + segs + [head])
        if s[i:].startswith("as"):
            m2 = re.match(r"as\w+", s[i:])
            i += len(m2.group(0)) if m2 else 0
        return i

    parse(tree, 0, [])
    return out


def resolve(path, here, known):
    """The module a path names from module `here`, or None outside the crate."""
    if not path:
        return None
    if path[0] == "crate":
        base, rest = (), path[1:]
    elif path[0] in ("super", "self"):
        base = here
        rest = list(path)
        while rest and rest[0] in ("super", "self"):
            if rest[0] == "super":
                base = base[:-1]
            rest = rest[1:]
    elif here + (path[0],) in known:
        base, rest = here, path
    else:
        return None  # another crate, std, or a name in scope
    target = tuple(base)
    for seg in rest:
        if target + (seg,) in known:
            target = target + (seg,)
        else:
            break
    return target


def inline_modules(code):
    """`code` without its inline `mod name { … }` blocks, and the blocks: (name, body)."""
    blocks, out, i = [], [], 0
    for m in re.finditer(r"\bmod\s+(\w+)\s*\{", code):
        if m.start() < i:
            continue
        depth, j = 1, m.end()
        while j < len(code) and depth:
            depth += {"{": 1, "}": -1}.get(code[j], 0)
            j += 1
        out.append(code[i:m.start()])
        blocks.append((m.group(1), code[m.end():j - 1]))
        i = j
    out.append(code[i:])
    return "".join(out), blocks


def named(code, here, known, scope):
    """The modules `code` (in module `scope`, inside the file of `here`) names."""
    code, blocks = inline_modules(code)
    paths = []
    for u in re.finditer(r"\buse\s+([^;]+);", code):
        paths += use_paths(u.group(1))
    for p in re.finditer(r"\b((?:crate|super|self)(?:::\w+)+)", code):
        paths.append(p.group(1).split("::"))
    found = set()
    for p in paths:
        t = resolve(p, scope, known)
        if t is not None:
            # A path into the file's own inline modules is the file itself.
            found.add(here if t[: len(here)] == here and len(t) >= len(here) and t not in known else t)
    for inner, body in blocks:
        found |= named(body, here, known, scope + (inner,))
    return found


def dependencies(known):
    deps = {m: set() for m in known}
    for m, path in known.items():
        code = strip(open(path, encoding="utf-8").read())
        deps[m] = {t for t in named(code, m, known, m) if t != m}
    return deps


def circles(deps):
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]
    sys.setrecursionlimit(10000)

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in deps[v]:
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

    for v in deps:
        if v not in index:
            visit(v)
    return out


MAX_FILE_LINES = 800
MAX_API_FN_LINES = 60


def long_functions(path):
    """(name, lines) of every function in the file longer than MAX_API_FN_LINES."""
    lines = strip(open(path, encoding="utf-8").read()).split("\n")
    out = []
    for i, line in enumerate(lines):
        m = re.search(r"\bfn\s+(\w+)", line)
        if not m:
            continue
        depth, started, j = 0, False, i
        while j < len(lines):
            for ch in lines[j]:
                if ch == "{":
                    depth += 1
                    started = True
                elif ch == "}":
                    depth -= 1
            if started and depth <= 0:
                break
            if not started and lines[j].rstrip().endswith(";"):
                break  # a declaration without a body
            j += 1
        if started and j - i + 1 > MAX_API_FN_LINES:
            out.append((m.group(1), j - i + 1))
    return out


def name(m):
    return "crate" if not m else "::".join(m)


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else "src"
    known = modules(root)
    deps = dependencies(known)
    found = circles(deps)
    edges = sum(len(d) for d in deps.values())
    for comp in found:
        members = set(comp)
        print("circle: " + ", ".join(name(m) for m in comp))
        for m in comp:
            inside = sorted(name(t) for t in deps[m] if t in members)
            print(f"  {name(m)} -> {', '.join(inside)}")
    print(f"{len(known)} modules, {edges} dependencies, {len(found)} circles")
    breaches = len(found)
    for m, path in sorted(known.items()):
        n = sum(1 for _ in open(path, encoding="utf-8"))
        if n > MAX_FILE_LINES:
            print(f"{path}: {n} lines (at most {MAX_FILE_LINES})")
            breaches += 1
        if m[:1] == ("api",):
            for fn, length in long_functions(path):
                print(f"{path}: fn {fn} is {length} lines (at most {MAX_API_FN_LINES} in src/api)")
                breaches += 1
    print(f"files over {MAX_FILE_LINES} lines and functions of src/api over {MAX_API_FN_LINES}: "
          f"{breaches - len(found)}")
    return 1 if breaches else 0


if __name__ == "__main__":
    sys.exit(main())
