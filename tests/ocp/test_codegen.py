"""Code generation: generated C equals the CasADi VM, the cache is reused and rebuilt on change,
VM fallback without a compiler."""

from __future__ import annotations

import logging
import shutil

import casadi as ca
import numpy as np
import pytest

from gpmpc.errors import ConfigError
from gpmpc.ocp.build_cache import native_target
from gpmpc.ocp.codegen import cache_key, codegen_settings, compile_function, unit_layout
from gpmpc.ocp.rti import RTISolver
from tests.ocp.test_rti import REF, TIGHT, X0, casadi_margins, make_ocp, pendulum

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


def _cg(tmp_path, **over) -> dict:
    return {"enabled": True, "cache_dir": str(tmp_path / "cg"), **over}


@pytest.mark.parametrize("margins", [False, True])
def test_generated_equals_vm(tmp_path, margins):
    hook = casadi_margins() if margins else None
    vm, gen = RTISolver(make_ocp(hook), TIGHT), RTISolver(make_ocp(hook), TIGHT, codegen=_cg(tmp_path))
    assert gen.compiled and not vm.compiled and gen.compile_s > 0.0
    rng = np.random.default_rng(0)
    for s in (vm, gen):
        s.reset(X0)
    for _ in range(3):
        xb, ub = rng.normal(size=(11, 2)), rng.normal(size=(10, 1))
        outs = []
        for s in (vm, gen):
            s._xb[:], s._ub[:] = xb, ub
            (s._fused or s._lin)()
            outs.append((s._linbuf.copy(), s._margins.copy()))
        np.testing.assert_allclose(outs[1][0], outs[0][0], rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(outs[1][1], outs[0][1], rtol=1e-13, atol=1e-13)
    for s in (vm, gen):
        s.reset(X0)
        s.solve_sqp(X0, REF, max_iter=50, tol=1e-10)
    np.testing.assert_allclose(gen.solution[1], vm.solution[1], atol=1e-9)


def test_cache_reused_and_rebuilt_on_change(tmp_path):
    cfg = _cg(tmp_path)
    first = RTISolver(make_ocp(), codegen=cfg)
    libs = sorted((tmp_path / "cg").glob("*.so"))
    assert len(libs) == 1 and first.compile_s > 0.0
    mtime = libs[0].stat().st_mtime_ns
    second = RTISolver(make_ocp(), codegen=cfg)  # same OCP: no recompilation
    assert second.compiled and second.compile_s == 0.0
    assert sorted((tmp_path / "cg").glob("*.so")) == libs and libs[0].stat().st_mtime_ns == mtime
    third = RTISolver(make_ocp(F=pendulum(ts=0.05)), codegen=cfg)  # changed dynamics: rebuild
    assert third.compile_s > 0.0 and len(list((tmp_path / "cg").glob("*.so"))) == 2
    RTISolver(make_ocp(), codegen=_cg(tmp_path, flags=["-O1"]))  # changed flags: rebuild
    assert len(list((tmp_path / "cg").glob("*.so"))) == 3


def test_key_depends_on_function_and_flags():
    x = ca.SX.sym("x")
    f, g = ca.Function("f", [x], [2 * x]), ca.Function("f", [x], [3 * x])
    assert cache_key(f, "gcc", ["-O2"]) != cache_key(g, "gcc", ["-O2"])
    assert cache_key(f, "gcc", ["-O2"]) != cache_key(f, "gcc", ["-O3"])
    assert cache_key(f, "gcc", ["-O2"]) == cache_key(ca.Function("f", [x], [2 * x]), "gcc", ["-O2"])
    native = ["-O2", "-march=native"]
    assert cache_key(f, "gcc", native, "this CPU") != cache_key(f, "gcc", native, "another CPU")
    assert cache_key(f, "gcc", native, "", unit_layout(5000)) != cache_key(f, "gcc", native, "", unit_layout(None))


def test_a_native_build_is_not_loaded_on_another_cpu(tmp_path, monkeypatch):
    """-march=native libraries are keyed by what the flag resolves to: another CPU builds its own."""
    import gpmpc.ocp.codegen as codegen

    x = ca.SX.sym("x")
    f = ca.Function("f_native", [x], [ca.sin(x) * x])
    first = compile_function(f, _cg(tmp_path, flags=["-O2", "-march=native"]))
    assert not first.cached and compile_function(f, _cg(tmp_path, flags=["-O2", "-march=native"])).cached
    monkeypatch.setattr(codegen, "native_target", lambda compiler, flags: "another CPU")
    other = compile_function(f, _cg(tmp_path, flags=["-O2", "-march=native"]))
    assert not other.cached and other.path != first.path
    assert float(other.fn(0.5)) == pytest.approx(float(f(0.5)), rel=1e-14)


def test_no_compiler_falls_back_to_vm(tmp_path, caplog):
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [ca.sin(x)])
    with caplog.at_level(logging.WARNING, logger="gpmpc.ocp.codegen"):
        out = compile_function(f, _cg(tmp_path, compiler="gcc-999"))
    assert out.fn is f and not out.compiled and "not found" in caplog.text
    assert not (tmp_path / "cg").exists()
    s = RTISolver(make_ocp(), codegen=_cg(tmp_path, compiler="gcc-999"))
    assert not s.compiled


def test_settings_validation():
    assert codegen_settings(None)["enabled"] is False
    assert codegen_settings(True)["enabled"] is True
    assert codegen_settings({"enabled": True, "flags": ["-O3"]})["flags"] == ["-O3"]
    with pytest.raises(ConfigError, match="codegen.optimise"):
        codegen_settings({"optimise": 3})
    with pytest.raises(ConfigError, match="codegen"):
        codegen_settings("yes")


def test_generated_code_maps_stages_above_its_inline_limit():
    """Above codegen.inline_limit the horizon functions call one copy of the stage (MX map) instead of N inlined
    copies, so gcc compiles one stage; the linearisation is the same."""
    from gpmpc.ocp.stagefns import INLINE_LIMIT, linearisation_function

    F = pendulum()
    inline, mapped = linearisation_function(F, 2, 1, 10), linearisation_function(F, 2, 1, 10, inline_limit=10)
    assert inline.is_a("SXFunction") and mapped.is_a("MXFunction") and INLINE_LIMIT > 10
    X, U = np.random.default_rng(0).normal(size=(2, 10)), np.random.default_rng(1).normal(size=(1, 10))
    for a, b in zip(inline(X, U), mapped(X, U), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-12)
    assert codegen_settings({"inline_limit": 5000})["inline_limit"] == 5000


# ---- the cache loads only what it built (gpmpc/ocp/build_cache.py) ----
def _lib(tmp_path):
    x = ca.SX.sym("x")
    f = ca.Function("f_trust", [x], [ca.cos(x) + 1])
    return f, compile_function(f, _cg(tmp_path))


def test_a_planted_or_overwritten_library_is_rebuilt_not_loaded(tmp_path, caplog):
    f, first = _lib(tmp_path)
    lib = first.path
    assert first.compiled and not first.cached and lib.with_name(lib.name + ".sha256").exists()
    assert _lib(tmp_path)[1].cached  # verified: reused
    evil = tmp_path / "evil.so"
    evil.write_bytes(lib.read_bytes() + b"\0")  # another library under the expected name (a new file: the loaded
    evil.replace(lib)  # one stays mapped in this process)
    with caplog.at_level(logging.WARNING, logger="gpmpc.ocp.build_cache"):
        again = _lib(tmp_path)[1]
    assert not again.cached and "not verified" in caplog.text  # rebuilt, not loaded
    lib.with_name(lib.name + ".sha256").unlink()  # a library without the digest written at build time
    assert not _lib(tmp_path)[1].cached
    settings = codegen_settings(True)
    flags = settings["flags"]
    native = native_target(shutil.which("gcc"), flags)
    planted = tmp_path / "cg" / f"f_trust_{cache_key(f, 'gcc', flags, native, unit_layout(settings['unit_lines']))}.so"
    assert planted == lib


def test_cache_folder_writable_by_others_is_refused(tmp_path):
    folder = tmp_path / "cg"
    folder.mkdir()
    folder.chmod(0o777)
    with pytest.raises(ConfigError, match="codegen.cache_dir"):
        _lib(tmp_path)


def test_default_cache_is_per_user_not_the_working_directory(tmp_path, monkeypatch):
    from gpmpc.ocp.build_cache import cache_dir

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.chdir(tmp_path)
    assert cache_dir(None) == tmp_path / "xdg" / "gpmpc" / "codegen"
    assert oct(cache_dir(None).stat().st_mode & 0o777) == "0o700"


@pytest.mark.parametrize(
    "compiler, flags",
    [
        ("gcc", ["-wrapper", "/bin/sh"]),
        ("gcc", ["-fplugin=/tmp/x.so"]),
        ("gcc", ["-B/tmp"]),
        ("gcc", ["@/tmp/flags"]),
        ("gcc", ["-specs=/tmp/s"]),
        ("/tmp/evil.sh", ["-O2"]),
    ],
)
def test_compilers_and_flags_that_run_other_programs_are_refused(tmp_path, compiler, flags):
    with pytest.raises(ConfigError, match="codegen"):
        compile_function(ca.Function("g", [ca.SX.sym("x")], [ca.SX(1)]), _cg(tmp_path, compiler=compiler, flags=flags))


def test_a_build_left_by_a_killed_stage_is_cleaned_by_the_next(tmp_path):
    import subprocess

    from gpmpc.ocp.build_cache import remove_stale_builds

    cache = tmp_path / "cg"
    cache.mkdir(mode=0o700)
    dead = subprocess.Popen(["true"])
    dead.wait()  # a pid that no longer runs
    orphan = subprocess.Popen(["sleep", "30"], start_new_session=True)  # its "compiler", still running
    stale = cache / f"build-{dead.pid}-abc"
    stale.mkdir()
    (stale / "pgid").write_text(str(orphan.pid))
    live = cache / "build-1-xyz"  # pid 1 runs: not ours to touch
    live.mkdir()
    remove_stale_builds(cache)
    assert not stale.exists() and live.exists()
    assert orphan.wait(timeout=5) != 0  # killed


def _compile_in_worker(cache: str) -> float:
    x = ca.SX.sym("x", 3)
    f = ca.Function("f_race", [x], [ca.sin(x) * ca.sum1(x)])
    out = compile_function(f, {"enabled": True, "cache_dir": cache})
    return float(out.fn(ca.DM([1.0, 2.0, 3.0]))[0])


def test_many_workers_compiling_one_key_at_once_all_load_a_verified_library(tmp_path):
    import multiprocessing as mp

    from gpmpc.ocp.build_cache import verified

    with mp.get_context("spawn").Pool(3) as pool:
        values = pool.map(_compile_in_worker, [str(tmp_path / "cg")] * 3)
    assert np.allclose(values, np.sin(1.0) * 6.0)
    libs = list((tmp_path / "cg").glob("f_race_*.so"))
    assert len(libs) == 1 and verified(libs[0]) and not list((tmp_path / "cg").glob("build-*"))


def test_callers_that_need_one_library_at_once_build_it_once(tmp_path):
    """build_once: of several concurrent callers (threads here; processes share the same file lock) one compiles,
    the others wait and load its verified library."""
    import threading

    from gpmpc.ocp.build_cache import build_once, cache_dir, verified

    lib = cache_dir(tmp_path / "cg") / "slow.so"
    calls = []

    def command(tmp):
        calls.append(tmp)
        return ["sh", "-c", f"sleep 0.3; echo built > {tmp / 'out.so'}"]

    built = []
    workers = [
        threading.Thread(target=lambda: built.append(build_once(lib, command, timeout_s=30, what="slow", fix="-")))
        for _ in range(3)
    ]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    assert len(calls) == 1 and sorted(built) == [False, False, True]
    assert verified(lib) and not list(lib.parent.glob("build-*"))
    assert build_once(lib, command, timeout_s=30, what="slow", fix="-") is False and len(calls) == 1


def test_a_refused_riccati_flag_is_named_where_it_is_set():
    """hpipm.hpipm.flags of the riccati solver were reported as codegen.flags."""
    from gpmpc.ocp.build_cache import check_toolchain

    with pytest.raises(ConfigError) as err:
        check_toolchain("gcc", ["-fplugin=/tmp/x.so"], flags_field="hpipm.hpipm.flags")
    assert err.value.field == "hpipm.hpipm.flags"
