#!/usr/bin/env python3
"""Counts the public items of gcpose's library modules that have neither an example (a doc
comment with a code block, which `cargo test --doc` runs) nor an intra-doc link to a module's
example that uses them (issue 13: "every public item has an example or a link to one").

An item counts as linked when its doc comment holds a link with the fragment `#example` or
`#examples` whose target is a module (``[example](crate::gc::view#example)``,
``[..](self#example)``) with an `# Example` section holding a code block, or an item of the same
file with a code block in its docs (``[example](triangulate_robust#examples)``), and that code
names the item (its name as a word; a method's as `.name(` or `Type::name(`). So a link to an
example that does not use the item does not count. A `pub mod` counts as covered when its page
shows an example: its module docs, or the docs of one of its items, hold a code block.

Items: `pub` modules, functions, structs, enums, traits, type aliases, consts and statics, and
the `pub fn`s of their impl blocks (methods), outside `#[cfg(test)]` modules; `pub(crate)`,
re-exports (`pub use`) and the methods of a type that is not `pub` are not items. Fields and
enum variants are documented with their type. Items behind a cargo feature (`learned`,
`argmin`) count as the others do; their examples run under that feature.

    python3 scripts/doc_examples.py            # the count per file and in all, then each item
    python3 scripts/doc_examples.py --max 0    # exit 1 when more than 0 items lack both
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Every public module of src/lib.rs (`cli` and main.rs are the binary's, not the library's): a
# folder's files, or the file of a module that is one file.
MODULES = [
    "calibrate", "camera", "check", "datasets", "error", "eval", "figure", "gc", "geometry", "global",
    "io", "layout", "learned", "motion", "numdiff", "rigs", "robust", "solve", "synth", "triangulation",
]

ITEM = re.compile(
    r"^(?P<indent>\s*)pub\s+(?:(?:const|async|unsafe|extern\s+\"C\")\s+)*"
    r"(?P<kind>fn|struct|enum|trait|type|const|static|mod)\s+(?P<name>[A-Za-z_][A-Za-z0-9_]*)"
)
LINK = re.compile(r"\]\(\s*([A-Za-z_][A-Za-z0-9_:]*)#examples?\s*\)")


def code_blocks(doc: list[str]) -> list[str]:
    """The text of each fenced code block of a doc comment (rustdoc runs ``` and ```rust)."""
    blocks, cur = [], None
    for line in doc:
        s = line.strip()
        if s.startswith("```"):
            if cur is None:
                lang = s[3:].strip()
                cur = [] if lang in ("", "rust", "no_run", "should_panic") or lang.startswith("rust") else None
                if cur is None:
                    cur = "skip"
            else:
                if cur != "skip":
                    blocks.append("\n".join(cur))
                cur = None
            continue
        if isinstance(cur, list):
            cur.append(line)
    return blocks


def module_example(doc: list[str]) -> str | None:
    """The code of a module doc's `# Example` (or `# Examples`) section, if it has one."""
    text, inside = [], False
    for line in doc:
        s = line.strip()
        if re.match(r"^#{1,3}\s+Examples?\s*$", s):
            inside = True
            continue
        # The next heading ends the section (a `# ` line inside a code block is a hidden line).
        if inside and re.match(r"^#{1,3}\s+[A-Z]", s) and sum(l.strip().startswith("```") for l in text) % 2 == 0:
            break
        if inside:
            text.append(line)
    blocks = code_blocks(text) if inside else []
    return "\n".join(blocks) if blocks else None


def parse(path: Path):
    """(module doc lines, [(line, kind, name, owner, doc lines)]) of one source file; `owner` is
    the type of an inherent impl's method, `None` for other items."""
    lines = path.read_text().splitlines()
    module_doc = [l.strip()[3:] for l in lines if l.strip().startswith("//!")]
    # Types that are not public (`pub(crate) struct`, `struct`): their `pub fn`s are not API.
    hidden = set(
        re.findall(
            r"^\s*(?:pub\([a-z]+\)\s+)?(?:struct|enum)\s+([A-Za-z_][A-Za-z0-9_]*)",
            "\n".join(lines),
            re.M,
        )
    )
    items, doc, attrs_test, depth, skip_until = [], [], False, 0, None
    impl_stack = []  # depths at which an inherent/trait impl block opened
    for no, line in enumerate(lines, 1):
        s = line.strip()
        if skip_until is not None:
            depth += line.count("{") - line.count("}")
            if depth <= skip_until:
                skip_until = None
            continue
        if s.startswith("///"):
            doc.append(s[3:])
            continue
        if s.startswith("#[cfg(test)]"):
            attrs_test = True
            continue
        if s.startswith("#["):
            continue
        if attrs_test and re.match(r"^(pub(\(crate\))?\s+)?mod\s+\w+\s*\{", s):
            skip_until = depth
            depth += line.count("{") - line.count("}")
            attrs_test, doc = False, []
            continue
        attrs_test = False
        m = ITEM.match(line)
        if m and not s.startswith("pub(") and not (m["kind"] == "mod" and s.endswith(";") is False and "{" not in s):
            in_impl = bool(impl_stack) and impl_stack[-1][0] < depth
            trait_impl = in_impl and impl_stack[-1][1]
            owner = impl_stack[-1][2] if in_impl and m["kind"] == "fn" else None
            if not trait_impl and not (in_impl and impl_stack[-1][2] in hidden):
                items.append((no, m["kind"], m["name"], owner, list(doc)))
        if re.match(r"^(unsafe\s+)?impl\b", s):
            head = s.split("{")[0]
            ty = re.match(r"^(?:unsafe\s+)?impl(?:<[^>]*>)?\s+([A-Za-z_][A-Za-z0-9_]*)", head)
            impl_stack.append((depth, bool(re.search(r"\bfor\b", head)), ty[1] if ty else ""))
        depth += line.count("{") - line.count("}")
        while impl_stack and depth <= impl_stack[-1][0]:
            impl_stack.pop()
        doc = []
    return module_doc, items


def public_file(path: Path) -> bool:
    """A file is public when it is a `mod.rs` or its folder's `mod.rs` (`lib.rs` for a file of
    src/) declares `pub mod NAME;` (so `pub(crate) mod testing;` and private modules are left
    out)."""
    if path.name == "mod.rs":
        return True
    parent = ROOT / "src" / "lib.rs" if path.parent == ROOT / "src" else path.parent / "mod.rs"
    text = parent.read_text() if parent.exists() else ""
    return re.search(rf"^pub\s+mod\s+{re.escape(path.stem)}\s*;", text, re.M) is not None


def module_path(path: Path) -> str:
    rel = path.relative_to(ROOT / "src").with_suffix("")
    parts = list(rel.parts)
    if parts[-1] in ("mod", "lib"):
        parts = parts[:-1]
    return "::".join(["crate", *parts])


def resolve(target: str, here: str) -> str:
    parts = target.split("::")
    base = here.split("::")
    if parts[0] == "self":
        return "::".join(base + parts[1:])
    if parts[0] == "super":
        out = base
        while parts and parts[0] == "super":
            out, parts = out[:-1], parts[1:]
        return "::".join(out + parts)
    if parts[0] == "gcpose":
        parts[0] = "crate"
    return "::".join(parts)


def uses(code: str, name: str, owner: str | None) -> bool:
    """Whether `code` names the item: a method as `.name(` or `Owner::name(`, others as a word."""
    if owner is not None:
        call = rf"\s*(::<[^>]*>)?\("
        return re.search(rf"\.{re.escape(name)}{call}|\b{re.escape(owner)}::{re.escape(name)}{call}", code) is not None
    return re.search(rf"\b{re.escape(name)}\b", code) is not None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--max", type=int, default=None, help="exit 1 when more items than this lack both")
    ap.add_argument("--quiet", action="store_true", help="no per-item list")
    args = ap.parse_args()

    src = ROOT / "src"
    files = sorted(
        p
        for m in MODULES
        for p in ((src / m).rglob("*.rs") if (src / m).is_dir() else [src / f"{m}.rs"])
        if public_file(p)
    )
    parsed = {p: parse(p) for p in files}
    examples = {module_path(p): module_example(doc) for p, (doc, _) in parsed.items()}
    # Items' own examples, by `module::name`, and whether a module's page shows any example.
    for p, (doc, items) in parsed.items():
        here = module_path(p)
        for _, _, name, _, idoc in items:
            code = "\n".join(code_blocks(idoc))
            if code:
                examples.setdefault(here + "::" + name, code)
    shows = {
        module_path(p): bool(code_blocks(doc)) or any(code_blocks(i[4]) for i in items)
        for p, (doc, items) in parsed.items()
    }
    # The prelude: `pub mod prelude { ... }` in src/lib.rs, one item.
    lib = (ROOT / "src" / "lib.rs").read_text().splitlines()
    pre_doc, pre_line = [], None
    for no, line in enumerate(lib, 1):
        if line.startswith("pub mod prelude"):
            pre_line = no
            j = no - 2
            while j >= 0 and lib[j].strip().startswith(("///", "#[")):
                if lib[j].strip().startswith("///"):
                    pre_doc.insert(0, lib[j].strip()[3:])
                j -= 1
    missing, total, per_file = [], 0, []
    for p, (_, items) in parsed.items():
        here = module_path(p)
        bad = 0
        for no, kind, name, owner, doc in items:
            total += 1
            ok = bool(code_blocks(doc))
            if not ok:
                for target in LINK.findall("\n".join(doc)):
                    full = resolve(target, here)
                    code = examples.get(full)
                    if code is None and "::" not in target:
                        code = examples.get(here + "::" + target)
                    if code is not None and uses(code, name, owner):
                        ok = True
                        break
            if kind == "mod" and not ok:
                # A module item is documented in its own file (`//!`): its example is there.
                ok = shows.get(here + "::" + name, False)
            if not ok:
                bad += 1
                missing.append(f"{p.relative_to(ROOT)}:{no}: {kind} {name}")
        per_file.append((str(p.relative_to(ROOT)), len(items), bad))
    if pre_line is not None:
        total += 1
        if not code_blocks(pre_doc):
            missing.append(f"src/lib.rs:{pre_line}: mod prelude")
            per_file.append(("src/lib.rs (prelude)", 1, 1))
        else:
            per_file.append(("src/lib.rs (prelude)", 1, 0))
    for f, n, bad in per_file:
        print(f"{bad:4d} of {n:4d} without an example or a link to one  {f}")
    print(f"{len(missing)} of {total} public items without an example or a link to one")
    if not args.quiet:
        for m in missing:
            print("  " + m)
    return 1 if args.max is not None and len(missing) > args.max else 0


if __name__ == "__main__":
    sys.exit(main())
