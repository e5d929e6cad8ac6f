"""python/examples/batch_encode.py on a temporary folder of two tiny scenes."""

import subprocess
import sys
from pathlib import Path

import numpy as np

import crb
from conftest import max_error

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "batch_encode.py"


def test_batch_example_encodes_a_folder_in_parallel(tmp_path: Path, mesh) -> None:
    positions, _, _ = mesh
    scenes, out = tmp_path / "scenes", tmp_path / "out"
    scenes.mkdir()
    np.save(scenes / "wave.npy", positions)
    np.save(scenes / "wave64.npy", positions[::-1].astype(np.float64) * 2)
    result = subprocess.run(
        [sys.executable, str(EXAMPLE), str(scenes), str(out), "--eps-rel", "0.001", "--workers", "2"],
        capture_output=True, text=True, check=True,
    )
    assert "wave.npy" in result.stdout and "wave64.npy" in result.stdout
    for name in ["wave", "wave64"]:
        original = np.load(scenes / f"{name}.npy")
        f = crb.open(out / f"{name}.crb")
        assert max_error(np.stack(list(f)), original) <= f.eps
