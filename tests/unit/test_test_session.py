"""The test session runs as on a new machine: HOME and the XDG folders point to an empty folder of the session's
own (tests/conftest.py), never the user's home folder, whose leftovers (a Wine prefix, the compiled loop's cache,
pip's cache) once made the suite pass on the development machine and fail on every new one."""
from __future__ import annotations

import os
import pwd
from pathlib import Path

from conftest import SESSION_HOME_MARK
from usmforce import paths


def test_the_session_home_is_its_own_not_the_users():
    home = Path(os.environ["HOME"])
    assert os.environ[SESSION_HOME_MARK] == str(home)
    assert home != Path(pwd.getpwuid(os.getuid()).pw_dir)
    assert Path.home() == home
    assert paths.cache_dir().is_relative_to(home)
    assert "WINEPREFIX" not in os.environ or not Path(os.environ["WINEPREFIX"]).is_relative_to(
        pwd.getpwuid(os.getuid()).pw_dir)


def test_the_session_home_holds_no_wine_prefix():
    """A Wine prefix in HOME would be a leftover that a new machine does not have (the win64 tests make their own)."""
    assert not (Path(os.environ["HOME"]) / ".wine").exists()
