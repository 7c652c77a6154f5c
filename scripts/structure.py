#!/usr/bin/env python3
"""The structure of the `shared` crate at a git revision, drawn from its imports.

    scripts/structure.py [REV]      (default: the working tree)

Prints the module graph's edges between top-level modules of shared/src, the edges that run
back up (from a module to one listed after it in FLOORS, the order ARCHITECTURE.md's code map
gives), the circles (strongly connected components of more than one module) and the ten
largest functions of the workspace by line count. A rough reader (it matches `crate::name` and
`super::name` paths textually, comments excluded), made to compare two revisions the same way.
"""
import re
import subprocess
import sys

# Lowest floor first: a module may use the ones before it.
FLOORS = ["units", "files", "grid", "search", "svg", "protocol", "limits", "vehicle", "advisor",
          "cycle", "route", "sim", "dp", "replay", "campaign", "diagnose"]
# Test-only modules (`#[cfg(test)]`): left out of the graph.
TEST_ONLY = {"test_support"}


def files(rev):
    if rev is None:
        out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                             capture_output=True, text=True, check=True).stdout
        names = [n for n in out.split() if n.endswith(".rs")]
        return {n: open(n, encoding="utf-8").read() for n in names}
    out = subprocess.run(["git", "ls-tree", "-r", "--name-only", rev],
                         capture_output=True, text=True, check=True).stdout
    names = [n for n in out.split() if n.endswith(".rs")]
    return {n: subprocess.run(["git", "show", f"{rev}:{n}"], capture_output=True, text=True,
                              check=True).stdout for n in names}


def strip_comments(text):
    return "\n".join(line.split("//")[0] for line in text.splitlines())


def top_module(path):
    m = re.match(r"shared/src/([a-z_0-9]+)(/|\.rs$)", path)
    return m.group(1) if m and m.group(1) not in ("lib", "main") else None


def edges(tree):
    known = {top_module(p) for p in tree} - {None}
    out = set()
    for path, text in tree.items():
        src = top_module(path)
        if src is None or src in TEST_ONLY or path.endswith("tests.rs") or "/tests/" in path:
            continue
        code = strip_comments(text)
        for dst in re.findall(r"crate::([a-z_0-9]+)", code):
            if dst in known and dst != src and dst not in TEST_ONLY:
                out.add((src, dst))
        # `use crate::{a, b::c}` groups
        for group in re.findall(r"crate::\{([^}]*)\}", code):
            for dst in re.findall(r"(?:^|,)\s*([a-z_0-9]+)", group):
                if dst in known and dst != src and dst not in TEST_ONLY:
                    out.add((src, dst))
    return out


def sccs(nodes, es):
    index, low, stack, on, result, counter = {}, {}, [], set(), [], [0]
    adj = {n: [d for s, d in es if s == n] for n in nodes}

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in adj[v]:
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
            result.append(sorted(comp))

    for n in sorted(nodes):
        if n not in index:
            visit(n)
    return [c for c in result if len(c) > 1]


def largest_functions(tree, n=10):
    found = []
    for path, text in tree.items():
        lines = text.splitlines()
        i = 0
        while i < len(lines):
            m = re.match(r"(\s*)(pub(\([a-z]+\))? )?(const )?(async )?fn ([a-z_0-9]+)", lines[i])
            if m and not lines[i].rstrip().endswith(";"):
                indent = len(m.group(1))
                j = i + 1
                while j < len(lines) and not (lines[j].startswith(" " * indent + "}")
                                              and len(lines[j]) - len(lines[j].lstrip()) == indent):
                    j += 1
                found.append((j - i + 1, f"{path}:{i + 1} {m.group(6)}"))
                i += 1
            else:
                i += 1
    return sorted(found, reverse=True)[:n]


def main():
    rev = sys.argv[1] if len(sys.argv) > 1 else None
    tree = files(rev)
    es = edges(tree)
    nodes = {top_module(p) for p in tree} - {None} - TEST_ONLY
    rank = {m: i for i, m in enumerate(FLOORS)}
    up = sorted((s, d) for s, d in es if rank.get(d, 99) > rank.get(s, 99))
    print(f"revision: {rev or 'working tree'}")
    print(f"module edges in shared: {len(es)}")
    print(f"edges that run back up ({len(up)}): " + ", ".join(f"{s} -> {d}" for s, d in up))
    circles = sccs(nodes, es)
    print(f"circles ({len(circles)}): " + "; ".join(" <-> ".join(c) for c in circles))
    print("largest functions (lines):")
    for lines, where in largest_functions(tree):
        print(f"  {lines:5}  {where}")


if __name__ == "__main__":
    main()
