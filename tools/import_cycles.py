#!/usr/bin/env python3
"""File-level import circles inside the Rust crates of a workspace (stdlib only).

    python3 tools/import_cycles.py [ROOT] [--no-tests] [--inline] [--self-test] [-v]

For every crate under ROOT (a directory with a Cargo.toml and a src/), the module tree is built
from its roots (src/lib.rs, src/main.rs, src/bin/*.rs) by following `mod name;` declarations
(`#[path = "…"]` honoured) and inline `mod name { … }` blocks. An edge A → B means that file A
has a `use` declaration whose path (`crate::…`, `super::…`, `self::…`, or a path starting with a
child module's name) names a module or an item of file B. Paths are followed through the single-name
`pub use` re-exports of the modules they cross, so `use crate::SceneIndex` counts as an import of
the file that defines `SceneIndex`, not of lib.rs. Two kinds of lines are not imports:

- `mod` declarations (a parent declaring a child owns it; it does not import it);
- `pub use` re-exports of a module's own descendants (the facade of lib.rs or a mod.rs).

With `--inline`, `crate::…`/`super::…`/`self::…` paths written inline in code count as well. With
`--no-tests`, declarations inside `#[cfg(test)]` items are ignored. Comments and string literals
are stripped first, so doc examples and intra-doc links are not imports.

A circle is a strongly connected component of more than one file; each is printed with the `use`
lines that close it. Exit status: 0 when there is none, 1 when there is at least one, 2 on a usage
or read error. `--self-test` first builds two small synthetic crates in a temporary directory and
checks that the circle planted in one is found and the other is clean.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

SKIP_DIRS = {"target", ".git", ".venv", "node_modules", "__pycache__"}
TOKEN_RE = re.compile(r'[A-Za-z_][A-Za-z0-9_]*|::|"S\d+"|\S')
ITEM_KEYWORDS = {"fn", "impl", "struct", "enum", "const", "static", "trait", "type", "macro_rules", "union"}


# ---------------------------------------------------------------------------------------------
# Lexing: comments and literals out, line numbers kept.


def strip_source(text: str) -> tuple[str, list[str]]:
    """Returns the code with comments removed and every string literal replaced by `"S<n>"`
    (newlines kept, so line numbers stay valid) and the list of the literals' contents."""
    out: list[str] = []
    strings: list[str] = []
    i, n = 0, len(text)

    def keep_newlines(chunk: str) -> None:
        out.append("\n" * chunk.count("\n"))

    while i < n:
        c = text[i]
        if c == "/" and text.startswith("//", i):
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif c == "/" and text.startswith("/*", i):
            depth, j = 1, i + 2
            while j < n and depth:
                if text.startswith("/*", j):
                    depth, j = depth + 1, j + 2
                elif text.startswith("*/", j):
                    depth, j = depth - 1, j + 2
                else:
                    j += 1
            keep_newlines(text[i:j])
            i = j
        elif c in "rb" and (m := re.match(r'(?:br|r|b)?(#*)"', text[i:i + 260])) and (
            i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")
        ):
            prefix = m.group(0)
            raw = "r" in prefix[:2]
            start = i + len(prefix)
            if raw:
                end_marker = '"' + m.group(1)
                j = text.find(end_marker, start)
                j = n if j < 0 else j
                body, i = text[start:j], j + len(end_marker)
            else:
                body, i = _scan_quoted(text, start)
            strings.append(body)
            out.append(f'"S{len(strings) - 1}"')
            keep_newlines(body)
        elif c == '"':
            body, i = _scan_quoted(text, i + 1)
            strings.append(body)
            out.append(f'"S{len(strings) - 1}"')
            keep_newlines(body)
        elif c == "'":
            # A char literal ('x', '\n', '\u{1F600}') or a lifetime/label ('a, 'static).
            if i + 1 < n and text[i + 1] == "\\":
                j = text.find("'", i + 2)
                i = n if j < 0 else j + 1
                out.append("' '")
            elif i + 2 < n and text[i + 2] == "'":
                i += 3
                out.append("' '")
            else:
                out.append(c)
                i += 1
        else:
            out.append(c)
            i += 1
    return "".join(out), strings


def _scan_quoted(text: str, j: int) -> tuple[str, int]:
    """The body of a `"…"` literal whose contents start at `j`, and the index after its end."""
    start, n = j, len(text)
    while j < n and text[j] != '"':
        j += 2 if text[j] == "\\" else 1
    return text[start:j], min(j + 1, n)


def tokens_of(code: str) -> list[tuple[str, int]]:
    """(token, line) pairs of stripped code."""
    toks: list[tuple[str, int]] = []
    line = 1
    pos = 0
    for m in TOKEN_RE.finditer(code):
        line += code.count("\n", pos, m.start())
        pos = m.start()
        toks.append((m.group(0), line))
    return toks


# ---------------------------------------------------------------------------------------------
# Parsing: modules, `use` declarations, inline paths.


@dataclass
class UseDecl:
    """One leaf path of a `use` declaration (or of an inline path with --inline)."""

    module: tuple[str, ...]  # the module it is written in
    path: list[str]  # segments; "*" for a glob
    alias: str | None
    is_pub: bool
    is_test: bool
    line: int
    text: str  # the declaration as written (for the report)
    inline: bool = False


@dataclass
class Module:
    path: tuple[str, ...]
    file: Path
    children: dict[str, tuple[str, ...]] = field(default_factory=dict)
    child_dir: Path | None = None  # where `mod x;` inside it looks for files
    reexports: dict[str, UseDecl] = field(default_factory=dict)


def parse_use_tree(toks: list[str], k: int, prefix: list[str], out: list[tuple[list[str], str | None]]) -> int:
    """Parses one use tree starting at toks[k]; appends (path, alias) leaves; returns the next index."""
    path = list(prefix)
    if k < len(toks) and toks[k] == "::":  # `use ::std::…` (extern, absolute)
        path.append("::")
        k += 1
    while k < len(toks):
        t = toks[k]
        if t == "{":
            k += 1
            while k < len(toks) and toks[k] != "}":
                k = parse_use_tree(toks, k, path, out)
                if k < len(toks) and toks[k] == ",":
                    k += 1
            return k + 1
        if t == "*":
            out.append((path + ["*"], None))
            return k + 1
        if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", t):
            if t == "self" and path and path != ["::"]:
                pass  # `a::{self}` is `a` itself
            else:
                path.append(t)
            k += 1
            if k < len(toks) and toks[k] == "::":
                k += 1
                continue
            alias = None
            if k + 1 < len(toks) and toks[k] == "as":
                alias = toks[k + 1]
                k += 2
            out.append((path, alias))
            return k
        return k + 1  # unexpected token: skip it
    return k


@dataclass
class ParsedFile:
    mods: list[tuple[tuple[str, ...], str, str | None, int]]  # (parent module, name, #[path], line)
    inline_mods: list[tuple[tuple[str, ...], str]]  # (parent module, name)
    uses: list[UseDecl]


def parse_file(file: Path, module: tuple[str, ...], source: str, want_inline: bool) -> ParsedFile:
    """The `mod` declarations, inline modules and `use` leaves of one file whose top level is `module`."""
    code, strings = strip_source(source)
    raw_lines = source.splitlines()
    toks = tokens_of(code)
    words = [t for t, _ in toks]
    result = ParsedFile([], [], [])
    stack: list[tuple[tuple[str, ...], int, bool]] = [(module, 0, False)]  # (module, depth, is_test)
    depth = 0
    pending_path: str | None = None
    pending_test = False
    k = 0
    while k < len(toks):
        t, line = toks[k]
        cur, _, cur_test = stack[-1]
        if t == "#" and k + 1 < len(toks) and words[k + 1] in ("[", "!"):
            # An attribute: find its closing bracket.
            j = k + 1 if words[k + 1] == "[" else k + 2
            level, e = 0, j
            while e < len(toks):
                if words[e] == "[":
                    level += 1
                elif words[e] == "]":
                    level -= 1
                    if level == 0:
                        break
                e += 1
            attr = words[j + 1:e]
            if attr[:1] == ["path"] and len(attr) >= 3 and attr[1] == "=":
                m = re.fullmatch(r'"S(\d+)"', attr[2])
                if m:
                    pending_path = strings[int(m.group(1))]
            if attr[:1] == ["cfg"] and "test" in attr and "not" not in attr:
                pending_test = True
            k = e + 1
            continue
        if t == "{":
            depth += 1
        elif t == "}":
            depth -= 1
            if len(stack) > 1 and depth < stack[-1][1]:
                stack.pop()
        elif t == "mod" and k + 2 < len(toks) and re.fullmatch(r"[A-Za-z_]\w*", words[k + 1]):
            name = words[k + 1]
            if words[k + 2] == ";":
                result.mods.append((cur, name, pending_path, line))
                k += 3
            elif words[k + 2] == "{":
                result.inline_mods.append((cur, name))
                depth += 1
                stack.append((cur + (name,), depth, cur_test or pending_test))
                k += 3
            else:
                k += 1
            pending_path, pending_test = None, False
            continue
        elif t == "use" and (k == 0 or words[k - 1] != "::"):
            is_pub = _visibility_before(words, k)
            end = k + 1
            while end < len(toks) and words[end] != ";":
                end += 1
            leaves: list[tuple[list[str], str | None]] = []
            parse_use_tree(words[k + 1:end], 0, [], leaves)
            text = raw_lines[line - 1].strip() if line - 1 < len(raw_lines) else "use …"
            for path, alias in leaves:
                result.uses.append(UseDecl(cur, path, alias, is_pub, cur_test or pending_test, line, text))
            pending_path, pending_test = None, False
            k = end + 1
            continue
        elif t in ITEM_KEYWORDS:
            pending_path, pending_test = None, False
        elif (
            want_inline
            and t in ("crate", "super", "self")
            and k + 1 < len(toks)
            and words[k + 1] == "::"
            and (k == 0 or words[k - 1] not in ("::", "in"))
        ):
            path = [t]
            j = k + 1
            while j + 1 < len(toks) and words[j] == "::" and re.fullmatch(r"[A-Za-z_]\w*", words[j + 1]):
                path.append(words[j + 1])
                j += 2
            text = raw_lines[line - 1].strip() if line - 1 < len(raw_lines) else "…"
            result.uses.append(UseDecl(cur, path, None, False, cur_test, line, text, inline=True))
            k = j
            continue
        k += 1
    return result


def _visibility_before(words: list[str], k: int) -> bool:
    """Whether the `use` at words[k] is preceded by `pub` or `pub(…)`."""
    j = k - 1
    if j >= 0 and words[j] == ")":
        while j >= 0 and words[j] != "(":
            j -= 1
        j -= 1
    return j >= 0 and words[j] == "pub"


# ---------------------------------------------------------------------------------------------
# The module tree of one crate root and the file graph.


class CrateTree:
    """The modules reachable from one crate root file."""

    def __init__(self, root_file: Path, want_inline: bool, errors: list[str]):
        self.modules: dict[tuple[str, ...], Module] = {}
        self.uses: list[tuple[Path, UseDecl]] = []
        self.errors = errors
        self._load(root_file, (), root_file.parent, want_inline)

    def _load(self, file: Path, path: tuple[str, ...], child_dir: Path, want_inline: bool) -> None:
        try:
            source = file.read_text(encoding="utf-8")
        except OSError as e:
            self.errors.append(f"{file}: cannot read: {e}")
            return
        self.modules[path] = Module(path, file, child_dir=child_dir)
        parsed = parse_file(file, path, source, want_inline)
        for parent, name in parsed.inline_mods:
            parent_mod = self.modules[parent]
            sub = parent + (name,)
            parent_mod.children[name] = sub
            self.modules[sub] = Module(sub, file, child_dir=(parent_mod.child_dir or file.parent) / name)
        for decl in parsed.uses:
            self.uses.append((file, decl))
            if decl.is_pub and decl.path and decl.path[-1] not in ("*",):
                name = decl.alias or decl.path[-1]
                self.modules[decl.module].reexports[name] = decl
        for parent, name, attr_path, line in parsed.mods:
            parent_mod = self.modules[parent]
            base = parent_mod.child_dir or file.parent
            if attr_path is not None:
                candidates = [file.parent / attr_path]
            else:
                candidates = [base / f"{name}.rs", base / name / "mod.rs"]
            found = next((c for c in candidates if c.is_file()), None)
            if found is None:
                self.errors.append(f"{file}:{line}: `mod {name};` has no file ({', '.join(map(str, candidates))})")
                continue
            sub = parent + (name,)
            parent_mod.children[name] = sub
            sub_dir = found.parent if found.name == "mod.rs" else found.parent / found.stem
            self._load(found, sub, sub_dir, want_inline)

    def resolve(self, decl: UseDecl, seen: frozenset = frozenset()) -> tuple[str, ...] | None:
        """The module whose file defines what `decl` names, or None (extern crate, std, unknown)."""
        segs = list(decl.path)
        if not segs or segs[0] == "::":
            return None
        cur = decl.module
        if segs[0] == "crate":
            cur, segs = (), segs[1:]
        elif segs[0] in ("super", "self"):
            while segs and segs[0] in ("super", "self"):
                if segs[0] == "super":
                    if not cur:
                        return None
                    cur = cur[:-1]
                segs = segs[1:]
        elif segs[0] not in self.modules.get(cur, Module((), Path())).children:
            return None  # an extern crate, std, or a name in scope
        for seg in segs:
            mod = self.modules.get(cur)
            if mod is None or seg == "*":
                break
            if seg in mod.children:
                cur = mod.children[seg]
                continue
            re_decl = mod.reexports.get(seg)
            key = (cur, seg)
            if re_decl is not None and key not in seen:
                target = self.resolve(re_decl, seen | {key})
                return target if target is not None else cur
            break
        return cur

    def file_of(self, module: tuple[str, ...]) -> Path:
        return self.modules[module].file

    def is_descendant(self, module: tuple[str, ...], of: tuple[str, ...]) -> bool:
        return len(module) > len(of) and module[: len(of)] == of


@dataclass
class Edge:
    src: Path
    dst: Path
    line: int
    text: str


def crate_roots(crate_dir: Path) -> list[Path]:
    src = crate_dir / "src"
    roots = [src / "lib.rs", src / "main.rs"]
    bin_dir = src / "bin"
    if bin_dir.is_dir():
        for p in sorted(bin_dir.iterdir()):
            roots.append(p / "main.rs" if p.is_dir() else p)
    return [r for r in roots if r.is_file() and r.suffix == ".rs"]


def find_crates(root: Path) -> list[Path]:
    crates = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if d not in SKIP_DIRS and not d.startswith("."))
        if "Cargo.toml" in filenames and (Path(dirpath) / "src").is_dir():
            crates.append(Path(dirpath))
    return crates


def crate_edges(crate_dir: Path, no_tests: bool, want_inline: bool, errors: list[str]) -> list[Edge]:
    edges: list[Edge] = []
    seen: set[tuple[Path, Path, int]] = set()  # one edge per (file, target, line)
    for root in crate_roots(crate_dir):
        tree = CrateTree(root, want_inline, errors)
        for file, decl in tree.uses:
            if no_tests and decl.is_test:
                continue
            target = tree.resolve(decl)
            if target is None:
                continue
            if decl.is_pub and not decl.inline and tree.is_descendant(target, decl.module):
                continue  # a re-export of its own descendant: the module's facade, not a dependency
            dst = tree.file_of(target)
            if dst != file and (file, dst, decl.line) not in seen:
                seen.add((file, dst, decl.line))
                edges.append(Edge(file, dst, decl.line, decl.text))
    return edges


def strongly_connected(nodes: set[Path], adj: dict[Path, set[Path]]) -> list[list[Path]]:
    """Tarjan's algorithm (iterative); components of more than one node, sorted."""
    index: dict[Path, int] = {}
    low: dict[Path, int] = {}
    on_stack: set[Path] = set()
    stack: list[Path] = []
    comps: list[list[Path]] = []
    counter = 0
    for start in sorted(nodes):
        if start in index:
            continue
        work = [(start, iter(sorted(adj.get(start, ()))))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(adj.get(w, ())))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    comps.append(sorted(comp))
    return sorted(comps)


def find_cycles(root: Path, no_tests: bool = False, want_inline: bool = False):
    """(circles, edges, errors, crates): each circle is (files, the edges among them)."""
    errors: list[str] = []
    crates = find_crates(root)
    all_edges: list[Edge] = []
    for c in crates:
        all_edges.extend(crate_edges(c, no_tests, want_inline, errors))
    adj: dict[Path, set[Path]] = {}
    nodes: set[Path] = set()
    for e in all_edges:
        adj.setdefault(e.src, set()).add(e.dst)
        nodes.update((e.src, e.dst))
    circles = []
    for comp in strongly_connected(nodes, adj):
        members = set(comp)
        inner = [e for e in all_edges if e.src in members and e.dst in members]
        circles.append((comp, inner))
    return circles, all_edges, errors, crates


# ---------------------------------------------------------------------------------------------
# Self-test: a synthetic crate with a planted circle, and a clean one.

SYNTHETIC = {
    "circular/Cargo.toml": '[package]\nname = "circular"\nversion = "0.1.0"\n',
    "circular/src/lib.rs": "//! use crate::b; (a comment, not an import)\nmod a;\nmod b;\npub mod c;\n"
    "pub use a::Alpha;\npub use b::Beta;\npub const K: u32 = 1;\n",
    "circular/src/a.rs": "use crate::b::beta_helper;\nuse crate::K;\npub struct Alpha;\n"
    'pub fn alpha_helper() -> &\'static str { "use crate::c;" }\n',
    "circular/src/b.rs": "use crate::Alpha; // through lib.rs's re-export: a.rs\n"
    "pub struct Beta;\npub fn beta_helper() {}\n"
    "#[cfg(test)]\nmod tests {\n    use super::*;\n    use crate::c::Gamma;\n}\n",
    "circular/src/c/mod.rs": "mod d;\npub use d::Gamma;\n",
    "circular/src/c/d.rs": "use super::super::K;\npub struct Gamma;\n",
    "clean/Cargo.toml": '[package]\nname = "clean"\nversion = "0.1.0"\n',
    "clean/src/lib.rs": "mod a;\nmod b;\npub use a::Alpha;\npub use b::{Beta, beta_helper};\n",
    "clean/src/a.rs": "use crate::b::{self, Beta};\npub struct Alpha(pub Beta);\n",
    "clean/src/b.rs": "pub struct Beta;\npub fn beta_helper() {}\n#[cfg(test)]\nmod tests {\n    use super::*;\n}\n",
}


def write_synthetic(base: Path) -> None:
    for rel, text in SYNTHETIC.items():
        p = base / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")


def self_test() -> list[str]:
    """Problems found when checking the tool on the synthetic crates (empty when it works)."""
    problems = []
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        write_synthetic(base)
        circles, edges, errors, crates = find_cycles(base)
        got = [[p.relative_to(base).as_posix() for p in comp] for comp, _ in circles]
        if got != [["circular/src/a.rs", "circular/src/b.rs"]]:
            problems.append(f"expected one circle a.rs <-> b.rs in the synthetic crate, got {got}")
        if errors:
            problems.append(f"unexpected errors: {errors}")
        if len(crates) != 2:
            problems.append(f"expected 2 crates, found {len(crates)}")
        rel_edges = {(e.src.relative_to(base).as_posix(), e.dst.relative_to(base).as_posix()) for e in edges}
        for want in [("circular/src/c/d.rs", "circular/src/lib.rs"), ("circular/src/b.rs", "circular/src/c/d.rs")]:
            if want not in rel_edges:
                problems.append(f"missing edge {want[0]} -> {want[1]}")
    return problems


# ---------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", nargs="?", default=".", help="workspace directory (default: .)")
    ap.add_argument("--no-tests", action="store_true", help="ignore declarations inside #[cfg(test)] items")
    ap.add_argument("--inline", action="store_true", help="count inline crate::/super::/self:: paths too")
    ap.add_argument("--self-test", action="store_true", help="check the tool on synthetic crates first")
    ap.add_argument("-v", "--verbose", action="store_true", help="print every edge")
    args = ap.parse_args(argv)

    if args.self_test:
        problems = self_test()
        if problems:
            for p in problems:
                print(f"import_cycles self-test FAILED: {p}", file=sys.stderr)
            return 2
        print("import_cycles self-test: the planted circle is found, the clean crate has none")

    root = Path(args.root).resolve()
    if not root.is_dir():
        print(f"import_cycles: {root} is not a directory", file=sys.stderr)
        return 2
    circles, edges, errors, crates = find_cycles(root, args.no_tests, args.inline)
    for e in errors:
        print(f"import_cycles: {e}", file=sys.stderr)

    def rel(p: Path) -> str:
        try:
            return p.relative_to(root).as_posix()
        except ValueError:
            return str(p)

    if args.verbose:
        for e in sorted(edges, key=lambda e: (str(e.src), e.line)):
            print(f"{rel(e.src)}:{e.line} -> {rel(e.dst)}    {e.text}")
    for comp, inner in circles:
        print(f"import circle ({len(comp)} files): " + " <-> ".join(rel(p) for p in comp))
        for e in sorted(inner, key=lambda e: (str(e.src), e.line)):
            print(f"  {rel(e.src)}:{e.line} -> {rel(e.dst)}    {e.text}")
    files = len({e.src for e in edges} | {e.dst for e in edges})
    print(f"import_cycles: {len(crates)} crates, {len(edges)} imports between {files} files, {len(circles)} circles")
    if errors:
        return 2
    return 1 if circles else 0


if __name__ == "__main__":
    sys.exit(main())
