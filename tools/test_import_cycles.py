"""Tests of tools/import_cycles.py on small synthetic crates built in a temporary directory.

    python3 -m pytest tools/test_import_cycles.py     (or: python3 tools/test_import_cycles.py)
"""

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import import_cycles as ic  # noqa: E402


def write(base: Path, files: dict) -> Path:
    for rel, text in files.items():
        p = base / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
    return base


def rel_circles(base: Path, **kw):
    circles, edges, errors, crates = ic.find_cycles(base, **kw)
    assert not errors, errors
    return [[p.relative_to(base).as_posix() for p in comp] for comp, _ in circles]


def test_finds_the_planted_circle_and_passes_the_clean_crate(tmp_path):
    ic.write_synthetic(tmp_path)
    assert rel_circles(tmp_path) == [["circular/src/a.rs", "circular/src/b.rs"]]
    assert ic.self_test() == []
    # Exit status: 1 with a circle, 0 without.
    assert ic.main([str(tmp_path)]) == 1
    assert ic.main([str(tmp_path / "clean")]) == 0


def test_three_file_circle_through_super_and_a_mod_rs(tmp_path):
    write(
        tmp_path,
        {
            "k/Cargo.toml": "[package]\nname = \"k\"\n",
            "k/src/lib.rs": "pub mod io;\n",
            "k/src/io/mod.rs": "mod parse;\nmod write;\npub use parse::read;\npub use write::write;\n"
            "pub(crate) use self::parse::Token;\n",
            "k/src/io/parse.rs": "use super::write::Sink;\npub struct Token;\npub fn read() {}\n",
            "k/src/io/write.rs": "use crate::io::util::helper;\npub struct Sink;\npub fn write() {}\n"
            "pub mod util { pub use crate::io::Token; pub fn helper() {} }\n",
        },
    )
    # write.rs's inline `util` re-exports Token from parse.rs (through io/mod.rs's re-export), so
    # write.rs -> parse.rs; parse.rs -> write.rs directly: one circle. mod.rs's re-exports of its
    # own children are its facade, not imports.
    assert rel_circles(tmp_path) == [["k/src/io/parse.rs", "k/src/io/write.rs"]]


def test_comments_strings_and_test_modules(tmp_path):
    write(
        tmp_path,
        {
            "t/Cargo.toml": "[package]\nname = \"t\"\n",
            "t/src/lib.rs": "mod a;\nmod b;\n",
            "t/src/a.rs": "/* use crate::b; /* nested */ still a comment */\n"
            "const S: &str = r#\"use crate::b;\"#;\nconst C: char = '\\'';\n"
            "fn f<'x>(s: &'x str) -> &'x str { s }\n",
            "t/src/b.rs": "use crate::a;\n#[cfg(test)]\nmod tests {\n    use crate::a;\n}\n",
            "t/src/c.rs": "use crate::a;\n",  # not declared by any `mod`: not part of the crate
        },
    )
    assert rel_circles(tmp_path) == []
    # The same crate with a real import from a.rs into b.rs, made only in a test module: a circle,
    # unless test code is ignored.
    (tmp_path / "t/src/a.rs").write_text("#[cfg(test)]\nmod tests {\n    use crate::b;\n}\n", encoding="utf-8")
    assert rel_circles(tmp_path) == [["t/src/a.rs", "t/src/b.rs"]]
    assert rel_circles(tmp_path, no_tests=True) == []


def test_inline_paths_count_only_when_asked(tmp_path):
    write(
        tmp_path,
        {
            "i/Cargo.toml": "[package]\nname = \"i\"\n",
            "i/src/lib.rs": "mod a;\nmod b;\n",
            "i/src/a.rs": "pub fn one() -> u32 { crate::b::two() - 1 }\n",
            "i/src/b.rs": "use crate::a::one;\npub fn two() -> u32 { one() + 1 }\n",
        },
    )
    assert rel_circles(tmp_path) == []
    assert rel_circles(tmp_path, want_inline=True) == [["i/src/a.rs", "i/src/b.rs"]]


def test_missing_module_file_is_an_error(tmp_path):
    write(tmp_path, {"m/Cargo.toml": "[package]\nname = \"m\"\n", "m/src/lib.rs": "mod gone;\n"})
    _, _, errors, _ = ic.find_cycles(tmp_path)
    assert len(errors) == 1 and "mod gone;" in errors[0]
    assert ic.main([str(tmp_path)]) == 2


if __name__ == "__main__":
    failed = 0
    for name, fn in sorted(globals().items()):
        if name.startswith("test_") and callable(fn):
            with tempfile.TemporaryDirectory() as tmp:
                try:
                    fn(Path(tmp))
                    print(f"ok   {name}")
                except AssertionError as e:
                    failed += 1
                    print(f"FAIL {name}: {e}")
    sys.exit(1 if failed else 0)
