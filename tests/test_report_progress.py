"""The progress line: in place on a terminal, one line per item in logs, honest counts and estimates."""
import io

from cosim.study.progress import Progress, format_duration


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_log_output_is_one_line_per_item():
    out, clock = io.StringIO(), Clock()
    progress = Progress(3, "report", stream=out, clock=clock)
    for name in ("a", "b", "c"):
        with progress.item(name):
            clock.now += 2.0
    progress.close()
    assert out.getvalue().splitlines() == [
        "report: [1/3]   0 %  a",
        "report: [2/3]  33 %  b",
        "report: [3/3]  66 %  c",
        "report: done, 3/3 in 6.0 s",
    ]


def test_terminal_rewrites_one_line_with_estimate():
    out, clock = io.StringIO(), Clock()
    progress = Progress(4, stream=out, tty=True, clock=clock)
    progress.begin("first case")
    clock.now += 10.0
    progress.end()
    assert progress.remaining() == 30.0
    progress.begin("second")
    progress.note("warning: something")
    text = out.getvalue()
    assert "\n" not in text.split("warning")[0]  # progress lines so far were rewritten with \r, not new lines
    assert "[2/4]  25 %  second  (10.0 s elapsed, ~30.0 s left)" in text
    assert text.endswith("warning: something" + " " * (len("[2/4]  25 %  second  (10.0 s elapsed, ~30.0 s left)")
                                                     - len("warning: something")) + "\n")


def test_disabled_and_not_interrupting():
    out = io.StringIO()
    progress = Progress(2, stream=out, enabled=False)
    try:
        with progress.item("x"):
            raise KeyError("boom")
    except KeyError:
        pass
    assert progress.done == 0 and out.getvalue() == ""  # a failed item is not counted as done


def test_format_duration():
    assert [format_duration(s) for s in (0.44, 12.4, 185, 3725)] == ["0.4 s", "12.4 s", "3 min 05 s", "1 h 02 min"]
