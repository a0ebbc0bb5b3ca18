import io

from hatraj.core.progress import LineProgress, StageProgress, eta_line


def test_eta_line_states_progress_and_eta():
    assert eta_line("evaluate x", 5, 20, 10.0) == "[evaluate x] 5/20 (25 %) elapsed 10 s, ETA 30 s"
    assert eta_line("gen", 3, None, 2.0, "kept 1") == "[gen] 3 kept 1 elapsed 2 s"


def test_line_progress_prints_periodically_and_at_completion():
    out = io.StringIO()
    lines = LineProgress(stream=out, every_s=3600.0)
    for i in range(1, 11):
        lines.update("task", i, 10)
    text = out.getvalue().splitlines()
    assert len(text) == 2  # the first update, then completion (the interval never passed)
    assert text[0].startswith("[task] 1/10") and text[1].startswith("[task] 10/10 (100 %)")
    every = io.StringIO()
    lines = LineProgress(stream=every, every_s=0.0)
    for i in range(1, 4):
        lines.update("t", i, 3)
    assert len(every.getvalue().splitlines()) == 3


def test_stage_progress_without_a_terminal_prints_lines(capsys):
    with StageProgress(every_s=0.0, terminal=False) as bar:
        bar.update("evaluate m", 1, 2, "scenes")
        bar.update("evaluate m", 2, 2, "scenes")
    out = capsys.readouterr().out.splitlines()
    assert out[-1].startswith("[evaluate m] 2/2 (100 %) scenes")
