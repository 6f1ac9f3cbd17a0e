"""numba's kernel cache is dropped when any compiled module's source changes (flapsim._kernel_cache)."""

from flapsim import _kernel_cache as kc


def _tree(tmp_path):
    for s in kc.SOURCES:
        f = tmp_path / s
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(f"# {s}\n")
    return tmp_path


def _cached(root):
    return sorted(p.name for p in root.rglob("__pycache__/*") if p.suffix in (".nbi", ".nbc"))


def test_an_edit_of_a_callee_drops_the_callers_cached_kernels(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    root = _tree(tmp_path)
    assert kc.refresh(root) == 0  # nothing cached yet: the stamps are written
    kernels = root / "coupling" / "__pycache__"
    for name in ("fastpath.session_step-231.py311.nbi", "fastpath.session_step-231.py311.1.nbc"):
        (kernels / name).write_bytes(b"x")
    (kernels / "other.cpython-311.pyc").write_bytes(b"x")
    assert kc.refresh(root) == 0 and len(_cached(root)) == 2  # unchanged sources: the cache stays
    (root / "aero" / "compiled.py").write_text("# edited\n")  # the kernel the cached native step inlines
    assert kc.refresh(root) == 2 and _cached(root) == []
    assert (kernels / "other.cpython-311.pyc").exists()  # only numba's files go
    assert kc.refresh(root) == 0


def test_a_user_cache_dir_is_refreshed_too(tmp_path, monkeypatch):
    root = _tree(tmp_path / "src")
    user = tmp_path / "numba"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(user))
    kc.refresh(root)
    where = [d for d in kc._cache_dirs(root) if str(d).startswith(str(user))]
    assert len(where) == 3
    (where[0] / "kinematics.motor_voltage-243.py311.nbi").write_bytes(b"x")
    (root / "kinematics.py").write_text("# edited\n")
    assert kc.refresh(root) == 1
