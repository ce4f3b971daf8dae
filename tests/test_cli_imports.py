"""The command line starts fast (issue 34 item 7): ``repro --help``, every command's
``--help`` and a usage error load none of the heavy libraries (the simulator, the arm's
dynamics, the compiler, the tables and plots). Checked on ``sys.modules`` in a fresh
interpreter: the load-independent form of "within 0.3 s of CPU" (their imports alone cost
about a second)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The libraries a command imports only when it works (each costs 0.1-0.6 s of CPU to import).
HEAVY = ("numba", "pinocchio", "exudyn", "pandas", "matplotlib", "scipy", "pyarrow", "control")


def _loaded_after(code: str, heavy: tuple[str, ...] = HEAVY) -> list[str]:
    """The ``heavy`` top-level packages in ``sys.modules`` after ``code`` runs in a fresh
    interpreter with this tree first on the path."""
    script = textwrap.dedent(code) + textwrap.dedent(f"""
        import json, sys
        print(json.dumps(sorted({{m.split(".")[0] for m in sys.modules}} & {set(heavy)!r})))
        """)
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True,
                         text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_importing_the_cli_loads_no_heavy_library():
    assert _loaded_after("import repro.cli") == []


def test_repro_help_loads_not_even_numpy():
    """``repro --help`` lists the commands: no module of the model, not even numpy (0.15 s of
    CPU of its own)."""
    loaded = _loaded_after("""
        import contextlib, io
        from repro.cli import main

        with contextlib.redirect_stdout(io.StringIO()):
            try:
                main(["--help"], prog_name="repro")
            except SystemExit as e:
                assert e.code == 0
        """, heavy=(*HEAVY, "numpy"))
    assert loaded == []


def test_every_help_and_a_usage_error_load_no_heavy_library():
    """``repro --help``, ``repro <command> [<subcommand>] --help`` for every command and a
    few usage errors (an unknown damper, a bad figure, a missing argument), each run as
    ``repro`` runs them, in one interpreter: none imports a heavy library."""
    loaded = _loaded_after("""
        import contextlib, io
        import click
        from repro.cli import main

        def paths(cmd, path):
            yield path
            if isinstance(cmd, click.Group):
                for name in cmd.list_commands(click.Context(cmd)):
                    yield from paths(cmd.get_command(click.Context(cmd), name), path + [name])

        argvs = [[*p, "--help"] for p in paths(main, [])]
        argvs += [["simulate", "--damper", "bogus"], ["compare", "fig11", "x.csv"],
                  ["run"], ["contest", "--per-decade", "0"], ["bench", "-d", "nope"]]
        codes = []
        for argv in argvs:
            with contextlib.redirect_stdout(io.StringIO()), \\
                    contextlib.redirect_stderr(io.StringIO()):
                try:
                    main(argv, prog_name="repro")
                except SystemExit as e:
                    codes.append((argv, e.code))
        assert all(c == 0 for a, c in codes if a[-1] == "--help"), codes
        assert all(c == 2 for a, c in codes if a[-1] != "--help"), codes
        """)
    assert loaded == []


def test_the_check_sees_a_heavy_import():
    """The checker itself: a heavy library imported by the code run is reported."""
    assert "pandas" in _loaded_after("import pandas")


def test_the_commands_that_run_a_loop_give_their_help_without_numpy():
    """``simulate --help`` lists the registered dampers and the duration's range, and
    ``realtime --help`` its limits: names, descriptions and bounds that live in modules without
    imports (repro.control.registry builds its dampers' classes only when a damper is made;
    repro.model.limits holds the bounds), so neither loads numpy (0.15 s of CPU of its own)."""
    for command in ("simulate", "realtime", "sweep", "contest"):
        loaded = _loaded_after(f"""
            import contextlib, io
            from repro.cli import main

            with contextlib.redirect_stdout(io.StringIO()):
                try:
                    main(["{command}", "--help"], prog_name="repro")
                except SystemExit as e:
                    assert e.code == 0
            """, heavy=(*HEAVY, "numpy"))
        assert loaded == [], command
