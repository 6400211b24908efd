"""The output rule: morphquad deletes or overwrites only files it can prove it wrote (the
manifest), refuses otherwise with exit 2 naming the folder and the file, writes nothing outside
``--out``, and leaves all or nothing when stopped."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from morphquad.cli.main import app
from morphquad.errors import OutputError
from morphquad.outputs import MANIFEST, OutputDir

runner = CliRunner()


def _snapshot(folder: Path) -> dict[str, str]:
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _write(folder: Path, files: dict[str, str], **kw) -> None:
    with OutputDir(folder, **kw) as staging:
        for name, text in files.items():
            (staging / name).parent.mkdir(parents=True, exist_ok=True)
            (staging / name).write_bytes(text.encode())


def test_a_rerun_keeps_the_users_files_and_replaces_its_own(tmp_path):
    out = tmp_path / "plan"
    _write(out, {"plan.json": "1", "gates.png": "old"})
    (out / "NOTES.txt").write_text("my notes")
    (out / "track.toml").write_text("name = 'mine'")
    _write(out, {"plan.json": "2"})
    assert (out / "NOTES.txt").read_text() == "my notes" and (out / "track.toml").read_text() == "name = 'mine'"
    assert (out / "plan.json").read_text() == "2"
    assert not (out / "gates.png").exists()  # morphquad's, unchanged, of the earlier run: pruned
    assert set(json.loads((out / MANIFEST).read_text())["files"]) == {"plan.json"}


def test_an_edited_file_of_ours_is_the_users_and_is_never_overwritten(tmp_path):
    out = tmp_path / "plan"
    _write(out, {"plan.json": "1", "summary.md": "ours"})
    (out / "summary.md").write_text("edited by the user")
    with pytest.raises(OutputError, match=r"summary\.md"):
        OutputDir(out, expected=("summary.md",))
    with pytest.raises(OutputError, match=r"plan.*summary\.md"):  # not expected up front: the commit refuses
        _write(out, {"summary.md": "new"})
    assert (out / "summary.md").read_text() == "edited by the user"
    _write(out, {"plan.json": "2"})  # pruning keeps it: it is not provably ours any more
    assert (out / "summary.md").read_text() == "edited by the user"
    assert not any(p.name.startswith(".morphquad-staging") for p in out.iterdir())


def test_adding_does_not_prune(tmp_path):
    out = tmp_path / "p"
    _write(out, {"plan.json": "1", "plan.npz": "x"})
    _write(out, {"flight.json": "f"}, prune=False)
    assert {"plan.json", "plan.npz", "flight.json"} <= set(os.listdir(out))


def test_a_folder_without_manifest_is_used_only_when_empty(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("x")
    with pytest.raises(OutputError, match=r"thesis\.tex"):
        OutputDir(out)
    (out / "thesis.tex").unlink()
    (out / ".morphquad-output").write_text("older version")
    with pytest.raises(OutputError, match="no manifest"):
        OutputDir(out)


def test_a_symlinked_out_stays_a_link(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    link = tmp_path / "link"
    link.symlink_to(real)
    _write(link, {"plan.json": "1"})
    assert link.is_symlink() and (real / "plan.json").read_text() == "1"
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere")
    with pytest.raises(OutputError, match="link to nothing"):
        OutputDir(dangling)


def test_a_failure_leaves_nothing_and_writes_nothing_beside_out(tmp_path):
    out = tmp_path / "new" / "deeper"
    with pytest.raises(RuntimeError), OutputDir(out) as staging:
        (staging / "plan.json").write_text("half")
        raise RuntimeError("boom")
    assert os.listdir(tmp_path) == []  # the folders it created are gone again


def test_a_legal_long_out_is_written_and_an_illegal_one_refused_up_front(tmp_path):
    out = tmp_path / ("x" * 250)  # legal: <= 255 bytes; the staging name must not exceed it
    _write(out, {"plan.json": "1"})
    assert (out / "plan.json").is_file()
    with pytest.raises(OutputError, match="longer than this file system allows"):
        OutputDir(tmp_path / ("y" * 300))


def test_a_full_disk_while_writing_is_exit_2_and_leaves_nothing(tmp_path, monkeypatch):
    import errno

    out = tmp_path / "o"

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OutputError, match="disk is full"), OutputDir(out) as staging:
        (staging / "a.txt").write_text("x")
        full()
    assert not out.exists()


names = st.text(alphabet="abcdefghijklmnopqrstuvwxyz0123456789_.-", min_size=1, max_size=40).filter(
    lambda s: s not in (".", "..") and not s.startswith(".morphquad")
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    ours=st.dictionaries(names, st.text(max_size=30), min_size=1, max_size=6),
    theirs=st.dictionaries(names, st.text(max_size=30), max_size=6),
    again=st.dictionaries(names, st.text(max_size=30), max_size=6),
)
def test_property_no_user_file_is_ever_lost(tmp_path_factory, ours, theirs, again):
    out = tmp_path_factory.mktemp("o") / "out"
    _write(out, ours)
    for name, text in theirs.items():
        (out / name).write_bytes(("user:" + text).encode())  # the user adds files or edits ours
    before = {n: (out / n).read_bytes() for n in theirs}
    clash = set(again) & set(theirs)
    if clash:
        with pytest.raises(OutputError):
            _write(out, again)
    else:
        _write(out, again)
        assert {n: (out / n).read_bytes().decode() for n in again} == again
    assert {n: (out / n).read_bytes() for n in theirs} == before
    assert not any(p.name.startswith(".morphquad-staging") for p in out.iterdir())


SLOW_WRITE = """
import sys, time
from pathlib import Path
from morphquad.cli.common import install_signal_handlers, interrupted_exit
from morphquad.outputs import OutputDir
install_signal_handlers()
try:
    with OutputDir(sys.argv[1]) as staging:
        (staging / "a.txt").write_text("x")
        print("writing", flush=True)
        time.sleep(30)
except KeyboardInterrupt as exc:
    raise SystemExit(interrupted_exit(exc))
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
@pytest.mark.parametrize("existing", [False, True])
def test_sigterm_and_sighup_while_writing_leave_all_or_nothing(tmp_path, sig, existing):
    out = tmp_path / "o"
    if existing:
        _write(out, {"a.txt": "old"})
        (out / "NOTES.txt").write_text("mine")
    before = _snapshot(out) if existing else None
    proc = subprocess.Popen(
        [sys.executable, "-c", SLOW_WRITE, str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline().strip() == "writing"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, err
    assert f"terminated by {signal.Signals(sig).name}" in err
    if existing:
        assert _snapshot(out) == before and sorted(os.listdir(out)) == sorted([MANIFEST, "a.txt", "NOTES.txt"])
    else:
        assert not out.exists()
    assert os.listdir(tmp_path) == (["o"] if existing else [])


def test_plan_onto_an_earlier_plan_folder_keeps_the_users_files(tmp_path):
    out = tmp_path / "p"
    args = ["plan", "paper-fig2-a", "--fast", "--json", "--out", str(out)]
    assert runner.invoke(app, args).exit_code == 0
    scenario = out / "my-track.toml"
    scenario.write_text('name = "mine"\n')
    (out / "NOTES.txt").write_text("notes")
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert scenario.read_text() == 'name = "mine"\n' and (out / "NOTES.txt").read_text() == "notes"
    written = set(json.loads((out / MANIFEST).read_text())["files"])
    from morphquad.cli.flags import PLAN_FILES

    assert written <= set(PLAN_FILES) and {"plan.json", "plan.npz", "trajectory.csv"} <= written
    (out / "plan.json").write_text("{}")  # edited: the user's now
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and "plan.json" in res.output and str(out) in res.output


def test_numba_never_writes_into_the_package_with_a_read_only_home(tmp_path):
    import morphquad

    package = Path(morphquad.__file__).parent
    blocker = tmp_path / "file"
    blocker.write_text("")
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(HOME=str(blocker / "home"), TMPDIR=str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    script = textwrap.dedent(
        """
        import numpy as np
        from morphquad import _numba_cache
        from morphquad.model import identification
        identification._responses(-1.0, -1.0, np.arange(3.0), np.zeros(3))
        print(_numba_cache.cache_root())
        """
    )
    before = {p for p in package.rglob("*") if p.suffix in (".nbi", ".nbc")}
    res = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    after = {p for p in package.rglob("*") if p.suffix in (".nbi", ".nbc")}
    assert after == before
    root = Path(res.stdout.strip())
    assert root.is_relative_to(tmp_path / "tmp") and any(root.rglob("*.nbi"))
    assert (os.stat(root).st_mode & 0o777) == 0o700


def test_a_foreign_or_open_temp_cache_folder_is_not_used(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    blocker = tmp_path / "file"
    blocker.write_text("")
    tmp = tmp_path / "tmp"
    (tmp / f"morphquad-numba-{os.getuid()}").mkdir(parents=True)
    os.chmod(tmp / f"morphquad-numba-{os.getuid()}", 0o777)  # open to others: could hold planted code
    env.update(HOME=str(blocker / "home"), TMPDIR=str(tmp))
    script = "from morphquad import _numba_cache; print(_numba_cache.cache_root())"
    res = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
    root = Path(res.stdout.strip())
    assert root.parent == tmp and root.name != f"morphquad-numba-{os.getuid()}"


def test_the_first_run_notice_names_the_folder_actually_used(tmp_path, monkeypatch):
    from morphquad import _numba_cache
    from morphquad.cli.common import first_run_notice

    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(blocker / "cache"))
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr("tempfile.tempdir", None)
    said = []
    first_run_notice(lambda m, f=None: said.append(m))
    assert str(_numba_cache.cache_root()) in said[0] and "cannot be written" in said[0]
    assert _numba_cache.cache_root().is_relative_to(tmp_path)


def test_a_full_disk_in_the_mcap_writer_exits_2_and_leaves_nothing(tmp_path, monkeypatch):
    import errno

    import morphquad.report.mcap_export as mcap

    def full(result, path, *a, **k):
        with open(path, "wb") as fh:
            fh.write(b"\x89MCAP0\r\n")
            raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(mcap, "write_plan_mcap", full)
    out = tmp_path / "p"
    res = runner.invoke(app, ["plan", "paper-fig2-a", "--fast", "--json", "--out", str(out)])
    assert res.exit_code == 2 and "disk is full" in res.output, res.output
    assert not out.exists() and os.listdir(tmp_path) == []
