import runpy
from pathlib import Path

import matplotlib.pyplot as plt
import pytest

ROOT = Path(__file__).resolve().parents[1]
# the rendezvous examples run the optimiser for minutes: 07 and 09 run in their quick modes in
# test_rendezvous_table1, where they share the compiled search
SCRIPTS = sorted(p.name for p in (ROOT / "examples").glob("[01][0-9]_*.py") if p.name[:2] not in ("07", "09"))


@pytest.mark.parametrize("script", SCRIPTS)
def test_examples_run(script, tmp_path, monkeypatch):
    # in this process, as `python examples/SCRIPT OUT` would run it: the compiled programs are shared
    monkeypatch.setattr("sys.argv", [str(ROOT / "examples" / script), str(tmp_path)])
    try:
        runpy.run_path(str(ROOT / "examples" / script), run_name="__main__")
    finally:
        plt.close("all")
    assert list(tmp_path.glob("*.png"))
