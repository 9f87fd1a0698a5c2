"""Training outputs: the fitness plot's log-axis labels are plain text of matplotlib's own."""

import re

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import matplotlib.ticker as mticker
import pytest

from space_capture.train.outputs import _plain_log_formatter

_DIGITS = str.maketrans("⁻⁰¹²³⁴⁵⁶⁷⁸⁹", "-0123456789")


def _value(text: str) -> float:
    """The number a tick label names: ``2×10⁴``, ``10⁴`` or mathtext's ``$\\mathdefault{2\\times10^{4}}$``."""
    text = text.translate(_DIGITS)
    m = re.fullmatch(r"\$\\mathdefault\{(?:(\d+)\\times)?10\^\{(-?\d+)\}\}\$|(?:(\d+)×)?10(-?\d+)", text)
    assert m, text
    coeff, exponent = (m[1], m[2]) if m[2] is not None else (m[3], m[4])
    return int(coeff or 1) * 10.0 ** int(exponent)


@pytest.mark.parametrize("span", [(1.4e4, 3e5), (2e3, 9e3), (1e-3, 1e9)])
def test_plain_log_labels_name_the_ticks_matplotlib_labels(span):
    labels = {}
    for plain in (False, True):
        fig, ax = plt.subplots()
        ax.semilogy([0, 1], span)
        if plain:
            ax.yaxis.set_major_formatter(_plain_log_formatter(labelOnlyBase=True))
            ax.yaxis.set_minor_formatter(_plain_log_formatter(labelOnlyBase=False))
        fig.canvas.draw()
        ticks = ax.yaxis.get_majorticklabels() + ax.yaxis.get_minorticklabels()
        labels[plain] = {round(t.get_position()[1], 12): t.get_text() for t in ticks if t.get_text()}
        plt.close(fig)
    assert labels[True].keys() == labels[False].keys() and labels[True]
    for y, text in labels[True].items():
        assert "$" not in text and _value(text) == pytest.approx(y, rel=1e-9)
        assert _value(labels[False][y]) == pytest.approx(y, rel=1e-9)


def test_a_decade_reads_as_a_bare_power_of_ten():
    f = _plain_log_formatter(labelOnlyBase=True)
    assert f._num_to_string(1e4, 1e3, 1e5) == "10⁴"
    assert f._num_to_string(3e-2, 1e-3, 1e5) == "3×10⁻²"
    assert isinstance(f, mticker.LogFormatter)
