"""The page: one plotly.js, headings with unique anchors in the table of
contents, text escaped, written whole under a temporary name first."""
import plotly.graph_objects as go
import plotly.offline

from cosim.report.html import Page


def test_sections_text_and_figures(tmp_path):
    page = Page("A <title>", "sub & title")
    page.section("Results")
    page.section("Results")  # a second one gets its own anchor
    page.section("Scenario ideal: <x>", level=3)
    page.text("1 < 2 & 3 > 2", "note")
    page.figure(go.Figure(go.Scatter(x=[0, 1], y=[1, 2]), layout={"height": 321}))
    page.figure(go.Figure(go.Bar(x=["a"], y=[1])))
    text = page.write(tmp_path / "p.html").read_text()
    assert not list(tmp_path.glob("*.tmp"))
    assert text.startswith("<!DOCTYPE html>") and "<title>A &lt;title&gt;</title>" in text
    assert '<p class="sub">sub &amp; title</p>' in text
    assert '<h2 id="results">Results</h2>' in text and '<h2 id="results-2">Results</h2>' in text
    assert '<h3 id="scenario-ideal-x">Scenario ideal: &lt;x&gt;</h3>' in text
    assert '<a href="#results-2">' in text and 'margin-left:1.2em"><a href="#scenario-ideal-x"' in text
    assert '<p class="note">1 &lt; 2 &amp; 3 &gt; 2</p>' in text
    assert page.figures == 2 and 'id="figure-1"' in text and 'id="figure-2"' in text
    assert "height:321px" in text and "height:450px" in text  # plotly's default height
    assert text.count(plotly.offline.get_plotlyjs()) == 1
    assert '{"displaylogo": false, "responsive": true' in text  # no link to plotly's site
