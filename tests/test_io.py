"""pipeline.io.write_outputs: several files into a folder, all or none renamed into place."""

import errno

import pytest

from musclepipe.pipeline.io import WriteFailed, write_outputs


def _text(s):
    return lambda p: p.write_text(s)


def test_every_file_lands_in_a_folder_it_makes_and_no_temporary_file_stays(tmp_path):
    out = tmp_path / "new" / "deeper"
    paths = write_outputs(out, {"a.csv": _text("1\n"), "b.txt": _text("two\n"), "sub/c.json": _text("{}\n")})
    assert paths == [out / "a.csv", out / "b.txt", out / "sub" / "c.json"]
    assert [p.read_text() for p in paths] == ["1\n", "two\n", "{}\n"]
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == ["a.csv", "b.txt", "sub", "sub/c.json"]


def _full_disk(p):
    p.write_text("partial")
    raise OSError(errno.ENOSPC, "No space left on device")


def test_an_existing_output_survives_a_writer_that_raises(tmp_path):
    write_outputs(tmp_path, {"a.csv": _text("old a\n"), "b.txt": _text("old b\n")})
    with pytest.raises(WriteFailed) as e:
        write_outputs(tmp_path, {"a.csv": _text("new a\n"), "b.txt": _full_disk})
    assert str(e.value) == f"cannot write {str(tmp_path / 'b.txt')!r} (write): No space left on device"
    # neither the failing file nor the one written before it is replaced: the folder stays one run's
    assert (tmp_path / "a.csv").read_text() == "old a\n"
    assert (tmp_path / "b.txt").read_text() == "old b\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "b.txt"]


def test_a_writers_own_bug_passes_unchanged_and_leaves_the_outputs(tmp_path):
    write_outputs(tmp_path, {"a.csv": _text("old\n")})

    def bug(p):
        raise TypeError("a bug, not a disk")

    with pytest.raises(TypeError, match="a bug"):
        write_outputs(tmp_path, {"a.csv": bug})
    assert [(p.name, p.read_text()) for p in tmp_path.iterdir()] == [("a.csv", "old\n")]
