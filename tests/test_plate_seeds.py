"""benchmarks/plate_seeds.py: two groups of seeds compared window by window (issue 19, point 5)."""
import json

import numpy as np
import pytest

from conftest import load_benchmark



def test_a_shift_beyond_the_seed_scatter_is_flagged_and_one_within_is_not(tmp_path):
    ps = load_benchmark("plate_seeds")
    x = [0.0225, 0.0675]
    # group a: h/d 1.0 +- 0.01 (three seeds); group b: the same seeds shifted by +0.1 in the first
    # window (10 x the scatter) and by +0.001 in the second (a tenth of it)
    a = [{"seed": s, "x": x, "h_over_d": [1.0 + e, 2.0 + e], "V": [0.1, 0.2]} for s, e in ((1, -0.01), (2, 0.0), (3, 0.01))]
    b = [{"seed": s, "x": x, "h_over_d": [1.1 + e, 2.001 + e], "V": [0.1, 0.2]} for s, e in ((1, -0.01), (2, 0.0), (3, 0.01))]
    pa = tmp_path / "a.json"
    pa.write_text(json.dumps({"runs": a}))
    pb = tmp_path / "b.json"
    pb.write_text(json.dumps({"runs": b}))
    groups = [("a", ["%s@runs/seed=%d" % (pa, s) for s in (1, 2, 3)]),
              ("b", ["%s@runs/seed=%d" % (pb, s) for s in (1, 2, 3)])]
    r = ps.compare(groups, 1.5)
    h = r["measures"]["h_over_d"]
    assert h["flagged"] == [True, False]
    # bound = 2 sqrt(s^2/3 + s^2/3) with s = 0.01
    assert np.allclose(h["bound"], 2 * np.sqrt(2 * 0.01 ** 2 / 3))
    assert np.allclose(h["diff"], [-0.1, -0.001])
    assert r["measures"]["V"]["n_flagged"] == 0


def test_bad_sources_are_one_line_errors(tmp_path):
    ps = load_benchmark("plate_seeds")
    p = tmp_path / "m.json"
    p.write_text(json.dumps({"runs": [{"label": "grid", "x": [0.0]}]}))
    with pytest.raises(SystemExit, match="no key 'nope'"):
        ps.load("%s@nope" % p, 1.5)
    with pytest.raises(SystemExit, match="0 entries match 'pieces'"):
        ps.load("%s@runs/pieces" % p, 1.5)
    with pytest.raises(SystemExit, match="no such file"):
        ps.load(str(tmp_path / "missing.h5"), 1.5)
    with pytest.raises(SystemExit, match="exactly two --group"):
        ps.main(["--group", "a=%s@runs/grid" % p])
