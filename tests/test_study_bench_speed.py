"""studies/bench_speed.py: each case in a fresh process, this checkout beside another
(here the same code under both labels, which must then solve the same way), the table,
the ratios and the scaling exponent."""
import json
import os

from tests.conftest import load_study

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_the_checkouts_are_run_side_by_side_and_compared(tmp_path, capsys):
    mod = load_study("bench_speed")
    out = tmp_path / "rows.json"
    mod.main(["--sizes", "40", "80", "--kinds", "die", "--repeat", "1", "--before", ROOT,
              "--json", str(out)])
    text = capsys.readouterr().out
    rows = json.loads(out.read_text())
    assert sorted(r["code"] for r in rows) == ["before", "before", "this", "this"]
    for n in (40, 80):
        this, before = (next(r for r in rows if r["target"] == n and r["code"] == c)
                        for c in ("this", "before"))
        # the same code: the same path, to the bit
        assert this["iterations"] == before["iterations"] > 0
        assert this["force_end"] == before["force_end"] > 0
        assert this["converged"] == this["increments"] + 1
        assert f"die {n}: this / before solve time" in text
    assert "scaling (die, this): solve time ∝ N^" in text
    assert text.count("| die |") == 4


def test_the_saddle_escape_runs_beside_the_plain_descent(tmp_path, capsys):
    """``--saddle-escape off on``: each case with the option off and on, labelled, and
    their ratio; off is the default path (the same as a run without the option)."""
    mod = load_study("bench_speed")
    out = tmp_path / "rows.json"
    mod.main(["--sizes", "40", "--kinds", "cell", "--repeat", "1",
              "--saddle-escape", "off", "on", "--json", str(out)])
    text = capsys.readouterr().out
    rows = {r["code"]: r for r in json.loads(out.read_text())}
    assert sorted(rows) == ["this, escape off", "this, escape on"]
    assert rows["this, escape on"]["saddle_escape"] == "on"
    for r in rows.values():
        assert r["converged"] == r["increments"] + 1
    assert "cell 40: this, escape on / this, escape off solve time" in text
    mod.main(["--sizes", "40", "--kinds", "cell", "--repeat", "1", "--json", str(out)])
    plain = json.loads(out.read_text())[0]
    assert plain["code"] == "this"
    assert plain["iterations"] == rows["this, escape off"]["iterations"]
    assert plain["stress_yy_end"] == rows["this, escape off"]["stress_yy_end"]


def test_the_stages_of_a_fresh_process_add_up_to_no_more_than_its_wall_time(capsys):
    """``--stages``: the imports, the scene and two solves, each timed inside one fresh
    process; together they cannot take longer than the process that holds them, and the
    summary line is the imports plus the first solve's excess over the second."""
    mod = load_study("bench_speed")
    mod.main(["--stages", "--sizes", "40", "--kinds", "die", "--repeat", "1"])
    rows = {}
    for line in capsys.readouterr().out.splitlines()[2:]:
        name, value = [c.strip().strip("*") for c in line.strip("|").split("|")]
        rows[name] = float(value)
    solves = ("first solve", "second solve")
    assert rows["second solve"] > 0 and rows["first solve"] > 0
    assert "numpy and scipy.sparse" in rows and "multiscale_tow.micro" in rows
    imports = [v for k, v in rows.items() if k not in solves and k != "the scene"
               and not k.startswith(("the first solve less", "libraries", "the process"))]
    assert len(imports) >= 3 and all(v > 0 for v in imports)
    first = rows["first solve"] - rows["second solve"]
    summary = next(v for k, v in rows.items() if k.startswith("libraries"))
    assert abs(summary - (sum(imports) + first)) < 2e-3          # 3 decimals each
    inside = sum(imports) + rows["the scene"] + rows["first solve"] + rows["second solve"]
    assert inside <= rows["the process, start-up included"] + 1e-3
