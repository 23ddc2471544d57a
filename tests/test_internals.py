"""jflex._internals: the private JAX/equinox internals are in effect where they should be,
and a missing internal or an unaffected version gives a clear warning or skips the patch
instead of failing deep inside a run; jflex.settings reports what is in effect."""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import equinox._errors
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax._src.interpreters import mlir
from jax._src.lax import linalg

import jflex
from jflex import _cache, _internals, _lapack, _threads, _xla_flags, settings

ROOT = Path(__file__).resolve().parents[1]


def _python(args: list[str], env: dict, timeout: float = 300) -> str:
    """stdout of ``python args`` in `env` (run from the repository root), which must
    succeed."""
    out = subprocess.run(
        [sys.executable, *args], env=env, capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def test_version_tuple():
    assert _internals.version_tuple("0.10.2") == (0, 10, 2)
    assert _internals.version_tuple("0.11.0.dev20260101+cuda") == (0, 11, 0)
    with pytest.raises(ValueError, match="not a version"):
        _internals.version_tuple("dev")


@pytest.mark.parametrize(
    "version, affected",
    [("0.9.0", False), ("0.9.1", True), ("0.10.2", True), ("0.11.0", True), ("0.11.1", False)],
)
def test_lapack_fan_out_versions(version, affected):
    assert _internals.lapack_fan_out(version) is affected


def test_looped_lowering_is_in_effect_on_the_installed_jaxlib():
    assert _internals.lapack_fan_out()  # the installed jaxlib (0.10.2) has the fan-out
    assert _lapack.state == "looped" and settings.describe()["lapack_lowering"] == "looped"
    for name in _lapack._LOOPED:
        rule = _internals.cpu_lowering_rule(getattr(linalg, name))
        assert getattr(rule, "jflex_looped", False), name


def _no_register(*args):
    raise AssertionError("registered a lowering")


def test_a_jaxlib_without_the_fan_out_keeps_its_lowering(monkeypatch):
    monkeypatch.setattr(_lapack, "state", "not installed")
    monkeypatch.setattr(_internals, "register_cpu_lowering", _no_register)
    state = _lapack.install(jaxlib_version="0.12.0")
    assert state.startswith("jaxlib's (not needed: jaxlib 0.12.0")


def test_a_missing_lowering_registry_warns_naming_the_versions(monkeypatch):
    monkeypatch.delattr(mlir, "_platform_specific_lowerings")
    with pytest.raises(_internals.MissingInternal, match=r"jax 0\.10\.2.*JFLEX_LAPACK_BATCHED"):
        _internals.cpu_linalg_lowerings(["lu_p"])
    monkeypatch.setattr(_lapack, "state", "not installed")
    monkeypatch.setattr(_internals, "register_cpu_lowering", _no_register)
    monkeypatch.setattr(_internals, "_warn_once", _internals._warn_once.__wrapped__)
    with pytest.warns(_internals.InternalsWarning, match="_platform_specific_lowerings"):
        state = _lapack.install(jaxlib_version="0.10.2")
    assert state.startswith("jaxlib's (unavailable:")


def test_a_missing_primitive_is_left_out_with_a_warning(monkeypatch):
    monkeypatch.delattr(linalg, "geqp3_p")
    monkeypatch.setattr(_internals, "_warn_once", _internals._warn_once.__wrapped__)
    with pytest.warns(_internals.InternalsWarning, match="linalg.geqp3_p"):
        found = _internals.cpu_linalg_lowerings(["lu_p", "geqp3_p"])
    assert list(found) == ["lu_p"] and found["lu_p"][0] is linalg.lu_p


def test_equinox_error_mode_is_nan_only_inside_the_block():
    assert _internals.equinox_errors_patchable() is None
    before = equinox._errors.EQX_ON_ERROR
    with _cache.no_runtime_checks_in_trace():
        assert equinox._errors.EQX_ON_ERROR == "nan"
    assert equinox._errors.EQX_ON_ERROR == before
    assert settings.describe()["equinox_errors_in_trace"] == "nan"


def test_equinox_error_mode_is_restored_after_an_exception():
    before = equinox._errors.EQX_ON_ERROR
    with pytest.raises(KeyError), _cache.no_runtime_checks_in_trace():
        raise KeyError
    assert equinox._errors.EQX_ON_ERROR == before


def test_a_moved_equinox_internal_warns_and_keeps_equinox_checks(monkeypatch):
    monkeypatch.delattr(equinox._errors, "EQX_ON_ERROR")
    err = _internals.equinox_errors_patchable()
    assert isinstance(err, _internals.MissingInternal)
    assert "EQX_ON_ERROR" in str(err) and "equinox 0.13.8" in str(err)
    with pytest.raises(_internals.MissingInternal):
        with _internals.equinox_errors_as_nan():
            pass
    monkeypatch.setattr(_internals, "_warn_once", _internals._warn_once.__wrapped__)
    with pytest.warns(_internals.InternalsWarning, match="EQX_ON_ERROR"):
        with _cache.no_runtime_checks_in_trace():
            pass
    assert settings.describe()["equinox_errors_in_trace"].startswith("equinox's (")


def test_an_equinox_that_no_longer_reads_the_global_is_refused(monkeypatch):
    monkeypatch.setattr(equinox._errors, "branched_error_if_impl", lambda *a, **k: None)
    assert isinstance(_internals.equinox_errors_patchable(), _internals.MissingInternal)


def test_describe_reports_what_is_in_effect():
    d = settings.describe()
    assert d["float64"] is True and jax.config.jax_enable_x64
    assert d["compilation_cache"] == jax.config.jax_compilation_cache_dir
    assert set(d["versions"]) == {"jax", "jaxlib", "equinox"}
    assert set(d["environment"]) <= set(settings.ENVIRONMENT)
    assert jflex.enable_compilation_cache is settings.enable_compilation_cache
    assert jflex.disable_compilation_cache is settings.disable_compilation_cache


def test_default_cache_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("JFLEX_CACHE_DIR", str(tmp_path / "c"))
    assert settings.default_cache_dir() == tmp_path / "c"
    monkeypatch.delenv("JFLEX_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert settings.default_cache_dir() == tmp_path / "jflex" / "jax"


_DESCRIBE = (
    "import json, os, jflex; d = jflex.settings.describe(); "
    "d['XLA_FLAGS'] = os.environ.get('XLA_FLAGS'); "
    "d['PJRT_NPROC'] = os.environ.get('PJRT_NPROC'); print(json.dumps(d))"
)


def test_environment_variables_leave_each_setting_out():
    env = {
        "PATH": "/usr/bin:/bin",
        "PYTHONPATH": str(ROOT),
        "HOME": "/nonexistent-home",
        "JFLEX_FLOAT32": "1",
        "JFLEX_NO_CACHE": "1",
        "JFLEX_LAPACK_BATCHED": "1",
        "JFLEX_XLA_FUSION_EMITTERS": "1",
        "JFLEX_XLA_THREAD_POOL": "1",
    }
    out = _python(["-W", "error::RuntimeWarning", "-c", _DESCRIBE], env, timeout=120)
    d = json.loads(out.strip().splitlines()[-1])
    assert d["float64"] is False and d["compilation_cache"] is None
    assert d["lapack_lowering"] == "jaxlib's (JFLEX_LAPACK_BATCHED=1)"
    assert d["fusion_emitters"] == "XLA's (JFLEX_XLA_FUSION_EMITTERS=1)"
    assert d["xla_threads"] == "XLA's (JFLEX_XLA_THREAD_POOL=1)"
    assert d["XLA_FLAGS"] is None and d["PJRT_NPROC"] is None  # left unset
    assert d["environment"] == {
        k: "1"
        for k in (
            "JFLEX_FLOAT32",
            "JFLEX_NO_CACHE",
            "JFLEX_LAPACK_BATCHED",
            "JFLEX_XLA_FUSION_EMITTERS",
            "JFLEX_XLA_THREAD_POOL",
        )
    }


# ------------------------------------------------------------- XLA's fusion emitters
@pytest.mark.parametrize(
    "version, known",
    [
        ("0.5.3", False),
        ("0.6", True),
        ("0.6.0", True),
        ("0.10.2", True),
        ("0.10.2+cuda12", True),
        ("0.10.3", False),  # not checked yet
        ("0.10.3.dev20261201", False),
        ("0.11.0", False),
        ("dev", False),
    ],
)
def test_fusion_emitter_flag_versions(version, known):
    assert _xla_flags.knows_flag(version) is known


def _flag_applies() -> bool:
    user = _xla_flags._named(os.environ.get("XLA_FLAGS", "").split())
    chosen = user and os.environ.get(_xla_flags.ADDED) != _xla_flags.FLAG
    return _xla_flags.knows_flag() and not chosen and not settings._set("JFLEX_XLA_FUSION_EMITTERS")


def test_legacy_fusion_emitters_are_in_effect_in_this_process():
    # tests/conftest.py imports jflex before any JAX computation, as a script does (a
    # pytest-xdist worker inherits the flag, marked as jflex's, from its parent)
    if not _flag_applies():
        pytest.skip("the installed jaxlib lacks the flag, or the environment chose")
    assert settings.describe()["fusion_emitters"] == "legacy"
    assert _xla_flags.FLAG in os.environ["XLA_FLAGS"].split()
    assert os.environ[_xla_flags.ADDED] == _xla_flags.FLAG


def test_install_appends_marks_drops_or_leaves_the_flag(monkeypatch):
    monkeypatch.setattr(_xla_flags, "state", "not installed")
    monkeypatch.setattr(_internals, "installed_version", lambda package: "0.10.2")
    monkeypatch.setattr(_internals, "backends_started", lambda: False)
    monkeypatch.delenv(_xla_flags.ADDED, raising=False)
    # appended to the user's flags, and marked as jflex's
    monkeypatch.setenv("XLA_FLAGS", "--xla_dump_to=/tmp/xla_cpu_use_fusion_emitters_dump")
    assert _xla_flags.install() == "legacy"
    assert os.environ["XLA_FLAGS"].split() == [
        "--xla_dump_to=/tmp/xla_cpu_use_fusion_emitters_dump",
        _xla_flags.FLAG,
    ]
    assert os.environ[_xla_flags.ADDED] == _xla_flags.FLAG
    # again (apply() is idempotent; a child process inherits both): nothing added
    assert _xla_flags.install() == "legacy"
    assert os.environ["XLA_FLAGS"].split().count(_xla_flags.FLAG) == 1
    # JFLEX_XLA_FUSION_EMITTERS=1 in a child drops exactly jflex's token
    assert _xla_flags.install(keep_xla_default=True) == "XLA's (JFLEX_XLA_FUSION_EMITTERS=1)"
    assert os.environ["XLA_FLAGS"] == "--xla_dump_to=/tmp/xla_cpu_use_fusion_emitters_dump"
    assert _xla_flags.ADDED not in os.environ
    # the user's own choice, either way, is left alone (and reported)
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=false")
    assert _xla_flags.install(keep_xla_default=True) == (
        "XLA_FLAGS's (--xla_cpu_use_fusion_emitters=false)"
    )
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_use_fusion_emitters=false"
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true")
    assert _xla_flags.install() == "XLA_FLAGS's (--xla_cpu_use_fusion_emitters=true)"
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_use_fusion_emitters=true"
    # a jaxlib not known to have the flag (XLA aborts on an unknown one)
    monkeypatch.delenv("XLA_FLAGS")
    monkeypatch.setattr(_internals, "installed_version", lambda package: "0.5.3")
    assert _xla_flags.install() == (
        "XLA's (jaxlib 0.5.3 is not known to have xla_cpu_use_fusion_emitters)"
    )
    assert "XLA_FLAGS" not in os.environ
    # libtpu's XLA, versioned apart from jaxlib's, reads XLA_FLAGS too
    monkeypatch.setattr(_internals, "installed_version", lambda package: "0.10.2")
    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda n, *a: object() if n == "libtpu" else real_find_spec(n, *a),
    )
    assert _xla_flags.install().startswith("XLA's (libtpu is installed")
    assert "XLA_FLAGS" not in os.environ


def test_the_flag_is_not_set_once_the_backend_runs(monkeypatch):
    monkeypatch.setattr(_xla_flags, "state", "not installed")
    monkeypatch.delenv(_xla_flags.ADDED, raising=False)
    jax.numpy.ones(1).block_until_ready()  # JAX's backend runs: XLA has read its flags
    assert _internals.backends_started()
    monkeypatch.setenv("XLA_FLAGS", "--xla_backend_optimization_level=0")
    assert _xla_flags.install().startswith("XLA's (JAX's backend was started")
    assert os.environ["XLA_FLAGS"] == "--xla_backend_optimization_level=0"


def test_a_jax_that_cannot_say_whether_its_backend_started_keeps_xlas(monkeypatch):
    from jax._src import xla_bridge

    monkeypatch.setattr(_xla_flags, "state", "not installed")
    monkeypatch.setattr(_internals, "_warn_once", _internals._warn_once.__wrapped__)
    monkeypatch.delattr(xla_bridge, "backends_are_initialized")
    monkeypatch.setenv("XLA_FLAGS", "")
    with pytest.warns(_internals.InternalsWarning, match="backends_are_initialized"):
        assert _xla_flags.install().startswith("XLA's (jax._src.xla_bridge")
    assert os.environ["XLA_FLAGS"] == ""
    # the thread pool setting, which asks the same question, leaves the environment too
    monkeypatch.setattr(_threads, "state", "not installed")
    for k in (_threads.NAME, _threads.ADDED, "NPROC"):
        monkeypatch.delenv(k, raising=False)
    with pytest.warns(_internals.InternalsWarning, match="JFLEX_XLA_THREAD_POOL"):
        assert _threads.install().startswith("XLA's (jax._src.xla_bridge")
    assert _threads.NAME not in os.environ


_COMPILE_SMALL = "import jax, jflex; jax.jit(lambda x: 2.0 * x + 1.0)(1.0)"


def test_the_flag_reaches_xla(tmp_path):
    """XLA's own record of the options it compiled with (``--xla_dump_to``): the legacy
    emitters by default, XLA's with JFLEX_XLA_FUSION_EMITTERS=1 (whose child drops the
    flag this process passes on)."""
    if not _flag_applies():
        pytest.skip("the installed jaxlib lacks the flag, or the environment chose")
    for opt in ("0", "1"):
        env = dict(os.environ, JFLEX_XLA_FUSION_EMITTERS=opt, JFLEX_NO_CACHE="1")
        env["XLA_FLAGS"] = f"{env['XLA_FLAGS']} --xla_dump_to={tmp_path / opt}"
        _python(["-c", _COMPILE_SMALL], env)
        recorded = [p.read_text() for p in (tmp_path / opt).glob("*.debug_options")]
        assert recorded
        legacy = [f"{_xla_flags.NAME}: false" in r for r in recorded]
        assert all(legacy) if opt == "0" else not any(legacy), opt


def _spin_up_q(t1=0.5):
    from jflex.examples import spin_up_beam

    solver = jflex.solvers.GeneralizedAlpha(dt=0.01)
    sol = jflex.simulate(spin_up_beam(n_elements=2), t1, ts=np.linspace(0.0, t1, 6), solver=solver)
    return np.asarray(sol.q)


_SPIN_UP_RUN = (
    "import os, sys, numpy as np, jflex, test_internals as t; "
    "print(jflex.settings.describe()['fusion_emitters'], os.environ['XLA_FLAGS'].split()); "
    "np.save(sys.argv[1], t._spin_up_q())"
)


def test_both_emitters_give_the_same_trajectory(tmp_path):
    """The legacy emitters (this process) generate other machine code for the same
    operations than XLA's own (a second process, JFLEX_XLA_FUSION_EMITTERS=1, the same
    other flags): the spin-up's coordinates agree to round-off (measured: 5e-17 of the
    largest)."""
    if not _flag_applies():
        pytest.skip("the installed jaxlib lacks the flag, or the environment chose")
    env = dict(os.environ, JFLEX_XLA_FUSION_EMITTERS="1", JFLEX_NO_CACHE="1")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "tests"), str(ROOT)])
    out = _python(["-c", _SPIN_UP_RUN, str(tmp_path / "q.npy")], env)
    last = out.strip().splitlines()[-1]
    assert last.startswith("XLA's (JFLEX_XLA_FUSION_EMITTERS=1)") and _xla_flags.NAME not in last
    q_theirs, q_ours = np.load(tmp_path / "q.npy"), _spin_up_q()
    scale = np.max(np.abs(q_ours))
    assert scale > 1e-3  # the tip has moved [m]
    np.testing.assert_allclose(q_ours, q_theirs, rtol=0, atol=1e-12 * scale)


# ------------------------------------------------------------- XLA's thread pool
def _pool_threads() -> int | None:
    """The threads of XLA CPU's intra-op pool in this process (named ``tf_XLAEigen`` by
    jaxlib 0.10), after a computation; None without /proc."""
    jax.numpy.ones(3).sum().block_until_ready()
    tasks = Path("/proc/self/task")
    if not tasks.is_dir():
        return None
    return sum("XLAEigen" in (t / "comm").read_text() for t in tasks.iterdir())


_POOL = (
    "import json, test_internals as t, jflex; "
    "print(json.dumps([jflex.settings.describe()['xla_threads'], t._pool_threads()]))"
)


def test_one_xla_thread_by_default_and_xlas_pool_on_request():
    """XLA's own pool, counted in two fresh processes: one thread where jflex sets
    PJRT_NPROC, one per core with JFLEX_XLA_THREAD_POOL=1 (inheriting the value from a
    parent and dropping it are test_thread_install_sets_marks_drops_or_leaves's)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    if _pool_threads() is None or cores < 2:
        pytest.skip("no /proc to count threads in, or one core: both pools have one thread")
    counts = {}
    for opt in ("0", "1"):
        env = dict(os.environ, JFLEX_XLA_THREAD_POOL=opt, JFLEX_NO_CACHE="1")
        for k in ("NPROC", _threads.NAME, _threads.ADDED):  # the child sets it afresh
            env.pop(k, None)
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "tests"), str(ROOT)])
        state, counts[opt] = json.loads(_python(["-c", _POOL], env).strip().splitlines()[-1])
        assert state == ("one thread" if opt == "0" else "XLA's (JFLEX_XLA_THREAD_POOL=1)")
    assert counts["0"] == 1
    assert counts["1"] == cores  # XLA sizes its own pool by the cores it may run on


def test_thread_install_sets_marks_drops_or_leaves(monkeypatch):
    monkeypatch.setattr(_threads, "state", "not installed")
    monkeypatch.setattr(_internals, "backends_started", lambda: False)
    for k in (_threads.NAME, _threads.ADDED, "NPROC"):
        monkeypatch.delenv(k, raising=False)
    assert _threads.install() == "one thread"
    assert os.environ[_threads.NAME] == "1" and os.environ[_threads.ADDED] == "1"
    assert _threads.install() == "one thread"  # idempotent; a child inherits both
    # JFLEX_XLA_THREAD_POOL=1 in a child drops exactly jflex's value
    assert _threads.install(keep_xla_default=True) == "XLA's (JFLEX_XLA_THREAD_POOL=1)"
    assert _threads.NAME not in os.environ and _threads.ADDED not in os.environ
    # the user's own pool size, by either variable, is left alone (and reported)
    monkeypatch.setenv("NPROC", "4")
    assert _threads.install() == "XLA's, sized by the user's NPROC='4'"
    assert _threads.NAME not in os.environ
    monkeypatch.setenv(_threads.NAME, "1")  # the user's 1, unmarked: not dropped
    assert _threads.install(keep_xla_default=True) == "XLA's, sized by the user's PJRT_NPROC='1'"
    assert os.environ[_threads.NAME] == "1"
    # a parent jflex's value beside the user's NPROC (which XLA reads second) is dropped
    monkeypatch.setenv(_threads.ADDED, "1")
    assert _threads.install() == "XLA's, sized by the user's NPROC='4'"
    assert _threads.NAME not in os.environ and _threads.ADDED not in os.environ
    # once the backend runs, XLA has sized its pool: nothing is set
    monkeypatch.delenv("NPROC")
    monkeypatch.setattr(_internals, "backends_started", lambda: True)
    assert _threads.install().startswith("XLA's (JAX's backend was started")
    assert _threads.NAME not in os.environ


def test_tracing_says_whether_a_transformation_traces_the_caller():
    seen = []

    def f(x):
        seen.append(_internals.tracing())
        return x

    assert _internals.tracing() is False
    jax.jit(f)(1.0)
    jax.grad(f)(1.0)
    jax.vmap(f)(jnp.ones(2))
    assert seen == [True, True, True]
