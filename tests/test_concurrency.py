"""Processes that share a folder: model files saved into one folder at once, and the compiled
planner path's library cache pruned by one process while another loads from it."""
import json
import multiprocessing
import pathlib
import re

from mbrl_symbolic.evaluation.c_build import _prune, build
from mbrl_symbolic.evaluation.c_source import c_source
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.persistence import EQUATIONS_JSON, EQUATIONS_MD, MODEL_FNAME, write_model

# Forked, not spawned: the children run library code the test process has imported already, and
# start in milliseconds where a spawned one would import torch again.
FORK = multiprocessing.get_context("fork")
WRITERS, SAVES = 3, 150
LOADS = 4


def _save_many(folder: pathlib.Path, writer: int) -> None:
    for save in range(SAVES):
        # Large enough that a write takes a while, so the writers' saves overlap.
        doc = {"writer": writer, "save": save, "pad": "x" * 100_000}
        write_model(folder, doc, doc, f"writer {writer}, save {save}")


def test_processes_saving_into_one_folder_at_once_each_leave_a_whole_file(tmp_path):
    path = tmp_path / MODEL_FNAME
    writers = [FORK.Process(target=_save_many, args=(tmp_path, w)) for w in range(WRITERS)]
    for w in writers:
        w.start()
    reads = 0
    while any(w.is_alive() for w in writers):
        if path.exists():
            # A reader sees one writer's whole document, never a truncated or interleaved one.
            assert json.loads(path.read_text(encoding="utf-8"))["writer"] in range(WRITERS)
            reads += 1
    for w in writers:
        w.join()
    assert [w.exitcode for w in writers] == [0] * WRITERS  # every save succeeded
    for name in (MODEL_FNAME, EQUATIONS_JSON):
        doc = json.loads((tmp_path / name).read_text(encoding="utf-8"))
        assert doc["save"] == SAVES - 1 and doc["pad"] == "x" * 100_000
    assert re.fullmatch(rf"writer [0-{WRITERS - 1}], save {SAVES - 1}", (tmp_path / EQUATIONS_MD).read_text())
    # No temporary file is left behind.
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([MODEL_FNAME, EQUATIONS_JSON, EQUATIONS_MD])
    assert reads > 0


def _prune_behind_newer_libraries(folder: pathlib.Path, stop) -> None:
    # Another process that builds library after library: each is newer than every other one in the
    # cache, so its prune (keeping only the newest) removes whatever the loading process found.
    n = 0
    while not stop.is_set():
        (folder / f"members_other{n}.so").touch()
        _prune(folder, keep=1)
        n += 1


def _build(source: str) -> None:
    lib = build(source)
    assert lib.routed_f32 is not None and lib.routed_f64 is not None


def test_a_library_pruned_by_another_process_while_it_is_found_and_loaded_is_built_again(tmp_path, monkeypatch):
    monkeypatch.setenv("MBRL_SYMBOLIC_CACHE", str(tmp_path))
    source = c_source([[Expression((("sin",), ("var", 0)), 1)]] * 2)
    stop = FORK.Event()
    pruner = FORK.Process(target=_prune_behind_newer_libraries, args=(tmp_path, stop))
    pruner.start()
    try:
        # Each load in a process of its own, as a sweep's jobs do: a process that has loaded a
        # library once finds it by its name without looking at the file again.
        for _ in range(LOADS):
            loader = FORK.Process(target=_build, args=(source,))
            loader.start()
            loader.join()
            assert loader.exitcode == 0, "a build or load failed (its traceback is above)"
    finally:
        stop.set()
        pruner.join()
    assert pruner.exitcode == 0, "a prune failed on a file that another process removed meanwhile"
