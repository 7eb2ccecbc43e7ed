import os
from pathlib import Path

import pytest

from core.atomic import atomic_path, write_text_atomic


def test_atomic_write_replaces_only_on_success(tmp_path):
    target = tmp_path / "f.txt"
    write_text_atomic(target, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.txt"]  # no temp file left
    write_text_atomic(target, "new")
    assert target.read_text() == "new"


def test_atomic_write_uses_normal_permissions(tmp_path):
    target = tmp_path / "f.txt"
    write_text_atomic(target, "x")
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask


def test_atomic_write_needs_existing_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_text_atomic(tmp_path / "missing" / "f.txt", "x")


def test_temporaries_left_by_a_killed_writer_are_found_and_removed(tmp_path):
    import subprocess
    import sys

    from core.atomic import remove_stale_temporaries, stale_temporaries

    (tmp_path / "keep.json").write_text("{}")
    (tmp_path / ".hidden_but_not_temporary").write_text("x")
    script = (
        "import os, sys\n"
        "from core.atomic import atomic_path\n"
        f"with atomic_path({str(tmp_path / 'state.safetensors')!r}) as tmp:\n"
        "    tmp.write_bytes(b'half')\n"
        "    os._exit(9)\n"  # killed mid-write: no cleanup runs
    )
    subprocess.run([sys.executable, "-c", script], check=False, cwd=Path(__file__).parents[1])
    left = stale_temporaries(tmp_path)
    assert len(left) == 1 and left[0].name.startswith(".state.safetensors.")
    assert remove_stale_temporaries(tmp_path) == left
    assert sorted(p.name for p in tmp_path.iterdir()) == [".hidden_but_not_temporary", "keep.json"]


def test_files_a_writer_replaces_get_the_umask_mode_too(tmp_path):
    from core.atomic import current_umask, file_mode

    old = os.umask(0o027)
    try:
        assert current_umask() == 0o027 and file_mode() == 0o640
        assert current_umask() == 0o027  # reading it leaves it as it was
        with atomic_path(tmp_path / "state.bin") as tmp:  # a writer that makes its own file,
            tmp.unlink()  # as safetensors does: a fresh 0600 file in its place
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT, 0o600)
            os.close(fd)
        with open(tmp_path / "log.txt", "w") as f:  # a file opened directly
            f.write("x")
    finally:
        os.umask(old)
    modes = {p.name: p.stat().st_mode & 0o777 for p in tmp_path.iterdir()}
    assert modes == {"state.bin": 0o640, "log.txt": 0o640}
