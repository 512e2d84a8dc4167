"""The compiled engine runs the load blocks (issue 13) as the Python master
does: the payload schedule, the adaptive thrust law, the mismatch scenario's
model copy; every recorded column bit for bit."""
from __future__ import annotations

import numpy as np
import pytest

from cosim import default_config
from tests.compiled.test_engine import _close, assert_same, both


@pytest.mark.parametrize("preset,scenario", [("fuzzy_adaptive", "payload"),
                                             ("pd_adaptive", "mismatch"),
                                             ("fuzzy", "payload")])
def test_load_runs_are_bit_identical_over_30_s(preset, scenario):
    rp, rc = both(default_config(), preset, scenario)
    assert rp.complete and len(rp.time) == 30001
    assert ("m_hat" in rp) == preset.endswith("_adaptive")
    if scenario == "payload":
        assert rp["m_payload"].max() == 0.3
    else:
        assert "m_payload" not in rp
    assert_same(rp, rc)


def test_the_adaptive_law_with_noise_a_slower_controller_and_a_schedule_of_its_own():
    cfg = default_config().replace(simulation__stop_time=6.0, simulation__controller_period=3,
                                   noise__enabled=True, payload__times=[0.5, 2.0, 4.0],
                                   payload__masses=[0.1, 0.6, 0.2],
                                   controller__adaptive={"omega_a": 4.0, "zeta_a": 1.0})
    rp, rc = both(cfg, "fuzzy_adaptive", "payload")
    assert len(np.unique(rp["m_hat"][300:330])) == 10  # the law runs every 3 steps
    assert_same(rp, rc)
    sp, sc = both(cfg, "pd_adaptive", "disturbed", record="summary")
    _close(sc.summary, sp.summary)  # accumulated in the loop: to rounding (cosim/metrics.py)
