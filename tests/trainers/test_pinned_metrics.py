"""Short runs whose metrics were recorded before the architecture refactor (commit b563595).

The refactor (agent module, builders, one loop with callbacks, torchrl collector) must not change
what a seeded run does: every metric equals the recorded one, up to float32 rounding of the loss
aggregation (per-update losses are now averaged as a stacked TensorDict). Time metrics and the
proposal latency are machine-dependent and not compared.

The three Fetch cases were re-recorded on 2026-12-15, when the copies of a gymnasium-robotics env
moved from seeds ``seed + i`` to torchrl's seed chain (run seeds no longer share env streams).
All six were re-recorded on 2026-12-25, when the loop began to draw a cycle's ``n_batches`` replay
batches in one call (``EpisodeReplayBuffer.sample_batches``): the same distribution, the random
numbers in another order. Until then the recordings matched the earlier ones to 1e-5, including
after the ensemble's stacked forward and the direct-call DDPG loss forward of that day.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vds_torchrl.trainers import Trainer

PINNED = json.loads((Path(__file__).parent / "data" / "pinned_metrics.json").read_text())
NOT_COMPARED = ("time/", "curriculum/proposal_ms")


@pytest.mark.parametrize("case", sorted(PINNED))
def test_seeded_run_reproduces_the_recorded_metrics(compose, tiny, tmp_path, case):
    trainer = Trainer(compose([*tiny, *PINNED[case]["overrides"]]), tmp_path, callbacks=[])
    try:
        history = trainer.train()
    finally:
        trainer.close()
    recorded = PINNED[case]["metrics"]
    assert len(history) == len(recorded)
    for got, want in zip(history, recorded):
        keys = {k for k in want if not k.startswith(NOT_COMPARED)}
        assert keys <= set(got)
        for key in sorted(keys):
            assert got[key] == pytest.approx(want[key], rel=1e-5, abs=1e-7), (case, got["epoch"], key)
