import json

import numpy as np

from experiments import demo


def test_demo_runs_end_to_end(tmp_path, capsys):
    curves = demo.main(["--out", str(tmp_path), "--people", "40", "--chunk", "200"])
    for name in ("map.yaml", "map.pgm", "day1.csv", "day2.csv", "curves.json", "curves.png", "map_of_dynamics.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    saved = json.loads((tmp_path / "curves.json").read_text())
    assert saved["n"] == curves.n.tolist()
    assert saved["L"]["BFF(uniform)"][0] == 0.125
    assert all(np.all(np.asarray(v) <= 1) for v in saved["L"].values())
    assert "upper bound" in capsys.readouterr().out
