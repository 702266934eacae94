"""Versioned, self-describing GP artifact (.npz): a JSON ``meta`` entry plus named float64 arrays.

meta = {"format": "gpmpc-gp", "version": 1, "method", "D", "P", "input_names", "output_names",
        "normalisation": {z_mean, z_std, y_mean, y_std}, "hyperparameters": {summary, original units},
        "settings": {method settings + noise_std_floor}, "training": {training metadata}}
Arrays: z_mean, z_std (D,), y_mean, y_std (P,), raw_lengthscale (P, D), raw_signal_var, raw_noise_std (P,),
lengthscale (P, D), signal_var, noise_var (P,) (constrained, original units, informative) and the
method arrays (exact: train_Z (N, D), train_Y (N, P); svgp: inducing (P, M, D), q_mu (P, M),
q_sqrt (P, M, M); fitc, vfe: inducing (P, M, D), train_Z (N, D), train_Y (N, P)).
The raw arrays are authoritative; loading reproduces predictions bit for bit. Loading reads only the members
the format defines (``meta``, then each expected array), each after checking its size in the archive against what
its shape needs (``meta`` at most :data:`MAX_META_BYTES`, the whole model at most :data:`MAX_MODEL_BYTES`), so that a
crafted or foreign archive cannot make the loader inflate arbitrary data.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from pathlib import Path

import numpy as np

from gpmpc.atomic import atomic_path
from gpmpc.errors import ArtifactError, ConfigError, MissingInputError
from gpmpc.gp.base import GPModel, method_class, registered_methods
from gpmpc.gp.dataset import Standardisation

FORMAT = "gpmpc-gp"
VERSION = 1
MAX_META_BYTES = 1 << 20  #: size limit of the JSON meta member [bytes]
MAX_MODEL_BYTES = 1 << 31  #: size limit of all arrays a model's meta declares [bytes]
_NPY_HEADER = 4096  #: room for the .npy header of one member [bytes]
RETRAIN_FIX = "re-train the GP (`gpmpc train ...`) to re-create the artifact with this gpmpc version"


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def build_meta(model: GPModel) -> dict:
    """The ``meta`` dictionary written by :func:`save_gp`."""
    return {
        "format": FORMAT,
        "version": VERSION,
        "method": model.method,
        "D": model.input_dim,
        "P": model.output_dim,
        "input_names": model.input_names,
        "output_names": model.output_names,
        "normalisation": model.standardisation.to_meta(),
        "hyperparameters": model.hyperparameter_summary(),
        "settings": {**model.method_settings(), "noise_std_floor": model.noise_std_floor},
        "training": model.metadata,
    }


def save_gp(model: GPModel, path: str | Path) -> Path:
    """Atomically write ``model`` to ``path`` (temporary file in the same directory, then os.replace)."""
    path = Path(path)
    try:
        meta = json.dumps(build_meta(model), default=_json_default)
    except (TypeError, ValueError) as exc:
        raise ConfigError(
            "gp.metadata",
            f"model metadata is not JSON-serialisable: {exc}",
            "store only numbers, strings, lists and dicts in model.metadata",
        ) from exc
    arrays = {**model.common_arrays(), **model.method_arrays()}
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, meta=np.array(meta), **{k: np.asarray(v, dtype=np.float64) for k, v in arrays.items()})
    return path


def _common_shapes(D: int, P: int) -> dict[str, tuple[int, ...]]:
    return {
        "z_mean": (D,),
        "z_std": (D,),
        "y_mean": (P,),
        "y_std": (P,),
        "raw_lengthscale": (P, D),
        "raw_signal_var": (P,),
        "raw_noise_std": (P,),
        "lengthscale": (P, D),
        "signal_var": (P,),
        "noise_var": (P,),
    }


def _member(path: Path, zf: zipfile.ZipFile, name: str, limit: int, missing: str = "") -> np.ndarray:
    """One .npy member of the archive, refused when its stored size exceeds ``limit`` bytes."""
    try:
        info = zf.getinfo(f"{name}.npy")
    except KeyError:
        raise ArtifactError(path, missing or f"missing key '{name}'", RETRAIN_FIX) from None
    if info.file_size > limit:
        raise ArtifactError(
            path, f"member '{name}' holds {info.file_size} bytes, more than the {limit} its format allows", RETRAIN_FIX
        )
    with zf.open(info) as fh:
        data = fh.read(limit + 1)
    try:
        _check_npy_header(data)  # before np.load allocates what the header claims
        return np.load(io.BytesIO(data), allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise ArtifactError(path, f"member '{name}' is not a readable array ({exc})", RETRAIN_FIX) from exc


def _check_npy_header(data: bytes) -> None:
    """ValueError when the .npy header of ``data`` declares more array bytes than follow it, or an object dtype."""
    fh = io.BytesIO(data)
    version = np.lib.format.read_magic(fh)
    read_header = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}.get(
        version
    )
    if read_header is None:
        raise ValueError(f"unsupported .npy format version {version}")
    shape, _, dtype = read_header(fh)
    if dtype.hasobject:
        raise ValueError("an object array (pickled Python objects are never loaded)")
    declared = math.prod(shape) * dtype.itemsize
    if declared > len(data) - fh.tell():
        raise ValueError(f"its header declares shape {shape} ({declared} bytes) but {len(data) - fh.tell()} follow")


def _open(path: Path) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile, ValueError, EOFError) as exc:
        raise ArtifactError(path, f"not a readable .npz archive ({type(exc).__name__}: {exc})", RETRAIN_FIX) from exc


def _read_meta(path: Path) -> dict:
    with _open(path) as zf:
        raw = _member(path, zf, "meta", MAX_META_BYTES)
    try:
        meta = json.loads(str(raw[()]))
    except (ValueError, TypeError, IndexError) as exc:
        raise ArtifactError(path, f"key 'meta' is not valid JSON ({exc})", RETRAIN_FIX) from exc
    if not isinstance(meta, dict):
        raise ArtifactError(path, "key 'meta' is not a JSON object", RETRAIN_FIX)
    return meta


def _read_arrays(path: Path, shapes: dict[str, tuple[int, ...]]) -> dict[str, np.ndarray]:
    """The members named in ``shapes`` (nothing else), each at most the size its float64 shape needs."""
    need = {k: 8 * math.prod(s) for k, s in shapes.items()}
    if any(any(d < 0 for d in s) for s in shapes.values()) or sum(need.values()) > MAX_MODEL_BYTES:
        raise ArtifactError(
            path, f"meta declares arrays of {sum(need.values())} bytes (limit {MAX_MODEL_BYTES})", RETRAIN_FIX
        )
    with _open(path) as zf:
        return {
            k: _member(path, zf, k, need[k] + _NPY_HEADER, f"missing array '{k}' (expected shape {shapes[k]})")
            for k in shapes
        }


def _meta_field(path: Path, meta: dict, key: str, kind: type | tuple[type, ...]):
    if key not in meta:
        raise ArtifactError(path, f"meta is missing key '{key}'", RETRAIN_FIX)
    val = meta[key]
    if not isinstance(val, kind) or isinstance(val, bool):
        raise ArtifactError(path, f"meta key '{key}' has type {type(val).__name__}", RETRAIN_FIX)
    return val


def load_gp(
    path: str | Path,
    *,
    expect_input_dim: int | None = None,
    expect_output_dim: int | None = None,
    producer: str = "gpmpc train",
) -> GPModel:
    """Load a GP artifact written by :func:`save_gp`, dispatching on ``meta["method"]``.

    Raises MissingInputError (file absent; ``producer`` names the command that writes it) or
    ArtifactError (unreadable file, wrong format/version, missing key, wrong array shape or dtype,
    non-finite values, or D/P different from ``expect_input_dim``/``expect_output_dim``).
    """
    path = Path(path)
    if path.is_dir():
        raise ArtifactError(path, "is a folder, not a GP artifact", "remove or rename it, then re-train")
    if not path.is_file():
        raise MissingInputError(path, producer)
    meta = _read_meta(path)
    if meta.get("format") != FORMAT:
        raise ArtifactError(
            path,
            f"meta format is {meta.get('format')!r}, expected {FORMAT!r}",
            "point gp paths at a GP artifact written by gpmpc",
        )
    if meta.get("version") != VERSION:
        raise ArtifactError(
            path, f"format version {meta.get('version')!r}, this gpmpc reads version {VERSION}", RETRAIN_FIX
        )
    method = _meta_field(path, meta, "method", str)
    cls = method_class(method)
    if cls is None:
        raise ArtifactError(path, f"unknown GP method {method!r} (known: {registered_methods()})", RETRAIN_FIX)
    D = _meta_field(path, meta, "D", int)
    P = _meta_field(path, meta, "P", int)
    in_names = _meta_field(path, meta, "input_names", list)
    out_names = _meta_field(path, meta, "output_names", list)
    settings = _meta_field(path, meta, "settings", dict)
    if D < 1 or P < 1 or len(in_names) != D or len(out_names) != P:
        raise ArtifactError(
            path,
            f"inconsistent dims D={D}, P={P} with {len(in_names)} input and {len(out_names)} output names",
            RETRAIN_FIX,
        )
    if expect_input_dim is not None and D != expect_input_dim:
        raise ArtifactError(
            path,
            f"GP input dimension is {D} ({in_names}) but {expect_input_dim} expected",
            "re-train the GP for this robot/configuration or point to the matching artifact",
        )
    if expect_output_dim is not None and P != expect_output_dim:
        raise ArtifactError(
            path,
            f"GP output dimension is {P} ({out_names}) but {expect_output_dim} expected",
            "re-train the GP for this robot/configuration or point to the matching artifact",
        )
    try:
        shapes = {**_common_shapes(D, P), **cls.method_array_shapes(D, P, settings)}
        floor = float(settings["noise_std_floor"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ArtifactError(path, f"meta 'settings' is missing or has a bad entry {exc}", RETRAIN_FIX) from exc
    arrays = _read_arrays(path, shapes)
    for key, shape in shapes.items():
        arr = arrays[key]
        if arr.dtype != np.float64:
            raise ArtifactError(path, f"array '{key}' has dtype {arr.dtype}, expected float64", RETRAIN_FIX)
        if arr.shape != shape:
            raise ArtifactError(path, f"array '{key}' has shape {arr.shape}, expected {shape}", RETRAIN_FIX)
        if not np.all(np.isfinite(arr)):
            raise ArtifactError(path, f"array '{key}' contains non-finite values", RETRAIN_FIX)
    if np.any(arrays["z_std"] <= 0) or np.any(arrays["y_std"] <= 0) or not floor > 0:
        raise ArtifactError(path, "normalisation stds and noise_std_floor must be > 0", RETRAIN_FIX)
    common = {
        "standardisation": Standardisation(arrays["z_mean"], arrays["z_std"], arrays["y_mean"], arrays["y_std"]),
        "raw_lengthscale": arrays["raw_lengthscale"],
        "raw_signal_var": arrays["raw_signal_var"],
        "raw_noise_std": arrays["raw_noise_std"],
        "noise_std_floor": floor,
        "input_names": [str(n) for n in in_names],
        "output_names": [str(n) for n in out_names],
        "metadata": meta.get("training", {}),
    }
    try:
        return cls.from_arrays(arrays, settings, common)
    except (ConfigError, KeyError, ValueError) as exc:
        raise ArtifactError(path, f"cannot rebuild the {method} model: {exc}", RETRAIN_FIX) from exc
