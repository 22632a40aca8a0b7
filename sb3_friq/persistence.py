"""Safe saving and checked loading of FRIQ model files (SB3 zip archives)."""

from __future__ import annotations

import io
import json
import os
import pathlib
import tempfile
import zipfile
from collections.abc import Callable


def resolve_model_path(path: str | pathlib.Path) -> pathlib.Path:
    """
    The file SB3 would read for ``path`` (SB3 also tries ``path + ".zip"``), or a clear error.

    :param path: the path the user gave
    :return: the existing file
    """
    path = pathlib.Path(path)
    for candidate in (path, pathlib.Path(f"{path}.zip")):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"no FRIQ model file at {str(path)!r} (nor {str(path) + '.zip'!r})")


def check_model_file(path: str | pathlib.Path, policy_module: str = "sb3_friq") -> pathlib.Path:
    """
    Check that ``path`` is a complete SB3 archive saved by FRIQ before SB3 unpacks it.

    :param path: model file (``.zip`` optional, as in SB3)
    :param policy_module: the package whose policy the archive must name
    :return: the resolved path
    """
    resolved = resolve_model_path(path)
    if not zipfile.is_zipfile(resolved):
        with open(resolved, "rb") as file:
            starts_like_zip = file.read(4) == b"PK\x03\x04"
        if starts_like_zip:
            raise ValueError(f"{str(resolved)!r} is truncated or damaged: it starts as a zip archive but has no valid end")
        raise ValueError(f"{str(resolved)!r} is not a model file: it is not a zip archive (SB3 models are zip files)")
    try:
        with zipfile.ZipFile(resolved) as archive:
            corrupt = archive.testzip()
            names = set(archive.namelist())
            if corrupt is not None:
                raise ValueError(f"{str(resolved)!r} is damaged: member {corrupt!r} fails its checksum")
            if "data" not in names or "policy.pth" not in names:
                raise ValueError(f"{str(resolved)!r} is a zip archive but not an SB3 model (no 'data' or 'policy.pth' inside)")
            data = json.loads(archive.read("data").decode())
    except (zipfile.BadZipFile, EOFError, OSError) as error:
        raise ValueError(f"{str(resolved)!r} is truncated or damaged: {error}") from error
    except json.JSONDecodeError as error:
        raise ValueError(f"{str(resolved)!r} has unreadable model data: {error}") from error
    policy_class = data.get("policy_class", {})
    described = json.dumps(policy_class) if isinstance(policy_class, dict) else str(policy_class)
    if policy_module not in described:
        name = policy_class.get("__module__", "?") if isinstance(policy_class, dict) else described
        raise ValueError(f"{str(resolved)!r} was saved by another algorithm (policy from {name!r}), not by FRIQ")
    return resolved


def atomic_save(path: str | pathlib.Path | io.BufferedIOBase, write: Callable[[io.BufferedIOBase], None]) -> None:
    """
    Write a model through ``write`` into a temporary file next to ``path``, then rename it into place:
    a failed save leaves any earlier file at ``path`` untouched. File objects are written directly.

    :param path: destination (``.zip`` is added when there is no suffix, as SB3 does)
    :param write: writes the archive into the open binary file it is given
    """
    if isinstance(path, io.BufferedIOBase):
        write(path)
        return
    target = pathlib.Path(path)
    if target.suffix == "":
        target = target.with_suffix(".zip")
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(handle, "wb") as file:
            write(file)  # type: ignore[arg-type]
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, target)
    except BaseException:
        pathlib.Path(temporary).unlink(missing_ok=True)
        raise
