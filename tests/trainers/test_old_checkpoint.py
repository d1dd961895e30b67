"""A checkpoint written by the version before the registry refactor (commit b563595) still works.

``data/pre_registry_checkpoint/``: a VDS maze run of that version stopped after epoch 2 of 3
(``checkpoint.pt``, 175 kB), and epoch 3 of the same run left uninterrupted by that version.
Resumed with ``algo.batch_draw=per_update`` (the replay draw of every version before 2026-12-25), it
continues exactly as that version would; with today's default draw it continues on other batches.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from vds_torchrl.trainers import Trainer
from vds_torchrl.trainers.evaluate import evaluate_checkpoint

DATA = Path(__file__).parent / "data" / "pre_registry_checkpoint"
OVERRIDES = (DATA / "overrides.txt").read_text().split()


def test_resuming_it_continues_exactly_as_that_version_would(compose, tmp_path):
    shutil.copy(DATA / "checkpoint.pt", tmp_path / "checkpoint.pt")
    trainer = Trainer(compose([*OVERRIDES, "trainer.n_epochs=3", "algo.batch_draw=per_update"]), tmp_path, callbacks=[])
    trainer.resume_from(tmp_path / "checkpoint.pt")
    assert (trainer.epoch, trainer.env_steps) == (2, 400)
    (epoch3,) = trainer.train()
    trainer.close()
    want = json.loads((DATA / "epoch3_uninterrupted.json").read_text())
    for key, value in want.items():
        if not key.startswith("time/") and key != "curriculum/proposal_ms":
            assert epoch3[key] == pytest.approx(value, rel=1e-5, abs=1e-7), key


def test_vds_eval_reads_its_config(tmp_path):
    result = evaluate_checkpoint(DATA / "checkpoint.pt", episodes=4)
    assert (result["env"], result["curriculum"], result["epoch"]) == ("maze_a", "vds", 2)
