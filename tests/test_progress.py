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
