"""The README is true: its Python example prints what its comments say, and every command and
flag of its synopsis exists."""

import io
import re
from contextlib import redirect_stdout
from pathlib import Path

from typer.testing import CliRunner

from morphquad.cli.main import app

README = (Path(__file__).parent.parent / "README.md").read_text()


def test_readme_python_example_prints_what_it_says():
    blocks = re.findall(r"```python\n(.*?)```", README, re.S)
    assert blocks
    for block in blocks:
        expected = [m.group(1).strip() for m in re.finditer(r"^print\(.*#\s*->\s*(.*)$", block, re.M)]
        assert expected, "the example documents its output with '# -> ...'"
        buf = io.StringIO()
        with redirect_stdout(buf):
            exec(compile(block, "README.md", "exec"), {})
        printed = [line.strip() for line in buf.getvalue().splitlines()]
        assert printed == expected


def test_readme_synopsis_matches_the_cli():
    synopsis = re.search(r"## Command line.*?```\n(.*?)```", README, re.S).group(1)
    commands: dict[str, set[str]] = {}
    current = None
    for line in synopsis.splitlines():
        line = line.split("#")[0]
        m = re.match(r"morphquad ([a-z-]+)(?: ([a-z-]+))?", line.strip())
        if m:
            current = m.group(1) + (f" {m.group(2)}" if m.group(1) == "vehicle" else "")
            commands.setdefault(current, set())
        if current:
            commands[current] |= set(re.findall(r"(--[a-z][a-z-]*)", line)) | set(re.findall(r"\[(-o)\b", line))
    runner = CliRunner()
    top = runner.invoke(app, ["--help"]).output
    for cmd, flags in commands.items():
        assert cmd.split()[0] in top, cmd
        help_text = runner.invoke(app, [*cmd.split(), "--help"], terminal_width=200).output
        for flag in flags:
            base = flag.split("/")[0]
            assert base in help_text, f"README: 'morphquad {cmd}' has {flag}, its --help does not"


def test_readme_is_user_documentation():
    """≤ 20 KB and no measurement journal: figures live in benchmarks/RESULTS.md, history in CHANGELOG.md."""
    assert len(README.encode()) <= 20_000
    journal = re.compile(
        r"last stop|this stop|this release's|the run before|slower machine|faster machine|earlier today|"
        r"this machine|these machines|previous run",
        re.I,
    )
    assert journal.findall(README) == []
