"""Library errors describe values and name the library's arguments; the command line names flags."""

import ast
import re
from pathlib import Path

import pytest

import moglow
from moglow.cli import FLAGS, error_message, main
from moglow.errors import ConfigError

PACKAGE = Path(moglow.__file__).parent
FLAG = re.compile(r"(?<![\w`-])--[a-z]")  # a command-line flag, as in "--out" or "--set lr=..."


def _error_strings(tree: ast.AST):
    """The string constants of every raise statement and every `...Error(...)` call of a module, once each."""
    seen = set()
    for node in ast.walk(tree):
        name = ""
        if isinstance(node, ast.Call):
            name = getattr(node.func, "id", None) or getattr(node.func, "attr", "")
        if (isinstance(node, ast.Raise) and node.exc is not None) or name.endswith("Error"):
            for part in ast.walk(node):
                if isinstance(part, ast.Constant) and isinstance(part.value, str) and id(part) not in seen:
                    seen.add(id(part))
                    yield part


def test_no_library_error_names_a_command_line_flag():
    found = [
        f"{path.relative_to(PACKAGE)}:{part.lineno}: {part.value.strip()[:80]}"
        for path in sorted(PACKAGE.rglob("*.py"))
        if path != PACKAGE / "cli.py"
        for part in _error_strings(ast.parse(path.read_text(), str(path)))
        if FLAG.search(part.value)
    ]
    assert not found, "library errors naming flags (name the argument in backticks instead):\n" + "\n".join(found)


def test_the_scan_finds_a_flag_in_a_raise():
    tree = ast.parse('raise ConfigError(f"{x}: choose another --out")\nerror = CorpusError("use `out`")')
    assert [FLAG.search(s.value) is not None for s in _error_strings(tree)] == [True, False]


@pytest.mark.parametrize(
    "message, field, said",
    [
        ("`out=runs/a`: is a file", None, "--out runs/a: is a file"),
        (
            "continue it with `resume=True`, or choose another `out`",
            None,
            "continue it with --resume, or choose another --out",
        ),
        ("lower `lr` and tighten `grad_clip_norm`", None, "lower --set lr=... and tighten --set grad_clip_norm=..."),
        ("`lr=abc`: expected a number", None, "--set lr=abc: expected a number"),
        ("`max_mismatch_seconds=-1`: give 0 or more", None, "--max-mismatch -1: give 0 or more"),
        ("a root path needs a full-body model", "root", "a root path needs a full-body model (--root)"),
        ("`nonsense=1` and `moglow prepare`", None, "`nonsense=1` and `moglow prepare`"),
    ],
)
def test_the_command_line_says_arguments_by_their_flags(message, field, said):
    assert error_message(ConfigError(message, field=field)) == said


def test_the_command_line_names_the_flag_of_a_bad_value(tmp_path, capsys):
    assert main(["train", str(tmp_path / "corpus"), "--out", str(tmp_path / "run"), "--set", "lr=abc"]) == 2
    assert "moglow train: error: --set lr=abc: expected a number" in capsys.readouterr().err
    (tmp_path / "file").write_text("")
    assert main(["train", str(tmp_path / "corpus"), "--out", str(tmp_path / "file")]) == 2
    assert f"moglow train: error: --out {tmp_path / 'file'}: is a file" in capsys.readouterr().err
    args = ["evaluate", str(tmp_path), "--reference", str(tmp_path), "--out", str(tmp_path / "r"), "--fps", "0"]
    assert main(args) == 2
    assert (
        "moglow evaluate: error: --fps 0: give a finite number at least 1 and at most 1000" in capsys.readouterr().err
    )


def test_every_flag_the_table_names_is_an_option_of_the_command_line():
    source = (PACKAGE / "cli.py").read_text()
    assert [
        flag
        for flag in FLAGS.values()
        if f'add_argument(\n        "{flag}"' not in source and f'add_argument("{flag}"' not in source
    ] == []
