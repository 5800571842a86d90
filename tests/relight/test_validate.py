"""Leave-one-light-out errors of the fixed-distance methods, and auto's reference chosen by them."""

import numpy as np
import pytest
from capture import make_capture

import vidcomp as vc
from vidcomp.cli import main
from vidcomp.pipeline import Compositor, import_dataset
from vidcomp.relight.rbf import rbf_model
from vidcomp.relight.validate import method_errors
from conftest import SAMPLE


@pytest.fixture(scope="module")
def noisy(tmp_path_factory):
    root = tmp_path_factory.mktemp("noisy")
    make_capture(root / "cap", noise=0.02)
    import_dataset(root / "cap", root / "ds")
    return root / "ds"


def test_errors_rank_the_methods_on_a_noisy_capture(noisy):
    ds = vc.load_dataset(noisy)
    e = method_errors(ds)
    # the made capture's 31 lights: the centre and the inner ring are surrounded by their rings
    assert e.lights >= 7 and e.pixels > 100
    assert e.errors["rbf"] < e.errors["barycentric"] < e.errors["nearest"], e
    assert e.best() == "rbf" and method_errors(ds) is e  # cached
    assert "rbf" in e.describe() and "leave-one-light-out" in e.describe()


def test_auto_takes_the_most_accurate_method_as_reference(noisy):
    ds = vc.load_dataset(noisy)
    _, info = vc.relight(ds, [vc.DirectionalLight([0.1, -0.2, -0.97], 1.0)], return_info=True)
    assert any("measured against rbf" in n for n in info.notes), info.notes
    # a tolerance of 0 leaves the reference itself
    _, info = vc.relight(ds, [vc.DirectionalLight([0.1, -0.2, -0.97], 1.0)], tolerance=0.0, return_info=True)
    assert info.method == "rbf"


def test_explain_reports_the_errors_and_the_parameters(noisy, tmp_path, capsys):
    (tmp_path / "l.json").write_text('{"lights": [{"type": "directional", "direction": [0.1, -0.2, -0.97]}]}')
    assert main(["relight", str(noisy), "--lights", str(tmp_path / "l.json"), "-o", str(tmp_path / "o.exr"),
                 "--explain"]) == 0
    err = capsys.readouterr().err
    assert "leave-one-light-out on" in err and "rbf: k=" in err
    (tmp_path / "p.json").write_text('{"lights": [{"type": "point", "position": [0.1, -0.2, 0.5]}]}')
    assert main(["relight", str(noisy), "--lights", str(tmp_path / "p.json"), "-o", str(tmp_path / "o.exr")]) == 2
    err = capsys.readouterr().err
    assert "p.json" in err and "point light" in err and len(err.strip().splitlines()) == 1


def test_background_interpolates_with_the_objects_parameters():
    ds = vc.load_dataset(SAMPLE / "dataset")
    comp = Compositor(ds, vc.load_dataset(ds.background), method="rbf")
    comp.relit([vc.PointLight([0.1, -0.3, 0.6], 1.0)])
    assert rbf_model(comp.bg).params == rbf_model(ds).params
    assert np.isfinite(rbf_model(ds).params.cv_error)
