"""Text and JSON files: every failure an InputError naming the file."""

import os

import pytest

from vidcomp import InputError
from vidcomp.io.jsonfile import read_json, read_text


def test_a_fifo_is_refused_not_waited_on(tmp_path):
    """A FIFO named as dataset.json would block the reader forever: it is refused at once."""
    fifo = tmp_path / "dataset.json"
    os.mkfifo(fifo)
    for read in (read_text, read_json):
        with pytest.raises(InputError, match="dataset.json: not a regular file"):
            read(fifo)


def test_missing_and_malformed(tmp_path):
    with pytest.raises(InputError, match="x.json: no such file"):
        read_json(tmp_path / "x.json")
    (tmp_path / "bad.json").write_text("{\n  \"a\": 1,\n}")
    with pytest.raises(InputError, match=r"bad.json: not valid JSON \(line 3"):
        read_json(tmp_path / "bad.json")


def test_deep_nesting_and_nul_bytes_are_input_errors(tmp_path):
    deep = tmp_path / "lights.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(InputError, match="lights.json: not valid JSON here \\(nested too deep\\)"):
        read_json(deep)
    with pytest.raises(InputError, match=r"a\\x00b.json: cannot read"):
        read_text(tmp_path / "a\0b.json")
