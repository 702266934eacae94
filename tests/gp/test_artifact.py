"""GP artifact: round trip, typed errors for missing/corrupt/mismatched files."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from gpmpc.errors import ArtifactError, MissingInputError
from gpmpc.gp import GPDataset, fit_gp, load_gp
from gpmpc.gp.artifact import FORMAT, VERSION


def make_data(n=60, seed=0):
    rng = np.random.default_rng(seed)
    Z = rng.normal(size=(n, 3))
    Y = np.stack([np.sin(Z[:, 0]), Z[:, 1] * Z[:, 2]], axis=1) + 0.05 * rng.normal(size=(n, 2))
    return GPDataset(Z, Y, ["q", "qd", "u"], ["d1", "d2"])


@pytest.fixture(scope="module")
def models():
    ds = make_data()
    return {"svgp": fit_gp(ds, "svgp", num_inducing=7, iterations=30)[0], "exact": fit_gp(ds, "exact", iterations=5)[0]}


def rewrite(src: Path, dst: Path, *, meta_update=None, drop=None, replace=None) -> Path:
    """Copy an artifact with edits (meta keys, dropped or replaced arrays)."""
    with np.load(src, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    meta = json.loads(str(arrays["meta"][()]))
    for k, v in (meta_update or {}).items():
        if v is None:
            meta.pop(k)
        else:
            meta[k] = v
    arrays["meta"] = np.array(json.dumps(meta))
    for k in drop or ():
        arrays.pop(k)
    arrays.update(replace or {})
    np.savez(dst, **arrays)
    return dst


@pytest.mark.parametrize("method", ["svgp", "exact"])
def test_round_trip_identical(models, method, tmp_path):
    model = models[method]
    path = model.save(tmp_path / f"{method}.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{method}.npz"]  # no temporary left behind
    loaded = load_gp(path, expect_input_dim=3, expect_output_dim=2)
    assert type(loaded) is type(model) and loaded.method == method
    assert loaded.input_names == ["q", "qd", "u"] and loaded.output_names == ["d1", "d2"]
    assert loaded.metadata["method"] == method and loaded.metadata["seed"] == 0
    Z = np.random.default_rng(5).normal(size=(50, 3))
    for a, b in zip(model.predict(Z), loaded.predict(Z), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(model.noise_variance, loaded.noise_variance)
    z = Z[:1].T
    for a, b in zip(model.to_casadi()(z), loaded.to_casadi()(z), strict=True):
        np.testing.assert_array_equal(np.array(a), np.array(b))


def test_meta_is_self_describing(models, tmp_path):
    path = models["svgp"].save(tmp_path / "m.npz")
    with np.load(path, allow_pickle=False) as npz:
        meta = json.loads(str(npz["meta"][()]))
        assert npz["q_sqrt"].shape == (2, 7, 7) and npz["inducing"].shape == (2, 7, 3)
    assert meta["format"] == FORMAT and meta["version"] == VERSION and meta["method"] == "svgp"
    assert (meta["D"], meta["P"]) == (3, 2)
    assert set(meta["normalisation"]) == {"z_mean", "z_std", "y_mean", "y_std"}
    assert np.array(meta["hyperparameters"]["lengthscales"]).shape == (2, 3)
    assert meta["training"]["iterations"] == 30


def test_save_overwrites_atomically(models, tmp_path):
    path = tmp_path / "sub" / "gp.npz"
    models["exact"].save(path)
    models["svgp"].save(path)
    assert load_gp(path).method == "svgp"
    assert [p.name for p in path.parent.iterdir()] == ["gp.npz"]


def test_missing_file(tmp_path):
    with pytest.raises(MissingInputError) as exc:
        load_gp(tmp_path / "nope.npz", producer="gpmpc train experiment=x")
    assert "gpmpc train experiment=x" in exc.value.fix


def test_corrupted_file(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"this is not a zip archive")
    with pytest.raises(ArtifactError, match="not a readable"):
        load_gp(bad)
    np.savez(tmp_path / "nometa.npz", x=np.zeros(3))
    with pytest.raises(ArtifactError, match="missing key 'meta'"):
        load_gp(tmp_path / "nometa.npz")
    np.savez(tmp_path / "badjson.npz", meta=np.array("{not json"))
    with pytest.raises(ArtifactError, match="not valid JSON"):
        load_gp(tmp_path / "badjson.npz")


@pytest.mark.parametrize(
    "edit, match",
    [
        ({"meta_update": {"format": "other"}}, "format"),
        ({"meta_update": {"version": 2}}, "version 2"),
        ({"meta_update": {"method": "fitc9"}}, "unknown GP method"),
        ({"meta_update": {"D": None}}, "missing key 'D'"),
        ({"meta_update": {"settings": None}}, "missing key 'settings'"),
        ({"meta_update": {"input_names": ["a"]}}, "inconsistent dims"),
        ({"drop": ["q_mu"]}, "missing array 'q_mu'"),
        ({"drop": ["raw_lengthscale"]}, "missing array 'raw_lengthscale'"),
        ({"replace": {"q_sqrt": np.zeros((2, 6, 6))}}, r"'q_sqrt' has shape \(2, 6, 6\), expected \(2, 7, 7\)"),
        ({"replace": {"z_std": np.zeros(3)}}, "stds"),
        ({"replace": {"q_mu": np.full((2, 7), np.nan)}}, "non-finite"),
        ({"replace": {"q_mu": np.zeros((2, 7), dtype=np.float32)}}, "dtype"),
    ],
)
def test_malformed_artifacts(models, tmp_path, edit, match):
    src = models["svgp"].save(tmp_path / "ok.npz")
    with pytest.raises(ArtifactError, match=match) as exc:
        load_gp(rewrite(src, tmp_path / "edited.npz", **edit))
    assert exc.value.fix


def test_exact_wrong_training_shape(models, tmp_path):
    src = models["exact"].save(tmp_path / "ok.npz")
    bad = rewrite(src, tmp_path / "e.npz", replace={"train_Y": np.zeros((60, 3))})
    with pytest.raises(ArtifactError, match=r"'train_Y' has shape \(60, 3\), expected \(60, 2\)"):
        load_gp(bad)


def test_expected_dims(models, tmp_path):
    path = models["svgp"].save(tmp_path / "m.npz")
    with pytest.raises(ArtifactError, match="input dimension is 3") as exc:
        load_gp(path, expect_input_dim=6)
    assert "re-train" in exc.value.fix
    with pytest.raises(ArtifactError, match="output dimension is 2"):
        load_gp(path, expect_output_dim=3)


def _tracemalloc_peak(fn) -> int:
    import tracemalloc

    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_unknown_members_are_never_read(models, tmp_path):
    """A small archive that inflates to 200 MB in a member the format does not define loads in bounded memory."""
    import zipfile

    path = models["svgp"].save(tmp_path / "m.npz")
    with zipfile.ZipFile(path, "a", compression=zipfile.ZIP_DEFLATED) as zf:
        with zf.open("junk.npy", "w", force_zip64=True) as fh:
            np.lib.format.write_array(fh, np.zeros(25_000_000))
    assert path.stat().st_size < 2_000_000
    peak = _tracemalloc_peak(lambda: load_gp(path))
    assert peak < 20_000_000, peak


def test_a_member_larger_than_its_shape_needs_is_refused(models, tmp_path):
    src = models["svgp"].save(tmp_path / "m.npz")
    with np.load(src) as z:
        M = z["q_mu"].shape[1]
    big = rewrite(src, tmp_path / "big.npz", replace={"q_mu": np.zeros((2, M, 1000))})
    with pytest.raises(ArtifactError, match="member 'q_mu' holds .* bytes, more than"):
        load_gp(big)
    huge = rewrite(
        src, tmp_path / "huge.npz", meta_update={"settings": {"num_inducing": 10**6, "noise_std_floor": 1e-4}}
    )
    with pytest.raises(ArtifactError, match="meta declares arrays of"):
        load_gp(huge)


@pytest.mark.parametrize("shape", [(10**12,), (3 * 10**9,), (7,)])
def test_a_header_that_claims_more_than_its_bytes_is_refused_before_allocating(models, tmp_path, shape):
    """A member whose .npy header declares a huge shape over the real few bytes: refused from the header, in bounded
    memory (np.load would first allocate what the header claims: 7 TiB for the first)."""
    import zipfile

    src = models["svgp"].save(tmp_path / "m.npz")
    bad = tmp_path / "bad.npz"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "z_mean.npy":
                body = io.BytesIO()
                np.lib.format.write_array_header_1_0(body, {"descr": "<f8", "fortran_order": False, "shape": shape})
                arr = np.load(io.BytesIO(data))
                data = body.getvalue() + arr.tobytes()[: 8 * min(arr.size, shape[0] - 1)]
            zout.writestr(item, data)
    errors: list[ArtifactError] = []

    def load() -> None:
        try:
            load_gp(bad)
        except ArtifactError as err:
            errors.append(err)

    assert _tracemalloc_peak(load) < 20_000_000
    assert errors and "member 'z_mean' is not a readable array (its header declares shape" in str(errors[0])
