"""compare's seeds' ensemble in the ``estimated`` scenario: each seed draws
the sensors' noise as well as the disturbance, seed 0 is the main table's
run, and the claim's share is that of the seeds counted by hand."""
import numpy as np
import pyarrow.parquet as pq
import pytest

from cosim import default_config, simulate
from cosim.experiment.seeds import ESTIMATED_SEEDS, format_seeds, seed_ensemble, seeds_markdown
from cosim.scenario import sensor_blocks
from tests.fmu_helpers import fmu_path

CFG = default_config().replace(simulation__stop_time=1.0, compare__presets=["fuzzy"],
                               compare__scenarios=["disturbed", "estimated"])
SEEDS = 3


def test_simulation_seed_draws_the_sensors_noise():
    def tables(cfg):
        return {k: b.constants[-1] for k, b in sensor_blocks(cfg).items()}
    a, b = tables(CFG), tables(CFG.replace(simulation__seed=1))
    assert all(a[k] != b[k] for k in a)  # every sensor draws anew
    fixed = CFG.replace(sensors__seed=5)
    assert tables(fixed) == tables(fixed.replace(simulation__seed=1))  # unless its seed is set


@pytest.fixture(scope="module")
def section(tmp_path_factory):
    """compare's seeds section, and the folder of its ensembles."""
    out = tmp_path_factory.mktemp("cmp")
    return seed_ensemble(CFG, SEEDS, fmu_path(), out / "seeds", workers=1, figures=False), out


def test_the_estimated_seeds_pair_fuzzy_with_pd(section):
    s, _ = section
    e = s["estimated"]
    assert s["scenario"] == "disturbed" and set(s["presets"]) == {"fuzzy"}
    assert e["seeds"] == min(SEEDS, ESTIMATED_SEEDS) and e["scenario"] == "estimated"
    assert e["folder"] == "seeds_estimated" and set(e["presets"]) == {"fuzzy"}
    assert s["wall_s"] > e["wall_s"] > 0


def test_seed_0_is_the_main_run_and_the_claim_is_counted_by_hand(section):
    s, out = section
    t = pq.read_table(out / "seeds_estimated" / "runs.parquet").to_pydict()
    rows = {(p, k): i for i, (p, k) in enumerate(zip(t["preset"], t["sample"]))}
    assert len(rows) == 2 * SEEDS and set(t["status"]) == {"complete"}
    main = simulate(CFG, "fuzzy", "estimated", fmu_path=fmu_path(), record="summary").rmse()
    for a in "xyz":
        assert t[f"rmse_{a}"][rows[("fuzzy", 0)]] == pytest.approx(main[a], rel=1e-12)
    rmse = {(p, k): np.array([t[f"rmse_{a}"][rows[(p, k)]] for a in "xyz"])
            for p, k in rows}
    assert len({tuple(rmse[("fuzzy", k)]) for k in range(SEEDS)}) == SEEDS  # seeds differ
    imp = [100 * (rmse[("pd", k)] - rmse[("fuzzy", k)]) / rmse[("pd", k)] for k in range(SEEDS)]
    e = s["estimated"]["presets"]["fuzzy"]
    assert e["claim_held"] == sum(i[0] >= 40 and i[1] >= 40 and i[2] >= -10 for i in imp)
    assert e["claim_samples"] == SEEDS
    assert e["improvement_pct"]["x"]["mean"] == pytest.approx(np.mean([i[0] for i in imp]))


def test_the_tables_show_the_estimated_seeds_after_the_disturbed_ones(section):
    s, _ = section
    text = format_seeds(s)
    alone = format_seeds({k: v for k, v in s.items() if k != "estimated"})
    assert text.startswith(alone + "\n\n")  # the disturbed table unchanged
    assert f"Over {SEEDS} seeds of the sensors' noise and the disturbance (estimated" in text
    md = "\n".join(seeds_markdown(s))
    assert f"### On the estimator: {SEEDS} seeds of `estimated`" in md
    assert "(seeds_estimated/report.md)" in md

