"""A jitted function handed from Python to a compiled loop by its address.

The compiled loops take their laws and mechanism functions as numba first-class
functions (an argument of a ``types.FunctionType``). Passed as its dispatcher, such a
function is typed and converted on every call: numba looks up the dispatcher's compile
result for the signature and its wrapper's address each time. Measured on this
project's 2-core machine: a one-tick ``run_loop`` call from Python 34 us of CPU with the
law as its dispatcher, 12 us as a :class:`CompiledFunction` (``python
bench/bench_kernel_address.py``), where the tick itself is ~2 us; the n-joint loop's call
with its six functions 166 -> 54 us (issue 20, tranche 6). The live loop calls
``live_step`` so every tick, and the stability guard ``run_loop`` for each point of a
Jacobian.

:class:`CompiledFunction` is numba's ``WrapperAddressProtocol``: the address is looked
up once (numba's own ``_get_wrapper_address``, the function numba calls for a dispatcher
each time), and the handle holds the dispatcher, which holds the compiled code the
address points into. A handle pickled to another process looks its address up again
there.
"""

from __future__ import annotations

from numba.core import types
from numba.extending import typeof_impl


class CompiledFunction(types.WrapperAddressProtocol):
    """``function`` (a numba dispatcher compiled for ``function_type``'s signature) as a
    first-class function of that type, its address taken once (module docstring)."""

    def __init__(self, function, function_type: types.FunctionType) -> None:
        from numba.experimental.function_type import _get_wrapper_address

        self.function = function
        self.function_type = function_type
        self._signature = function_type.signature
        self._address = _get_wrapper_address(function, self._signature)

    def __wrapper_address__(self) -> int:
        return self._address

    def signature(self):
        return self._signature

    def __reduce__(self):  # another process has its own address: it looks it up again
        return (CompiledFunction, (self.function, self.function_type))


@typeof_impl.register(CompiledFunction)
def _typeof_compiled(value: CompiledFunction, context) -> types.FunctionType:
    """The handle's numba type, made once: numba's own rule for a
    ``WrapperAddressProtocol`` builds ``FunctionType(signature)`` again on every call
    (its name formatted from the signature's types), which was most of what a one-tick
    call from Python still cost (``bench/bench_kernel_address.py``). The type is the one
    the handle was made for, the same interned type numba's rule returns."""
    return value.function_type
