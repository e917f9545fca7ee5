"""lanebench.locks: the advisory lock the cache builder and the demo hold on their folders."""

from __future__ import annotations

import pytest

from lanebench.locks import exclusive_lock

fcntl = pytest.importorskip("fcntl")


class Busy(Exception):
    pass


@pytest.mark.parametrize("chain", [True, False])
def test_a_held_lock_raises_the_given_error_and_leaves_the_file_to_its_holder(tmp_path, chain):
    path = tmp_path / ".lock"
    with open(path, "a+b") as fh:  # what another writer holds
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(Busy, match="someone else") as info, exclusive_lock(path, Busy("someone else"), chain=chain):
            pytest.fail("the body must not run while the lock is held")
    assert isinstance(info.value.__cause__, BlockingIOError) if chain else info.value.__cause__ is None
    assert info.value.__suppress_context__  # no "during handling" context either way
    assert path.exists()


def test_the_lock_is_taken_and_the_file_removed_on_exit_even_after_an_error(tmp_path):
    path = tmp_path / "sub.lock"
    with pytest.raises(ZeroDivisionError), exclusive_lock(path, Busy("x")):
        with open(path, "a+b") as fh, pytest.raises(BlockingIOError):
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        raise ZeroDivisionError("the body fails")
    assert not path.exists()
    with exclusive_lock(path, Busy("x")):  # free again
        assert path.exists()
    assert list(tmp_path.iterdir()) == []
