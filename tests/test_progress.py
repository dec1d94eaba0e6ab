import io

from dcs_gcs.progress import ProgressBar, report


def test_bar_draws_only_when_enabled():
    quiet = io.StringIO()
    with ProgressBar(stream=quiet) as bar:  # StringIO is not a terminal
        bar(1, 2, "half")
    assert quiet.getvalue() == ""
    loud = io.StringIO()
    with ProgressBar(stream=loud, force=True, width=10) as bar:
        bar(2, 4, "half")
        bar(4, 4, "done")
    text = loud.getvalue()
    assert "[#####-----] 2/4 half" in text
    assert "[##########] 4/4 done" in text and text.endswith("\n")


def test_report_calls_through():
    seen = []
    report(lambda *a: seen.append(a), 3, 5, "x")
    report(None, 3, 5, "x")
    assert seen == [(3, 5, "x")]


def test_piped_progress_is_a_line_per_step():
    piped = io.StringIO()  # not a terminal
    with ProgressBar(stream=piped, lines=True, every=1e9) as bar:
        bar(0, 3, "first")
        bar(0.4, 3, "first: 12 it, 0.5 s")  # within the step: no line
        bar(1, 3, "second")
        bar(1.7, 3, "second: 80 it, 3.0 s")
        bar(3, 3, "done")
    lines = piped.getvalue().splitlines()
    assert [line.split(" (")[0] for line in lines] == ["[0/3] first", "[1/3] second", "[3/3] done"]
    assert all(line.endswith(" s)") for line in lines)


def test_piped_progress_also_every_few_seconds():
    piped = io.StringIO()
    with ProgressBar(stream=piped, lines=True, every=0.0) as bar:  # every call is due
        bar(1, 3, "second")
        bar(1.5, 3, "second: 40 it, 1.2 s")
    assert piped.getvalue().splitlines()[1].startswith("[1/3] second: 40 it, 1.2 s (")


def test_a_terminal_gets_the_bar_not_lines():
    term = io.StringIO()
    with ProgressBar(stream=term, force=True, lines=True, width=4) as bar:
        bar(1.5, 3, "second: 40 it")
        bar(3, 3, "done")
    assert "\r[##--] 1/3 second: 40 it" in term.getvalue()
