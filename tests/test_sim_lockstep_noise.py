"""The compiled normal sampler and the noise set-up of the kernel engine: numpy's, bit for bit.

:func:`hcbf_qp.sim.lockstep_kernel_noise.normals` must give ``Generator.standard_normal``'s values
and leave the generator in numpy's state; :func:`skip_normals` must leave it where drawing would;
a :class:`NoiseStream` placed by the compiled skip must give the values of one placed by drawing
(and both the one-shot sequences of :func:`hcbf_qp.sim.loop.simulate`, test_sim_lockstep.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from hcbf_qp.sim import lockstep_kernel_noise as lkn
from hcbf_qp.sim.lockstep_noise import NoiseBank, NoiseStream
from hcbf_qp.sim.operator_params import operator_streams, sample_operators

pytestmark = pytest.mark.skipif(lkn.ZIGGURAT is None, reason="numba (the fast extra) is not installed")


def _state(g: np.random.Generator) -> dict:
    return g.bit_generator.state


def test_the_self_check_passes_here():
    assert lkn.ziggurat_checked()
    assert lkn.ziggurat_checked(np.random.default_rng(0))
    assert not lkn.ziggurat_checked(np.random.Generator(np.random.MT19937(0)))  # PCG64 only


@pytest.mark.parametrize("piece", [1, 2, 3, 17, 64, lkn.PIECE])
def test_normals_and_skip_are_numpys_bit_for_bit(piece):
    """Values and state, over 12 seeds and pieces down to one word (a normal straddling pieces,
    the tail needing more than a piece): ~1.4 M normals, ~17,000 wedge and ~360 tail draws."""
    sizes = (1, 2, 7, 300, 4097, 60000) if piece >= 64 else (1, 5, 300, 2000)
    tail = wedge = 0
    for seed in range(12):
        ref = np.random.default_rng(seed)
        got = np.random.default_rng(seed)
        for n in sizes:
            raw = np.random.Generator(type(ref.bit_generator)())  # the words, for the counts below
            raw.bit_generator.state = ref.bit_generator.state
            a = ref.standard_normal(n)
            b = np.full(n, np.nan)
            lkn.normals(got, b, piece)
            assert a.tobytes() == b.tobytes(), (seed, n)
            assert _state(ref) == _state(got), (seed, n)
            w = raw.bit_generator.random_raw(n)
            rabs = (w >> np.uint64(9)) & np.uint64(0x000FFFFFFFFFFFFF)
            idx = (w & np.uint64(0xFF)).astype(np.intp)
            rej = rabs >= lkn.ZIGGURAT[0][idx]
            tail += int((rej & (idx == 0)).sum())
            wedge += int((rej & (idx != 0)).sum())
            ref.standard_normal(n)  # skipped: the same state
            lkn.skip_normals(got, n, piece)
            assert _state(ref) == _state(got), (seed, n, "skip")
    if piece == lkn.PIECE:  # the rare branches were taken (approximate counts: first words only)
        assert tail > 50 and wedge > 3000, (tail, wedge)


def test_a_wrong_table_is_caught():
    """The check can fail: one entry of ``ki`` changed moves the state (or a value) on a long draw."""
    ki, wi, fi, r, inv = lkn.ZIGGURAT
    bad = ki.copy()
    bad[7] = bad[7] - np.uint64(1 << 46)  # ~2 % of layer 7's words become rejections
    raw = np.random.default_rng(3).bit_generator.random_raw(200000)
    out_ok, out_bad = np.empty(150000), np.empty(150000)
    used_ok, _ = lkn.ziggurat_fill(raw, out_ok, 0, ki, wi, fi, r, inv)
    used_bad, _ = lkn.ziggurat_fill(raw, out_bad, 0, bad, wi, fi, r, inv)
    assert used_ok != used_bad or out_ok.tobytes() != out_bad.tobytes()
    ref = np.random.default_rng(3).standard_normal(150000)
    assert ref.tobytes() == out_ok.tobytes()


def test_a_failed_check_falls_back_to_numpy(monkeypatch):
    """With the sampler refused, the streams draw with numpy: the same values (no compiled draw)."""
    ps = sample_operators(3, 5)
    seeds = [b for _, b in operator_streams(3, 5)]
    ref = [NoiseStream(p, s, 6000, 0.002, 0.001) for p, s in zip(ps, seeds)]
    monkeypatch.setattr(lkn, "_CHECKED", [False])
    calls = []
    monkeypatch.setattr(lkn, "normals", lambda *a, **k: calls.append(1))
    monkeypatch.setattr(lkn, "skip_normals", lambda *a, **k: calls.append(1))
    bank = NoiseBank([NoiseStream(p, s, 6000, 0.002, 0.001) for p, s in zip(ps, seeds)], compiled=lkn)
    for m in (2048, 2048, 1904):
        M, R, W = bank.next(m)
        for o, x in enumerate(ref):
            p = x.next(m)
            for got, want in zip((M[0, o], M[1, o], R[0, o], R[1, o], W[o]), p):
                assert np.array_equal(got, want)
    assert not calls


def test_streams_placed_by_the_skip_are_streams_placed_by_drawing():
    """16 operators of a sampled cohort, the full 150 s task length: every chunk bit for bit."""
    n = 16
    ps = sample_operators(n, 11)
    seeds = [b for _, b in operator_streams(n, 11)]
    N = 75001
    drawn = [NoiseStream(p, s, N, 0.002, 0.001) for p, s in zip(ps, seeds)]  # numpy, no compiled module
    bank = NoiseBank([NoiseStream(p, s, N, 0.002, 0.001) for p, s in zip(ps, seeds)], compiled=lkn)
    assert all(x._zig is lkn for x in bank.streams)
    for m in (2048, 2048, 512):
        M, R, W = bank.next(m)
        for o, x in enumerate(drawn):
            p = x.next(m)
            for got, want in zip((M[0, o], M[1, o], R[0, o], R[1, o], W[o]), p):
                assert got.tobytes() == want.tobytes(), (m, o)
    for x, y in zip(drawn, bank.streams):  # every sequence's generator where numpy's is
        assert [_state(g) if g else None for g in x._g] == [_state(g) if g else None for g in y._g]
