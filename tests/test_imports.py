"""mujoco-mjx's notices about its optional Warp backend stay out of the commands' output."""
import subprocess
import sys
import textwrap

from morpholander_jax.cli import import_quietly


def test_a_command_prints_no_backend_notice(tmp_path):
    """`export` with a missing run fails (exit 2) after the CLI imported mujoco.mjx."""
    proc = subprocess.run([sys.executable, "-m", "morpholander_jax", "export", "--run", str(tmp_path / "none")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and proc.stdout == "", proc.stdout + proc.stderr
    assert "Failed to import" not in proc.stderr


def test_import_quietly_drops_only_the_notices(tmp_path, monkeypatch, capsys):
    pkg = tmp_path / "noisy_dep"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(textwrap.dedent("""\
        print("Failed to import warp: No module named 'warp'")
        print("a line of its own")
        print("Failed to import mujoco_warp: No module named 'warp'")
        VALUE = 3
        """))
    monkeypatch.syspath_prepend(str(tmp_path))
    import_quietly("noisy_dep")
    import noisy_dep
    assert noisy_dep.VALUE == 3
    assert capsys.readouterr().out == "a line of its own\n"
    import_quietly("noisy_dep")  # imported already: nothing runs again
    assert capsys.readouterr().out == ""
    monkeypatch.delitem(sys.modules, "noisy_dep")
