"""The kernel cache guard clears a folder's cached kernels when a source they may inline changes."""

from platoon_env._kernel_cache import KERNEL_SOURCE_DIRS, refresh_kernel_cache


def _cached(package, folder, name="k.nbi"):
    path = package / folder / "__pycache__" / name
    path.write_text("cached kernel")
    return path


def test_a_dynamics_edit_clears_the_control_kernels_and_a_control_edit_only_those(tmp_path):
    for folder in KERNEL_SOURCE_DIRS:
        (tmp_path / folder / "__pycache__").mkdir(parents=True)
        (tmp_path / folder / "m.py").write_text("x = 1\n")
    refresh_kernel_cache(tmp_path)
    kept = {folder: _cached(tmp_path, folder) for folder in KERNEL_SOURCE_DIRS}
    refresh_kernel_cache(tmp_path)  # nothing changed: every cache stays
    assert all(path.exists() for path in kept.values())
    (tmp_path / "control" / "m.py").write_text("x = 2\n")
    refresh_kernel_cache(tmp_path)
    assert not kept["control"].exists() and kept["dynamics"].exists() and kept["route"].exists()
    kept["control"] = _cached(tmp_path, "control")
    (tmp_path / "dynamics" / "m.py").write_text("x = 3\n")  # e.g. fastmath.py, inlined everywhere
    refresh_kernel_cache(tmp_path)
    assert not any(path.exists() for path in kept.values())
