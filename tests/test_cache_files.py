"""The cache folder's entries, their last use, pruning and clearing, and ``hybridkit cache``."""

from __future__ import annotations

import os
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from hybridkit.command import main
from hybridkit.errors import ParameterError
from hybridkit.kernels.cache_files import (
    TEMPORARY_AGE_S,
    cache_entries,
    clear,
    prune,
    unused,
)
from hybridkit.kernels.loading import load_kernel_module
from hybridkit.symbolic.cache import CompilationCache

DAY = 86400.0
NOW = 1_700_000_000.0  # a fixed "now" (2023): every age below is set on the files, not waited for


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """A cache folder of its own, with one model, its recipe and one compiled kernel module
    (numba's code beside it), each loaded from disk once, as a later process would."""
    import numba

    if numba.config.CACHE_DIR:
        pytest.skip("NUMBA_CACHE_DIR is set: numba keeps its code outside the cache folder")
    monkeypatch.setenv("HYBRIDKIT_CACHE_DIR", str(tmp_path))
    cache = CompilationCache(tmp_path)
    cache.put(MODEL_KEY, "value = 1\n")
    cache.put_recipe("a builder's recipe", {"key": MODEL_KEY})
    assert CompilationCache(tmp_path).lookup_recipe("a builder's recipe") is not None
    # a unique text: this process has not loaded it, so it is written, compiled and cached
    source = (
        f"# {uuid.uuid4()}\nfrom numba import njit\n\n\n"
        "@njit(cache=True)\ndef twice(x):\n    return 2.0 * x\n"
    )
    assert load_kernel_module(source, {}).twice(1.5) == 3.0
    return tmp_path


MODEL_KEY = "0123456789abcdef0123456789abcdef"


def set_age(paths, seconds):
    for path in paths:
        os.utime(path, (NOW - seconds, NOW - seconds))


def by_kind(entries):
    found: dict[str, list] = {}
    for entry in entries:
        found.setdefault(entry.kind, []).append(entry)
    return found


def test_the_entries_are_the_model_the_recipe_and_the_kernel_module_with_its_compiled_code(
    folder,
):
    (folder / "notes.txt").write_text("not hybridkit's")
    entries = by_kind(cache_entries(folder))
    assert sorted(entries) == ["kernel module", "model", "recipe"]
    (model,) = entries["model"]
    assert model.name == f"{MODEL_KEY}.py"
    assert {path.relative_to(folder).as_posix() for path in model.files} == {
        f"{MODEL_KEY}.py",
        f"used/{MODEL_KEY}.py",  # its usage mark, written when it was read back
    }
    (kernel,) = entries["kernel module"]
    suffixes = sorted(path.suffix for path in kernel.files)
    assert suffixes.count(".nbi") == 1  # numba's index and code of twice
    assert suffixes.count(".nbc") == 1
    assert kernel.size_bytes == sum(path.stat().st_size for path in kernel.files)
    assert all(entry.loadable for kind in entries.values() for entry in kind)


def test_loading_from_disk_marks_the_entry_used_and_keeps_the_files_own_times(folder):
    model = folder / f"{MODEL_KEY}.py"
    mark = folder / "used" / model.name
    set_age([model, mark], 40 * DAY)
    before = model.stat().st_mtime_ns
    assert CompilationCache(folder).get(MODEL_KEY) == "value = 1\n"
    assert model.stat().st_mtime_ns == before  # numba and Python check a source's mtime
    assert mark.stat().st_mtime > NOW  # the load's time, not 40 days before the fixed "now"
    (entry,) = by_kind(cache_entries(folder))["model"]
    assert entry.last_used == mark.stat().st_mtime


def test_a_search_of_the_files_is_not_a_use(folder):
    everything = [path for entry in cache_entries(folder) for path in entry.files]
    set_age(everything, 40 * DAY)
    for path in everything:
        path.read_bytes()  # as grep or a backup reads them: sets their access times
    assert all(e.last_used == NOW - 40 * DAY for e in cache_entries(folder))


def test_prune_removes_the_entries_unused_for_longer_than_asked_and_keeps_the_rest(folder):
    entries = by_kind(cache_entries(folder))
    set_age(entries["kernel module"][0].files, 40 * DAY)
    set_age([*entries["model"][0].files, *entries["recipe"][0].files], 10 * DAY)
    (folder / "notes.txt").write_text("not hybridkit's")
    set_age([folder / "notes.txt"], 400 * DAY)
    removed = prune(30 * DAY, folder, now=NOW)
    assert [entry.kind for entry in removed] == ["kernel module"]
    assert not any(path.exists() for path in removed[0].files)
    assert sorted(by_kind(cache_entries(folder))) == ["model", "recipe"]
    assert (folder / "notes.txt").exists()
    assert [e.kind for e in prune(5 * DAY, folder, now=NOW)] == ["model", "recipe"]
    assert cache_entries(folder) == []
    assert CompilationCache(folder).get(MODEL_KEY) is None  # derived again when asked for


def test_a_recipe_goes_with_its_model_in_the_same_pass(folder):
    """A recipe used more recently than its model still goes with it: it names the
    model, and without it can never load again."""
    entries = by_kind(cache_entries(folder))
    set_age(entries["model"][0].files, 40 * DAY)
    set_age(entries["recipe"][0].files, 1 * DAY)
    set_age(entries["kernel module"][0].files, 1 * DAY)
    removed = prune(30 * DAY, folder, now=NOW)
    assert sorted(entry.kind for entry in removed) == ["model", "recipe"]
    assert sorted(by_kind(cache_entries(folder))) == ["kernel module"]


def test_what_can_never_load_goes_at_any_age(folder):
    entries = by_kind(cache_entries(folder))
    (kernel,) = entries["kernel module"]
    kernel.files[0].unlink()  # the module file: its compiled code can never load again
    (folder / f"{MODEL_KEY}.py").unlink()  # the recipe's model
    set_age([path for entry in cache_entries(folder) for path in entry.files], 0.0)
    stale = unused(cache_entries(folder), 1000 * DAY, NOW)
    assert sorted((entry.kind, entry.loadable) for entry in stale) == [
        ("kernel module", False),  # numba's files without their module
        ("recipe", False),  # its model is gone
        ("temporary", False),  # the model's usage mark (the kernel module, written by this
    ]  # process, has none: its own modification time is its last use)


def test_a_temporary_file_is_kept_while_it_may_be_a_write_in_progress(folder):
    young, old = folder / "a.tmp", folder / "kernels" / "b.tmp"
    young.write_text("half")
    old.write_text("half")
    set_age([young], TEMPORARY_AGE_S - 60)
    set_age([old], TEMPORARY_AGE_S + 60)
    stale = [e.name for e in unused(cache_entries(folder), 0.0, NOW) if e.kind == "temporary"]
    assert stale == ["b.tmp"]


def test_clear_removes_every_entry_and_nothing_else(folder):
    (folder / "notes.txt").write_text("not hybridkit's")
    (folder / "kernels" / "mine.py").write_text("x = 1\n")
    count = len(cache_entries(folder))
    assert len(clear(folder)) == count == 3
    assert cache_entries(folder) == []
    assert sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*")) == [
        "kernels",
        "kernels/mine.py",
        "notes.txt",
    ]


@pytest.mark.parametrize("age", [-1.0, float("nan"), float("inf")])
def test_an_age_that_is_not_a_finite_number_of_seconds_is_refused_by_name(age):
    with pytest.raises(ParameterError, match=rf"unused_for_s = {age!r}: expected a finite"):
        unused([], age, NOW)


def test_the_command_reports_prunes_and_clears_the_cache_folder(folder, capsys):
    size = sum(entry.size_bytes for entry in cache_entries(folder))
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert f"cache folder: {folder}" in out
    (total,) = [line.split() for line in out.splitlines() if line.startswith("total")]
    assert total[:2] == ["total", "3"]
    set_age([p for e in cache_entries(folder) for p in e.files], 40 * DAY)
    assert main(["cache", "prune", "--dry-run"]) == 0
    assert "would remove 3 entries" in capsys.readouterr().out
    assert len(cache_entries(folder)) == 3
    assert main(["cache", "prune", "--unused-for", "100000"]) == 0
    assert capsys.readouterr().out.startswith("removed 0 entries, 0 B of 3 entries")
    assert main(["-q", "cache", "clear"]) == 0
    assert capsys.readouterr().out == ""
    assert cache_entries(folder) == []
    assert size > 0


def test_the_command_refuses_an_age_that_is_not_a_number_of_days(capsys):
    with pytest.raises(SystemExit) as done:
        main(["cache", "prune", "--unused-for", "soon"])
    assert done.value.code == 2
    assert "expected a finite number of days >= 0, got 'soon'" in capsys.readouterr().err


def test_python_dash_m_hybridkit_is_the_command(tmp_path):
    environment = {**os.environ, "HYBRIDKIT_CACHE_DIR": str(tmp_path / "nowhere")}
    done = subprocess.run(
        [sys.executable, "-m", "hybridkit", "cache", "info"],
        capture_output=True,
        text=True,
        env=environment,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert "it does not exist yet: nothing is cached" in done.stdout
    assert Path(done.stdout.split("cache folder: ")[1].split(" (")[0]) == tmp_path / "nowhere"


@pytest.mark.parametrize(
    ("size", "text"),
    [(0, "0 B"), (999, "999 B"), (8_100, "8.1 kB"), (154_700_000, "154.7 MB"),
     (1_200_000_000_000, "1200.0 GB")],
)  # fmt: skip
def test_sizes_read_in_decimal_units(size, text):
    from hybridkit.command import size_text

    assert size_text(size) == text


@pytest.mark.parametrize(
    ("hybridkit_dir", "xdg", "expected"),
    [
        (None, None, "home/.cache/hybridkit"),
        (None, "/var/cache/lab", "/var/cache/lab/hybridkit"),
        (None, "relative/cache", "home/.cache/hybridkit"),  # XDG: a relative path is ignored
        (None, "", "home/.cache/hybridkit"),
        ("/srv/kernels", "/var/cache/lab", "/srv/kernels"),
    ],
)
def test_the_default_folder_follows_hybridkit_cache_dir_then_xdg_cache_home(
    hybridkit_dir, xdg, expected, tmp_path, monkeypatch
):
    from hybridkit.symbolic.cache import default_cache_directory

    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    for name, value in (("HYBRIDKIT_CACHE_DIR", hybridkit_dir), ("XDG_CACHE_HOME", xdg)):
        if value is None:
            monkeypatch.delenv(name, raising=False)
        else:
            monkeypatch.setenv(name, value)
    found = default_cache_directory()
    assert found == (tmp_path / expected if expected.startswith("home") else Path(expected))
