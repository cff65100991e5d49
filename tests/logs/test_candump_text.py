"""candump text in bulk against Python's own formatting of every line (python-can's
CanutilsLogWriter writes ``(%f) CHANNEL %03X#HEX R``)."""

from __future__ import annotations

import numpy as np
import pytest

from tiltcan.offline.candump_text import candump_text


def _python_lines(t: np.ndarray, fid: np.ndarray, data: np.ndarray, name: str) -> bytes:
    return "".join(
        "(%f) %s %03X#%s R\n" % (ts, name, f, bytes(row).hex().upper())
        for ts, f, row in zip(t.tolist(), fid.tolist(), data.tolist())
    ).encode()


def _frames(t: list[float] | np.ndarray, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.sort(np.asarray(t, dtype=np.float64))
    fid = rng.integers(0, 0x800, t.size)
    data = rng.integers(0, 256, (t.size, 8)).astype(np.uint8)
    return t, fid, data


def _ties() -> list[float]:
    """Exact halves of a micro-second (k/128 s: 7812.5 us ...), decimal halves (2.5e-6 is
    stored a little above 2.5 us, and its product with 1e6 rounds to 2.5 exactly), the
    values either side of them, and rounding that carries into the next second and into a
    new digit."""
    base = [k / 128 for k in range(1, 400, 7)] + [s + (k + 0.5) / 1e6 for s in (0, 1, 29) for k in range(200)] + [9.9999995, 99.9999995, 0.0000005, 1.0000005,
                                                   1765891234.0000005, 1765891234.9999995, 2**-21]
    near = [np.nextafter(v, d) for v in base for d in (0.0, np.inf)]
    return base + near


@pytest.mark.parametrize("times", [
    pytest.param(list(np.random.default_rng(1).uniform(0, 30, 5000)), id="simulated seconds"),
    pytest.param(list(1765891234.0 + np.random.default_rng(2).uniform(0, 3600, 5000)), id="epoch"),
    pytest.param(list(np.cumsum(np.full(3000, 0.001))), id="1 kHz sums"),
    pytest.param(_ties(), id="halves and carries"),
    pytest.param([0.0, 9.999999, 10.0, 99.9999996, 100.0, 1e9 - 1e-6, 1e9], id="digit changes"),
])
def test_same_bytes_as_python_formatting(times: list[float]) -> None:
    t, fid, data = _frames(times)
    assert candump_text(t, fid, data, "vcan0") == _python_lines(t, fid, data, "vcan0")


@pytest.mark.parametrize("times, fid_max", [
    pytest.param([-1.5, 0.5, 2.0], 0x7FF, id="negative time"),
    pytest.param([1.0, 2.0, float("inf")], 0x7FF, id="infinite time"),
    pytest.param([1.0, 2.0, 3e10], 0x7FF, id="beyond ten digits"),
    pytest.param([1.0, 2.0, 3.0], 0x1FFFFFFF, id="extended IDs"),
])
def test_odd_frames_formatted_by_python(times: list[float], fid_max: int) -> None:
    t, fid, data = _frames(times)
    fid[-1] = fid_max
    assert candump_text(t, fid, data, "can1") == _python_lines(t, fid, data, "can1")


def test_no_frames() -> None:
    t, fid, data = _frames([])
    assert candump_text(t, fid, data.reshape(0, 8), "vcan0") == b""
