"""What a slice imports: no scipy on the slicing path, and numba started without BLAS."""

from __future__ import annotations

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent(
    """
    import sys
    import numpy as np
    from slicer_core.parameters import SliceParameters
    from slicer_core.pipeline import slice_point_cloud

    rng = np.random.default_rng(0)
    theta = rng.uniform(0, 2 * np.pi, 4000)
    cloud = np.c_[np.cos(theta), np.sin(theta), rng.uniform(0, 1, 4000)]
    result = slice_point_cloud(cloud, SliceParameters(layers=3))
    assert result.metrics.contours >= 3, result.metrics
    loaded = sorted(name for name in sys.modules if name.split(".")[0] == "scipy")
    print("scipy modules:", loaded)
    assert not any(name.startswith("scipy.linalg") for name in loaded), loaded
    assert "scipy.spatial" not in loaded, loaded
    import scipy.linalg  # hidden only while numba started: importable as usual

    assert scipy.linalg.norm([3.0, 4.0]) == 5.0
    """
)


def test_a_slice_imports_neither_scipy_linalg_nor_spatial() -> None:
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 0, done.stdout + done.stderr
