"""A dependency's optional-backend notices stay out of the project's output."""
import subprocess
import sys
import textwrap

from morpholander_jax._quiet_imports import QuietImport, install


def _run(*args):
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=300)


def test_help_prints_no_backend_notice():
    proc = _run("-m", "morpholander_jax", "--help")
    assert proc.returncode == 0 and proc.stdout.startswith("usage: morpholander_jax")
    assert "Failed to import" not in proc.stdout + proc.stderr


def test_library_import_prints_no_backend_notice():
    """Whichever module imports mujoco.mjx first (here brax, before any of the project's): the hook
    is in place from `import morpholander_jax` on."""
    proc = _run("-c", "import morpholander_jax, brax.envs, morpholander_jax.system; print('done')")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "done\n" and "Failed to import" not in proc.stderr


def test_hook_drops_only_the_notices(tmp_path, monkeypatch, capsys):
    pkg = tmp_path / "noisy_dep"
    (pkg / "backend").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "backend" / "__init__.py").write_text(textwrap.dedent("""\
        print("Failed to import warp: No module named 'warp'")
        print("a line of its own")
        print("Failed to import mujoco_warp: No module named 'warp'")
        VALUE = 3
        """))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(sys, "meta_path", list(sys.meta_path))
    install("noisy_dep.backend")
    install("noisy_dep.backend")  # a second install adds no second hook
    assert sum(isinstance(f, QuietImport) for f in sys.meta_path if getattr(f, "module", "") == "noisy_dep.backend") == 1
    import noisy_dep.backend
    assert noisy_dep.backend.VALUE == 3
    assert capsys.readouterr().out == "a line of its own\n"
    assert not any(isinstance(f, QuietImport) and f.module == "noisy_dep.backend" for f in sys.meta_path)
    monkeypatch.delitem(sys.modules, "noisy_dep.backend")
    monkeypatch.delitem(sys.modules, "noisy_dep")
