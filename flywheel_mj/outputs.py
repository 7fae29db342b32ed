"""Writing a run's files all or nothing: a staging folder moved into place at the end."""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from .params import ParameterError


STAGING_PREFIX = ".flywheel-staging-"


def remove_stale_staging(out: Path) -> list[Path]:
    """Delete the staging folders in `out` left by a process that no longer runs (killed
    with SIGKILL, or a power cut): their names carry the writer's process id."""
    removed = []
    for path in out.glob(f"{STAGING_PREFIX}*"):
        pid_text = path.name[len(STAGING_PREFIX):].split("-", 1)[0]
        if not pid_text.isdigit() or not path.is_dir() or _alive(int(pid_text)):
            continue
        shutil.rmtree(path, ignore_errors=True)
        removed.append(path)
    return removed


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive
        return True
    return True


@contextlib.contextmanager
def staged_outputs(out_dir: str | Path):
    """Yield a staging folder; on success move its files into `out_dir`, else delete it.

    Files already in `out_dir` are replaced only when the whole run succeeded, so an
    error or interrupt leaves no partial output. Raises ParameterError when `out_dir`
    cannot be created or written.
    """
    out = Path(out_dir)
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        remove_stale_staging(out)
        stage = Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{os.getpid()}-", dir=out))
    except OSError as err:
        raise ParameterError(f"--out: cannot write to {out} ({err.strerror or err})") from None
    try:
        yield stage
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        if created:
            with contextlib.suppress(OSError):
                out.rmdir()
        raise
    for item in sorted(stage.iterdir()):
        os.replace(item, out / item.name)
    stage.rmdir()


#: Where a JSON file has null for a number, the number was not finite (NaN or infinity),
#: which JSON cannot hold; the file says so under this key.
NULL_NOTE = ("null stands for a number that is not finite (NaN: undefined, e.g. a ratio "
             "with a zero denominator, or infinity), which JSON cannot represent")


def finite_json(value) -> tuple[Any, bool]:
    """(`value` as plain JSON types with every non-finite number replaced by None, whether
    any was replaced), recursively through dicts, lists, tuples and NumPy values."""
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        value = value.tolist()               # NumPy scalars and arrays → Python values
    if isinstance(value, bool) or value is None or isinstance(value, (str, int)):
        return value, False
    if isinstance(value, float):
        return (value, False) if math.isfinite(value) else (None, True)
    if isinstance(value, dict):
        pairs = {k: finite_json(v) for k, v in value.items()}
        return {k: v for k, (v, _) in pairs.items()}, any(r for _, r in pairs.values())
    if isinstance(value, (list, tuple)):
        items = [finite_json(v) for v in value]
        return [v for v, _ in items], any(r for _, r in items)
    return float(value), False


def write_json(path: Path, payload: dict) -> None:
    """Write `payload` as strict JSON: non-finite numbers become null, noted in the file."""
    clean, replaced = finite_json(payload)
    if replaced:
        clean = {"_null": NULL_NOTE, **clean}
    path.write_text(json.dumps(clean, indent=2, allow_nan=False) + "\n")


def check_writable_dir(out_dir: str | Path, option: str = "--out") -> Path:
    """The folder a run will fill at its end, checked before the run starts: it, or the
    nearest folder above it that exists (`staged_outputs` creates the rest), takes a new
    entry. Probed by creating and removing one (file modes alone do not tell: root writes
    in a read-only folder, nobody in a read-only file system); nothing is left behind.
    Raises ParameterError with the message `staged_outputs` would give."""
    out = Path(out_dir)
    there = out
    while not there.exists() and there != there.parent:
        there = there.parent
    if there.exists() and not there.is_dir():
        raise ParameterError(f"{option}: cannot write to {out} ({there} is not a folder)")
    try:
        Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{os.getpid()}-", dir=there)).rmdir()
    except OSError as err:
        raise ParameterError(f"{option}: cannot write to {out} ({err.strerror or err})") from None
    return out


def check_writable_file(path: str | Path, option: str) -> Path:
    """A file the run will write at its end, checked before the run starts: its folder
    exists and is writable, and it is not itself a folder. Raises ParameterError."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise ParameterError(f"{option}: {path} is a folder; give a file name")
    if not parent.is_dir():
        raise ParameterError(f"{option}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise ParameterError(f"{option}: cannot write {path} (permission denied)")
    return path
