#!/usr/bin/env python3
"""The dependency policy, offline, from `cargo metadata` (what `cargo deny check licenses
bans sources` would check, without its network-fetched databases):

- licenses: every package's SPDX expression is satisfied by the allowed licences below
  (`/` read as OR, as older crates write it);
- bans: none of the banned crates is in the tree (a C TLS stack, for one: the service is
  pure Rust); crates in several versions are listed, not refused;
- sources: every package comes from crates.io, or is this one.

    python3 .ci/deps.py
"""
import json
import re
import subprocess
import sys
from collections import defaultdict

ALLOWED = {
    "MIT", "MIT-0", "Apache-2.0", "Apache-2.0 WITH LLVM-exception", "BSD-2-Clause",
    "BSD-3-Clause", "ISC", "Zlib", "Unicode-3.0", "Unicode-DFS-2016", "Unlicense",
    "CC0-1.0", "BSL-1.0", "BlueOak-1.0.0", "0BSD",
}
BANNED = {"openssl", "openssl-sys", "native-tls"}
CRATES_IO = "registry+https://github.com/rust-lang/crates.io-index"


def allowed(expr):
    """Whether an SPDX expression is satisfied by ALLOWED (AND binds before OR)."""
    tokens = re.findall(r"\(|\)|[^\s()]+", expr.replace("/", " OR "))
    pos = 0

    def peek():
        return tokens[pos] if pos < len(tokens) else None

    def take():
        nonlocal pos
        pos += 1
        return tokens[pos - 1]

    def atom():
        if peek() == "(":
            take()
            value = disjunction()
            take()  # ")"
            return value
        licence = take()
        if peek() == "WITH":
            take()
            licence = f"{licence} WITH {take()}"
        return licence in ALLOWED

    def conjunction():
        value = atom()
        while peek() == "AND":
            take()
            value = atom() and value
        return value

    def disjunction():
        value = conjunction()
        while peek() == "OR":
            take()
            value = conjunction() or value
        return value

    return disjunction() and pos == len(tokens)


def main():
    meta = json.loads(subprocess.run(
        ["cargo", "metadata", "--format-version", "1", "--locked"],
        check=True, capture_output=True, text=True).stdout)
    ours = set(meta["workspace_members"])
    failures, versions = [], defaultdict(set)
    for p in meta["packages"]:
        name = f"{p['name']} {p['version']}"
        versions[p["name"]].add(p["version"])
        if p["id"] in ours:
            continue
        licence = p.get("license")
        if not licence or not allowed(licence):
            failures.append(f"licenses: {name}: {licence or 'no SPDX licence'} is not allowed")
        if p["name"] in BANNED:
            failures.append(f"bans: {name} is banned")
        if p.get("source") != CRATES_IO:
            failures.append(f"sources: {name} comes from {p.get('source')}, not crates.io")
    several = sorted(n for n, v in versions.items() if len(v) > 1)
    print(f"{len(meta['packages'])} packages; in several versions: {', '.join(several) or 'none'}")
    for f in failures:
        print(f)
    print(f"licenses, bans, sources: {'ok' if not failures else f'{len(failures)} failures'}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
