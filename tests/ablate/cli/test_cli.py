"""The CLI frame: version, help, exit codes for user errors."""

import subprocess
import sys

from ablate import __version__


def run_cli(*args, **kwargs):
    return subprocess.run([sys.executable, "-m", "ablate", *args], capture_output=True, text=True, **kwargs)


def test_version_prints_the_installed_version():
    done = run_cli("--version")
    assert done.returncode == 0
    assert done.stdout.strip() == f"ablate {__version__}"


def test_help_lists_the_program():
    done = run_cli("--help")
    assert done.returncode == 0
    assert "Ablation sweeps for offline RL" in done.stdout


def test_unknown_command_is_a_user_error_on_one_line():
    done = run_cli("no-such-command")
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert "no-such-command" in done.stderr


def _leaf_commands(command, path=()):
    subcommands = getattr(command, "commands", None)
    if not subcommands:
        yield path, command
        return
    for name, sub in subcommands.items():
        yield from _leaf_commands(sub, (*path, name))


def test_every_command_has_a_one_line_summary_and_an_example():
    import typer

    from ablate.cli import app

    leaves = list(_leaf_commands(typer.main.get_command(app)))
    assert len(leaves) >= 10
    for path, command in leaves:
        text = command.help or ""
        assert text.strip().splitlines()[0], path
        assert "Example: ablate " in text, f"ablate {' '.join(path)} --help shows no example"


def test_no_help_shows_a_type_for_a_flag_that_takes_no_value(capsys):
    import pytest
    import typer

    from ablate.cli import app, main

    paths = [()] + [path for path, _ in _leaf_commands(typer.main.get_command(app))]
    for path in paths + [("data",), ("db",)]:
        with pytest.raises(SystemExit) as done:
            main([*path, "--help"])
        assert done.value.code == 0, path
        text = capsys.readouterr().out
        assert "--help" in text and "<bool>" not in text, f"ablate {' '.join(path)} --help:\n{text}"
    main_help = run_cli("run", "--help", env={**__import__("os").environ, "COLUMNS": "100"}).stdout
    assert "--plain " in main_help and "<int>" in main_help  # options that take a value keep their type
