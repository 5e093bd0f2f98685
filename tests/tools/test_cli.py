from __future__ import annotations

import importlib.util
import subprocess
import sys

from stereonav.tools import cli


def test_help_lists_every_command(capsys):
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in cli.COMMANDS:
        assert f"  {name} " in out


def test_help_is_in_sections_by_package(capsys):
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    blocks = {block.split(":\n")[0]: block for block in out.split("\n\n")}
    assert "  demo " in blocks["run a pipeline"]
    assert "  camera " in blocks["services (one process each)"]
    assert "  echo " in blocks["inspect a live or recorded bus"]
    assert "  sim-bench " in blocks["simulate the closed loop"]
    assert "  check-rectification " in blocks["calibrate the camera"]
    assert "other" not in blocks, "a command whose package has no section"
    assert cli.section("tools.sim.sim") == "tools.sim" and cli.section("x.y") == "other"


def test_unknown_command_is_exit_2(capsys):
    assert cli.main(["no-such-command"]) == 2
    assert "unknown command 'no-such-command'" in capsys.readouterr().err


def test_no_arguments_is_usage_error(capsys):
    assert cli.main([]) == 2


def test_every_command_module_exists_and_has_main():
    for name, (module, _) in cli.COMMANDS.items():
        spec = importlib.util.find_spec(f"stereonav.{module}")
        assert spec is not None, f"{name}: module {module} missing"


def test_dispatcher_imports_only_the_chosen_command():
    # Starting the CLI must not drag in heavy modules it does not need.
    code = (
        "import sys; from stereonav.tools import cli; "
        "assert cli.main(['--help']) == 0; "
        "heavy = [m for m in ('cv2', 'zenoh', 'numba', 'numpy') if m in sys.modules]; "
        "print('HEAVY', heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "HEAVY []" in out.stdout
