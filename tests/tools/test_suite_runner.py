"""``tools/suite.py``, the runner behind ``make test``: its exit code, each stream's patience
(tests/patience.py) and the closing recap."""

import subprocess
import sys
import textwrap

from layout import ROOT


def test_the_recap_at_the_end_names_each_streams_failed_tests(tmp_path):
    # Two tests outside the project's conftest, one per stream (the wallclock marker picks the
    # stream), one of them failing. CI may show only a log's last lines: they must say which.
    (tmp_path / "test_two.py").write_text(
        textwrap.dedent(
            """
            import os

            import pytest

            def test_lockstep_side_fails():
                assert os.environ["DUALARM_TEST_PATIENCE"] == "3"
                assert 1 == 2

            @pytest.mark.wallclock
            def test_wallclock_side_passes():
                assert os.environ["DUALARM_TEST_PATIENCE"] == "1"
            """
        )
    )
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "tools.suite",
            "--jobs",
            "1",
            str(tmp_path),
            "-p",
            "no:cacheprovider",
            "--rootdir",
            str(tmp_path),
            "-c",
            "/dev/null",
            "-W",
            "ignore::pytest.PytestUnknownMarkWarning",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1, r.stdout + r.stderr
    recap = [ln for ln in r.stdout.splitlines() if ln.startswith("suite: ")]
    assert "suite: lockstep stream exit 1" in "\n".join(recap), recap
    failed = [ln for ln in recap if ln.startswith("suite: lockstep: FAILED ")]
    assert len(failed) == 1 and "test_lockstep_side_fails" in failed[0], recap
    assert "lockstep  | >       assert 1 == 2" in r.stdout, r.stdout  # its patience was 3
    assert not any(ln.startswith("suite: wallclock: ") for ln in recap), recap
    assert recap[-1].endswith(" s in all") and r.stdout.splitlines()[-1] == recap[-1], recap
