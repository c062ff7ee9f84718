"""The compiled kernels' cache is dropped whole when any kernel file changes
(numba keys each function by its own file, and the kernels inline across files)."""

import os

from lyapmj import _kernels


def test_a_changed_kernel_file_drops_every_cached_kernel_and_nothing_else_does(tmp_path):
    (tmp_path / "core.py").write_text("from numba import njit\n")
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "arm.py").write_text("import numba\n")
    (tmp_path / "report.py").write_text("# no kernels here, though it says numba\n")
    cached = [tmp_path / "__pycache__" / "physics._run-1.py311.nbi", tmp_path / "robots" / "__pycache__" / "a.nbc"]

    def cache():
        for f in cached:
            f.parent.mkdir(exist_ok=True)
            f.write_text("compiled")

    assert _kernels.kernel_sources(tmp_path) == [tmp_path / "core.py", tmp_path / "robots" / "arm.py"]
    cache()
    assert _kernels.keep_whole(tmp_path) and not any(f.exists() for f in cached)      # no stamp yet
    cache()
    assert not _kernels.keep_whole(tmp_path) and all(f.exists() for f in cached)      # nothing changed
    (tmp_path / "report.py").write_text("# edited\n")
    assert not _kernels.keep_whole(tmp_path) and all(f.exists() for f in cached)      # not a kernel file
    st = (tmp_path / "robots" / "arm.py").stat()
    os.utime(tmp_path / "robots" / "arm.py", ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert _kernels.keep_whole(tmp_path) and not any(f.exists() for f in cached)      # one kernel file: all go
