"""The paper figures' style contract (swarmctl/paper/style.py), for every figure.

Each figure is as wide as a journal column or the page (height reasonable), all its text
is at least 8 pt, it carries no titles (captions go to report.md and captions.md), a
legend inside an axes covers none of its lines, and its PDF embeds TrueType fonts, never
Type 3. The figures are those of the session's ``reproduce --quick`` (the ``quick`` fixture
of tests/conftest.py, shared with tests/test_reproduce.py): they are redrawn here from its
results without saving, so the check costs seconds, not another run.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.text import Text

from swarmctl.paper import drawing, drawing_control, drawing_kinematics, drawing_scaling
from swarmctl.paper.registry import FIGURES
from swarmctl.paper.report import write_report
from swarmctl.paper.results import Results
from swarmctl.paper.style import COLUMN, FONT_PT, MAX_HEIGHT, PAGE, styled

QUICK_FIGURES = [name for name, fig in FIGURES.items() if fig.in_quick]


@pytest.fixture(scope="module")
def drawn(quick):
    """Each quick figure, redrawn from the session's results: ``name -> (Figure, caption)``."""
    figures = {}
    captured = []

    def keep(fig, stem, caption):
        captured.append((fig, caption))
        return drawing.Drawn([], caption)

    with pytest.MonkeyPatch.context() as mp:
        for module in (drawing_kinematics, drawing_control, drawing_scaling):
            mp.setattr(module, "save", keep)
        for name in QUICK_FIGURES:
            FIGURES[name].draw(Results.load(quick.out_dir / name), quick.out_dir / "unused" / name)
            figures[name] = captured.pop()
    return figures


def _all_axes(fig) -> list:
    axes = list(fig.axes)
    for sub in fig.subfigs:
        axes += [ax for ax in _all_axes(sub) if ax not in axes]
    return axes


def _suptitles(fig) -> list:
    own = [fig._suptitle.get_text()] if fig._suptitle is not None and fig._suptitle.get_text() else []
    return own + [t for sub in fig.subfigs for t in _suptitles(sub)]


@pytest.mark.slow
@pytest.mark.parametrize("name", QUICK_FIGURES)
def test_figure_is_column_or_page_wide_without_titles(drawn, name):
    fig, caption = drawn[name]
    width, height = fig.get_size_inches()
    assert width in (pytest.approx(COLUMN), pytest.approx(PAGE)), f"{name}: {width} in wide"
    assert 2.0 <= height <= MAX_HEIGHT, f"{name}: {height} in high"
    assert _suptitles(fig) == [], name
    for ax in _all_axes(fig):
        assert [ax.get_title(loc=loc) for loc in ("left", "center", "right")] == ["", "", ""], name
    assert len(caption) > 80 and "\n" not in caption, caption


@pytest.mark.slow
@pytest.mark.parametrize("name", QUICK_FIGURES)
def test_every_text_is_at_least_8_pt_and_legends_cover_no_line(drawn, name):
    fig, _ = drawn[name]
    renderer = drawing.renderer(fig)
    small = {t.get_text(): t.get_fontsize() for t in fig.findobj(Text)
             if t.get_visible() and t.get_text().strip() and t.get_fontsize() < FONT_PT - 1e-9}
    assert not small, f"{name}: text below {FONT_PT} pt: {small}"
    for ax in _all_axes(fig):
        if ax.name == "3d":
            continue
        legend = ax.get_legend()
        if legend is None:
            continue
        box = legend.get_window_extent(renderer)
        for line in ax.lines:
            xy = line.get_xydata()
            if not len(xy):
                continue
            shown = ax.transData.transform(xy[np.isfinite(xy).all(axis=1)])
            inside = ((shown[:, 0] > box.x0) & (shown[:, 0] < box.x1)
                      & (shown[:, 1] > box.y0) & (shown[:, 1] < box.y1))
            assert not inside.any(), f"{name}: the legend covers {line.get_label()!r} at {xy[inside][:3]}"


def _truetype_only(pdf: bytes) -> bool:
    """Fonts embedded as TrueType (``pdf.fonttype: 42``: a ``/TrueType`` font, or a Type 0 font
    over a ``/CIDFontType2`` one, with its program in ``/FontFile2``) and none as Type 3."""
    fonts = re.findall(rb"/Subtype /(TrueType|CIDFontType2|Type3|Type1)\b", pdf)
    return bool(fonts) and set(fonts) <= {b"TrueType", b"CIDFontType2"} and b"/FontFile2" in pdf


@pytest.mark.slow
@pytest.mark.parametrize("name", QUICK_FIGURES)
def test_pdf_embeds_truetype_fonts_at_the_printed_width(quick, name):
    pdf = (quick.out_dir / "figures" / f"{name}.pdf").read_bytes()
    assert _truetype_only(pdf), name
    box = re.search(rb"/MediaBox \[\s*0 0 ([\d.]+) ([\d.]+)\s*\]", pdf)
    assert box and float(box.group(1)) / 72 in (pytest.approx(COLUMN), pytest.approx(PAGE)), name


@pytest.mark.slow
def test_captions_md_beside_the_report_has_every_figure(quick, tmp_path):
    # Written afresh: tests/test_reproduce.py's redraw tests rewrite the session's report.
    report = dataclasses.replace(quick, out_dir=tmp_path, path=tmp_path / "report.md")
    write_report(report)
    text = (tmp_path / "captions.md").read_text()
    for name in QUICK_FIGURES:
        assert f"## {name} (`figures/{name}.pdf`)" in text
        assert quick.captions[name] in text
        assert quick.captions[name] in report.path.read_text()  # under the figure in report.md too
    assert "median" in quick.captions["fig7c"] and "quantile" in quick.captions["fig7c"]
    assert "agents 1 and 5" in quick.captions["fig2"]


@pytest.mark.slow
def test_fig2_labels_agents_from_1(drawn):
    fig, _ = drawn["fig2"]
    labels = [t.get_text() for legend in fig.findobj(Legend) for t in legend.get_texts()]
    assert "agent 1" in labels and "agent 5" in labels and "agent 0" not in labels


def test_styled_embeds_truetype_and_restores_the_defaults(tmp_path):
    import matplotlib

    @styled
    def draw(stem):
        fig = Figure(figsize=(COLUMN, 2.5))
        fig.add_subplot().plot([0, 1], [0, 1], label="x")
        return drawing.save(fig, stem, "A caption.")

    before = matplotlib.rcParams["pdf.fonttype"]
    result = draw(tmp_path / "f")
    pdf = result.paths[1].read_bytes()
    assert _truetype_only(pdf)
    assert matplotlib.rcParams["pdf.fonttype"] == before
    assert result.caption == "A caption."


def test_median_band_is_the_median_and_stays_positive():
    fig = Figure()
    ax = fig.add_subplot()
    values = np.array([[1.0, 1e-5], [1.0, 1e-5], [1.0, 1e-5], [2.0, 10.0]])  # one run not yet converged
    drawing.median_band(ax, np.array([0.0, 1.0]), values, {"color": "black", "label": "m"})
    line = next(artist for artist in ax.lines if isinstance(artist, Line2D))
    assert list(line.get_ydata()) == [1.0, 1e-5]  # the mean would be 2.5, far above every converged run
    band = ax.collections[0].get_paths()[0].vertices[:, 1]
    assert band.min() > 0
