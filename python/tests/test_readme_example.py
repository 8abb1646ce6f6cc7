"""README "From Python"'s example, run as it is written (on a 4-frame
sequence, matplotlib replaced by a recorder), against `gsgtrack eval`."""

import contextlib
import io
import json
import re
import sys
import types
from pathlib import Path

import pytest

from conftest import MUSTARD, REPO, cli


def readme_example():
    text = (REPO / "README.md").read_text()
    section = text.split("## From Python", 1)[1]
    m = re.search(r"```python\n(.*?)```", section, re.S)
    assert m, "README's From Python section has no python block"
    return m.group(1)


def test_readme_example_runs_and_matches_eval(gsgtrack_bin, tmp_path, monkeypatch):
    code = readme_example()
    assert len(code.strip().splitlines()) <= 15
    cli(gsgtrack_bin, "synth", "--object", MUSTARD, "--frames", 4, "--out", tmp_path / "seq")
    (tmp_path / "configs").symlink_to(REPO / "configs")
    plotted = []
    plt = types.ModuleType("matplotlib.pyplot")
    plt.plot = lambda y, *a, **k: plotted.append(list(y))
    plt.xlabel = plt.ylabel = lambda *a, **k: None
    plt.savefig = lambda path, *a, **k: plotted.append(path)
    mpl = types.ModuleType("matplotlib")
    mpl.pyplot = plt
    monkeypatch.setitem(sys.modules, "matplotlib", mpl)
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", plt)
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {"__name__": "__main__"})
    m = re.fullmatch(r"4 frames: rotation error mean ([\d.]+), max ([\d.]+) deg\n", out.getvalue())
    assert m, out.getvalue()
    assert len(plotted[0]) == 4 and plotted[1] == "rotation_error.png"
    # The same figures as the CLI's run and eval on the same sequence.
    cli(gsgtrack_bin, "run", "--quiet", "--config", REPO / "configs" / "demo.toml",
        "--seq", tmp_path / "seq", "--out", tmp_path / "run")
    e = json.loads(cli(gsgtrack_bin, "eval", "--json", "--pred", tmp_path / "run", "--gt",
                       tmp_path / "seq", "--out", tmp_path / "report").stdout)
    assert float(m.group(1)) == pytest.approx(e["mean_rotation_error_deg"], abs=0.006)
    assert float(m.group(2)) == pytest.approx(e["max_rotation_error_deg"], abs=0.006)
