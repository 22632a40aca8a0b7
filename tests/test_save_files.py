"""Saving writes what open(path, "wb") would, atomically: permissions, symlinks, the umask; no temporary files left."""

import errno
import os
import signal
import stat
import tempfile
import time
from pathlib import Path

import pytest
import torch as th

from sb3_friq import FRIQ, FiveRuleBase
from sb3_friq.persistence import atomic_save
from sb3_friq.rule_io import export_rules
from tests.envs import GridWorld


@pytest.fixture
def model():
    model = FRIQ("FiveRuleBase", GridWorld(3), policy_kwargs=dict(state_cores=3), seed=0)
    model.learn(20)
    return model


@pytest.fixture
def umask_022():
    previous = os.umask(0o022)
    yield
    os.umask(previous)


def listing(folder: Path) -> list[str]:
    return sorted(path.name for path in folder.iterdir())


@pytest.mark.parametrize("umask, expected", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_new_files_follow_the_umask(model, tmp_path, umask, expected):
    previous = os.umask(umask)
    try:
        model.save(tmp_path / "model")
        model.policy.save(tmp_path / "policy.pt")
        export_rules(model.policy, tmp_path / "rules.csv")
    finally:
        os.umask(previous)
    for name in ("model.zip", "policy.pt", "rules.csv"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == expected, name


def test_a_replaced_file_keeps_its_permissions(model, tmp_path, umask_022):
    path = tmp_path / "model.zip"
    path.write_bytes(b"old")
    path.chmod(0o640)
    model.save(path)
    assert stat.S_IMODE(path.stat().st_mode) == 0o640
    assert FRIQ.load(path).policy.n_rules == model.policy.n_rules


def test_a_symlink_keeps_pointing_at_the_new_file(model, tmp_path, umask_022):
    (tmp_path / "store").mkdir()
    target = tmp_path / "store" / "model-v1.zip"
    model.save(target)
    link = tmp_path / "latest.zip"
    link.symlink_to(target)
    model.learn(20, reset_num_timesteps=False)
    model.save(link)
    assert link.is_symlink() and link.resolve() == target.resolve()
    assert th.equal(FRIQ.load(target).policy.rule_q, model.policy.rule_q)
    assert listing(tmp_path) == ["latest.zip", "store"] and listing(tmp_path / "store") == ["model-v1.zip"]
    # A dangling link: the file is created where it points, as open() would.
    dangling = tmp_path / "next.zip"
    dangling.symlink_to(tmp_path / "store" / "model-v2.zip")
    model.policy.save(dangling)
    assert dangling.is_symlink() and (tmp_path / "store" / "model-v2.zip").is_file()


def test_a_directory_is_not_replaced(model, tmp_path):
    (tmp_path / "model.zip").mkdir()
    with pytest.raises(IsADirectoryError):
        model.save(tmp_path / "model.zip")
    assert (tmp_path / "model.zip").is_dir() and listing(tmp_path) == ["model.zip"]


def save_each_write_protected(model, folder: Path) -> list[str]:
    """Save a model, a policy and a rule file over write-protected files; the names of those that were overwritten."""
    overwritten = []
    for name, save in (
        ("model.zip", model.save),
        ("policy.pt", model.policy.save),
        ("rules.csv", lambda path: export_rules(model.policy, path)),
    ):
        path = folder / name
        path.write_text("protected")
        path.chmod(0o444)
        try:
            save(path)
        except PermissionError as error:
            assert "write-protected" in str(error), error
        if path.read_text(errors="replace") != "protected":
            overwritten.append(name)
    return overwritten


def test_a_write_protected_file_is_not_overwritten(model, tmp_path):
    if os.geteuid() != 0:
        assert save_each_write_protected(model, tmp_path) == []
        assert listing(tmp_path) == ["model.zip", "policy.pt", "rules.csv"]
        return
    # Root may write anywhere (open() too): check as nobody, in a forked child (the interpreter under /root stays
    # readable to it only while already loaded), after one save here has imported everything saving needs.
    save_each_write_protected(model, tmp_path)
    folder = Path(tempfile.mkdtemp(prefix="friq-protected-"))
    folder.chmod(0o777)
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        status = 1
        try:
            os.close(read)
            os.setgroups([])
            os.setgid(65534)
            os.setuid(65534)
            overwritten = save_each_write_protected(model, folder)
            os.write(write, (",".join(overwritten) or "none").encode() + b"|" + ",".join(listing(folder)).encode())
            status = 0
        except BaseException as error:
            os.write(write, f"error {error!r}".encode())
        finally:
            os._exit(status)
    os.close(write)
    with os.fdopen(read) as pipe:
        report = pipe.read()
    os.waitpid(pid, 0)
    for name in os.listdir(folder):
        os.unlink(folder / name)
    folder.rmdir()
    assert report == "none|model.zip,policy.pt,rules.csv", report


@pytest.mark.parametrize("unnamed_temporaries", [True, False])
def test_a_failed_write_keeps_the_earlier_file_and_leaves_no_temporary(tmp_path, monkeypatch, unnamed_temporaries):
    if not unnamed_temporaries:
        monkeypatch.delattr(os, "O_TMPFILE", raising=False)
    path = tmp_path / "file.zip"
    path.write_bytes(b"earlier")
    for error in (OSError, KeyboardInterrupt):

        def write(file, error=error):
            file.write(b"half")
            raise error("interrupted")

        with pytest.raises(error):
            atomic_save(path, write)
        assert path.read_bytes() == b"earlier" and listing(tmp_path) == ["file.zip"]
    atomic_save(path, lambda file: file.write(b"new"))
    assert path.read_bytes() == b"new" and listing(tmp_path) == ["file.zip"]


def test_policy_save_is_atomic_on_a_full_disk(model, tmp_path, monkeypatch):
    path = tmp_path / "policy.pt"
    model.policy.save(path)
    before = path.read_bytes()

    def full_disk(obj, file, *args, **kwargs):
        file.write(b"truncated")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(th, "save", full_disk)
    with pytest.raises(OSError, match="No space left"):
        model.policy.save(path)
    monkeypatch.undo()
    assert path.read_bytes() == before and listing(tmp_path) == ["policy.pt"]
    assert th.equal(FiveRuleBase.load(path).rule_q, model.policy.rule_q)


@pytest.mark.skipif(not hasattr(os, "O_TMPFILE"), reason="unnamed temporary files are Linux's O_TMPFILE")
def test_a_process_killed_while_saving_leaves_no_temporary_file(tmp_path):
    path = tmp_path / "model.zip"
    path.write_bytes(b"earlier")
    for _ in range(5):
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child saves, says so half-way, and waits to be killed

            def slow_write(file, signal_pipe=write):
                file.write(b"x" * 100_000)
                file.flush()
                os.write(signal_pipe, b"writing")
                time.sleep(60)

            try:
                atomic_save(path, slow_write)
            finally:
                os._exit(1)
        os.close(write)
        assert os.read(read, 7) == b"writing"
        os.close(read)
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        assert path.read_bytes() == b"earlier" and listing(tmp_path) == ["model.zip"]
