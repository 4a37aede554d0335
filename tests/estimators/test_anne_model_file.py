"""Every entry of an ANNE model file is checked when it is loaded: a NaN weight, x_std = 0,
stride = 0 or an absurd size is one ModelFileError naming the file and the entry, not a run whose
every estimate is NaN."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stiffcli.errors import ModelFileError
from stiffcli.estimators.anne import AnneModel
from tests.anne_models import tiny_anne_model
from tests.cli_helpers import invoke, one_line_error

torch = pytest.importorskip("torch")

REPO = Path(__file__).resolve().parents[2]
LOG = REPO / "sample_logs" / "matched_ks1000.csv"


def _edited(tmp_path: Path, edit) -> Path:
    """A model file of ``tiny_anne_model`` (4 lags, 3 hidden neurons, stride 2, K_T 400, 800, 1600)
    whose metadata and tensors ``edit(meta, tensors)`` changed, written by torch.save."""
    good = tmp_path / "good.pt"
    tiny_anne_model(seed=4).save(good)
    data = torch.load(good, weights_only=True)
    meta, tensors = json.loads(data["meta"]), data["tensors"]
    edit(meta, tensors)
    path = tmp_path / "edited.pt"
    torch.save({"meta": json.dumps(meta), "tensors": tensors}, path)
    return path


def _set_meta(key: str, value: Any):
    def edit(meta, tensors):
        meta[key] = value

    return edit


def _set_net(key: str, value: Any, j: int = 0):
    def edit(meta, tensors):
        meta["networks"][j][key] = value

    return edit


def _set_tensor(key: str, change, j: int = 0):
    def edit(meta, tensors):
        tensors[f"{j}.{key}"] = change(tensors[f"{j}.{key}"].clone())

    return edit


def _entry(t, index, value):
    t[index] = value
    return t


NAN = float("nan")
CASES = {
    # the file's own fields
    "stride 0": (_set_meta("stride", 0), "stride must be a whole number in [1, 10000], got 0"),
    "stride -2": (_set_meta("stride", -2), "stride must be a whole number in [1, 10000], got -2"),
    "stride 1.5": (_set_meta("stride", 1.5), "stride must be a whole number in [1, 10000], got 1.5"),
    "stride text": (_set_meta("stride", "2"), "stride must be a whole number in [1, 10000], got '2'"),
    "stride huge": (_set_meta("stride", 10**12), "stride must be a whole number in [1, 10000]"),
    "lags_y 0": (_set_meta("lags_y", 0), "lags_y must be a whole number in [1, 1000], got 0"),
    "lags_u huge": (_set_meta("lags_u", 10**6), "lags_u must be a whole number in [1, 1000]"),
    "lags_u true": (_set_meta("lags_u", True), "lags_u must be a whole number in [1, 1000], got True"),
    "representation": (_set_meta("representation", "raw"), "must be 'scaled', 'means', 'diff' or 'thesis', got 'raw'"),
    "thesis stride": (_set_meta("representation", "thesis"), "the thesis representation takes stride 1, got 2"),
    "k_s_range nan": (_set_meta("k_s_range", [NAN, 5.0]), "k_s_range must be two stiffnesses"),
    "k_s_range order": (_set_meta("k_s_range", [900.0, 100.0]), "k_s_range must be two stiffnesses"),
    "k_s_range text": (_set_meta("k_s_range", "100-900"), "k_s_range must be two stiffnesses"),
    "no networks": (_set_meta("networks", []), "the model has no networks"),
    "info": (_set_meta("info", ["a"]), "info must be a table"),
    "version": (_set_meta("version", "one"), "version must be a whole number"),
    # a network's numbers
    "K_T nan": (_set_net("k_t", NAN), "network 0: K_T must be a stiffness in (0, 1e+09] N/m, got nan"),
    "K_T negative": (_set_net("k_t", -400.0), "network 0: K_T must be a stiffness in (0, 1e+09] N/m, got -400"),
    "K_T twice": (_set_net("k_t", 800.0), "two networks for K_T = 800 N/m"),
    "member text": (_set_net("member", "1"), "network 0: member must be a whole number in [0, 99], got '1'"),
    "member twice": (
        lambda meta, tensors: [n.update(k_t=400.0, member=1) for n in meta["networks"][:2]],
        "two networks for K_T = 400 N/m (member 1)",
    ),
    "members uneven": (
        lambda meta, tensors: meta["networks"][1].update(k_t=400.0, member=1),
        "every K_T must have as many networks: 2 for K_T = 400 N/m, 1 for K_T = 1600 N/m",
    ),
    "y_std 0": (_set_net("y_std", 0.0), "network 0 (K_T = 400 N/m): y_std must be a positive finite number, got 0"),
    "y_std nan": (_set_net("y_std", NAN), "network 0 (K_T = 400 N/m): y_std must be a positive finite number"),
    "y_mean inf": (_set_net("y_mean", float("inf")), "network 0 (K_T = 400 N/m): y_mean must be a finite number"),
    "b2 nan": (_set_net("b2", NAN), "network 0 (K_T = 400 N/m): b2 must be a finite number, got nan"),
    "b2 text": (_set_net("b2", "0.1"), "network 0 (K_T = 400 N/m): b2 must be a finite number, got '0.1'"),
    # a network's arrays
    "W1 nan": (_set_tensor("W1", lambda t: _entry(t, (1, 2), NAN)), "network 0 (K_T = 400 N/m): W1 holds 1 NaN"),
    "b1 inf": (_set_tensor("b1", lambda t: _entry(t, 0, float("inf"))), "network 0 (K_T = 400 N/m): b1 holds 1 NaN"),
    "W2 nan": (_set_tensor("W2", lambda t: t * NAN, j=2), "network 2 (K_T = 1600 N/m): W2 holds 3 NaN"),
    "x_mean nan": (_set_tensor("x_mean", lambda t: _entry(t, 7, NAN)), "x_mean holds 1 NaN"),
    "x_std 0": (_set_tensor("x_std", lambda t: t * 0), "network 0 (K_T = 400 N/m): x_std must be positive, got 0"),
    "x_std <0": (_set_tensor("x_std", lambda t: _entry(t, 3, -1.0)), "x_std must be positive, got -1 at input 3"),
    "x_std nan": (_set_tensor("x_std", lambda t: _entry(t, 3, NAN)), "x_std holds 1 NaN"),
    "x_std short": (_set_tensor("x_std", lambda t: t[:5]), "x_std has shape (5,); expected (8,)"),
    "x_mean 2-D": (_set_tensor("x_mean", lambda t: t.reshape(2, 4)), "x_mean has shape (2, 4); expected (8,)"),
    "W1 inputs": (_set_tensor("W1", lambda t: t[:, :7]), "W1 has shape (3, 7); expected (hidden, 8)"),
    "b1 short": (_set_tensor("b1", lambda t: t[:2]), "b1 has shape (2,); expected (3,)"),
    "W2 long": (_set_tensor("W2", lambda t: torch.cat([t, t])), "W2 has shape (6,); expected (3,)"),
    "W1 float32": (_set_tensor("W1", lambda t: t.float()), "network 0 (K_T = 400 N/m): W1 is not a float64 tensor"),
    "W1 missing": (lambda meta, tensors: tensors.pop("1.W1"), "network 1 (K_T = 800 N/m): W1 is missing"),
    "hidden huge": (
        _set_tensor("W1", lambda t: torch.zeros(10001, 8, dtype=torch.float64)),
        "network 0 (K_T = 400 N/m): a hidden layer of 10001 neurons, more than the 10000 allowed",
    ),
    "output huge": (
        _set_tensor("W2", lambda t: t * 1e300),
        "network 0 (K_T = 400 N/m) can output up to",
    ),
    "tiny x_std": (
        _set_tensor("x_std", lambda t: _entry(t, 0, 1e-320)),
        "network 0 (K_T = 400 N/m): W1 / x_std overflows",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_bad_entry_is_one_error_naming_the_file_and_the_entry(tmp_path, case):
    edit, message = CASES[case]
    path = _edited(tmp_path, edit)
    with pytest.raises(ModelFileError) as caught:
        AnneModel.load(path)
    assert str(caught.value).startswith(f"{path}: "), str(caught.value)
    assert message in str(caught.value), str(caught.value)


def test_too_many_networks_are_refused(tmp_path):
    def edit(meta, tensors):
        first = meta["networks"][0]
        for j in range(3, 1001):
            meta["networks"].append({**first, "k_t": 10.0 + j})
            for key in ("W1", "b1", "W2", "x_mean", "x_std"):
                tensors[f"{j}.{key}"] = tensors[f"0.{key}"]

    with pytest.raises(ModelFileError, match="the model has 1001 networks, more than the 1000 allowed"):
        AnneModel.load(_edited(tmp_path, edit))


def test_an_unedited_file_loads(tmp_path):
    path = _edited(tmp_path, lambda meta, tensors: None)
    assert AnneModel.load(path).k_t.tolist() == [400.0, 800.0, 1600.0]


@pytest.mark.parametrize("case", ["W1 nan", "x_std 0", "stride 0"])
def test_estimate_with_such_a_model_is_one_error_line_and_writes_nothing(tmp_path, case):
    path = _edited(tmp_path, CASES[case][0])
    out = tmp_path / "out"
    one_line_error(invoke("estimate", LOG, "-e", "anne", "--model", path, "-o", out), str(path), CASES[case][1])
    assert not out.exists()


def test_the_library_refuses_such_a_model_too():
    model = tiny_anne_model()
    with pytest.raises(ModelFileError, match="stride must be a whole number"):
        AnneModel(networks=model.networks, lags_y=4, lags_u=4, stride=0)
    bad = model.networks[0].__class__(**{**model.networks[0].__dict__, "x_std": np.zeros(8)})
    with pytest.raises(ModelFileError, match="x_std must be positive"):
        AnneModel(networks=(bad,), lags_y=4, lags_u=4, stride=2)


def test_a_version_1_file_one_network_per_k_t_still_loads(tmp_path):
    """Files written before banks had members carry no member numbers and version 1."""

    def version_1(meta, tensors):
        meta["version"] = 1
        for n in meta["networks"]:
            n.pop("member")

    model = AnneModel.load(_edited(tmp_path, version_1))
    assert model.members == 1 and [n.member for n in model.networks] == [0, 0, 0]
    X = np.random.default_rng(0).normal(size=(20, 8))
    for a, b in zip(tiny_anne_model(seed=4).networks, model.networks, strict=True):
        assert np.array_equal(a.predict(X), b.predict(X))
