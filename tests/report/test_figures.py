"""The figures of runs on hand-made reduced runs: the gains figure only when
a run recorded gains, the load changes marked on the altitude error."""
import numpy as np

from cosim.report import figures
from cosim.report.recorded import Drawn


def drawn(preset: str, with_gains: bool) -> Drawn:
    t = np.linspace(0.0, 1.0, 11, dtype=np.float32)
    series = {"e_z": (t, 0.1 * t)}
    if with_gains:
        series.update({g: (t, np.full_like(t, 0.5)) for g in ("kp_x", "kd_x", "kp_y", "kd_y")})
    path = [t, t, t]
    return Drawn(preset, "payload", f"{preset}-payload.parquet", "complete", path, path, series)


def test_no_gains_no_figure():
    assert figures.gains({"pd": drawn("pd", False)}, "payload") is None
    fig = figures.gains({"pd": drawn("pd", False), "fuzzy": drawn("fuzzy", True)}, "payload")
    assert {t.name for t in fig.data} == {"Fuzzy-PD-SMC-HSMC"} and len(fig.data) == 4


def test_the_altitude_error_marks_the_load_changes():
    fig = figures.altitude_error({"pd": drawn("pd", False), "fixed_mid": drawn("fixed_mid", False)},
                                 "payload", 0.05, [0.3, 0.6])
    assert [t.name for t in fig.data] == ["PD-SMC-HSMC [3]", "fixed_mid"]
    assert fig.data[0].line.color == "#2ca02c" and fig.data[1].line.dash == "dash"
    lines = [s for s in fig.layout.shapes if s.type == "line"]
    assert sorted(s.x0 for s in lines) == [0.3, 0.6]
    band, = [s for s in fig.layout.shapes if s.type == "rect"]
    assert (band.y0, band.y1) == (-0.05, 0.05)


def test_only_the_recorded_signals_are_drawn():
    r = drawn("pd", False)  # e_z only, and a path
    r.path = None
    runs = {"pd": r}
    assert figures.trajectory_3d(runs, "payload") is None
    fig = figures.errors(runs, "payload")
    assert len(fig.data) == 1 and fig.data[0].yaxis == "y3"  # the z panel
    assert figures.inputs(runs, "payload") is None and figures.rotors(runs, "payload") is None
    nothing = Drawn("pd", "payload", "pd-payload.csv", "complete", None, None, {})
    assert figures.errors({"pd": nothing}, "payload") is None
    assert figures.altitude_error({"pd": nothing}, "payload", 0.05, []) is None
