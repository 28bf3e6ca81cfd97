"""The command line's conventions (typer/click): -h, bare `musclepipe`, whole command summaries,
the compile notice on a terminal, Model 9's run line, shell completion."""

from __future__ import annotations

import io

from typer.testing import CliRunner

from musclepipe.cli.main import app
from musclepipe.cli.options import complete_frequency, complete_model, complete_set, first_sentence


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args], prog_name="musclepipe")


def test_h_is_help_everywhere():
    assert invoke("-h").exit_code == 0 and invoke("-h").stdout == invoke("--help").stdout
    for command in ("run", "sweep", "configs", "reproduce", "quick-release"):
        r = invoke(command, "-h")
        assert r.exit_code == 0 and r.stdout.startswith(f"Usage: musclepipe {command}"), (command, r.output)


def test_bare_musclepipe_prints_the_usage_and_succeeds():
    r = invoke()
    assert r.exit_code == 0 and r.stdout.startswith("Usage: musclepipe") and "Commands:" in r.stdout
    assert "error:" not in r.output


def test_the_command_list_gives_each_summary_whole():
    text = invoke("--help").stdout
    listing = " ".join(text.split("Commands:", 1)[1].split())
    assert "…" not in text and "..." not in listing
    for name, cmd in app_commands().items():
        assert first_sentence(cmd.help or "") in listing, name


def app_commands():
    import typer.main

    group = typer.main.get_command(app)
    return {n: group.get_command(None, n) for n in group.list_commands(None)}


def test_first_sentence_keeps_abbreviations():
    assert first_sentence("Design loads (incl. assisting ones). Then more.") == "Design loads (incl. assisting ones)."
    assert first_sentence("One line\nwrapped.\n\nSecond paragraph.") == "One line wrapped."


def test_completion_offers_models_frequencies_and_parameter_names():
    assert complete_model("") == [str(m) for m in range(1, 10)] and complete_model("7") == ["7"]
    assert complete_frequency("") == ["20", "40", "60", "80", "100"] and complete_frequency("1") == ["100"]
    names = complete_set("se_")
    assert "se_stiffness=" in names and all(n.startswith("se_") and n.endswith("=") for n in names)


def test_completion_is_wired_to_run_options():
    run = app_commands()["run"]
    by_name = {p.name: p for p in run.params}
    for option, values in (("model", "9"), ("frequency", "100"), ("sets", "pe_damping=")):
        got = [c.value for c in by_name[option].shell_complete(None, "")]
        assert values in got, option


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_the_compile_notice_speaks_on_a_terminal_only_and_once():
    from numba.core import event

    from musclepipe.cli.run_line import compile_notice

    tty = _Tty()
    with compile_notice(6, tty):
        for _ in range(2):  # what numba fires on a cache miss, nested compiles included
            with event.trigger_event("numba:compile", data={}):
                pass
    assert tty.getvalue() == "compiling Model 6 (first use, about 20 s)\n"
    pipe = io.StringIO()
    with compile_notice(6, pipe):
        with event.trigger_event("numba:compile", data={}):
            pass
    assert pipe.getvalue() == ""
    quiet = _Tty()
    with compile_notice(6, quiet):  # a cache hit fires nothing
        pass
    assert quiet.getvalue() == ""


def test_model_9s_run_line_reports_the_release_not_the_hold(tmp_path):
    import pandas as pd

    out = tmp_path / "m9.parquet"
    r = invoke("run", "-m", 9, "-f", 100, "-l", 1, "-o", out)
    assert r.exit_code == 0, r.output
    df = pd.read_parquet(out)
    after = df[df.time_s > 0.9999]
    shortest = after.total_length_mm.idxmin()
    line = r.stdout.strip()
    assert "ending point" not in line
    assert f"shortest {df.total_length_mm[shortest]:.2f} mm at {df.time_s[shortest]:.4f} s" in line
    assert f"ended at {df.total_length_mm.iloc[-1]:.2f} mm" in line and "release at 1 s" in line
    assert abs(df.total_length_mm.iloc[-1] - df.total_length_mm[df.time_s <= 0.9999].iloc[-1]) > 1.0  # it moved


def test_other_models_keep_the_points_line(tmp_path):
    import pandas as pd

    from musclepipe.numerics.quantities import ending_point, saturation_point

    r = invoke("run", "-m", 4, "-f", 100, "-l", 5, "-T", 0.3, "-o", tmp_path / "m.parquet")
    df = pd.read_parquet(tmp_path / "m.parquet")
    assert r.exit_code == 0
    assert f"saturation point {saturation_point(df):.4f} N, ending point {ending_point(df):.4f} mm" in r.stdout
