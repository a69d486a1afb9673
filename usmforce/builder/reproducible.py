"""What makes two builds of the same sources byte-identical: the zip date of every entry and the
generationDateAndTime of every FMU (both flavours)."""
from __future__ import annotations

import datetime
import hashlib
import os
import subprocess
import uuid

from usmforce import paths

ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def build_time() -> str:
    """The generationDateAndTime of every FMU of a build (FMI 2.0 form YYYY-MM-DDThh:mm:ssZ):
    SOURCE_DATE_EPOCH if set, else the time of the checkout's git commit HEAD, else (an installed wheel)
    the newest modification time of the FMU-side sources the build ships (the release's files, not the
    zip format's 1980-01-01 that `fmpy info` would show)."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch is None and paths.CHECKOUT is not None:
        try:
            p = subprocess.run(["git", "-C", str(paths.CHECKOUT), "log", "-1", "--format=%ct"], capture_output=True,
                               text=True, timeout=10)
            epoch = p.stdout.strip() if p.returncode == 0 and p.stdout.strip() else None
        except (OSError, subprocess.SubprocessError):
            epoch = None
    if epoch is None:
        epoch = max(int(f.stat().st_mtime) for package in paths.FMU_PACKAGES for f in paths.fmu_sources(package))
    t = datetime.datetime.fromtimestamp(int(epoch), datetime.timezone.utc)
    return t.strftime("%Y-%m-%dT%H:%M:%SZ")


def content_guid(entries) -> str:
    """A GUID from an FMU's content: the first 16 bytes of the sha256 over (name, length, bytes) of
    each entry [(name, bytes)], in order, as a version-4 UUID in braces."""
    h = hashlib.sha256()
    for name, data in entries:
        h.update(name.encode() + b"\0" + str(len(data)).encode() + b"\0" + data)
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=4)) + "}"
