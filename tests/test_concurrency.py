"""Processes that share a folder: model files saved into one folder at once, and the compiled
planner path's library cache pruned by one process while another loads from it."""
import json
import multiprocessing
import pathlib
import re

from mbrl_symbolic.persistence import EQUATIONS_JSON, EQUATIONS_MD, MODEL_FNAME, write_model

# Forked, not spawned: the children run library code the test process has imported already, and
# start in milliseconds where a spawned one would import torch again.
FORK = multiprocessing.get_context("fork")
WRITERS, SAVES = 3, 150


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
