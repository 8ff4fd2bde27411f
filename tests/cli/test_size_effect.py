"""decks/size_effect.py (`make -C decks bending`): Bazant's fit over run folders' summaries."""

import importlib.util
import math
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _script():
    spec = importlib.util.spec_from_file_location("size_effect", ROOT / "decks" / "size_effect.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _run(folder: Path, d: float, sigma: float, alpha: float = 1 / 3) -> Path:
    folder.mkdir()
    (folder / "summary.toml").write_text(
        f"[result]\ndepth_m = {d!r}\nnominal_strength_Pa = {sigma!r}\npeak_load_N = 1.0\n"
        f"notch_depth_m = {alpha * d!r}\nstop_reason = \"test\"\n")
    (folder / "deck.resolved.toml").write_text("[material]\nyoung_modulus = 30e9\n")
    return folder


def test_the_fit_of_similar_beams_and_its_figure(tmp_path, capsys):
    se = _script()
    bft, d0 = 6e6, 0.03
    runs = [_run(tmp_path / f"b{k}", d, bft / math.sqrt(1 + d / d0))
            for k, d in enumerate((0.01, 0.02, 0.04))]
    fig = tmp_path / "se.png"
    pytest.importorskip("matplotlib")
    assert se.main(["--ft", "5e6", "--figure", str(fig)] + [str(r) for r in runs]) == 0
    out = capsys.readouterr().out
    assert "B f_t = 6 MPa" in out and "B = 1.2" in out and "d_0 = 30 mm" in out
    assert "R^2 = 1.000" in out and fig.stat().st_size > 1000


def test_beams_that_are_not_similar_are_refused(tmp_path, capsys):
    se = _script()
    runs = [_run(tmp_path / "a", 0.01, 5e6), _run(tmp_path / "b", 0.02, 4e6, alpha=0.5)]
    assert se.main([str(r) for r in runs]) == 2
    assert "not similar" in capsys.readouterr().err
