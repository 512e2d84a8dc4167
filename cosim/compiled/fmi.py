"""Calls of an FMU instance's FMI 2.0 and FMI 3.0 functions from compiled code.

The compiled loop gets each function's address as an integer and calls it
through these numba intrinsics, which cast the address to the C function's
type (``fmi2Functions.h``, ``fmi3Functions.h``) and call it. Nothing
process-specific is baked into the compiled code, so numba can cache it on
disk. :func:`borrowed` hands a loop an array that it only reads and
writes through, without the atomic reference counts numba keeps on every
array a function binds or views (a loop over many FMU instances would pay
them per instance and per step).

    fmi2Status fmi2SetReal(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[])
    fmi2Status fmi2GetReal(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[])
    fmi2Status fmi2DoStep(fmi2Component, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
    fmi3Status fmi3SetFloat64(fmi3Instance, const fmi3ValueReference[], size_t,
                              const fmi3Float64[], size_t nValues)
    fmi3Status fmi3GetFloat64(fmi3Instance, const fmi3ValueReference[], size_t,
                              fmi3Float64[], size_t nValues)
    fmi3Status fmi3DoStep(fmi3Instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                          fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                          fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
"""
from __future__ import annotations

from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

__all__ = ["fmi2_array_call", "fmi2_do_step", "fmi3_array_call", "fmi3_do_step", "borrowed"]

_I32 = ir.IntType(32)
_I64 = ir.IntType(64)
_PTR = ir.IntType(8).as_pointer()


@intrinsic
def fmi2_array_call(typingctx, function, component, refs, n, values):  # pragma: no cover
    # numba runs this while it compiles a loop, not when it loads one from the disk cache
    """``fmi2SetReal`` or ``fmi2GetReal`` at address ``function``: (component,
    value references, count, values), every pointer an integer address."""
    sig = types.int32(types.uintp, types.uintp, types.uintp, types.uintp, types.uintp)

    def codegen(context, builder, signature, args):
        f, c, r, k, v = args
        fnty = ir.FunctionType(_I32, [_PTR, _PTR, _I64, _PTR])
        fn = builder.inttoptr(f, fnty.as_pointer())
        return builder.call(fn, [builder.inttoptr(c, _PTR), builder.inttoptr(r, _PTR), k,
                                 builder.inttoptr(v, _PTR)])

    return sig, codegen


@intrinsic
def fmi2_do_step(typingctx, function, component, t, h):  # pragma: no cover
    # numba runs this while it compiles a loop, not when it loads one from the disk cache
    """``fmi2DoStep`` at address ``function``: (component,
    currentCommunicationPoint, communicationStepSize), with
    noSetFMUStatePriorToCurrentPoint = fmi2True."""
    sig = types.int32(types.uintp, types.uintp, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        f, c, t_, h_ = args
        fnty = ir.FunctionType(_I32, [_PTR, ir.DoubleType(), ir.DoubleType(), _I32])
        fn = builder.inttoptr(f, fnty.as_pointer())
        return builder.call(fn, [builder.inttoptr(c, _PTR), t_, h_, ir.Constant(_I32, 1)])

    return sig, codegen


@intrinsic
def fmi3_array_call(typingctx, function, instance, refs, n, values):  # pragma: no cover
    # numba runs this while it compiles a loop, not when it loads one from the disk cache
    """``fmi3SetFloat64`` or ``fmi3GetFloat64`` at address ``function`` on n
    scalars: (instance, value references, n, values, n)."""
    sig = types.int32(types.uintp, types.uintp, types.uintp, types.uintp, types.uintp)

    def codegen(context, builder, signature, args):
        f, c, r, k, v = args
        fnty = ir.FunctionType(_I32, [_PTR, _PTR, _I64, _PTR, _I64])
        fn = builder.inttoptr(f, fnty.as_pointer())
        return builder.call(fn, [builder.inttoptr(c, _PTR), builder.inttoptr(r, _PTR), k,
                                 builder.inttoptr(v, _PTR), k])

    return sig, codegen


@intrinsic
def fmi3_do_step(typingctx, function, instance, t, h, outputs):  # pragma: no cover
    # numba runs this while it compiles a loop, not when it loads one from the disk cache
    """``fmi3DoStep`` at address ``function``: (instance, t, h,
    noSetFMUStatePriorToCurrentPoint = true, then the four output pointers:
    three fmi3Booleans at ``outputs`` + 0, 1, 2 and the lastSuccessfulTime
    double at ``outputs`` + 8)."""
    sig = types.int32(types.uintp, types.uintp, types.float64, types.float64, types.uintp)

    def codegen(context, builder, signature, args):
        f, c, t_, h_, out = args
        fnty = ir.FunctionType(_I32, [_PTR, ir.DoubleType(), ir.DoubleType(), _I32,
                                      _PTR, _PTR, _PTR, _PTR])
        fn = builder.inttoptr(f, fnty.as_pointer())
        at = [builder.inttoptr(builder.add(out, ir.Constant(_I64, k)), _PTR) for k in (0, 1, 2, 8)]
        # a C bool argument: 1 in the low byte, zero-extended (both ABIs' reading)
        return builder.call(fn, [builder.inttoptr(c, _PTR), t_, h_, ir.Constant(_I32, 1), *at])

    return sig, codegen


@intrinsic
def borrowed(typingctx, array):  # pragma: no cover
    # numba runs this while it compiles a loop, not when it loads one from the disk cache
    """``array`` without its memory's owner: the same data, shape and strides,
    its views and the functions it is passed to counting no references (the
    caller keeps ``array`` alive while it uses the result)."""
    sig = array(array)

    def codegen(context, builder, signature, args):
        a = context.make_array(array)(context, builder, value=args[0])
        a.meminfo = cgutils.get_null_value(a.meminfo.type)
        a.parent = cgutils.get_null_value(a.parent.type)
        return a._getvalue()

    return sig, codegen
