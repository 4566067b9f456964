import pytest

from gipgraph.errors import SessionError, naming, one_line
from gipgraph.io.errors import FileFormatError


def test_a_session_error_gets_the_file_name_where_the_file_was_opened():
    with pytest.raises(FileFormatError) as info:
        with naming("rec.h5"):
            raise SessionError("/people/p2/truth", "missing")
    assert str(info.value) == "rec.h5: /people/p2/truth: missing"
    assert one_line(info.value) == "rec.h5: /people/p2/truth: missing"


def test_a_session_error_is_bad_input_and_other_errors_pass_through_naming():
    assert one_line(SessionError("/uwb", "no ranges")) == "/uwb: no ranges"
    with pytest.raises(KeyError):
        with naming("rec.h5"):
            raise KeyError("x")
    assert one_line(KeyError("x")).startswith("internal error: KeyError")
