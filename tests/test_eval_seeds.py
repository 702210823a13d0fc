import json

import numpy as np
import pytest

from marrs.eval.errors import EvalError
from marrs.eval.seeds import main, over_seeds, seed_interval


def run_row(fid, success, ci=0.5):
    split = {"fid": {"mean": fid, "ci95": ci}, "accuracy": {"mean": 0.9, "ci95": 0.01}, "success": success}
    return {"splits": {"test": split}}


def test_rows_over_seeds_get_a_seed_interval_and_keep_the_sampling_one(tmp_path):
    res = {"rows": {"Real": run_row(1.3, 0.94, 0.2), "marrs/s0": run_row(10.0, 0.8), "marrs/s1": run_row(12.0, 0.9),
                    "marrs/s2": run_row(14.0, 0.85), "l2/s0": run_row(20.0, 0.5)}}
    t = over_seeds(res)
    m = t["rows"]["marrs"]["splits"]["test"]
    assert t["rows"]["marrs"]["seeds"] == [0, 1, 2]
    assert m["fid"]["mean"] == pytest.approx(12.0) and m["fid"]["per_seed"] == [10.0, 12.0, 14.0]
    assert m["fid"]["seed_ci95"] == pytest.approx(4.303 * 2.0 / np.sqrt(3), rel=1e-3)  # t(0.975, 2) * s / sqrt(n)
    assert m["fid"]["sampling_ci95"] == pytest.approx(0.5)
    assert m["success"]["mean"] == pytest.approx(0.85) and m["success"]["sampling_ci95"] is None
    assert t["rows"]["Real"]["seeds"] == [] and t["rows"]["Real"]["splits"]["test"]["fid"]["seed_ci95"] == 0.0
    assert t["rows"]["l2"]["splits"]["test"]["fid"]["seed_ci95"] == 0.0  # one seed: no interval
    assert seed_interval([3.0]) == 0.0
    (tmp_path / "t.json").write_text(json.dumps(res))
    assert main([str(tmp_path / "t.json"), "--out", str(tmp_path / "seeds")]) == 0
    md = (tmp_path / "seeds.md").read_text()
    assert "| marrs | 3 | 12.00 ± 4.968 (seeds) ± 0.500 (sampling)" in md
    with pytest.raises(EvalError, match="no rows"):
        over_seeds({"rows": {}})


def test_each_ablation_is_compared_with_the_full_model_over_seeds(tmp_path, capsys):
    res = {"rows": {"Real": run_row(1.3, 0.94),
                    **{f"marrs/s{i}": run_row(f, 0.80 + 0.01 * i) for i, f in enumerate((10.0, 11.0, 12.0))},
                    **{f"whole/s{i}": run_row(f, 0.70 + 0.01 * i) for i, f in enumerate((20.0, 21.0, 22.5))},
                    **{f"l2/s{i}": run_row(f, 0.80 + 0.01 * i) for i, f in enumerate((5.0, 9.0, 19.0))},
                    **{f"offline/s{i}": run_row(f, 0.9 + 0.01 * i) for i, f in enumerate((5.0, 5.5, 6.0))},
                    "concat/s0": run_row(30.0, 0.5)}}
    (tmp_path / "t.json").write_text(json.dumps(res))
    assert main([str(tmp_path / "t.json"), "--out", str(tmp_path / "seeds")]) == 0
    rows = json.loads((tmp_path / "seeds.json").read_text())["claims"]["rows"]
    assert set(rows) == {"whole", "l2", "offline", "concat"}  # not Real, not the reference
    whole = rows["whole"]
    assert whole["fid"]["diff"] == pytest.approx(21.1667 - 11.0, abs=1e-3) and whole["fid"]["p"] < 0.01
    assert whole["fid"]["verdict"] == "confirmed" and whole["success"]["verdict"] == "confirmed"
    assert rows["l2"]["fid"]["verdict"] == "not separable"  # a mean 0.0 off, a wide spread
    assert rows["offline"]["fid"]["verdict"] == "refuted" and rows["offline"]["success"]["verdict"] == "refuted"
    assert rows["concat"]["fid"]["p"] is None and rows["concat"]["fid"]["verdict"] == "not separable"  # one seed
    md = (tmp_path / "seeds.md").read_text()
    assert "| whole | 3, 3 | +10.167 |" in md and "| concat | 1, 3 |" in md
    assert main([str(tmp_path / "t.json"), "--out", str(tmp_path / "x"), "--reference", "nope"]) == 2
    assert "reference row 'nope' is not a seeded row; seeded rows: marrs, whole, l2, offline, concat" in \
        capsys.readouterr().err
