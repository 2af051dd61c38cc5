"""An episode's draws: N_DRAWS uniforms from the row's numpy Generator, in one call, whatever the
options (so that an option changes only itself): three for the torus, six for the initial state, one
for the key of the in-step generator (kkgym.envs.layout.Draw).

They are ``Generator.random(N_DRAWS)``, drawn in Python, or in the compiled vector step (an autoreset
then costs no Python per row): :data:`next_double` is the C function that ``Generator.random`` calls
per number, taken from NumPy's documented ctypes interface of a BitGenerator
(``bit_generator.ctypes``: ``next_double`` and ``state_address``) and declared to numba as an
external function. It is PCG64's (``np.random.default_rng``, which the envs use); a generator of
another BitGenerator is drawn from in Python (:func:`compiled_state` says which).
"""

from __future__ import annotations

import ctypes

import numpy as np
from llvmlite import binding as llvm
from numba import types

_SYMBOL = "kkgym_pcg64_next_double"
_PCG64_NEXT_DOUBLE = ctypes.cast(np.random.PCG64().ctypes.next_double, ctypes.c_void_p).value
# The address is this process's: registered at import, before any compiled code that calls it is
# loaded from the cache (which refers to the symbol by name).
llvm.add_symbol(_SYMBOL, _PCG64_NEXT_DOUBLE)

#: double next_double(void *state): PCG64's, for compiled code.
next_double = types.ExternalFunction(_SYMBOL, types.float64(types.voidptr))


def compiled_state(gen: np.random.Generator) -> int:
    """The address of ``gen``'s BitGenerator state for :data:`next_double`, or 0 when its
    BitGenerator is not PCG64 (then draw in Python). The address is valid while ``gen`` lives;
    the first call for a generator costs ~15 us (NumPy builds its ctypes interface then)."""
    bg = gen.bit_generator
    if type(bg) is not np.random.PCG64:  # exactly PCG64: its next_double is _PCG64_NEXT_DOUBLE
        return 0
    return int(bg.ctypes.state_address)
