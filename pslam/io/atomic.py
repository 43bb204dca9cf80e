"""Atomic file output: a file holds either its old content or the whole new one, never a part.

Each writer goes to a new temporary file beside the target (same folder, so the same file
system) and ``os.replace`` puts it in place; an exception or interrupt removes the temporary file
and leaves the target untouched. Temporary names start with ``.`` and hold ``.tmp``
(:func:`is_temporary`), so that a folder listing can leave out the debris of a killed process.
"""
from __future__ import annotations

import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

_TMP = ".tmp"


def is_temporary(name: str) -> bool:
    """Whether the file name ``name`` is one of :func:`atomic_path`'s temporary names."""
    return name.startswith(".") and _TMP in name


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (same suffix, so that writers choosing a format by
    suffix, such as ``cv2.imwrite``, still do); on success it replaces ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.{secrets.token_hex(4)}{_TMP}{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically, with default permissions; returns ``path``."""
    with atomic_path(path) as tmp:
        with open(tmp, "x", encoding="utf-8") as f:
            f.write(text)
    return Path(path)


def write_image_atomic(path: str | Path, image) -> Path:
    """Write ``image`` (an array ``cv2.imwrite`` takes: grey, BGR or BGRA) to ``path`` atomically,
    in the format of its suffix; raises ``OSError`` when OpenCV cannot encode it. Returns ``path``."""
    import cv2

    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), image):
            raise OSError(f"could not write {path}")
    return Path(path)
