"""InputError: one readable line, whatever the input held."""

from vidcomp.errors import MAX_WHAT, MAX_WHERE, InputError


def test_long_values_are_cut_and_control_characters_escaped():
    e = InputError("a\0b\nc.json", "'name' must be short, got " + "x" * 100_000_000)
    line = str(e)
    assert "\n" not in line and "\0" not in line and line.startswith("a\\x00b\\nc.json: ")
    assert len(line) < MAX_WHERE + MAX_WHAT + 40 and line.endswith("(100,000,026 characters)")
