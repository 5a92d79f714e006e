"""examples/quickstart.py runs as documented (tiny settings)."""
import os
import subprocess
import sys

EXAMPLE = os.path.join(os.path.dirname(__file__), "..", "..", "examples", "quickstart.py")


def test_quickstart_runs(tmp_path):
    out = tmp_path / "q"
    result = subprocess.run([sys.executable, EXAMPLE, "--out", str(out), "--preset", "test",
                             "--tiny"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "PSNR" in result.stdout
    assert (out / "render.png").stat().st_size > 0
    assert (out / "avatar" / "avatar.json").exists()
