"""
Saving and loading FRIQ's files safely.

- :func:`atomic_save`: a file is written to an unnamed (or hidden) temporary file next to it and renamed into place, so
  a failed save leaves any earlier file untouched and no temporary file behind; permissions, symlinks and the umask are
  honoured as ``open(path, "wb")`` honours them.
- :func:`check_model_file`: a clear error for a missing, truncated, damaged or foreign model file before SB3 reads it.
- :func:`read_model_file`: SB3's model archive read **without running code**: the ``.pth`` members through torch's
  ``weights_only`` loader, the pickled entries of ``data`` through :class:`SafeUnpickler`, which builds only the plain
  types FRIQ saves (NumPy arrays and generators, Gymnasium ``Box`` / ``Discrete``, SB3's schedules and train
  frequency, FRIQ's own rule places) and refers to FRIQ's policy classes without calling them.
- :func:`encode_space` / :func:`decode_space` and :func:`plain`: spaces and settings as plain JSON values.
"""

from __future__ import annotations

import base64
import contextlib
import errno
import importlib
import io
import json
import os
import pathlib
import pickle
import secrets
import stat
import tempfile
import zipfile
from collections import deque
from collections.abc import Callable, Mapping
from typing import IO, Any

import numpy as np
import torch as th
from gymnasium import spaces

# ---------------------------------------------------------------------------------------------------------- writing


def _umask() -> int:
    """The process's umask, read without changing it where the system allows (Linux: /proc)."""
    with contextlib.suppress(OSError, ValueError), open("/proc/self/status") as status:
        for line in status:
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)  # elsewhere the classic read-by-setting (briefly process-wide)
    os.umask(mask)
    return mask


def _target_path(path: str | os.PathLike[str], default_suffix: str | None) -> pathlib.Path:
    target = pathlib.Path(path)
    if default_suffix and target.suffix == "":
        target = target.with_suffix(default_suffix)
    # A symlink is followed, as open() follows it: the link stays a link and its target gets the new content.
    return pathlib.Path(os.path.realpath(target))


def _open_temporary(directory: pathlib.Path, name: str, mode: int) -> tuple[int, pathlib.Path | None]:
    """
    A temporary file in ``directory`` with permission bits ``mode``: unnamed (Linux ``O_TMPFILE``, so that even a
    killed process leaves nothing behind) where the file system allows, else a hidden ``.<name>.<random>.tmp``.

    :return: the descriptor and the temporary's path (``None`` while it is unnamed)
    """
    flags = os.O_RDWR | getattr(os, "O_CLOEXEC", 0)
    if hasattr(os, "O_TMPFILE") and os.path.isdir("/proc/self/fd"):
        try:
            descriptor = os.open(directory, flags | os.O_TMPFILE, 0o600)
        except OSError:  # not supported by this file system: fall back to a named temporary
            pass
        else:
            os.fchmod(descriptor, mode)
            return descriptor, None
    descriptor, temporary = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=directory)
    try:
        os.fchmod(descriptor, mode)
    except BaseException:
        os.close(descriptor)
        os.unlink(temporary)
        raise
    return descriptor, pathlib.Path(temporary)


def _named_copy(descriptor: int, directory: pathlib.Path, name: str) -> pathlib.Path:
    """The content of an unnamed temporary in a named one (where it cannot be linked), flushed to disk."""
    handle, temporary = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=directory)
    try:
        os.fchmod(handle, stat.S_IMODE(os.fstat(descriptor).st_mode))
        os.lseek(descriptor, 0, os.SEEK_SET)
        while chunk := os.read(descriptor, 1 << 20):
            view = memoryview(chunk)
            while view:
                view = view[os.write(handle, view) :]
        os.fsync(handle)
    except BaseException:
        os.close(handle)
        os.unlink(temporary)
        raise
    os.close(handle)
    return pathlib.Path(temporary)


def _link_unnamed(descriptor: int, directory: pathlib.Path, name: str) -> pathlib.Path:
    """Give an ``O_TMPFILE`` file a hidden name in ``directory`` (it is renamed over the target right after)."""
    # linkat("/proc/self/fd/N", ..., AT_SYMLINK_FOLLOW), as open(2) documents it; Python uses linkat (not link) only
    # when a directory descriptor is given.
    descriptors = os.open("/proc/self/fd", os.O_RDONLY)
    try:
        for _ in range(100):
            temporary = directory / f".{name}.{secrets.token_hex(6)}.tmp"
            try:
                os.link(str(descriptor), temporary, src_dir_fd=descriptors, follow_symlinks=True)
            except FileExistsError:
                continue
            except OSError:  # linking refused here (some file systems, sandboxes): copy instead
                return _named_copy(descriptor, directory, name)
            return temporary
    finally:
        os.close(descriptors)
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(directory))


def _sync_directory(directory: pathlib.Path) -> None:
    """Make the rename durable (not every file system lets a directory be synced: then nothing is done)."""
    with contextlib.suppress(OSError):
        handle = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(handle)
        finally:
            os.close(handle)


def atomic_save(
    path: str | os.PathLike[str] | io.IOBase,
    write: Callable[[io.BufferedIOBase], None],
    default_suffix: str | None = ".zip",
) -> None:
    """
    Write a file through ``write`` atomically: into a temporary file next to ``path``, flushed to disk, then renamed
    over ``path``. A failed save (an exception in ``write``, a full disk, an interrupt) leaves any earlier file at
    ``path`` exactly as it was and no temporary file behind; a killed process leaves none either where the file
    system supports unnamed temporary files (Linux ``O_TMPFILE``). As ``open(path, "wb")`` would:

    - a write-protected file is not replaced (``PermissionError``), a directory neither (``IsADirectoryError``);
    - a symlink is followed: its target gets the new content and the link stays;
    - a new file gets ``0o666`` less the umask; a replaced one keeps its permission bits (and, where allowed, owner).

    File objects are written directly.

    :param path: destination
    :param write: writes the content into the open binary file it is given
    :param default_suffix: added when ``path`` has no suffix (SB3 adds ``.zip`` to model paths); ``None``: never
    """
    if isinstance(path, io.IOBase):
        write(path)  # type: ignore[arg-type]
        return
    target = _target_path(path, default_suffix)
    if target.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a directory, not a file: nothing was written", str(target))
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        existing: os.stat_result | None = os.stat(target)
    except FileNotFoundError:
        existing = None
    if existing is not None and not os.access(target, os.W_OK):
        raise PermissionError(
            errno.EACCES, "the file is write-protected and was not replaced (make it writable to overwrite it)", str(target)
        )
    mode = stat.S_IMODE(existing.st_mode) if existing is not None else 0o666 & ~_umask()
    descriptor, temporary = _open_temporary(target.parent, target.name, mode)
    try:
        if existing is not None and (existing.st_uid, existing.st_gid) != (os.geteuid(), os.getegid()):
            with contextlib.suppress(OSError):  # only root (or a group member) may keep another owner
                os.fchown(descriptor, existing.st_uid, existing.st_gid)
        with os.fdopen(descriptor, "wb", closefd=False) as file:
            write(file)
            file.flush()
            os.fsync(descriptor)
        if temporary is None:
            temporary = _link_unnamed(descriptor, target.parent, target.name)
        os.replace(temporary, target)
        temporary = None
    finally:
        os.close(descriptor)
        if temporary is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(temporary)
    _sync_directory(target.parent)


# ---------------------------------------------------------------------------------------------------------- checks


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


def check_model_file(path: str | pathlib.Path | io.BytesIO, policy_module: str = "sb3_friq") -> pathlib.Path | io.BytesIO:
    """
    Check that ``path`` is a complete SB3 archive saved by FRIQ before SB3 unpacks it.

    :param path: model file (``.zip`` optional, as in SB3), or its bytes in memory
    :param policy_module: the package whose policy the archive must name
    :return: the resolved path (or the same bytes)
    """
    resolved = path if isinstance(path, io.BytesIO) else resolve_model_path(path)
    name = "the model file" if isinstance(resolved, io.BytesIO) else repr(str(resolved))
    if not zipfile.is_zipfile(resolved):
        if isinstance(resolved, io.BytesIO):
            starts_like_zip = resolved.getvalue()[:4] == b"PK\x03\x04"
        else:
            with open(resolved, "rb") as file:
                starts_like_zip = file.read(4) == b"PK\x03\x04"
        if starts_like_zip:
            raise ValueError(f"{name} is truncated or damaged: it starts as a zip archive but has no valid end")
        raise ValueError(f"{name} is not a model file: it is not a zip archive (SB3 models are zip files)")
    try:
        with zipfile.ZipFile(resolved) as archive:
            corrupt = archive.testzip()
            names = set(archive.namelist())
            if corrupt is not None:
                raise ValueError(f"{name} is damaged: member {corrupt!r} fails its checksum")
            if "data" not in names or "policy.pth" not in names:
                raise ValueError(f"{name} is a zip archive but not an SB3 model (no 'data' or 'policy.pth' inside)")
            data = json.loads(archive.read("data").decode())
    except (zipfile.BadZipFile, EOFError, OSError, UnicodeDecodeError) as error:
        raise ValueError(f"{name} is truncated or damaged: {error}") from error
    except json.JSONDecodeError as error:
        raise ValueError(f"{name} has unreadable model data: {error}") from error
    if not isinstance(data, dict):
        raise ValueError(f"{name} has unreadable model data: not a JSON object")
    policy_class = data.get("policy_class", {})
    described = json.dumps(policy_class) if isinstance(policy_class, dict) else str(policy_class)
    if policy_module not in described:
        module = policy_class.get("__module__", "?") if isinstance(policy_class, dict) else described
        raise ValueError(f"{name} was saved by another algorithm (policy from {module!r}), not by FRIQ")
    if isinstance(resolved, io.BytesIO):
        resolved.seek(0)
    return resolved


# ---------------------------------------------------------------------------------------------------------- reading

_NUMPY_CORE = ("numpy.core.multiarray", "numpy._core.multiarray")

#: What a FRIQ model's pickled entries may build: (module, name) of callables whose every use in a pickle only makes
#: data (arrays, generators, spaces, schedules, the train frequency, rule places), never runs other code.
SAFE_GLOBALS: frozenset[tuple[str, str]] = frozenset(
    [
        ("numpy", "dtype"),
        ("numpy", "ndarray"),
        # numpy 2 pickles arrays through numpy._core; files from numpy 1 name numpy.core
        *((module, name) for module in _NUMPY_CORE for name in ("_reconstruct", "scalar", "dtype", "ndarray")),
        ("numpy.core.numeric", "_frombuffer"),
        ("numpy._core.numeric", "_frombuffer"),
        ("numpy.random._pickle", "__generator_ctor"),
        ("numpy.random._pickle", "__bit_generator_ctor"),
        ("numpy.random._pickle", "__randomstate_ctor"),
        ("numpy.random._generator", "Generator"),
        ("numpy.random.mtrand", "RandomState"),
        ("numpy.random._pcg64", "PCG64"),
        ("numpy.random._pcg64", "PCG64DXSM"),
        ("numpy.random._mt19937", "MT19937"),
        ("numpy.random._philox", "Philox"),
        ("numpy.random._sfc64", "SFC64"),
        ("numpy.random.bit_generator", "SeedSequence"),
        ("numpy.random.bit_generator", "__pyx_unpickle_SeedSequence"),
        ("collections", "deque"),
        ("collections", "OrderedDict"),
        ("gymnasium.spaces.box", "Box"),
        ("gymnasium.spaces.discrete", "Discrete"),
        ("stable_baselines3.common.type_aliases", "TrainFreq"),
        ("stable_baselines3.common.type_aliases", "TrainFrequencyUnit"),
        ("stable_baselines3.common.utils", "FloatSchedule"),
        ("stable_baselines3.common.utils", "ConstantSchedule"),
        ("stable_baselines3.common.utils", "LinearSchedule"),
        ("rl_zoo3.utils", "SimpleLinearSchedule"),
        ("sb3_friq.construction", "RulePlaces"),
    ]
)
#: Classes a FRIQ model file names (its policy and replay-buffer class) but never needs to call while loading: the
#: unpickler hands out a reference that cannot be called, resolved to the class only as a whole entry.
REFERENCED_CLASSES: frozenset[tuple[str, str]] = frozenset(
    [
        ("sb3_friq.policies", "FiveRuleBase"),
        ("sb3_friq.policies", "TakagiSugenoRuleBase"),
        ("stable_baselines3.common.buffers", "ReplayBuffer"),
        ("stable_baselines3.common.buffers", "NStepReplayBuffer"),
    ]
)


def pickles_python_objects(source: str | os.PathLike | IO[bytes]) -> bool:
    """
    Whether a file that torch's ``weights_only`` load refused may hold pickled Python objects beyond tensors (it could
    run code), rather than being damaged, so that a damaged file is not sent to ``trusted=True``. A file that is neither
    a zip archive nor a pickle (protocol 2 or later) is damaged; a checkpoint whose pickle torch can scan is read by
    what it names (``get_unsafe_globals_in_checkpoint``, torch >= 2.5); anything else counts as pickled objects, the
    cautious reading (older serializations, a torch that cannot scan).

    :param source: the file, or its bytes
    :return: ``False`` where the file is damaged for certain, else ``True``
    """
    if isinstance(source, str | os.PathLike):
        with open(source, "rb") as file:
            head = file.read(4)
    else:
        position = source.tell()
        head = source.read(4)
        source.seek(position)
    if not (head.startswith(b"PK\x03\x04") or head.startswith(b"\x80")):
        return False
    finder = getattr(th.serialization, "get_unsafe_globals_in_checkpoint", None)
    if finder is None:
        return True
    try:
        return bool(finder(source))
    except Exception:  # a serialization the scanner does not read (the legacy format, pickle protocol 4)
        return True


class UnsafeModelError(ValueError):
    """A model file whose loading would need to unpickle something other than plain data (it could run code)."""


class ClassReference:
    """A class named by a pickle, not callable while unpickling (:data:`REFERENCED_CLASSES`)."""

    __slots__ = ("module", "name")

    def __init__(self, module: str, name: str) -> None:
        self.module, self.name = module, name

    def resolve(self) -> type:
        return getattr(importlib.import_module(self.module), self.name)


class SafeUnpickler(pickle.Unpickler):
    """
    An unpickler that builds only what :data:`SAFE_GLOBALS` allows and refers to :data:`REFERENCED_CLASSES`;
    anything else (functions, lambdas, other classes, ``os.system`` ...) is refused before it is looked up.
    """

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in REFERENCED_CLASSES:
            return ClassReference(module, name)
        if (module, name) in SAFE_GLOBALS:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"{module}.{name}")

    def persistent_load(self, pid: Any) -> Any:
        raise pickle.UnpicklingError("persistent id")


def _check_no_references(value: Any, depth: int = 0) -> None:
    """A class reference may only be a whole entry (``policy_class``), never part of another value."""
    if depth > 50:
        raise UnsafeModelError("nested too deeply")
    if isinstance(value, ClassReference):
        raise UnsafeModelError(f"{value.module}.{value.name} inside another value")
    if isinstance(value, dict):
        items: Any = [*value.keys(), *value.values()]
    elif isinstance(value, list | tuple | set | frozenset | deque):
        items = value
    elif hasattr(value, "__dict__") and not isinstance(value, type):
        items = list(vars(value).values())
    else:
        return
    for item in items:
        _check_no_references(item, depth + 1)


def safe_unpickle(payload: bytes) -> Any:
    """
    Unpickle plain data only (:class:`SafeUnpickler`).

    :param payload: the pickle
    :return: the value, a referenced class resolved when it is the whole value
    :raises UnsafeModelError: naming what would have been needed
    """
    try:
        value = SafeUnpickler(io.BytesIO(payload)).load()
    except pickle.UnpicklingError as error:
        raise UnsafeModelError(str(error)) from error
    except Exception as error:  # malformed: a clear error, not whatever the half-built objects raise
        raise ValueError(f"unreadable ({type(error).__name__}: {error})") from error
    if isinstance(value, ClassReference):
        return value.resolve()
    _check_no_references(value)
    return value


def _decode_data(
    json_string: str,
    custom_objects: Mapping[str, Any] | None,
    name: str,
    keys: set[str] | None = None,
    skip: set[str] | None = None,
) -> dict[str, Any]:
    """SB3's ``json_to_data`` with :func:`safe_unpickle` instead of ``cloudpickle.loads`` (only ``keys``, less ``skip``)."""
    try:
        stored = json.loads(json_string)
    except json.JSONDecodeError as error:
        raise ValueError(f"{name} has unreadable model data: {error}") from error
    if not isinstance(stored, dict):
        raise ValueError(f"{name} has unreadable model data: not a JSON object")
    data = {}
    for key, item in stored.items():
        if (keys is not None and key not in keys) or (skip is not None and key in skip):
            continue
        if custom_objects is not None and key in custom_objects:
            data[key] = custom_objects[key]
        elif isinstance(item, dict) and ":serialized:" in item:
            try:
                payload = base64.b64decode(str(item[":serialized:"]).encode(), validate=True)
                data[key] = safe_unpickle(payload)
            except UnsafeModelError as error:
                raise UnsafeModelError(
                    f"{name}: the entry {key!r} of the model data is a pickled object that needs {error}, which FRIQ does "
                    "not unpickle by default: unpickling it could run code. Load the file with trusted=True only if you "
                    f"trust where it comes from, or replace the entry: custom_objects={{{key!r}: ...}}"
                ) from error
            except ValueError as error:
                raise ValueError(f"{name}: the entry {key!r} of the model data is damaged: {error}") from error
        else:
            data[key] = item
    return data


def read_model_file(
    source: pathlib.Path | io.BytesIO,
    device: th.device | str = "cpu",
    custom_objects: Mapping[str, Any] | None = None,
    trusted: bool = False,
    print_system_info: bool = False,
    keys: set[str] | None = None,
    skip: set[str] | None = None,
) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any] | None]:
    """
    Read an SB3 model archive as SB3's ``load_from_zip_file`` does, but without running code unless ``trusted``.

    :param source: a file checked by :func:`check_model_file`
    :param device: where tensors go
    :param custom_objects: entries of ``data`` to replace instead of reading them, as in SB3
    :param trusted: read pickled entries with cloudpickle, as SB3 does (for files with custom objects)
    :param print_system_info: print the saving system's versions
    :param keys: read only these entries of ``data`` (the others are not unpickled at all)
    :param skip: entries of ``data`` not to read (not unpickled at all; with ``trusted``, read and dropped)
    :return: the model data, the state dicts by name, the PyTorch variables
    """
    if custom_objects is not None and not isinstance(custom_objects, Mapping):
        raise ValueError(f"custom_objects must be a dict or None, got {type(custom_objects)}")
    name = "the model file" if isinstance(source, io.BytesIO) else repr(str(source))
    if trusted:
        from stable_baselines3.common.save_util import load_from_zip_file

        data, params, variables = load_from_zip_file(
            source, device=device, custom_objects=dict(custom_objects or {}), print_system_info=print_system_info
        )
        assert data is not None
        data = {key: value for key, value in data.items() if (keys is None or key in keys) and key not in (skip or ())}
        return data, params, variables
    from stable_baselines3.common.utils import get_device

    device = get_device(device)  # "auto" as SB3 reads it
    params: dict[str, Any] = {}
    variables = None
    with zipfile.ZipFile(source) as archive:
        names = archive.namelist()
        if print_system_info:
            print("== SAVED MODEL SYSTEM INFO ==")
            print(archive.read("system_info.txt").decode() if "system_info.txt" in names else "(none saved)")
        data = _decode_data(archive.read("data").decode(), custom_objects, name, keys, skip)
        for member in names:
            if not member.endswith(".pth"):
                continue
            with archive.open(member) as file:
                raw = file.read()
                try:
                    value = th.load(io.BytesIO(raw), map_location=device, weights_only=True)
                except pickle.UnpicklingError as error:
                    if not pickles_python_objects(io.BytesIO(raw)):
                        raise ValueError(f"{name}: the member {member!r} is damaged: {error}") from error
                    raise UnsafeModelError(
                        f"{name}: the member {member!r} holds pickled Python objects beyond tensors, which FRIQ does not "
                        "load by default (it could run code): load the file with trusted=True only if you trust it"
                    ) from error
                except Exception as error:
                    raise ValueError(f"{name}: the member {member!r} is damaged: {error}") from error
            if member in ("pytorch_variables.pth", "tensors.pth"):
                variables = value
            else:
                params[member[: -len(".pth")]] = value
    return data, params, variables


# ---------------------------------------------------------------------------------------------------------- plain forms


def plain(value: Any, where: str = "value") -> Any:
    """
    ``value`` as plain JSON values: NumPy scalars and arrays become numbers and lists, tuples lists; dicts keep
    string keys.

    :param value: settings made of numbers, strings, bools, None, sequences and dicts
    :param where: how to name the value in errors
    :raises ValueError: for anything else (it would need pickling)
    """
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value)
    if isinstance(value, np.ndarray | th.Tensor):
        return plain(value.tolist(), where)
    if isinstance(value, list | tuple):
        return [plain(item, where) for item in value]
    if isinstance(value, dict) and all(isinstance(key, str) for key in value):
        return {key: plain(item, f"{where}[{key!r}]") for key, item in value.items()}
    raise ValueError(f"{where} holds {value!r} ({type(value).__name__}), which has no plain (pickle-free) form")


def encode_space(space: spaces.Space) -> dict[str, Any]:
    """A ``Box`` or ``Discrete`` space as plain JSON values (:func:`decode_space` rebuilds it)."""
    if isinstance(space, spaces.Box):
        return {
            "type": "Box",
            "low": space.low.astype(np.float64).tolist(),
            "high": space.high.astype(np.float64).tolist(),
            "shape": list(space.shape),
            "dtype": str(space.dtype),
        }
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    raise ValueError(f"only Box and Discrete spaces have a plain form, got {space}")


def decode_space(value: Any) -> spaces.Space:
    """The space :func:`encode_space` described, after checking the description."""
    if not isinstance(value, dict) or value.get("type") not in ("Box", "Discrete"):
        raise ValueError(f"not a space description: {value!r}")
    if value["type"] == "Discrete":
        n, start = value.get("n"), value.get("start", 0)
        if not (isinstance(n, int) and isinstance(start, int) and n >= 1):
            raise ValueError(f"not a Discrete space description: {value!r}")
        return spaces.Discrete(n, start=start)
    dtype = value.get("dtype")
    if dtype not in ("float16", "float32", "float64"):
        raise ValueError(f"not a Box space description (dtype {dtype!r}): {value!r}")
    shape = tuple(value.get("shape", ()))
    low = np.asarray(value.get("low"), dtype=np.float64).reshape(shape)
    high = np.asarray(value.get("high"), dtype=np.float64).reshape(shape)
    return spaces.Box(low.astype(dtype), high.astype(dtype), shape=shape, dtype=dtype)
