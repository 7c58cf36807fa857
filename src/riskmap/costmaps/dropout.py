"""Training dropout with torch's own masks, drawn about 3x faster on the CPU.

``F.dropout(x, p, True)`` on the CPU is ``noise = empty_like(x).bernoulli_(1 - p)``, then
``noise.div_(1 - p)`` and ``x * noise``. Its ``bernoulli_`` draws, per element in memory order,
one 64-bit word from the default generator's Mersenne Twister (two 32-bit outputs, the first
the high half), keeps its low 53 bits as u in [0, 1) and writes u < 1 - p; element by element,
behind a lock, at about 7.5 ns an element: a third of a resnet member's training forward on a
160 x 160 map (README, Benchmarks). ``dropout`` draws the same words from the same generator
state in one compiled loop (``_bernoulli``: torch's MT19937 step and tempering), writes the
state back, and does the rest with the same torch ops, so the mask, the output, its gradient
and every later draw of the generator are bitwise ``F.dropout``'s (tested).

It reads the generator's state as torch 2.x lays it out (``torch.get_rng_state()``: 5056
bytes, the twister's left count at byte 8, its next index at 16, its 624 words as uint64 from
24); a state of another size, a non-contiguous or non-float32 input, another device or no
gradient mode falls back to ``F.dropout``.
"""

from __future__ import annotations

import numba
import numpy as np
import torch
import torch.nn.functional as F

MT_N, MT_M = 624, 397
"""The Mersenne Twister's state words and its shift (MT19937)."""
STATE_BYTES = 5056
"""Size of torch's CPU generator state (``torch.get_rng_state()``) this module reads."""
LEFT_AT, NEXT_AT, WORDS_AT = 8, 16, 24
"""Byte offsets in that state of the twister's left count (int32), next index (uint64) and
its words (624 x uint64, each holding a uint32)."""


def dropout(x: torch.Tensor, p: float, training: bool) -> torch.Tensor:
    """``F.dropout(x, p, training)`` bitwise (module docstring); x: any shape, float32."""
    fast = (
        training
        and 0.0 < p < 1.0
        and x.device.type == "cpu"
        and x.dtype == torch.float32
        and x.is_contiguous()
        and x.numel() > 0
    )
    state = torch.get_rng_state() if fast else None
    if state is None or state.numel() != STATE_BYTES:
        return F.dropout(x, p, training)
    raw = state.numpy().copy()  # uint8 [STATE_BYTES]
    words = raw[WORDS_AT : WORDS_AT + 8 * MT_N].view(np.uint64).astype(np.uint32)  # [624]
    left = int(raw[LEFT_AT : LEFT_AT + 4].view(np.int32)[0])
    index = int(raw[NEXT_AT : NEXT_AT + 8].view(np.uint64)[0])
    noise = torch.empty(x.shape, dtype=x.dtype)  # what empty_like(x) gives a contiguous x
    left, index = _bernoulli(words, left, index, 1.0 - p, noise.view(-1).numpy())
    raw[WORDS_AT : WORDS_AT + 8 * MT_N].view(np.uint64)[:] = words
    raw[LEFT_AT : LEFT_AT + 4].view(np.int32)[0] = left
    raw[NEXT_AT : NEXT_AT + 8].view(np.uint64)[0] = index
    torch.set_rng_state(torch.from_numpy(raw))
    noise.div_(1.0 - p)
    return x * noise


@numba.njit(cache=True, nogil=True)
def _next_state(words):  # pragma: no cover - compiled
    """The twister's regeneration of its 624 words, in place, as torch's ``mt19937``."""
    upper, lower, odd = np.uint32(0x80000000), np.uint32(0x7FFFFFFF), np.uint32(0x9908B0DF)
    for i in range(MT_N):
        following = words[i + 1] if i + 1 < MT_N else words[0]
        y = (words[i] & upper) | (following & lower)
        twisted = (y >> np.uint32(1)) ^ (odd if following & np.uint32(1) else np.uint32(0))
        words[i] = (words[i + MT_M] if i + MT_M < MT_N else words[i + MT_M - MT_N]) ^ twisted


@numba.njit(cache=True, nogil=True)
def _temper(words, out):  # pragma: no cover - compiled
    """out [624] <- the tempered outputs of words [624]."""
    for i in range(MT_N):
        y = words[i]
        y ^= y >> np.uint32(11)
        y ^= (y << np.uint32(7)) & np.uint32(0x9D2C5680)
        y ^= (y << np.uint32(15)) & np.uint32(0xEFC60000)
        out[i] = y ^ (y >> np.uint32(18))


@numba.njit(cache=True, nogil=True)
def _bernoulli(words, left, index, keep, out):  # pragma: no cover - compiled
    """out [n] float32 <- 1 where u < keep, else 0, u = the low 53 bits of (first << 32 |
    second) of two draws, over 2^53 (torch's ``bernoulli_distribution<double>``); returns the
    twister's (left, index), its words advanced in place. A draw (torch's): left -= 1, the words
    regenerated when it reaches 0 (then left 624, index 0), word ``index`` tempered, index += 1;
    here the draws are copied a block at a time (left - 1 of them before a regeneration)."""
    total = 2 * out.shape[0]
    draws = np.empty(total, dtype=np.uint32)
    tempered = np.empty(MT_N, dtype=np.uint32)
    _temper(words, tempered)
    k = 0
    while k < total:
        if left == 1:  # the next draw regenerates: do it now, as that draw would
            _next_state(words)
            _temper(words, tempered)
            left, index = MT_N + 1, 0
        m = min(left - 1, total - k)
        draws[k : k + m] = tempered[index : index + m]
        left -= m
        index += m
        k += m
    scale = 1.0 / 9007199254740992.0  # 2^-53
    low53 = np.uint64(9007199254740991)
    for i in range(out.shape[0]):
        word = (np.uint64(draws[2 * i]) << np.uint64(32)) | np.uint64(draws[2 * i + 1])
        u = float(word & low53) * scale
        out[i] = np.float32(1.0) if u < keep else np.float32(0.0)
    return left, index


__all__ = ["dropout"]
