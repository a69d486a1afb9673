"""SSDs and .ssv sets are read and checked once per file version (usmforce.ssp.read._once): an edited file is read
again, whatever its size, and what a caller gets cannot change what the next caller reads."""
from __future__ import annotations

import os
import shutil

from conftest import SSP_DIR
from usmforce.ssp.read import read_ssv


def test_an_edited_parameter_set_is_read_again_and_a_callers_copy_is_its_own(tmp_path):
    src = next(p for p in sorted((SSP_DIR / "resources").glob("*.ssv")))
    path = tmp_path / src.name
    shutil.copy(src, path)
    first = read_ssv(path)
    name, value = next((k, v) for k, v in first.items() if isinstance(v, float))
    first[name] = "changed by the caller"
    assert read_ssv(path)[name] == value                      # the cached values are not the caller's
    text = path.read_text()
    old = f'value="{value!r}"' if f'value="{value!r}"' in text else f'value="{value}"'
    assert old in text, (old, text[:400])
    new = 'value="' + ("9" * (len(old) - len('value=""'))) + '"'   # the same size: only the time tells it apart
    path.write_text(text.replace(old, new, 1))
    st = path.stat()
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    assert read_ssv(path)[name] == float("9" * (len(old) - len('value=""')))
